"""The pymunk world on its own (no Gymnasium): motion models, contacts, clearance."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from dpf_gym.physics import MOTION_CODES, BodyArrays, World, WorldLayout


def _bodies(rows: list[dict]) -> BodyArrays:
    n = len(rows)
    p_max = max(max(len(r.get("waypoints", [])), 2) for r in rows)
    bodies = BodyArrays(
        position_cm=np.array([r["position"] for r in rows], dtype=float),
        half_extent_cm=np.array([r.get("half", (5.0, 5.0)) for r in rows], dtype=float),
        is_circle=np.array([r.get("circle", True) for r in rows]),
        motion=np.array([MOTION_CODES[r["motion"]] for r in rows]),
        speed_cm_s=np.array([r.get("speed", 10.0) for r in rows], dtype=float),
        heading_rad=np.array([r.get("heading", 0.0) for r in rows], dtype=float),
        heading_noise_rad=np.array([r.get("noise", 0.0) for r in rows], dtype=float),
        waypoints_cm=np.zeros((n, p_max, 2)),
        waypoint_arc_cm=np.zeros((n, p_max)),
        n_waypoints=np.zeros(n, dtype=np.int64),
        arc_cm=np.zeros(n),
    )
    for k, r in enumerate(rows):
        wp = np.array(r.get("waypoints", []), dtype=float)
        if len(wp):
            bodies.waypoints_cm[k, : len(wp)] = wp
            bodies.waypoint_arc_cm[k, : len(wp)] = np.concatenate(
                [[0.0], np.cumsum(np.hypot(*np.diff(wp, axis=0).T))]
            )
            bodies.n_waypoints[k] = len(wp)
    return bodies


def _world(bodies: BodyArrays | None = None, start=(50.0, 50.0), rects=None) -> World:
    layout = WorldLayout(
        width_cm=200.0,
        height_cm=100.0,
        static_rects_cm=np.array(rects if rects is not None else [[100.0, 0.0, 120.0, 60.0]]),
        robot_start_cm=np.array(start),
        robot_radius_cm=10.0,
        max_speed_cm_s=8.0,
        control_dt_s=0.1,
        physics_substeps=2,
        bodies=bodies if bodies is not None else BodyArrays.empty(),
    )
    return World(layout, np.random.default_rng(0))


def test_clearance_is_robot_surface_to_nearest_surface() -> None:
    world = _world(start=(70.0, 30.0))  # block face at x = 100, walls 30 cm away at y=0
    assert world.clearance_cm() == pytest.approx(30.0 - 10.0)
    world = _world(start=(85.0, 80.0))  # block corner (100, 60): sqrt(15^2 + 20^2) = 25
    assert world.clearance_cm() == pytest.approx(20.0 - 10.0)  # top wall (y=100) is nearer


def test_velocity_command_is_clipped_and_contact_stops_the_robot() -> None:
    world = _world(start=(70.0, 30.0))
    world.step(np.array([100.0, 0.0]))
    assert world.robot_velocity_cm_s[0] == pytest.approx(8.0)
    for _ in range(60):
        world.step(np.array([8.0, 0.0]))
    assert world.touching
    assert world.collision_events == 1
    assert world.robot_xy[0] < 100.0 - 10.0 + 2.0  # pressed against the face, not through it


def test_linear_body_reflects_off_blocks_and_walls() -> None:
    bodies = _bodies([{"motion": "linear", "position": (150.0, 20.0), "heading": math.pi}])
    world = _world(bodies)
    xs = []
    for _ in range(200):
        world.step(np.zeros(2))
        xs.append(world.bodies.position_cm[0, 0])
    xs = np.array(xs)
    assert xs.min() >= 120.0 + 5.0 - 1e-9  # never enters the block at x <= 120
    assert xs.max() <= 200.0 - 5.0 + 1e-9  # never leaves the map
    assert (np.diff(xs) > 0).any() and (np.diff(xs) < 0).any()  # it bounced


def test_patrol_body_goes_back_and_forth_along_its_waypoints() -> None:
    waypoints = [(140.0, 80.0), (180.0, 80.0), (180.0, 40.0)]
    bodies = _bodies([{"motion": "patrol", "position": waypoints[0], "waypoints": waypoints}])
    world = _world(bodies)
    seen = []
    for _ in range(300):  # 30 s at 10 cm/s: 300 cm, the 80 cm polyline about twice each way
        world.step(np.zeros(2))
        seen.append(world.bodies.position_cm[0].copy())
    seen = np.array(seen)
    on_first = np.isclose(seen[:, 1], 80.0) & (seen[:, 0] >= 140.0 - 1e-9)
    on_second = np.isclose(seen[:, 0], 180.0) & (seen[:, 1] >= 40.0 - 1e-9)
    assert np.all(on_first | on_second)
    assert np.isclose(seen[:, 1].min(), 40.0, atol=1.0)  # reaches the far end
    assert np.isclose(seen[:, 0].min(), 140.0, atol=1.0)  # and comes back


def test_random_walk_is_seeded_and_survives_pickling() -> None:
    rows = [{"motion": "random_walk", "position": (160.0, 60.0), "noise": 0.3}]
    first, second = _world(_bodies(rows)), _world(_bodies(rows))
    for _ in range(100):
        first.step(np.zeros(2))
        second.step(np.zeros(2))
    np.testing.assert_array_equal(first.bodies.position_cm, second.bodies.position_cm)
    clone = pickle.loads(pickle.dumps(first))
    for _ in range(400):  # crosses a noise-block boundary (256 periods)
        first.step(np.array([1.0, 0.5]))
        clone.step(np.array([1.0, 0.5]))
    np.testing.assert_array_equal(first.bodies.position_cm, clone.bodies.position_cm)
    assert first.robot_xy == clone.robot_xy


def _mixed_world(skip: bool) -> World:
    rows = [
        {"motion": "linear", "position": (40.0, 80.0), "heading": 0.3, "speed": 12.0},
        {"motion": "random_walk", "position": (160.0, 70.0), "noise": 0.4, "circle": False},
        {"motion": "patrol", "position": (60.0, 20.0), "waypoints": [(60.0, 20.0), (90.0, 75.0)]},
    ]
    world = _world(_bodies(rows), start=(30.0, 40.0))
    world.skip_contact_free = skip
    return world


def test_skipping_contact_free_periods_changes_no_bit() -> None:
    # The skip is an optimisation only: with it on, every position, velocity and collision
    # event equals stepping pymunk every period, bit for bit, through many contacts.
    rng = np.random.default_rng(3)
    commands = rng.uniform(-8.0, 8.0, (3000, 2))
    commands[::200] = (8.0, 0.0)  # bursts toward the block and the walls
    for start in range(0, 3000, 200):
        commands[start : start + 60] = commands[start]
    skipping, stepping = _mixed_world(True), _mixed_world(False)
    for command in commands:
        assert skipping.step(command) == stepping.step(command)
        assert skipping.robot_xy == stepping.robot_xy
        assert skipping.robot_velocity_cm_s == stepping.robot_velocity_cm_s
        np.testing.assert_array_equal(skipping.bodies.position_cm, stepping.bodies.position_cm)
    assert stepping.skipped_periods == 0
    assert 0 < skipping.skipped_periods < len(commands)  # both kinds of period happened
    assert skipping.collision_events == stepping.collision_events > 3
    # the space handed out is up to date after skipped periods
    for mine, reference in zip(skipping.space.bodies, stepping.space.bodies, strict=True):
        assert tuple(mine.position) == pytest.approx(tuple(reference.position), abs=1e-9)


def test_skipped_world_pickles_and_continues_identically() -> None:
    world = _mixed_world(True)
    for _ in range(50):
        world.step(np.array([0.5, 0.2]))
    assert world.skipped_periods > 0 and world._stale
    clone = pickle.loads(pickle.dumps(world))
    for _ in range(300):
        world.step(np.array([6.0, 1.0]))
        clone.step(np.array([6.0, 1.0]))
        assert world.robot_xy == clone.robot_xy
    assert world.collision_events == clone.collision_events > 0
