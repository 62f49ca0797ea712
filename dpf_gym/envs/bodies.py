"""The moving bodies of an episode, drawn at reset: each body's speed, heading and phase
from its ranges, crossing bodies timed to meet the shortest path, generated crossings for
random worlds, and the rule that no body starts on the robot or on the goal.

Every draw comes from the generator passed in (the env's ``np_random``), in a fixed order,
so a seed fixes the bodies.
"""

from __future__ import annotations

import math

import numpy as np

from dpf_gym.config import MovingBodyConfig, RandomWorldConfig
from dpf_gym.maps.random_world import crossing_segment
from dpf_gym.physics import MOTION_CODES, BodyArrays, path_position

__all__ = ["auto_crossing", "keep_bodies_off", "sample_bodies"]


def sample_bodies(
    configs: tuple[MovingBodyConfig, ...],
    shortest_cm: np.ndarray,
    rng: np.random.Generator,
    control_dt_s: float,
    crossing_phase: str,
    max_speed_cm_s: float,
) -> BodyArrays:
    """Draw every body's episode values (speed, heading, phase) from its ranges."""
    n = len(configs)
    if n == 0:
        return BodyArrays.empty()
    p_max = max(max(len(c.waypoints_cm), 2) for c in configs)
    bodies = BodyArrays(
        position_cm=np.zeros((n, 2)),
        half_extent_cm=np.array([c.half_extent_cm for c in configs], dtype=np.float64),
        is_circle=np.array([c.shape == "circle" for c in configs]),
        motion=np.array([MOTION_CODES[c.motion] for c in configs], dtype=np.int64),
        speed_cm_s=np.zeros(n),
        heading_rad=np.zeros(n),
        heading_noise_rad=np.zeros(n),
        waypoints_cm=np.zeros((n, p_max, 2)),
        waypoint_arc_cm=np.zeros((n, p_max)),
        n_waypoints=np.zeros(n, dtype=np.int64),
        arc_cm=np.zeros(n),
    )
    dt = control_dt_s
    path_arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(shortest_cm, axis=0).T))])
    for k, c in enumerate(configs):
        speed = float(rng.uniform(*c.speed_cm_s_range))
        bodies.speed_cm_s[k] = speed
        bodies.heading_rad[k] = math.radians(float(rng.uniform(*c.heading_deg_range)))
        bodies.heading_noise_rad[k] = math.radians(c.heading_noise_deg_per_sqrt_s) * math.sqrt(dt)
        if c.motion in ("linear", "random_walk"):
            bodies.position_cm[k] = c.position_cm
            continue
        wp = np.array(c.waypoints_cm, dtype=np.float64)
        seg = np.hypot(*np.diff(wp, axis=0).T)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        bodies.waypoints_cm[k, : len(wp)] = wp
        bodies.waypoint_arc_cm[k, : len(wp)] = cum
        bodies.n_waypoints[k] = len(wp)
        total = cum[-1]
        if c.motion == "patrol" or crossing_phase == "random":
            arc0 = float(rng.uniform(0.0, 2.0 * total))
        else:
            arc0 = _crossing_phase(wp, total, speed, shortest_cm, path_arc, c, rng, max_speed_cm_s)
        bodies.arc_cm[k] = arc0
        bodies.position_cm[k] = path_position(wp, arc0)
    return bodies


