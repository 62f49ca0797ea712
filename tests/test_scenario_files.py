"""YAML scenario files (:mod:`dpf_gym.maps.scenario`) and ``dpf_gym/Scenario-v0``.

The paper presets are bundled scenario files; ``tests/fixtures/preset_fingerprints.json`` was
recorded by ``scripts/record_preset_fingerprints.py`` from the Python-defined presets before
the switch, and the YAML-defined ids must reproduce it bit for bit.
"""

from __future__ import annotations

import json
import math
import shutil
import textwrap
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from fingerprints import PRESET_IDS, SEEDS, fingerprint

import dpf_gym
from dpf_gym.maps.bundled import MOVINGAI_DIR, ROS_DIR, scenario_path
from dpf_gym.maps.scenario import ScenarioError, load_scenario

FIXTURE = json.loads((Path(__file__).parent / "fixtures" / "preset_fingerprints.json").read_text())

ISSUE_EXAMPLE = """\
map:
  size_cm: [300, 150]
  blocks: [[140, 0, 160, 50], [140, 120, 160, 150]]
robot: {radius_cm: 9, max_speed_cm_s: 8}
start_cm: [20, 75]
goal_cm: [280, 75]
jitter_cm: 5
moving:
  - {shape: circle, radius_cm: 10, motion: linear, start_cm: [100, 20], velocity_cm_s: [0, 6]}
  - {shape: box, size_cm: [16, 16], motion: patrol, waypoints_cm: [[100, 100], [200, 100]], speed_cm_s: 5}
max_episode_steps: 1200
"""


def write(folder: Path, text: str, name: str = "world.yaml") -> Path:
    path = folder / name
    path.write_text(textwrap.dedent(text))
    return path


# --------------------------------------------------------------------------- presets


@pytest.mark.parametrize("env_id", PRESET_IDS)
def test_preset_ids_truncate_at_their_recorded_horizon(env_id):
    """The YAML presets end an episode where the Python presets did: a robot that stands
    still (stuck rule off, contacts allowed) is truncated at exactly the recorded step, by
    the registered id and by the same file through Scenario-v0."""
    horizon = FIXTURE["max_episode_steps"][env_id]
    name = dpf_gym.ENV_IDS[env_id]
    for env in (
        gym.make(env_id, stuck_window_s=0.0, on_collision="continue"),
        gym.make(
            dpf_gym.SCENARIO_ENV_ID, scenario=name, stuck_window_s=0.0, on_collision="continue"
        ),
    ):
        env.reset(seed=0)
        still = np.zeros(2, dtype=np.float32)
        steps, terminated, truncated = 0, False, False
        while not (terminated or truncated):
            _, _, terminated, truncated, _ = env.step(still)
            steps += 1
        assert (steps, terminated, truncated) == (horizon, False, True)


@pytest.mark.parametrize("env_id", PRESET_IDS)
def test_yaml_presets_give_bit_identical_episodes_on_20_seeds(env_id):
    recorded = FIXTURE["fingerprints"][env_id]
    assert sorted(map(int, recorded)) == list(SEEDS)
    mismatched = [seed for seed in SEEDS if fingerprint(env_id, seed) != recorded[str(seed)]]
    assert not mismatched, f"{env_id}: seeds {mismatched} differ from the recorded episodes"


def test_scenario_id_with_a_bundled_preset_file_is_that_preset(tmp_path):
    # the same file through dpf_gym/Scenario-v0 (by name and as a copy elsewhere)
    copy = Path(shutil.copy(scenario_path("dynamic_300x150"), tmp_path / "copy.yaml"))
    recorded = FIXTURE["fingerprints"]["dpf_gym/Dynamic300x150-v0"]
    for scenario in ("dynamic_300x150", str(copy)):
        gym.register(
            "dpf_gym_test/Copy-v0",
            entry_point="dpf_gym.envs.scenario_env:make_scenario_env",
            kwargs={"scenario": scenario},
        )
        try:
            assert fingerprint("dpf_gym_test/Copy-v0", 3) == recorded["3"]
        finally:
            del gym.registry["dpf_gym_test/Copy-v0"]


