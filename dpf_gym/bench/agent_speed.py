"""Agent speed: D-PF's initial plan against one distance field, and per-step decision times.

Two measurements, both in this process:

1. **D-PF initial plan** on the ``dpf_gym/Dynamic600x600-v0`` preset (600 x 600 cells): the
   median time of ``DynamicDPFAgent.reset`` (candidate paths = two Dijkstra fields + via-node
   selection, path-net, eq. 6 selection), warm (the static map's distance transform cached,
   as on every episode after the first of a fixed map) and cold (cache cleared, the
   transform included), against the median time of one full
   :func:`dpf_gym.planning.distance_field` on the same grid. The goal is a ratio <= 3
   (two fields are unavoidable for the via-node method, so <= 3 leaves one field's worth
   for the rest). The components are timed too.
2. **Per-step decision time** of every planner agent: each ``predict`` call timed with
   ``perf_counter`` over whole episodes (``--episodes`` seeds per env) on the static
   300x150 and dynamic 600x600 presets: median, 95th percentile and maximum, plus the reset
   (planning) time. Goal for D-PF: median <= 1 ms, never more than the 0.1 s control period.
   The learned agent ``rl`` is timed too when stable-baselines3 is installed (the ``rl``
   extra): the policy each id plays by default (on the 600x600 map the general ensemble
   through the shared safety filter), with one torch thread; goal < 1 ms a step.
   The goals are in milliseconds, which depend on the machine, so the run also times
   CartPole-v1's ``step`` (:func:`dpf_gym.bench.env_throughput.measure`, before and after
   the agents) and prints each median decision in CartPole steps, a figure that compares
   better across machines (CartPole ran at 36k to 100k steps/s on this project's 2-core
   machines, with the same code, within one session too); the ``interleaved`` column
   times a round of CartPole before every episode instead, so that a slow spell of the
   machine hits both sides of the ratio.

Run with ``dpf-gym bench agents`` or ``python benchmarks/agent_speed.py``; ``--json PATH``
also writes the figures as JSON.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Sequence

import gymnasium as gym
import numpy as np

import dpf_gym.rl  # noqa: F401 - registers the "rl" agent (and the env ids)
from dpf_gym.agents import make_agent
from dpf_gym.agents.tracking import StaticMap
from dpf_gym.bench.env_throughput import REFERENCE_ID, StepTimer
from dpf_gym.bench.env_throughput import measure as env_steps_per_s
from dpf_gym.planning import build_path_net, candidate_paths, distance_field

PLANNERS = ("astar", "dijkstra", "pf", "dpf", "dpf_plus", "orca", "dwa", "dstar_lite")
#: every agent this benchmark can time: the planners and the learned agent
AGENT_CHOICES = (*PLANNERS, "rl")
ENVS = ("dpf_gym/Static300x150-v0", "dpf_gym/Dynamic600x600-v0")
PLAN_ENV = "dpf_gym/Dynamic600x600-v0"


def _has_sb3() -> bool:
    import importlib.util

    return importlib.util.find_spec("stable_baselines3") is not None


def _median_ms(values: Sequence[float]) -> float:
    return 1e3 * statistics.median(values)


def measure_initial_plan(repeats: int) -> dict[str, float]:
    """Median times (ms) of D-PF's reset and its parts vs one distance field, 600x600."""
    env = gym.make(PLAN_ENV)
    agent = make_agent("dpf", env.observation_space, env.action_space)
    try:  # dpf_plus needs navground (the baselines extra)
        plus = make_agent("dpf_plus", env.observation_space, env.action_space)
    except ImportError:
        plus = None
    params = agent.params
    observation, info = env.reset(seed=0)
    agent.reset(observation, info)  # compile / load the kernels
    if plus is not None:
        plus.reset(observation, info)
    field_t, cands_t, net_t, warm_t, cold_t, plus_t = [], [], [], [], [], []
    for seed in range(repeats):
        observation, info = env.reset(seed=seed)
        static_map = StaticMap(info["map_prior"], params.margin_cm)
        free = static_map.plan_free
        start = static_map.cell(observation["position"])
        goal = static_map.cell(observation["goal"])
        started = time.perf_counter()
        candidates = candidate_paths(
            free,
            start,
            goal,
            static_map.prior,
            start_cm=observation["position"],
            goal_cm=observation["goal"],
            **params.paths.candidate_kwargs(),  # exactly what the agent's reset asks for
        )
        cands_t.append(time.perf_counter() - started)
        started = time.perf_counter()
        build_path_net(
            candidates.paths_cm,
            free,
            static_map.prior,
            **params.paths.path_net_kwargs(),
        )
        net_t.append(time.perf_counter() - started)
        started = time.perf_counter()
        distance_field(free, goal)
        field_t.append(time.perf_counter() - started)
        started = time.perf_counter()
        agent.reset(observation, info)
        warm_t.append(time.perf_counter() - started)
        if plus is not None:  # its reset, map cached: taut candidates, eq. 6, ORCA layer
            started = time.perf_counter()
            plus.reset(observation, info)
            plus_t.append(time.perf_counter() - started)
        StaticMap.clear_cache()
        started = time.perf_counter()
        agent.reset(observation, info)
        cold_t.append(time.perf_counter() - started)
    env.close()
    field = _median_ms(field_t)
    return {
        "distance_field_ms": field,
        "candidates_ms": _median_ms(cands_t),
        "path_net_ms": _median_ms(net_t),
        "reset_warm_ms": _median_ms(warm_t),
        "reset_cold_ms": _median_ms(cold_t),
        # per-seed ratios (field and reset timed back to back), then the median: a slow
        # spell of a shared machine then inflates both sides of a ratio alike
        "ratio_warm": statistics.median(w / f for w, f in zip(warm_t, field_t, strict=True)),
        "ratio_cold": statistics.median(c / f for c, f in zip(cold_t, field_t, strict=True)),
        "n_candidates": len(candidates.paths_cm),
        **(
            {
                "dpf_plus_reset_warm_ms": _median_ms(plus_t),
                "dpf_plus_ratio_warm": statistics.median(
                    w / f for w, f in zip(plus_t, field_t, strict=True)
                ),
            }
            if plus_t
            else {}
        ),
    }