def keep_bodies_off(
    bodies: BodyArrays,
    configs: tuple[MovingBodyConfig, ...],
    start: np.ndarray,
    goal: np.ndarray,
    robot_radius_cm: float,
) -> None:
    """No body may start on the robot (at ``start``) or on the goal.

    A body on a path (patrol, crossing) moves on along it, deterministically (no draw),
    to the first point clear of both; a free body there, or a path with no such point,
    is an error naming the options to change. Worlds where no body starts on them (every
    preset's reset) are left exactly as drawn.
    """
    radii = bodies.bounding_radius_cm
    points = np.array([start, goal], dtype=np.float64)

    def clear(xy: np.ndarray, k: int) -> bool:
        return bool((np.hypot(*(points - xy).T) > robot_radius_cm + radii[k]).all())

    for k, config in enumerate(configs):
        if clear(bodies.position_cm[k], k):
            continue
        if config.motion in ("patrol", "crossing"):
            n = int(bodies.n_waypoints[k])
            waypoints = bodies.waypoints_cm[k, :n]
            total = float(bodies.waypoint_arc_cm[k, n - 1])
            for shift in np.arange(1.0, 2.0 * total, 1.0):
                arc = float((bodies.arc_cm[k] + shift) % (2.0 * total))
                xy = path_position(waypoints, arc)
                if clear(np.asarray(xy), k):
                    bodies.arc_cm[k] = arc
                    bodies.position_cm[k] = xy
                    break
            else:
                raise ValueError(
                    f"moving body {k} ({config.motion}) covers the robot's start or the goal "
                    "all along its waypoints_cm; move its waypoints, shrink it, or move "
                    "start_cm/goal_cm (Random-v0: lower n_moving or raise width_cm/height_cm)"
                )
            continue
        raise ValueError(
            f"moving body {k} ({config.motion}, radius {radii[k]:g} cm) starts on the robot "
            f"at {_xy(start)} or the goal at {_xy(goal)}; move "
            "its position_cm or start_cm/goal_cm (Random-v0: lower n_moving or "
            "moving_radius_cm_range, or raise width_cm/height_cm)"
        )


def auto_crossing(
    shortest_cm: np.ndarray,
    blocking: np.ndarray,
    options: RandomWorldConfig,
    rng: np.random.Generator,
    robot_radius_cm: float,
) -> MovingBodyConfig:
    """A crossing body across the shortest path of a generated world.

    Tries the middle of the path, then points nearer its ends; where no free segment
    fits, a linear body starting on the path takes its place.
    """
    radius = min(float(rng.uniform(*options.moving_radius_cm_range)), robot_radius_cm)
    for fraction in (0.5, 0.4, 0.6, 0.3, 0.7):
        segment = crossing_segment(shortest_cm, blocking, radius, fraction=fraction)
        if segment is not None:
            return MovingBodyConfig(
                motion="crossing",
                radius_cm=radius,
                waypoints_cm=segment,
                speed_cm_s_range=options.moving_speed_cm_s_range,
            )
    middle = shortest_cm[len(shortest_cm) // 2]
    ends = shortest_cm[[0, -1]]
    reach = robot_radius_cm + radius
    if (np.hypot(*(ends - middle).T) <= reach).any():
        # a short path: the point of it farthest from both ends, so it starts on neither
        gap = np.min(np.hypot(*(shortest_cm[:, None, :] - ends[None]).transpose(2, 0, 1)), 1)
        middle = shortest_cm[int(np.argmax(gap))]
    return MovingBodyConfig(
        motion="linear",
        radius_cm=radius,
        position_cm=(float(middle[0]), float(middle[1])),
        speed_cm_s_range=options.moving_speed_cm_s_range,
    )


def _crossing_phase(wp, total, speed, shortest_cm, path_arc, c, rng, max_speed_cm_s) -> float:
    """Arc phase that puts the body where its segment meets the shortest path when a
    robot at full speed gets there (plus a uniform jitter of +-crossing_jitter_s)."""
    a, b = wp[0], wp[1]
    ab = b - a
    t = np.clip(((shortest_cm - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    nearest = a + t[:, None] * ab
    gap = np.hypot(*(shortest_cm - nearest).T)
    i = int(np.argmin(gap))
    s_meet = float(t[i] * total)
    arrival_s = path_arc[i] / max_speed_cm_s + float(rng.uniform(-1.0, 1.0)) * c.crossing_jitter_s
    return float((s_meet - speed * max(arrival_s, 0.0)) % (2.0 * total))


def _xy(point: np.ndarray) -> str:
    return f"({float(point[0]):.1f}, {float(point[1]):.1f}) cm"
