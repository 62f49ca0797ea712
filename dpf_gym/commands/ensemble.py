"""``dpf-gym ensemble RUN_DIR --members 3``: refit a finished ``dpf-gym imitate`` run's actor
several times on its saved data, as an ensemble that falls back to the route where its
members disagree (see :func:`dpf_gym.rl.ensemble.refit_ensemble`).

Writes ``RUN_DIR/ensemble/`` (``model.zip``, ``member_K.zip``, ``config.json``), which
``rl:model_path=RUN_DIR/ensemble/model.zip:ensemble_gate_std=X`` plays, through the shared
safety filter the configuration records (``:safety_filter=false`` plays it alone). Exit
status: 0 done, 2 bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = (
    "refit a finished imitate run (encoder version 5) as an ensemble of actors that follows "
    "the route where they disagree (needs `pip install dpf_gym[rl]`)"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", type=Path, help="the --out folder of a dpf-gym imitate run")
    parser.add_argument("--members", type=int, default=3, help="actors to fit (>= 2)")
    parser.add_argument(
        "--seed", type=int, default=1, help="member K is initialised and shuffled with SEED + K"
    )
    parser.add_argument("--quiet", action="store_true", help="no per-member lines")


def run(args: argparse.Namespace) -> int:
    from dpf_gym.rl.ensemble import refit_ensemble
    from dpf_gym.rl.imitation_config import ImitationConfigError

    try:
        out = refit_ensemble(args.run_dir, args.members, args.seed, verbose=not args.quiet)
    except (ImitationConfigError, ImportError) as error:
        print(f"dpf-gym ensemble: error: {error}", file=sys.stderr)
        return 2
    if not args.quiet:
        print(
            f"ensemble written to {out}/ (play it with rl:model_path={out}/model.zip:"
            "ensemble_gate_std=X, through the shared safety filter)"
        )
    return 0
