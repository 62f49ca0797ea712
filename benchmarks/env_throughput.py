"""Env throughput against CartPole-v1 (thin wrapper over dpf_gym.bench.env_throughput)."""

import sys

from dpf_gym.bench.env_throughput import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
