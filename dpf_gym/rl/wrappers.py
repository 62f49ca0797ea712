"""Observation encoding and env construction for RL training and inference.

No stable-baselines3 or torch here: the encoder is plain numpy, so :class:`RLAgent
<dpf_gym.agents.rl_agent.RLAgent>` applies exactly the transform used in training from the
observation alone, and this module imports without the ``rl`` extra.

## The encoded observation (:class:`ObservationEncoder`)

The env's ``Dict`` observation (cm, cm/s, world frame) becomes one float32 vector, every
entry scaled to roughly unit range by constants fixed at training time and saved in the
run's ``config.json`` (so inference uses the training scales, not the new env's):

| slice | size | encoding |
|---|---|---|
| position | 2 | ``2 * position / map_size - 1``: in [-1, 1]; on a fixed map this is what lets an MLP learn the map's static cost-to-go |
| goal, relative | 2 | ``(goal - position) / max(map_size)`` |
| goal direction | 2 | unit vector from robot to goal (zero at the goal) |
| goal distance | 1 | ``|goal - position| / max(map_size)`` |
| velocity | 2 | ``velocity / velocity_scale_cm_s`` (the robot's maximum speed) |
| lidar | n_beams | ``range / lidar_range_cm``: in [0, 1], 1 = nothing in range |
| obstacles, relative position | 2 k | ``rel_pos / obstacle_range_cm``, zero in padding rows |
| obstacles, velocity | 2 k | ``velocity / velocity_scale_cm_s``, zero in padding rows |
| obstacles, radius | k | ``radius / obstacle_range_cm``, zero in padding rows |
| obstacles, mask | k | 1 for a tracked body, 0 for padding |

| closest approach (version 2 only) | 6 k | per tracked body, for three robot velocities (its current velocity; full speed straight at the goal; standing still): ``tau = clip(t_cpa, 0, H) / H`` and ``gap = clip((d(t) - radius) / obstacle_range_cm, -1, 1)`` at ``t = clip(t_cpa, 0, H)``, where ``t_cpa`` is the time of closest approach of the body moving at constant relative velocity and ``H = cpa_horizon_s``; padding rows read ``tau = 1, gap = 1`` (no threat) |

(k = ``max_tracked``.) ``EncoderConfig.version`` selects the layout: 1 (the default, and what a
configuration without ``version`` means) is the table without the closest-approach rows; 2
appends them. The vector is clipped to [-:data:`FEATURE_BOUND`, +FEATURE_BOUND].
No frame stacking: the observation already carries the robot's and every tracked body's
velocity, which is what a stack of frames would let the policy infer.

## Seeds: training and evaluation ranges are disjoint

* Training: the ``k``-th episode of vec-env worker ``r`` resets with seed
  ``(S + r + k * n_envs) mod TRAIN_SEED_END`` where ``S`` is ``--seed``
  (:class:`TrainingSeeds`). Every training seed is below :data:`TRAIN_SEED_END`.
* Model selection during training (the evaluation callback): seeds
  ``EVAL_SEED_START + i``.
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
from gymnasium import spaces

from dpf_gym.seeds import SPLITS

__all__ = [
    "EVAL_SEED_START",
    "FEATURE_BOUND",
    "ClearanceShaping",
    "REPORT_SEED_START",
    "TRAIN_SEED_END",
    "EncoderConfig",
    "EnvFactory",
    "FlatObservation",
    "ObservationEncoder",
    "TrainingSeeds",
    "observation_signature",
]

#: training episode seeds lie in [0, TRAIN_SEED_END): the ``train`` split
TRAIN_SEED_END = SPLITS["train"].stop
#: evaluation seeds used for model selection during training: EVAL_SEED_START + i (``tune``)
EVAL_SEED_START = SPLITS["tune"].start
#: evaluation seeds used for the reported success rate: REPORT_SEED_START + i (``test``)
REPORT_SEED_START = SPLITS["test"].start
#: every encoded feature is clipped to [-FEATURE_BOUND, FEATURE_BOUND]
FEATURE_BOUND = 5.0

#: encoder layouts (:attr:`EncoderConfig.version`)
ENCODER_VERSIONS = (1, 2)
#: version 2: default horizon (s) capping the time to closest approach
DEFAULT_CPA_HORIZON_S = 20.0

#: the keys of the dpf_gym observation Dict, in encoding order
OBSERVATION_KEYS = (
    "position",
    "velocity",
    "goal",
    "lidar",
    "obstacles_rel_pos",
    "obstacles_vel",
    "obstacles_radius",
    "obstacles_mask",
)


def observation_signature(observation_space: spaces.Space) -> dict[str, list[int]]:
    """The shapes of a dpf_gym observation Dict, as plain lists (JSON-friendly).

    Raises:
        ValueError: if the space is not a dpf_gym observation Dict.
    """
    if not isinstance(observation_space, spaces.Dict):
        raise ValueError(
            f"expected the dpf_gym Dict observation space, got {type(observation_space).__name__}"
        )
    missing = [key for key in OBSERVATION_KEYS if key not in observation_space.spaces]
    if missing:
        raise ValueError(
            f"observation space lacks the dpf_gym keys {missing}; it has "
            f"{sorted(observation_space.spaces)}"
        )
    return {key: list(observation_space[key].shape) for key in OBSERVATION_KEYS}


@dataclasses.dataclass(frozen=True)
class EncoderConfig:
    """The constants of the observation encoding (saved with every trained model).

    Attributes:
        map_width_cm: map width used to scale positions.
        map_height_cm: map height used to scale positions.
        lidar_range_cm: lidar cap; ranges are divided by it.
        obstacle_range_cm: scale of tracked-body positions and radii.
        velocity_scale_cm_s: scale of robot and body velocities (the robot's maximum speed).
        n_beams: lidar beams the encoder expects.
        max_tracked: tracked-body rows the encoder expects.
        version: encoding layout: 1 (default; older configurations have no ``version``
            field and mean 1) or 2 (adds the closest-approach features per tracked body).
        cpa_horizon_s: version 2: horizon that caps the time to closest approach.
    """

    map_width_cm: float
    map_height_cm: float
    lidar_range_cm: float
    obstacle_range_cm: float
    velocity_scale_cm_s: float
    n_beams: int
    max_tracked: int
    version: int = 1
    cpa_horizon_s: float = DEFAULT_CPA_HORIZON_S

    def __post_init__(self) -> None:
        for name in (
            "map_width_cm",
            "map_height_cm",
            "lidar_range_cm",
            "obstacle_range_cm",
            "velocity_scale_cm_s",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"EncoderConfig.{name}={value!r}: must be a finite number > 0")
        for name in ("n_beams", "max_tracked"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 0):
                raise ValueError(f"EncoderConfig.{name}={value!r}: must be an integer >= 0")
        if self.version not in ENCODER_VERSIONS:
            raise ValueError(
                f"EncoderConfig.version={self.version!r}: valid versions {list(ENCODER_VERSIONS)}"
            )
        value = self.cpa_horizon_s
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"EncoderConfig.cpa_horizon_s={value!r}: must be a finite number > 0")

    @classmethod
    def from_space(
        cls, observation_space: spaces.Dict, velocity_scale_cm_s: float = 8.0, version: int = 1
    ) -> EncoderConfig:
        """Scales read from an env's observation space (map size, lidar range, sizes)."""
        signature = observation_signature(observation_space)
        position_high = np.asarray(observation_space["position"].high, dtype=np.float64)
        lidar_range = float(np.max(observation_space["lidar"].high))
        return cls(
            map_width_cm=float(position_high[0]),
            map_height_cm=float(position_high[1]),
            lidar_range_cm=lidar_range,
            obstacle_range_cm=lidar_range,
            velocity_scale_cm_s=float(velocity_scale_cm_s),
            n_beams=int(signature["lidar"][0]),
            max_tracked=int(signature["obstacles_mask"][0]),
            version=int(version),
        )

    def to_dict(self) -> dict[str, Any]:
        """The fields as a dict; a version-1 encoder writes exactly the pre-version fields."""
        data = dataclasses.asdict(self)
        if self.version == 1:
            del data["version"], data["cpa_horizon_s"]
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EncoderConfig:
        valid = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - valid)
        if unknown:
            raise ValueError(f"unknown encoder fields {unknown}; valid fields: {sorted(valid)}")
        return cls(**data)


