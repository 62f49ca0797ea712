"""What a user who gets a scenario file or value wrong is told: one line that names the bad
value and what to do, never a raw TypeError or a silent last-key-wins."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import pytest

import dpf_gym  # noqa: F401 - registers the ids
from dpf_gym.maps.scenario import ScenarioError, load_scenario

WORLD = """\
name: two points
map: {{size_cm: [200, 100]}}
start_cm: [20, 50]
goal_cm: {goal}
{extra}
"""


def write(folder: Path, goal: str = "[180, 50]", extra: str = "") -> Path:
    path = folder / "world.yaml"
    path.write_text(WORLD.format(goal=goal, extra=extra))
    return path


def test_a_number_in_exponent_form_is_a_number(tmp_path):
    path = write(tmp_path, extra="robot: {max_speed_cm_s: 8e0}\njitter_cm: 1e0")
    spec = load_scenario(path)
    assert spec.config.robot.max_speed_cm_s == 8.0
    assert spec.config.world.start_goal_jitter_cm == 1.0


def test_a_key_given_twice_is_refused_naming_both_lines(tmp_path):
    path = write(tmp_path, extra="max_episode_steps: 300\nmax_episode_steps: 400")
    with pytest.raises(
        ScenarioError, match=r"line 6: .*'max_episode_steps' appears twice .*line 5"
    ):
        load_scenario(path)


def test_a_goal_at_the_start_is_refused(tmp_path):
    with pytest.raises(ScenarioError, match=r"goal_cm.*within goal_tolerance_cm"):
        load_scenario(write(tmp_path, goal="[22, 50]"))
    tolerant = write(tmp_path, extra="episode: {goal_tolerance_cm: 500}")
    with pytest.raises(ScenarioError, match=r"lower goal_tolerance_cm"):
        load_scenario(tolerant)


def test_a_folder_or_a_number_as_scenario_says_what_it_is(tmp_path):
    with pytest.raises(IsADirectoryError, match="is a folder"):
        gym.make("dpf_gym/Scenario-v0", scenario=str(tmp_path))
    with pytest.raises(TypeError, match=r"got int 123"):
        gym.make("dpf_gym/Scenario-v0", scenario=123)
    with pytest.raises(TypeError, match=r"got int 123"):
        load_scenario(123)
