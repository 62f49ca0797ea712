"""The privileged channel, SIPP and the oracle agent (the yardstick)."""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest

import dpf_gym  # noqa: F401 - registers the ids
from dpf_gym.agents import AGENTS, make_agent
from dpf_gym.agents.oracle_agent import TRAVEL_TIME_SLACK
from dpf_gym.evaluation.oracle_join import agent_label, join_oracle, yardstick
from dpf_gym.evaluation.records import EpisodeRecord, read_records, write_records
from dpf_gym.evaluation.runner import agent_reset_info, run_episode
from dpf_gym.grid import make_map_prior
from dpf_gym.planning.sipp import build_sipp_map, plan_sipp, safe_intervals
from dpf_gym.seeds import split_seeds

BIG = "dpf_gym/Dynamic600x600-v0"
SMALL = "dpf_gym/Dynamic300x150-v0"
TUNE = split_seeds("tune", 10)


# --------------------------------------------------------------------------- the channel


def test_the_channel_is_off_by_default_and_on_only_when_asked():
    _, info = gym.make(BIG).reset(seed=TUNE[0])
    assert "future_bodies" not in info
    env = gym.make(BIG, privileged_info=True)
    _, info = env.reset(seed=TUNE[0])
    future = info["future_bodies"]
    assert future["position_cm"].shape == (3001, 7, 2)  # the id's max_episode_steps + 1
    assert future["horizon_steps"] == gym.spec(BIG).max_episode_steps
    assert future["shape"] == ["circle", "box", "circle", "box", "circle", "circle", "circle"]
    assert np.array_equal(future["half_extent_cm"][1], [10.0, 10.0])
    _, info = gym.make(SMALL, privileged_info=True, privileged_horizon_steps=40).reset(seed=1)
    assert info["future_bodies"]["position_cm"].shape == (41, 3, 2)
    with pytest.raises(ValueError, match="privileged_horizon_steps"):
        gym.make(SMALL, privileged_horizon_steps=0)


@pytest.mark.parametrize("env_id", [BIG, SMALL])
def test_the_future_is_bit_identical_to_the_episode_and_changes_nothing(env_id):
    """Random-walk bodies included (BIG has two): the rows equal the world's positions after
    each step, and an episode with the channel on is the episode with it off."""
    # random actions make no progress: stuck_window_s=0 keeps the env-side stuck rule off
    plain = gym.make(env_id, on_collision="continue", stuck_window_s=0)
    seen = gym.make(env_id, on_collision="continue", privileged_info=True, stuck_window_s=0)
    plain.reset(seed=TUNE[3])
    _, info = seen.reset(seed=TUNE[3])
    future = info["future_bodies"]["position_cm"]
    rng = np.random.default_rng(7)
    for step in range(1, 600):
        action = rng.uniform(-1, 1, 2).astype(np.float32)
        obs_plain, *_ = plain.step(action)
        obs_seen, *_ = seen.step(action)
        bodies = seen.unwrapped._world.bodies.position_cm
        assert np.array_equal(bodies, future[step]), step
        assert np.array_equal(plain.unwrapped._world.bodies.position_cm, bodies)
        for key in obs_plain:
            assert np.array_equal(obs_plain[key], obs_seen[key])


# --------------------------------------------------------------------------- fairness


def test_only_privileged_agents_get_the_future(monkeypatch):
    seen: dict[str, set[str]] = {}
    for name in ("astar", "oracle"):
        base = AGENTS[name]

        class Spy(base):  # type: ignore[misc, valid-type]
            def _reset(self, observation, info, _name=name):
                seen[_name] = set(info)
                super()._reset(observation, info)

        monkeypatch.setitem(AGENTS, name, Spy)
    # even on an env whose channel is on, a non-privileged agent never sees it
    env = gym.make(SMALL, privileged_info=True)
    run_episode(SMALL, "astar", TUNE[0], env=env)
    record = run_episode(SMALL, "oracle", TUNE[0])  # the runner turns the channel on
    assert seen["astar"] == {"map_prior", "robot"}
    assert seen["oracle"] == {"map_prior", "robot", "future_bodies"}
    assert record.outcome == "success" and record.oracle_solvable is True
    assert AGENTS["oracle"].privileged and not AGENTS["astar"].privileged
    _, info = env.reset(seed=0)
    astar = make_agent("astar", env.observation_space, env.action_space)
    assert "future_bodies" not in agent_reset_info(info, astar)


