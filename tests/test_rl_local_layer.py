"""The rl agent's optional local layers: the shared safety filter and the ORCA layer.

A policy that drives straight at the goal at full speed meets a body that crosses its line
(phased to meet a robot at full speed, the paper's "accidental" obstacle): alone it collides;
through either layer the same policy reaches the goal without contact.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.wrappers import TimeLimit

import dpf_gym.rl  # noqa: F401 - registers the "rl" agent
from dpf_gym.agents import make_agent
from dpf_gym.agents.reset_info import agent_reset_info
from dpf_gym.config import EnvConfig, MovingBodyConfig, WorldConfig
from dpf_gym.envs.dynamic_grid_env import DynamicGridEnv

pytest.importorskip("stable_baselines3")

CROSSER = MovingBodyConfig(
    motion="crossing",
    radius_cm=12.0,
    waypoints_cm=((150.0, 20.0), (150.0, 130.0)),
    speed_cm_s_range=(8.0, 8.0),
    crossing_jitter_s=0.0,
)


def _env() -> gym.Env:
    world = WorldConfig(
        width_cm=300.0,
        height_cm=150.0,
        start_cm=(30.0, 75.0),
        goal_cm=(270.0, 75.0),
        start_goal_jitter_cm=0.0,
        moving_bodies=(CROSSER,),
    )
    return TimeLimit(DynamicGridEnv(config=EnvConfig(world=world)), max_episode_steps=800)


def _straight_at_goal(observation, deterministic=True):
    offset = np.asarray(observation["goal"], float) - np.asarray(observation["position"], float)
    return (offset / max(np.linalg.norm(offset), 1e-9)).astype(np.float32)


def _episode(**params) -> tuple[str, int]:
    env = _env()
    agent = make_agent(
        "rl", env.observation_space, env.action_space, general=True, allow_other_env=True, **params
    )
    agent.policy.act = _straight_at_goal  # the policy under test: blind to the body
    observation, info = env.reset(seed=3)
    agent.reset(observation, agent_reset_info(info, agent))
    steps = 0
    while True:
        action, _ = agent.predict(observation, deterministic=True)
        observation, _, terminated, truncated, info = env.step(action)
        steps += 1
        if terminated or truncated:
            outcome = info["metrics"]["outcome"] if terminated else "timeout"
            return outcome, int(info["metrics"].get("collisions", 0))


def test_a_blind_policy_collides_and_either_local_layer_keeps_it_off_the_body():
    assert _episode(safety_filter=False)[0] == "collision"
    assert _episode(safety_filter=True) == ("success", 0)
    # the shipped general policy (an ensemble) records the filter as its layer: unset, it is on
    assert _episode() == ("success", 0)
    pytest.importorskip("navground.core")
    assert _episode(orca_layer=True) == ("success", 0)
    env = _env()
    orca = make_agent("rl", env.observation_space, env.action_space, general=True, orca_layer=True)
    assert orca.safety_filter is False  # the ORCA layer replaces the recorded filter


def test_two_local_layers_are_refused_by_name():
    env = _env()
    with pytest.raises(ValueError, match="orca_layer=True and safety_filter=True"):
        make_agent(
            "rl", env.observation_space, env.action_space, orca_layer=True, safety_filter=True
        )
    with pytest.raises(ValueError, match="orca_layer"):
        make_agent("rl", env.observation_space, env.action_space, orca_layer="yes")
    with pytest.raises(ValueError, match="safety_horizon_cm"):
        make_agent("rl", env.observation_space, env.action_space, safety_horizon_cm=-1.0)
