"""Train PPO or SAC baselines on a dpf_gym env (``dpf-gym train``).

:func:`train` validates a :class:`TrainConfig` before any work starts, then:

1. builds ``n_envs`` training envs, each made by id inside its own worker
   (:class:`~dpf_gym.rl.wrappers.EnvFactory`: ``SubprocVecEnv``, or ``DummyVecEnv`` when
   ``n_envs == 1`` or ``vec_env="dummy"``), wrapped in :class:`~dpf_gym.rl.wrappers.TrainingSeeds`
   (training seeds below ``TRAIN_SEED_END``) and the flat observation encoder;
2. optionally normalises rewards with ``VecNormalize`` (observations are scaled by the encoder's
   fixed constants instead of running statistics, so inference needs no statistics file);
3. learns with a progress bar, a seeded evaluation every ``eval_freq`` timesteps on the
   selection seeds (``EVAL_SEED_START + i``) that keeps the best model, checkpoints every
   ``checkpoint_freq`` timesteps, and TensorBoard logs when ``tensorboard`` is installed;
4. writes ``DIR/model.zip`` (the selected model: best selection evaluation),
   ``DIR/final_model.zip``, ``DIR/vecnormalize.pkl`` (if rewards were normalised),
   ``DIR/learning_curve.json`` (+ ``.png``), ``DIR/hyperparameters.json`` (the resolved
   hyperparameters as a versioned file, read back by ``--hyperparams``) and
   ``DIR/config.json`` (the exact configuration, the resolved hyperparameters, library
   versions, wall time and results);
5. reloads ``DIR/model.zip`` the way the RL agent does and reports its success rate on
   ``final_eval_episodes`` report seeds (``REPORT_SEED_START + i``), disjoint from the
   training and selection seeds.

Reward settings are env overrides (``env_kwargs``, e.g. ``{"progress_per_cm": 0.2}``), saved
in the configuration; the evaluation plays the env with the same overrides.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import numbers
import platform
import shlex
import shutil
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

from dpf_gym.rl.evaluation import EvalResult, evaluate_over_envs
from dpf_gym.rl.policy import (
    ALGORITHMS,
    algorithm_class,
    companion_path,
    load_policy,
    require_sb3,
)
from dpf_gym.rl.wrappers import (
    ENCODER_VERSIONS,
    EVAL_SEED_START,
    REPORT_SEED_START,
    TRAIN_SEED_END,
    EncoderConfig,
    EnvFactory,
    ObservationEncoder,
    observation_signature,
)

__all__ = [
    "DEFAULT_HYPERPARAMETERS",
    "TrainConfig",
    "TrainConfigError",
    "TrainResult",
    "export_policy",
    "read_hyperparameter_file",
    "resolve_hyperparameters",
    "train",
    "validate_config",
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

_ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu")
_VEC_ENVS = ("auto", "dummy", "subproc")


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
            (:attr:`~dpf_gym.rl.wrappers.EncoderConfig.version`): 1 (default), 2 (adds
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


def _positive_int(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value <= 0:
        raise TrainConfigError(f"{name} must be a positive integer, got {value!r}")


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


class ValidatedConfig(NamedTuple):
    """What :func:`validate_config` learnt from the env and the algorithm."""

    observation_space: Any
    max_speed_cm_s: float
    hyperparameters: dict[str, Any]
    robot: dict[str, float] | None = None


def validate_config(config: TrainConfig) -> ValidatedConfig:
    """Check a configuration before training (makes the env once, trains nothing).

    Raises:
        TrainConfigError: naming the bad field and what is allowed.
        ImportError: stable-baselines3 is missing.
    """
    import gymnasium as gym
    from gymnasium.envs.registration import registry

    import dpf_gym

    if config.algo not in ALGORITHMS:
        raise TrainConfigError(
            f"unknown algorithm {config.algo!r}; valid algorithms: {sorted(ALGORITHMS)}"
        )
    env_ids = config.training_env_ids
    for env_id in env_ids:
        if env_id not in registry:
            hint = (
                " (`dpf-gym train` takes registered ids; give the options with --env-kwargs)"
                if ":" in env_id
                else ""
            )
            raise TrainConfigError(
                f"unknown env id {env_id!r}{hint}; dpf_gym ids: {sorted(dpf_gym.ENV_IDS)}"
            )
    if config.env_ids:
        if env_ids[0] != config.env_id:
            raise TrainConfigError(
                f"env_ids {list(env_ids)} must start with env_id {config.env_id!r}"
            )
        if len(set(env_ids)) != len(env_ids):
            raise TrainConfigError(f"env ids repeat: {list(env_ids)}; give each --env once")
    if len(env_ids) > 1 and config.encoder_version < 3:
        raise TrainConfigError(
            f"training on several env ids ({', '.join(env_ids)}) needs the map-general "
            f"encoder: pass --encoder-version 3 or 4 (got {config.encoder_version}); versions 1 "
            "and 2 scale positions by one map's size"
        )
    _positive_int("total_timesteps (--timesteps)", config.total_timesteps)
    _positive_int("n_envs (--n-envs)", config.n_envs)
    _positive_int("eval_episodes (--eval-episodes)", config.eval_episodes)
    _positive_int("final_eval_episodes (--final-eval-episodes)", config.final_eval_episodes)
    _positive_int("torch_threads", config.torch_threads)
    for name in ("eval_freq", "checkpoint_freq"):
        if getattr(config, name) is not None:
            _positive_int(name, getattr(config, name))
    if isinstance(config.seed, bool) or not isinstance(config.seed, numbers.Integral):
        raise TrainConfigError(f"seed must be an integer, got {config.seed!r}")
    if not 0 <= config.seed < TRAIN_SEED_END:
        raise TrainConfigError(
            f"seed {config.seed} is outside the training seed range [0, {TRAIN_SEED_END}); "
            f"seeds from {EVAL_SEED_START} on are reserved for evaluation"
        )
    for name in ("clearance_penalty", "clearance_margin_cm"):
        value = getattr(config, name)
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not value >= 0:
            raise TrainConfigError(f"{name} must be a number >= 0, got {value!r}")
    if config.clearance_margin_cm <= 0:
        raise TrainConfigError(
            f"clearance_margin_cm must be > 0, got {config.clearance_margin_cm!r}"
        )
    for name, flag, bound in (
        ("risk_penalty", "--risk-penalty", ">= 0"),
        ("risk_horizon_s", "--risk-horizon-s", "> 0"),
        ("risk_margin_cm", "--risk-margin-cm", ">= 0"),
    ):
        value = getattr(config, name)
        if (
            isinstance(value, bool)
            or not isinstance(value, numbers.Real)
            or not math.isfinite(value)
            or not (value > 0 if bound == "> 0" else value >= 0)
        ):
            raise TrainConfigError(
                f"{name} ({flag}) must be a finite number {bound}, got {value!r}"
            )
    if config.encoder_version not in ENCODER_VERSIONS:
        raise TrainConfigError(
            f"encoder_version={config.encoder_version!r}; valid: "
            f"{[v for v in ENCODER_VERSIONS if v < 5]} (5: `dpf-gym imitate` only)"
        )
    if config.encoder_version >= 5:
        raise TrainConfigError(
            f"encoder_version={config.encoder_version}: version 5's policy outputs a "
            "correction to the route, which `dpf-gym train` (PPO) does not decode; train it "
            "with `dpf-gym imitate --encoder-version 5`, or pass --encoder-version 4"
        )
    if config.vec_env not in _VEC_ENVS:
        raise TrainConfigError(f"vec_env={config.vec_env!r}; valid: {list(_VEC_ENVS)}")
    from_file = (
        read_hyperparameter_file(config.hyperparams_file, config.algo)
        if config.hyperparams_file is not None
        else {}
    )
    hyper = resolve_hyperparameters(config.algo, from_file, config.algo_kwargs)
    activation = hyper.get("policy_kwargs", {}).get("activation_fn")
    if activation is not None and activation not in _ACTIVATIONS:
        raise TrainConfigError(
            f"policy_kwargs.activation_fn={activation!r}; valid: {list(_ACTIVATIONS)}"
        )
    require_sb3()
    cls = algorithm_class(config.algo)
    import inspect

    valid = set(inspect.signature(cls.__init__).parameters) - {"self", "policy", "env"}
    unknown = sorted(set(hyper) - valid)
    if unknown:
        raise TrainConfigError(
            f"unknown {config.algo} hyperparameter(s) {unknown} in algo_kwargs; valid: "
            f"{sorted(valid)}"
        )
    if config.init_from is not None:
        _check_init_from(config)
    from dpf_gym.envs.dynamic_grid_env import DynamicGridEnv

    found = []
    for env_id in env_ids:
        try:
            probe = gym.make(env_id, **dict(config.env_kwargs))
        except (TypeError, ValueError) as error:
            raise TrainConfigError(
                f"env_kwargs {dict(config.env_kwargs)} rejected by {env_id!r}: {error}"
            ) from error
        try:
            if not isinstance(probe.unwrapped, DynamicGridEnv):
                raise TrainConfigError(
                    f"env id {env_id!r} is not a dpf_gym env (it makes "
                    f"{type(probe.unwrapped).__name__}); dpf_gym ids: {sorted(dpf_gym.ENV_IDS)}"
                )
            found.append(
                (
                    env_id,
                    probe.observation_space,
                    float(probe.unwrapped.config.robot.max_speed_cm_s),
                    probe.unwrapped.robot_facts(),
                )
            )
        finally:
            probe.close()
    first_id, observation_space, max_speed, robot = found[0]
    for env_id, space, _, _ in found[1:]:
        if observation_signature(space) != observation_signature(observation_space):
            raise TrainConfigError(
                f"env ids {first_id!r} and {env_id!r} have different observation shapes "
                f"({observation_signature(observation_space)} vs {observation_signature(space)});"
                " one policy needs the same sensor settings in every world (n_beams, max_tracked)"
            )
    return ValidatedConfig(observation_space, max_speed, hyper, robot)


def _init_model_path(init_from: str | Path) -> Path:
    path = Path(init_from)
    return path / "model.zip" if path.is_dir() else path


def _check_init_from(config: TrainConfig) -> dict[str, Any]:
    """The earlier run's configuration, after checking it can be continued by ``config``."""
    from dpf_gym.rl.policy import _read_config

    model_path = _init_model_path(config.init_from)
    if not model_path.is_file():
        raise TrainConfigError(f"init_from: model file {model_path} does not exist")
    try:
        previous, _ = _read_config(model_path)
    except ValueError as error:
        raise TrainConfigError(f"init_from: {error}") from error
    if tuple(previous.get("env_ids", ())) != tuple(config.env_ids):
        raise TrainConfigError(
            f"init_from: {model_path} was trained on env ids {previous.get('env_ids')}, "
            f"this run has {list(config.env_ids)}; pass the same --env list"
        )
    for name in ("algo", "env_id"):
        if previous[name] != getattr(config, name):
            raise TrainConfigError(
                f"init_from: {model_path} was trained with {name}={previous[name]!r}, "
                f"this run has {name}={getattr(config, name)!r}"
            )
    # reward terms may change between stages (a reward curriculum: the configuration keeps
    # every stage's in its init_from chain), and so may the shaping terms (clearance_*,
    # risk_*: TrainConfig fields, never compared here); anything else changes what the
    # policy sees
    before = {k: v for k, v in previous.get("env_kwargs", {}).items() if k not in REWARD_KEYS}
    now = {k: v for k, v in config.env_kwargs.items() if k not in REWARD_KEYS}
    if before != now:
        raise TrainConfigError(
            f"init_from: {model_path} was trained with env_kwargs {previous.get('env_kwargs')}, "
            f"this run has {dict(config.env_kwargs)}; only the reward terms "
            f"({', '.join(REWARD_KEYS)}) may differ: pass the same other --env-kwargs"
        )
    return previous