def test_the_oracle_without_the_channel_is_a_clear_error():
    env = gym.make(SMALL)
    observation, info = env.reset(seed=0)
    oracle = make_agent("oracle", env.observation_space, env.action_space)
    with pytest.raises(ValueError, match="privileged_info=True"):
        oracle.reset(observation, info)
    with pytest.raises(ValueError, match="cell_cm"):
        make_agent("oracle", env.observation_space, env.action_space, cell_cm=9.0)


# --------------------------------------------------------------------------- SIPP, by hand

#: a 200 x 25 cm corridor, robot radius 10 cm, speed 1 cm per control step: with the
#: 1.5 cm static margin only centres with 11.5 <= y <= 13.5 are free, so the SIPP grid
#: (5 cm cells) has one free row, y = 12.5 cm, and no detour can replace a wait
_RADIUS = 10.0


def _corridor():
    prior = make_map_prior((), 200.0, 25.0, 1.0, _RADIUS)
    grid = build_sipp_map(prior, cell_cm=5.0, static_margin_cm=1.5, robot_radius_cm=_RADIUS)
    return grid


def _plan(grid, positions, start=(12.5, 12.5), goal=(187.5, 12.5), margin=2.0):
    half = np.full((positions.shape[1], 2), 10.0)
    circle = np.ones(positions.shape[1], dtype=bool)
    intervals = safe_intervals(grid, positions, half, circle, margin)
    return plan_sipp(grid, intervals, positions, half, circle, np.array(start), np.array(goal), 1.0)


def _waits(result) -> float:
    same = np.all(result.points_cm[1:] == result.points_cm[:-1], axis=1)
    return float(np.sum(np.diff(result.times_steps)[same]))


def test_sipp_in_an_empty_corridor_drives_straight_at_full_speed():
    grid = _corridor()
    assert grid.free.sum(axis=1).tolist() == [0, 0, 36, 0, 0]  # one free row, 12.5..187.5
    result = _plan(grid, np.zeros((400, 0, 2)))
    assert result.found
    assert result.arrival_steps == pytest.approx(175.0)  # 175 cm at 1 cm per step
    assert _waits(result) == pytest.approx(0.0)


def test_sipp_waits_exactly_as_long_as_a_blocking_body_stays():
    """A disc of radius 10 cm fills the corridor at x = 100 cm until step 199, then is gone.

    Safe means the robot's centre is more than 10 + 10 + 2 = 22 cm from the body's centre,
    so the last safe cell centre before it is x = 77.5 cm (reached at step 65). The robot
    may leave it only once no control step of the transit puts it within 22 cm, i.e. at
    step 199; then 110 cm to the goal: arrival at step 309, after a wait of 309 - 175 = 134
    steps (the plan without the body arrives at step 175)."""
    positions = np.zeros((400, 1, 2))
    positions[:200, 0] = (100.0, 12.5)
    positions[200:, 0] = (1000.0, 1000.0)
    result = _plan(_corridor(), positions)
    assert result.found
    assert result.arrival_steps == pytest.approx(309.0)
    assert _waits(result) == pytest.approx(134.0)
    assert result.position_at(199.0)[0] == pytest.approx(77.5)


def test_sipp_reports_unsolvable_when_a_faster_body_runs_the_robot_down():
    """A body at 2 cm per step (twice the robot's speed) comes down the dead-end corridor
    from the goal's end: there is nowhere to go, and SIPP says so."""
    steps = np.arange(400)
    positions = np.zeros((400, 1, 2))
    positions[:, 0, 0] = np.maximum(190.0 - 2.0 * steps, 12.0)
    positions[:, 0, 1] = 12.5
    result = _plan(_corridor(), positions)
    assert not result.found
    assert result.reason == "no safe timed path within the horizon"
    assert math.isnan(result.arrival_steps)
    assert result.position_at(1000.0)[0] < 100.0  # best effort: it got no further


