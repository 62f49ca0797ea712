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
a reset (about 9 ms on the 600x600 map, most of it the goal's cost-to-go field, which has
to settle nearly every cell there: start and goal lie in opposite corners) every 300 steps. The second row is the stepping rate the benchmark measured before that rule existed.

Resets are timed as well: the median of every reset the step timings made (one per episode
end), per id, and the median of ``--reset-repeats`` seeded resets of ``Random-v0`` at
600 x 600 cm and 3000 x 3000 cm (a new world every reset, so nothing is reused between them).

Usage: ``dpf-gym bench env [--steps N] [--repeats R] [--reset-repeats N] [--json]``
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import gymnasium as gym

__all__ = ["RESET_SIZES_CM", "StepTimer", "measure", "measure_interleaved", "main", "reset_medians"]

REFERENCE_ID = "CartPole-v1"
RANDOM_ID = "dpf_gym/Random-v0"
#: the ``Random-v0`` world sizes (width, height in cm) whose resets are timed apart
RESET_SIZES_CM: tuple[tuple[float, float], ...] = ((600.0, 600.0), (3000.0, 3000.0))


class StepTimer:
    """One env and its pre-drawn actions, timed ``steps`` steps at a time."""

    def __init__(self, env_id: str, steps: int, seed: int, **kwargs) -> None:
        self.env = gym.make(env_id, **kwargs)
        self.env.action_space.seed(seed)
        self.actions = [self.env.action_space.sample() for _ in range(steps)]
        self.seed = seed
        #: seconds taken by each reset that ended an episode inside :meth:`rate`
        self.reset_times: list[float] = []
        self.env.reset(seed=seed)
        for _ in range(3):  # warm-up: compiled kernels, caches
            self.env.step(self.actions[0])

    def rate(self, repeat: int) -> float:
        """Steps per second over the pre-drawn actions (resets included); each reset's
        duration is appended to :attr:`reset_times`."""
        env = self.env
        env.reset(seed=self.seed + repeat)
        clock = time.perf_counter
        reset_times = self.reset_times
        started = clock()
        for action in self.actions:
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                reset_started = clock()
                env.reset()
                reset_times.append(clock() - reset_started)
        return len(self.actions) / (clock() - started)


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
        resets = timers[env_id].reset_times
        rows.append(
            {
                "env_id": env_id,
                "steps_per_s": statistics.median(values),
                "ratio_cartpole": statistics.median(ratios),
                "ratio_min": min(ratios),
                "ratio_max": max(ratios),
                "resets": len(resets),
                "reset_ms": 1e3 * statistics.median(resets) if resets else float("nan"),
            }
        )
    return rows


def reset_medians(
    sizes_cm: tuple[tuple[float, float], ...] = RESET_SIZES_CM, repeats: int = 5, seed: int = 0
) -> list[dict[str, float | str]]:
    """Median reset time (ms) of ``Random-v0`` at each ``(width, height)`` in ``sizes_cm``,
    over ``repeats`` resets with seeds ``seed + 1 ...`` (after one untimed reset that loads
    the compiled kernels)."""
    rows = []
    for width, height in sizes_cm:
        env = gym.make(RANDOM_ID, width_cm=width, height_cm=height)
        env.reset(seed=seed)
        times = []
        for repeat in range(repeats):
            started = time.perf_counter()
            env.reset(seed=seed + 1 + repeat)
            times.append(time.perf_counter() - started)
        env.close()
        rows.append(
            {
                "env_id": f"{RANDOM_ID} {width:g}x{height:g} cm",
                "resets": repeats,
                "reset_ms": 1e3 * statistics.median(times),
            }
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    from dpf_gym.envs.ids import ENV_IDS

    parser = argparse.ArgumentParser(prog="dpf-gym bench env", description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=5000, help="steps per timing")
    parser.add_argument("--repeats", type=int, default=9, help="interleaved rounds (median)")
    parser.add_argument(
        "--reset-repeats", type=int, default=5, help="timed resets of Random-v0 per size (median)"
    )
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.repeats < 1 or args.reset_repeats < 1:
        parser.error("--steps, --repeats and --reset-repeats must be >= 1")

    rows = measure_interleaved(list(ENV_IDS), args.steps, args.repeats)
    reset_rows = reset_medians(repeats=args.reset_repeats)
    if args.json:
        print(json.dumps([*rows, *reset_rows]))
        return 0
    _print_tables(args, rows, reset_rows)
    return 0


def _print_tables(args: argparse.Namespace, rows: list[dict], reset_rows: list[dict]) -> None:
    """The step table, the reset table and the goal lines."""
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
    table.add_column("resets", justify="right")
    table.add_column("reset ms (median)", justify="right")
    for row in rows:
        table.add_row(
            str(row["env_id"]),
            f"{row['steps_per_s']:,.0f}",
            f"{row['ratio_cartpole']:.2f}",
            f"{row['ratio_min']:.2f}-{row['ratio_max']:.2f}",
            f"{1e6 / float(row['steps_per_s']):.1f}",
            str(row["resets"]),
            f"{row['reset_ms']:.2f}",
        )
    console = Console()
    console.print(table)
    resets = Table(title=f"reset time (median of {args.reset_repeats} seeded resets)")
    resets.add_column("world")
    resets.add_column("reset ms (median)", justify="right")
    for row in reset_rows:
        resets.add_row(str(row["env_id"]), f"{row['reset_ms']:.1f}")
    console.print(resets)
    for label in ("dpf_gym/Dynamic600x600-v0", "dpf_gym/Dynamic600x600-v0" + NO_STUCK[0]):
        goal = next(r for r in rows if r["env_id"] == label)
        print(f"goal: {label} >= 0.40x CartPole-v1 -> {goal['ratio_cartpole']:.2f}x")
    limits = {"dpf_gym/Dynamic600x600-v0": 3.0, f"{RANDOM_ID} 600x600 cm": 15.0}
    limits[f"{RANDOM_ID} 3000x3000 cm"] = 300.0
    for row in [*rows, *reset_rows]:
        if row["env_id"] in limits:
            limit = limits[str(row["env_id"])]
            print(f"goal: {row['env_id']} reset <= {limit:g} ms -> {row['reset_ms']:.2f} ms")


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
