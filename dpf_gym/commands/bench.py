"""``dpf-gym bench NAME``: speed benchmarks, each printing ratios against a reference."""

from __future__ import annotations

import argparse
import importlib

HELP = "run a speed benchmark (env, planners, agents) and print ratios against references"

#: benchmark name -> module under dpf_gym.bench exposing ``main(argv) -> int``
BENCHMARKS = {
    "env": "env_throughput",
    "planners": "planner_speed",
    "agents": "agent_speed",
    "oracle": "oracle",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", choices=sorted(BENCHMARKS), help="which benchmark to run")
    parser.add_argument("rest", nargs=argparse.REMAINDER, help="options passed to the benchmark")


def run(args: argparse.Namespace) -> int:
    module_name = f"dpf_gym.bench.{BENCHMARKS[args.name]}"
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        if error.name == module_name:
            raise SystemExit(f"benchmark {args.name!r} is not available in this build") from None
        raise
    return int(module.main(args.rest) or 0)
