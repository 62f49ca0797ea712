"""Tunnelling experiment: how far a fast robot or moving body gets into a thin obstacle.

pymunk's collision is discrete: each substep moves a body by ``v * dt / physics_substeps``
and only then looks for overlaps. A robot driven straight into a block of thickness ``T``
penetrates further at every substep until the contact bias pushes it back; once its centre
passes the block's mid-line the contact pushes it out of the far side (it has tunnelled).
Moving bodies are kinematic: the period kernel checks where a move ends, not what it
crosses. This module drives both straight into a wall of chosen thickness (and into the map
edge) and reports, per configuration, the deepest overlap at the end of any substep and
whether the body came out beyond the wall.

Usage: ``python -m dpf_gym.bench.tunnelling [--json]`` (a table over speed x substeps x
thickness x radius). The bound in :func:`dpf_gym.config.check_physics_step` comes from it.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict, dataclass

import numpy as np

from dpf_gym.physics import MOTION_CODES, BodyArrays, World, WorldLayout

__all__ = ["Probe", "signed_overlap_cm", "drive_robot", "drive_body", "main"]

_WALL_X_CM = 200.0
_HEIGHT_CM = 100.0


@dataclass
class Probe:
    """One run: the deepest overlap at a substep end and whether the body got through."""

    speed_cm_s: float
    control_dt_s: float
    physics_substeps: int
    thickness_cm: float
    radius_cm: float
    step_cm: float  # displacement per substep
    max_overlap_cm: float  # deepest overlap of the body with any box at any substep end
    centre_inside: bool  # the centre ended a substep inside a box (or outside the map)
    through: bool  # it ended on the far side of the wall (or beyond the map edge)


def signed_overlap_cm(x: float, y: float, radius_cm: float, rects: np.ndarray) -> float:
    """How deep a disc reaches into the nearest box: ``radius - distance`` from its centre to
    the box, the distance counted negative inside (so a centre inside gives > radius).
    Negative when the disc is clear of every box."""
    worst = -math.inf
    for xmin, ymin, xmax, ymax in rects:
        dx = max(xmin - x, 0.0, x - xmax)
        dy = max(ymin - y, 0.0, y - ymax)
        if dx == 0.0 and dy == 0.0:
            distance = -min(x - xmin, xmax - x, y - ymin, ymax - y)
        else:
            distance = math.hypot(dx, dy)
        worst = max(worst, radius_cm - distance)
    return worst


def _centre_inside(x: float, y: float, rects: np.ndarray) -> bool:
    return bool(
        ((rects[:, 0] < x) & (x < rects[:, 2]) & (rects[:, 1] < y) & (y < rects[:, 3])).any()
    )


def record_substeps(world: World, robot_xy: list) -> None:
    """Make ``world`` append the robot's centre after every pymunk substep to ``robot_xy``
    (periods the world skips as contact-free are integrated without pymunk and appear only
    through :attr:`World.robot_xy`)."""
    space = world._space
    step = space.step

    def stepped(dt: float) -> None:
        step(dt)
        position = world._robot.position
        robot_xy.append((position.x, position.y))

    space.step = stepped


def drive_robot(
    speed_cm_s: float,
    control_dt_s: float,
    physics_substeps: int,
    thickness_cm: float,
    radius_cm: float,
    *,
    into_edge: bool = False,
    periods: int | None = None,
) -> Probe:
    """Drive the robot at full speed along +x into a wall ``thickness_cm`` thick spanning
    the map's height (or, ``into_edge``, into the map's right edge) and keep pushing."""
    width = _WALL_X_CM + thickness_cm + 200.0
    if into_edge:
        width = _WALL_X_CM
        rects = np.zeros((0, 4))
    else:
        rects = np.array([[_WALL_X_CM, 0.0, _WALL_X_CM + thickness_cm, _HEIGHT_CM]])
    start_x = _WALL_X_CM - radius_cm - 1.0 - 3.0 * speed_cm_s * control_dt_s
    start_x = max(start_x, radius_cm + 0.5)
    layout = WorldLayout(
        width_cm=width,
        height_cm=_HEIGHT_CM,
        static_rects_cm=rects,
        robot_start_cm=np.array([start_x, _HEIGHT_CM / 2]),
        robot_radius_cm=radius_cm,
        max_speed_cm_s=speed_cm_s,
        control_dt_s=control_dt_s,
        physics_substeps=physics_substeps,
    )
    world = World(layout, np.random.default_rng(0))
    boxes = world.blocking_rects_cm
    xy: list = []
    record_substeps(world, xy)
    if periods is None:
        periods = 10 + int(math.ceil((_WALL_X_CM - start_x) / (speed_cm_s * control_dt_s)))
    for _ in range(periods):
        world.step(np.array([speed_cm_s, 0.0]))
        xy.append(world.robot_xy)
    far = width if into_edge else _WALL_X_CM + thickness_cm
    overlaps = [signed_overlap_cm(x, y, radius_cm, boxes) for x, y in xy]
    return Probe(
        speed_cm_s,
        control_dt_s,
        physics_substeps,
        math.inf if into_edge else thickness_cm,
        radius_cm,
        speed_cm_s * control_dt_s / physics_substeps,
        max(overlaps),
        any(_centre_inside(x, y, boxes) for x, y in xy),
        any(x > far for x, _ in xy),
    )


def drive_body(
    speed_cm_s: float,
    control_dt_s: float,
    physics_substeps: int,
    thickness_cm: float,
    radius_cm: float,
    *,
    circle: bool = True,
    periods: int = 40,
) -> Probe:
    """A linear moving body (disc or square) headed along +x into a wall ``thickness_cm``
    thick; its pymunk positions (the kinematic body's per-substep ``p += v * h``) are
    checked after every substep."""
    rects = np.array([[_WALL_X_CM, 0.0, _WALL_X_CM + thickness_cm, _HEIGHT_CM]])
    start_x = _WALL_X_CM - radius_cm - 0.5 - speed_cm_s * control_dt_s * 2.5
    bodies = BodyArrays(
        position_cm=np.array([[start_x, _HEIGHT_CM / 2]]),
        half_extent_cm=np.array([[radius_cm, radius_cm]]),
        is_circle=np.array([circle]),
        motion=np.array([MOTION_CODES["linear"]]),
        speed_cm_s=np.array([speed_cm_s]),
        heading_rad=np.array([0.0]),
        heading_noise_rad=np.array([0.0]),
        waypoints_cm=np.zeros((1, 2, 2)),
        waypoint_arc_cm=np.zeros((1, 2)),
        n_waypoints=np.zeros(1, dtype=np.int64),
        arc_cm=np.zeros(1),
    )
    width = _WALL_X_CM + thickness_cm + 400.0
    layout = WorldLayout(
        width_cm=width,
        height_cm=_HEIGHT_CM,
        static_rects_cm=rects,
        robot_start_cm=np.array([20.0, 20.0]),
        robot_radius_cm=5.0,
        max_speed_cm_s=1.0,
        control_dt_s=control_dt_s,
        physics_substeps=physics_substeps,
        bodies=bodies,
    )
    # no skipping: the pymunk space runs every period, so its kinematic body is the truth
    world = World(layout, np.random.default_rng(0), skip_contact_free=False)
    boxes = world.blocking_rects_cm
    xy: list = []
    space = world._space
    step = space.step
    body = world._moving_bodies[0]

    def stepped(dt: float) -> None:
        step(dt)
        xy.append((body.position.x, body.position.y))

    space.step = stepped
    for _ in range(periods):
        world.step(np.zeros(2))
    if circle:
        overlaps = [signed_overlap_cm(x, y, radius_cm, boxes) for x, y in xy]
    else:  # a square: how deep its leading face reaches into the wall along x
        overlaps = [_square_overlap(x, y, radius_cm, boxes) for x, y in xy]
    return Probe(
        speed_cm_s,
        control_dt_s,
        physics_substeps,
        thickness_cm,
        radius_cm,
        speed_cm_s * control_dt_s / physics_substeps,
        max(overlaps),
        any(_centre_inside(x, y, boxes) for x, y in xy),
        any(x - radius_cm > _WALL_X_CM + thickness_cm for x, _ in xy),
    )


def _square_overlap(x: float, y: float, half_cm: float, rects: np.ndarray) -> float:
    worst = -math.inf
    for xmin, ymin, xmax, ymax in rects:
        ox = min(x + half_cm, xmax) - max(x - half_cm, xmin)
        oy = min(y + half_cm, ymax) - max(y - half_cm, ymin)
        worst = max(worst, min(ox, oy))
    return worst


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="one JSON object per run")
    args = parser.parse_args(argv)
    rows: list[tuple[str, Probe]] = []
    dt = 0.1
    for radius in (2.0, 10.0):
        for thickness in (1.0, 5.0, 10.0):
            for substeps in (1, 2, 10):
                for speed in (8.0, 20.0, 50.0, 100.0, 200.0, 400.0, 1000.0):
                    rows.append(("robot", drive_robot(speed, dt, substeps, thickness, radius)))
        for substeps in (1, 2):
            for speed in (8.0, 100.0, 1000.0, 5000.0):
                rows.append(("edge", drive_robot(speed, dt, substeps, 0.0, radius, into_edge=True)))
    for radius in (2.0, 8.0):
        for thickness in (1.0, 10.0):
            for substeps in (1, 2):
                for speed in (12.0, 100.0, 200.0, 400.0):
                    for circle in (True, False):
                        probe = drive_body(speed, dt, substeps, thickness, radius, circle=circle)
                        rows.append(("disc" if circle else "square", probe))
    if args.json:
        for kind, probe in rows:
            print(json.dumps({"kind": kind, **asdict(probe)}))
        return 0
    print(
        f"{'kind':6} {'v cm/s':>7} {'n':>3} {'T cm':>5} {'r cm':>5} {'step cm':>8} "
        f"{'step/(T/2+r)':>12} {'overlap cm':>10} {'overlap/r':>9} centre-in through"
    )
    for kind, p in rows:
        reach = p.thickness_cm / 2 + p.radius_cm
        print(
            f"{kind:6} {p.speed_cm_s:7g} {p.physics_substeps:3d} {p.thickness_cm:5g} "
            f"{p.radius_cm:5g} {p.step_cm:8.3g} {p.step_cm / reach:12.3f} "
            f"{p.max_overlap_cm:10.3f} {p.max_overlap_cm / p.radius_cm:9.3f} "
            f"{'YES' if p.centre_inside else '-':9} {'YES' if p.through else '-'}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
