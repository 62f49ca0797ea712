"""Agent speed benchmark: a thin wrapper over :mod:`dpf_gym.bench.agent_speed`."""

from __future__ import annotations

import sys

from dpf_gym.bench.agent_speed import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
