"""What the route input alone achieves: a robot that only follows the static route direction
that encoder versions 4 and 5 give the learned policy (unit speed along it), alone, through
the shared safety filter, or as the preferred velocity of the ORCA layer.

It is the reference for the learned policy's correction: on a world where this beats the
policy with the same layer, what the policy learnt on top of the route hurts there.

    python scripts/probe_route_follower.py --episodes 50 --modes alone,filter,orca \
        --env Dynamic600x600-v0 --env "Random-v0:movingai_map=den312d:cell_cm=10"

Seed ``i`` of the split plays on every world; episodes run in a process pool (the
outcomes do not depend on ``--workers``). The encoder's configuration is the single DAgger
policy's (``general_dagger``, version 4; ``--route-line-of-sight`` switches that one field on).
Tune seeds unless ``--split`` says otherwise: the probe chooses nothing, and on ``test`` it
is the no-learning reference beside a reported policy.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from multiprocessing import Pool

import numpy as np

import dpf_gym  # noqa: F401  (registers the ids)
from dpf_gym.agents.base import RobotFacts
from dpf_gym.agents.reset_info import agent_reset_info
from dpf_gym.evaluation.env_specs import make_env
from dpf_gym.rl.encoder import ObservationEncoder
from dpf_gym.rl.encoder_config import EncoderConfig
from dpf_gym.rl.policy import companion_path, shipped_policy_by_stem
from dpf_gym.seeds import SPLITS, split_seeds

MODES = ("alone", "filter", "orca")
OUTCOMES = ("success", "collision", "stuck", "timeout")


def _encoder_config(line_of_sight: bool) -> EncoderConfig:
    model = shipped_policy_by_stem("general_dagger")
    config = json.loads(companion_path(model, "config").read_text())
    return EncoderConfig.from_dict({**config["encoder"], "route_line_of_sight": line_of_sight})


def play(job: tuple[str, int, str, bool]) -> tuple[str, str, str]:
    """One episode: (world, mode, outcome)."""
    spec, seed, mode, line_of_sight = job
    env = make_env(spec)
    encoder = ObservationEncoder(_encoder_config(line_of_sight))
    observation, info = env.reset(seed=seed)
    reset_info = agent_reset_info(info)
    encoder.reset(reset_info)
    robot = RobotFacts.from_info(reset_info)
    safety = layer = None
    if mode == "filter":
        from dpf_gym.agents.safety import policy_safety_filter

        safety = policy_safety_filter(reset_info["map_prior"], robot)
    elif mode == "orca":
        from dpf_gym.agents.orca_agent import ORCALocalLayer, ORCAParams

        layer = ORCALocalLayer(
            reset_info["map_prior"], robot, ORCAParams().layer(), len(observation["obstacles_mask"])
        )
    try:
        while True:
            encoder.encode(observation)  # sets the route direction (version 4 and 5)
            action = encoder.route_direction.astype(np.float32)
            if safety is not None:
                action = safety.filter_command(observation, action)
            if layer is not None:
                speed = robot.max_speed_cm_s
                action = (layer.command(observation, action * speed) / speed).astype(np.float32)
            observation, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:  # outcomes as the runner names them
                outcome = info["metrics"]["outcome"]
                return spec, mode, outcome if terminated or outcome == "stuck" else "timeout"
    finally:
        env.close()


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", action="append", required=True, help="env id or spec")
    parser.add_argument("--episodes", type=int, default=50, help="seeds per world")
    parser.add_argument("--split", default="tune", choices=sorted(SPLITS))
    parser.add_argument("--modes", default=",".join(MODES), help=f"from {MODES}")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--route-line-of-sight",
        action="store_true",
        help="follow the route direction clipped to line of sight (EncoderConfig.route_line_of_sight)",
    )
    args = parser.parse_args(argv)
    modes = args.modes.split(",")
    unknown = [m for m in modes if m not in MODES]
    if unknown:
        parser.error(f"unknown modes {unknown}; valid: {list(MODES)}")
    seeds = split_seeds(args.split, args.episodes)
    jobs = [
        (spec, int(seed), mode, args.route_line_of_sight)
        for spec in args.env
        for mode in modes
        for seed in seeds
    ]
    with Pool(args.workers) as pool:
        counts = Counter(pool.map(play, jobs, chunksize=1))
    print(f"| world | {' | '.join(modes)} |")
    print("|---|" + "---:|" * len(modes))
    for spec in args.env:
        cells = []
        for mode in modes:
            n = {o: counts[(spec, mode, o)] for o in OUTCOMES}
            rest = ", ".join(f"{o} {n[o]}" for o in OUTCOMES[1:] if n[o])
            cells.append(f"{n['success']}/{args.episodes}" + (f" ({rest})" if rest else ""))
        print(f"| {spec} | {' | '.join(cells)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
