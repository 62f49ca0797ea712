"""Thin wrapper: ``python scripts/compare.py ...`` is ``dpf-gym compare ...``."""

from __future__ import annotations

import sys

from dpf_gym.cli import main

if __name__ == "__main__":
    sys.exit(main(["compare", *sys.argv[1:]]))
