"""Learn a traffic prior (:mod:`dpf_gym.agents.traffic`) of a fixed-map env from an
agent's own observations on ``train`` seeds, and write it where the agents find it.

    python scripts/learn_traffic.py dpf_gym/Dynamic300x150-v0
    python scripts/learn_traffic.py dpf_gym/Dynamic600x600-v0

(600 train seeds in three rounds by default: the shipped priors, 47 s and 123 s on two
workers.) An interrupted or refused run leaves a prior already there as it was.

The learning agent is ``dpf_plus`` without a prior (``--agent`` to change it). A robot
sees only around the routes it drives, and ``dpf_plus`` alone nearly always drives the
shortest corridor, so the learning runs in ``--rounds`` rounds over fresh seeds: from the
second round on, the agent plans with the prior learnt so far (``--explore-agent``, a
heavy ``traffic.weight``), which sends it down the corridors the earlier rounds found
quiet or never saw, and their counts are added. Only ``train`` seeds are used, so the tune
and test splits stay unseen. Episodes run on ``--workers`` processes; the counts are
integers summed over episodes, so the file is the same for any number of workers. Writes
``dpf_gym/data/traffic/<env name>.npz`` (where the agents look for priors).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym

import dpf_gym  # noqa: F401
from dpf_gym.agents import traffic
from dpf_gym.agents.traffic import TRAFFIC_DIR, TrafficCounter, map_key
from dpf_gym.evaluation.runner import run_episode
from dpf_gym.seeds import split_seeds


def _learn(env_id: str, agent: str, seeds: list[int], directory: Path) -> TrafficCounter:
    traffic.TRAFFIC_DIR = directory  # where this round's agent looks for the prior
    traffic._found.clear()  # read the prior the last round wrote
    traffic._grids.clear()
    env = gym.make(env_id)
    _obs, info = env.reset(seed=seeds[0])
    tracking = env.unwrapped.config.sensors.tracking_range_cm  # the sensor's spec, not state
    counter = TrafficCounter(info["map_prior"], tracking, info["robot"]["control_dt_s"])
    try:
        for seed in seeds:
            _obs, info = env.reset(seed=seed)
            if map_key(info["map_prior"]) != counter.key:
                raise ValueError(
                    f"{env_id} has another map on train seed {seed} than on seed {seeds[0]}: "
                    "a traffic prior needs a fixed map (e.g. dpf_gym/Dynamic300x150-v0, or a "
                    "scenario file); random-map envs have none"
                )
            counter.start_episode()
            run_episode(env_id, agent, seed, env=env, on_step=lambda e, a, o, i: counter.observe(o))
    finally:
        env.close()
    return counter


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("env", help="a fixed-map env id, e.g. dpf_gym/Dynamic300x150-v0")
    parser.add_argument(
        "--episodes", type=int, default=600, help="train seeds (default 600, as shipped)"
    )
    parser.add_argument("--agent", default="dpf_plus:traffic.weight=0", help="learning agent")
    parser.add_argument(
        "--explore-agent",
        default="dpf_plus:traffic.weight=2",
        help="the agent of the second and later rounds (it plans with the prior so far)",
    )
    parser.add_argument("--rounds", type=int, default=3, help="learning rounds (default 3)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--dir",
        type=Path,
        default=TRAFFIC_DIR,
        help="where to write the prior, and where the later rounds' agent reads it "
        "(default: the package's, where the agents look)",
    )
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.rounds < 1 or args.episodes < args.rounds:
        parser.error("--episodes and --rounds must be at least 1, and --episodes >= --rounds")
    seeds = split_seeds("train", args.episodes)
    name = args.env.split("/")[-1]
    out = args.dir / f"{name}.npz"
    args.dir.mkdir(parents=True, exist_ok=True)
    # learn in a folder of its own: the agents of the later rounds read the prior learnt so
    # far from there (the first round learns without one), and a prior already at ``out``
    # stays as it is until the new one is complete
    work = Path(tempfile.mkdtemp(prefix=".learning-", dir=args.dir))
    began = time.perf_counter()
    total = None
    try:
        for r in range(args.rounds):
            agent = args.agent if r == 0 else args.explore_agent
            part = seeds[r :: args.rounds]
            workers = max(1, min(args.workers, len(part)))
            chunks = [part[k::workers] for k in range(workers)]
            if workers == 1:
                counters = [_learn(args.env, agent, chunks[0], work)]
            else:  # fresh processes each round: they read the prior written by the last
                with mp.get_context("spawn").Pool(workers) as pool:
                    jobs = [(args.env, agent, c, work) for c in chunks]
                    counters = pool.starmap(_learn, jobs)
            for other in counters:
                if total is None:
                    total = other
                else:
                    total.merge(other)
            agents = [args.agent] + [args.explore_agent] * (args.rounds > 1)
            prior = total.prior(
                env_id=args.env, agents=agents, rounds=r + 1, split="train", seeds=len(seeds)
            )
            prior.save(work / out.name)
            print(f"round {r + 1}: {len(part)} episodes of {agent}", flush=True)
        os.replace(work / out.name, out)
    except ValueError as exc:
        print(f"learn_traffic: {exc}", file=sys.stderr)
        return 2
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(
        f"{out}: {total.episodes} train episodes, {total.steps} steps, "
        f"{total.sightings} sightings, mean body radius {prior.body_radius_cm:.1f} cm "
        f"({time.perf_counter() - began:.0f} s)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
