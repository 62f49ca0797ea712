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

The parts: :mod:`~dpf_gym.rl.train_config` (the configuration and hyperparameters),
:mod:`~dpf_gym.rl.train_validation` (the checks made before any work),
:mod:`~dpf_gym.rl.train_envs` (the training envs and world fingerprints),
:mod:`~dpf_gym.rl.provenance` (versions and machine; the shipped layout of a run's files).

Reward settings are env overrides (``env_kwargs``, e.g. ``{"progress_per_cm": 0.2}``), saved
in the configuration; the evaluation plays the env with the same overrides.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import shutil
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from dpf_gym.rl.evaluation import evaluate_over_envs
from dpf_gym.rl.policy import algorithm_class, companion_path, load_policy
from dpf_gym.rl.provenance import provenance
from dpf_gym.rl.train_config import (
    HYPERPARAMETER_FILE_FORMAT,
    TrainConfig,
    TrainConfigError,
    TrainResult,
)
from dpf_gym.rl.train_envs import training_vec_env, world_of
from dpf_gym.rl.train_validation import check_init_from, init_model_path, validate_config
from dpf_gym.rl.wrappers import (
    EVAL_SEED_START,
    REPORT_SEED_START,
    TRAIN_SEED_END,
    EncoderConfig,
    ObservationEncoder,
    observation_signature,
)

__all__ = ["RUN_FILES", "check_out_dir", "sb3_kwargs", "train"]


def train(
    config: TrainConfig,
    out_dir: str | Path,
    progress_bar: bool = True,
    verbose: int = 1,
    overwrite: bool = False,
) -> TrainResult:
    """Train, select, save and evaluate one policy (see the module docstring).

    Args:
        config: the run (checked by :func:`~dpf_gym.rl.train_validation.validate_config`).
        out_dir: the folder the run is written to.
        progress_bar: show stable-baselines3's progress bar.
        verbose: print a line per selection evaluation and the final one.
        overwrite: replace a run already in ``out_dir`` (refused otherwise, unless
            ``config.init_from`` continues that run).

    Raises:
        TrainConfigError: invalid configuration, or ``out_dir`` holds a run (before any
            work starts).
        ImportError: stable-baselines3 is not installed.
    """
    observation_space, max_speed, hyper, robot = validate_config(config)
    out_dir = check_out_dir(out_dir, config, overwrite)
    # read before config.json is rewritten: a resumed run's own record is the earlier one
    previous = check_init_from(config) if config.init_from is not None else {}

    import torch
    from stable_baselines3.common.utils import set_random_seed

    encoder_config = EncoderConfig.from_space(
        observation_space,
        velocity_scale_cm_s=config.velocity_scale_cm_s or max_speed,
        version=config.encoder_version,
        robot=robot,
    )
    record = _run_record(config, encoder_config, observation_space, hyper)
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
    vec_env = training_vec_env(config, encoder_config, hyper)
    tensorboard_log = str(out_dir / "tensorboard") if record["resolved"]["tensorboard"] else None
    if config.init_from is None:
        model = algorithm_class(config.algo)(
            "MlpPolicy",
            vec_env,
            seed=config.seed,
            device=config.device,
            verbose=0,
            tensorboard_log=tensorboard_log,
            **sb3_kwargs(hyper),
        )
        previous_curve: list[dict[str, Any]] = []
    else:
        model, vec_env, previous_curve = _continued_model(
            config, vec_env, hyper, encoder_config, previous, record, tensorboard_log
        )
    best, wall_time = _learn(
        config, model, vec_env, encoder_config, out_dir, previous_curve, progress_bar, verbose
    )
    return _report(config, model, record, observation_space, out_dir, best, wall_time, verbose)


def _run_record(
    config: TrainConfig,
    encoder_config: EncoderConfig,
    observation_space: Any,
    hyper: dict[str, Any],
) -> dict[str, Any]:
    """The run's ``config.json`` before training (its ``"status"`` is ``"training"``)."""
    env_ids = config.training_env_ids
    general = config.encoder_version >= 3
    return {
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
            "tensorboard": importlib.util.find_spec("tensorboard") is not None,
        },
        "encoder": encoder_config.to_dict(),
        "observation_signature": observation_signature(observation_space),
        "world": None if general else world_of(config),
        **({"worlds": {env_id: world_of(config, env_id) for env_id in env_ids}} if general else {}),
        "seeds": {
            "training": (
                f"episode k of worker r resets with (seed + r + k * n_envs) mod {TRAIN_SEED_END}"
            ),
            "selection": {"first": EVAL_SEED_START, "episodes": config.eval_episodes},
            "report": {"first": REPORT_SEED_START, "episodes": config.final_eval_episodes},
        },
        **provenance(),
        "status": "training",
    }


