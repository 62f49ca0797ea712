"""The planner agents behind one interface: A*, Dijkstra, plain potential field, Dynamic D-PF.

Each test asserts a property a user of the benchmark relies on: the baselines reach the goal
without touching a block, A* and Dijkstra agree on cost while A* expands fewer cells, the
plain potential field is caught by the U-shaped block, D-PF switches paths around a body
that blocks the shortest path (where blind Dijkstra collides) and succeeds on the dynamic
600x600 map, every agent acts inside the action space from the spaces and reset info
alone, and the same seed replays the same episode.
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import dpf_gym  # noqa: F401
from dpf_gym.agents import AGENTS, STAT_KEYS, make_agent
from dpf_gym.agents.tracking import PathTracker, safety_grid
from dpf_gym.config import MovingBodyConfig
from dpf_gym.evaluation import run_episode
from dpf_gym.grid import make_map_prior
from dpf_gym.planning.smoothing import segment_is_free, segments_free

#: the planners of this module (the RL agent needs a trained policy; see test_rl.py)
PLANNERS = ("astar", "dijkstra", "pf", "dpf")
STATIC = "dpf_gym/Static300x150-v0"
DYNAMIC_SMALL = "dpf_gym/Dynamic300x150-v0"
DYNAMIC_LARGE = "dpf_gym/Dynamic600x600-v0"
SEEDS = range(5)
#: the U-shaped block of the static map, inner region (the potential field's trap)
CUP_X, CUP_Y = (148.0, 200.0), (45.0, 115.0)

#: a slow body that sweeps the whole corridor over the cup (the shortest route): the
#: corridor is 35 cm high and the robot (20 cm) and the body (16 cm) cannot pass each other
BLOCKER = MovingBodyConfig(
    motion="crossing",
    radius_cm=8.0,
    waypoints_cm=((175.0, 124.0), (175.0, 141.0)),
    speed_cm_s_range=(1.0, 2.0),
)


def _episodes(env_id, agent, seeds, env_kwargs=None, agent_params=None):
    env = gym.make(env_id, **(env_kwargs or {}))
    try:
        return [
            run_episode(env_id, agent, seed, agent_params=agent_params, env=env) for seed in seeds
        ]
    finally:
        env.close()


@pytest.fixture(scope="module")
def static_records():
    return {name: _episodes(STATIC, name, SEEDS) for name in ("astar", "dijkstra", "dpf", "pf")}


# --------------------------------------------------------------------------- registry


def test_unknown_agent_lists_valid_names():
    env = gym.make(STATIC)
    with pytest.raises(ValueError, match="unknown agent 'nope'") as error:
        make_agent("nope", env.observation_space, env.action_space)
    for name in PLANNERS:
        assert repr(name) in str(error.value)


@pytest.mark.parametrize("name", PLANNERS)
def test_unknown_parameter_lists_valid_ones(name):
    env = gym.make(STATIC)
    with pytest.raises(TypeError, match="unknown parameter") as error:
        make_agent(name, env.observation_space, env.action_space, lookahead=3)
    first_field = dataclasses.fields(AGENTS[name].Params)[0].name
    assert first_field in str(error.value)


@pytest.mark.parametrize(
    "name, params",
    [
        ("astar", {"replan": "sometimes"}),
        ("dijkstra", {"margin_cm": -1.0}),
        ("pf", {"d0_cm": 0.0}),
        ("dpf", {"paths.max_stretch": 0.9}),
        ("dpf", {"paths.n_alternatives": -1}),
        ("dpf", {"local.speed_fraction": 1.5}),
    ],
)
def test_invalid_parameter_value_names_the_field(name, params):
    env = gym.make(STATIC)
    field = next(iter(params)).rpartition(".")[2]
    with pytest.raises(ValueError, match=field):
        make_agent(name, env.observation_space, env.action_space, **params)


# --------------------------------------------------------------------------- interface


def _handmade_episode():
    """Spaces, an observation and reset info built without any env object."""
    from gymnasium import spaces

    k, beams = 4, 16
    box = lambda low, high, shape: spaces.Box(low, high, shape, np.float32)  # noqa: E731
    observation_space = spaces.Dict(
        {
            "position": box(0.0, 200.0, (2,)),
            "velocity": box(-200.0, 200.0, (2,)),
            "goal": box(0.0, 200.0, (2,)),
            "lidar": box(0.0, 150.0, (beams,)),
            "obstacles_rel_pos": box(-500.0, 500.0, (k, 2)),
            "obstacles_vel": box(-200.0, 200.0, (k, 2)),
            "obstacles_radius": box(0.0, 500.0, (k,)),
            "obstacles_mask": box(0.0, 1.0, (k,)),
        }
    )
    action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
    prior = make_map_prior([(80.0, 0.0, 100.0, 120.0)], 200.0, 150.0, 1.0, 10.0)
    observation = {
        "position": np.array([30.0, 30.0], np.float32),
        "velocity": np.zeros(2, np.float32),
        "goal": np.array([170.0, 40.0], np.float32),
        "lidar": np.full(beams, 150.0, np.float32),
        "obstacles_rel_pos": np.zeros((k, 2), np.float32),
        "obstacles_vel": np.zeros((k, 2), np.float32),
        "obstacles_radius": np.zeros(k, np.float32),
        "obstacles_mask": np.zeros(k, np.float32),
    }
    # one perceived body ahead, moving toward the robot
    observation["obstacles_rel_pos"][0] = (30.0, 5.0)
    observation["obstacles_vel"][0] = (-3.0, 0.0)
    observation["obstacles_radius"][0] = 8.0
    observation["obstacles_mask"][0] = 1.0
    # what the runner hands an agent: the map prior and the robot's facts, nothing else
    info = {
        "map_prior": prior,
        "robot": {"max_speed_cm_s": 8.0, "control_dt_s": 0.1, "radius_cm": 10.0},
    }
    return observation_space, action_space, observation, info


@pytest.mark.parametrize("name", PLANNERS)
def test_agent_runs_from_spaces_and_reset_info_alone(name):
    observation_space, action_space, observation, info = _handmade_episode()
    agent = make_agent(name, observation_space, action_space)
    agent.reset(observation, info)
    inflated = info["map_prior"]["inflated"]
    goal = observation["goal"]
    for step in range(600):
        action, state = agent.predict(observation)
        assert action_space.contains(action)
        assert state is None
        observation = dict(observation)
        # integrate the command as the env does (8 cm/s, 0.1 s); the body vanishes after 5
        observation["position"] = (observation["position"] + 0.8 * action).astype(np.float32)
        if step == 5:
            observation["obstacles_mask"] = np.zeros_like(observation["obstacles_mask"])
        x, y = observation["position"]
        assert not inflated[int(y), int(x)], f"{name} drove into the wall at {x:.1f}, {y:.1f}"
        if np.hypot(*(observation["position"] - goal)) < 5.0:
            break
    stats = agent.stats()
    for key in STAT_KEYS:
        assert key in stats
    if name != "pf":  # the planners get around the wall from the prior alone
        assert np.hypot(*(observation["position"] - goal)) < 5.0, name


@pytest.mark.parametrize("name", PLANNERS)
def test_actions_in_action_space_and_plan_arrays(name):
    env = gym.make(DYNAMIC_SMALL)
    agent = make_agent(name, env.observation_space, env.action_space)
    observation, info = env.reset(seed=3)
    agent.reset(observation, info)
    for _ in range(150):
        action, _ = agent.predict(observation)
        assert env.action_space.contains(action), action
        assert float(np.hypot(*action)) <= 1.0 + 1e-6
        observation, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    stats = agent.stats()
    assert stats["plan_time_s"] > 0
    planned = np.asarray(stats["planned_path_cm"])
    # the first plan starts at the robot and ends at the goal; a planner's plan stays off
    # the blocks of the prior inflated by the robot radius (sampled every cm)
    assert np.hypot(*(planned[-1] - info["goal_cm"])) < 1.0
    if name != "pf":  # the plain field's "plan" is the straight line it is attracted along
        prior = info["map_prior"]
        for a, b in zip(planned[:-1], planned[1:]):
            n = max(int(np.hypot(*(b - a))), 1) + 1
            for x, y in a + np.linspace(0, 1, n)[:, None] * (b - a):
                assert not prior["occupancy"][int(y), int(x)], (name, x, y)
    # 150 periods of acting got the robot closer to the goal
    start_gap = np.hypot(*(info["start_cm"] - info["goal_cm"]))
    assert np.hypot(*(observation["position"] - info["goal_cm"])) < start_gap - 20.0

    # the env accepts the plan as a render overlay
    env.unwrapped.set_render_overlay(
        planned_path_cm=stats["planned_path_cm"],
        candidate_paths_cm=stats["candidate_paths_cm"],
        path_net_cm=stats["path_net_cm"],
        markers_cm=stats["switch_points_cm"],
    )


@pytest.mark.parametrize("name", PLANNERS)
def test_same_seed_same_record(name):
    first = _episodes(DYNAMIC_SMALL, name, [7])[0].without_timing()
    second = _episodes(DYNAMIC_SMALL, name, [7])[0].without_timing()
    assert first == second


def test_reset_clears_episode_stats():
    env = gym.make(STATIC, moving_bodies=(BLOCKER,))
    agent = make_agent("dpf", env.observation_space, env.action_space)
    for seed in (0, 0):
        observation, info = env.reset(seed=seed)
        agent.reset(observation, info)
        for _ in range(400):
            action, _ = agent.predict(observation)
            observation, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
        assert agent.stats()["switches"] == 1  # not 2 after the second episode


# --------------------------------------------------------------------------- static map


@pytest.mark.parametrize("name", ["astar", "dijkstra", "dpf"])
def test_planners_reach_goal_without_collision(static_records, name):
    for record in static_records[name]:
        assert record.outcome == "success", record
        assert record.collisions == 0
        assert record.min_clearance_cm > 0.5  # tracking never cuts a corner into a block


def test_astar_and_dijkstra_same_cost_astar_expands_fewer():
    env = gym.make(STATIC)
    for seed in SEEDS:
        observation, info = env.reset(seed=seed)
        stats = {}
        for name in ("astar", "dijkstra"):
            agent = make_agent(name, env.observation_space, env.action_space)
            agent.reset(observation, info)
            stats[name] = agent.stats()
        assert stats["astar"]["plan_cost_cm"] == pytest.approx(stats["dijkstra"]["plan_cost_cm"])
        assert stats["astar"]["nodes_expanded"] < stats["dijkstra"]["nodes_expanded"]


def test_astar_travelled_length_near_smoothed_plan(static_records):
    for record in static_records["astar"]:
        # the straight start-goal line is ~284 cm; the route over the cup ~8% more
        assert 280.0 < record.path_length_cm < 320.0


def test_dpf_length_within_5_percent_of_astar(static_records):
    for dpf, astar in zip(static_records["dpf"], static_records["astar"]):
        assert dpf.seed == astar.seed
        assert abs(dpf.path_length_cm - astar.path_length_cm) <= 0.05 * astar.path_length_cm


def test_plain_potential_field_stalls_in_the_cup(static_records):
    stuck = [r for r in static_records["pf"] if r.outcome == "stuck"]
    assert len(stuck) >= 4  # "most seeds"
    assert all(r.collisions == 0 for r in static_records["pf"])


def test_plain_potential_field_stops_inside_the_u_block():
    env = gym.make(STATIC)
    for params in ({}, {"d0_cm": 20.0}, {"k_rep_cm2": 500.0}):
        agent = make_agent("pf", env.observation_space, env.action_space, **params)
        observation, info = env.reset(seed=1)
        agent.reset(observation, info)
        for _ in range(1200):
            action, _ = agent.predict(observation)
            observation, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated or agent.stats()["stuck"]:
                break
        assert agent.stats()["stuck"], params
        x, y = observation["position"]
        assert CUP_X[0] < x < CUP_X[1] and CUP_Y[0] < y < CUP_Y[1], (params, x, y)


# --------------------------------------------------------------------------- switching


@pytest.fixture(scope="module")
def blocked_records():
    kwargs = {"moving_bodies": (BLOCKER,)}
    return {
        "dpf": _episodes(STATIC, "dpf", SEEDS, env_kwargs=kwargs),
        "dijkstra": _episodes(STATIC, "dijkstra", SEEDS, env_kwargs=kwargs),
    }


def test_dpf_switches_around_a_blocking_body(blocked_records):
    for record in blocked_records["dpf"]:
        assert record.outcome == "success", record
        assert record.collisions == 0
        assert record.switches >= 1


def test_blind_dijkstra_fails_on_the_blocked_route(blocked_records):
    for record in blocked_records["dijkstra"]:
        assert record.outcome != "success" or record.collisions > 0, record


def test_astar_replan_on_block_goes_around_the_body():
    records = _episodes(
        STATIC, "astar", SEEDS[:3], {"moving_bodies": (BLOCKER,)}, {"replan": "on_block"}
    )
    for record in records:
        assert record.outcome == "success", record
        assert record.replans >= 1
        assert record.switches == 0


def test_switch_point_recorded_and_route_changes():
    env = gym.make(STATIC, moving_bodies=(BLOCKER,))
    agent = make_agent("dpf", env.observation_space, env.action_space)
    observation, info = env.reset(seed=2)
    agent.reset(observation, info)

    def side(route):
        """Which way a route passes the cup: its height where it first crosses x = 175 cm."""
        for a, b in zip(route[:-1], route[1:]):
            if min(a[0], b[0]) <= 175.0 <= max(a[0], b[0]) and a[0] != b[0]:
                return a[1] + (175.0 - a[0]) / (b[0] - a[0]) * (b[1] - a[1])
        raise AssertionError("route never crosses x = 175 cm")

    assert side(agent.stats()["planned_path_cm"]) > CUP_Y[1]  # selected: the shortest, over
    for _ in range(600):
        action, _ = agent.predict(observation)
        observation, _, terminated, truncated, _ = env.step(action)
        if agent.stats()["switches"]:
            break
    stats = agent.stats()
    assert stats["switches"] == 1
    assert stats["switch_points_cm"].shape == (1, 2)
    assert side(stats["planned_path_cm"]) < CUP_Y[0]  # now under the cup


# --------------------------------------------------------------------------- dynamic map


def test_dpf_succeeds_on_dynamic_600x600():
    records = _episodes(DYNAMIC_LARGE, "dpf", range(10))
    successes = [r.outcome == "success" and r.collisions == 0 for r in records]
    assert sum(successes) >= 9, [(r.seed, r.outcome) for r in records]
    # the paper: 800-840 cm; detours around moving bodies make some episodes longer
    lengths = [r.path_length_cm for r, ok in zip(records, successes) if ok]
    assert 770.0 < float(np.median(lengths)) < 1000.0


# --------------------------------------------------------------------------- tracker


def test_tracker_follows_a_corner_without_cutting_it():
    prior = make_map_prior([(50.0, 0.0, 100.0, 50.0)], 150.0, 100.0, 1.0, 10.0)
    safe = safety_grid(prior["occupancy"], 10.0, 1.0)
    path = np.array([[20.0, 62.0], [112.0, 62.0], [112.0, 20.0]])  # hugs the block's corner
    tracker = PathTracker(lookahead_cm=15.0)
    tracker.set_safety_grid(safe, prior)
    tracker.set_path(path)
    position = path[0].copy()
    for _ in range(400):
        action = tracker.command(position)
        assert np.hypot(*action) <= 1.0 + 1e-6
        position = position + action * 8.0 * 0.1
        row, col = int(position[1]), int(position[0])
        assert safe[row, col], position  # the disc never overlaps the block
        if np.hypot(*(position - path[-1])) < 1.0:
            break
    assert np.hypot(*(position - path[-1])) < 1.0


def test_tracker_carrot_is_near_the_longest_free_look_ahead_at_a_corner():
    """Rounding a corner, the carrot is within a sixteenth of the look-ahead of the longest
    free one (a brute-force scan of the path at 0.05 cm), never behind a block: halving
    the look-ahead instead left it at 7.5 of 15 cm while up to 14 cm was free, and toggled
    between the two lengths step after step (a turn of the robot each time)."""
    prior = make_map_prior([(50.0, 0.0, 100.0, 50.0)], 150.0, 100.0, 1.0, 10.0)
    safe = safety_grid(prior["occupancy"], 10.0, 1.0)
    path = np.array([[20.0, 62.0], [112.0, 62.0], [112.0, 20.0]])  # hugs the block's corner
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
    lookahead = 15.0
    tracker = PathTracker(lookahead_cm=lookahead)
    tracker.set_safety_grid(safe, prior)
    tracker.set_path(path)
    position = path[0].copy()
    shortened = 0
    for _ in range(400):
        action = tracker.command(position)
        carrot = np.array(tracker.carrot_cm)
        assert segment_is_free(safe, position, carrot, prior)
        arcs = tracker.progress_cm + np.arange(0.0, lookahead + 1e-9, 0.05)
        points = np.stack([np.interp(arcs, cum, path[:, 0]), np.interp(arcs, cum, path[:, 1])], 1)
        free = segments_free(safe, np.repeat([position], len(points), 0), points, prior)
        longest = arcs[np.flatnonzero(free)[-1]] - tracker.progress_cm
        ahead = arcs[np.argmin(np.hypot(*(points - carrot).T))] - tracker.progress_cm
        if longest < lookahead - 0.5:
            shortened += 1
            assert ahead >= longest - lookahead / 16 - 0.05, (position, ahead, longest)
        position = position + action * 8.0 * 0.1
        if np.hypot(*(position - path[-1])) < 1.0:
            break
    assert np.hypot(*(position - path[-1])) < 1.0
    assert shortened >= 10  # the guard did shorten the look-ahead (the test is not vacuous)
