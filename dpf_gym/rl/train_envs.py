"""The envs a ``dpf-gym train`` run steps and fingerprints: the vectorised training envs
(each made by id in its own worker) and the world each policy is recorded as trained in."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from dpf_gym.rl.encoder_config import EncoderConfig
from dpf_gym.rl.train_config import TrainConfig
from dpf_gym.rl.wrappers import EVAL_SEED_START, EnvFactory

__all__ = ["training_vec_env", "world_of", "world_of_env"]


def training_vec_env(config: TrainConfig, encoder_config: EncoderConfig, hyper: Mapping[str, Any]):
    """The ``n_envs`` training envs (:class:`~dpf_gym.rl.wrappers.EnvFactory`), in subprocess
    workers or one process as ``config`` resolves it, rewards normalised when asked."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    env_ids = config.training_env_ids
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
    return vec_env


def world_of(config: TrainConfig, env_id: str | None = None) -> dict[str, Any]:
    """The fingerprint of the world ``config`` trains in (see :func:`world_fingerprint`)."""
    return world_of_env(env_id or config.env_id, config.env_kwargs)


def world_of_env(env_id: str, env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """The fingerprint of ``env_id``'s world made with ``env_kwargs`` (its reset at the first
    tune seed; see :func:`world_fingerprint`)."""
    from dpf_gym.envs.specs import make_env
    from dpf_gym.rl.policy import world_fingerprint

    env = make_env(env_id, **dict(env_kwargs))
    try:
        _, info = env.reset(seed=EVAL_SEED_START)
        varies = env.unwrapped.config.world.random is not None
        return world_fingerprint(info["map_prior"], layout_varies=varies)
    finally:
        env.close()
