"""The evaluation protocol: what makes a dpf_gym number citable.

Seed splits, robot facts from the env, the agent's view of reset info, the shared safety
filter, env-side stuck, the crossing-phase option, agent specs, and the statistics (Wilson,
McNemar, SPL, paired differences). Every expectation here is computed by hand in the test
(geometry, Khatib's formula, a binomial tail), never taken from the code under test.
"""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest

import dpf_gym  # noqa: F401
from dpf_gym.agents import AGENTS, AgentSpecError, make_agent, parse_agent_spec
from dpf_gym.agents.base import RobotFacts
from dpf_gym.agents.safety import SafetyParams, VelocitySafetyFilter
from dpf_gym.config import EnvConfig, MovingBodyConfig, StaticBlock, WorldConfig
from dpf_gym.envs.dynamic_grid_env import DynamicGridEnv
from dpf_gym.evaluation.compare import ABLATIONS, CompareError, make_plan
from dpf_gym.evaluation.records import EpisodeRecord
from dpf_gym.evaluation.runner import run_episode
from dpf_gym.evaluation.stats import (
    mcnemar_exact,
    paired_comparison,
    summarize,
    wilson_interval,
)
from dpf_gym.planning.fields import moving_repulsion
from dpf_gym.seeds import SPLITS, SplitError, split_of, split_seeds

PLANNERS = ("astar", "dijkstra", "pf", "dpf")
DYNAMIC_SMALL = "dpf_gym/Dynamic300x150-v0"


def _open_env(**episode) -> DynamicGridEnv:
    """A 300 x 150 cm room without blocks or bodies: start (50, 75), goal (250, 75)."""
    world = WorldConfig(
        width_cm=300.0,
        height_cm=150.0,
        start_cm=(50.0, 75.0),
        goal_cm=(250.0, 75.0),
        start_goal_jitter_cm=0.0,
    )
    return DynamicGridEnv(config=EnvConfig(world=world), **episode)


def _record(agent: str, seed: int, outcome: str, **values) -> EpisodeRecord:
    fields = {f.name: 0 for f in dataclasses.fields(EpisodeRecord)}
    fields.update(
        agent=agent,
        env_id="e",
        seed=seed,
        outcome=outcome,
        path_length_cm=100.0,
        shortest_length_cm=100.0,
        travel_time_s=10.0,
    )
    for name in fields:
        if isinstance(fields[name], int) and name not in ("seed",) and name.endswith(("_s", "_cm")):
            fields[name] = float(fields[name])
    fields["min_clearance_cm"] = fields["mean_clearance_cm"] = fields["smoothness"] = 0.0
    fields.update(values)
    return EpisodeRecord(**fields)


# --------------------------------------------------------------------------- seed splits


def test_splits_are_the_published_disjoint_ranges():
    assert (SPLITS["train"].start, SPLITS["train"].stop) == (0, 1_000_000)
    assert (SPLITS["tune"].start, SPLITS["tune"].stop) == (1_000_000, 1_500_000)
    assert (SPLITS["test"].start, SPLITS["test"].stop) == (1_500_000, 2_000_000)
    assert split_of(999_999) == "train" and split_of(1_000_000) == "tune"
    assert split_of(1_500_000) == "test" and split_of(2_000_000) is None
    assert split_seeds("tune", 3, offset=10) == [1_000_010, 1_000_011, 1_000_012]
    with pytest.raises(SplitError, match="valid splits"):
        split_seeds("validation", 3)
    with pytest.raises(SplitError, match="do not fit"):
        split_seeds("tune", 10, offset=499_995)


def test_compare_runs_on_the_test_split_by_default_and_warns_elsewhere():
    notes: list[str] = []
    plan = make_plan(["Static300x150-v0"], ["astar"], episodes=3, note=notes.append)
    assert plan.split == "test"
    assert plan.seeds("dpf_gym/Static300x150-v0") == [1_500_000, 1_500_001, 1_500_002]
    assert plan.to_json()["split"] == "test"
    assert not any("warning" in n for n in notes)
    plan = make_plan(["Static300x150-v0"], ["astar"], 2, seed=5, split="tune", note=notes.append)
    assert plan.seeds("dpf_gym/Static300x150-v0") == [1_000_005, 1_000_006]
    assert any("warning" in n and "'tune'" in n for n in notes)
    with pytest.raises(CompareError, match="valid splits"):
        make_plan(["Static300x150-v0"], ["astar"], 2, split="holdout", note=notes.append)