#: the env options that only shape the reward (:class:`dpf_gym.config.RewardConfig`)
REWARD_KEYS = ("progress_per_cm", "goal_bonus", "collision_penalty", "time_penalty_per_s")


def _versions() -> dict[str, str]:
    import gymnasium
    import numpy
    import stable_baselines3
    import torch

    import dpf_gym

    return {
        "python": platform.python_version(),
        "dpf_gym": dpf_gym.__version__,
        "gymnasium": gymnasium.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "numpy": numpy.__version__,
    }


def provenance() -> dict[str, Any]:
    """What a run record says about where it ran: library ``versions`` and the ``machine``."""
    return {
        "versions": _versions(),
        "machine": {"platform": platform.platform(), "cpu_count": _cpu_count()},
    }


def _sb3_kwargs(hyper: Mapping[str, Any]) -> dict[str, Any]:
    """JSON hyperparameters -> SB3 constructor arguments (activation name -> class)."""
    import torch

    kwargs = dict(hyper)
    policy_kwargs = dict(kwargs.pop("policy_kwargs", {}))
    activation = policy_kwargs.pop("activation_fn", None)
    if activation is not None:
        policy_kwargs["activation_fn"] = {
            "tanh": torch.nn.Tanh,
            "relu": torch.nn.ReLU,
            "elu": torch.nn.ELU,
            "leaky_relu": torch.nn.LeakyReLU,
        }[activation]
    kwargs["policy_kwargs"] = policy_kwargs
    return kwargs


