"""Perceived moving bodies against paths and grids (arrays in, arrays out; numba kernels).

* :func:`first_conflict` finds where a path ahead of the robot meets a perceived body, in
  space and time: the robot is assumed to reach a point ``a`` cm ahead after
  ``a / speed`` seconds, each body is placed where constant velocity takes it by then (the
  prediction capped at ``predict_s``; the tracker's velocity estimate, never a future
  trajectory), and a conflict is a predicted centre distance below the sum of the radii
  plus a margin.
* :func:`wait_to_clear` is the shortest wait before setting off along the path ahead after
  which no perceived body, at constant velocity, is in conflict with it (the same test):
  the predicted delay that ``dpf_plus`` weighs against a detour when a body blocks its route.
* :func:`stamp_discs` writes bodies into a copy of a free grid as temporary obstacles
  (discs, optionally swept along a short constant-velocity prediction), for replanning.
* :func:`carve_disc` frees the cells around a point that the base grid allows, so a search
  can start from a robot that stands inside a margin.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "constant_velocity_cpa",
    "first_conflict",
    "conflict_ahead",
    "perceived_conflict_ahead",
    "wait_to_clear",
    "perceived_wait",
    "stamp_discs",
    "carve_disc",
]


@njit(cache=True, nogil=True)
def first_conflict(
    samples_cm: np.ndarray,
    arc_ahead_cm: np.ndarray,
    robot_x: float,
    robot_y: float,
    rel_pos: np.ndarray,
    vel: np.ndarray,
    radius: np.ndarray,
    mask: np.ndarray,
    robot_radius_cm: float,
    margin_cm: float,
    speed_cm_s: float,
    predict_s: float,
):
    """First path sample in conflict with a perceived body.

    Args:
        samples_cm: ``(N, 2)`` points along the path ahead, in order.
        arc_ahead_cm: ``(N,)`` their arc length ahead of the robot.
        robot_x, robot_y: robot position (the observation's positions are relative to it).
        rel_pos, vel, radius, mask: the observation's ``obstacles_*`` arrays.
        robot_radius_cm: robot radius.
        margin_cm: extra clearance that still counts as a conflict.
        speed_cm_s: the robot's assumed speed along the path.
        predict_s: cap of the constant-velocity prediction.

    Returns:
        ``(index, body)``: the first conflicting sample and body, ``(-1, -1)`` if none.
    """
    return _conflict_in(
        samples_cm, arc_ahead_cm, 0.0, 0, samples_cm.shape[0], robot_x, robot_y, rel_pos, vel,
        radius, mask, robot_radius_cm + margin_cm, speed_cm_s, predict_s,
    )  # fmt: skip


@njit(cache=True, nogil=True)
def conflict_ahead(
    samples_cm: np.ndarray,
    arcs_cm: np.ndarray,
    progress_cm: float,
    horizon_cm: float,
    robot_x: float,
    robot_y: float,
    rel_pos: np.ndarray,
    vel: np.ndarray,
    radius: np.ndarray,
    mask: np.ndarray,
    robot_radius_cm: float,
    margin_cm: float,
    speed_cm_s: float,
    predict_s: float,
):
    """:func:`first_conflict` on the samples of a whole path that lie within
    ``horizon_cm`` ahead of arc ``progress_cm``, found in the same call.

    ``samples_cm`` and ``arcs_cm`` are a whole path's samples and their arc positions
    (sorted); the samples checked are those with ``progress <= arc <= progress +
    horizon``, each ``arc - progress`` ahead of the robot: exactly the slice that
    ``bisect`` and ``first_conflict`` see, in one compiled call instead of a slice, a
    subtraction and a call (this runs on every step of ``dpf_plus``).

    Returns:
        ``(index, body, lo, hi)``: the first conflicting sample (an index into the whole
        arrays) and body, ``(-1, -1)`` if none; ``lo:hi`` the samples checked.
    """
    return _conflict_ahead(
        samples_cm, arcs_cm, progress_cm, horizon_cm, robot_x, robot_y, rel_pos, vel, radius,
        mask, robot_radius_cm, margin_cm, speed_cm_s, predict_s,
    )  # fmt: skip


@njit(cache=True, nogil=True)
def _conflict_ahead(
    samples_cm, arcs_cm, progress_cm, horizon_cm, robot_x, robot_y, rel_pos, vel, radius, mask,
    robot_radius_cm, margin_cm, speed_cm_s, predict_s,
):  # fmt: skip
    """:func:`conflict_ahead` (the compiled body both entry points share)."""
    lo = np.searchsorted(arcs_cm, progress_cm, side="left")
    hi = np.searchsorted(arcs_cm, progress_cm + horizon_cm, side="right")
    i, k = _conflict_in(
        samples_cm, arcs_cm, progress_cm, lo, hi, robot_x, robot_y, rel_pos, vel, radius, mask,
        robot_radius_cm + margin_cm, speed_cm_s, predict_s,
    )  # fmt: skip
    return i, k, lo, hi


@njit(cache=True, nogil=True)
def _conflict_in(
    samples, arcs, origin, lo, hi, robot_x, robot_y, rel_pos, vel, radius, mask, clearance_cm,
    speed_cm_s, predict_s,
):  # fmt: skip
    """The first sample of ``lo:hi`` (``arcs[i] - origin`` ahead of the robot) and the body
    in conflict with it, ``(-1, -1)`` if none."""
    for i in range(lo, hi):
        t = min((arcs[i] - origin) / speed_cm_s, predict_s)
        k = _body_at(
            samples[i, 0], samples[i, 1], t, robot_x, robot_y, rel_pos, vel, radius, mask,
            clearance_cm,
        )  # fmt: skip
        if k >= 0:
            return i, k
    return -1, -1


@njit(cache=True, nogil=True)
def _body_at(x, y, t, robot_x, robot_y, rel_pos, vel, radius, mask, clearance_cm):
    """The first perceived body whose constant-velocity position at ``t`` is closer to
    ``(x, y)`` than its radius plus ``clearance_cm``, or -1."""
    for k in range(mask.shape[0]):
        if mask[k] < 0.5:
            continue
        bx = robot_x + rel_pos[k, 0] + vel[k, 0] * t
        by = robot_y + rel_pos[k, 1] + vel[k, 1] * t
        limit = radius[k] + clearance_cm
        if (x - bx) ** 2 + (y - by) ** 2 < limit * limit:
            return k
    return -1


@njit(cache=True, nogil=True)
def wait_to_clear(
    samples_cm: np.ndarray,
    arc_ahead_cm: np.ndarray,
    robot_x: float,
    robot_y: float,
    rel_pos: np.ndarray,
    vel: np.ndarray,
    radius: np.ndarray,
    mask: np.ndarray,
    robot_radius_cm: float,
    margin_cm: float,
    speed_cm_s: float,
    horizon_s: float,
    step_s: float,
) -> float:
    """Shortest wait before setting off along the path ahead after which no perceived body
    is in conflict with it (the test of :func:`first_conflict`).

    The robot waits ``d`` seconds where it stands, then drives at ``speed_cm_s``: it reaches
    the sample ``a`` cm ahead at ``d + a / speed``. Each body keeps its current velocity
    (no cap: the prediction is looked at up to ``horizon_s`` from now), and samples reached
    after ``horizon_s`` are not checked. Waits are tried from 0 in steps of ``step_s``. So a
    wait is at most ``horizon_s`` minus the travel time to the first conflict: a body that
    never leaves the path is waited for until the robot would meet it after the horizon,
    and one that sits on the robot itself gets ``horizon_s``.

    Args:
        samples_cm, arc_ahead_cm, robot_x, robot_y, rel_pos, vel, radius, mask, robot_radius_cm, margin_cm, speed_cm_s: as in :func:`first_conflict`.
        horizon_s: how far ahead in time the prediction is trusted (> 0).
        step_s: resolution of the wait (> 0).

    Returns:
        The wait in seconds, in ``[0, horizon_s]``.
    """
    return _wait_to_clear(
        samples_cm, arc_ahead_cm, robot_x, robot_y, rel_pos, vel, radius, mask,
        robot_radius_cm, margin_cm, speed_cm_s, horizon_s, step_s,
    )  # fmt: skip


@njit(cache=True, nogil=True)
def _wait_to_clear(
    samples_cm, arc_ahead_cm, robot_x, robot_y, rel_pos, vel, radius, mask, robot_radius_cm,
    margin_cm, speed_cm_s, horizon_s, step_s,
):  # fmt: skip
    """:func:`wait_to_clear` (the compiled body both entry points share)."""
    if not (step_s > 0.0 and speed_cm_s > 0.0):
        raise ValueError("wait_to_clear: step_s and speed_cm_s must be > 0 (a wait grid, a speed)")
    clearance = robot_radius_cm + margin_cm
    d = 0.0
    while d < horizon_s:
        clear = True
        for i in range(samples_cm.shape[0]):
            t = d + arc_ahead_cm[i] / speed_cm_s
            if t > horizon_s:
                break
            x, y = samples_cm[i, 0], samples_cm[i, 1]
            k = _body_at(x, y, t, robot_x, robot_y, rel_pos, vel, radius, mask, clearance)
            if k >= 0:
                clear = False
                break
        if clear:
            return d
        d += step_s
    return horizon_s


@njit(cache=True, nogil=True)
def _stamp_kernel(
    free: np.ndarray,
    centres: np.ndarray,
    velocities: np.ndarray,
    radii: np.ndarray,
    sweep_s: float,
    origin_x: float,
    origin_y: float,
    res: float,
) -> None:
    n_rows, n_cols = free.shape
    for k in range(centres.shape[0]):
        ax = centres[k, 0]
        ay = centres[k, 1]
        bx = ax + velocities[k, 0] * sweep_s
        by = ay + velocities[k, 1] * sweep_s
        r = radii[k]
        c0 = max(int(math.floor((min(ax, bx) - r - origin_x) / res)), 0)
        c1 = min(int(math.floor((max(ax, bx) + r - origin_x) / res)), n_cols - 1)
        r0 = max(int(math.floor((min(ay, by) - r - origin_y) / res)), 0)
        r1 = min(int(math.floor((max(ay, by) + r - origin_y) / res)), n_rows - 1)
        dx = bx - ax
        dy = by - ay
        seg2 = dx * dx + dy * dy
        for row in range(r0, r1 + 1):
            y = origin_y + (row + 0.5) * res
            for col in range(c0, c1 + 1):
                x = origin_x + (col + 0.5) * res
                t = 0.0
                if seg2 > 0.0:
                    t = min(max(((x - ax) * dx + (y - ay) * dy) / seg2, 0.0), 1.0)
                qx = ax + t * dx - x
                qy = ay + t * dy - y
                if qx * qx + qy * qy < r * r:
                    free[row, col] = False


def stamp_discs(
    free: np.ndarray,
    centres_cm: np.ndarray,
    radii_cm: np.ndarray,
    origin_cm: np.ndarray,
    resolution_cm: float,
    velocities_cm_s: np.ndarray | None = None,
    sweep_s: float = 0.0,
) -> np.ndarray:
    """A copy of ``free`` with discs (swept by ``velocity * sweep_s``) marked blocked."""
    out = np.array(free, dtype=np.bool_, copy=True)
    centres = np.ascontiguousarray(np.reshape(centres_cm, (-1, 2)), dtype=np.float64)
    if velocities_cm_s is None:
        velocities = np.zeros_like(centres)
    else:
        velocities = np.ascontiguousarray(np.reshape(velocities_cm_s, (-1, 2)), dtype=np.float64)
    radii = np.ascontiguousarray(np.reshape(radii_cm, -1), dtype=np.float64)
    origin = np.asarray(origin_cm, dtype=np.float64)
    _stamp_kernel(
        out,
        centres,
        velocities,
        radii,
        float(sweep_s),
        float(origin[0]),
        float(origin[1]),
        float(resolution_cm),
    )
    return out


def carve_disc(
    free: np.ndarray,
    allowed: np.ndarray,
    centre_cm: np.ndarray,
    radius_cm: float,
    origin_cm: np.ndarray,
    resolution_cm: float,
) -> np.ndarray:
    """A copy of ``free`` with the cells within ``radius_cm`` of ``centre_cm`` set to
    ``allowed`` (e.g. free in the map inflated by the robot radius only)."""
    out = np.array(free, dtype=np.bool_, copy=True)
    n_rows, n_cols = out.shape
    origin = np.asarray(origin_cm, dtype=np.float64)
    cx = (float(centre_cm[0]) - origin[0]) / resolution_cm
    cy = (float(centre_cm[1]) - origin[1]) / resolution_cm
    r = radius_cm / resolution_cm
    c0, c1 = max(int(cx - r) - 1, 0), min(int(cx + r) + 1, n_cols - 1)
    r0, r1 = max(int(cy - r) - 1, 0), min(int(cy + r) + 1, n_rows - 1)
    rows, cols = np.mgrid[r0 : r1 + 1, c0 : c1 + 1]
    inside = (cols + 0.5 - cx) ** 2 + (rows + 0.5 - cy) ** 2 <= r * r
    window = out[r0 : r1 + 1, c0 : c1 + 1]
    window[inside] = allowed[r0 : r1 + 1, c0 : c1 + 1][inside]
    return out


def perceived_conflict_ahead(
    samples_cm: np.ndarray,
    arcs_cm: np.ndarray,
    progress_cm: float,
    horizon_cm: float,
    robot_x: float,
    robot_y: float,
    observation: dict[str, np.ndarray],
    robot_radius_cm: float,
    margin_cm: float,
    speed_cm_s: float,
    predict_s: float,
) -> tuple[int, int, int, int]:
    """:func:`conflict_ahead` against the perceived bodies of an observation (its
    ``obstacles_*`` arrays)."""
    mask = observation["obstacles_mask"]
    return _conflict_ahead(
        samples_cm,
        arcs_cm,
        progress_cm,
        horizon_cm,
        robot_x,
        robot_y,
        observation["obstacles_rel_pos"],
        observation["obstacles_vel"],
        observation["obstacles_radius"],
        mask,
        robot_radius_cm,
        margin_cm,
        speed_cm_s,
        predict_s,
    )


def perceived_wait(
    samples_cm: np.ndarray,
    arc_ahead_cm: np.ndarray,
    robot_xy: tuple[float, float],
    observation: dict[str, np.ndarray],
    robot_radius_cm: float,
    margin_cm: float,
    speed_cm_s: float,
    horizon_s: float,
    step_s: float,
) -> float:
    """:func:`wait_to_clear` against the perceived bodies of an observation (its
    ``obstacles_*`` arrays), the robot at ``robot_xy``."""
    return float(
        _wait_to_clear(
            samples_cm,
            arc_ahead_cm,
            float(robot_xy[0]),
            float(robot_xy[1]),
            observation["obstacles_rel_pos"],
            observation["obstacles_vel"],
            observation["obstacles_radius"],
            observation["obstacles_mask"],
            robot_radius_cm,
            margin_cm,
            speed_cm_s,
            horizon_s,
            step_s,
        )
    )


def stamp_perceived(
    free: np.ndarray,
    position_cm: np.ndarray,
    observation: dict[str, np.ndarray],
    clearances_cm: tuple[float, ...],
    origin_cm: np.ndarray,
    resolution_cm: float,
    sweep_s: float,
) -> np.ndarray:
    """:func:`stamp_discs` of the perceived bodies of an observation (its
    ``obstacles_*`` arrays): each body's disc grown by ``clearances_cm`` (the robot radius
    and margins, added one after the other) and swept along its velocity for ``sweep_s``."""
    valid = observation["obstacles_mask"] > 0.5
    centres = position_cm + observation["obstacles_rel_pos"][valid]
    radii = observation["obstacles_radius"][valid]
    for clearance in clearances_cm:
        radii = radii + clearance
    return stamp_discs(
        free, centres, radii, origin_cm, resolution_cm, observation["obstacles_vel"][valid], sweep_s
    )


def constant_velocity_cpa(
    rel_pos: np.ndarray, body_vel: np.ndarray, robot_velocities: np.ndarray, horizon_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Constant-velocity closest approach of ``k`` bodies to a robot, for ``m`` robot
    velocities: ``(t, distance)``, both ``(k, m)``.

    ``rel_pos`` ``(k, 2)``: body centres relative to the robot; ``body_vel`` ``(k, 2)``;
    ``robot_velocities`` ``(m, 2)``. With ``p`` the relative position and ``w`` the relative
    velocity (body minus robot), the closest approach is at ``t = clip(-p.w / |w|^2, 0,
    horizon_s)`` (0 when ``|w|`` is ~0: a body moving away is closest now) and ``distance =
    |p + w t|`` is the centre distance then. Plain numpy, no per-body loop (used by the
    closest-approach rows of :class:`~dpf_gym.rl.encoder.ObservationEncoder`, by
    :class:`~dpf_gym.rl.wrappers.RiskShaping` and by D-PF's ``yield_stand_margin_cm``).
    """
    rel_pos = np.asarray(rel_pos, dtype=np.float64)
    w = (
        np.asarray(body_vel, dtype=np.float64)[:, None, :]
        - np.asarray(robot_velocities, dtype=np.float64)[None, :, :]
    )  # (k, m, 2)
    p = rel_pos[:, None, :]  # (k, 1, 2)
    ww = np.sum(w * w, axis=-1)
    pw = np.sum(p * w, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(ww > 1e-9, -pw / np.where(ww > 1e-9, ww, 1.0), 0.0)
    t = np.clip(t, 0.0, float(horizon_s))
    closest = p + w * t[..., None]
    return t, np.sqrt(np.sum(closest * closest, axis=-1))
