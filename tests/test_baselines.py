"""The standard dynamic-obstacle baselines: ORCA, DWA and D* Lite.

What a user relies on: ORCA, DWA and D* Lite get round a body that comes head-on along the
route, where blind A* runs into it; D* Lite returns A*'s cost on a static map, stays optimal as
cells are blocked and freed, and expands fewer cells than A* searching from scratch at the
same moments of the same blocked episode; a missing ``baselines`` extra says how to install
it; bad parameters name the field; every agent replays the same episode for the same seed.
"""

from __future__ import annotations

import sys

import gymnasium as gym
import numpy as np
import pytest

import dpf_gym  # noqa: F401
from dpf_gym.agents import AGENTS, AgentSpecError, make_agent, parse_agent_spec
from dpf_gym.agents.tracking import StaticMap
from dpf_gym.config import MovingBodyConfig
from dpf_gym.evaluation import run_episode
from dpf_gym.evaluation.compare import AGENT_ORDER
from dpf_gym.planning.dstar_lite import DStarLite
from dpf_gym.planning.rectangles import occupancy_rectangles, outline_segments
from dpf_gym.planning.search import shortest_path

STATIC = "dpf_gym/Static300x150-v0"
DYNAMIC_SMALL = "dpf_gym/Dynamic300x150-v0"
DYNAMIC_LARGE = "dpf_gym/Dynamic600x600-v0"
BASELINES = ("orca", "dwa", "dstar_lite")

#: the only body of the 600x600 map: it drives down the first leg of the route (4 cm off its
#: centre line, well inside the 20 cm that make contact) straight at the robot, in open
#: ground with room to pass on either side
HEAD_ON = MovingBodyConfig(
    motion="linear",
    radius_cm=10.0,
    position_cm=(203.5, 314.0),
    speed_cm_s_range=(4.0, 4.0),
    heading_deg_range=(240.0, 240.0),
)

#: the test_agents blocker: a slow body sweeping the corridor over the cup (the shortest
#: route), so every planner that sees it must replan
BLOCKER = MovingBodyConfig(
    motion="crossing",
    radius_cm=8.0,
    waypoints_cm=((175.0, 124.0), (175.0, 141.0)),
    speed_cm_s_range=(1.0, 2.0),
)


def _needs(name: str) -> None:
    if name == "orca":
        pytest.importorskip("navground.core", reason="orca needs the baselines extra")


def _episode(env_id, spec, seed, **env_kwargs):
    env = gym.make(env_id, **env_kwargs)
    try:
        return run_episode(env_id, spec, seed, env=env)
    finally:
        env.close()


# --------------------------------------------------------------------------- registry


def test_baselines_registered_and_in_default_compare():
    for name in BASELINES:
        assert AGENTS[name].name == name
        assert name in AGENT_ORDER


def test_orca_without_extra_names_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "navground", None)
    monkeypatch.setitem(sys.modules, "navground.core", None)
    env = gym.make(STATIC)
    with pytest.raises(ImportError, match=r"pip install dpf_gym\[baselines\]"):
        make_agent("orca", env.observation_space, env.action_space)


def test_dpf_plus_with_the_orca_layer_without_extra_names_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "navground", None)
    monkeypatch.setitem(sys.modules, "navground.core", None)
    env = gym.make(STATIC)
    with pytest.raises(ImportError, match=r"pip install dpf_gym\[baselines\]"):
        make_agent("dpf_plus", env.observation_space, env.action_space)
    make_agent("dpf_plus:local_controller=tracker", env.observation_space, env.action_space)


@pytest.mark.parametrize(
    "spec, field",
    [
        ("orca:time_horizon_s=0", "time_horizon_s"),
        ("orca:fallback_horizon_fraction=2", "fallback_horizon_fraction"),
        ("dwa:n_side=4", "n_side"),
        ("dwa:accel_cm_s2=-1", "accel_cm_s2"),
        ("dstar_lite:repair=sometimes", "repair"),
        ("dstar_lite:sweep_s=-1", "sweep_s"),
    ],
)
def test_bad_parameter_names_the_field(spec, field):
    with pytest.raises(AgentSpecError, match=field):
        parse_agent_spec(spec)


# --------------------------------------------------------------------------- avoidance


