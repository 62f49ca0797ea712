"""The oracle on a seed split: success, solvable fraction, planning time, and why not.

For each env id, ``--episodes`` seeds of ``--split`` (``test`` by default, the split every
reported number comes from) are run with the ``oracle`` agent through the evaluation
runner (so with the privileged channel on, as ``dpf-gym compare`` runs it). Printed per env:
success and solvable counts, collisions, the oracle's planning time per episode (wall
clock inside the agent, reset and every step: median and max; the first episode of the
process carries the numba load, so a warm-up episode on seed 0 runs first and is not
counted), and per unsolvable seed the search's reason and the bodies' speeds next to the
robot's.

Run with ``dpf-gym bench oracle [--split test] [--episodes 50] [--env ID ...]``;
``--json PATH`` also writes the figures as JSON.
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections.abc import Sequence
from typing import Any

import numpy as np

import dpf_gym  # noqa: F401
from dpf_gym.evaluation.runner import run_episode
from dpf_gym.seeds import split_seeds

ENVS = ("dpf_gym/Dynamic600x600-v0", "dpf_gym/Dynamic300x150-v0")


def _episode(env_id: str, seed: int) -> tuple[Any, dict[str, Any]]:
    seen: dict[str, Any] = {}

    def keep(env, agent, observation, info) -> None:
        if "future_bodies" not in seen:
            future = agent._positions  # the oracle's copy of info["future_bodies"]
            steps = np.hypot(*np.diff(future, axis=0).transpose(2, 0, 1))
            seen["future_bodies"] = True
            seen["body_speed_cm_s"] = (steps.max(axis=0) / agent.robot.control_dt_s).tolist()
            seen["robot_speed_cm_s"] = agent.robot.max_speed_cm_s
        seen["stats"] = agent.stats()

    record = run_episode(env_id, "oracle", seed, on_step=keep)
    return record, seen


def measure(env_id: str, split: str, episodes: int) -> dict[str, Any]:
    """Run the oracle on ``episodes`` seeds of ``split`` on ``env_id``."""
    _episode(env_id, 0)  # warm-up: numba load, per-map preprocessing
    rows = []
    for seed in split_seeds(split, episodes):
        record, seen = _episode(env_id, seed)
        stats = seen["stats"]
        rows.append(
            {
                "seed": seed,
                "outcome": record.outcome,
                "solvable": bool(record.oracle_solvable),
                "reason": stats.get("oracle_reason", ""),
                "travel_time_s": record.travel_time_s,
                "collisions": record.collisions,
                "min_clearance_cm": record.min_clearance_cm,
                "plan_time_s": record.plan_time_s,
                "plan_cpu_s": record.plan_cpu_s,
                "replans": record.replans,
                "body_speed_cm_s": seen["body_speed_cm_s"],
                "robot_speed_cm_s": seen["robot_speed_cm_s"],
            }
        )
    times = [r["plan_time_s"] for r in rows]
    return {
        "env_id": env_id,
        "split": split,
        "episodes": len(rows),
        "success": sum(r["outcome"] == "success" for r in rows),
        "solvable": sum(r["solvable"] for r in rows),
        "collisions": sum(r["collisions"] for r in rows),
        "min_clearance_cm": min(r["min_clearance_cm"] for r in rows),
        "plan_time_median_s": statistics.median(times),
        "plan_time_max_s": max(times),
        "plan_cpu_median_s": statistics.median(r["plan_cpu_s"] for r in rows),
        "plan_cpu_max_s": max(r["plan_cpu_s"] for r in rows),
        "travel_time_median_s": statistics.median(
            [r["travel_time_s"] for r in rows if r["outcome"] == "success"] or [float("nan")]
        ),
        "unsolvable": [r for r in rows if not r["solvable"]],
        "rows": rows,
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="dpf-gym bench oracle", description=__doc__)
    parser.add_argument("--split", default="test")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--env", nargs="*", default=list(ENVS))
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    results = []
    for env_id in args.env:
        result = measure(env_id, args.split, args.episodes)
        results.append(result)
        print(
            f"{env_id} ({result['split']} split, {result['episodes']} seeds): success "
            f"{result['success']}/{result['episodes']}, solvable {result['solvable']}/"
            f"{result['episodes']}, collisions {result['collisions']}, min clearance "
            f"{result['min_clearance_cm']:.2f} cm, plan time per episode median "
            f"{result['plan_time_median_s']:.3f} s, max {result['plan_time_max_s']:.3f} s (CPU "
            f"{result['plan_cpu_median_s']:.3f} s, max {result['plan_cpu_max_s']:.3f} s), "
            f"travel time median {result['travel_time_median_s']:.1f} s"
        )
        for row in result["unsolvable"]:
            speeds = ", ".join(f"{v:.1f}" for v in row["body_speed_cm_s"])
            print(
                f"  unsolvable seed {row['seed']}: {row['reason']}; outcome {row['outcome']}; "
                f"body speeds {speeds} cm/s vs robot {row['robot_speed_cm_s']:.1f} cm/s"
            )
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(results, handle, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