# --------------------------------------------------------------------------- the format


def test_issue_example_loads_and_runs(tmp_path):
    path = write(tmp_path, ISSUE_EXAMPLE)
    env = gym.make("dpf_gym/Scenario-v0", scenario=str(path))
    assert env.spec.max_episode_steps == 1200
    obs, info = env.reset(seed=0)
    config = env.unwrapped.config
    assert config.robot.robot_radius_cm == 9.0 and config.world.name == "world"
    assert np.all(np.abs(info["start_cm"] - [20, 75]) <= 5)
    world = env.unwrapped._world
    linear_before = world.bodies.position_cm[0].copy()
    for _ in range(10):
        obs, *_ = env.step(np.zeros(2, np.float32))
    # velocity_cm_s [0, 6] for 1 s: straight up by 6 cm
    np.testing.assert_allclose(world.bodies.position_cm[0] - linear_before, [0.0, 6.0], atol=1e-6)
    assert world.bodies.speed_cm_s[1] == 5.0
    assert env.observation_space.contains(obs)


def test_every_motion_model_and_ranges_drawn_per_seed(tmp_path):
    path = write(
        tmp_path,
        """\
        map: {size_cm: [400, 300]}
        start_cm: [20, 20]
        goal_cm: [380, 280]
        moving:
          - {motion: linear, start_cm: [200, 60], speed_cm_s: [4, 9], heading_deg: 90}
          - {motion: patrol, waypoints_cm: [[50, 250], [150, 250], [150, 150]], speed_cm_s: 5}
          - {motion: crossing, waypoints_cm: [[200, 100], [200, 250]], speed_cm_s: [3, 4], crossing_jitter_s: 0}
          - {motion: random_walk, shape: box, size_cm: [10, 20], start_cm: [300, 150], heading_noise_deg_per_sqrt_s: 30}
        """,
    )
    spec = load_scenario(path)
    bodies = spec.config.world.moving_bodies
    assert [b.motion for b in bodies] == ["linear", "patrol", "crossing", "random_walk"]
    assert bodies[0].speed_cm_s_range == (4.0, 9.0) and bodies[0].heading_deg_range == (90.0, 90.0)
    assert bodies[3].shape == "box" and bodies[3].heading_noise_deg_per_sqrt_s == 30.0
    env = gym.make("dpf_gym/Scenario-v0", scenario=str(path))
    speeds, headings = [], []
    for seed in range(12):
        env.reset(seed=seed)
        world = env.unwrapped._world
        speeds.append(world.bodies.speed_cm_s.copy())
        headings.append(world.bodies.heading_rad[0])
    speeds = np.array(speeds)
    assert np.all((speeds[:, 0] >= 4) & (speeds[:, 0] <= 9)) and np.ptp(speeds[:, 0]) > 1.0
    assert np.all(speeds[:, 1] == 5.0)  # a single number fixes the value
    assert np.allclose(headings, math.pi / 2)


def test_relative_paths_resolve_against_the_file_folder(tmp_path, monkeypatch):
    (tmp_path / "maps").mkdir()
    shutil.copy(MOVINGAI_DIR / "room-32-32-4.map", tmp_path / "maps" / "room.map")
    for name in ("tiny_room.yaml", "tiny_room.pgm"):
        shutil.copy(ROS_DIR / name, tmp_path / "maps" / name)
    movingai = write(
        tmp_path,
        "map: {movingai: maps/room.map, cell_cm: 20}\nstart_cm: [30, 30]\ngoal_cm: [610, 610]\n",
        "movingai.yaml",
    )
    ros = write(
        tmp_path,
        "map: {ros_map: maps/tiny_room.yaml}\nstart_cm: [30, 100]\ngoal_cm: [270, 100]\n",
        "ros.yaml",
    )
    monkeypatch.chdir(Path("/"))  # not where the files are
    spec = load_scenario(movingai)
    assert (spec.config.world.width_cm, spec.config.world.height_cm) == (640.0, 640.0)
    env = gym.make("dpf_gym/Scenario-v0", scenario=str(ros))
    _, info = env.reset(seed=0)
    assert (info["map_prior"]["width_cm"], info["map_prior"]["height_cm"]) == (300.0, 200.0)
    # the ROS wall (x 145-155 cm, door at y 80-120) is in the static layer
    assert info["map_prior"]["occupancy"][40, 150] and not info["map_prior"]["occupancy"][100, 150]


