"""The exceptions of an evaluation run (compare or sweep), shared by every part of it."""

from __future__ import annotations

from pathlib import Path

__all__ = ["CompareError", "EvaluationError", "SweepInterrupted"]


class EvaluationError(ValueError):
    """A run that cannot start: bad names, bad numbers, a foreign results folder, a backend
    that is not installed or cannot be reached. The message says what to change."""


#: the name compare has always raised (kept: ``except CompareError`` catches every
#: :class:`EvaluationError`)
CompareError = EvaluationError


class SweepInterrupted(RuntimeError):
    """The run was stopped (Ctrl-C) after ``done`` of ``total`` episodes were saved."""

    def __init__(self, done: int, total: int, records_path: Path, signal_number: int = 2) -> None:
        super().__init__(
            f"interrupted: {done} of {total} episodes are saved in {records_path}; run the "
            "same command again to resume"
        )
        self.done = done
        self.total = total
        self.records_path = records_path
        #: the signal that stopped the run (SIGINT 2 for Ctrl-C, SIGTERM 15): a command
        #: exits with 128 + it, as a shell reports a process ended by that signal
        self.signal_number = signal_number
