"""Env throughput: steps/s of every dpf_gym id against CartPole-v1, measured in one run.

Protocol, identical for every env: ``gym.make(id)`` with its default wrappers, random actions
drawn up front from the env's own action space (so the sampler's cost is not timed), no
rendering, resets included whenever an episode ends. The median of ``--repeats`` timings of
``--steps`` steps is reported, with the ratio to CartPole-v1's median.

Usage: ``dpf-gym bench env [--steps N] [--repeats R] [--json]``
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import gymnasium as gym

__all__ = ["measure", "main"]


def measure(env_id: str, steps: int, repeats: int, seed: int = 0, **kwargs) -> float:
    """Median steps/s of ``env_id`` over ``repeats`` runs of ``steps`` random steps."""
    env = gym.make(env_id, **kwargs)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps)]
    rates = []
    env.reset(seed=seed)
    for _ in range(3):  # warm-up: compiled kernels, caches
        env.step(actions[0])
    for repeat in range(repeats):
        env.reset(seed=seed + repeat)
        started = time.perf_counter()
        for action in actions:
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        rates.append(steps / (time.perf_counter() - started))
    env.close()
    return statistics.median(rates)


def main(argv: list[str] | None = None) -> int:
    import dpf_gym

    parser = argparse.ArgumentParser(prog="dpf-gym bench env", description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=5000, help="steps per timing")
    parser.add_argument("--repeats", type=int, default=5, help="timings per env (median)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.repeats < 1:
        parser.error("--steps and --repeats must be >= 1")

    reference = measure("CartPole-v1", args.steps, args.repeats)
    rows = [("CartPole-v1", reference, 1.0)]
    for env_id in dpf_gym.ENV_IDS:
        rate = measure(env_id, args.steps, args.repeats)
        rows.append((env_id, rate, rate / reference))
    if args.json:
        print(
            json.dumps([{"env_id": e, "steps_per_s": r, "ratio_cartpole": q} for e, r, q in rows])
        )
        return 0
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"env throughput ({args.steps} random steps, median of {args.repeats})")
    table.add_column("env id")
    table.add_column("steps/s", justify="right")
    table.add_column("x CartPole-v1", justify="right")
    table.add_column("us/step", justify="right")
    for env_id, rate, ratio in rows:
        table.add_row(env_id, f"{rate:,.0f}", f"{ratio:.2f}", f"{1e6 / rate:.1f}")
    Console().print(table)
    goal = next(q for e, _, q in rows if e == "dpf_gym/Dynamic600x600-v0")
    print(f"goal: Dynamic600x600-v0 >= 0.40x CartPole-v1 -> {goal:.2f}x")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
