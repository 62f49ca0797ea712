"""Option types and defaults shared by the run commands (``compare``, ``sweep``)."""

from __future__ import annotations

import argparse
import os

__all__ = ["DEFAULT_WORKERS", "positive_int", "seed_offset"]

#: parallel episode processes by default: one per core (records do not depend on it)
DEFAULT_WORKERS = max(1, min(os.cpu_count() or 1, 8))


def positive_int(text: str) -> int:
    """An argparse type: a whole number >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {value}")
    return value


def seed_offset(text: str) -> int:
    """An argparse type: a whole number >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {value}")
    return value