def test_default_compare_adds_the_ablations_on_the_dynamic_map_only():
    plan = make_plan(episodes=1, note=lambda line: None)
    dynamic = plan.agents_by_env["dpf_gym/Dynamic600x600-v0"]
    static = plan.agents_by_env["dpf_gym/Static300x150-v0"]
    for spec in ABLATIONS:
        assert spec in dynamic
        assert spec not in static
    explicit = make_plan(["Dynamic600x600-v0"], ["dpf"], 1, note=lambda line: None)
    assert explicit.agents_by_env["dpf_gym/Dynamic600x600-v0"] == ("dpf",)


# --------------------------------------------------------------------------- robot facts


def test_reset_info_carries_the_robot_facts_of_the_config():
    env = gym.make(DYNAMIC_SMALL, max_speed_cm_s=5.0, control_dt_s=0.2, robot_radius_cm=9.0)
    _, info = env.reset(seed=0)
    assert info["robot"] == {"max_speed_cm_s": 5.0, "control_dt_s": 0.2, "radius_cm": 9.0}


def test_no_agent_parameter_duplicates_a_robot_fact():
    for name, cls in AGENTS.items():
        fields = {f.name for f in dataclasses.fields(cls.Params)}
        assert not fields & {"max_speed_cm_s", "control_dt_s", "robot_radius_cm"}, name


@pytest.mark.parametrize("name", PLANNERS)
def test_speed_and_period_from_gym_make_reach_every_agent(name):
    seen: list[RobotFacts] = []

    def spy(env, agent, observation, info):
        seen.append(agent.robot)

    run_episode(
        DYNAMIC_SMALL,
        name,
        3,
        env_kwargs={"max_speed_cm_s": 5.0, "control_dt_s": 0.2, "max_episode_steps": 20},
        on_step=spy,
    )
    assert seen and all(r == RobotFacts(5.0, 0.2, 10.0) for r in seen)


def test_a_faster_robot_gets_there_sooner_with_the_same_agent():
    # the command is normalised by the speed the agent was told; a 12 cm/s robot driving
    # A*'s path needs about 8/12 of the 8 cm/s robot's time
    slow = run_episode("dpf_gym/Static300x150-v0", "astar", 1_000_000)
    fast = run_episode(
        "dpf_gym/Static300x150-v0", "astar", 1_000_000, env_kwargs={"max_speed_cm_s": 12.0}
    )
    assert slow.outcome == fast.outcome == "success"
    assert fast.travel_time_s == pytest.approx(slow.travel_time_s * 8 / 12, rel=0.05)


def test_reset_without_robot_facts_is_a_clear_error():
    env = gym.make("dpf_gym/Static300x150-v0")
    observation, info = env.reset(seed=0)
    agent = make_agent("astar", env.observation_space, env.action_space)
    with pytest.raises(ValueError, match=r"info\['robot'\]"):
        agent.reset(observation, {"map_prior": info["map_prior"]})


def test_the_runner_hands_an_agent_only_map_prior_and_robot(monkeypatch):
    seen: list[set[str]] = []
    base = AGENTS["astar"]

    class Spy(base):
        def _reset(self, observation, info):
            seen.append(set(info))
            super()._reset(observation, info)

    monkeypatch.setitem(AGENTS, "astar", Spy)
    record = run_episode("dpf_gym/Static300x150-v0", "astar", 0)
    assert seen == [{"map_prior", "robot"}]
    assert record.outcome == "success"  # and that is all it needs


# --------------------------------------------------------------------------- the env's rules


@pytest.mark.parametrize(
    "speed_fraction, stuck_at",
    [(0.0, 20), (0.25, 20), (0.5, None)],  # 0, 2 and 4 cm/s against 5 cm per 2 s
)
def test_env_truncates_as_stuck_when_the_cost_to_go_stalls(speed_fraction, stuck_at):
    env = _open_env(stuck_window_s=2.0, stuck_progress_cm=5.0)
    env.reset(seed=0)
    action = np.array([speed_fraction, 0.0], np.float32)
    for step in range(1, 101):  # noqa: B007 - the step truncation came at is asserted
        _, _, terminated, truncated, info = env.step(action)
        if truncated:
            break
    if stuck_at is None:  # 8 cm of progress in every 2 s window: never stuck
        assert not truncated and info["metrics"]["outcome"] == "running"
    else:  # 0 or 4 cm of progress in the first 2 s (20 periods): stuck at period 20
        assert truncated and not terminated
        assert step == stuck_at and info["metrics"]["outcome"] == "stuck"


def test_stuck_rule_can_be_turned_off():
    env = _open_env(stuck_window_s=0.0)
    env.reset(seed=0)
    for _ in range(100):
        _, _, terminated, truncated, _ = env.step(np.zeros(2, np.float32))
        assert not (terminated or truncated)


