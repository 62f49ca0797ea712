"""Sweep backends benchmark: a thin wrapper over :mod:`dpf_gym.bench.sweep_backends`."""

from __future__ import annotations

import sys

from dpf_gym.bench.sweep_backends import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
