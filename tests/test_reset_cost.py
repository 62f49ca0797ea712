"""What a cheap reset must not cost a user: the data reused across resets is never shared
mutable state, every seed still draws the same episode however warm the caches are, and
the faster routines give exactly the grids and fields of the definitions they replace."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from scipy import ndimage

import dpf_gym  # noqa: F401
from dpf_gym.config import EnvConfig, StaticBlock, WorldConfig
from dpf_gym.envs.dynamic_grid_env import DynamicGridEnv
from dpf_gym.grid import inflate, inflate_rects, rasterize_rects
from dpf_gym.maps.random_world import ComponentCells
from dpf_gym.planning import distance_field, path_from_field
from dpf_gym.planning.goal_field import GoalFieldMaker


def _rollout(env: gym.Env, seed: int, steps: int = 60) -> list:
    """Everything a user sees of one seeded episode under fixed random actions."""
    obs, info = env.reset(seed=seed)
    actions = np.random.default_rng(seed).uniform(-1.0, 1.0, (steps, 2)).astype(np.float32)
    seen = [obs, info]
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        seen.append((obs, reward, terminated, truncated, info))
        if terminated or truncated:
            break
    return seen


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b, equal_nan=True) and a.dtype == b.dtype
    return a == b or (a != a and b != b)


@pytest.mark.parametrize("env_id", ["dpf_gym/Dynamic600x600-v0", "dpf_gym/Random-v0"])
def test_a_seed_draws_the_same_episode_after_other_episodes(env_id: str) -> None:
    fresh = _rollout(gym.make(env_id), seed=7)
    warm = gym.make(env_id)
    for seed in (1, 2, 3):
        _rollout(warm, seed)
    assert _same(_rollout(warm, seed=7), fresh)


def test_editing_the_map_prior_reset_returned_changes_no_later_episode() -> None:
    env = gym.make("dpf_gym/Dynamic300x150-v0")
    expected = _rollout(gym.make("dpf_gym/Dynamic300x150-v0"), seed=3)
    _, info = env.reset(seed=3)
    prior = info["map_prior"]
    prior["occupancy"][:] = True
    prior["inflated"][:] = False
    prior["origin_cm"][:] = 50.0
    assert _same(_rollout(env, seed=3), expected)


def test_each_reset_returns_its_own_copy_of_the_map_prior() -> None:
    env = gym.make("dpf_gym/Static300x150-v0")
    _, first = env.reset(seed=0)
    _, second = env.reset(seed=1)
    first["map_prior"]["inflated"][:] = True
    assert not second["map_prior"]["inflated"].all()


def _world(blocks: tuple[tuple[float, float, float, float], ...]) -> EnvConfig:
    return EnvConfig(
        world=WorldConfig(
            name="two-blocks",
            width_cm=200.0,
            height_cm=100.0,
            blocks=tuple(StaticBlock(name=f"b{i}", rects_cm=(r,)) for i, r in enumerate(blocks)),
            start_cm=(20.0, 50.0),
            goal_cm=(180.0, 50.0),
        )
    )


def test_envs_on_different_maps_keep_their_own_map_data() -> None:
    low = _world(((80.0, 0.0, 100.0, 60.0),))
    high = _world(((80.0, 40.0, 100.0, 100.0),))
    expected = {
        name: _rollout(DynamicGridEnv(config=c), 5) for name, c in (("low", low), ("high", high))
    }
    envs = {"low": DynamicGridEnv(config=low), "high": DynamicGridEnv(config=high)}
    for _ in range(2):  # interleaved, with warm caches
        for name, env in envs.items():
            assert _same(_rollout(env, 5), expected[name])
    _, info_low = envs["low"].reset(seed=0)
    _, info_high = envs["high"].reset(seed=0)
    assert not np.array_equal(
        info_low["map_prior"]["occupancy"], info_high["map_prior"]["occupancy"]
    )


def test_the_goal_field_is_the_optimal_cost_to_go_wherever_it_is_read() -> None:
    rng = np.random.default_rng(0)
    for _ in range(40):
        shape = tuple(int(v) for v in rng.integers(1, 60, 2))
        free = rng.random(shape) < rng.uniform(0.3, 1.0)
        cells = np.argwhere(free)
        if len(cells) == 0:
            continue
        goal = tuple(int(v) for v in cells[rng.integers(len(cells))])
        expected = distance_field(free, goal)
        field = GoalFieldMaker(free).field(goal, scale=2.5)
        for cell in rng.integers(0, shape, (4, 2)):
            cell = (int(cell[0]), int(cell[1]))
            assert field.settle(cell) == expected[cell]  # inf where the goal is out of reach
            settled = np.isfinite(field.cells)
            assert np.array_equal(field.cells[settled], expected[settled])
            assert np.array_equal(field.values[settled], expected[settled] * 2.5)
        field.finish()
        assert np.array_equal(field.cells, expected)


def test_the_shortest_path_is_the_descent_of_the_whole_field() -> None:
    rng = np.random.default_rng(3)
    for _ in range(40):
        shape = tuple(int(v) for v in rng.integers(2, 60, 2))
        free = rng.random(shape) < rng.uniform(0.5, 1.0)
        cells = np.argwhere(free)
        goal, start = (tuple(int(v) for v in cells[i]) for i in rng.integers(len(cells), size=2))
        whole = distance_field(free, goal)
        field = GoalFieldMaker(free).field(goal)
        if not np.isfinite(whole[start]):
            with pytest.raises(ValueError, match="cannot reach the goal"):
                field.path_from(start)
            continue
        assert np.array_equal(field.path_from(start), path_from_field(whole, free, start))


def test_the_goal_field_refuses_a_blocked_or_outside_goal() -> None:
    maker = GoalFieldMaker(np.array([[True, False], [True, True]]))
    with pytest.raises(ValueError, match="blocked cell"):
        maker.field((0, 1))
    with pytest.raises(ValueError, match="outside the grid"):
        maker.field((2, 0))


def test_inflation_from_rectangles_blocks_the_cells_the_distance_rule_blocks() -> None:
    rng = np.random.default_rng(1)
    for _ in range(60):
        resolution = float(rng.choice([0.5, 1.0, 2.5, 5.0]))
        width, height = rng.uniform(20.0, 300.0, 2)
        corners = rng.uniform(-20.0, 300.0, (int(rng.integers(0, 10)), 2))
        rects = [(x, y, x + rng.uniform(0, 60), y + rng.uniform(0, 60)) for x, y in corners]
        radius = float(rng.uniform(0.2, 25.0))
        occupancy = rasterize_rects(rects, width, height, resolution)
        expected = inflate(occupancy, radius, resolution)
        assert np.array_equal(inflate_rects(rects, width, height, resolution, radius), expected)


def test_random_worlds_draw_from_the_largest_free_component() -> None:
    rng = np.random.default_rng(2)
    for _ in range(300):
        free = rng.random(tuple(rng.integers(1, 12, 2))) < rng.uniform(0.2, 0.8)
        labels, n_labels = ndimage.label(free)
        cells = ComponentCells(free, 1.0)
        if n_labels == 0:
            assert cells.count == 0
            continue
        sizes = np.bincount(labels.ravel())
        sizes[0] = 0
        expected = np.argwhere(labels == int(np.argmax(sizes))) + 0.5
        drawn = np.array([cells.point(k)[::-1] for k in range(cells.count)])
        assert np.array_equal(drawn, expected)