def test_smoothness_and_clearance_of_a_hand_built_trajectory():
    # 10 periods along +x then 10 along +y at 8 cm/s: 8 cm each, one right-angle turn.
    # The nearest obstacle is the left map edge: clearance = x - radius (10 cm).
    env = _open_env()
    env.reset(seed=0)
    for action in [(1.0, 0.0)] * 10 + [(0.0, 1.0)] * 10:
        _, _, _, _, info = env.step(np.array(action, np.float32))
    metrics = info["metrics"]
    assert metrics["path_length_cm"] == pytest.approx(16.0, abs=1e-6)
    assert metrics["smoothness"] == pytest.approx((math.pi / 2) / 0.16, rel=1e-6)
    assert metrics["min_clearance_cm"] == pytest.approx(40.0, abs=1e-6)
    expected_mean = (sum(40.0 + 0.8 * k for k in range(11)) + 10 * 48.0) / 21
    assert metrics["mean_clearance_cm"] == pytest.approx(expected_mean, abs=1e-6)


def test_shortest_length_is_the_straight_line_in_an_open_room():
    env = _open_env()
    _, info = env.reset(seed=0)
    assert info["metrics"]["shortest_length_cm"] == pytest.approx(200.0, abs=0.5)


def test_crossing_phase_random_is_seeded_and_differs_from_shortest_path_phasing():
    def crossing_positions(phase: str, seed: int) -> np.ndarray:
        env = gym.make(DYNAMIC_SMALL, crossing_phase=phase)
        env.reset(seed=seed)
        world = env.unwrapped._world
        crossing = world.bodies.motion == 2  # MOTION_CODES["crossing"]
        return world.bodies.position_cm[crossing].copy()

    differs = 0
    for seed in range(5):
        random_a = crossing_positions("random", seed)
        np.testing.assert_array_equal(random_a, crossing_positions("random", seed))
        differs += not np.allclose(random_a, crossing_positions("shortest_path", seed))
    assert differs >= 4
    with pytest.raises(ValueError, match="crossing_phase"):
        gym.make(DYNAMIC_SMALL, crossing_phase="sometimes")


# --------------------------------------------------------------------------- forces and filter


def test_repulsive_force_is_khatib_pointing_away_from_the_body():
    # body centre 20 cm along +x, radius 5; robot radius 10: surface clearance 5 cm.
    # Khatib (erratum: 1/d - 1/d0): k (1/5 - 1/30) / 5^2 = 50 * (1/6) / 25 = 1/3, along -x
    rel = np.array([[20.0, 0.0]])
    vel = np.zeros((1, 2))
    fx, fy = moving_repulsion(
        0.0, 0.0, rel, vel, np.array([5.0]), np.array([1.0]), 10.0, 50.0, 30.0, 0.5, 0.0, 0, 0
    )
    assert fx == pytest.approx(-1.0 / 3.0, rel=1e-9) and fy == pytest.approx(0.0, abs=1e-12)
    # just inside the influence distance the force vanishes continuously (1/d - d0 would not)
    rel_far = np.array([[44.999, 0.0]])
    fx, _ = moving_repulsion(
        0.0, 0.0, rel_far, vel, np.array([5.0]), np.array([1.0]), 10.0, 50.0, 30.0, 0.5, 0.0, 0, 0
    )
    assert -1e-6 < fx <= 0.0


def _filter_observation(rel, vel, radius):
    k = len(radius)
    return {
        "position": np.array([150.0, 75.0], np.float32),
        "obstacles_rel_pos": np.array(rel, np.float32).reshape(k, 2),
        "obstacles_vel": np.array(vel, np.float32).reshape(k, 2),
        "obstacles_radius": np.array(radius, np.float32),
        "obstacles_mask": np.ones(k, np.float32),
    }


def _closest_gap(rel, body_vel, robot_vel, horizon_s):
    times = np.linspace(0.0, horizon_s, 2501)
    offset = np.array(rel) + np.outer(times, np.array(body_vel) - np.array(robot_vel))
    return float(np.min(np.hypot(offset[:, 0], offset[:, 1])))