def test_bundled_movingai_name_in_a_scenario(tmp_path):
    path = write(
        tmp_path, "map: {movingai: den312d, cell_cm: 10}\nstart_cm: [75, 745]\ngoal_cm: [555, 75]\n"
    )
    env = gym.make("dpf_gym/Scenario-v0", scenario=str(path))
    _, info = env.reset(seed=0)
    assert (info["map_prior"]["width_cm"], info["map_prior"]["height_cm"]) == (650.0, 810.0)


# --------------------------------------------------------------------------- bad files


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        # a missing required key
        (
            "map: {size_cm: [300, 150]}\ngoal_cm: [280, 75]\n",
            1,
            "(top level): missing required key 'start_cm'",
        ),
        # an unknown motion model, reported at its own line
        (
            "map: {size_cm: [300, 150]}\nstart_cm: [20, 75]\ngoal_cm: [280, 75]\nmoving:\n"
            "  - {motion: linear, start_cm: [150, 20]}\n  - motion: teleport\n    start_cm: [1, 2]\n",
            6,
            "moving[1].motion: unknown motion model 'teleport'",
        ),
        # a start inside a block
        (
            "map:\n  size_cm: [300, 150]\n  blocks: [[140, 0, 160, 150]]\n"
            "start_cm: [150, 75]\ngoal_cm: [280, 75]\n",
            4,
            "start_cm: [150.0, 75.0] lies inside a block [140, 0, 160, 150]",
        ),
        # unreadable YAML
        ("map: {size_cm: [300, 150]\nstart_cm: [20, 75]\n", 2, "not valid YAML"),
        # a misspelled key
        (
            "map: {size_cm: [300, 150]}\nstart_cm: [20, 75]\ngoal_cm: [280, 75]\nrobto: {}\n",
            4,
            "robto: unknown key",
        ),
        # a range out of order
        (
            "map: {size_cm: [300, 150]}\nstart_cm: [20, 75]\ngoal_cm: [280, 75]\nmoving:\n"
            "  - {motion: linear, start_cm: [150, 20], speed_cm_s: [9, 4]}\n",
            5,
            "moving[0].speed_cm_s: range [low, high] needs low <= high",
        ),
        # two map sources
        (
            "map: {size_cm: [300, 150], movingai: arena}\nstart_cm: [20, 75]\ngoal_cm: [280, 75]\n",
            1,
            "needs exactly one of",
        ),
        # a crossing body with three waypoints (the config's own check, placed at the body)
        (
            "map: {size_cm: [300, 150]}\nstart_cm: [20, 75]\ngoal_cm: [280, 75]\nmoving:\n"
            "  - {motion: crossing, waypoints_cm: [[1, 1], [2, 2], [3, 3]]}\n",
            5,
            "crossing needs exactly 2 points",
        ),
        # a value the config rejects
        (
            "map: {size_cm: [300, 150]}\nstart_cm: [20, 75]\ngoal_cm: [280, 75]\nsensors: {n_beams: 0}\n",
            4,
            "n_beams",
        ),
    ],
    ids=[
        "missing-key",
        "unknown-motion",
        "start-in-block",
        "unreadable-yaml",
        "typo",
        "range",
        "two-maps",
        "crossing",
        "config-range",
    ],
)
def test_bad_files_give_one_clear_error_with_file_and_line(tmp_path, text, line, words):
    path = write(tmp_path, text, "bad.yaml")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.startswith(f"{path}: line {line}: "), message
    assert words in message, message
    assert "\n" not in message


