"""ROS ``map_server`` maps (:mod:`dpf_gym.maps.ros_map`): thresholds, orientation, errors."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image

import dpf_gym  # noqa: F401
from dpf_gym.grid import cm_to_cell
from dpf_gym.maps.bundled import ROS_DIR
from dpf_gym.maps.ros_map import load_ros_map

TINY = ROS_DIR / "tiny_room.yaml"


def write_map(folder: Path, pixels, yaml_text: str | None = None, **keys) -> Path:
    Image.fromarray(np.asarray(pixels, dtype=np.uint8), mode="L").save(folder / "m.pgm")
    fields = {"image": "m.pgm", "resolution": 0.1, "origin": "[0.0, 0.0, 0.0]", **keys}
    text = yaml_text or "".join(f"{k}: {v}\n" for k, v in fields.items())
    path = folder / "m.yaml"
    path.write_text(text)
    return path


def test_tiny_bundled_map_geometry_and_orientation():
    ros = load_ros_map(TINY)
    assert ros.occupied.shape == (40, 60)
    assert ros.resolution_cm == 5.0 and (ros.width_cm, ros.height_cm) == (300.0, 200.0)
    assert ros.origin_cm == (-150.0, -100.0)
    # image rows 0-7 (the top) hold the unknown corner: world rows 32-39 (row 0 = bottom)
    assert ros.n_unknown == 8 * 10
    assert ros.occupied[32:40, 50:60].all() and not ros.occupied[0:8, 50:60].any()
    # the pillar sits in image rows 30-35, near the bottom: world rows 4-9
    assert ros.occupied[4:10, 12:18].all()
    # the wall has a door in the middle
    assert ros.occupied[0:16, 29:31].all() and not ros.occupied[16:24, 29:31].any()


@pytest.mark.parametrize("negate", [0, 1])
def test_thresholds_negate_and_unknown_count_as_occupied(tmp_path, negate):
    # p = (255 - x) / 255 (negate 0): 0 -> 1.0 occupied, 254 -> 0.004 free, 205 -> 0.196..
    values = [0, 254, 205, 100]  # 100 -> p = 0.61 (between thresholds: unknown)
    if negate:
        values = [255 - v for v in values]
    path = write_map(tmp_path, [values], negate=negate)
    ros = load_ros_map(path)
    assert ros.occupied.tolist() == [[True, False, True, True]]
    assert ros.n_unknown == 2


def test_raw_mode_reads_percent(tmp_path):
    path = write_map(tmp_path, [[0, 100, 50, 255]], mode="raw")
    # 0 % free, 100 % occupied, 50 % between the thresholds, 255 unknown
    assert load_ros_map(path).occupied.tolist() == [[False, True, True, True]]


def test_random_world_from_a_ros_map():
    env = gym.make("dpf_gym/Random-v0", ros_map=str(TINY), n_moving=2)
    obs, info = env.reset(seed=3)
    prior = info["map_prior"]
    assert (prior["width_cm"], prior["height_cm"]) == (300.0, 200.0)
    # the wall's cells are blocked in the world, the door's are free
    wall = cm_to_cell(np.array([[150.0, 40.0], [150.0, 160.0]]), prior)
    door = cm_to_cell(np.array([[150.0, 100.0]]), prior)
    assert prior["occupancy"][wall[:, 0], wall[:, 1]].all()
    assert not prior["occupancy"][door[:, 0], door[:, 1]].any()
    for point in (info["start_cm"], info["goal_cm"]):
        assert not prior["inflated"][tuple(cm_to_cell(point, prior))]
    assert env.observation_space.contains(obs)


# --------------------------------------------------------------------------- bad files


def test_missing_image_names_the_file_and_key(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text("image: nowhere.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(FileNotFoundError) as info:
        load_ros_map(path)
    message = str(info.value)
    assert "m.yaml: line 1: key 'image'" in message and "nowhere.pgm" in message


def test_missing_yaml_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="absent.yaml"):
        load_ros_map(tmp_path / "absent.yaml")


@pytest.mark.parametrize(
    ("keys", "words"),
    [
        ({"mode": "fancy"}, "key 'mode': unknown mode 'fancy'"),
        ({"free_thresh": 0.7, "occupied_thresh": 0.65}, "thresholds out of order"),
        ({"resolution": -0.05}, "key 'resolution': must be > 0"),
        ({"resolution": "fine"}, "key 'resolution': must be a finite number"),
        ({"origin": "[0, 0]"}, "key 'origin': must be [x, y, yaw]"),
        ({"origin": "[0, 0, 0.5]"}, "yaw 0.5 is not supported"),
        ({"negate": 2}, "key 'negate': must be 0 or 1"),
        ({"occupied": 0.6}, "key 'occupied': unknown key"),
    ],
    ids=["mode", "thresholds", "resolution", "resolution-text", "origin", "yaw", "negate", "typo"],
)
def test_bad_keys_name_file_key_and_problem(tmp_path, keys, words):
    path = write_map(tmp_path, [[0, 254]], **keys)
    with pytest.raises(ValueError) as info:
        load_ros_map(path)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message
    assert words in message


def test_missing_key_is_named(tmp_path):
    path = write_map(tmp_path, [[0]], yaml_text="image: m.pgm\norigin: [0, 0, 0]\n")
    with pytest.raises(ValueError, match="missing required key 'resolution'"):
        load_ros_map(path)


def test_unreadable_yaml_gives_the_line(tmp_path):
    path = write_map(tmp_path, [[0]], yaml_text="image: m.pgm\nresolution: [0.05\norigin: x\n")
    with pytest.raises(ValueError, match=r"m.yaml: line \d: not valid YAML"):
        load_ros_map(path)


def test_image_that_is_not_an_image(tmp_path):
    (tmp_path / "m.pgm").write_bytes(b"this is not a picture")
    path = tmp_path / "m.yaml"
    path.write_text("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(ValueError, match="key 'image': cannot read image 'm.pgm'"):
        load_ros_map(path)


def test_too_large_map_refused_with_estimate_before_decoding(tmp_path):
    # a PGM header that claims 9000 x 9000 px and carries no pixels: the estimate must
    # refuse it from the header alone (decoding would fail on the missing data)
    (tmp_path / "big.pgm").write_bytes(b"P5\n9000 9000\n255\n")
    path = tmp_path / "big.yaml"
    path.write_text("image: big.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(ValueError) as info:
        load_ros_map(path)
    message = str(info.value)
    assert "9000x9000 px" in message and "MB" in message and "max_memory_mb=2048" in message
    # the same limit applies to a small map when the caller lowers it
    with pytest.raises(ValueError, match="max_memory_mb=0.01"):
        load_ros_map(TINY, max_memory_mb=0.01)
    # a finer env grid costs more memory: the estimate counts the grid's resolution
    load_ros_map(TINY, grid_resolution_cm=1.0, max_memory_mb=4.0)
    with pytest.raises(ValueError, match="resolution_cm=0.1"):
        load_ros_map(TINY, grid_resolution_cm=0.1, max_memory_mb=4.0)