def _continued_model(
    config: TrainConfig,
    vec_env: Any,
    hyper: dict[str, Any],
    encoder_config: EncoderConfig,
    previous: dict[str, Any],
    record: dict[str, Any],
    tensorboard_log: str | None,
) -> tuple[Any, Any, list[dict[str, Any]]]:
    """The model of ``config.init_from`` to train on (its reward statistics loaded into
    ``vec_env``), the env, and the model's own learning curve; records ``"init_from"``."""
    from stable_baselines3.common.vec_env import VecNormalize

    if EncoderConfig.from_dict(previous["encoder"]) != encoder_config:
        raise TrainConfigError(
            f"init_from: encoder {previous['encoder']} differs from {encoder_config.to_dict()}"
        )
    init_path = init_model_path(config.init_from)
    statistics = companion_path(init_path, "vecnormalize")
    if config.normalize_reward and statistics.exists():
        vec_env = VecNormalize.load(str(statistics), vec_env.venv)
        vec_env.training = True
    overrides = {k: v for k, v in sb3_kwargs(hyper).items() if k != "policy_kwargs"}
    model = algorithm_class(config.algo).load(
        init_path,
        env=vec_env,
        device=config.device,
        tensorboard_log=tensorboard_log,
        custom_objects={"learning_rate": overrides.pop("learning_rate")},
        **overrides,
    )
    model.set_random_seed(config.seed)
    previous_curve: list[dict[str, Any]] = []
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
    return model, vec_env, previous_curve


def _learn(
    config: TrainConfig,
    model: Any,
    vec_env: Any,
    encoder_config: EncoderConfig,
    out_dir: Path,
    previous_curve: list[dict[str, Any]],
    progress_bar: bool,
    verbose: int,
) -> tuple[dict[str, Any], float]:
    """Train with the seeded selection and the checkpoints; save the final and the selected
    model. Returns the selected evaluation and the training wall time."""
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback

    from dpf_gym.rl.callbacks import SeededEvalCallback

    best_path = out_dir / "best_model.zip"
    eval_callback = SeededEvalCallback(
        config.training_env_ids,
        config.env_kwargs,
        ObservationEncoder(encoder_config),
        [EVAL_SEED_START + i for i in range(config.eval_episodes)],
        config.resolved_eval_freq,
        best_path,
        out_dir / "learning_curve.json",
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
    return eval_callback.best or {}, wall_time


def _report(
    config: TrainConfig,
    model: Any,
    record: dict[str, Any],
    observation_space: Any,
    out_dir: Path,
    best: dict[str, Any],
    wall_time: float,
    verbose: int,
) -> TrainResult:
    """Play the saved ``model.zip`` on the report seeds as the ``rl`` agent plays it, and
    record the run as done."""
    env_ids = config.training_env_ids
    report_seeds = [REPORT_SEED_START + i for i in range(config.final_eval_episodes)]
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
    config_path = out_dir / "config.json"
    config_path.write_text(json.dumps(record, indent=2) + "\n")
    from dpf_gym.rl.plots import plot_learning_curve

    plot_learning_curve(
        out_dir / "learning_curve.json", out_dir / "learning_curve.png", config_path
    )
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


def sb3_kwargs(hyper: Mapping[str, Any]) -> dict[str, Any]:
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
            init_model_path(config.init_from).resolve().parent == out_dir.resolve()
        )
        if not resuming:
            raise TrainConfigError(
                f"--out {out_dir} holds an earlier run ({', '.join(present)}); pass --resume "
                "to continue it, --overwrite to replace it, or choose another --out"
            )
    return prepare_folder(out_dir, "--out")
