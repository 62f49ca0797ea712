"""How often an ensemble's gate opens: the share of steps on which the ``rl`` agent acted with
its members' mean correction rather than the route alone, per world, with the outcomes.

It says how much of an ensemble's success on a world is learnt and how much is its fallback
(the clipped route through the shared safety filter): where the gate seldom opens, the robot
is a route follower.

    python scripts/ensemble_gate_share.py --episodes 100 --split test \
        --env Dynamic600x600-v0 --env "Random-v0:movingai_map=den312d:cell_cm=10"

The agent is ``--agent`` (default ``rl:general=true``, the shipped general ensemble as ``rl``
plays it). Seed ``i`` of the split plays on every world; episodes run in a process pool (the
figures do not depend on ``--workers``). It chooses nothing, so it may describe test seeds.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter, defaultdict
from multiprocessing import Pool

import dpf_gym  # noqa: F401  (registers the ids)
from dpf_gym.evaluation.runner import run_episode
from dpf_gym.seeds import SPLITS, split_seeds


def play(job: tuple[str, str, int]) -> tuple[str, str, int, int]:
    """One episode, as compare plays it: (world, outcome, steps acted, steps with the gate
    open)."""
    spec, agent_spec, seed = job
    seen: list = []

    def keep_agent(env, agent, observation, info) -> None:
        if not seen:
            if not agent.policy.members:
                raise SystemExit(f"{agent_spec} plays {agent.model_path}: not an ensemble")
            seen.append(agent)

    record = run_episode(spec, agent_spec, seed, on_step=keep_agent)
    return spec, record.outcome, seen[0].policy.steps, seen[0].policy.gate_open


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", action="append", required=True, help="env id or spec")
    parser.add_argument("--episodes", type=int, default=20, help="seeds per world")
    parser.add_argument("--split", default="tune", choices=sorted(SPLITS))
    parser.add_argument("--agent", default="rl:general=true", help="an rl spec of an ensemble")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    if not args.agent.startswith("rl"):
        parser.error(f"--agent {args.agent!r} is not an rl agent spec")
    seeds = split_seeds(args.split, args.episodes)
    jobs = [(spec, args.agent, int(seed)) for spec in args.env for seed in seeds]
    with Pool(args.workers) as pool:
        results = pool.map(play, jobs, chunksize=1)
    outcomes: dict[str, Counter] = defaultdict(Counter)
    steps: Counter = Counter()
    opened: Counter = Counter()
    opened_in_successes: Counter = Counter()
    steps_in_successes: Counter = Counter()
    for spec, outcome, acted, gate_open in results:
        outcomes[spec][outcome] += 1
        steps[spec] += acted
        opened[spec] += gate_open
        if outcome == "success":
            steps_in_successes[spec] += acted
            opened_in_successes[spec] += gate_open
    print(f"{args.agent}, {args.episodes} {args.split} seeds per world")
    print("| world | gate open (% of steps) | in successes | success | other outcomes |")
    print("|---|---:|---:|---:|---|")
    for spec in args.env:
        share = 100.0 * opened[spec] / max(steps[spec], 1)
        in_ok = 100.0 * opened_in_successes[spec] / max(steps_in_successes[spec], 1)
        rest = ", ".join(f"{o} {n}" for o, n in sorted(outcomes[spec].items()) if o != "success")
        ok = outcomes[spec]["success"]
        print(f"| {spec} | {share:.1f} | {in_ok:.1f} | {ok}/{args.episodes} | {rest} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
