"""Distances from points to polylines and the overlap of two paths (compiled).

:func:`path_overlap` is the overlap the candidate paths are bounded by
(:mod:`dpf_gym.planning.alternatives`); :func:`polyline_distances` gives the nearest point
of a polyline, which the path-net's links join (:mod:`dpf_gym.planning.path_net`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["path_overlap", "polyline_distances"]


@njit(cache=True, nogil=True, inline="always")
def _segment_projection(px: float, py: float, polyline: np.ndarray, j: int):
    """Squared distance from a point to segment ``j`` of a polyline, and the segment
    parameter ``t`` in [0, 1] of the nearest point."""
    ax = polyline[j, 0]
    ay = polyline[j, 1]
    dx = polyline[j + 1, 0] - ax
    dy = polyline[j + 1, 1] - ay
    seg2 = dx * dx + dy * dy
    t = 0.0
    if seg2 > 0.0:
        t = min(max(((px - ax) * dx + (py - ay) * dy) / seg2, 0.0), 1.0)
    qx = ax + t * dx - px
    qy = ay + t * dy - py
    return qx * qx + qy * qy, t


@njit(cache=True, nogil=True)
def polyline_distances(points: np.ndarray, polyline: np.ndarray):
    """Distance from each point to a polyline, and the arc length of the nearest point.

    Returns ``(distance (N,), arc (N,))``.
    """
    n = points.shape[0]
    m = polyline.shape[0]
    distance = np.full(n, np.inf)
    arc_out = np.zeros(n)
    cum = np.zeros(m)
    for j in range(1, m):
        cum[j] = cum[j - 1] + math.hypot(
            polyline[j, 0] - polyline[j - 1, 0], polyline[j, 1] - polyline[j - 1, 1]
        )
    for i in range(n):
        px = points[i, 0]
        py = points[i, 1]
        if m == 1:
            distance[i] = math.hypot(px - polyline[0, 0], py - polyline[0, 1])
            continue
        best = np.inf
        best_arc = 0.0
        for j in range(m - 1):
            d2, t = _segment_projection(px, py, polyline, j)
            if d2 < best:
                best = d2
                best_arc = cum[j] + t * (cum[j + 1] - cum[j])
        distance[i] = math.sqrt(best)
        arc_out[i] = best_arc
    return distance, arc_out


@njit(cache=True, nogil=True)
def _length(polyline: np.ndarray) -> float:
    total = 0.0
    for k in range(polyline.shape[0] - 1):
        total += math.hypot(
            polyline[k + 1, 0] - polyline[k, 0], polyline[k + 1, 1] - polyline[k, 1]
        )
    return total


@njit(cache=True, nogil=True, inline="always")
def _within_tube(px: float, py: float, polyline: np.ndarray, tube: float) -> bool:
    """Whether the point lies within ``tube`` of the polyline (distance to its nearest
    segment), stopping at the first segment within the tube and skipping segments whose
    bounding box is farther than the tube.

    The same answer bit for bit: sqrt is monotone, so ``sqrt(min d2) <= tube`` holds exactly
    when some segment has ``sqrt(d2) <= tube``; a skipped segment is more than ``tube`` (plus
    a slack far above rounding) away along x or y.
    """
    m = polyline.shape[0]
    if m == 1:
        dx = px - polyline[0, 0]
        dy = py - polyline[0, 1]
        return math.sqrt(dx * dx + dy * dy) <= tube
    reach = tube + 1e-6
    for j in range(m - 1):
        ax = polyline[j, 0]
        bx = polyline[j + 1, 0]
        if px < min(ax, bx) - reach or px > max(ax, bx) + reach:
            continue
        ay = polyline[j, 1]
        by = polyline[j + 1, 1]
        if py < min(ay, by) - reach or py > max(ay, by) + reach:
            continue
        d2, _ = _segment_projection(px, py, polyline, j)
        if math.sqrt(d2) <= tube:
            return True
    return False


@njit(cache=True, nogil=True)
def _shared_fraction(
    a: np.ndarray, b: np.ndarray, tube: float, spacing: float, stop_above: float = 2.0
) -> float:
    """Fraction of polyline ``a``'s length that lies within ``tube`` of polyline ``b``.

    ``a`` is walked in pieces of at most ``spacing``; a piece counts as shared by halves,
    one half per end point within the tube (trapezoid rule). The walk stops early, returning
    a value above ``stop_above``, as soon as the shared part exceeds that fraction.
    """
    total = _length(a)
    if total <= 0.0:
        return 1.0
    limit = stop_above * total
    shared = 0.0
    for i in range(a.shape[0] - 1):
        ax = a[i, 0]
        ay = a[i, 1]
        dx = a[i + 1, 0] - ax
        dy = a[i + 1, 1] - ay
        seg = math.hypot(dx, dy)
        if seg <= 0.0:
            continue
        n = max(int(math.ceil(seg / spacing)), 1)
        piece = seg / n
        inside_prev = _within_tube(ax, ay, b, tube)
        for k in range(1, n + 1):
            inside = _within_tube(ax + dx * k / n, ay + dy * k / n, b, tube)
            if inside_prev:
                shared += 0.5 * piece
            if inside:
                shared += 0.5 * piece
            inside_prev = inside
        if shared > limit:
            return shared / total
    return shared / total


def path_overlap(
    a_cm: np.ndarray, b_cm: np.ndarray, tube_cm: float, spacing_cm: float = 1.0
) -> float:
    """Overlap of two polylines: the larger of the fractions of each path's length that
    runs within ``tube_cm`` of the other (1 for identical paths, 0 for disjoint ones)."""
    a = np.ascontiguousarray(np.reshape(a_cm, (-1, 2)), dtype=np.float64)
    b = np.ascontiguousarray(np.reshape(b_cm, (-1, 2)), dtype=np.float64)
    return max(
        float(_shared_fraction(a, b, float(tube_cm), float(spacing_cm))),
        float(_shared_fraction(b, a, float(tube_cm), float(spacing_cm))),
    )