@pytest.mark.parametrize("name", ["orca", "dwa", "dstar_lite", "dpf_plus"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_baseline_avoids_head_on_body(name, seed):
    _needs("orca" if name == "dpf_plus" else name)
    blind = _episode(DYNAMIC_LARGE, "astar", seed, moving_bodies=(HEAD_ON,))
    record = _episode(DYNAMIC_LARGE, name, seed, moving_bodies=(HEAD_ON,))
    assert blind.outcome == "collision"  # the scenario does test avoidance
    assert record.outcome == "success", record
    assert record.collisions == 0


# --------------------------------------------------------------------------- D* Lite


@pytest.mark.parametrize("env_id", [STATIC, DYNAMIC_LARGE])
def test_dstar_lite_cost_equals_astar_on_static_map(env_id):
    env = gym.make(env_id)
    observation, info = env.reset(seed=3)
    static_map = StaticMap(info["map_prior"], 2.0)
    start = static_map.cell(observation["position"])
    goal = static_map.cell(observation["goal"])
    grid = static_map.endpoint_grid(
        static_map.plan_free, observation["position"], observation["goal"]
    )
    planner = DStarLite(grid, start, goal)
    planner.plan()
    cells, cost = planner.path()
    astar = shortest_path(grid, start, goal)
    assert cost == pytest.approx(astar.cost, rel=1e-12)
    assert tuple(cells[0]) == start and tuple(cells[-1]) == goal
    # the agent's first plan is that path
    agent = make_agent("dstar_lite", env.observation_space, env.action_space)
    agent.reset(observation, info)
    assert agent.stats()["plan_cost_cm"] == pytest.approx(astar.cost * static_map.resolution_cm)


def test_dstar_lite_repairs_to_the_optimum_as_cells_change():
    rng = np.random.default_rng(0)
    for _trial in range(20):
        free = rng.random((30, 40)) > 0.3
        free[0, 0] = free[-1, -1] = True
        planner = DStarLite(free, (0, 0), (29, 39))
        planner.plan()
        grid, start = free.copy(), (0, 0)
        for _step in range(8):
            cells, _ = planner.path()
            if len(cells) > 1:
                start = tuple(int(v) for v in cells[1])
            grid = np.where(rng.random(grid.shape) < 0.02, ~grid, grid)
            grid[start] = grid[29, 39] = True
            planner.update(start, grid)
            expected = shortest_path(grid, start, (29, 39)).cost
            _, cost = planner.path()
            assert cost == pytest.approx(expected, rel=1e-12) or cost == expected == np.inf


def test_dstar_lite_expands_fewer_than_astar_from_scratch():
    # the same stamps at the same moments, answered by repair or by A* from scratch
    incremental = _episode(DYNAMIC_LARGE, "dstar_lite", 0, moving_bodies=(HEAD_ON,))
    scratch = _episode(DYNAMIC_LARGE, "dstar_lite:repair=scratch", 0, moving_bodies=(HEAD_ON,))
    assert incremental.outcome == scratch.outcome == "success"
    assert incremental.replans > 0 and scratch.replans > 0
    assert incremental.nodes_expanded < scratch.nodes_expanded


def test_dstar_lite_commits_to_a_free_path_past_a_patrolling_body():
    # a slow body sweeping the corridor of the shortest route: re-choosing the optimum
    # every step flips the robot between routes; committing to a free path gets it through
    record = _episode(STATIC, "dstar_lite:switch_gain_cm=inf", 0, moving_bodies=(BLOCKER,))
    assert record.outcome == "success"
    assert record.collisions == 0


def test_dstar_lite_rejects_a_grid_of_another_shape():
    planner = DStarLite(np.ones((5, 5), bool), (0, 0), (4, 4))
    with pytest.raises(ValueError, match="shape"):
        planner.update((0, 0), np.ones((5, 6), bool))


# --------------------------------------------------------------------------- geometry


def test_rectangles_cover_the_occupancy_and_outline_closes_it():
    env = gym.make(STATIC)
    _, info = env.reset(seed=0)
    prior = info["map_prior"]
    occupancy = np.asarray(prior["occupancy"], bool)
    rects = occupancy_rectangles(occupancy, prior["resolution_cm"], prior["origin_cm"])
    cover = np.zeros_like(occupancy)
    for x0, y0, x1, y1 in rects.astype(int):
        cover[y0:y1, x0:x1] = True
    assert (cover == occupancy).all()
    segments = outline_segments(occupancy, prior["resolution_cm"], prior["origin_cm"])
    # every segment end is shared by another segment: closed outlines
    ends = np.concatenate([segments[:, :2], segments[:, 2:]])
    _, counts = np.unique(ends, axis=0, return_counts=True)
    assert (counts % 2 == 0).all()


# --------------------------------------------------------------------------- determinism


@pytest.mark.parametrize("name", BASELINES)
def test_same_seed_same_record(name):
    _needs(name)
    first = _episode(DYNAMIC_SMALL, name, 7).without_timing()
    second = _episode(DYNAMIC_SMALL, name, 7).without_timing()
    assert first == second


def test_without_navground_compare_skips_orca_by_default_and_refuses_it_by_name(monkeypatch):
    import sys

    from dpf_gym.evaluation.compare import CompareError, make_plan

    monkeypatch.setitem(sys.modules, "navground", None)
    monkeypatch.setitem(sys.modules, "navground.core", None)
    notes: list[str] = []
    plan = make_plan(["Static300x150-v0"], None, 1, note=notes.append)  # every agent
    assert "orca" not in plan.agents_by_env["dpf_gym/Static300x150-v0"]
    assert "astar" in plan.agents_by_env["dpf_gym/Static300x150-v0"]
    assert any("'orca'" in n and "dpf_gym[baselines]" in n for n in notes), notes
    with pytest.raises(CompareError, match=r"agent 'orca' cannot run.*dpf_gym\[baselines\]"):
        make_plan(["Static300x150-v0"], ["astar", "orca"], 1, note=notes.append)


def test_orca_layer_static_segments_equal_a_test_of_every_segment():
    # the candidate shortcut (segments near an anchor, renewed after 20 cm) must give exactly
    # the segments within range that testing all of them gives, all along a long drive
    pytest.importorskip("navground")
    from dpf_gym.agents.base import RobotFacts
    from dpf_gym.agents.orca_agent import ORCALayerParams, ORCALocalLayer

    env = gym.make(DYNAMIC_LARGE)
    _, info = env.reset(seed=1_000_000)
    layer = ORCALocalLayer(info["map_prior"], RobotFacts.from_info(info), ORCALayerParams(), 8)
    a = layer._segments[:, :2]
    ab = layer._segments[:, 2:] - a
    rng = np.random.default_rng(0)
    seen = set()
    for t in np.linspace(0.0, 1.0, 600):  # corner to corner, 1.4 cm a step, with jitter
        position = np.array([10.0 + 580.0 * t, 590.0 - 580.0 * t]) + rng.normal(0.0, 1.0, 2)
        layer._static_obstacles(position)
        # the reference: every segment's distance, in numpy, independently of the layer
        along = np.clip(((position - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-12), 0, 1)
        distances = np.hypot(*(a + along[:, None] * ab - position).T)
        everything = distances < layer.params.neighbor_range_cm
        assert layer._segments_near == tuple(np.flatnonzero(everything).tolist())
        seen.add(layer._segments_near)
    assert len(seen) > 10  # the drive crossed many different neighbourhoods


#: a point of open ground on the 600x600 map: nothing static within 50 cm
OPEN_GROUND = (170.0, 190.0)


def test_orca_layer_velocity_is_navgrounds_compute_cmd_for_a_velocity_target():
    # the layer calls ORCA's velocity computation directly (one binding call); it must give
    # what navground's public compute_cmd gives for the same velocity target, up to
    # navground's float32 rounding, with bodies and static segments in play
    pytest.importorskip("navground")
    layer, observation = _layer_and_observation(
        1.0, [((30.0, 5.0), (-5.0, 0.0), 8.0), ((-20.0, 25.0), (2.0, -4.0), 6.0)], (3.0, 1.0)
    )
    observation["position"][:] = (60.0, 300.0)  # near the map's west edge: static segments
    layer.command(observation, np.array([4.0, 0.0]))  # loads the bodies and the segments
    assert layer._segments_near and len(layer._state.neighbors) == 2
    core = layer._core
    rng = np.random.default_rng(3)
    changed = 0
    for _ in range(300):
        preferred = rng.uniform(-8.0, 8.0, 2)
        if np.hypot(*preferred) > 8.0:
            continue
        direct = layer._orca(preferred)
        layer._behavior.target = core.Target.Velocity(preferred)
        public = np.asarray(layer._behavior.compute_cmd(layer.robot.control_dt_s / 2.0).velocity)
        np.testing.assert_allclose(direct, public, rtol=0, atol=1e-5)
        changed += not np.allclose(direct, preferred, atol=1e-3)
    assert changed > 20  # ORCA did alter many of the preferred velocities


def _layer_and_observation(fraction: float, bodies, velocity=(0.0, 0.0), **params):
    """An ORCA layer (``fallback_horizon_fraction=fraction`` and ``params``) and an
    observation with ``bodies`` (relative position, velocity, radius) around a robot at
    :data:`OPEN_GROUND` of the 600x600 map. Also returns the robot's facts."""
    from dpf_gym.agents.base import RobotFacts
    from dpf_gym.agents.orca_agent import ORCALayerParams, ORCALocalLayer

    env = gym.make(DYNAMIC_LARGE)
    obs, info = env.reset(seed=1_000_000)
    assert not _occupied_near(info["map_prior"], OPEN_GROUND, 50.0)
    layer = ORCALocalLayer(
        info["map_prior"],
        RobotFacts.from_info(info),
        ORCALayerParams(fallback_horizon_fraction=fraction, **params),
        len(obs["obstacles_mask"]),
    )
    observation = {key: np.zeros_like(value) for key, value in obs.items()}
    observation["position"][:] = OPEN_GROUND
    observation["velocity"][:] = velocity
    for k, (rel, vel, radius) in enumerate(bodies):
        observation["obstacles_rel_pos"][k] = rel
        observation["obstacles_vel"][k] = vel
        observation["obstacles_radius"][k] = radius
        observation["obstacles_mask"][k] = 1.0
    return layer, observation


def _occupied_near(map_prior, point, radius_cm: float) -> bool:
    occupancy = np.asarray(map_prior["occupancy"], dtype=bool)
    resolution = float(map_prior["resolution_cm"])
    rows, cols = np.nonzero(occupancy)
    x = (cols + 0.5) * resolution + float(map_prior["origin_cm"][0])
    y = (rows + 0.5) * resolution + float(map_prior["origin_cm"][1])
    return bool(np.any(np.hypot(x - point[0], y - point[1]) < radius_cm))


#: four bodies closing in from four sides at 6 cm/s, 20 cm of gap each: no velocity keeps
#: all four off for ORCA's 8 s, every velocity does for 2 s
SQUEEZE = [
    ((0.0, -40.0), (0.0, 6.0), 8.0),
    ((0.0, 40.0), (0.0, -6.0), 8.0),
    ((-40.0, 0.0), (6.0, 0.0), 8.0),
    ((40.0, 0.0), (-6.0, 0.0), 8.0),
]


def test_orca_fallback_horizon_drives_on_when_the_program_is_infeasible():
    pytest.importorskip("navground")
    preferred = np.array([5.6, 5.6])
    # off: RVO2's least-penetration answer, the same whatever the preferred velocity
    layer, observation = _layer_and_observation(1.0, SQUEEZE)
    stay = layer.command(observation, preferred)
    assert layer._infeasible(stay)  # the scenario does make ORCA's program infeasible
    assert np.allclose(stay, layer.command(observation, np.array([-8.0, 0.0])), atol=1e-6)
    assert layer.fallbacks == 0
    # on: solved again over a quarter of the horizon (2 s), where the program has room
    layer, observation = _layer_and_observation(0.25, SQUEEZE)
    velocity = layer.command(observation, preferred)
    assert layer.fallbacks == 1
    assert float(velocity @ preferred) > 0.5 * float(preferred @ preferred)  # it drives on
    # independently of ORCA: at constant velocity no body comes within the radii (robot
    # radius + margin, body radius + body margin) during those 2 s
    params, robot = layer.params, layer.robot
    for rel, body_velocity, radius in SQUEEZE:
        reach = robot.radius_cm + params.margin_cm + radius + params.body_margin_cm
        times = np.linspace(0.0, params.time_horizon_s * 0.25, 201)
        gaps = np.hypot(
            *(np.array(rel)[:, None] + np.outer(np.subtract(body_velocity, velocity), times))
        )
        assert gaps.min() >= reach - 1e-6


def test_orca_fallback_changes_nothing_while_the_program_is_feasible():
    pytest.importorskip("navground")
    bodies = [((0.0, 60.0), (0.0, -6.0), 8.0), ((70.0, 10.0), (-3.0, 0.0), 8.0)]
    for preferred in ([8.0, 0.0], [0.0, 8.0], [-5.6, 5.6]):
        answers = []
        for fraction in (1.0, 0.25):
            layer, observation = _layer_and_observation(fraction, bodies, velocity=(2.0, 1.0))
            answers.append(layer.command(observation, np.array(preferred)))
            assert layer.fallbacks == 0
        assert np.array_equal(answers[0], answers[1])


def _crossing_drive(keep_side: float, steps: int = 100):
    """A robot at rest that pursues a straight path along +x (its preferred velocity at
    full speed toward the point 12 cm ahead on the path, as the tracker gives it) while a
    body 18 cm ahead and 15 cm to its right crosses the path at 7.8 cm/s: the ORCA layer's
    answers integrated at the control period in open ground of the 600x600 map. Returns the
    closest centre distance, the robot's reach (its radius plus the body's), the number of
    steps on which ORCA backed away and the side (sign of the lateral speed) of every answer
    on such a step that moved sideways."""
    from dpf_gym.agents.orca_agent import ORCAParams

    layer, observation = _layer_and_observation(
        ORCAParams().fallback_horizon_fraction,
        [((18.0, -15.0), (0.0, 7.8), 8.0)],
        sidestep_keep_side=keep_side,
    )
    robot = layer.robot
    start = np.array(OPEN_GROUND)
    position, velocity = start.copy(), np.zeros(2)
    body, body_velocity = start + (18.0, -15.0), np.array([0.0, 7.8])
    closest, sides = np.inf, []
    for _ in range(steps):
        observation["position"][:] = position
        observation["velocity"][:] = velocity
        observation["obstacles_rel_pos"][0] = body - position
        ahead = np.array([position[0] + 12.0, start[1]]) - position
        preferred = 8.0 * ahead / np.hypot(*ahead)
        velocity = layer.command(observation, preferred)
        lateral = preferred[0] * velocity[1] - preferred[1] * velocity[0]
        if velocity @ preferred < 0 and abs(lateral) > 0.5:
            sides.append(np.sign(lateral))
        position = position + velocity * robot.control_dt_s
        body = body + body_velocity * robot.control_dt_s
        closest = min(closest, float(np.hypot(*(body - position))))
    return closest, robot.radius_cm + 8.0, layer.sidesteps, sides


def test_orca_sidestep_keep_side_does_not_swap_sides_while_backing_away():
    pytest.importorskip("navground")
    # off: each step chooses its side afresh, and the answers swap sides at least once
    closest, reach, backed, sides = _crossing_drive(0.0)
    assert backed > 0 and len(set(sides)) == 2
    assert closest >= reach - 1e-6
    # kept: every sideways answer while backing away is on one side, still without contact
    closest, reach, backed, sides = _crossing_drive(float("inf"))
    assert backed > 0 and sides and len(set(sides)) == 1
    assert closest >= reach - 1e-6


@pytest.mark.parametrize(
    "params", [{"sidestep_keep_side": -1.0}, {"sidestep_keep_side": float("nan")},
               {"sidestep_keep_side": "yes"}]
)  # fmt: skip
def test_orca_sidestep_keep_side_bad_values_name_the_field(params):
    from dpf_gym.agents.orca_agent import ORCAParams

    with pytest.raises(ValueError, match="sidestep_keep_side"):
        ORCAParams(**params)


@pytest.mark.parametrize("value", [0, -0.5, 1.5, "half"])
def test_orca_fallback_fraction_out_of_range_names_the_field(value):
    from dpf_gym.agents.orca_agent import ORCAParams

    with pytest.raises(ValueError, match="fallback_horizon_fraction"):
        ORCAParams(fallback_horizon_fraction=value)


def test_orca_wall_horizon_is_shortened_only_while_no_body_is_near():
    # static_time_horizon_clear_s: navground's wall horizon is the short one while every
    # perceived body's surface is at least clear_distance_cm from the robot, the usual one
    # as soon as one comes closer; off by default (the horizon never changes)
    pytest.importorskip("navground")
    preferred = np.array([5.0, 0.0])
    far = [((60.0, 0.0), (0.0, 0.0), 8.0)]  # surface 52 cm away
    near = [((30.0, 0.0), (0.0, 0.0), 8.0)]  # surface 22 cm away
    layer, _ = _layer_and_observation(1.0, [], static_time_horizon_clear_s=0.5)
    for bodies, horizon in ((far, 0.5), (near, 1.0), ([], 0.5), (near, 1.0), (far, 0.5)):
        _, observation = _layer_and_observation(1.0, bodies)
        layer.command(observation, preferred)
        assert layer._behavior.static_time_horizon == pytest.approx(horizon)
    wide, _ = _layer_and_observation(1.0, [], static_time_horizon_clear_s=0.5, clear_distance_cm=60)
    _, observation = _layer_and_observation(1.0, far)
    wide.command(observation, preferred)
    assert wide._behavior.static_time_horizon == pytest.approx(1.0)  # 52 cm < 60 cm
    default, observation = _layer_and_observation(1.0, [])
    default.command(observation, preferred)
    assert default._behavior.static_time_horizon == pytest.approx(1.0)


@pytest.mark.parametrize("field", ["static_time_horizon_clear_s", "clear_distance_cm"])
def test_orca_wall_horizon_fields_bad_values_name_the_field(field):
    from dpf_gym.agents.orca_agent import ORCAParams

    with pytest.raises(ValueError, match=field):
        ORCAParams(**{field: -1.0})
