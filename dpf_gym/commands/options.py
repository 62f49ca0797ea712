"""Option types, defaults and error handling shared by the run commands (``compare``,
``sweep``, ``render``, ``explain``)."""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable
from typing import Any

__all__ = [
    "DEFAULT_WORKERS",
    "json_object",
    "positive_int",
    "run_resumable",
    "seed_offset",
    "whole_number",
]

#: parallel episode processes by default: one per core (records do not depend on it)
DEFAULT_WORKERS = max(1, min(os.cpu_count() or 1, 8))


def json_object(text: str) -> dict:
    """argparse type: a JSON object (``--env-kwargs '{"key": 1}'``)."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        raise argparse.ArgumentTypeError(f"not valid JSON ({error}): {text!r}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(
            f"expected a JSON object like '{{\"key\": 1}}', got {text!r}"
        )
    return value


def output_path(convert: Callable[[str], Any] = str) -> Callable[[str], Any]:
    """An argparse type for an output file or folder: refuses an empty value (which would
    write into the current folder), then ``convert`` s the text."""

    def parse(text: str) -> Any:
        if not text.strip():
            raise argparse.ArgumentTypeError(
                "is empty; give a folder or file name (an empty path would write into the "
                "current folder)"
            )
        return convert(text)

    return parse


def whole_number(minimum: int) -> Callable[[str], int]:
    """An argparse type: a whole number >= ``minimum``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected a whole number >= {minimum}, got {text!r}"
            ) from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected a whole number >= {minimum}, got {value}")
        return value

    return parse


#: an argparse type: a whole number >= 1
positive_int = whole_number(1)
#: an argparse type: a whole number >= 0
seed_offset = whole_number(0)


def run_resumable(command: str, out: str, work: Callable[[], object]) -> int:
    """Run a command that writes a resumable results folder, and map its ends to exit codes:
    0 done, 2 bad options or a foreign folder, 130 interrupted by Ctrl-C and 143 by SIGTERM
    (128 + the signal; the finished episodes are kept), 1 an episode failed (kept too; the same command resumes)."""
    from dpf_gym.evaluation.errors import EvaluationError, SweepInterrupted

    try:
        work()
    except EvaluationError as error:
        print(f"dpf-gym {command}: error: {error}", file=sys.stderr)
        return 2
    except SweepInterrupted as stop:
        print(f"dpf-gym {command}: {stop}", file=sys.stderr)
        return 128 + stop.signal_number
    except RuntimeError as error:
        print(f"dpf-gym {command}: error: {error}", file=sys.stderr)
        print(
            f"finished episodes are kept in {out}; fix the cause and run the same "
            "command again to resume",
            file=sys.stderr,
        )
        return 1
    return 0
