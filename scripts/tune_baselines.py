"""Tune the ORCA, DWA and D* Lite baselines on the TUNE split (never on test seeds).

Sweeps a few key parameters of each agent on ``split_seeds("tune", N)`` of
Dynamic600x600-v0 and prints one Markdown table per agent (success and collision rate with
Wilson 95% intervals, mean SPL, mean travel time on successes, mean decision time per
step). The defaults in each agent's ``Params`` are the row this prints as chosen: highest
success, then fewest collisions, then shortest mean travel time. Deterministic: the same
command prints the same table (except the timing column).

    python scripts/tune_baselines.py --episodes 20 > docs/tuning_baselines.md
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import dpf_gym  # noqa: E402, F401
from dpf_gym.evaluation import run_episode  # noqa: E402
from dpf_gym.evaluation.stats import wilson_interval  # noqa: E402
from dpf_gym.seeds import split_seeds  # noqa: E402

#: agent -> {parameter: values}; every combination runs
GRIDS: dict[str, dict[str, tuple]] = {
    "orca": {
        "replan": ("never", "on_block"),
        "time_horizon_s": (2.0, 4.0, 8.0),
        "body_margin_cm": (1.0, 3.0),
    },
    "dwa": {"horizon_s": (1.5, 2.0), "body_margin_cm": (6.0, 9.0), "w_clearance": (0.2, 0.5)},
    "dstar_lite": {
        "safety_filter": (True, False),
        "switch_gain_cm": (0.0, 20.0, float("inf")),
    },
}


def _spec(agent: str, values: dict) -> str:
    parts = [f"{k}={str(v).lower() if isinstance(v, bool) else v}" for k, v in values.items()]
    return ":".join([agent, *parts])


def tune(agent: str, env_id: str, episodes: int) -> list[dict]:
    """One row per parameter combination of ``GRIDS[agent]``."""
    grid = GRIDS[agent]
    seeds = [int(s) for s in split_seeds("tune", episodes)]
    env = gym.make(env_id)
    rows = []
    try:
        for combo in itertools.product(*grid.values()):
            values = dict(zip(grid, combo))
            spec = _spec(agent, values)
            records = [run_episode(env_id, spec, seed, env=env) for seed in seeds]
            n = len(records)
            wins = sum(r.outcome == "success" for r in records)
            hits = sum(r.outcome == "collision" for r in records)
            times = [r.travel_time_s for r in records if r.outcome == "success"]
            steps = sum(r.steps for r in records)
            rows.append(
                {
                    "spec": spec,
                    "values": values,
                    "success": wins / n,
                    "success_ci": wilson_interval(wins, n),
                    "collision": hits / n,
                    "collision_ci": wilson_interval(hits, n),
                    "spl": float(np.mean([r.spl for r in records])),
                    "time_s": float(np.mean(times)) if times else float("nan"),
                    "decide_ms": 1e3 * sum(r.plan_time_online_s for r in records) / max(steps, 1),
                }
            )
    finally:
        env.close()
    return rows


def _best(rows: list[dict]) -> dict:
    return min(
        rows,
        key=lambda r: (
            -r["success"],
            r["collision"],
            r["time_s"] if r["time_s"] == r["time_s"] else 1e9,
        ),
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="dpf_gym/Dynamic600x600-v0")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--agents", default=",".join(GRIDS))
    args = parser.parse_args(argv)
    print(
        f"# Baseline tuning on the tune split\n\n`python scripts/tune_baselines.py --env {args.env} "
        f'--episodes {args.episodes}`: seeds `split_seeds("tune", {args.episodes})` of '
        f"`{args.env}`. Chosen: highest success, then fewest collisions, then shortest travel "
        "time. Decision time is wall-clock per step on this machine.\n"
    )
    for agent in args.agents.split(","):
        started = time.perf_counter()
        rows = tune(agent, args.env, args.episodes)
        best = _best(rows)
        print(f"## {agent}\n")
        print(
            "| spec | success [95% CI] | collision [95% CI] | SPL | travel time (s) | decision (ms/step) |"
        )
        print("|---|---|---|---|---|---|")
        for row in rows:
            mark = " **(chosen)**" if row is best else ""
            lo, hi = row["success_ci"]
            clo, chi = row["collision_ci"]
            print(
                f"| `{row['spec']}`{mark} | {row['success']:.2f} [{lo:.2f}, {hi:.2f}] | "
                f"{row['collision']:.2f} [{clo:.2f}, {chi:.2f}] | {row['spl']:.3f} | "
                f"{row['time_s']:.1f} | {row['decide_ms']:.2f} |"
            )
        print(
            f"\n({len(rows)} settings x {args.episodes} episodes in "
            f"{time.perf_counter() - started:.0f} s)\n",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
