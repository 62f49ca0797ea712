"""Time the RL agent's per-step cost: observation encoding and policy inference (one torch thread).

``PYTHONPATH=. python scripts/bench_rl_inference.py [--env ID] [--version 4] [--model DIR_OR_ZIP] [--steps N] [--agent SPEC ...]``

Without ``--model`` it times an untrained PPO policy of the training default size
(``net_arch [128, 128]``) on the encoder's vector: the cost does not depend on the weights.
Prints microseconds per step for ``encode``, ``model.predict`` and both (``act``). Each
``--agent SPEC`` (``rl:general=true:safety_filter=true``) also times that agent's whole
``predict`` on the same observations: the policy and its local layer.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch

import dpf_gym  # noqa: F401  (registers the ids)
from dpf_gym.rl.encoder import ObservationEncoder
from dpf_gym.rl.encoder_config import EncoderConfig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="dpf_gym/Dynamic600x600-v0")
    parser.add_argument("--version", type=int, default=4, choices=(1, 2, 3, 4))
    parser.add_argument("--model", default=None, help="a model written by dpf-gym train")
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--agent", action="append", default=[], help="an rl agent spec to time")
    args = parser.parse_args()
    torch.set_num_threads(1)
    env = gym.make(args.env)
    observation, info = env.reset(seed=1_000_000)  # a tune-split seed
    if args.model is not None:
        from dpf_gym.rl.policy import load_policy

        policy = load_policy(args.model, env.observation_space)
        encoder, model = policy.encoder, policy.model
    else:
        from stable_baselines3 import PPO

        config = EncoderConfig.from_space(
            env.observation_space, 8.0, version=args.version, robot=info["robot"]
        )
        encoder = ObservationEncoder(config)
        probe = gym.make(args.env)
        from dpf_gym.rl.wrappers import FlatObservation

        model = PPO(
            "MlpPolicy",
            FlatObservation(probe, ObservationEncoder(config)),
            policy_kwargs={"net_arch": [128, 128]},
            device="cpu",
        )
    started = time.perf_counter()
    encoder.reset(info)
    reset_s = time.perf_counter() - started
    observations = []
    for _ in range(args.steps):
        observations.append(observation)
        observation, _, terminated, truncated, info = env.step(env.action_space.sample())
        if terminated or truncated:
            observation, info = env.reset()
            encoder.reset(info)
    encoder.reset(env.reset(seed=1_000_000)[1])
    vectors = [encoder.encode(o) for o in observations]
    for vector in vectors[:50]:
        model.predict(vector, deterministic=True)  # warm-up
    timings = {}
    started = time.perf_counter()
    for o in observations:
        encoder.encode(o)
    timings["encode"] = time.perf_counter() - started
    started = time.perf_counter()
    for vector in vectors:
        model.predict(vector, deterministic=True)
    timings["predict"] = time.perf_counter() - started
    started = time.perf_counter()
    for o in observations:
        model.predict(encoder.encode(o), deterministic=True)
    timings["act"] = time.perf_counter() - started
    if args.agent:
        from dpf_gym.agents import make_agent
        from dpf_gym.agents.reset_info import agent_reset_info

        _, info = env.reset(seed=1_000_000)
        for spec in args.agent:
            agent = make_agent(spec, env.observation_space, env.action_space, env_id=args.env)
            agent.reset(observations[0], agent_reset_info(info, agent))
            for o in observations[:50]:
                agent.predict(o)  # warm-up (compiles the filter)
            started = time.perf_counter()
            for o in observations:
                agent.predict(o)
            timings[spec] = time.perf_counter() - started
    print(
        f"{args.env}, encoder version {encoder.config.version} ({encoder.size} features), "
        f"torch threads {torch.get_num_threads()}, {len(observations)} steps: "
        + ", ".join(f"{k} {v / len(observations) * 1e6:.0f} us" for k, v in timings.items())
        + f"; encoder reset {reset_s * 1e3:.1f} ms"
        + f"; mean |vector| {np.mean(np.abs(vectors)):.3f}"
    )


if __name__ == "__main__":
    main()
