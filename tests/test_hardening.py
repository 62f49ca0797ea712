"""Issue 15 (hardening): nothing accepted that breaks the physics, no run overwritten, one
clear line for every bad input. One test per behaviour a user relies on."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import dpf_gym  # noqa: F401

ZERO = np.zeros(2, dtype=np.float32)


# -- 11. Gymnasium conventions ---------------------------------------------------------------
def test_step_after_termination_raises_until_reset() -> None:
    # start 1 cm from the goal: the first step terminates with success
    env = gym.make(
        "dpf_gym/Static300x150-v0", start_cm=(279.0, 130.0), start_goal_jitter_cm=0.0
    )
    env.reset(seed=0)
    *_, terminated, truncated, info = env.step(ZERO)
    assert terminated and info["metrics"]["outcome"] == "success"
    for stepper in (env, env.unwrapped):  # through the registered wrappers and without them
        with pytest.raises(RuntimeError, match="reset"):
            stepper.step(ZERO)
    env.reset(seed=1)
    env.step(ZERO)  # a new episode steps again


def test_step_after_collision_termination_raises() -> None:
    env = gym.make("dpf_gym/Static300x150-v0").unwrapped
    env.reset(seed=0)
    terminated = False
    for _ in range(400):
        *_, terminated, _, info = env.step(np.array([0.0, -1.0], dtype=np.float32))
        if terminated:
            break
    assert terminated and info["metrics"]["outcome"] == "collision"
    with pytest.raises(RuntimeError, match="reset"):
        env.step(ZERO)


def test_step_after_truncation_raises_until_reset() -> None:
    env = gym.make("dpf_gym/Static300x150-v0", max_episode_steps=3)
    env.reset(seed=0)
    truncated = [env.step(ZERO)[3] for _ in range(3)]
    assert truncated == [False, False, True]
    with pytest.raises(RuntimeError, match="truncated.*reset"):
        env.step(ZERO)
    env.reset(seed=0)
    env.step(ZERO)


def test_human_render_without_display_warns_once_naming_rgb_array(monkeypatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setenv("MPLBACKEND", "agg")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make("dpf_gym/Static300x150-v0", render_mode="human")
        env.reset(seed=0)
        for _ in range(3):
            env.step(ZERO)
        assert env.render() is None
    messages = [str(w.message) for w in caught if "display" in str(w.message)]
    assert len(messages) == 1 and "rgb_array" in messages[0]
    assert env.unwrapped._renderer is None  # no figure drawn for nobody