def _run(env: gym.Env, agent, seed: int, steps: list[float], resets: list[float]) -> None:
    """One episode; appends the reset time and every predict time (s)."""
    observation, info = env.reset(seed=seed)
    started = time.perf_counter()
    agent.reset(observation, info)
    resets.append(time.perf_counter() - started)
    while True:
        started = time.perf_counter()
        action, _ = agent.predict(observation)
        steps.append(time.perf_counter() - started)
        observation, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated or agent.stats()["stuck"]:
            break


def measure_steps(
    env_id: str, name: str, episodes: int, reference: StepTimer | None = None
) -> dict[str, float]:
    """Per-step decision times (ms) of one agent over whole episodes.

    With a ``reference`` timer (CartPole-v1), a round of its steps is timed before every
    episode, and ``median_cartpole_steps_interleaved`` is the median over the episodes of
    the episode's median decision time in CartPole steps of the round just before it: a
    slow spell of a shared machine then slows the reference and the agent alike."""
    env = gym.make(env_id)
    params = {"env_id": env_id} if name == "rl" else {}  # rl plays the policy shipped for it
    agent = make_agent(name, env.observation_space, env.action_space, **params)
    # one untimed warm-up episode, so that every kernel (replanning included) is compiled or
    # loaded from numba's cache before timing: compilation happens once per installation
    _run(env, agent, 10_000, [], [])
    steps: list[float] = []
    resets: list[float] = []
    ratios: list[float] = []
    for seed in range(episodes):
        rate = reference.rate(seed) if reference is not None else 0.0
        first = len(steps)
        _run(env, agent, seed, steps, resets)
        ratios.append(statistics.median(steps[first:]) * rate)
    env.close()
    values = np.array(steps) * 1e3
    interleaved = {"median_cartpole_steps_interleaved": statistics.median(ratios)}
    return {
        **(interleaved if reference is not None else {}),
        "steps": int(len(values)),
        "median_ms": float(np.median(values)),
        "p95_ms": float(np.percentile(values, 95)),
        "p99_ms": float(np.percentile(values, 99)),
        "max_ms": float(values.max()),
        "reset_median_ms": _median_ms(resets),
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="dpf-gym bench agents", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--repeats", type=int, default=9, help="D-PF resets timed (seeds)")
    parser.add_argument("--episodes", type=int, default=3, help="episodes per agent and env")
    parser.add_argument(
        "--agents", nargs="+", default=None, choices=AGENT_CHOICES, help="default: all"
    )
    parser.add_argument("--json", default=None, help="also write the figures to this file")
    args = parser.parse_args(list(argv) if argv is not None else None)
    if args.agents is None:
        args.agents = [*PLANNERS, *(("rl",) if _has_sb3() else ())]

    plan = measure_initial_plan(args.repeats)
    print(f"D-PF initial plan on {PLAN_ENV} (median of {args.repeats} seeds)")
    print(f"  one distance_field        {plan['distance_field_ms']:8.1f} ms")
    print(
        f"  candidate paths           {plan['candidates_ms']:8.1f} ms  (2 fields + via selection)"
    )
    print(f"  path-net                  {plan['path_net_ms']:8.1f} ms")
    print(
        f"  reset, map cached         {plan['reset_warm_ms']:8.1f} ms  "
        f"ratio {plan['ratio_warm']:.2f} x field (goal <= 3)"
    )
    print(
        f"  reset, cold (with EDT)    {plan['reset_cold_ms']:8.1f} ms  "
        f"ratio {plan['ratio_cold']:.2f} x field"
    )
    print(f"  candidates                {plan['n_candidates']:8d}")
    if "dpf_plus_ratio_warm" in plan:
        print(
            f"  dpf_plus reset, cached    {plan['dpf_plus_reset_warm_ms']:8.1f} ms  "
            f"ratio {plan['dpf_plus_ratio_warm']:.2f} x field (goal <= 3)"
        )

    steps: dict[str, dict[str, dict[str, float]]] = {}
    before = env_steps_per_s(REFERENCE_ID, 5000, 5)
    reference = StepTimer(REFERENCE_ID, 2000, 0)  # a round of CartPole before every episode
    for env_id in ENVS:
        for name in args.agents:
            steps.setdefault(env_id, {})[name] = measure_steps(
                env_id, name, args.episodes, reference
            )
    reference.env.close()
    cartpole = statistics.median([before, env_steps_per_s(REFERENCE_ID, 5000, 5)])
    step_ms = 1e3 / cartpole
    print(
        f"\nPer-step decision time ({args.episodes} episodes per agent and env; "
        f"{REFERENCE_ID} steps at {cartpole:,.0f}/s, {1e3 * step_ms:.1f} us, in this run)"
    )
    print(
        f"  {'env':28s} {'agent':9s} {'steps':>6s} {'median':>9s} {'p95':>9s} {'p99':>9s} "
        f"{'max':>9s} {'reset':>9s} {'median/CartPole step':>21s} {'interleaved':>12s}"
    )
    for env_id, by_agent in steps.items():
        for name, figures in by_agent.items():
            figures["median_cartpole_steps"] = figures["median_ms"] / step_ms
            print(
                f"  {env_id:28s} {name:9s} {figures['steps']:6d} "
                f"{figures['median_ms']:7.3f}ms {figures['p95_ms']:7.3f}ms "
                f"{figures['p99_ms']:7.3f}ms "
                f"{figures['max_ms']:7.2f}ms {figures['reset_median_ms']:7.1f}ms "
                f"{figures['median_cartpole_steps']:20.1f}x "
                f"{figures['median_cartpole_steps_interleaved']:11.1f}x"
            )
    print(
        "  (interleaved: each episode's median in CartPole steps of a round timed just before "
        "it, median over the episodes)"
    )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump(
                {"initial_plan": plan, "steps": steps, "cartpole_steps_per_s": cartpole},
                handle,
                indent=2,
            )
    return 0
