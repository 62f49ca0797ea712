"""Execution (step 3 of Dynamic D-PF): the potential-field local controller on the route.

The shared tracker's look-ahead point on the path attracts (``k_attr_per_cm``), nearby
blocks (inside ``local.static_d0_cm``) and perceived bodies (inside ``d0_cm``, at their
predicted closest approach) repel, and the robot moves along the normalised total force.
Because the attraction point slides along a global path, the local field cannot settle in
a local minimum (the plain potential field's failure). A velocity safety filter then checks
the command against the perceived bodies (:mod:`dpf_gym.agents.safety`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numba import njit

from dpf_gym.agents.dpf.params import DPFParams
from dpf_gym.agents.safety import VelocitySafetyFilter
from dpf_gym.agents.tracking import PathTracker, StaticMap
from dpf_gym.planning.fields import moving_repulsion, static_repulsion

__all__ = ["potential_field_command", "pursuit_command"]


@njit(cache=True, nogil=True)
def _local_force(
    px: float,
    py: float,
    carrot_x: float,
    carrot_y: float,
    k_attr: float,
    clearance: np.ndarray,
    away: np.ndarray,
    origin_x: float,
    origin_y: float,
    res: float,
    robot_radius: float,
    k_rep: float,
    static_d0: float,
    moving_d0: float,
    rho_min: float,
    rel_pos: np.ndarray,
    vel: np.ndarray,
    radius: np.ndarray,
    mask: np.ndarray,
    predict_s: float,
    robot_vx: float,
    robot_vy: float,
):
    """Attraction to the look-ahead point plus Khatib repulsion (static and moving)."""
    fx = k_attr * (carrot_x - px)
    fy = k_attr * (carrot_y - py)
    sx, sy = static_repulsion(
        px, py, clearance, away, origin_x, origin_y, res, robot_radius, k_rep, static_d0, 0.5
    )
    mx, my = moving_repulsion(
        px,
        py,
        rel_pos,
        vel,
        radius,
        mask,
        robot_radius,
        k_rep,
        moving_d0,
        rho_min,
        predict_s,
        robot_vx,
        robot_vy,
    )
    return fx + sx + mx, fy + sy + my


def potential_field_command(
    observation: dict[str, np.ndarray],
    tracker: PathTracker,
    static_map: StaticMap,
    params: DPFParams,
    max_speed_cm_s: float,
    last_command: tuple[float, float] | None,
    safety: VelocitySafetyFilter | None,
) -> tuple[float, float] | None:
    """The potential field's velocity (cm/s) toward the tracker's carrot, smoothed while no
    body is perceived (``local.command_smoothing``) and filtered while one is; None where the
    forces cancel (the robot then stands)."""
    position = observation["position"]
    px, py = float(position[0]), float(position[1])
    cx, cy = tracker.carrot_cm
    field = static_map.field
    velocity = observation["velocity"]
    mask = observation["obstacles_mask"]
    fx, fy = _local_force(
        px,
        py,
        cx,
        cy,
        params.local.k_attr_per_cm,
        field.clearance_cm,
        field.away,
        field.origin_cm[0],
        field.origin_cm[1],
        field.resolution_cm,
        static_map.robot_radius_cm,
        params.k_rep_cm2,
        params.local.static_d0_cm,
        params.d0_cm,
        params.moving_rho_min_cm,
        observation["obstacles_rel_pos"],
        observation["obstacles_vel"],
        observation["obstacles_radius"],
        mask,
        params.predict_s,
        float(velocity[0]),
        float(velocity[1]),
    )
    norm = math.hypot(fx, fy)
    if norm < 1e-12:
        return None
    speed = tracker.speed() * max_speed_cm_s
    want_x, want_y = fx / norm * speed, fy / norm * speed
    smoothing = params.local.command_smoothing
    if smoothing > 0.0 and last_command is not None and not mask.any():
        last_x, last_y = last_command
        want_x = (1.0 - smoothing) * want_x + smoothing * last_x
        want_y = (1.0 - smoothing) * want_y + smoothing * last_y
        blended = math.hypot(want_x, want_y)
        if blended > 1e-12:  # keep the tracker's speed, take the filtered direction
            want_x, want_y = want_x / blended * speed, want_y / blended * speed
    if safety is not None and mask.any():
        want_x, want_y = safety.filter(observation, want_x, want_y)
    return want_x, want_y


def pursuit_command(
    tracker: PathTracker, px: float, py: float, max_speed_cm_s: float, wait: Callable[[], bool]
) -> tuple[float, float] | None:
    """The shared pure-pursuit tracker's velocity (cm/s) toward its carrot, at zero speed
    when ``wait()`` says so (a yield before a crossing, asked only off the carrot); None at
    the carrot."""
    cx, cy = tracker.carrot_cm
    dx, dy = cx - px, cy - py
    norm = math.hypot(dx, dy)
    if norm < 1e-9:
        return None
    speed = tracker.speed() * max_speed_cm_s
    if wait():
        speed *= 0.0
    return dx / norm * speed, dy / norm * speed
