"""Scripted body motion, compiled: the swept free-space test, one control period of every
body, the bodies' future under the same kernel, and the point at an arc length of a path.

Moving bodies pass through each other; a body never enters a static box or leaves the map:
each move is checked all along (:func:`body_path_is_free`), not only where it ends.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from dpf_gym.geometry import box_hits_rects, circle_hits_rects

__all__ = [
    "advance_bodies",
    "body_is_free",
    "body_path_is_free",
    "future_kernel",
    "path_position",
]


@numba.njit(cache=True)
def body_is_free(x, y, hx, hy, circle, rects):
    if circle:
        return not circle_hits_rects(x, y, hx, rects)
    return not box_hits_rects(x, y, hx, hy, rects)


@numba.njit(cache=True)
def body_path_is_free(x0, y0, x1, y1, hx, hy, circle, rects):
    """Whether a body moving in a straight line from ``(x0, y0)`` to ``(x1, y1)`` stays out
    of every box all the way (not only at the ends): the swept test that keeps a fast body
    from stepping over a thin block, or cutting a block's corner, between two checks.

    A box body overlaps a box exactly when its centre is strictly inside the box grown by
    its half extents (a slab test on the segment); a disc when the segment passes closer
    than its radius to the box (the distance between a segment and a box that it does not
    cross is reached at an end of the segment or at a corner of the box).
    """
    if not body_is_free(x1, y1, hx, hy, circle, rects):
        return False
    dx = x1 - x0
    dy = y1 - y0
    for j in range(rects.shape[0]):
        if circle:
            gx = 0.0
            gy = 0.0
        else:
            gx = hx
            gy = hy
        # slab test against the box grown by (gx, gy), open interval (strict overlap)
        t_in = 0.0
        t_out = 1.0
        crosses = True
        for axis in range(2):
            o = x0 if axis == 0 else y0
            d = dx if axis == 0 else dy
            lo = rects[j, 0] - gx if axis == 0 else rects[j, 1] - gy
            hi = rects[j, 2] + gx if axis == 0 else rects[j, 3] + gy
            if d == 0.0:
                if not (lo < o < hi):
                    crosses = False
                    break
            else:
                ta = (lo - o) / d
                tb = (hi - o) / d
                if ta > tb:
                    ta, tb = tb, ta
                t_in = max(t_in, ta)
                t_out = min(t_out, tb)
                if t_in >= t_out:
                    crosses = False
                    break
        if crosses:
            return False
        if circle:
            r2 = hx * hx
            if not body_is_free(x0, y0, hx, hx, True, rects[j : j + 1]):
                return False
            length2 = dx * dx + dy * dy
            for corner in range(4):
                cx = rects[j, 0] if corner % 2 == 0 else rects[j, 2]
                cy = rects[j, 1] if corner < 2 else rects[j, 3]
                t = 0.0 if length2 == 0.0 else ((cx - x0) * dx + (cy - y0) * dy) / length2
                t = min(max(t, 0.0), 1.0)
                ex = x0 + t * dx - cx
                ey = y0 + t * dy - cy
                if ex * ex + ey * ey < r2:
                    return False
    return True


@numba.njit(cache=True)
def advance_bodies(
    pos, half, is_circle, motion, speed, heading, noise, wp, wp_arc, n_wp, arc, rects, dt,
    out, vel, changed,
):  # fmt: skip
    """Move every body by one control period; write new positions to ``out``.

    Also writes each body's velocity for the period to ``vel`` and flags in ``changed`` the
    bodies whose velocity differs from the previous period (the only ones whose pymunk
    body needs updating).

    Free bodies (linear, random walk) move by :func:`_move_free_body`; path bodies (patrol,
    crossing) by :func:`_move_path_body`.
    """
    for k in range(pos.shape[0]):
        m = motion[k]
        if m == 0 or m == 3:
            if m == 3:
                heading[k] += noise[k]
            _move_free_body(k, pos, half, is_circle, speed, heading, rects, dt, out)
        else:
            _move_path_body(k, pos, speed, wp, wp_arc, n_wp, arc, dt, out)
    n_changed = 0
    for k in range(pos.shape[0]):
        vx = (out[k, 0] - pos[k, 0]) / dt
        vy = (out[k, 1] - pos[k, 1]) / dt
        # rounding makes a constant velocity wobble in the last bits: ignore that
        changed[k] = abs(vx - vel[k, 0]) > 1e-9 or abs(vy - vel[k, 1]) > 1e-9
        if changed[k]:
            vel[k, 0] = vx
            vel[k, 1] = vy
            n_changed += 1
    return n_changed


@numba.njit(cache=True)
def _move_free_body(k, pos, half, is_circle, speed, heading, rects, dt, out):
    """Body ``k`` (linear or random walk) tries its move, then the move with x reflected,
    with y reflected, with both; the first that keeps the body out of every box all along
    the move (:func:`body_path_is_free`, so no speed steps it over a thin block or through a
    corner) wins and sets the new heading. Boxed in, the body waits and turns around."""
    vx = speed[k] * math.cos(heading[k])
    vy = speed[k] * math.sin(heading[k])
    out[k, 0] = pos[k, 0]
    out[k, 1] = pos[k, 1]
    for attempt in range(4):
        sx = -1.0 if attempt == 1 or attempt == 3 else 1.0
        sy = -1.0 if attempt >= 2 else 1.0
        nx = pos[k, 0] + sx * vx * dt
        ny = pos[k, 1] + sy * vy * dt
        if body_path_is_free(
            pos[k, 0], pos[k, 1], nx, ny, half[k, 0], half[k, 1], is_circle[k], rects
        ):
            out[k, 0] = nx
            out[k, 1] = ny
            if attempt > 0:
                heading[k] = math.atan2(sy * vy, sx * vx)
            return
    heading[k] += math.pi


@numba.njit(cache=True)
def _move_path_body(k, pos, speed, wp, wp_arc, n_wp, arc, dt, out):
    """Body ``k`` (patrol or crossing) advances its arc position on a back-and-forth cycle
    of length 2L along its polyline."""
    n = n_wp[k]
    total = wp_arc[k, n - 1]
    if total <= 0.0:
        out[k, 0] = pos[k, 0]
        out[k, 1] = pos[k, 1]
        return
    arc[k] = (arc[k] + speed[k] * dt) % (2.0 * total)
    u = arc[k] if arc[k] <= total else 2.0 * total - arc[k]
    i = 0
    while i < n - 2 and wp_arc[k, i + 1] < u:
        i += 1
    seg = wp_arc[k, i + 1] - wp_arc[k, i]
    f = 0.0 if seg <= 0.0 else (u - wp_arc[k, i]) / seg
    out[k, 0] = wp[k, i, 0] + f * (wp[k, i + 1, 0] - wp[k, i, 0])
    out[k, 1] = wp[k, i, 1] + f * (wp[k, i + 1, 1] - wp[k, i, 1])


@numba.njit(cache=True)
def future_kernel(
    pos, half, is_circle, motion, speed, heading, noise, wp, wp_arc, n_wp, arc, rects, dt, track
):  # fmt: skip
    """Run :func:`advance_bodies` ``track.shape[0] - 1`` times on (copies of) the bodies'
    arrays, writing the positions after each period to ``track[1:]`` (``track[0]`` is the
    start). ``noise[t]`` holds period ``t``'s heading changes (see :meth:`World.future_positions`).
    The same kernel and the same float operations as :meth:`World.step`, so the same bits."""
    n = pos.shape[0]
    out = np.empty_like(pos)
    vel = np.zeros_like(pos)
    changed = np.zeros(n, dtype=np.bool_)
    track[0] = pos
    for t in range(track.shape[0] - 1):
        advance_bodies(
            pos, half, is_circle, motion, speed, heading, noise[t], wp, wp_arc, n_wp, arc,
            rects, dt, out, vel, changed,
        )  # fmt: skip
        pos, out = out, pos
        track[t + 1] = pos


def path_position(waypoints: np.ndarray, arc_cm: float) -> np.ndarray:
    """Point at arc length ``arc_cm`` (folded back and forth) along a polyline."""
    seg = np.diff(waypoints, axis=0)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
    total = cum[-1]
    if total <= 0:
        return waypoints[0].copy()
    arc = arc_cm % (2 * total)
    u = arc if arc <= total else 2 * total - arc
    i = int(min(np.searchsorted(cum, u, side="right") - 1, len(cum) - 2))
    f = (u - cum[i]) / max(cum[i + 1] - cum[i], 1e-12)
    return waypoints[i] + f * (waypoints[i + 1] - waypoints[i])
