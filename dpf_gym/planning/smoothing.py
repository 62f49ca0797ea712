"""Path smoothing on an occupancy grid: exact segment tests and line-of-sight shortcutting.

Grid conventions are those of :mod:`dpf_gym.grid`: ``free[row, col]``, row 0 at the bottom,
cell ``(r, c)`` covering ``[c, c + 1) x [r, r + 1)`` in *cell coordinates* (cm divided by the
resolution, origin subtracted). Points here are ``(x, y)`` in cm and converted with the map
prior's ``resolution_cm`` and ``origin_cm``.

* :func:`segment_is_free` walks every cell a straight segment passes through (an
  Amanatides-Woo traversal; where the segment passes exactly through a grid corner, both
  side cells are checked too), so a segment reported free never touches a blocked cell, not
  even at a corner. On a grid inflated by the robot radius plus a margin, a free segment
  means the robot's disc can drive it with at least that margin.
* :func:`shortcut_path` is greedy line-of-sight shortcutting (post-smoothing as in Theta*'s
  comparison, Daniel et al. 2010): from the current anchor, find the farthest later path
  point that the anchor sees (galloping search, bisection, then a few points beyond),
  make it the next anchor. The result is a polyline through a
  subset of the input points, every segment free on the grid, never longer than the input.
  It removes the zig-zag of 8-connected grid paths, so the length a robot travels on it is
  realistic (within a few percent of the true Euclidean shortest path on open ground) rather
  than the octile length.

Both run in numba; a 600 x 600 cm path of ~800 cells smooths in well under a millisecond.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numba import njit

__all__ = [
    "farthest_visible",
    "segment_is_free",
    "segments_free",
    "shortcut_path",
    "taut_path",
    "resample_polyline",
    "polyline_length",
    "to_cell_coords",
]


@njit(cache=True, nogil=True, inline="always")
def _cell_free(free: np.ndarray, row: int, col: int) -> bool:
    if row < 0 or row >= free.shape[0] or col < 0 or col >= free.shape[1]:
        return False
    return free[row, col]


@njit(cache=True, nogil=True)
def _segment_free_cells(free: np.ndarray, x0: float, y0: float, x1: float, y1: float) -> bool:
    """Whether every cell the segment (cell coordinates) touches is free.

    Cells outside the grid count as blocked.
    """
    n_rows, n_cols = free.shape
    col = int(math.floor(x0))
    row = int(math.floor(y0))
    end_col = int(math.floor(x1))
    end_row = int(math.floor(y1))
    if row < 0 or row >= n_rows or col < 0 or col >= n_cols:
        return False
    if end_row < 0 or end_row >= n_rows or end_col < 0 or end_col >= n_cols:
        return False
    if not free[row, col]:
        return False
    dx = x1 - x0
    dy = y1 - y0
    step_c = 1 if dx > 0 else -1
    step_r = 1 if dy > 0 else -1
    if dx != 0.0:
        t_delta_x = abs(1.0 / dx)
        boundary_x = col + 1.0 if dx > 0 else float(col)
        t_max_x = (boundary_x - x0) / dx
    else:
        t_delta_x = math.inf
        t_max_x = math.inf
    if dy != 0.0:
        t_delta_y = abs(1.0 / dy)
        boundary_y = row + 1.0 if dy > 0 else float(row)
        t_max_y = (boundary_y - y0) / dy
    else:
        t_delta_y = math.inf
        t_max_y = math.inf
    n_steps = abs(end_col - col) + abs(end_row - row)
    guard = n_steps + 4
    while (row != end_row or col != end_col) and guard > 0:
        guard -= 1
        if abs(t_max_x - t_max_y) < 1e-12:
            # Through a grid corner: both side cells are touched (at a point), check them
            # so that a segment never slips diagonally between two blocked cells.
            if not _cell_free(free, row, col + step_c) or not _cell_free(free, row + step_r, col):
                return False
            col += step_c
            row += step_r
            t_max_x += t_delta_x
            t_max_y += t_delta_y
        elif t_max_x < t_max_y:
            col += step_c
            t_max_x += t_delta_x
        else:
            row += step_r
            t_max_y += t_delta_y
        if not _cell_free(free, row, col):
            return False
    return True


@njit(cache=True, nogil=True)
def farthest_visible(free: np.ndarray, x0: float, y0: float, cells: np.ndarray, count: int) -> int:
    """Index of the last of ``cells[:count]`` (``(row, col)`` rows, a path from the start
    on) whose centre the point ``(x0, y0)`` (cell coordinates) sees on ``free``; 0 when it
    sees none of the later ones (or stands on a blocked cell). Compiled: a path follower
    calls it every step."""
    for index in range(count - 1, 0, -1):
        if _segment_free_cells(free, x0, y0, cells[index, 1] + 0.5, cells[index, 0] + 0.5):
            return index
    return 0


@njit(cache=True, nogil=True)
def _segments_free_kernel(free: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    out = np.empty(starts.shape[0], np.bool_)
    for i in range(starts.shape[0]):
        out[i] = _segment_free_cells(free, starts[i, 0], starts[i, 1], ends[i, 0], ends[i, 1])
    return out


@njit(cache=True, nogil=True)
def _shortcut_kernel(free: np.ndarray, points: np.ndarray, patience: int) -> np.ndarray:
    """Indices of the points kept by greedy line-of-sight shortcutting.

    From each anchor, the farthest visible later point is searched by galloping (offsets
    1, 2, 4, ... until a hidden point) and bisection between the last visible and the first
    hidden offset, then ``patience`` further points are tried one by one (visibility along
    a path is almost, not exactly, monotone). Every kept segment has been tested free, so
    the result is valid whatever the search misses; the gallop keeps the cost at
    O(log N) segment tests per anchor on open ground.
    """
    n = points.shape[0]
    keep = np.empty(n, np.int64)
    keep[0] = 0
    count = 1
    anchor = 0
    while anchor < n - 1:
        ax = points[anchor, 0]
        ay = points[anchor, 1]
        best = anchor + 1
        step = 2
        hidden = -1
        while True:
            j = anchor + step
            if j >= n - 1:
                j = n - 1
            if _segment_free_cells(free, ax, ay, points[j, 0], points[j, 1]):
                best = j
                if j == n - 1:
                    break
                step *= 2
            else:
                hidden = j
                break
        if hidden > 0:
            lo = best
            hi = hidden
            while hi - lo > 1:
                mid = (lo + hi) // 2
                if _segment_free_cells(free, ax, ay, points[mid, 0], points[mid, 1]):
                    lo = mid
                else:
                    hi = mid
            best = lo
            j = hidden + 1
            while j < n and j <= hidden + patience:
                if _segment_free_cells(free, ax, ay, points[j, 0], points[j, 1]):
                    best = j
                j += 1
        keep[count] = best
        count += 1
        anchor = best
    return keep[:count].copy()


def to_cell_coords(points_cm: np.ndarray, map_prior: Mapping[str, Any]) -> np.ndarray:
    """Points ``(N, 2)`` in cm ``(x, y)`` to continuous cell coordinates ``(col, row)``."""
    origin = np.asarray(map_prior["origin_cm"], dtype=np.float64)
    resolution = float(map_prior["resolution_cm"])
    return np.ascontiguousarray((np.asarray(points_cm, dtype=np.float64) - origin) / resolution)


def segment_is_free(
    free: np.ndarray, a_cm: np.ndarray, b_cm: np.ndarray, map_prior: Mapping[str, Any]
) -> bool:
    """Whether the straight segment ``a -> b`` (cm) crosses only free cells of ``free``."""
    cells = to_cell_coords(np.array([a_cm, b_cm], dtype=np.float64), map_prior)
    return bool(_segment_free_cells(free, cells[0, 0], cells[0, 1], cells[1, 0], cells[1, 1]))


def segments_free(
    free: np.ndarray, starts_cm: np.ndarray, ends_cm: np.ndarray, map_prior: Mapping[str, Any]
) -> np.ndarray:
    """Vectorised :func:`segment_is_free` over ``(N, 2)`` start and end points: ``(N,)`` bool."""
    starts = to_cell_coords(np.reshape(starts_cm, (-1, 2)), map_prior)
    ends = to_cell_coords(np.reshape(ends_cm, (-1, 2)), map_prior)
    return _segments_free_kernel(np.ascontiguousarray(free, dtype=np.bool_), starts, ends)


def shortcut_path(
    path_cm: np.ndarray,
    free: np.ndarray,
    map_prior: Mapping[str, Any],
    patience: int = 8,
) -> np.ndarray:
    """Greedy line-of-sight shortcutting of a polyline on the grid ``free``.

    Args:
        path_cm: ``(N, 2)`` points in cm, consecutive points joined by free segments (e.g.
            the cell centres of a grid path from :func:`dpf_gym.planning.shortest_path`).
        free: bool grid (True = passable) on which every output segment is free.
        map_prior: gives ``resolution_cm`` and ``origin_cm``.
        patience: how many points past the first hidden one are still tried.

    Returns:
        ``(M, 2)`` float64 points, a subset of the input in order, first and last kept.
    """
    points = np.asarray(path_cm, dtype=np.float64).reshape(-1, 2)
    if len(points) <= 2:
        return points.copy()
    cells = to_cell_coords(points, map_prior)
    keep = _shortcut_kernel(np.ascontiguousarray(free, dtype=np.bool_), cells, int(patience))
    return points[keep]


def taut_path(
    path_cm: np.ndarray,
    free: np.ndarray,
    map_prior: Mapping[str, Any],
    spacing_cm: float | None = None,
    max_passes: int = 4,
    tolerance_cm: float = 0.1,
) -> np.ndarray:
    """Pull a shortcut polyline taut: resample it, shortcut again, repeat.

    :func:`shortcut_path` keeps a subset of the input's points, so its result depends on
    which grid path it was given: two grid paths of equal octile cost through the same gap
    can shortcut to polylines of different shape (one bending early, at a point of its own
    grid path, where the other runs straight past the corner). Resampling the polyline every
    ``spacing_cm`` (default: one cell) and shortcutting it again lets an anchor see points
    in the middle of later segments; each pass is never longer than the one before and every
    segment stays free on ``free``. Passes stop after ``max_passes`` or when one shortens the
    path by less than ``tolerance_cm``. The first and last points are kept.
    """
    points = np.asarray(path_cm, dtype=np.float64).reshape(-1, 2)
    if len(points) <= 2 or max_passes <= 0:
        return points.copy()
    spacing = float(map_prior["resolution_cm"]) if spacing_cm is None else float(spacing_cm)
    if not spacing > 0:
        raise ValueError(f"spacing_cm={spacing_cm!r} must be > 0")
    length = polyline_length(points)
    for _ in range(int(max_passes)):
        candidate = shortcut_path(resample_polyline(points, spacing), free, map_prior)
        shorter = polyline_length(candidate)
        if shorter > length - 1e-9:
            break
        points, gain, length = candidate, length - shorter, shorter
        if gain < tolerance_cm:
            break
    return points


def polyline_length(points_cm: np.ndarray) -> float:
    """Summed Euclidean length of a polyline ``(N, 2)``."""
    points = np.asarray(points_cm, dtype=np.float64).reshape(-1, 2)
    if len(points) < 2:
        return 0.0
    return float(np.sum(np.hypot(*np.diff(points, axis=0).T)))


def resample_polyline(points_cm: np.ndarray, spacing_cm: float) -> np.ndarray:
    """Points along a polyline at most ``spacing_cm`` apart (vertices kept), ``(M, 2)``."""
    points = np.ascontiguousarray(np.reshape(points_cm, (-1, 2)), dtype=np.float64)
    if not (math.isfinite(spacing_cm) and spacing_cm > 0):
        raise ValueError(f"spacing_cm={spacing_cm!r} must be a finite number > 0")
    if len(points) < 2:
        return points.copy()
    if not np.isfinite(points).all():
        raise ValueError("resample_polyline: the polyline has a NaN or infinite coordinate")
    return _resample_kernel(points, float(spacing_cm))


@njit(cache=True, nogil=True)
def _resample_kernel(points: np.ndarray, spacing: float) -> np.ndarray:
    """:func:`resample_polyline`'s loop, compiled: it runs on every candidate in every
    taut pass and path-net build (on the 600x600 map about 4 ms of Python per reset).
    Segment ``a -> b`` gets ``n = max(ceil(|b - a| / spacing), 1)`` points
    ``a + (k * (1 / n)) * (b - a)``, ``k < n`` (``np.linspace(0, 1, n, endpoint=False)``'s
    arithmetic), then the last vertex."""
    m = points.shape[0]
    counts = np.empty(m - 1, np.int64)
    total = 1
    for i in range(m - 1):
        length = math.hypot(points[i + 1, 0] - points[i, 0], points[i + 1, 1] - points[i, 1])
        counts[i] = max(int(math.ceil(length / spacing)), 1)
        total += counts[i]
    out = np.empty((total, 2))
    row = 0
    for i in range(m - 1):
        n = counts[i]
        step = 1.0 / n
        ax = points[i, 0]
        ay = points[i, 1]
        dx = points[i + 1, 0] - ax
        dy = points[i + 1, 1] - ay
        for k in range(n):
            t = k * step + 0.0
            out[row, 0] = ax + t * dx
            out[row, 1] = ay + t * dy
            row += 1
    out[row, 0] = points[m - 1, 0]
    out[row, 1] = points[m - 1, 1]
    return out
