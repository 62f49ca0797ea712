"""D-PF's success at other robot speeds, on the tune split (issue: robot facts from the env).

Agents read the robot's maximum speed and control period from ``info["robot"]``; this runs
D-PF with its default parameters on ``dpf_gym/Dynamic600x600-v0`` at several
``max_speed_cm_s`` values on the same tune-split seeds and prints the success rate of each
with its Wilson 95% interval. Usage::

    python scripts/speed_robustness.py [--episodes 50] [--speeds 5,8,12] [--agent dpf]
"""

from __future__ import annotations

import argparse

import gymnasium as gym

import dpf_gym  # noqa: F401
from dpf_gym.evaluation.runner import run_episode
from dpf_gym.evaluation.stats import wilson_interval
from dpf_gym.seeds import split_seeds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="dpf_gym/Dynamic600x600-v0")
    parser.add_argument("--agent", default="dpf")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--speeds", default="5,8,12")
    parser.add_argument("--split", default="tune")
    args = parser.parse_args()
    seeds = split_seeds(args.split, args.episodes)
    print(f"{args.agent} on {args.env}, {args.split} seeds {seeds[0]}-{seeds[-1]}")
    print("| max_speed_cm_s | success | 95% Wilson | collisions | timeouts/stuck |")
    print("|---:|---:|---:|---:|---:|")
    for speed in (float(v) for v in args.speeds.split(",")):
        env = gym.make(args.env, max_speed_cm_s=speed)
        outcomes = [run_episode(args.env, args.agent, s, env=env).outcome for s in seeds]
        env.close()
        ok = outcomes.count("success")
        low, high = wilson_interval(ok, len(outcomes))
        other = len(outcomes) - ok - outcomes.count("collision")
        print(
            f"| {speed:g} | {ok}/{len(outcomes)} ({100 * ok / len(outcomes):.0f}%) | "
            f"[{100 * low:.0f}, {100 * high:.0f}] | {outcomes.count('collision')} | {other} |"
        )


if __name__ == "__main__":
    main()
