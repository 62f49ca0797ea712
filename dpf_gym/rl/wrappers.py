"""Env wrappers and the env factory of RL training: seeds, shaping terms, world cycling.

No stable-baselines3 or torch here (a Monitor is added only when the factory builds an env
for training).

## Seeds: training and evaluation ranges are disjoint

* Training: the ``k``-th episode of vec-env worker ``r`` resets with seed
  ``(S + r + k * n_envs) mod TRAIN_SEED_END`` where ``S`` is ``--seed``
  (:class:`TrainingSeeds`). Every training seed is below :data:`TRAIN_SEED_END`.
* Training over several env ids (version 3, :class:`WorldCycle`): each worker plays the ids
  in turn, episode by episode (worker ``r`` starts on id ``r mod n``), with the same seeds.
* Model selection during training (the evaluation callback): seeds
  ``EVAL_SEED_START + i`` (with several ids, seed ``i`` on id ``i mod n``).
* The reported figure (final evaluation, shipped-policy report): seeds
  ``REPORT_SEED_START + i``, disjoint from both the training and the selection seeds.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from dpf_gym.planning.obstacles import constant_velocity_cpa
from dpf_gym.rl.encoder import ObservationEncoder
from dpf_gym.rl.encoder_config import EncoderConfig, observation_signature
from dpf_gym.seeds import SPLITS

__all__ = [
    "EVAL_SEED_START",
    "REPORT_SEED_START",
    "TRAIN_SEED_END",
    "ClearanceShaping",
    "EnvFactory",
    "FlatObservation",
    "RiskShaping",
    "TrainingSeeds",
    "WorldCycle",
]

#: training episode seeds lie in [0, TRAIN_SEED_END): the ``train`` split
TRAIN_SEED_END = SPLITS["train"].stop
#: evaluation seeds used for model selection during training: EVAL_SEED_START + i (``tune``)
EVAL_SEED_START = SPLITS["tune"].start
#: evaluation seeds used for the reported success rate: REPORT_SEED_START + i (``test``)
REPORT_SEED_START = SPLITS["test"].start


class FlatObservation(gym.ObservationWrapper):
    """Gymnasium wrapper applying :class:`~dpf_gym.rl.encoder.ObservationEncoder` to every observation.

    At every reset it hands the reset ``info`` to :meth:`~dpf_gym.rl.encoder.ObservationEncoder.reset` (version 3
    reads ``map_prior`` and ``robot`` from it) before encoding the first observation.
    """

    def __init__(self, env: gym.Env, encoder: ObservationEncoder) -> None:
        super().__init__(env)
        encoder.check_space(env.observation_space)
        self.encoder = encoder
        self.observation_space = encoder.observation_space

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        observation, info = self.env.reset(seed=seed, options=options)
        self.encoder.reset(info)
        return self.observation(observation), info

    def observation(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return self.encoder.encode(observation)


class TrainingSeeds(gym.Wrapper):
    """Give every training episode an explicit seed from the training range.

    Episode ``k`` of worker ``rank`` resets with ``(base + rank + k * n_envs) mod
    TRAIN_SEED_END``. An explicit ``reset(seed=s)`` (SB3 seeds the vec env once, with
    ``base + rank``) restarts the count from ``s``; a seed outside the training range raises,
    so training can never draw an evaluation seed. At episode end it also sets
    ``info["is_success"]`` (SB3 logs it as ``rollout/success_rate``).
    """

    def __init__(self, env: gym.Env, base_seed: int, rank: int, n_envs: int) -> None:
        super().__init__(env)
        self._next_seed = (int(base_seed) + int(rank)) % TRAIN_SEED_END
        self._stride = int(n_envs)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            if not 0 <= int(seed) < TRAIN_SEED_END:
                raise ValueError(
                    f"training seed {seed} is outside the training range [0, {TRAIN_SEED_END})"
                )
            self._next_seed = int(seed)
        seed = self._next_seed
        self._next_seed = (self._next_seed + self._stride) % TRAIN_SEED_END
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        if terminated or truncated:
            # SB3 reads ``is_success`` at episode end into ``rollout/success_rate``
            info["is_success"] = info["metrics"]["outcome"] == "success"
        return observation, reward, terminated, truncated, info


class _ShapingTerm(gym.Wrapper):
    """A training-only reward term: ``term(observation)`` after every step, added to the
    reward and reported as ``info["reward_terms"][key]``; the robot radius comes from the
    reset's ``map_prior``."""

    key: str = ""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._radius_cm = 0.0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        observation, info = self.env.reset(seed=seed, options=options)
        self._radius_cm = float(info["map_prior"]["robot_radius_cm"])
        return observation, info

    def term(self, observation: Mapping[str, np.ndarray]) -> float:
        raise NotImplementedError

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        term = self.term(observation) + 0.0  # + 0.0: no -0.0 in the info
        info = dict(info)
        info["reward_terms"] = {**info.get("reward_terms", {}), self.key: term}
        return observation, reward + term, terminated, truncated, info