def _world_of(config: TrainConfig, env_id: str | None = None) -> dict[str, Any]:
    """The fingerprint of the world ``config`` trains in (see :func:`world_fingerprint`)."""
    return world_of_env(env_id or config.env_id, config.env_kwargs)


def world_of_env(env_id: str, env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """The fingerprint of ``env_id``'s world made with ``env_kwargs`` (its reset at the first
    tune seed; see :func:`world_fingerprint`)."""
    from dpf_gym.evaluation.env_specs import make_env
    from dpf_gym.rl.policy import world_fingerprint

    env = make_env(env_id, **dict(env_kwargs))
    try:
        _, info = env.reset(seed=EVAL_SEED_START)
        varies = env.unwrapped.config.world.random is not None
        return world_fingerprint(info["map_prior"], layout_varies=varies)
    finally:
        env.close()


#: files whose presence means a folder holds a ``dpf-gym train`` run
RUN_FILES: tuple[str, ...] = ("config.json", "model.zip", "final_model.zip")


def check_out_dir(out_dir: str | Path, config: TrainConfig, overwrite: bool = False) -> Path:
    """Create ``out_dir``, refusing one that holds an earlier run.

    An earlier run is kept unless ``overwrite`` is set or ``config.init_from`` continues
    that very run (``dpf-gym train --resume``).

    Raises:
        TrainConfigError: the folder holds a run; the message says which options proceed.
        OutputPathError: the folder cannot be created or written.
    """
    from dpf_gym.outputs import prepare_folder

    out_dir = Path(out_dir)
    present = [name for name in RUN_FILES if (out_dir / name).exists()]
    if present and not overwrite:
        resuming = config.init_from is not None and (
            _init_model_path(config.init_from).resolve().parent == out_dir.resolve()
        )
        if not resuming:
            raise TrainConfigError(
                f"--out {out_dir} holds an earlier run ({', '.join(present)}); pass --resume "
                "to continue it, --overwrite to replace it, or choose another --out"
            )
    return prepare_folder(out_dir, "--out")


def train(
    config: TrainConfig,
    out_dir: str | Path,
    progress_bar: bool = True,
    verbose: int = 1,
    overwrite: bool = False,
) -> TrainResult:
    """Train, select, save and evaluate one policy (see the module docstring).

    Args:
        overwrite: replace a run already in ``out_dir`` (refused otherwise, unless
            ``config.init_from`` continues that run).

    Raises:
        TrainConfigError: invalid configuration, or ``out_dir`` holds a run (before any
            work starts).
        ImportError: stable-baselines3 is not installed.
    """
    observation_space, max_speed, hyper, robot = validate_config(config)
    env_ids = config.training_env_ids
    general = config.encoder_version >= 3
    out_dir = check_out_dir(out_dir, config, overwrite)
    # read before config.json is rewritten: a resumed run's own record is the earlier one
    previous = _check_init_from(config) if config.init_from is not None else {}

    import torch
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    from dpf_gym.rl.callbacks import SeededEvalCallback

    encoder_config = EncoderConfig.from_space(
        observation_space,
        velocity_scale_cm_s=config.velocity_scale_cm_s or max_speed,
        version=config.encoder_version,
        robot=robot,
    )
    encoder = ObservationEncoder(encoder_config)
    selection_seeds = [EVAL_SEED_START + i for i in range(config.eval_episodes)]
    report_seeds = [REPORT_SEED_START + i for i in range(config.final_eval_episodes)]
    tensorboard = importlib.util.find_spec("tensorboard") is not None
    record: dict[str, Any] = {
        "format": 1,
        **{
            k: v
            for k, v in dataclasses.asdict(config).items()
            # a version-1 run records exactly the fields it did before versions existed
            if not (k == "encoder_version" and v == 1)
            and not (k in ("env_ids", "hyperparams_file") and not v)
            # a run without risk shaping records exactly the fields it did before it existed
            and not (k.startswith("risk_") and not config.risk_penalty)
        },
        **({"env_ids": list(env_ids)} if config.env_ids else {}),
        # a version-3 policy is map-general: no env id or world check refuses it
        **({"general": True} if general else {}),
        "env_kwargs": dict(config.env_kwargs),
        "algo_kwargs": dict(config.algo_kwargs),
        "command": config.command_line(),
        "resolved": {
            "vec_env": config.resolved_vec_env,
            "eval_freq": config.resolved_eval_freq,
            "checkpoint_freq": config.resolved_checkpoint_freq,
            "hyperparameters": hyper,
            "tensorboard": tensorboard,
        },
        "encoder": encoder_config.to_dict(),
        "observation_signature": observation_signature(observation_space),
        "world": None if general else _world_of(config),
        **(
            {"worlds": {env_id: _world_of(config, env_id) for env_id in env_ids}} if general else {}
        ),
        "seeds": {
            "training": (
                f"episode k of worker r resets with (seed + r + k * n_envs) mod {TRAIN_SEED_END}"
            ),
            "selection": {"first": EVAL_SEED_START, "episodes": config.eval_episodes},
            "report": {"first": REPORT_SEED_START, "episodes": config.final_eval_episodes},
        },
        "versions": _versions(),
        "machine": {"platform": platform.platform(), "cpu_count": _cpu_count()},
        "status": "training",
    }
    config_path = out_dir / "config.json"
    config_path.write_text(json.dumps(record, indent=2) + "\n")
    # the policy's versioned hyperparameter file: `--hyperparams DIR/hyperparameters.json`
    (out_dir / "hyperparameters.json").write_text(
        json.dumps(
            {"format": HYPERPARAMETER_FILE_FORMAT, "algo": config.algo, "hyperparameters": hyper},
            indent=2,
        )
        + "\n"
    )

    torch.set_num_threads(config.torch_threads)
    set_random_seed(config.seed)
    factories = [
        EnvFactory(
            env_id=env_ids if len(env_ids) > 1 else config.env_id,
            env_kwargs=dict(config.env_kwargs),
            encoder=encoder_config,
            base_seed=config.seed,
            rank=rank,
            n_envs=config.n_envs,
            clearance_penalty=float(config.clearance_penalty),
            clearance_margin_cm=float(config.clearance_margin_cm),
            risk_penalty=float(config.risk_penalty),
            risk_horizon_s=float(config.risk_horizon_s),
            risk_margin_cm=float(config.risk_margin_cm),
        )
        for rank in range(config.n_envs)
    ]
    if config.resolved_vec_env == "subproc":
        vec_env = SubprocVecEnv(factories)
    else:
        vec_env = DummyVecEnv(factories)
    if config.normalize_reward:
        vec_env = VecNormalize(
            vec_env, norm_obs=False, norm_reward=True, gamma=float(hyper["gamma"])
        )
    cls = algorithm_class(config.algo)
    tensorboard_log = str(out_dir / "tensorboard") if tensorboard else None
    previous_curve: list[dict[str, Any]] = []
    if config.init_from is None:
        model = cls(
            "MlpPolicy",
            vec_env,
            seed=config.seed,
            device=config.device,
            verbose=0,
            tensorboard_log=tensorboard_log,
            **_sb3_kwargs(hyper),
        )
    else:
        if EncoderConfig.from_dict(previous["encoder"]) != encoder_config:
            raise TrainConfigError(
                f"init_from: encoder {previous['encoder']} differs from {encoder_config.to_dict()}"
            )
        init_path = _init_model_path(config.init_from)
        statistics = companion_path(init_path, "vecnormalize")
        if config.normalize_reward and statistics.exists():
            vec_env = VecNormalize.load(str(statistics), vec_env.venv)
            vec_env.training = True
        overrides = {k: v for k, v in _sb3_kwargs(hyper).items() if k != "policy_kwargs"}
        model = cls.load(
            init_path,
            env=vec_env,
            device=config.device,
            tensorboard_log=tensorboard_log,
            custom_objects={"learning_rate": overrides.pop("learning_rate")},
            **overrides,
        )
        model.set_random_seed(config.seed)
        curve_file = companion_path(init_path, "learning_curve")
        if curve_file.exists():
            # the model's own history: evaluations up to the timestep it was saved at
            previous_curve = [
                point
                for point in json.loads(curve_file.read_text())["evaluations"]
                if point["timesteps"] < model.num_timesteps
            ]
        record["init_from"] = {
            "model": str(init_path),
            "command": previous.get("command"),
            "timesteps": int(model.num_timesteps),
            "training_wall_time_s": previous.get("results", {}).get("training_wall_time_s"),
        }
    best_path = out_dir / "best_model.zip"
    curve_path = out_dir / "learning_curve.json"
    eval_callback = SeededEvalCallback(
        env_ids,
        config.env_kwargs,
        encoder,
        selection_seeds,
        config.resolved_eval_freq,
        best_path,
        curve_path,
        verbose=verbose,
        previous_curve=previous_curve,
    )
    checkpoints = CheckpointCallback(
        save_freq=max(config.resolved_checkpoint_freq // config.n_envs, 1),
        save_path=str(out_dir / "checkpoints"),
        name_prefix=config.algo,
        save_vecnormalize=config.normalize_reward,
    )
    started = time.perf_counter()
    try:
        model.learn(
            total_timesteps=config.total_timesteps,
            callback=CallbackList([eval_callback, checkpoints]),
            progress_bar=progress_bar,
            tb_log_name=config.algo,
            reset_num_timesteps=config.init_from is None,
        )
    finally:
        vec_env.close()
    wall_time = time.perf_counter() - started
    model.save(out_dir / "final_model.zip")
    if config.normalize_reward:
        vec_env.save(str(out_dir / "vecnormalize.pkl"))
    shutil.copyfile(best_path, out_dir / "model.zip")
    best = eval_callback.best or {}

    policy = load_policy(out_dir / "model.zip", observation_space, device=config.device)
    final, final_per_env = evaluate_over_envs(
        policy.act, env_ids, report_seeds, env_kwargs=config.env_kwargs, on_reset=policy.reset
    )
    record["status"] = "done"
    record["results"] = {
        "training_wall_time_s": round(wall_time, 1),
        "timesteps_trained": int(model.num_timesteps),
        "selected_model": "best selection evaluation",
        "selected_timesteps": int(best.get("timesteps", model.num_timesteps)),
        "selection_eval": best,
        "final_eval": final.summary(),
        **(
            {"final_eval_per_env": {k: v.summary() for k, v in final_per_env.items()}}
            if len(env_ids) > 1
            else {}
        ),
    }
    config_path.write_text(json.dumps(record, indent=2) + "\n")
    from dpf_gym.rl.plots import plot_learning_curve

    plot_learning_curve(curve_path, out_dir / "learning_curve.png", config_path)
    if verbose:
        print(
            f"final evaluation on {len(report_seeds)} held-out seeds "
            f"({REPORT_SEED_START}..{report_seeds[-1]}): success rate {final.success_rate:.1%} "
            f"{final.outcomes}; model {out_dir / 'model.zip'} (from t={best.get('timesteps')}), "
            f"training {wall_time:.0f} s",
            flush=True,
        )
    return TrainResult(
        out_dir=out_dir,
        model_path=out_dir / "model.zip",
        config_path=config_path,
        final_eval=final,
        training_wall_time_s=wall_time,
        selected_timesteps=int(best.get("timesteps", model.num_timesteps)),
    )


def _cpu_count() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def export_policy(
    run_dir: str | Path,
    policy_dir: str | Path,
    stem: str,
    figure_dir: str | Path | None = None,
) -> list[Path]:
    """Copy a training run's files into ``policy_dir`` under ``stem`` (the shipped layout).

    ``model.zip`` -> ``STEM.zip``, ``config.json`` -> ``STEM.config.json``,
    ``vecnormalize.pkl`` -> ``STEM.vecnormalize.pkl``, ``learning_curve.json`` ->
    ``STEM.learning_curve.json``, ``hyperparameters.json`` -> ``STEM.hyperparameters.json``; with ``figure_dir``, ``learning_curve.png`` ->
    ``figure_dir/learning_curve_STEM.png``. Returns the written paths.
    """
    run_dir, policy_dir = Path(run_dir), Path(policy_dir)
    policy_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for source, suffix in (
        ("model.zip", "zip"),
        ("config.json", "config.json"),
        ("vecnormalize.pkl", "vecnormalize.pkl"),
        ("learning_curve.json", "learning_curve.json"),
        ("hyperparameters.json", "hyperparameters.json"),
    ):
        if (run_dir / source).exists():
            target = policy_dir / f"{stem}.{suffix}"
            shutil.copyfile(run_dir / source, target)
            written.append(target)
    if figure_dir is not None and (run_dir / "learning_curve.png").exists():
        figure = Path(figure_dir) / f"learning_curve_{stem}.png"
        figure.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(run_dir / "learning_curve.png", figure)
        written.append(figure)
    if not (policy_dir / f"{stem}.zip").exists():
        raise FileNotFoundError(f"{run_dir} holds no model.zip; is it a `dpf-gym train` run?")
    return written
