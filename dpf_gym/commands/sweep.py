"""``dpf-gym sweep``: every agent over a grid of scenario factors, on a local pool or Ray.

``--env ID`` and one or more ``--factor NAME=V1,V2,...`` (an env config field such as
``n_moving``, ``crossing_phase``, ``max_speed_cm_s``, or the derived ``speed_ratio``; see
:mod:`dpf_gym.evaluation.factors`). Every cell of the factors' product runs every agent on
the same ``--episodes`` seeds of ``--split``. Writes ``records.csv`` (a row per episode, the
factor values as leading columns), ``config.json``, ``summary.json``, ``report.md`` and the
figures into ``--out``; started again with the same options, an interrupted sweep resumes
(on either backend).

Exit status: 0 done, 1 an episode failed, 2 bad options, a foreign ``--out`` folder or a
backend that cannot start, 130 interrupted (finished episodes are kept).
"""

from __future__ import annotations

import argparse

from dpf_gym.commands.options import (
    DEFAULT_WORKERS,
    output_path,
    positive_int,
    run_resumable,
    seed_offset,
)
from dpf_gym.evaluation.backends import BACKENDS, make_backend
from dpf_gym.evaluation.factors import parse_factor_text
from dpf_gym.evaluation.plan import DEFAULT_SWEEP_EPISODES, make_sweep_plan
from dpf_gym.evaluation.sweeps import run_sweep
from dpf_gym.seeds import SPLITS

HELP = "sweep agents over scenario factors (success versus n_moving, speed_ratio, ...)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--env", required=True, metavar="ID", help="env id ('dpf_gym/' may be left out)"
    )
    parser.add_argument(
        "--factor",
        dest="factors",
        action="append",
        required=True,
        metavar="NAME=V1,V2,...",
        help="a factor and its values (repeatable; cells are the product): any env config "
        "field gym.make accepts (n_moving, crossing_phase, max_speed_cm_s, ...; a range as "
        "LOW:HIGH) or speed_ratio (bodies' speed over the robot's max speed). On a "
        "fixed-layout id n_moving keeps the first N of its moving bodies",
    )
    parser.add_argument(
        "--agents",
        metavar="LIST",
        help="comma-separated agent specs NAME or NAME:KEY=VALUE[:KEY=VALUE...] (e.g. "
        "dpf,astar,rl); default: every registered agent",
    )
    parser.add_argument(
        "--episodes",
        type=positive_int,
        default=DEFAULT_SWEEP_EPISODES,
        metavar="N",
        help=f"episodes per cell and agent, the same seeds in every cell (default "
        f"{DEFAULT_SWEEP_EPISODES})",
    )
    parser.add_argument(
        "--split",
        choices=list(SPLITS),
        default="test",
        help="seed split (default test; train and tune print a warning)",
    )
    parser.add_argument(
        "--seed",
        type=seed_offset,
        default=0,
        metavar="S",
        help="offset of the first seed within the split (default 0)",
    )
    parser.add_argument(
        "--backend",
        choices=list(BACKENDS),
        default="local",
        help="local: a pool of --workers processes (default); ray: Ray tasks, each a chunk "
        "of episodes (needs the extra dpf_gym[ray]). Records do not depend on it",
    )
    parser.add_argument(
        "--address",
        metavar="auto|HOST:PORT",
        help="--backend ray: join this Ray cluster (auto: the one this machine belongs "
        "to); left out, a local Ray with --workers CPUs is started for the run",
    )
    parser.add_argument(
        "--workers",
        type=positive_int,
        default=DEFAULT_WORKERS,
        metavar="N",
        help=f"parallel episodes: local processes or local Ray CPUs (default: the CPU "
        f"count, here {DEFAULT_WORKERS}, at most 8)",
    )
    parser.add_argument(
        "--out",
        type=output_path(),
        default="sweep",
        metavar="DIR",
        help="results folder (default sweep/)",
    )
    parser.add_argument("--no-figures", action="store_true", help="skip the figures")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    agents = args.agents.split(",") if args.agents is not None else None

    def work() -> None:
        # a missing Ray or a malformed address fails before the plan builds any agent
        make_backend(args.backend, args.workers, args.address)
        factors = [parse_factor_text(text) for text in args.factors]
        plan = make_sweep_plan(
            args.env, factors, agents, args.episodes, args.seed, split=args.split
        )
        run_sweep(
            plan,
            args.out,
            backend=args.backend,
            workers=args.workers,
            address=args.address,
            progress=not args.quiet,
            figures=not args.no_figures,
        )

    return run_resumable("sweep", args.out, work)
