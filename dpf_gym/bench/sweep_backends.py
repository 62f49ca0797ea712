"""Sweep backends benchmark: episodes per second of the same sweep on ``--backend local``
and ``--backend ray`` (a local Ray), measured in one run, interleaved (local, ray, ray,
local, ...) so that a shared machine's load falls on both alike.

Each run is a whole :func:`~dpf_gym.evaluation.sweeps.run_sweep` into a fresh folder, wall
time from the call to the last record written (Ray's start and the pool's spawn included,
figures off). The records of every run are checked identical (timing columns aside).

    python benchmarks/sweep_backends.py             # 300 episodes, 2 workers, 1 round
    python benchmarks/sweep_backends.py --rounds 2  # local, ray, ray, local
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

__all__ = ["main", "measure"]

#: the default sweep: 3 x 2 cells x 2 agents x 25 episodes = 300 episodes
FACTORS = {"n_moving": [0, 4, 7], "speed_ratio": [0.5, 1.5]}
AGENTS = ["astar", "dpf"]
ENV_ID = "dpf_gym/Dynamic600x600-v0"


def measure(backend: str, workers: int, episodes: int, out_dir: Path) -> tuple[float, list]:
    """(wall seconds, records) of one sweep on ``backend``."""
    from rich.console import Console

    from dpf_gym.evaluation.plan import make_sweep_plan
    from dpf_gym.evaluation.sweeps import run_sweep

    plan = make_sweep_plan(ENV_ID, FACTORS, AGENTS, episodes, note=lambda line: None)
    result = run_sweep(
        plan,
        out_dir,
        backend=backend,
        workers=workers,
        progress=False,
        figures=False,
        console=Console(quiet=True),
    )
    return result.timings_s["sweep"], result.records


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=25, help="per cell and agent")
    parser.add_argument("--rounds", type=int, default=1, help="local+ray pairs (ABBA order)")
    args = parser.parse_args(argv)
    total = len(AGENTS) * args.episodes
    for values in FACTORS.values():
        total *= len(values)
    rates: dict[str, list[float]] = {"local": [], "ray": []}
    reference = None
    with tempfile.TemporaryDirectory() as tmp:
        for index in range(args.rounds):
            order = ("local", "ray") if index % 2 == 0 else ("ray", "local")
            for backend in order:
                wall, records = measure(
                    backend, args.workers, args.episodes, Path(tmp) / f"{backend}{index}"
                )
                untimed = [r.without_timing() for r in records]
                if reference is None:
                    reference = untimed
                elif untimed != reference:
                    raise SystemExit(f"{backend} gave other records than the first run")
                rates[backend].append(total / wall)
                print(f"{backend:5s} {total} episodes in {wall:6.1f} s: {total / wall:5.2f} ep/s")
    local = statistics.median(rates["local"])
    ray = statistics.median(rates["ray"])
    # one ratio per round (its local and ray runs back to back): the machine's drift between
    # rounds falls on both
    ratios = [r / loc for r, loc in zip(rates["ray"], rates["local"], strict=True)]
    print(
        f"{total}-episode sweep, {args.workers} workers: local {local:.2f} ep/s, ray "
        f"{ray:.2f} ep/s (medians); ratio ray/local per round {statistics.median(ratios):.2f} "
        f"median, {min(ratios):.2f}-{max(ratios):.2f} (goal >= 0.8); records identical"
    )
    return 0