def test_safety_filter_turns_or_slows_for_a_head_on_body_and_keeps_a_clear_command():
    free = np.ones((150, 300), bool)
    prior = {"origin_cm": np.zeros(2), "resolution_cm": 1.0}
    # 20 cm of travel at 8 cm/s: a 2.5 s horizon
    params = SafetyParams(safety_filter=True, safety_horizon_cm=20.0, safety_margin_cm=3.0)
    safety = VelocitySafetyFilter(
        free, prior, robot_radius_cm=10.0, params=params, max_speed_cm_s=8.0
    )
    # head-on: 40 cm ahead, closing at 8 cm/s toward a robot that wants 8 cm/s forward:
    # contact (gap 23 cm) would come after (40 - 23) / 16 = 1.06 s < 2.5 s
    observation = _filter_observation([40.0, 0.0], [-8.0, 0.0], [10.0])
    vx, vy = safety.filter(observation, 8.0, 0.0)
    assert (vx, vy) != (8.0, 0.0)
    assert _closest_gap([40.0, 0.0], [-8.0, 0.0], [vx, vy], 2.5) >= 23.0 - 1e-6
    assert safety.interventions == 1
    # the same body moving away, and no body at all: the command passes unchanged
    away = _filter_observation([40.0, 0.0], [9.0, 0.0], [10.0])
    assert safety.filter(away, 8.0, 0.0) == pytest.approx((8.0, 0.0))
    clear = dict(observation, obstacles_mask=np.zeros(1, np.float32))
    assert safety.filter(clear, 8.0, 0.0) == (8.0, 0.0)


def test_safety_filter_is_a_switch_of_every_planner():
    env = gym.make(DYNAMIC_SMALL)
    for name in PLANNERS:
        on = make_agent(name, env.observation_space, env.action_space, safety_filter=True)
        off = make_agent(name, env.observation_space, env.action_space, safety_filter=False)
        assert on.params.safety_filter and not off.params.safety_filter
    assert make_agent("dpf", env.observation_space, env.action_space).params.safety_filter
    assert not make_agent("astar", env.observation_space, env.action_space).params.safety_filter


# --------------------------------------------------------------------------- eq. 6 selection


def _two_route_env() -> DynamicGridEnv:
    # one block in the middle; start and goal sit low, so the route below it is shorter
    world = WorldConfig(
        width_cm=300.0,
        height_cm=150.0,
        blocks=(StaticBlock(((130.0, 40.0, 170.0, 110.0),)),),
        start_cm=(70.0, 60.0),
        goal_cm=(230.0, 60.0),
        start_goal_jitter_cm=0.0,
    )
    return DynamicGridEnv(config=EnvConfig(world=world))


def _selected_route(observation, info) -> str:
    env = _two_route_env()
    agent = make_agent("dpf", env.observation_space, env.action_space)
    agent.reset(observation, {"map_prior": info["map_prior"], "robot": info["robot"]})
    stats = agent.stats()
    costs = stats["candidate_costs_cm"]
    assert stats["selected_path"] == int(np.argmin(costs))  # eq. 7: the minimum cost wins
    path = stats["planned_path_cm"]
    return "below" if path[:, 1].min() < 40.0 else "above"


def test_eq6_selects_the_shorter_route_when_it_is_as_safe():
    env = _two_route_env()
    observation, info = env.reset(seed=0)
    assert _selected_route(observation, info) == "below"


def test_eq6_selects_the_longer_route_when_a_body_blocks_the_shorter():
    env = _two_route_env()
    observation, info = env.reset(seed=0)
    # a standing body of radius 12 in the 40 cm corridor below the block: 20 + 24 > 40
    observation = {k: v.copy() for k, v in observation.items()}
    observation["obstacles_rel_pos"][0] = (150.0 - 70.0, 20.0 - 60.0)
    observation["obstacles_vel"][0] = (0.0, 0.0)
    observation["obstacles_radius"][0] = 12.0
    observation["obstacles_mask"][0] = 1.0
    assert _selected_route(observation, info) == "above"


# --------------------------------------------------------------------------- agent specs


def test_agent_specs_parse_typed_values_and_name_what_is_wrong():
    assert parse_agent_spec("dpf") == ("dpf", {})
    assert parse_agent_spec("astar:replan=on_block:safety_filter=true") == (
        "astar",
        {"replan": "on_block", "safety_filter": True},
    )
    assert parse_agent_spec("dpf:paths.n_alternatives=3:paths.max_stretch=1.5")[1] == {
        "paths.n_alternatives": 3,
        "paths.max_stretch": 1.5,
    }
    for spec, message in [
        ("nope:x=1", "unknown agent 'nope'"),
        ("dpf:switching", "is not KEY=VALUE"),
        ("dpf:swtiching=false", "unknown parameter"),
        ("dpf:paths.max_stretch=0.5", "max_stretch"),
        ("dpf:replan=true:replan=false", "twice"),
    ]:
        with pytest.raises(AgentSpecError, match=message):
            parse_agent_spec(spec)