class ClearanceShaping(_ShapingTerm):
    """Training-only reward term: a penalty for passing close to any obstacle.

    Per step, ``-penalty * clip((margin_cm - gap_cm) / margin_cm, 0, 1)`` where ``gap_cm`` is
    the shortest lidar range minus the robot radius (lidar sees static blocks, walls and
    moving bodies). It is added to the env reward and reported as
    ``info["reward_terms"]["clearance"]``. Inference never sees rewards, so the RL agent needs
    nothing of it; it only teaches the policy to keep a margin instead of cutting corners.
    """

    key = "clearance"

    def __init__(self, env: gym.Env, penalty: float, margin_cm: float) -> None:
        super().__init__(env)
        if penalty < 0 or margin_cm <= 0:
            raise ValueError(
                f"clearance shaping needs penalty >= 0 and margin_cm > 0, got {penalty}, "
                f"{margin_cm}"
            )
        self.penalty = float(penalty)
        self.margin_cm = float(margin_cm)

    def term(self, observation: Mapping[str, np.ndarray]) -> float:
        gap_cm = float(np.min(observation["lidar"])) - self._radius_cm
        return -self.penalty * min(max((self.margin_cm - gap_cm) / self.margin_cm, 0.0), 1.0)


class RiskShaping(_ShapingTerm):
    """Training-only reward term: a penalty for a predicted close approach to a moving body.

    Per step, for every tracked body of the observation (``obstacles_mask``), the closest
    approach at constant velocities (the body's ``obstacles_vel``, the robot's current
    ``velocity``; :func:`constant_velocity_cpa` capped at ``horizon_s``) gives a time ``t`` and
    a surface gap ``gap_cm = distance - body radius - robot radius``; the term is

        ``-penalty * max over bodies of [gap_cm < margin_cm] * (1 - t / horizon_s)``

    so a collision course due now costs the full penalty, one due at the horizon nothing, and a
    body moving away (closest now) costs only while it is within the margin already. It is
    added to the env reward and reported as ``info["reward_terms"]["risk"]``. The robot's own
    velocity enters the prediction, so slowing down or turning away (yielding) removes the
    penalty where keeping full speed does not. Inference never sees it (like
    :class:`ClearanceShaping`).
    """

    key = "risk"

    def __init__(
        self, env: gym.Env, penalty: float, horizon_s: float = 3.0, margin_cm: float = 10.0
    ) -> None:
        super().__init__(env)
        if not (math.isfinite(penalty) and penalty >= 0):
            raise ValueError(f"risk shaping needs a finite penalty >= 0, got {penalty}")
        if not (math.isfinite(horizon_s) and horizon_s > 0):
            raise ValueError(f"risk shaping needs a finite horizon_s > 0, got {horizon_s}")
        if not (math.isfinite(margin_cm) and margin_cm >= 0):
            raise ValueError(f"risk shaping needs a finite margin_cm >= 0, got {margin_cm}")
        self.penalty = float(penalty)
        self.horizon_s = float(horizon_s)
        self.margin_cm = float(margin_cm)

    def risk(self, observation: Mapping[str, np.ndarray]) -> float:
        """The term's weight in [0, 1] for one Dict observation (before ``-penalty``)."""
        mask = np.asarray(observation["obstacles_mask"], dtype=np.float64) > 0.5
        if not mask.any():
            return 0.0
        t, distance = constant_velocity_cpa(
            np.asarray(observation["obstacles_rel_pos"])[mask],
            np.asarray(observation["obstacles_vel"])[mask],
            np.asarray(observation["velocity"], dtype=np.float64)[None, :],
            self.horizon_s,
        )  # (tracked, 1)
        radius = np.asarray(observation["obstacles_radius"], dtype=np.float64)[mask]
        gap_cm = distance[:, 0] - radius - self._radius_cm
        weight = np.where(gap_cm < self.margin_cm, 1.0 - t[:, 0] / self.horizon_s, 0.0)
        return float(np.max(weight))

    def term(self, observation: Mapping[str, np.ndarray]) -> float:
        return -self.penalty * self.risk(observation)


