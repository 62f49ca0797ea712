"""``dpf-gym imitate --env ID [--env ID ...] --expert dpf_plus``: teach a map-general policy
by DAgger from a planner (see :mod:`dpf_gym.rl.imitation`).

Writes into ``--out DIR`` a PPO model zip that ``rl:model_path=DIR/model.zip`` plays, with
``config.json``, ``hyperparameters.json``, ``learning_curve.json`` and ``.png``, and one zip
per round in ``rounds/``. Prints one line per round (selection success on tune seeds) and the
selected model's success on test seeds. Exit status: 0 done, 2 bad input (reported before
any episode is played).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

from dpf_gym.commands.options import json_object, output_path

HELP = (
    "teach a map-general policy by DAgger from a planner such as dpf_plus (SB3 model; needs "
    "`pip install dpf_gym[rl]`)"
)


def _widths(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated layer widths like 256,256, got {text!r}"
        ) from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from dpf_gym.rl.imitation_config import ImitationConfig

    d = ImitationConfig(env_ids=("x",))
    _add_fitting_arguments(parser, d)
    _add_run_arguments(parser, d)


def _add_fitting_arguments(parser: argparse.ArgumentParser, d: Any) -> None:
    """The worlds, the expert, the rounds and their episodes, the fit; ``d``: the defaults."""
    parser.add_argument(
        "--env",
        action="append",
        help=(
            "a world to learn in, an env id or spec ID:KEY=VALUE[:KEY=VALUE...] as for "
            "compare (Random-v0:movingai_map=arena:cell_cm=10); repeat for several"
        ),
    )
    parser.add_argument("--expert", default=d.expert, help=f"teacher agent (default {d.expert})")
    parser.add_argument(
        "--rounds",
        type=int,
        default=None,
        help=f"DAgger rounds after round 0 (0: cloning; default {d.rounds})",
    )
    parser.add_argument(
        "--expert-episodes",
        type=int,
        default=d.expert_episodes,
        help="round 0's expert-driven episodes per world",
    )
    parser.add_argument(
        "--round-episodes",
        type=int,
        default=d.round_episodes,
        help="student-driven, expert-labelled episodes per world in each later round",
    )
    parser.add_argument("--epochs", type=int, default=d.epochs, help="passes over the data")
    parser.add_argument(
        "--learning-rate", type=float, default=d.learning_rate, help="Adam's first step size"
    )
    parser.add_argument(
        "--final-learning-rate",
        type=float,
        default=None,
        help="step size at the end of each round's fit (cosine annealing; default: constant)",
    )
    parser.add_argument("--batch-size", type=int, default=d.batch_size)
    parser.add_argument(
        "--net-arch", type=_widths, default=d.net_arch, help="hidden widths, e.g. 256,256"
    )
    parser.add_argument(
        "--selection-episodes",
        type=int,
        default=d.selection_episodes,
        help="tune episodes per world after each round",
    )
    parser.add_argument(
        "--report-episodes",
        type=int,
        default=d.report_episodes,
        help="test episodes per world for the selected model (0: none)",
    )


def _add_run_arguments(parser: argparse.ArgumentParser, d: Any) -> None:
    """Seed, encoder, env overrides, processes, the output folder and resuming."""
    parser.add_argument("--seed", type=int, default=d.seed, help="base seed (train split)")
    parser.add_argument(
        "--encoder-version",
        type=int,
        default=d.encoder_version,
        help="observation layout: 3, 4 (default: 3 plus the static route) or 5 (4's "
        "observation; the policy outputs a correction to the route direction)",
    )
    parser.add_argument("--env-kwargs", type=json_object, default={}, help="gym.make overrides")
    parser.add_argument("--workers", type=int, default=d.workers, help="processes playing episodes")
    parser.add_argument(
        "--torch-threads", type=int, default=d.torch_threads, help="torch threads while fitting"
    )
    parser.add_argument("--out", type=output_path(Path), default=None, help="output folder")
    parser.add_argument("--overwrite", action="store_true", help="replace the run in --out")
    parser.add_argument(
        "--resume",
        action="store_true",
        help=(
            "continue the run in --out after its last finished round, as recorded (its data, "
            "weights and RNG: the result equals an uninterrupted run's); --rounds may raise "
            "its rounds and --workers change the pool, nothing else"
        ),
    )
    parser.add_argument(
        "--no-save-data",
        dest="save_data",
        action="store_false",
        help="keep the labelled steps in memory only (about 1.6 kB a step): no --resume",
    )
    parser.add_argument(
        "--student-safety-filter",
        action="store_true",
        help="the student drives (and is selected) through the shared safety filter, as "
        "rl:safety_filter=true plays it; --resume may switch it on for the later rounds",
    )
    parser.add_argument(
        "--route-line-of-sight",
        action="store_true",
        help="versions 4 and 5: clip the route direction to line of sight, so that its chord "
        "does not cut the corners of doors (EncoderConfig.route_line_of_sight)",
    )
    parser.add_argument("--quiet", action="store_true", help="no per-round lines")


def config_from_args(args: argparse.Namespace):
    """The :class:`~dpf_gym.rl.imitation_config.ImitationConfig` the parsed flags describe."""
    from dpf_gym.rl.imitation_config import ImitationConfig

    return ImitationConfig(
        env_ids=tuple(args.env or ()),
        expert=args.expert,
        rounds=ImitationConfig.rounds if args.rounds is None else args.rounds,
        expert_episodes=args.expert_episodes,
        round_episodes=args.round_episodes,
        epochs=args.epochs,
        learning_rate=args.learning_rate,
        final_learning_rate=args.final_learning_rate,
        batch_size=args.batch_size,
        net_arch=tuple(args.net_arch),
        selection_episodes=args.selection_episodes,
        report_episodes=args.report_episodes,
        seed=args.seed,
        encoder_version=args.encoder_version,
        env_kwargs=args.env_kwargs,
        workers=args.workers,
        torch_threads=args.torch_threads,
        save_data=args.save_data,
        student_safety_filter=args.student_safety_filter,
        route_line_of_sight=args.route_line_of_sight,
    )


def resumed_config(args: argparse.Namespace, parser_defaults: argparse.Namespace):
    """``--resume``: the run's recorded configuration, with ``--rounds`` and ``--workers``
    when given. Any other flag given with a value other than the recorded one is refused
    (:class:`~dpf_gym.rl.imitation_config.ImitationConfigError`), as is ``--env``."""
    from dpf_gym.rl.imitation_config import (
        RESUMABLE_FIELDS,
        ImitationConfigError,
        recorded_config,
    )

    if args.env:
        raise ImitationConfigError(
            "--resume continues the worlds recorded in --out; leave out --env"
        )
    recorded = recorded_config(args.out)
    given = config_from_args(args)
    defaults = config_from_args(parser_defaults)
    changes: dict = {}
    for field in dataclasses.fields(given):
        value = getattr(given, field.name)
        if field.name == "env_ids" or value == getattr(defaults, field.name):
            continue  # not given (or given as the default): the recorded value stands
        if field.name in RESUMABLE_FIELDS:
            changes[field.name] = value
        elif value != getattr(recorded, field.name):
            flag = "--" + field.name.replace("_", "-")
            raise ImitationConfigError(
                f"--resume continues the run as recorded: {flag} {value!r} differs from its "
                f"{getattr(recorded, field.name)!r}; only "
                + ", ".join("--" + name.replace("_", "-") for name in RESUMABLE_FIELDS)
                + " may change"
            )
    if args.rounds is not None:
        changes["rounds"] = args.rounds
    return dataclasses.replace(recorded, **changes)


def run(args: argparse.Namespace) -> int:
    from dpf_gym.rl.imitation import imitate
    from dpf_gym.rl.imitation_config import ImitationConfigError

    try:
        if args.resume:
            if args.out is None or args.overwrite:
                raise ImitationConfigError(
                    "--resume needs --out (the run to continue) and cannot be combined with "
                    "--overwrite"
                )
            parser = argparse.ArgumentParser()
            add_arguments(parser)
            config = resumed_config(args, parser.parse_args([]))
        elif not args.env:
            raise ImitationConfigError("give at least one --env (or --resume --out DIR)")
        else:
            config = config_from_args(args)
        out = args.out
        if out is None:
            out = Path("runs") / f"dagger-{config.expert.split(':')[0]}-s{config.seed}"
        # imitate() validates the configuration and refuses a folder holding a run before it
        # plays any episode: those are the only places it raises these
        imitate(
            config,
            out,
            verbose=0 if args.quiet else 1,
            overwrite=args.overwrite,
            resume=args.resume,
        )
    except (ImitationConfigError, ImportError) as error:
        print(f"dpf-gym imitate: error: {error}", file=sys.stderr)
        return 2
    return 0