def test_a_spec_is_a_variant_in_records_and_switching_false_never_switches():
    # a slow body sweeping the corridor over the cup (the shortest route), which the robot
    # (20 cm) and the body (16 cm) cannot pass side by side (as in test_agents.py)
    blocker = MovingBodyConfig(
        motion="crossing",
        radius_cm=8.0,
        waypoints_cm=((175.0, 124.0), (175.0, 141.0)),
        speed_cm_s_range=(1.0, 2.0),
    )
    env_kwargs = {"moving_bodies": (blocker,), "max_episode_steps": 600}
    plain = run_episode("dpf_gym/Static300x150-v0", "dpf", 0, env_kwargs=env_kwargs)
    ablated = run_episode(
        "dpf_gym/Static300x150-v0", "dpf:switching=false", 0, env_kwargs=env_kwargs
    )
    assert plain.agent == "dpf" and ablated.agent == "dpf:switching=false"
    assert plain.switches >= 1 and ablated.switches == 0
    assert 0 <= plain.switches_link <= plain.switches


def test_compare_refuses_a_bad_spec_before_any_work():
    with pytest.raises(CompareError, match="unknown parameter"):
        make_plan(["Static300x150-v0"], ["dpf:switchng=false"], 1, note=lambda line: None)


# --------------------------------------------------------------------------- statistics


def test_wilson_interval_matches_the_published_values():
    # Wilson (1927) / Newcombe (1998) table: 8 of 10 -> [0.490, 0.943]; 0 of 10 -> [0, 0.278]
    low, high = wilson_interval(8, 10)
    assert (round(low, 3), round(high, 3)) == (0.490, 0.943)
    low, high = wilson_interval(0, 10)
    assert low == 0.0 and round(high, 3) == 0.278
    assert all(math.isnan(v) for v in wilson_interval(0, 0))


def test_mcnemar_exact_is_the_two_sided_binomial_tail():
    assert mcnemar_exact(0, 5) == pytest.approx(2 * 0.5**5)  # 0.0625
    assert mcnemar_exact(1, 6) == pytest.approx(2 * (1 + 7) / 2**7)  # 0.125
    assert mcnemar_exact(0, 0) == 1.0


def test_spl_weights_success_by_the_shortest_over_the_driven_length():
    assert _record("a", 0, "success", path_length_cm=125.0).spl == pytest.approx(0.8)
    assert _record("a", 0, "success", path_length_cm=90.0).spl == 1.0  # capped
    assert _record("a", 0, "collision", path_length_cm=100.0).spl == 0.0
    summary = summarize(
        [
            _record("a", 0, "success", path_length_cm=125.0),
            _record("a", 1, "collision"),
        ]
    )
    entry = summary["e"]["a"]
    assert entry["spl"] == pytest.approx(0.4)
    assert entry["rate_ci"]["success"] == pytest.approx(wilson_interval(1, 2))


def test_paired_comparison_counts_discordant_seeds_and_differences_on_common_successes():
    records = []
    for seed in range(6):  # ref succeeds everywhere; the agent fails on seeds 0-2
        records.append(_record("ref", seed, "success", travel_time_s=10.0))
        outcome = "collision" if seed < 3 else "success"
        records.append(_record("agent", seed, outcome, travel_time_s=12.0))
    result = paired_comparison(records, "agent", "ref", "e")
    assert result["seeds"] == 6
    assert result["success_table"] == {
        "both": 3,
        "only_agent": 0,
        "only_reference": 3,
        "neither": 0,
    }
    assert result["mcnemar_p"] == pytest.approx(0.25)
    travel = result["differences"]["travel_time_s"]
    assert travel["n"] == 3 and travel["mean"] == pytest.approx(2.0)
    assert travel["ci_low"] == travel["ci_high"] == pytest.approx(2.0)


@pytest.mark.parametrize(
    "option, value",
    [("stuck_window_s", -1.0), ("stuck_progress_cm", float("nan")), ("crossing_phase", "early")],
)
def test_bad_protocol_options_name_the_field(option, value):
    with pytest.raises(ValueError, match=option):
        gym.make(DYNAMIC_SMALL, **{option: value})


def test_bad_local_controller_names_the_choices():
    env = gym.make(DYNAMIC_SMALL)
    with pytest.raises(ValueError, match="local_controller"):
        make_agent("dpf_plus", env.observation_space, env.action_space, local_controller="pid")
    with pytest.raises(AgentSpecError, match="switching"):
        parse_agent_spec("dpf:switching=maybe")