def test_sipp_plans_keep_the_margin_at_every_control_step():
    env = gym.make(BIG, privileged_info=True)
    _, info = env.reset(seed=TUNE[1])
    future = info["future_bodies"]
    grid = build_sipp_map(info["map_prior"], 5.0, 1.5, _RADIUS)
    intervals = safe_intervals(
        grid, future["position_cm"], future["half_extent_cm"], future["is_circle"], 2.0
    )
    result = plan_sipp(
        grid, intervals, future["position_cm"], future["half_extent_cm"], future["is_circle"],
        info["start_cm"], info["goal_cm"], 0.8,
    )  # fmt: skip
    assert result.found
    for step in range(int(result.arrival_steps) + 1):
        x, y = result.position_at(float(step))
        for k, (bx, by) in enumerate(future["position_cm"][step]):
            hx, hy = future["half_extent_cm"][k]
            if future["is_circle"][k]:
                gap = math.hypot(x - bx, y - by) - hx
            else:
                gap = math.hypot(max(abs(x - bx) - hx, 0.0), max(abs(y - by) - hy, 0.0))
            assert gap >= _RADIUS + 2.0 - 1e-9, (step, k)


# --------------------------------------------------------------------------- the oracle


@pytest.fixture(scope="module")
def oracle_records():
    """20 seeded tune episodes: 10 on each dynamic map."""
    return {
        (env_id, seed): run_episode(env_id, "oracle", seed)
        for env_id in (BIG, SMALL)
        for seed in TUNE
    }


def test_the_oracle_never_collides(oracle_records):
    for (env_id, seed), record in oracle_records.items():
        assert record.collisions == 0, (env_id, seed)
        assert record.outcome in ("success", "timeout"), (env_id, seed)
        if record.oracle_solvable:
            assert record.outcome == "success", (env_id, seed)
        assert record.min_clearance_cm > 0.5, (env_id, seed)


def test_the_oracle_is_never_slower_than_another_agents_success(oracle_records):
    relative, absolute = TRAVEL_TIME_SLACK
    compared = 0
    for agent in ("astar", "astar:replan=on_block:safety_filter=true", "dpf"):
        for env_id in (BIG, SMALL):
            for seed in TUNE[:6]:
                other = run_episode(env_id, agent, seed)
                oracle = oracle_records[(env_id, seed)]
                if other.outcome != "success":
                    continue
                compared += 1
                assert oracle.outcome == "success", (agent, env_id, seed)
                bound = other.travel_time_s * (1 + relative) + absolute
                assert oracle.travel_time_s <= bound, (agent, env_id, seed, other.travel_time_s)
    assert compared >= 15


def test_the_oracle_agent_is_deterministic(oracle_records):
    again = run_episode(SMALL, "oracle", TUNE[2])
    assert again.without_timing() == oracle_records[(SMALL, TUNE[2])].without_timing()


# --------------------------------------------------------------------------- the yardstick


def _record(agent, seed, outcome, travel, **extra):
    fields = {
        f.name: 0
        for f in dataclasses.fields(EpisodeRecord)
        if f.type in ("int", "float") and f.default is dataclasses.MISSING
    }
    fields.update(agent=agent, env_id=BIG, seed=seed, outcome=outcome, travel_time_s=travel)
    fields.update(shortest_length_cm=100.0, path_length_cm=100.0)
    return EpisodeRecord(**{**fields, **extra})


def test_join_and_yardstick_by_env_and_seed(tmp_path):
    records = [
        _record("oracle", 1, "success", 100.0, oracle_solvable=True, oracle_travel_time_s=100.0),
        _record("oracle", 2, "timeout", 300.0, oracle_solvable=False),
        _record("astar", 1, "success", 120.0),
        _record("astar", 2, "collision", 50.0),
    ]
    joined = join_oracle(records)
    assert joined[2].oracle_solvable is True and joined[2].oracle_travel_time_s == 100.0
    assert joined[3].oracle_solvable is False and joined[3].oracle_travel_time_s is None
    table = yardstick(joined, BIG)
    assert table["astar"]["solvable"] == 1 and table["astar"]["success_on_solvable"] == 1
    assert table["astar"]["time_ratio_mean"] == pytest.approx(1.2)
    assert table["oracle"]["time_ratio_mean"] == pytest.approx(1.0)
    assert agent_label("oracle") == "oracle (privileged)" and agent_label("astar") == "astar"
    path = tmp_path / "records.csv"
    write_records(path, joined)
    back = read_records(path)
    assert [r.oracle_solvable for r in back] == [True, False, True, False]
    assert back[2] == joined[2]
