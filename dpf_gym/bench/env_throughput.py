"""Env throughput: steps/s of every dpf_gym id against CartPole-v1, measured in one run.

Protocol, identical for every env: ``gym.make(id)`` with its default wrappers, random actions
drawn up front from the env's own action space (so the sampler's cost is not timed), no
rendering, resets included whenever an episode ends. The envs are timed in interleaved
rounds (CartPole-v1, then each id, then CartPole-v1 again, ...), so a slow spell of a shared
machine hits the reference and the env alike; each round gives a ratio to that round's
CartPole-v1 timing. The table reports the median steps/s and the median ratio over
``--repeats`` rounds of ``--steps`` steps, with the ratio's range across rounds.

Each id is timed twice: with its defaults, and with ``stuck_window_s=0``. The env-side
stuck rule ends an episode whose cost-to-go has not fallen by 10 cm in 30 s, which random
actions almost never achieve: their episodes end after 300 steps and the timing then counts
a reset (about 10 ms on the 600x600 map, most of it the goal's cost-to-go field) every 300
steps. The second row is the stepping rate the benchmark measured before that rule existed.

Usage: ``dpf-gym bench env [--steps N] [--repeats R] [--json]``
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import gymnasium as gym

__all__ = ["StepTimer", "measure", "measure_interleaved", "main"]

REFERENCE_ID = "CartPole-v1"


class StepTimer:
    """One env and its pre-drawn actions, timed ``steps`` steps at a time."""

    def __init__(self, env_id: str, steps: int, seed: int, **kwargs) -> None:
        self.env = gym.make(env_id, **kwargs)
        self.env.action_space.seed(seed)
        self.actions = [self.env.action_space.sample() for _ in range(steps)]
        self.seed = seed
        self.env.reset(seed=seed)
        for _ in range(3):  # warm-up: compiled kernels, caches
            self.env.step(self.actions[0])

    def rate(self, repeat: int) -> float:
        env = self.env
        env.reset(seed=self.seed + repeat)
        started = time.perf_counter()
        for action in self.actions:
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        return len(self.actions) / (time.perf_counter() - started)


def measure(env_id: str, steps: int, repeats: int, seed: int = 0, **kwargs) -> float:
    """Median steps/s of ``env_id`` over ``repeats`` runs of ``steps`` random steps."""
    timer = StepTimer(env_id, steps, seed, **kwargs)
    rates = [timer.rate(repeat) for repeat in range(repeats)]
    timer.env.close()
    return statistics.median(rates)


#: the label suffix and env options of the second timing of every id
NO_STUCK = (" (stuck_window_s=0)", {"stuck_window_s": 0.0})


def measure_interleaved(
    env_ids: list[str], steps: int, repeats: int, seed: int = 0, also_without_stuck: bool = True
) -> list[dict[str, float | str]]:
    """Interleaved rounds of CartPole-v1 and ``env_ids``: median steps/s and ratio per id
    (each id also with the stuck rule off, labelled ``ID (stuck_window_s=0)``)."""
    timers = {env_id: StepTimer(env_id, steps, seed) for env_id in [REFERENCE_ID, *env_ids]}
    if also_without_stuck:
        suffix, options = NO_STUCK
        for env_id in env_ids:
            timers[env_id + suffix] = StepTimer(env_id, steps, seed, **options)
    rates: dict[str, list[float]] = {env_id: [] for env_id in timers}
    for repeat in range(repeats):
        for env_id, timer in timers.items():
            rates[env_id].append(timer.rate(repeat))
    for timer in timers.values():
        timer.env.close()
    rows = []
    for env_id, values in rates.items():
        ratios = [v / r for v, r in zip(values, rates[REFERENCE_ID], strict=True)]
        rows.append(
            {
                "env_id": env_id,
                "steps_per_s": statistics.median(values),
                "ratio_cartpole": statistics.median(ratios),
                "ratio_min": min(ratios),
                "ratio_max": max(ratios),
            }
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    from dpf_gym.envs.ids import ENV_IDS

    parser = argparse.ArgumentParser(prog="dpf-gym bench env", description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=5000, help="steps per timing")
    parser.add_argument("--repeats", type=int, default=9, help="interleaved rounds (median)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.repeats < 1:
        parser.error("--steps and --repeats must be >= 1")

    rows = measure_interleaved(list(ENV_IDS), args.steps, args.repeats)
    if args.json:
        print(json.dumps(rows))
        return 0
    from rich.console import Console
    from rich.table import Table

    table = Table(
        title=f"env throughput ({args.steps} random steps, median of {args.repeats} "
        "interleaved rounds)"
    )
    table.add_column("env id")
    table.add_column("steps/s", justify="right")
    table.add_column("x CartPole-v1", justify="right")
    table.add_column("range", justify="right")
    table.add_column("us/step", justify="right")
    for row in rows:
        table.add_row(
            str(row["env_id"]),
            f"{row['steps_per_s']:,.0f}",
            f"{row['ratio_cartpole']:.2f}",
            f"{row['ratio_min']:.2f}-{row['ratio_max']:.2f}",
            f"{1e6 / float(row['steps_per_s']):.1f}",
        )
    Console().print(table)
    for label in ("dpf_gym/Dynamic600x600-v0", "dpf_gym/Dynamic600x600-v0" + NO_STUCK[0]):
        goal = next(r for r in rows if r["env_id"] == label)
        print(f"goal: {label} >= 0.40x CartPole-v1 -> {goal['ratio_cartpole']:.2f}x")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
