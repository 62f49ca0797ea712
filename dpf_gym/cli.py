"""The ``dpf-gym`` command line.

Each subcommand lives in its own module under :mod:`dpf_gym.commands`, exposing
``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``. This file only
dispatches, so that the CLI holds no logic a test cannot reach through the package.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

#: Subcommands in the order ``dpf-gym --help`` lists them.
COMMANDS: tuple[str, ...] = (
    "envs",
    "render",
    "compare",
    "sweep",
    "train",
    "movingai",
    "bench",
)


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with one subparser per available command."""
    from dpf_gym import __version__

    parser = argparse.ArgumentParser(
        prog="dpf-gym",
        description="dpf_gym: path planning among moving obstacles (Dynamic D-PF benchmark).",
    )
    parser.add_argument("--version", action="version", version=f"dpf_gym {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"dpf_gym.commands.{name}")
        except ModuleNotFoundError as error:
            if error.name == f"dpf_gym.commands.{name}":
                continue  # command not built yet
            raise
        sub = subparsers.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(sub)
        sub.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dpf-gym`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:
        parser.print_help()
        return 2
    return int(args._run(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
