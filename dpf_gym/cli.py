"""The ``dpf-gym`` command line.

Each subcommand lives in its own module under :mod:`dpf_gym.commands`, exposing
``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``. This file only
dispatches, so that the CLI holds no logic a test cannot reach through the package.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

#: Subcommands in the order ``dpf-gym --help`` lists them.
COMMANDS: tuple[str, ...] = (
    "envs",
    "render",
    "compare",
    "sweep",
    "explain",
    "train",
    "imitate",
    "ensemble",
    "movingai",
    "bench",
)


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (the usage is what ``--help`` is for)."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with one subparser per available command."""
    from dpf_gym import __version__

    parser = _Parser(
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


#: set to 1 to see the traceback behind a one-line user error
DEBUG_VARIABLE = "DPF_GYM_DEBUG"


def _user_errors() -> tuple[type[BaseException], ...]:
    """What a user's input can cause: bad values and files (ValueError, UnicodeDecodeError
    included), unreadable or unwritable paths, unknown Gymnasium ids, a missing extra."""
    import gymnasium

    return (ValueError, OSError, ImportError, gymnasium.error.Error)


def one_line(error: BaseException) -> str:
    """The error's message on one line (multi-line messages joined with '; ')."""
    text = str(error).strip() or type(error).__name__
    return "; ".join(part.strip() for part in text.splitlines() if part.strip())


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dpf-gym`` console script.

    A user error (see :func:`_user_errors`, and a subcommand's ``SystemExit("message")``)
    becomes one line on stderr, ``dpf-gym COMMAND: error: ...``, and exit status 2; with
    ``DPF_GYM_DEBUG=1`` it propagates with its traceback. Internal errors always do.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except SystemExit as stop:
        if not isinstance(stop.code, str) or os.environ.get(DEBUG_VARIABLE):
            raise
        message = one_line(ValueError(stop.code))
    except _user_errors() as error:
        if os.environ.get(DEBUG_VARIABLE):
            raise
        message = one_line(error)
    message = message.removeprefix("error: ")
    print(f"dpf-gym {args.command}: error: {message}", file=sys.stderr)
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