class WorldCycle(gym.Env):
    """Several dpf_gym envs behind one: episode ``k`` plays on ``envs[(offset + k) % n]``.

    Training over a distribution of worlds (``dpf-gym train`` with several ``--env``). The
    envs must share their observation shapes and action space (checked here); the Dict
    observation space reported is the first env's (its position bounds differ per map, which
    the version-3 encoder never reads).
    """

    def __init__(self, envs: list[gym.Env], offset: int = 0) -> None:
        if not envs:
            raise ValueError("WorldCycle needs at least one env")
        first = observation_signature(envs[0].observation_space)
        for env in envs[1:]:
            if observation_signature(env.observation_space) != first:
                raise ValueError(
                    "WorldCycle envs differ in observation shapes: "
                    f"{first} vs {observation_signature(env.observation_space)}"
                )
            if env.action_space != envs[0].action_space:
                raise ValueError(
                    f"WorldCycle envs differ in action space: {envs[0].action_space} vs "
                    f"{env.action_space}"
                )
        self.envs = list(envs)
        self.observation_space = envs[0].observation_space
        self.action_space = envs[0].action_space
        self.metadata = dict(envs[0].metadata)
        self._episode = int(offset)
        self.active = self.envs[self._episode % len(self.envs)]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.active = self.envs[self._episode % len(self.envs)]
        self._episode += 1
        return self.active.reset(seed=seed, options=options)

    def step(self, action):
        return self.active.step(action)

    def close(self) -> None:
        for env in self.envs:
            env.close()


@dataclasses.dataclass(frozen=True, eq=False)
class EnvFactory:
    """Picklable env constructor for a vec env worker.

    Imports :mod:`dpf_gym` inside the worker process before ``gym.make`` so the ids are
    registered there too (a ``SubprocVecEnv`` worker started with ``forkserver`` or
    ``spawn`` does not inherit the parent's registry). With a tuple of ids, the worker plays
    them in turn (:class:`WorldCycle`, worker ``rank`` starting on id ``rank % n``), every
    episode seeded by :class:`TrainingSeeds` from the train split.
    """

    env_id: str | tuple[str, ...]
    env_kwargs: Mapping[str, Any]
    encoder: EncoderConfig
    base_seed: int = 0
    rank: int = 0
    n_envs: int = 1
    clearance_penalty: float = 0.0
    clearance_margin_cm: float = 5.0
    risk_penalty: float = 0.0
    risk_horizon_s: float = 3.0
    risk_margin_cm: float = 10.0
    monitor: bool = True

    def __call__(self) -> gym.Env:
        if isinstance(self.env_id, str):
            env = gym.make(self.env_id, **dict(self.env_kwargs))
        else:
            envs = [gym.make(env_id, **dict(self.env_kwargs)) for env_id in self.env_id]
            env = WorldCycle(envs, offset=self.rank)
        if self.clearance_penalty > 0:
            env = ClearanceShaping(env, self.clearance_penalty, self.clearance_margin_cm)
        if self.risk_penalty > 0:
            env = RiskShaping(env, self.risk_penalty, self.risk_horizon_s, self.risk_margin_cm)
        env = TrainingSeeds(env, self.base_seed, self.rank, self.n_envs)
        env = FlatObservation(env, ObservationEncoder(self.encoder))
        if self.monitor:
            from stable_baselines3.common.monitor import Monitor

            env = Monitor(env)
        return env
