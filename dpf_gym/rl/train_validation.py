"""Checks of a ``dpf-gym train`` configuration, made before any work starts.

:func:`validate_config` refuses a bad field by name (making each env once, training nothing);
:func:`check_init_from` checks that an earlier run can be continued as asked.
"""

from __future__ import annotations

import math
import numbers
from pathlib import Path
from typing import Any, NamedTuple

from dpf_gym.envs.ids import ENV_IDS
from dpf_gym.rl.encoder_config import ENCODER_VERSIONS, observation_signature
from dpf_gym.rl.policy import ALGORITHMS, algorithm_class, require_sb3
from dpf_gym.rl.train_config import (
    ACTIVATIONS,
    REWARD_KEYS,
    VEC_ENVS,
    TrainConfig,
    TrainConfigError,
    read_hyperparameter_file,
    resolve_hyperparameters,
)
from dpf_gym.rl.wrappers import EVAL_SEED_START, TRAIN_SEED_END

__all__ = ["ValidatedConfig", "check_init_from", "init_model_path", "validate_config"]


class ValidatedConfig(NamedTuple):
    """What :func:`validate_config` learnt from the env and the algorithm."""

    observation_space: Any
    max_speed_cm_s: float
    hyperparameters: dict[str, Any]
    robot: dict[str, float] | None = None


def positive_int(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value <= 0:
        raise TrainConfigError(f"{name} must be a positive integer, got {value!r}")


def validate_config(config: TrainConfig) -> ValidatedConfig:
    """Check a configuration before training (makes the env once, trains nothing).

    Raises:
        TrainConfigError: naming the bad field and what is allowed.
        ImportError: stable-baselines3 is missing.
    """
    if config.algo not in ALGORITHMS:
        raise TrainConfigError(
            f"unknown algorithm {config.algo!r}; valid algorithms: {sorted(ALGORITHMS)}"
        )
    _check_env_ids(config)
    _check_numbers(config)
    hyper = _checked_hyperparameters(config)
    if config.init_from is not None:
        check_init_from(config)
    observation_space, max_speed, robot = _probe_envs(config)
    return ValidatedConfig(observation_space, max_speed, hyper, robot)


def _check_env_ids(config: TrainConfig) -> None:
    """Every id registered, ``env_id`` first, none twice; several need a general encoder."""
    from gymnasium.envs.registration import registry

    env_ids = config.training_env_ids
    for env_id in env_ids:
        if env_id not in registry:
            hint = (
                " (`dpf-gym train` takes registered ids; give the options with --env-kwargs)"
                if ":" in env_id
                else ""
            )
            raise TrainConfigError(
                f"unknown env id {env_id!r}{hint}; dpf_gym ids: {sorted(ENV_IDS)}"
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


def _check_numbers(config: TrainConfig) -> None:
    """Counts, seed, shaping terms, encoder version and vector env."""
    positive_int("total_timesteps (--timesteps)", config.total_timesteps)
    positive_int("n_envs (--n-envs)", config.n_envs)
    positive_int("eval_episodes (--eval-episodes)", config.eval_episodes)
    positive_int("final_eval_episodes (--final-eval-episodes)", config.final_eval_episodes)
    positive_int("torch_threads", config.torch_threads)
    for name in ("eval_freq", "checkpoint_freq"):
        if getattr(config, name) is not None:
            positive_int(name, getattr(config, name))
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
    if config.vec_env not in VEC_ENVS:
        raise TrainConfigError(f"vec_env={config.vec_env!r}; valid: {list(VEC_ENVS)}")


def _checked_hyperparameters(config: TrainConfig) -> dict[str, Any]:
    """The resolved hyperparameters, each one the algorithm takes (needs stable-baselines3)."""
    from_file = (
        read_hyperparameter_file(config.hyperparams_file, config.algo)
        if config.hyperparams_file is not None
        else {}
    )
    hyper = resolve_hyperparameters(config.algo, from_file, config.algo_kwargs)
    activation = hyper.get("policy_kwargs", {}).get("activation_fn")
    if activation is not None and activation not in ACTIVATIONS:
        raise TrainConfigError(
            f"policy_kwargs.activation_fn={activation!r}; valid: {list(ACTIVATIONS)}"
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
    return hyper


def _probe_envs(config: TrainConfig) -> tuple[Any, float, dict[str, float] | None]:
    """Make each env once: a dpf_gym env taking ``env_kwargs``, the same observation shapes
    in every world. Returns the first's observation space, robot speed and robot facts."""
    import gymnasium as gym

    from dpf_gym.envs.dynamic_grid_env import DynamicGridEnv

    env_ids = config.training_env_ids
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
                    f"{type(probe.unwrapped).__name__}); dpf_gym ids: {sorted(ENV_IDS)}"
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
    return observation_space, max_speed, robot


def init_model_path(init_from: str | Path) -> Path:
    path = Path(init_from)
    return path / "model.zip" if path.is_dir() else path


def check_init_from(config: TrainConfig) -> dict[str, Any]:
    """The earlier run's configuration, after checking it can be continued by ``config``."""
    from dpf_gym.rl.policy import _read_config

    model_path = init_model_path(config.init_from)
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
