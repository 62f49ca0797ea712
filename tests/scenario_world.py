"""A scenario env from YAML text, for tests that build small synthetic worlds."""

from __future__ import annotations

from contextlib import contextmanager

import gymnasium as gym

import dpf_gym  # noqa: F401


@contextmanager
def open_scenario(tmp_path_factory, text: str, name: str = "world"):
    """``(env, observation, info)`` of ``dpf_gym/Scenario-v0`` on ``text``, reset with seed 0;
    the env is closed on leaving the block."""
    path = tmp_path_factory.mktemp(name) / "world.yaml"
    path.write_text(text)
    env = gym.make("dpf_gym/Scenario-v0", scenario=str(path))
    observation, info = env.reset(seed=0)
    try:
        yield env, observation, info
    finally:
        env.close()


def scenario_text(name: str, blocks: str, start_cm, goal_cm, size_cm=(300, 150)) -> str:
    """The YAML of a world without moving bodies: ``blocks`` as YAML (``"[]"``, or
    ``"[[x0, y0, x1, y1], ...]"``), the robot of the presets (10 cm, 8 cm/s), no jitter."""
    return (
        f"name: {name}\n"
        f"map: {{size_cm: [{size_cm[0]}, {size_cm[1]}], blocks: {blocks}}}\n"
        "robot: {radius_cm: 10, max_speed_cm_s: 8}\n"
        f"start_cm: [{start_cm[0]}, {start_cm[1]}]\n"
        f"goal_cm: [{goal_cm[0]}, {goal_cm[1]}]\n"
        "jitter_cm: 0\n"
        "moving: []\n"
        "max_episode_steps: 600\n"
    )
