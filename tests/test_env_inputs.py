"""What ``gym.make`` and ``step`` do with input they cannot honour: a preset id asked for
another preset, an action that is not two numbers, a human window with a display that does
not answer."""

from __future__ import annotations

import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import dpf_gym  # noqa: F401 - registers the ids
from dpf_gym.cli import main


@pytest.mark.parametrize("env_id", ["dpf_gym/Static300x150-v0", "dpf_gym/Random-v0"])
def test_a_preset_id_refuses_another_preset(env_id):
    with pytest.raises(TypeError, match=r"takes no preset= option \(make dpf_gym/Dynamic600x600"):
        gym.make(env_id, preset="dynamic_600x600")


def test_compare_refuses_an_env_spec_that_swaps_the_world(tmp_path, capsys):
    args = ["compare", "--env", "Static300x150-v0:preset=dynamic_600x600", "--agents", "astar"]
    assert main([*args, "--episodes", "1", "--out", str(tmp_path / "x"), "--quiet"]) == 2
    assert "takes no preset= option" in capsys.readouterr().err


@pytest.mark.parametrize("action", [np.array(["a", "b"]), ["left", 0.5], (None, 0.0)])
def test_an_action_that_is_not_two_numbers_is_named(action):
    env = gym.make("dpf_gym/Static300x150-v0")
    env.reset(seed=0)
    with pytest.raises(TypeError, match=r"must hold two numbers \(a normalised velocity"):
        env.step(action)
    env.step(np.zeros(2, dtype=np.float32))  # nothing was lost: the episode steps on


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="X11 DISPLAY semantics")
def test_a_display_that_does_not_answer_opens_no_window():
    environment = {
        k: v for k, v in os.environ.items() if k not in ("MPLBACKEND", "WAYLAND_DISPLAY")
    }
    environment["DISPLAY"] = ":97"  # no server there
    code = "from dpf_gym.envs.display import display_available; print(display_available())"
    found = subprocess.run(
        [sys.executable, "-c", code], env=environment, capture_output=True, text=True, check=True
    )
    assert found.stdout.strip() == "False", found.stderr
