"""``dpf_plus``'s departures from ``dpf``: taut candidate paths (issue 12).

What a user relies on: :func:`dpf_gym.planning.taut_path` never lengthens a candidate and
keeps every segment free on the inflated grid (checked by sampling segments every 0.05 cell,
independently of the Amanatides-Woo walk the function uses); ``dpf`` with its defaults
drives the candidates exactly as :func:`candidate_paths` returns them (the paper's method is
unchanged); ``dpf_plus`` drives taut ones and still reaches the goal on the static map.
"""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest

import dpf_gym  # noqa: F401
from dpf_gym.agents import make_agent
from dpf_gym.agents.dpf_agent import DPFParams, DPFPlusParams
from dpf_gym.config import MovingBodyConfig
from dpf_gym.evaluation import run_episode
from dpf_gym.evaluation.runner import agent_reset_info
from dpf_gym.grid import inflate
from dpf_gym.planning import polyline_length, shortcut_path, taut_path
from dpf_gym.planning.alternatives import candidate_paths

MARGIN_CM = 2.0
STATIC = "dpf_gym/Static300x150-v0"
DYNAMIC_LARGE = "dpf_gym/Dynamic600x600-v0"


def _samples_free(free: np.ndarray, path: np.ndarray, spacing: float = 0.05) -> bool:
    for a, b in zip(path[:-1], path[1:]):
        n = max(int(math.ceil(np.hypot(*(b - a)) / spacing)), 1)
        points = a + np.linspace(0.0, 1.0, n + 1)[:, None] * (b - a)
        rows = np.floor(points[:, 1]).astype(int)
        cols = np.floor(points[:, 0]).astype(int)
        inside = (rows >= 0) & (rows < free.shape[0]) & (cols >= 0) & (cols < free.shape[1])
        if not (inside.all() and free[rows, cols].all()):
            return False
    return True


