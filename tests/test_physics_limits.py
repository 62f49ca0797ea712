"""Issue 15 item 1: no accepted configuration lets a body into a wall, a block or off the map.

The bound (``dpf_gym.config.check_physics_step``) comes from ``python -m
dpf_gym.bench.tunnelling``: the robot sinks ``CONTACT_SLOP_CM + v h / (1 - CONTACT_BIAS ** h)``
into what it is driven against, which must stay within half its radius; moving bodies are
checked all along each move, whatever their speed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from dpf_gym.bench.tunnelling import (
    _square_overlap,
    drive_robot,
    record_substeps,
    signed_overlap_cm,
)
from dpf_gym.config import (
    MAX_OVERLAP_FRACTION,
    EnvConfig,
    EpisodeConfig,
    MovingBodyConfig,
    RobotConfig,
    StaticBlock,
    WorldConfig,
    max_safe_speed_cm_s,
    robot_contact_overlap_cm,
)
from dpf_gym.envs.dynamic_grid_env import DynamicGridEnv
from dpf_gym.physics import body_is_free, body_path_is_free


@pytest.mark.parametrize(
    ("speed", "dt", "substeps", "radius"),
    [(8.0, 0.1, 2, 10.0), (20.0, 0.1, 10, 10.0), (8.0, 0.1, 1, 2.0), (2.0, 2.0, 1, 10.0)],
)
def test_overlap_formula_matches_the_measurement(speed, dt, substeps, radius) -> None:
    probe = drive_robot(speed, dt, substeps, 10.0, radius)
    assert probe.max_overlap_cm == pytest.approx(
        robot_contact_overlap_cm(speed, dt, substeps), abs=0.02
    )


def test_past_the_bound_the_robot_gets_through() -> None:
    """What the bound prevents: at 4x the highest accepted speed the robot's centre enters a
    thin block and comes out beyond it, and beyond the map edge."""
    speed = 4 * max_safe_speed_cm_s(2.0, 0.1, 2)
    assert drive_robot(speed, 0.1, 2, 1.0, 2.0).through
    assert drive_robot(25 * speed, 0.1, 2, 0.0, 2.0, into_edge=True).through


@pytest.mark.parametrize(
    "overrides",
    [
        {"max_speed_cm_s": 40.0},
        {"control_dt_s": 2.0, "physics_substeps": 1},
        {"robot_radius_cm": 2.0},
        {"max_speed_cm_s": 1000.0, "physics_substeps": 100},
    ],
)
def test_a_config_past_the_bound_raises_a_clear_error(overrides) -> None:
    with pytest.raises(ValueError) as info:
        EnvConfig().with_overrides(overrides)
    message = str(info.value)
    for option in ("max_speed_cm_s", "robot_radius_cm", "physics_substeps", "control_dt_s"):
        assert option in message
    with pytest.raises(ValueError, match="max_speed_cm_s"):
        DynamicGridEnv("dynamic_300x150", **overrides)


def test_a_robot_too_small_for_any_speed_is_refused() -> None:
    with pytest.raises(ValueError, match="robot_radius_cm=0.1 is too small"):
        EnvConfig(robot=RobotConfig(robot_radius_cm=0.1, max_speed_cm_s=0.01))


def test_highest_accepted_speed_is_accepted() -> None:
    for radius, dt, substeps in ((10.0, 0.1, 2), (1.0, 0.5, 3), (30.0, 2.0, 1)):
        speed = max_safe_speed_cm_s(radius, dt, substeps) * (1 - 1e-9)
        EnvConfig(
            robot=RobotConfig(robot_radius_cm=radius, max_speed_cm_s=speed),
            episode=EpisodeConfig(control_dt_s=dt, physics_substeps=substeps),
        )
        with pytest.raises(ValueError):
            EnvConfig(
                robot=RobotConfig(robot_radius_cm=radius, max_speed_cm_s=speed * 1.001),
                episode=EpisodeConfig(control_dt_s=dt, physics_substeps=substeps),
            )


def test_swept_check_catches_what_the_end_check_misses() -> None:
    thin = np.array([[50.0, 0.0, 50.2, 100.0]])
    # a disc stepping over a thin block: both ends free, the move is not
    assert body_path_is_free(40.0, 50.0, 40.0, 50.0, 2.0, 2.0, True, thin)
    assert body_path_is_free(60.0, 50.0, 60.0, 50.0, 2.0, 2.0, True, thin)
    assert not body_path_is_free(40.0, 50.0, 60.0, 50.0, 2.0, 2.0, True, thin)
    assert not body_path_is_free(40.0, 50.0, 60.0, 50.0, 2.0, 2.0, False, thin)
    # a box cutting a corner diagonally: both ends free, the middle overlaps
    box = np.array([[10.0, 10.0, 20.0, 20.0]])
    assert body_is_free(7.0, 20.5, 2.0, 2.0, False, box)
    assert body_is_free(9.5, 23.0, 2.0, 2.0, False, box)
    assert not body_path_is_free(7.0, 20.5, 9.5, 23.0, 2.0, 2.0, False, box)
    assert body_path_is_free(5.0, 25.0, 8.0, 28.0, 2.0, 2.0, False, box)
    # a disc passing a corner at 2.1 cm clears a 2 cm disc, at 1.9 cm does not
    offset = 2.1 / math.sqrt(2)
    assert body_path_is_free(
        20 + offset - 5, 20 + offset + 5, 20 + offset + 5, 20 + offset - 5, 2.0, 2.0, True, box
    )
    offset = 1.9 / math.sqrt(2)
    assert not body_path_is_free(
        20 + offset - 5, 20 + offset + 5, 20 + offset + 5, 20 + offset - 5, 2.0, 2.0, True, box
    )


def test_a_patrol_path_across_a_thin_block_is_refused() -> None:
    """The path check was sampled every 1 cm: a 0.3 cm block between two samples hid."""
    world = WorldConfig(
        width_cm=300.0,
        height_cm=150.0,
        blocks=(StaticBlock(rects_cm=((100.4, 100.0, 100.7, 150.0),)),),
        moving_bodies=(
            MovingBodyConfig(
                motion="patrol", radius_cm=0.1, waypoints_cm=((90.0, 120.0), (110.0, 120.0))
            ),
        ),
    )
    with pytest.raises(ValueError, match="moving body 0 .* overlaps a static block"):
        DynamicGridEnv(config=EnvConfig(world=world))


# -- the property: random accepted configurations at their extremes --------------------


def _scene(radius, dt, substeps, speed, thickness, body_half, body_circle, body_speed, heading):
    """A map with a thin block from the bottom edge (the robot is driven into it, into the
    edge, and into the corner they make) and a thin block from the top edge that a fast
    moving body bounces against; start and goal are joined through the gap between."""
    period_step = speed * dt
    y0 = radius + 1.0 + 2.0 * period_step
    wall_x = max(2 * radius + 10.0 + 3.0 * period_step, 2 * body_half + 6.0)
    low_top = y0 + radius + 2.0
    gap = 2 * radius + 12.0
    high_bottom = low_top + gap
    height = high_bottom + 2 * body_half + 10.0
    goal_x = wall_x + thickness + 2 * radius + 5.0
    width = goal_x + 2 * radius + 10.0
    body = MovingBodyConfig(
        motion="linear",
        shape="circle" if body_circle else "box",
        radius_cm=body_half,
        size_cm=(2 * body_half, 2 * body_half),
        position_cm=(body_half + 0.5, (high_bottom + height) / 2),
        speed_cm_s_range=(body_speed, body_speed),
        heading_deg_range=(heading, heading),
    )
    world = WorldConfig(
        width_cm=width,
        height_cm=height,
        blocks=(
            StaticBlock(rects_cm=((wall_x, 0.0, wall_x + thickness, low_top),)),
            StaticBlock(rects_cm=((wall_x, high_bottom, wall_x + thickness, height),)),
        ),
        start_cm=(wall_x - radius - 1.0 - 2.0 * period_step, y0),
        goal_cm=(goal_x, y0),
        start_goal_jitter_cm=0.0,
        moving_bodies=(body,),
    )
    return EnvConfig(
        world=world,
        robot=RobotConfig(robot_radius_cm=radius, max_speed_cm_s=speed),
        episode=EpisodeConfig(
            control_dt_s=dt,
            physics_substeps=substeps,
            resolution_cm=min(1.0, radius / 2),
            on_collision="continue",
            stuck_window_s=0.0,
        ),
    )


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    radius=st.one_of(st.just(1.0), st.floats(1.0, 20.0)),
    dt=st.one_of(st.just(2.0), st.just(0.02), st.floats(0.02, 2.0)),
    substeps=st.integers(1, 3),
    fraction=st.one_of(st.just(0.999), st.floats(0.3, 0.999)),
    thickness=st.one_of(st.just(0.05), st.floats(0.05, 10.0)),
    body_half=st.floats(0.3, 8.0),
    body_circle=st.booleans(),
    body_speed=st.one_of(st.just(3000.0), st.floats(0.0, 3000.0)),
    heading=st.floats(-180.0, 180.0),
)
def test_no_accepted_config_lets_a_body_into_a_block(
    radius, dt, substeps, fraction, thickness, body_half, body_circle, body_speed, heading
) -> None:
    speed = max_safe_speed_cm_s(radius, dt, substeps) * fraction
    config = _scene(
        radius, dt, substeps, speed, thickness, body_half, body_circle, body_speed, heading
    )  # accepted: built without an error
    env = DynamicGridEnv(config=config)
    env.reset(seed=0)
    world = env._world
    boxes = world.blocking_rects_cm
    width, height = config.world.width_cm, config.world.height_cm
    robot_xy: list = []
    record_substeps(world, robot_xy)
    # the bound is on what the robot's own drive sinks it in: a moving body (kinematic,
    # infinite mass) that squeezes the robot against a block or the edge can push it in
    # (documented at check_physics_step; by default the episode ends at that contact), so
    # the robot's positions count only until it first touches the moving body
    n_static = len(boxes)
    squeezed_from: list[int] = []
    recorded_step = world._space.step

    def step_and_watch(step_dt: float) -> None:
        recorded_step(step_dt)
        if not squeezed_from and any(key >= n_static for key in world._touching):
            squeezed_from.append(len(robot_xy) - 1)

    world._space.step = step_and_watch
    push = max(20, math.ceil(1.0 / dt))  # long enough for the overlap to settle
    approach = 4
    for action in ((1.0, 0.0), (0.0, -1.0), (1.0, -1.0)):
        for _ in range(approach + push):
            before = world.bodies.position_cm.copy()
            _, _, terminated, truncated, _ = env.step(np.array(action, dtype=np.float32))
            assert not (terminated or truncated), "the robot got through the block"
            robot_xy.append(world.robot_xy)
            after = world.bodies.position_cm
            # kinematic bodies move in a straight line within a period: every substep end
            for j in range(1, substeps + 1):
                x, y = before[0] + (after[0] - before[0]) * j / substeps
                if body_circle:
                    overlap = signed_overlap_cm(x, y, body_half, boxes)
                else:
                    overlap = _square_overlap(x, y, body_half, boxes)
                assert overlap <= 1e-7, (x, y, overlap)
    limit = MAX_OVERLAP_FRACTION * radius + 1e-6
    driven = robot_xy[: squeezed_from[0]] if squeezed_from else robot_xy
    for x, y in driven:
        assert 0.0 < x < width and 0.0 < y < height
        assert signed_overlap_cm(x, y, radius, boxes) <= limit, (x, y)
    # the robot did push into the block, the edge or the corner (the test is not vacuous),
    # unless the body reached it first (rare: then the example says nothing of the bound)
    pushed = bool(driven) and max(signed_overlap_cm(x, y, radius, boxes) for x, y in driven) > 0.0
    assume(pushed or bool(squeezed_from))
    if not squeezed_from:
        assert pushed
    env.close()
