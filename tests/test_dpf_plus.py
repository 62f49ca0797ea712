"""``dpf_plus``'s departures from ``dpf``, and the specs that reach them.

What a user relies on: :func:`dpf_gym.planning.taut_path` never lengthens a candidate and
keeps every segment free on the inflated grid (checked by sampling segments every 0.05 cell,
independently of the Amanatides-Woo walk the function uses); ``dpf`` drives the candidates
exactly as :func:`candidate_paths` returns them (the paper's method is unchanged);
``dpf_plus`` drives taut ones and still reaches the goal on the static map; a dotted spec
key reaches one field of a nested group and a bad one is named; ``dpf_plus`` with every
departure turned off drives exactly as ``dpf``.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import dpf_gym  # noqa: F401
from dpf_gym.agents import AgentSpecError, make_agent, parse_agent_spec
from dpf_gym.agents.dpf import DPFPlusParams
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
        DPFPlusParams(taut_passes=-1)


def _reset(spec: str, env_id: str, seed: int):
    env = gym.make(env_id)
    obs, info = env.reset(seed=seed)
    agent = make_agent(spec, env.observation_space, env.action_space)
    agent.reset(obs, agent_reset_info(info, agent))
    return agent


def test_dpf_defaults_keep_the_papers_candidates():
    prior, free, candidates = _candidates(DYNAMIC_LARGE, 0)
    agent = _reset("dpf", DYNAMIC_LARGE, 0)
    paths = agent._stats["candidate_paths_cm"]
    assert len(paths) == len(candidates.paths_cm)
    for got, want in zip(paths, candidates.paths_cm):
        np.testing.assert_array_equal(got, want)


def test_dpf_plus_drives_taut_candidates():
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


# --------------------------------------------------------------------------- the ORCA layer


@pytest.mark.parametrize(
    "key, value",
    [
        ("orca.time_horizon_s", -1.0),
        ("orca.body_margin_cm", -1.0),
        ("orca.static_time_horizon_s", 0.0),
        ("orca.static_time_horizon_s", float("nan")),
        ("orca.static_time_horizon_clear_s", -0.5),
        ("orca.clear_distance_cm", -1.0),
        ("orca.fallback_horizon_fraction", 0.0),
        ("orca.fallback_horizon_fraction", 1.5),
        ("orca.sidestep_deg", -10.0),
        ("orca.sidestep_deg", 180.0),
        ("orca.sidestep_keep_side", -1.0),
        ("orca.sidestep_keep_side", float("nan")),
        ("yielding.horizon_cm", -1.0),
        ("yielding.max_s", -2.0),
    ],
)
def test_bad_nested_fields_named(key, value):
    group, name = key.split(".")
    env = gym.make(STATIC)
    with pytest.raises(ValueError, match=rf"DPFPlusParams\.{group}: .*{name}"):
        make_agent("dpf_plus", env.observation_space, env.action_space, **{key: value})


def test_a_misspelled_nested_key_is_named_with_the_valid_ones():
    with pytest.raises(
        AgentSpecError, match=r"orca\.time_horizon.*valid parameters.*orca\.time_horizon_s"
    ):
        parse_agent_spec("dpf_plus:orca.time_horizon=4")
    with pytest.raises(TypeError, match=r"'orca'.*as a whole"):
        from dpf_gym.agents.orca_agent import ORCALayerParams

        env = gym.make(STATIC)
        make_agent(
            "dpf_plus:orca.time_horizon_s=4",
            env.observation_space,
            env.action_space,
            orca=ORCALayerParams(),
        )
    with pytest.raises(AgentSpecError, match=r"DPFPlusParams\.orca=4 must be a ORCALayerParams"):
        parse_agent_spec("dpf_plus:orca=4")
    with pytest.raises(AgentSpecError, match=r"unknown parameter.*'orca\.time_horizon_s'"):
        parse_agent_spec("dpf:orca.time_horizon_s=4")  # the paper's method has no ORCA layer


def test_a_nested_spec_key_reaches_the_orca_layer_and_keeps_the_groups_other_fields():
    pytest.importorskip("navground.core", reason="dpf_plus needs the baselines extra")
    default = _reset("dpf_plus", DYNAMIC_LARGE, 0)._orca
    short = _reset("dpf_plus:orca.time_horizon_s=3", DYNAMIC_LARGE, 0)._orca
    assert short._behavior.time_horizon == pytest.approx(1.5)  # what navground reads: half
    # every other field of the group keeps dpf_plus's value, not the class default
    assert short.params.static_time_horizon_clear_s == default.params.static_time_horizon_clear_s
    walls = _reset("dpf_plus:orca.static_time_horizon_s=0.5", DYNAMIC_LARGE, 0)._orca
    assert walls._behavior.static_time_horizon == pytest.approx(0.5)


def test_the_nested_ablation_changes_the_drive_and_a_spec_of_defaults_does_not():
    pytest.importorskip("navground.core", reason="dpf_plus needs the baselines extra")
    plain = run_episode("dpf_gym/Dynamic300x150-v0", "dpf_plus", 1_000_067)
    same = run_episode(
        "dpf_gym/Dynamic300x150-v0", "dpf_plus:orca.time_horizon_s=5:traffic.weight=0.5", 1_000_067
    )
    other = run_episode("dpf_gym/Dynamic300x150-v0", "dpf_plus:orca.time_horizon_s=2", 1_000_067)
    assert (same.travel_time_s, same.path_length_cm) == (plain.travel_time_s, plain.path_length_cm)
    assert (other.travel_time_s, other.path_length_cm) != (
        plain.travel_time_s,
        plain.path_length_cm,
    )


# --------------------------------------------------------------------------- switching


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


def test_the_time_cost_switches_before_the_robot_stalls():
    pytest.importorskip("navground.core", reason="dpf_plus needs the baselines extra")
    # tune seed: eq. 6 picks the shortest candidate through the lane of the box patrolling
    # x = 110 cm (docs/tuning_dpf_plus.md); the box is seen heading for the robot's crossing
    # while the robot still drives at full speed, and the predicted wait beats the detour
    env = gym.make("dpf_gym/Dynamic300x150-v0")
    step, remaining = _first_switch(env, "dpf_plus", seed=1_000_045)
    assert step >= 0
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
    long = _direct_joins("dpf_plus")
    assert long and all(length <= 150.0 + 1e-6 and free for length, free in long)
    assert max(length for length, _ in long) > 60.0  # a join the 60 cm range cannot offer


@pytest.mark.parametrize("value", [-1.0, "far"])
def test_bad_join_range_named(value):
    with pytest.raises((ValueError, TypeError), match="join_range_cm"):
        DPFPlusParams(join_range_cm=value)


#: every departure of dpf_plus turned off (docs/tuning_dpf_plus.md): the paper's method
ALL_DEPARTURES_OFF = (
    "dpf_plus:local_controller=potential_field:replan=true:switch_cost=eq6:taut_passes=0:"
    "join_range_cm=0:block_predict_s=none:yielding.horizon_cm=0:traffic.weight=0"
)


def test_dpf_plus_with_every_departure_off_drives_as_dpf():
    pytest.importorskip("navground.core", reason="dpf_plus needs the baselines extra")
    env_id, seed = "dpf_gym/Dynamic300x150-v0", 1_000_045
    paper, ablated = run_episode(env_id, "dpf", seed), run_episode(env_id, ALL_DEPARTURES_OFF, seed)
    keys = ("outcome", "travel_time_s", "path_length_cm", "switches", "replans", "steps")
    assert [getattr(ablated, k) for k in keys] == [getattr(paper, k) for k in keys]
    plus = run_episode(env_id, "dpf_plus", seed)
    assert [getattr(plus, k) for k in keys] != [getattr(paper, k) for k in keys]


@pytest.mark.parametrize(
    "field, value", [("switch_cost", "fastest"), ("wait_horizon_s", 0.0), ("wait_horizon_s", -1.0)]
)
def test_bad_switch_cost_named(field, value):
    with pytest.raises(ValueError, match=field):
        DPFPlusParams(**{field: value})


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
    pytest.importorskip("navground.core", reason="dpf_plus needs the baselines extra")
    assert _blocked_by_a_body_rushing_at_the_route("dpf")  # predict_s = 2 s reaches the route
    assert _blocked_by_a_body_rushing_at_the_route("dpf_plus:block_predict_s=none")
    assert not _blocked_by_a_body_rushing_at_the_route("dpf_plus:block_predict_s=0.5")
    assert _blocked_by_a_body_rushing_at_the_route("dpf_plus:block_predict_s=2:predict_s=0.5")


@pytest.mark.parametrize("value", [-0.5, "soon"])
def test_bad_block_predict_s_named(value):
    with pytest.raises((ValueError, TypeError), match="block_predict_s"):
        DPFPlusParams(block_predict_s=value)
