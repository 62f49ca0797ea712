"""Compiled geometry kernels shared by the physics world and the sensors.

Obstacles are given as flat arrays, so every query is one compiled call, never a Python
loop over beams or shapes:

* ``rects``: ``(M, 4)`` float64 axis-aligned boxes ``(xmin, ymin, xmax, ymax)`` (static blocks
  and the walls around the map);
* moving bodies: ``body_pos (K, 2)``, ``body_half (K, 2)`` (half extents; ``(r, r)`` for a
  disc) and ``body_circle (K,)`` bool: discs or axis-aligned boxes (they never rotate).

Kernels are compiled with numba and cached on disk (``cache=True``), so a second process
loads them instead of compiling again.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = [
    "ray_directions",
    "cast_rays",
    "surface_distance",
    "segment_blocked",
    "circle_hits_rects",
    "box_hits_rects",
]


@numba.njit(cache=True, inline="always")
def _ray_rect(ox, oy, dx, dy, xmin, ymin, xmax, ymax):
    """Distance along the unit ray to the first hit of the box (slab method); inf if none.

    A ray starting inside the box hits at distance 0.
    """
    t_near = -math.inf
    t_far = math.inf
    if dx == 0.0:
        if ox < xmin or ox > xmax:
            return math.inf
    else:
        t1 = (xmin - ox) / dx
        t2 = (xmax - ox) / dx
        if t1 > t2:
            t1, t2 = t2, t1
        t_near = max(t_near, t1)
        t_far = min(t_far, t2)
    if dy == 0.0:
        if oy < ymin or oy > ymax:
            return math.inf
    else:
        t1 = (ymin - oy) / dy
        t2 = (ymax - oy) / dy
        if t1 > t2:
            t1, t2 = t2, t1
        t_near = max(t_near, t1)
        t_far = min(t_far, t2)
    if t_far < 0.0 or t_near > t_far:
        return math.inf
    return max(t_near, 0.0)


@numba.njit(cache=True, inline="always")
def _ray_circle(ox, oy, dx, dy, cx, cy, r):
    """Distance along the unit ray to the first hit of the disc; inf if none."""
    fx = ox - cx
    fy = oy - cy
    b = fx * dx + fy * dy
    c = fx * fx + fy * fy - r * r
    if c <= 0.0:
        return 0.0
    disc = b * b - c
    if disc < 0.0:
        return math.inf
    t = -b - math.sqrt(disc)
    if t < 0.0:
        return math.inf
    return t


@numba.njit(cache=True)
def ray_directions(angles):
    """Unit direction ``(cos, sin)`` of each angle, ``(N, 2)``: computed once per sensor."""
    out = np.empty((angles.shape[0], 2))
    for i in range(angles.shape[0]):
        out[i, 0] = math.cos(angles[i])
        out[i, 1] = math.sin(angles[i])
    return out


@numba.njit(cache=True)
def cast_rays(
    origin_x, origin_y, directions, max_range, rects, body_pos, body_half, body_circle, out
):  # fmt: skip
    """Cast one ray per unit direction from the origin; write ranges (<= max_range) to out.

    An obstacle whose surface is farther than ``max_range`` from the origin cannot be hit
    closer than that (a hit lies on the surface), so it is culled once for all rays; a small
    slack keeps every obstacle that rounding could put within range, so the ranges equal
    testing every obstacle on every ray.
    """
    cutoff = max_range * (1.0 + 1e-9) + 1e-9
    n_rects = rects.shape[0]
    near_rects = np.empty(n_rects, np.int64)
    n_near_rects = 0
    for j in range(n_rects):
        d = _point_box_distance(
            origin_x, origin_y, rects[j, 0], rects[j, 1], rects[j, 2], rects[j, 3]
        )
        if d <= cutoff:
            near_rects[n_near_rects] = j
            n_near_rects += 1
    n_bodies = body_pos.shape[0]
    near_bodies = np.empty(n_bodies, np.int64)
    n_near_bodies = 0
    for j in range(n_bodies):
        x = body_pos[j, 0]
        y = body_pos[j, 1]
        if body_circle[j]:
            d = math.hypot(origin_x - x, origin_y - y) - body_half[j, 0]
        else:
            hx = body_half[j, 0]
            hy = body_half[j, 1]
            d = _point_box_distance(origin_x, origin_y, x - hx, y - hy, x + hx, y + hy)
        if d <= cutoff:
            near_bodies[n_near_bodies] = j
            n_near_bodies += 1
    for i in range(directions.shape[0]):
        dx = directions[i, 0]
        dy = directions[i, 1]
        best = max_range
        for n in range(n_near_rects):
            j = near_rects[n]
            t = _ray_rect(
                origin_x, origin_y, dx, dy, rects[j, 0], rects[j, 1], rects[j, 2], rects[j, 3]
            )
            if t < best:
                best = t
        for n in range(n_near_bodies):
            j = near_bodies[n]
            x = body_pos[j, 0]
            y = body_pos[j, 1]
            hx = body_half[j, 0]
            hy = body_half[j, 1]
            if body_circle[j]:
                t = _ray_circle(origin_x, origin_y, dx, dy, x, y, hx)
            else:
                t = _ray_rect(origin_x, origin_y, dx, dy, x - hx, y - hy, x + hx, y + hy)
            if t < best:
                best = t
        out[i] = best


@numba.njit(cache=True, inline="always")
def _point_box_distance(px, py, xmin, ymin, xmax, ymax):
    ex = max(xmin - px, 0.0, px - xmax)
    ey = max(ymin - py, 0.0, py - ymax)
    return math.sqrt(ex * ex + ey * ey)


@numba.njit(cache=True)
def surface_distance(px, py, rects, body_pos, body_half, body_circle):
    """Distance from a point to the nearest obstacle surface (0 inside); inf if none."""
    best = math.inf
    for j in range(rects.shape[0]):
        d = _point_box_distance(px, py, rects[j, 0], rects[j, 1], rects[j, 2], rects[j, 3])
        if d < best:
            best = d
    for j in range(body_pos.shape[0]):
        x = body_pos[j, 0]
        y = body_pos[j, 1]
        hx = body_half[j, 0]
        hy = body_half[j, 1]
        if body_circle[j]:
            d = max(math.hypot(px - x, py - y) - hx, 0.0)
        else:
            d = _point_box_distance(px, py, x - hx, y - hy, x + hx, y + hy)
        if d < best:
            best = d
    return best


@numba.njit(cache=True)
def segment_blocked(ax, ay, bx, by, rects):
    """True when the segment a-b crosses any box (line of sight test)."""
    length = math.hypot(bx - ax, by - ay)
    if length == 0.0:
        return False
    dx = (bx - ax) / length
    dy = (by - ay) / length
    for j in range(rects.shape[0]):
        t = _ray_rect(ax, ay, dx, dy, rects[j, 0], rects[j, 1], rects[j, 2], rects[j, 3])
        if t <= length:
            return True
    return False


@numba.njit(cache=True)
def circle_hits_rects(cx, cy, r, rects):
    """True when the disc overlaps any box."""
    for j in range(rects.shape[0]):
        ex = max(rects[j, 0] - cx, 0.0, cx - rects[j, 2])
        ey = max(rects[j, 1] - cy, 0.0, cy - rects[j, 3])
        if ex * ex + ey * ey < r * r:
            return True
    return False


@numba.njit(cache=True)
def box_hits_rects(cx, cy, hx, hy, rects):
    """True when the axis-aligned box (centre, half extents) overlaps any box."""
    for j in range(rects.shape[0]):
        if (
            cx + hx > rects[j, 0]
            and cx - hx < rects[j, 2]
            and cy + hy > rects[j, 1]
            and cy - hy < rects[j, 3]
        ):
            return True
    return False
