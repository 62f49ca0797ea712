"""The configuration of a ``dpf-gym train`` run: its fields, hyperparameters and result.

:class:`TrainConfig` holds everything a run depends on (checked by
:func:`dpf_gym.rl.train_validation.validate_config`); :data:`DEFAULT_HYPERPARAMETERS` and
:func:`resolve_hyperparameters` give the algorithm's settings, read from a versioned file by
:func:`read_hyperparameter_file`.
"""

from __future__ import annotations

import dataclasses
import json
import shlex
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from dpf_gym.rl.evaluation import EvalResult

__all__ = [
    "ACTIVATIONS",
    "DEFAULT_HYPERPARAMETERS",
    "HYPERPARAMETER_FILE_FORMAT",
    "REWARD_KEYS",
    "VEC_ENVS",
    "TrainConfig",
    "TrainConfigError",
    "TrainResult",
    "read_hyperparameter_file",
    "resolve_hyperparameters",
]

#: per algorithm, the hyperparameters used unless ``algo_kwargs`` overrides them. Chosen for
#: long horizons (400-1500 steps per episode) on 2 CPU cores: small MLPs, gamma 0.995.
DEFAULT_HYPERPARAMETERS: dict[str, dict[str, Any]] = {
    "ppo": {
        "learning_rate": 3e-4,
        "n_steps": 1024,
        "batch_size": 256,
        "n_epochs": 10,
        "gamma": 0.995,
        "gae_lambda": 0.95,
        "clip_range": 0.2,
        "ent_coef": 0.0,
        "vf_coef": 0.5,
        "max_grad_norm": 0.5,
        "policy_kwargs": {"net_arch": [128, 128], "activation_fn": "tanh", "log_std_init": -0.5},
    },
    "sac": {
        "learning_rate": 3e-4,
        "buffer_size": 300_000,
        "batch_size": 256,
        "learning_starts": 5_000,
        "gamma": 0.995,
        "tau": 0.005,
        "train_freq": 1,
        "gradient_steps": 1,
        "policy_kwargs": {"net_arch": [256, 256], "activation_fn": "relu"},
    },
}

ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu")
VEC_ENVS = ("auto", "dummy", "subproc")


