"""The presets have the geometry the paper's experiments need; the generator is solvable."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import dpf_gym  # noqa: F401
from dpf_gym.envs.heuristic import GoalSeeker
from dpf_gym.grid import cm_to_cell
from dpf_gym.maps.bundled import movingai_path
from dpf_gym.physics import MOTION_CODES
from dpf_gym.planning import distance_field, path_from_field


def _shortest_cm(info: dict) -> float:
    prior = info["map_prior"]
    free = ~prior["inflated"]
    field = distance_field(free, tuple(cm_to_cell(info["goal_cm"], prior)))
    return float(field[tuple(cm_to_cell(info["start_cm"], prior))]) * prior["resolution_cm"]


@pytest.mark.parametrize("seed", range(5))
def test_static_300x150_straight_line_blocked_and_detour_5_to_15_percent(seed: int) -> None:
    env = gym.make("dpf_gym/Static300x150-v0")
    _, info = env.reset(seed=seed)
    prior = info["map_prior"]
    start, goal = info["start_cm"], info["goal_cm"]
    line = start + np.linspace(0, 1, 500)[:, None] * (goal - start)
    cells = cm_to_cell(line, prior)
    assert prior["inflated"][cells[:, 0], cells[:, 1]].any(), "straight line must be blocked"
    ratio = _shortest_cm(info) / float(np.hypot(*(goal - start)))
    assert 1.05 <= ratio <= 1.15, ratio


def test_static_300x150_has_a_cup_opening_toward_the_start() -> None:
    # Walking from the start straight at the goal, the robot enters a free pocket that is
    # closed on three sides: its cost-to-go rises, i.e. the straight line leads into a trap.
    env = gym.make("dpf_gym/Static300x150-v0")
    _, info = env.reset(seed=0)
    prior = info["map_prior"]
    free = ~prior["inflated"]
    field = distance_field(free, tuple(cm_to_cell(info["goal_cm"], prior)))
    start, goal = info["start_cm"], info["goal_cm"]
    line = start + np.linspace(0, 1, 1000)[:, None] * (goal - start)
    cells = cm_to_cell(line, prior)
    values = field[cells[:, 0], cells[:, 1]]
    first_blocked = int(np.argmax(~np.isfinite(values)))
    before = values[:first_blocked]
    # the cost-to-go along the line stops falling well before the block: the cup's inside
    # is farther from the goal (by the path) than its mouth
    assert before[-1] > before.min() + 10.0


def test_dynamic_600x600_has_three_distinct_corridors() -> None:
    env = gym.make("dpf_gym/Dynamic600x600-v0")
    _, info = env.reset(seed=0)
    prior = info["map_prior"]
    free = ~prior["inflated"]
    start = tuple(cm_to_cell(info["start_cm"], prior))
    goal = tuple(cm_to_cell(info["goal_cm"], prior))
    lengths = []
    for _ in range(3):
        field = distance_field(free, goal)
        assert np.isfinite(field[start]), f"only {len(lengths)} corridor(s)"
        lengths.append(field[start])
        path = path_from_field(field, free, start)
        # close the corridor this route used: block its middle stretch, widely
        middle = path[len(path) // 3 : 2 * len(path) // 3]
        for row, col in middle[::5]:
            free[max(row - 40, 0) : row + 40, max(col - 40, 0) : col + 40] = False
        free[start] = free[goal] = True
    assert 780 <= lengths[0] <= 850, lengths
    assert sorted(lengths) == lengths


def test_dynamic_600x600_bodies_of_every_motion_and_shape_all_move() -> None:
    env = gym.make("dpf_gym/Dynamic600x600-v0", on_collision="continue")
    env.reset(seed=0)
    world = env.unwrapped._world
    assert world.bodies.count >= 6
    assert set(world.bodies.motion.tolist()) == set(MOTION_CODES.values())
    assert set(world.bodies.is_circle.tolist()) == {True, False}
    travelled = np.zeros(world.bodies.count)
    for _ in range(100):
        before = world.bodies.position_cm.copy()
        env.step(np.zeros(2, dtype=np.float32))
        travelled += np.hypot(*(world.bodies.position_cm - before).T)
    assert (travelled > 10.0).all(), travelled


@pytest.mark.parametrize("seed", range(4))
def test_crossing_body_meets_the_robot_on_its_path(seed: int) -> None:
    """A robot that follows the shortest path at full speed meets the crossing body."""
    env = gym.make("dpf_gym/Dynamic300x150-v0", on_collision="continue")
    obs, info = env.reset(seed=seed)
    seeker = GoalSeeker()
    seeker.reset(obs, info)
    world = env.unwrapped._world
    crossing = 0  # the preset's first body is the crossing one
    closest = np.inf
    while True:
        obs, _, terminated, truncated, info = env.step(seeker.act(obs))
        gap = np.hypot(*(world.bodies.position_cm[crossing] - world.robot_xy))
        closest = min(closest, gap)
        if terminated or truncated:
            break
    # robot radius 10 + body radius 8 = 18 cm is contact; "about when" allows some slack
    assert closest < 40.0, closest


@pytest.mark.parametrize("seed", range(25))
def test_random_layouts_are_solvable(seed: int) -> None:
    env = gym.make("dpf_gym/Random-v0", static_density=0.25, n_moving=5)
    _, info = env.reset(seed=seed)
    assert np.isfinite(_shortest_cm(info))
    assert len(env.unwrapped._world.bodies.position_cm) == 5


def test_random_options_change_the_world() -> None:
    sparse = gym.make("dpf_gym/Random-v0", static_density=0.05, width_cm=500.0, height_cm=400.0)
    dense = gym.make("dpf_gym/Random-v0", static_density=0.3, width_cm=500.0, height_cm=400.0)
    _, info_sparse = sparse.reset(seed=0)
    _, info_dense = dense.reset(seed=0)
    assert info_sparse["map_prior"]["occupancy"].shape == (400, 500)
    assert (
        info_dense["map_prior"]["occupancy"].mean() > info_sparse["map_prior"]["occupancy"].mean()
    )
    none = gym.make("dpf_gym/Random-v0", n_moving=0)
    none.reset(seed=0)
    assert none.unwrapped._world.bodies.count == 0


def test_impossible_random_density_raises() -> None:
    with pytest.raises(ValueError, match="static_density"):
        gym.make("dpf_gym/Random-v0", static_density=0.9)


@pytest.mark.parametrize("by", ["name", "path"])
def test_movingai_map_as_static_layer(by: str) -> None:
    path = movingai_path("room-32-32-4")
    where = "room-32-32-4" if by == "name" else str(path)
    env = gym.make("dpf_gym/Random-v0", movingai_map=where, cell_cm=20.0, n_moving=3)
    obs, info = env.reset(seed=0)
    prior = info["map_prior"]
    assert prior["width_cm"] == 32 * 20.0 and prior["height_cm"] == 32 * 20.0
    from dpf_gym.maps.movingai import load_map

    free_file = load_map(path)
    # the file's top row is the world's top: a cell blocked in the file is blocked in the
    # world at the mirrored row
    rows, cols = np.nonzero(~free_file)
    centres = np.stack([(cols + 0.5) * 20.0, (32 - rows - 0.5) * 20.0], axis=1)
    world_cells = cm_to_cell(centres, prior)
    assert prior["occupancy"][world_cells[:, 0], world_cells[:, 1]].all()
    assert np.isfinite(_shortest_cm(info))
    assert env.observation_space.contains(obs)
    # later resets reuse the parsed map and its prior: same static layer, no re-read
    from dpf_gym.maps.random_world import movingai_world_rects

    hits = movingai_world_rects.cache_info().hits
    _, info_again = env.reset(seed=1)
    assert movingai_world_rects.cache_info().hits > hits
    np.testing.assert_array_equal(info_again["map_prior"]["occupancy"], prior["occupancy"])


def test_dynamic_600x600_north_west_route_is_the_unique_shortest() -> None:
    """Planners agree on one corridor, the one the first crossing body sweeps."""
    env = gym.make("dpf_gym/Dynamic600x600-v0")
    _, info = env.reset(seed=0)
    prior = info["map_prior"]
    free = ~prior["inflated"]
    start = tuple(cm_to_cell(info["start_cm"], prior))
    goal = tuple(cm_to_cell(info["goal_cm"], prior))
    field = distance_field(free, goal)
    path = path_from_field(field, free, start)
    # the route passes west of the centre block (x < 240) at the crossing body's height
    at_crossing = path[np.abs(path[:, 0] - 320) < 2]
    assert len(at_crossing) and np.all(at_crossing[:, 1] < 240)
    # closing the north-west corridor costs more than 1% of length: not a tie
    closed = free.copy()
    closed[250:300, 140:240] = False
    detour = distance_field(closed, goal)[start]
    assert detour > 1.01 * field[start]
