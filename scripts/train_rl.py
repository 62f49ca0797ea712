"""Thin wrapper: ``python scripts/train_rl.py ARGS`` is ``dpf-gym train ARGS``."""

from __future__ import annotations

import sys

from dpf_gym.cli import main

if __name__ == "__main__":
    sys.exit(main(["train", *sys.argv[1:]]))