class ObservationEncoder:
    """Dict observation -> flat float32 vector (see the module docstring for the layout)."""

    def __init__(self, config: EncoderConfig) -> None:
        self.config = config
        self.size = 9 + config.n_beams + 6 * config.max_tracked
        if config.version >= 2:
            self.size += 6 * config.max_tracked
        self.observation_space = spaces.Box(
            -FEATURE_BOUND, FEATURE_BOUND, (self.size,), dtype=np.float32
        )
        self._map_size = np.array([config.map_width_cm, config.map_height_cm], np.float64)
        self._distance_scale = float(max(config.map_width_cm, config.map_height_cm))

    def check_space(self, observation_space: spaces.Space) -> None:
        """Raise ValueError if ``observation_space`` does not have the shapes encoded here."""
        signature = observation_signature(observation_space)
        k = self.config.max_tracked
        expected = {
            "position": [2],
            "velocity": [2],
            "goal": [2],
            "lidar": [self.config.n_beams],
            "obstacles_rel_pos": [k, 2],
            "obstacles_vel": [k, 2],
            "obstacles_radius": [k],
            "obstacles_mask": [k],
        }
        wrong = [
            f"{key} {tuple(signature[key])} (encoder expects {tuple(shape)})"
            for key, shape in expected.items()
            if signature[key] != shape
        ]
        if wrong:
            raise ValueError("observation shapes do not match the encoder: " + "; ".join(wrong))

    def encode(self, observation: Mapping[str, np.ndarray]) -> np.ndarray:
        """Encode one observation (a dpf_gym Dict observation) into the flat vector."""
        cfg = self.config
        position = np.asarray(observation["position"], dtype=np.float64)
        goal = np.asarray(observation["goal"], dtype=np.float64)
        to_goal = goal - position
        goal_distance = float(math.hypot(to_goal[0], to_goal[1]))
        direction = to_goal / goal_distance if goal_distance > 1e-9 else np.zeros(2)
        mask = np.asarray(observation["obstacles_mask"], dtype=np.float64)
        rows = mask[:, None]
        parts = [
            2.0 * position / self._map_size - 1.0,
            to_goal / self._distance_scale,
            direction,
            [goal_distance / self._distance_scale],
            np.asarray(observation["velocity"], dtype=np.float64) / cfg.velocity_scale_cm_s,
            np.asarray(observation["lidar"], dtype=np.float64) / cfg.lidar_range_cm,
            (np.asarray(observation["obstacles_rel_pos"], dtype=np.float64) * rows).ravel()
            / cfg.obstacle_range_cm,
            (np.asarray(observation["obstacles_vel"], dtype=np.float64) * rows).ravel()
            / cfg.velocity_scale_cm_s,
            np.asarray(observation["obstacles_radius"], dtype=np.float64)
            * mask
            / cfg.obstacle_range_cm,
            mask,
        ]
        if cfg.version >= 2:
            parts.append(self.closest_approach(observation, direction))
        vector = np.concatenate([np.ravel(part) for part in parts])
        return np.clip(vector, -FEATURE_BOUND, FEATURE_BOUND).astype(np.float32)

    def closest_approach(
        self, observation: Mapping[str, np.ndarray], goal_direction: np.ndarray | None = None
    ) -> np.ndarray:
        """Version-2 features: ``(max_tracked, 3, 2)`` array of ``(tau, gap)`` per tracked body
        and robot velocity (current; full speed towards the goal; zero), flattened.

        The body keeps its velocity and the robot the hypothesised one; with ``p`` the relative
        position and ``w`` the relative velocity (body minus robot), the closest approach is at
        ``t = clip(-p.w / |w|^2, 0, H)`` (0 when ``|w|`` is ~0) with centre distance ``|p + w t|``.
        """
        cfg = self.config
        horizon = float(cfg.cpa_horizon_s)
        mask = np.asarray(observation["obstacles_mask"], dtype=np.float64) > 0.5
        rel = np.asarray(observation["obstacles_rel_pos"], dtype=np.float64)
        body_vel = np.asarray(observation["obstacles_vel"], dtype=np.float64)
        radius = np.asarray(observation["obstacles_radius"], dtype=np.float64)
        if goal_direction is None:
            to_goal = np.asarray(observation["goal"], np.float64) - np.asarray(
                observation["position"], np.float64
            )
            norm = float(math.hypot(to_goal[0], to_goal[1]))
            goal_direction = to_goal / norm if norm > 1e-9 else np.zeros(2)
        robot_velocities = np.stack(
            [
                np.asarray(observation["velocity"], dtype=np.float64),
                np.asarray(goal_direction, dtype=np.float64) * cfg.velocity_scale_cm_s,
                np.zeros(2),
            ]
        )  # (3, 2)
        w = body_vel[:, None, :] - robot_velocities[None, :, :]  # (k, 3, 2)
        p = rel[:, None, :]  # (k, 1, 2)
        ww = np.sum(w * w, axis=-1)
        pw = np.sum(p * w, axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(ww > 1e-9, -pw / np.where(ww > 1e-9, ww, 1.0), 0.0)
        t = np.clip(t, 0.0, horizon)
        closest = p + w * t[..., None]
        distance = np.sqrt(np.sum(closest * closest, axis=-1))
        gap = np.clip((distance - radius[:, None]) / cfg.obstacle_range_cm, -1.0, 1.0)
        tau = t / horizon
        features = np.stack([tau, gap], axis=-1)  # (k, 3, 2)
        features[~mask] = 1.0
        return features.ravel()


class FlatObservation(gym.ObservationWrapper):
    """Gymnasium wrapper applying :class:`ObservationEncoder` to every observation."""

    def __init__(self, env: gym.Env, encoder: ObservationEncoder) -> None:
        super().__init__(env)
        encoder.check_space(env.observation_space)
        self.encoder = encoder
        self.observation_space = encoder.observation_space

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


class ClearanceShaping(gym.Wrapper):
    """Training-only reward term: a penalty for passing close to any obstacle.

    Per step, ``-penalty * clip((margin_cm - gap_cm) / margin_cm, 0, 1)`` where ``gap_cm`` is
    the shortest lidar range minus the robot radius (lidar sees static blocks, walls and
    moving bodies). It is added to the env reward and reported as
    ``info["reward_terms"]["clearance"]``. Inference never sees rewards, so the RL agent needs
    nothing of it; it only teaches the policy to keep a margin instead of cutting corners.
    """

    def __init__(self, env: gym.Env, penalty: float, margin_cm: float) -> None:
        super().__init__(env)
        if penalty < 0 or margin_cm <= 0:
            raise ValueError(
                f"clearance shaping needs penalty >= 0 and margin_cm > 0, got {penalty}, "
                f"{margin_cm}"
            )
        self.penalty = float(penalty)
        self.margin_cm = float(margin_cm)
        self._radius_cm = 0.0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        observation, info = self.env.reset(seed=seed, options=options)
        self._radius_cm = float(info["map_prior"]["robot_radius_cm"])
        return observation, info

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        gap_cm = float(np.min(observation["lidar"])) - self._radius_cm
        term = -self.penalty * min(max((self.margin_cm - gap_cm) / self.margin_cm, 0.0), 1.0)
        info = dict(info)
        info["reward_terms"] = {**info.get("reward_terms", {}), "clearance": term}
        return observation, reward + term, terminated, truncated, info


@dataclasses.dataclass(frozen=True, eq=False)
class EnvFactory:
    """Picklable env constructor for a vec env worker.

    Imports :mod:`dpf_gym` inside the worker process before ``gym.make`` so the ids are
    registered there too (a ``SubprocVecEnv`` worker started with ``forkserver`` or
    ``spawn`` does not inherit the parent's registry).
    """

    env_id: str
    env_kwargs: Mapping[str, Any]
    encoder: EncoderConfig
    base_seed: int = 0
    rank: int = 0
    n_envs: int = 1
    clearance_penalty: float = 0.0
    clearance_margin_cm: float = 5.0
    monitor: bool = True

    def __call__(self) -> gym.Env:
        import dpf_gym  # noqa: F401  (registers the env ids in this process)

        env = gym.make(self.env_id, **dict(self.env_kwargs))
        if self.clearance_penalty > 0:
            env = ClearanceShaping(env, self.clearance_penalty, self.clearance_margin_cm)
        env = TrainingSeeds(env, self.base_seed, self.rank, self.n_envs)
        env = FlatObservation(env, ObservationEncoder(self.encoder))
        if self.monitor:
            from stable_baselines3.common.monitor import Monitor

            env = Monitor(env)
        return env