class TrainConfigError(ValueError):
    """A training configuration is invalid (raised before any work starts)."""


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Everything a training run depends on (saved as ``config.json``).

    Attributes:
        env_id: registered env id, e.g. ``"dpf_gym/Static300x150-v0"``.
        algo: ``"ppo"`` or ``"sac"``.
        total_timesteps: env steps to train, over all workers.
        n_envs: parallel training envs.
        seed: base seed: SB3/torch seed and first training episode seed.
        vec_env: ``"auto"`` (subprocess workers when ``n_envs > 1``), ``"dummy"``, ``"subproc"``.
        env_kwargs: ``gym.make`` overrides for training and evaluation (reward settings too).
        algo_kwargs: hyperparameter overrides over :data:`DEFAULT_HYPERPARAMETERS`.
        normalize_reward: wrap the training envs in ``VecNormalize(norm_obs=False)``.
        clearance_penalty: training-only shaping (:class:`~dpf_gym.rl.wrappers.ClearanceShaping`):
            penalty per step at contact distance; 0 disables it.
        clearance_margin_cm: gap below which the clearance penalty starts.
        risk_penalty: training-only shaping (:class:`~dpf_gym.rl.wrappers.RiskShaping`):
            penalty per step for a moving body predicted (constant velocities, the robot's
            current one) to pass within ``risk_margin_cm`` now; 0 disables it.
        risk_horizon_s: look-ahead of the risk prediction; a close approach due at the
            horizon costs nothing, one due now the full penalty.
        risk_margin_cm: surface gap at the closest approach below which it counts as risky.
        velocity_scale_cm_s: encoder velocity scale; None: the robot's maximum speed.
        encoder_version: observation encoding layout
            (:attr:`~dpf_gym.rl.encoder_config.EncoderConfig.version`): 1 (default), 2 (adds
            closest-approach features per tracked body) or 3 (map-general: robot-centred,
            with a local patch of the map prior; the policy is recorded as general).
        eval_freq: timesteps between selection evaluations; None: ``total_timesteps // 20``.
        eval_episodes: episodes per selection evaluation.
        final_eval_episodes: episodes of the reported evaluation.
        checkpoint_freq: timesteps between checkpoints; None: ``total_timesteps // 5``.
        torch_threads: torch intra-op threads (1 is fastest for small MLPs on shared cores).
        device: torch device.
        init_from: continue training a model written by ``dpf-gym train`` (its run folder or
            model zip): weights, optimiser state and reward statistics are loaded, timesteps
            count on from the model's, ``total_timesteps`` more are trained and the earlier
            learning curve heads the new one. ``algo``, ``env_id``, ``env_kwargs`` and the
            encoder must match the earlier run, except the reward terms of ``env_kwargs``
            (:data:`REWARD_KEYS`) and the training-only shaping (``clearance_*``, ``risk_*``),
            which may change between stages; ``algo_kwargs`` apply on top.
        hyperparams_file: a versioned hyperparameter file (:func:`read_hyperparameter_file`:
            ``{"format": 1, "algo": ..., "hyperparameters": {...}}``, the ``hyperparameters.json``
            every run writes), applied over the defaults; ``algo_kwargs`` apply on top.
        env_ids: train over several worlds (encoder version 3 only): every id, ``env_id``
            first. Each worker plays the ids in turn, episode by episode
            (:class:`~dpf_gym.rl.wrappers.WorldCycle`), seeded from the train split; the
            selection (tune split) and the reported evaluation (test split) play seed ``i``
            on id ``i % n``. Empty: ``env_id`` alone.
    """

    env_id: str
    algo: str = "ppo"
    total_timesteps: int = 200_000
    n_envs: int = 2
    seed: int = 0
    vec_env: str = "auto"
    env_kwargs: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    algo_kwargs: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    normalize_reward: bool = True
    clearance_penalty: float = 0.0
    clearance_margin_cm: float = 5.0
    risk_penalty: float = 0.0
    risk_horizon_s: float = 3.0
    risk_margin_cm: float = 10.0
    velocity_scale_cm_s: float | None = None
    encoder_version: int = 1
    eval_freq: int | None = None
    eval_episodes: int = 20
    final_eval_episodes: int = 100
    checkpoint_freq: int | None = None
    torch_threads: int = 1
    device: str = "cpu"
    init_from: str | None = None
    env_ids: tuple[str, ...] = ()
    hyperparams_file: str | None = None

    @property
    def training_env_ids(self) -> tuple[str, ...]:
        """The ids trained on: ``env_ids``, or ``(env_id,)``."""
        return tuple(self.env_ids) or (self.env_id,)

    @property
    def resolved_eval_freq(self) -> int:
        return int(self.eval_freq or max(self.total_timesteps // 20, 1))

    @property
    def resolved_checkpoint_freq(self) -> int:
        return int(self.checkpoint_freq or max(self.total_timesteps // 5, 1))

    @property
    def resolved_vec_env(self) -> str:
        if self.vec_env == "auto":
            return "subproc" if self.n_envs > 1 else "dummy"
        return self.vec_env

    def command_line(self) -> str:
        """An equivalent ``dpf-gym train`` command (for the record)."""
        parts = [
            "dpf-gym",
            "train",
        ]
        for env_id in self.training_env_ids:
            parts += ["--env", env_id]
        parts += [
            "--algo",
            self.algo,
            "--timesteps",
            str(self.total_timesteps),
            "--n-envs",
            str(self.n_envs),
            "--seed",
            str(self.seed),
        ]
        if self.vec_env != "auto":
            parts += ["--vec-env", self.vec_env]
        if self.env_kwargs:
            parts += ["--env-kwargs", json.dumps(dict(self.env_kwargs), sort_keys=True)]
        if self.hyperparams_file is not None:
            parts += ["--hyperparams", str(self.hyperparams_file)]
        if self.algo_kwargs:
            parts += ["--algo-kwargs", json.dumps(dict(self.algo_kwargs), sort_keys=True)]
        if not self.normalize_reward:
            parts.append("--no-normalize-reward")
        if self.clearance_penalty:
            parts += ["--clearance-penalty", repr(self.clearance_penalty)]
            parts += ["--clearance-margin-cm", repr(self.clearance_margin_cm)]
        if self.risk_penalty:
            parts += ["--risk-penalty", repr(self.risk_penalty)]
            parts += ["--risk-horizon-s", repr(self.risk_horizon_s)]
            parts += ["--risk-margin-cm", repr(self.risk_margin_cm)]
        if self.encoder_version != 1:
            parts += ["--encoder-version", str(self.encoder_version)]
        if self.eval_freq is not None:
            parts += ["--eval-freq", str(self.eval_freq)]
        if self.eval_episodes != 20:
            parts += ["--eval-episodes", str(self.eval_episodes)]
        if self.final_eval_episodes != 100:
            parts += ["--final-eval-episodes", str(self.final_eval_episodes)]
        if self.checkpoint_freq is not None:
            parts += ["--checkpoint-freq", str(self.checkpoint_freq)]
        if self.init_from is not None:
            parts += ["--init-from", str(self.init_from)]
        return shlex.join(parts)


@dataclasses.dataclass(frozen=True)
class TrainResult:
    """What :func:`train` produced."""

    out_dir: Path
    model_path: Path
    config_path: Path
    final_eval: EvalResult
    training_wall_time_s: float
    selected_timesteps: int


def resolve_hyperparameters(
    algo: str, overrides: Mapping[str, Any], *more: Mapping[str, Any]
) -> dict[str, Any]:
    """Defaults of ``algo`` updated by ``overrides``, then by each of ``more``
    (``policy_kwargs`` merged key by key)."""
    resolved = json.loads(json.dumps(DEFAULT_HYPERPARAMETERS[algo]))  # deep copy
    for layer in (overrides, *more):
        for key, value in layer.items():
            if key == "policy_kwargs" and isinstance(value, Mapping):
                resolved["policy_kwargs"].update(value)
            else:
                resolved[key] = value
    return resolved


#: format of the versioned hyperparameter file (``hyperparameters.json`` of a run)
HYPERPARAMETER_FILE_FORMAT = 1


def read_hyperparameter_file(path: str | Path, algo: str) -> dict[str, Any]:
    """The hyperparameters of a versioned file ``{"format": 1, "algo": ALGO,
    "hyperparameters": {...}}`` (what every run writes as ``hyperparameters.json``).

    Raises:
        TrainConfigError: unreadable, not that layout, another format or another algorithm.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise TrainConfigError(f"--hyperparams {path}: not a readable JSON file: {error}") from None
    if not isinstance(data, dict) or not isinstance(data.get("hyperparameters"), dict):
        raise TrainConfigError(
            f'--hyperparams {path}: expected {{"format": {HYPERPARAMETER_FILE_FORMAT}, '
            '"algo": ..., "hyperparameters": {...}}'
        )
    if data.get("format") != HYPERPARAMETER_FILE_FORMAT:
        raise TrainConfigError(
            f"--hyperparams {path}: format {data.get('format')!r}; this version reads format "
            f"{HYPERPARAMETER_FILE_FORMAT}"
        )
    if data.get("algo") != algo:
        raise TrainConfigError(
            f"--hyperparams {path} holds {data.get('algo')!r} hyperparameters; this run trains "
            f"{algo!r}"
        )
    return dict(data["hyperparameters"])


#: the env options that only shape the reward (:class:`dpf_gym.config.RewardConfig`)
REWARD_KEYS = ("progress_per_cm", "goal_bonus", "collision_penalty", "time_penalty_per_s")