def test_missing_ros_image_names_the_scenario_and_the_image(tmp_path):
    (tmp_path / "m.yaml").write_text("image: gone.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    path = write(tmp_path, "map:\n  ros_map: m.yaml\nstart_cm: [1, 1]\ngoal_cm: [2, 2]\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.startswith(f"{path}: line 2: map.ros_map: ")
    assert "key 'image'" in message and "gone.pgm" in message


def test_missing_scenario_file():
    with pytest.raises(FileNotFoundError, match="nowhere.yaml"):
        gym.make("dpf_gym/Scenario-v0", scenario="nowhere.yaml")
    with pytest.raises(TypeError, match="needs a scenario file"):
        gym.make("dpf_gym/Scenario-v0")


def test_errors_found_while_building_the_world_name_the_file(tmp_path):
    # 5 cm from a block: outside it, but inside the robot's inflated margin
    path = write(
        tmp_path,
        "map:\n  size_cm: [300, 150]\n  blocks: [[140, 0, 160, 150]]\nstart_cm: [135, 75]\ngoal_cm: [280, 75]\n",
    )
    with pytest.raises(ScenarioError, match=rf"^{path}: start .* inflated block"):
        gym.make("dpf_gym/Scenario-v0", scenario=str(path))


# --------------------------------------------------------------------------- CLI and examples

EXAMPLES = sorted((Path(__file__).resolve().parents[1] / "examples" / "scenarios").glob("*.yaml"))


@pytest.mark.parametrize("example", EXAMPLES, ids=lambda p: p.stem)
def test_shipped_examples_load_and_step(example):
    env = gym.make("dpf_gym/Scenario-v0", scenario=str(example))
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)


def test_render_scenario_png_preview_and_gif(capsys, tmp_path):
    from PIL import Image

    from dpf_gym.cli import main

    example = EXAMPLES[0]
    assert main(["render", "--scenario", str(example), "--out", str(tmp_path / "w.png")]) == 0
    frame = np.asarray(Image.open(tmp_path / "w.png").convert("RGB"))
    assert frame.ndim == 3 and (frame == 0).all(axis=2).sum() > 1000  # the black blocks
    gif = tmp_path / "w.gif"
    assert main(["render", "--scenario", str(example), "--out", str(gif), "--every", "50"]) == 0
    assert Image.open(gif).n_frames >= 2
    # a missing file is one line on stderr and exit status 2 (the CLI's rule for user errors)
    assert main(["render", "--scenario", str(tmp_path / "missing.yaml"), "--out", str(gif)]) == 2
    err = capsys.readouterr().err.strip()
    assert "missing.yaml" in err and len(err.splitlines()) == 1


def test_envs_command_lists_bundled_maps_and_scenarios(capsys):
    from dpf_gym.cli import main

    assert main(["envs"]) == 0
    out = capsys.readouterr().out
    assert "dpf_gym/Scenario-v0" in out
    for name in ("den312d", "Berlin_1_256", "arena", "dynamic_600x600"):
        assert name in out


def test_readme_schema_block_is_a_valid_scenario():
    import re

    import yaml

    from dpf_gym.maps.scenario import parse_scenario

    readme = (Path(__file__).resolve().parents[1] / "docs" / "worlds.md").read_text()
    section = readme.split("## A YAML scenario", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```yaml\n(.*?)```", section, re.S)
    assert len(blocks) == 1
    spec = parse_scenario(yaml.safe_load(blocks[0]), source="docs/worlds.md")
    assert [b.motion for b in spec.config.world.moving_bodies] == ["linear", "patrol", "crossing"]
    assert spec.max_episode_steps == 1200