def _candidates(env_id: str, seed: int):
    env = gym.make(env_id)
    obs, info = env.reset(seed=seed)
    env.close()
    prior = info["map_prior"]
    free = ~inflate(prior["occupancy"], prior["robot_radius_cm"] + MARGIN_CM, 1.0)
    start, goal = obs["position"].astype(float), obs["goal"].astype(float)
    cell = lambda xy: (int(xy[1] // prior["resolution_cm"]), int(xy[0] // prior["resolution_cm"]))  # noqa: E731
    return (
        prior,
        free,
        candidate_paths(free, cell(start), cell(goal), prior, start_cm=start, goal_cm=goal),
    )


@pytest.mark.parametrize("env_id, seed", [(STATIC, 0), (DYNAMIC_LARGE, 0), (DYNAMIC_LARGE, 1)])
def test_taut_candidates_no_longer_and_collision_free(env_id, seed):
    prior, free, candidates = _candidates(env_id, seed)
    shortened = 0
    for path in candidates.paths_cm:
        taut = taut_path(path, free, prior, max_passes=4)
        assert polyline_length(taut) <= polyline_length(path) + 1e-9
        np.testing.assert_allclose(taut[0], path[0])
        np.testing.assert_allclose(taut[-1], path[-1])
        assert _samples_free(free, taut)
        shortened += polyline_length(taut) < polyline_length(path) - 0.5
    if env_id == DYNAMIC_LARGE:  # it pulls some candidate tighter than the greedy shortcut
        assert shortened >= 1


def test_taut_path_straightens_a_bent_path_in_open_ground():
    free = np.ones((50, 50), dtype=bool)
    free[20:30, 20:30] = False  # a block the path must go round
    prior = {"resolution_cm": 1.0, "origin_cm": np.zeros(2)}
    bent = np.array([[2.5, 2.5], [10.5, 30.5], [15.5, 35.5], [47.5, 47.5]])
    assert _samples_free(free, bent)
    assert len(shortcut_path(bent, free, prior)) == 3  # greedy shortcut keeps a bend
    taut = taut_path(bent, free, prior)
    assert _samples_free(free, taut)
    assert polyline_length(taut) < polyline_length(shortcut_path(bent, free, prior)) - 1.0
    np.testing.assert_allclose(taut[[0, -1]], bent[[0, -1]])


def test_taut_path_rejects_bad_spacing_and_leaves_short_paths():
    free = np.ones((5, 5), dtype=bool)
    prior = {"resolution_cm": 1.0, "origin_cm": np.zeros(2)}
    two = np.array([[0.5, 0.5], [4.5, 4.5]])
    np.testing.assert_array_equal(taut_path(two, free, prior), two)
    with pytest.raises(ValueError, match="spacing_cm"):
        taut_path(np.array([[0.5, 0.5], [2.5, 0.5], [4.5, 4.5]]), free, prior, spacing_cm=0.0)


def test_bad_taut_passes_named():
    with pytest.raises(ValueError, match="taut_passes"):
        DPFParams(taut_passes=-1)


def _reset(spec: str, env_id: str, seed: int):
    env = gym.make(env_id)
    obs, info = env.reset(seed=seed)
    agent = make_agent(spec, env.observation_space, env.action_space)
    agent.reset(obs, agent_reset_info(info, agent))
    return agent


def test_dpf_defaults_keep_the_papers_candidates():
    assert DPFParams().taut_passes == 0
    prior, free, candidates = _candidates(DYNAMIC_LARGE, 0)
    agent = _reset("dpf", DYNAMIC_LARGE, 0)
    paths = agent._stats["candidate_paths_cm"]
    assert len(paths) == len(candidates.paths_cm)
    for got, want in zip(paths, candidates.paths_cm):
        np.testing.assert_array_equal(got, want)


def test_dpf_plus_drives_taut_candidates():
    assert DPFPlusParams().taut_passes > 0
    plain = _reset("dpf_plus:taut_passes=0", DYNAMIC_LARGE, 0)._stats["candidate_paths_cm"]
    taut = _reset("dpf_plus", DYNAMIC_LARGE, 0)._stats["candidate_paths_cm"]
    assert len(plain) == len(taut)
    assert all(polyline_length(t) <= polyline_length(p) + 1e-9 for t, p in zip(taut, plain))
    assert sum(polyline_length(taut[k]) for k in range(len(taut))) < sum(
        polyline_length(p) for p in plain
    )


@pytest.mark.parametrize("seed", [0, 1])
def test_dpf_plus_reaches_the_goal_on_the_static_map(seed):
    pytest.importorskip("navground.core", reason="dpf_plus needs the baselines extra")
    record = run_episode(STATIC, "dpf_plus", seed)
    astar = run_episode(STATIC, "astar", seed)
    assert record.outcome == "success", record
    assert record.collisions == 0
    assert record.path_length_cm <= 1.02 * astar.path_length_cm


# --- issue 12d: ORCA output filter, ORCA horizon, yield speed -----------------------------


def test_blend_is_a_convex_combination_of_previous_and_new():
    from dpf_gym.agents.dpf_agent import _blend

    new, previous = (10.0, -4.0), (-2.0, 6.0)
    for b in (0.0, 0.25, 0.5, 0.9):
        got = _blend(new, previous, b)
        assert got == pytest.approx(((1 - b) * 10.0 + b * -2.0, (1 - b) * -4.0 + b * 6.0))
    assert _blend(new, previous, 0.0) == new


@pytest.mark.parametrize(
    "field, value",
    [
        ("orca_smoothing", -0.1),
        ("orca_smoothing", 1.0),
        ("yield_speed_fraction", 1.0),
        ("yield_speed_fraction", -0.5),
        ("orca_time_horizon_s", -1.0),
        ("orca_body_margin_cm", -1.0),
        ("orca_static_time_horizon_s", 0.0),
        ("orca_static_time_horizon_s", float("nan")),
        ("orca_static_time_horizon_clear_s", -0.5),
        ("orca_clear_distance_cm", -1.0),
        ("orca_fallback_horizon_fraction", 0.0),
        ("orca_fallback_horizon_fraction", 1.5),
        ("orca_sidestep_tolerance", -0.1),
        ("orca_sidestep_tolerance", 2.0),
        ("orca_sidestep_deg", -10.0),
        ("orca_sidestep_deg", 180.0),
        ("orca_sidestep_keep_side", -1.0),
        ("orca_sidestep_keep_side", float("nan")),
    ],
)
def test_bad_orca_and_yield_fields_named(field, value):
    with pytest.raises(ValueError, match=field):
        DPFParams(**{field: value})


def test_new_fields_default_off_for_dpf():
    params = DPFParams()
    assert (params.orca_smoothing, params.orca_time_horizon_s, params.yield_speed_fraction) == (
        0.0,
        0.0,
        0.0,
    )


def test_orca_time_horizon_reaches_the_orca_layer_only_for_dpf_plus():
    pytest.importorskip("navground.core", reason="dpf_plus needs the baselines extra")
    from dpf_gym.agents.orca_agent import ORCAParams

    assert ORCAParams().time_horizon_s == 8.0  # the orca agent's own default stays
    plain = _reset("dpf_plus:orca_time_horizon_s=0", DYNAMIC_LARGE, 0)
    assert plain._orca.params.time_horizon_s == ORCAParams().time_horizon_s
    short = _reset("dpf_plus:orca_time_horizon_s=3", DYNAMIC_LARGE, 0)
    assert short._orca.params.time_horizon_s == 3.0
    assert short._orca._behavior.time_horizon == pytest.approx(1.5)


def test_orca_margin_and_fallback_reach_the_layer_and_default_to_the_orca_agents():
    pytest.importorskip("navground.core", reason="dpf_plus needs the baselines extra")
    from dpf_gym.agents.orca_agent import ORCAParams

    default = _reset("dpf_plus", DYNAMIC_LARGE, 0)._orca.params
    assert default.body_margin_cm == ORCAParams().body_margin_cm
    assert default.fallback_horizon_fraction == ORCAParams().fallback_horizon_fraction
    # the ablation of departure 8: the layer as it was before the fallback and the 2 cm
    before = _reset(
        "dpf_plus:orca_body_margin_cm=1:orca_fallback_horizon_fraction=1", DYNAMIC_LARGE, 0
    )._orca.params
    assert (before.body_margin_cm, before.fallback_horizon_fraction) == (1.0, 1.0)
    assert before.time_horizon_s == 5.0  # dpf_plus's own horizon is kept
    assert default.sidestep_tolerance == ORCAParams().sidestep_tolerance
    spec = "dpf_plus:orca_sidestep_tolerance=0.01:orca_sidestep_keep_side=0"
    tied = _reset(spec, DYNAMIC_LARGE, 0)._orca.params
    assert (tied.sidestep_tolerance, tied.sidestep_keep_side) == (0.01, 0.0)
    with pytest.raises(ValueError, match="orca_sidestep_keep_side=0"):
        DPFPlusParams(orca_sidestep_tolerance=0.01)  # with the inherited side rule
    assert default.sidestep_deg == ORCAParams().sidestep_deg
    wide = _reset("dpf_plus:orca_sidestep_deg=90", DYNAMIC_LARGE, 0)._orca.params
    assert (wide.sidestep_deg, wide.sidestep_tolerance) == (90.0, ORCAParams().sidestep_tolerance)
    # the side rule (departure 11) is the orca agent's; its ablation turns it off
    assert default.sidestep_keep_side == ORCAParams().sidestep_keep_side == float("inf")
    ablated = _reset("dpf_plus:orca_sidestep_keep_side=0", DYNAMIC_LARGE, 0)._orca.params
    assert ablated.sidestep_keep_side == 0.0
    assert default.static_time_horizon_s == ORCAParams().static_time_horizon_s
    walls = _reset("dpf_plus:orca_static_time_horizon_s=0.5", DYNAMIC_LARGE, 0)._orca
    assert walls.params.static_time_horizon_s == 0.5
    assert walls._behavior.static_time_horizon == pytest.approx(0.5)  # what navground reads
    # departure 12: dpf_plus shortens the wall horizon away from bodies; the orca agent does not
    assert default.static_time_horizon_clear_s == 0.75
    assert ORCAParams().static_time_horizon_clear_s == 0
    off = _reset("dpf_plus:orca_static_time_horizon_clear_s=0", DYNAMIC_LARGE, 0)._orca.params
    assert off.static_time_horizon_clear_s == 0
    clear = _reset(
        "dpf_plus:orca_static_time_horizon_clear_s=0.75:orca_clear_distance_cm=30", DYNAMIC_LARGE, 0
    )._orca.params
    assert (clear.static_time_horizon_clear_s, clear.clear_distance_cm) == (0.75, 30.0)


def test_orca_smoothing_filters_the_orca_output():
    pytest.importorskip("navground.core", reason="dpf_plus needs the baselines extra")
    env = gym.make(DYNAMIC_LARGE)
    obs, info = env.reset(seed=0)
    agent = make_agent("dpf_plus:orca_smoothing=0.5", env.observation_space, env.action_space)
    agent.reset(obs, agent_reset_info(info, agent))
    outputs = iter([np.array([10.0, 0.0]), np.array([0.0, 10.0])])
    agent._orca.command = lambda observation, preferred: next(outputs)
    px, py = (float(v) for v in obs["position"])
    speed = agent.robot.max_speed_cm_s
    agent._tracker.update(obs["position"])  # the carrot of this step, as _predict sets it
    seen = bool(obs["obstacles_mask"].any())
    first = agent._tracker_command(obs, px, py, seen) * speed
    second = agent._tracker_command(obs, px, py, seen) * speed
    np.testing.assert_allclose(first, [10.0, 0.0], rtol=1e-6)  # nothing to blend with yet
    np.testing.assert_allclose(second, [5.0, 5.0], rtol=1e-6)  # 0.5 * new + 0.5 * previous


# --------------------------------------------------------------------------- switch_after_s

#: a slow body sweeping the 35 cm corridor over the cup (the shortest route), which the
#: robot cannot pass: D-PF with switching goes under the cup (as in tests/test_agents.py)
CORRIDOR_BLOCKER = MovingBodyConfig(
    motion="crossing",
    radius_cm=8.0,
    waypoints_cm=((175.0, 124.0), (175.0, 141.0)),
    speed_cm_s_range=(1.0, 2.0),
)


def _first_switch(env: gym.Env, spec: str, seed: int) -> tuple[int, list[float]]:
    """Play ``spec``; return the step of its first switch (-1 if none) and the remaining
    route length (cm) before each step up to it."""
    agent = make_agent(spec, env.observation_space, env.action_space)
    observation, info = env.reset(seed=seed)
    agent.reset(observation, agent_reset_info(info, agent))
    remaining = []
    for step in range(1200):
        remaining.append(agent._route.length_cm - agent._tracker.progress_cm)
        action, _ = agent.predict(observation)
        if agent.stats()["switches"]:
            return step, remaining
        observation, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    return -1, remaining


def test_switch_after_s_does_not_switch_while_the_robot_drives_on():
    env = gym.make(STATIC, moving_bodies=(CORRIDOR_BLOCKER,))
    step_now, remaining = _first_switch(env, "dpf_plus:switch_cost=eq6:switch_after_s=0", seed=2)
    assert step_now >= 30
    assert remaining[step_now - 30] - remaining[step_now] > 0.5 * 8.0 * 3.0  # driving on
    step_late, _ = _first_switch(env, "dpf_plus:switch_cost=eq6:switch_after_s=3", seed=2)
    assert step_late == -1 or step_late > step_now + 30


#: dpf_plus before switch_cost="time": eq. 6 costs, switching only once stalled for 5 s
STALL_RULE = "dpf_plus:switch_cost=eq6:switch_after_s=5"


def test_a_stalled_robot_switches_out_of_the_patrolled_lane():
    pytest.importorskip("navground.core", reason="dpf_plus needs the baselines extra")
    # tune seed: eq. 6 picks the shortest candidate through the lane of the box patrolling
    # x = 110 cm, and the robot gets stuck behind the box (docs/tuning_dpf_plus.md)
    env = gym.make("dpf_gym/Dynamic300x150-v0")
    step, remaining = _first_switch(env, STALL_RULE, seed=1_000_045)
    window = round(5.0 / 0.1)  # control period 0.1 s
    assert step >= window
    progress = remaining[step - window] - remaining[step]
    # stalled: less than half the cruising distance (8 cm/s) over the window; one control
    # step of slack, since ``remaining`` is read before each step's tracker update
    assert progress < 0.5 * 8.0 * 5.0 + 0.8, progress


def test_the_time_cost_switches_before_the_robot_stalls():
    pytest.importorskip("navground.core", reason="dpf_plus needs the baselines extra")
    # the same seed: the box is seen heading for the robot's crossing while the robot still
    # drives at full speed; the predicted wait beats the detour, so the switch comes first
    env = gym.make("dpf_gym/Dynamic300x150-v0")
    step, remaining = _first_switch(env, "dpf_plus", seed=1_000_045)
    late, _ = _first_switch(env, STALL_RULE, seed=1_000_045)
    assert 0 <= step < late
    assert remaining[max(step - 10, 0)] - remaining[step] > 0.5 * 8.0 * 1.0  # still driving


def _direct_joins(spec: str, seed: int = 1_000_107, fraction: float = 0.35):
    """The direct-join switch options of ``spec`` on 300x150 with the robot put at
    ``fraction`` of its selected candidate's samples: (first segment, free on the agent's
    safe grid) per option."""
    from dpf_gym.planning.smoothing import segments_free

    env = gym.make("dpf_gym/Dynamic300x150-v0")
    agent = make_agent(spec, env.observation_space, env.action_space)
    obs, info = env.reset(seed=seed)
    agent.reset(obs, agent_reset_info(info, agent))
    samples = agent._route.samples.samples_cm
    observation = {key: value.copy() for key, value in obs.items()}
    observation["position"][:] = samples[int(fraction * len(samples))]
    agent._tracker.update(observation["position"])
    out = []
    for option, _point, kind in agent._switch_options(observation):
        if kind != "direct":
            continue
        a, b = option.path_cm[0], option.path_cm[1]
        free = segments_free(agent._map.safe_free, a[None, :], b[None, :], agent._map.prior)
        out.append((float(np.hypot(*(b - a))), bool(free[0])))
    return out


def test_join_range_reaches_candidates_beyond_the_longest_link():
    pytest.importorskip("navground.core", reason="dpf_plus needs the baselines extra")
    # the robot on the lower candidate, 59 cm from the upper one at its nearest
    short = _direct_joins("dpf_plus:join_range_cm=0")  # 0: max_link_cm's 60 cm
    assert short and all(length <= 60.0 + 1e-6 and free for length, free in short)
    assert DPFPlusParams().join_range_cm == 150.0 and DPFParams().join_range_cm == 0.0
    long = _direct_joins("dpf_plus")
    assert long and all(length <= 150.0 + 1e-6 and free for length, free in long)
    assert max(length for length, _ in long) > 60.0  # a join the 60 cm range cannot offer


@pytest.mark.parametrize("value", [-1.0, "far"])
def test_bad_join_range_named(value):
    with pytest.raises((ValueError, TypeError), match="join_range_cm"):
        DPFParams(join_range_cm=value)


def test_dpf_plus_defaults_and_ablation():
    params = DPFPlusParams()
    assert params.switching and params.switch_cost == "time" and params.switch_after_s == 0
    assert DPFParams().switch_cost == "eq6" and DPFParams().switch_after_s == 0.0  # the paper's
    # the documented ablation spec of every departure gives back dpf's parameters exactly
    spec = (
        "dpf_plus:local_controller=potential_field:replan=true:switch_cost=eq6:taut_passes=0:"
        "yield_horizon_cm=0:yield_max_s=5:orca_time_horizon_s=0:join_range_cm=0:"
        "block_predict_s=none:orca_static_time_horizon_clear_s=none:"
        "yield_open_clearance_cm=none:traffic_weight=0"
    )
    env = gym.make(STATIC)
    agent = make_agent(spec, env.observation_space, env.action_space)
    assert dataclasses.asdict(agent.params) == dataclasses.asdict(DPFParams())


def test_bad_switch_after_named():
    with pytest.raises(ValueError, match="switch_after_s"):
        DPFParams(switch_after_s=-1.0)


@pytest.mark.parametrize(
    "field, value", [("switch_cost", "fastest"), ("wait_horizon_s", 0.0), ("wait_horizon_s", -1.0)]
)
def test_bad_switch_cost_named(field, value):
    with pytest.raises(ValueError, match=field):
        DPFParams(**{field: value})


# --------------------------------------------------------------------------- block_predict_s


def _blocked_by_a_body_rushing_at_the_route(spec: str) -> bool:
    """Whether ``spec`` counts its route as blocked by one body 40 cm to the side of the
    route point 16 cm ahead (reached in 2 s at 8 cm/s), heading straight at it at 20 cm/s:
    the body is on the route in 2 s, and 30 cm from it after 0.5 s."""
    env = gym.make(STATIC)
    obs, info = env.reset(seed=0)
    agent = make_agent(spec, env.observation_space, env.action_space)
    agent.reset(obs, agent_reset_info(info, agent))
    samples, arcs = agent._route.samples.ahead(0.0, 40.0)
    i = int(np.argmin(np.abs(arcs - 16.0)))
    tangent = samples[i + 1] - samples[i - 1]
    normal = np.array([-tangent[1], tangent[0]]) / np.hypot(*tangent)
    observation = {key: value.copy() for key, value in obs.items()}
    body = samples[i] + 40.0 * normal
    observation["obstacles_rel_pos"][0] = body - observation["position"]
    observation["obstacles_vel"][0] = -20.0 * normal
    observation["obstacles_radius"][0] = 5.0
    observation["obstacles_mask"][0] = 1.0
    return agent._blocked(observation, agent._route, agent._tracker.progress_cm)


def test_block_predict_s_caps_the_prediction_of_the_blocking_test_alone():
    assert _blocked_by_a_body_rushing_at_the_route("dpf")  # predict_s = 2 s reaches the route
    assert not _blocked_by_a_body_rushing_at_the_route("dpf:block_predict_s=0.5")
    assert _blocked_by_a_body_rushing_at_the_route("dpf:block_predict_s=2:predict_s=0.5")
    assert DPFParams().block_predict_s is None  # dpf: the one predict_s, as before
    assert DPFPlusParams().block_predict_s == 1.0


@pytest.mark.parametrize("value", [-0.5, "soon"])
def test_bad_block_predict_s_named(value):
    with pytest.raises((ValueError, TypeError), match="block_predict_s"):
        DPFParams(block_predict_s=value)
