"""``dpf-gym train --env ID --algo ppo|sac``: train an RL baseline (see :mod:`dpf_gym.rl.training`).

Writes into ``--out DIR``: ``model.zip`` (the model selected on the evaluation seeds),
``config.json`` (exact configuration and results), ``vecnormalize.pkl`` (reward statistics),
``learning_curve.json``, ``hyperparameters.json`` (the resolved hyperparameters as a
versioned file that ``--hyperparams`` reads back), ``final_model.zip``, ``checkpoints/`` and, when tensorboard is
installed, ``tensorboard/``. Prints the success rate on the held-out report seeds.
An ``--out`` that holds an earlier run is refused unless ``--resume`` (continue that run's
model for ``--timesteps`` more steps) or ``--overwrite`` (replace it) is given.
Exit status: 0 done, 2 bad input (reported before any training starts).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dpf_gym.commands.options import json_object, output_path

HELP = "train a PPO or SAC baseline on a dpf_gym env (SB3; needs `pip install dpf_gym[rl]`)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    _add_run_arguments(parser)
    _add_training_arguments(parser)
    _add_model_arguments(parser)


def _add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """The worlds, the algorithm, the run size, the seed and the output folder."""
    parser.add_argument(
        "--env",
        required=True,
        action="append",
        help="env id, e.g. dpf_gym/Static300x150-v0; repeat it to train one map-general policy "
        "over several worlds (needs --encoder-version 3)",
    )
    parser.add_argument("--algo", default="ppo", help="ppo (default) or sac")
    parser.add_argument("--timesteps", type=int, default=200_000, help="training env steps")
    parser.add_argument("--n-envs", type=int, default=2, help="parallel training envs")
    parser.add_argument("--seed", type=int, default=0, help="base seed (training range)")
    parser.add_argument(
        "--out",
        type=output_path(Path),
        default=None,
        help="output folder (default runs/<env>-<algo>-s<seed>)",
    )
    parser.add_argument(
        "--vec-env",
        default="auto",
        choices=("auto", "dummy", "subproc"),
        help="auto: SubprocVecEnv when --n-envs > 1, else DummyVecEnv",
    )


def _add_training_arguments(parser: argparse.ArgumentParser) -> None:
    """Env overrides, hyperparameters and the training-only reward shaping."""
    parser.add_argument(
        "--env-kwargs",
        type=json_object,
        default={},
        help="gym.make overrides as JSON, e.g. '{\"progress_per_cm\": 0.2}'",
    )
    parser.add_argument(
        "--algo-kwargs",
        type=json_object,
        default={},
        help="hyperparameter overrides as JSON, e.g. '{\"n_steps\": 512}'",
    )
    parser.add_argument(
        "--hyperparams",
        default=None,
        help="versioned hyperparameter file (a run's hyperparameters.json: "
        '{"format": 1, "algo": ..., "hyperparameters": {...}}); --algo-kwargs apply on top',
    )
    parser.add_argument(
        "--no-normalize-reward", action="store_true", help="do not wrap in VecNormalize"
    )
    parser.add_argument(
        "--clearance-penalty",
        type=float,
        default=0.0,
        help="training-only reward: penalty per step when touching an obstacle (0: off)",
    )
    parser.add_argument(
        "--clearance-margin-cm", type=float, default=5.0, help="gap where the penalty starts"
    )
    parser.add_argument(
        "--risk-penalty",
        type=float,
        default=0.0,
        help="training-only reward: penalty per step for a moving body predicted (constant "
        "velocities) to pass within --risk-margin-cm, scaled by how soon (0: off)",
    )
    parser.add_argument(
        "--risk-horizon-s",
        type=float,
        default=3.0,
        help="look-ahead of the risk prediction (s); a close approach due then costs nothing",
    )
    parser.add_argument(
        "--risk-margin-cm",
        type=float,
        default=10.0,
        help="surface gap at the closest approach below which it counts as risky (cm)",
    )


def _add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """The encoder, the evaluations, continuing a run, and what is printed."""
    parser.add_argument(
        "--encoder-version",
        type=int,
        default=1,
        help="observation encoding: 1 (default), 2 (adds closest-approach features per body) "
        "3 (map-general: robot-centred, local map patch; the policy is recorded as general) "
        "or 4 (3 plus the direction of the static route from the map prior and the "
        "closest-approach features); 5 (a correction to the route) is for `dpf-gym imitate` "
        "only",
    )
    parser.add_argument("--eval-freq", type=int, default=None, help="timesteps between evals")
    parser.add_argument("--eval-episodes", type=int, default=20, help="episodes per eval")
    parser.add_argument(
        "--final-eval-episodes", type=int, default=100, help="episodes of the reported eval"
    )
    parser.add_argument("--checkpoint-freq", type=int, default=None, help="timesteps")
    parser.add_argument(
        "--init-from",
        default=None,
        help="continue training this run's model (folder or zip); --timesteps more steps",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue the run already in --out (its model; --timesteps more steps)",
    )
    parser.add_argument("--overwrite", action="store_true", help="replace the run already in --out")
    parser.add_argument("--no-progress-bar", action="store_true", help="hide the progress bar")
    parser.add_argument("--quiet", action="store_true", help="no per-evaluation lines")


def run(args: argparse.Namespace) -> int:
    from dpf_gym.rl.train_config import TrainConfigError
    from dpf_gym.rl.train_validation import validate_config
    from dpf_gym.rl.training import check_out_dir, train

    env_ids = [_registered_id(env_id) for env_id in args.env]
    out = args.out
    if out is None:
        slug = env_ids[0].split("/")[-1].lower() + ("-mix" if len(env_ids) > 1 else "")
        out = Path("runs") / f"{slug}-{args.algo}-s{args.seed}"
    init_from = args.init_from
    if args.resume:
        if args.overwrite or init_from is not None:
            raise SystemExit("--resume continues the run in --out: drop --overwrite/--init-from")
        if not (out / "model.zip").is_file():
            raise SystemExit(
                f"--resume: {out} holds no finished run to continue (no model.zip); "
                "drop --resume to start one there"
            )
        init_from = str(out)

    config = config_from_args(args, init_from)
    try:
        validate_config(config)
        check_out_dir(out, config, overwrite=args.overwrite)
    except (TrainConfigError, ImportError, ValueError) as error:
        print(f"dpf-gym train: error: {error}", file=sys.stderr)
        return 2
    train(
        config,
        out,
        progress_bar=not args.no_progress_bar,
        verbose=0 if args.quiet else 1,
        overwrite=args.overwrite,
    )
    return 0


def _registered_id(env_id: str) -> str:
    """``Static300x150-v0`` -> ``dpf_gym/Static300x150-v0``, as ``compare`` and ``imitate``
    read a plain id; anything else (a full id, a spec with options, a typo) is left for
    :func:`~dpf_gym.rl.train_validation.validate_config` to accept or refuse by name."""
    from dpf_gym.evaluation.env_specs import EnvSpecError, split_env_spec

    try:
        spec = split_env_spec(env_id)
    except EnvSpecError:
        return env_id
    return spec.env_id if not spec.options else env_id


def config_from_args(args: argparse.Namespace, init_from: str | None = None):
    """The :class:`~dpf_gym.rl.train_config.TrainConfig` the parsed flags describe (its
    ``command_line()`` parses back to an equal one); ``init_from`` overrides ``--init-from``
    (``--resume`` continues ``--out``)."""
    from dpf_gym.rl.train_config import TrainConfig

    env_ids = [_registered_id(env_id) for env_id in args.env]
    return TrainConfig(
        env_id=env_ids[0],
        env_ids=tuple(env_ids) if len(env_ids) > 1 else (),
        algo=args.algo,
        total_timesteps=args.timesteps,
        n_envs=args.n_envs,
        seed=args.seed,
        vec_env=args.vec_env,
        env_kwargs=args.env_kwargs,
        algo_kwargs=args.algo_kwargs,
        hyperparams_file=args.hyperparams,
        normalize_reward=not args.no_normalize_reward,
        clearance_penalty=args.clearance_penalty,
        clearance_margin_cm=args.clearance_margin_cm,
        risk_penalty=args.risk_penalty,
        risk_horizon_s=args.risk_horizon_s,
        risk_margin_cm=args.risk_margin_cm,
        encoder_version=args.encoder_version,
        eval_freq=args.eval_freq,
        eval_episodes=args.eval_episodes,
        final_eval_episodes=args.final_eval_episodes,
        checkpoint_freq=args.checkpoint_freq,
        init_from=init_from if init_from is not None else args.init_from,
    )
