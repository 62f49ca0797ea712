"""Candidate paths (shortest + diverse alternatives) and the path-net that connects them.

Technique: **via-node alternatives** (the "via-node"/"plateau" family of Abraham, Delling,
Goldberg and Werneck, *Alternative routes in road networks*, 2010/2013; the choice-routing
idea of Cambridge Vehicle Information Technology), adapted to an 8-connected grid. Two
Dijkstra fields are computed once on the inflated static grid, ``f`` from the start and
``b`` from the goal (:func:`dpf_gym.planning.search.distance_field`). For any free cell
``v`` the best path constrained to pass through ``v`` costs ``f(v) + b(v)`` and is read off
both fields by descent (no further search). Why this technique: after the two fields, every
alternative costs one descent (microseconds) rather than one search per alternative as
in the penalty method, and the fields give the exact cost of every via path up front, so the
stretch bound is checked before any path is built. Candidates are taken in increasing
``f(v) + b(v)`` over a lattice of cells ``via_spacing_cm`` apart and a via path is accepted
when it passes all of:

1. **bounded stretch**: ``f(v) + b(v) <= max_stretch * D`` (``D`` the shortest cost), and
   the smoothed path's length is at most ``max_stretch`` times the smoothed shortest's;
2. **local optimality** (Abraham et al.'s T-test, approximated): take the points
   ``local_window_cm`` before and after ``v`` along the via path; if they see each other on
   the grid and the path between them is more than ``1 + local_slack`` times longer than
   the straight segment, the path has a removable kink at ``v`` (a detour to ``v`` and back,
   not a route) and is rejected;
3. **bounded overlap** with every path already accepted: the fraction of either path's
   length that runs within ``tube_cm`` of the other (:func:`path_overlap`) is at most
   ``max_overlap``.

Vias within ``tube_cm`` of an accepted path, or of a path just rejected for overlap, are
skipped without tracing (they would give the same route). Every accepted path is smoothed by
line-of-sight shortcutting on the same grid (:func:`dpf_gym.planning.smoothing.shortcut_path`)
before the length and overlap tests, so all candidates are collision-free polylines on the
inflated grid and the tests measure what the robot drives.

The **path-net** (:func:`build_path_net`) adds connection links between candidates: from
points every ``link_spacing_cm`` along each path, a straight segment to the nearest point
of each other path, kept when it is between ``tube_cm / 2`` and ``max_link_cm`` long and
free on the grid. A robot on one path can take a link to another mid-route.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit

from dpf_gym.planning.overlap import _length, _shared_fraction, path_overlap, polyline_distances
from dpf_gym.planning.path_net import PathNet, build_path_net
from dpf_gym.planning.search import _as_cell, distance_field
from dpf_gym.planning.search_kernels import descend_into
from dpf_gym.planning.smoothing import _segment_free_cells, _shortcut_kernel, polyline_length

__all__ = [
    "CandidateSet",
    "PathNet",
    "candidate_paths",
    "build_path_net",
    "path_overlap",
    "polyline_distances",
]

_SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class CandidateSet:
    """The candidate paths of one start-goal query.

    Attributes:
        paths_cm: smoothed polylines ``(N_i, 2)`` in cm, the shortest first, then the
            alternatives in increasing cost.
        grid_costs_cm: the grid cost of each (``f(v) + b(v)`` times the resolution).
        lengths_cm: the smoothed length of each.
        via_cells: ``(K + 1, 2)`` the via cell ``(row, col)`` of each (``(-1, -1)`` for the
            shortest).
        nodes_expanded: cells closed by the two Dijkstra fields.
        forward_field, backward_field: ``f`` (from the start) and ``b`` (to the goal).
    """

    paths_cm: tuple[np.ndarray, ...]
    grid_costs_cm: np.ndarray
    lengths_cm: np.ndarray
    via_cells: np.ndarray
    nodes_expanded: int
    forward_field: np.ndarray = field(repr=False)
    backward_field: np.ndarray = field(repr=False)


# --------------------------------------------------------------------------- kernels


#: stand-in for "no extra cost" in the shared descent kernel
_NO_EXTRA = np.zeros((1, 1))


@njit(cache=True, nogil=True)
def _descend(field: np.ndarray, free: np.ndarray, r: int, c: int, out: np.ndarray) -> int:
    """Greedy descent of a cost-to-go field from ``(r, c)`` to its zero; cells into ``out``.

    Returns the number of cells written (0 if the descent fails). The planning core's
    kernel, on a buffer reused across the many via-node descents.
    """
    count, status = descend_into(field, free, r, c, _NO_EXTRA, False, out)
    return count if status == 0 else 0


@njit(cache=True, nogil=True)
def _via_path(
    forward: np.ndarray,
    backward: np.ndarray,
    free: np.ndarray,
    via_r: int,
    via_c: int,
    window_cells: float,
    slack: float,
    buffer: np.ndarray,
):
    """The via path start -> v -> goal as cells, and whether it passes the local T-test.

    Returns ``(path, via_index, locally_optimal)``; an empty path if a descent failed.
    """
    n_f = _descend(forward, free, via_r, via_c, buffer)
    if n_f == 0:
        return np.empty((0, 2), np.int64), 0, False
    head = buffer[:n_f].copy()
    n_b = _descend(backward, free, via_r, via_c, buffer)
    if n_b == 0:
        return np.empty((0, 2), np.int64), 0, False
    n = n_f + n_b - 1
    path = np.empty((n, 2), np.int64)
    for i in range(n_f):
        path[i, 0] = head[n_f - 1 - i, 0]
        path[i, 1] = head[n_f - 1 - i, 1]
    for i in range(1, n_b):
        path[n_f - 1 + i, 0] = buffer[i, 0]
        path[n_f - 1 + i, 1] = buffer[i, 1]
    via = n_f - 1
    # T-test: walk window_cells of arc back and forth from the via.
    arc = 0.0
    lo = via
    while lo > 0 and arc < window_cells:
        dr = abs(path[lo, 0] - path[lo - 1, 0])
        dc = abs(path[lo, 1] - path[lo - 1, 1])
        arc += _SQRT2 if dr + dc == 2 else 1.0
        lo -= 1
    arc_back = arc
    arc = 0.0
    hi = via
    while hi < n - 1 and arc < window_cells:
        dr = abs(path[hi, 0] - path[hi + 1, 0])
        dc = abs(path[hi, 1] - path[hi + 1, 1])
        arc += _SQRT2 if dr + dc == 2 else 1.0
        hi += 1
    local = arc_back + arc
    chord = math.hypot(path[hi, 0] - path[lo, 0], path[hi, 1] - path[lo, 1])
    ok = True
    if local > (1.0 + slack) * chord * 1.0 + 1e-9:
        # (grid lengths over-estimate Euclidean ones by up to 8%; compare against the
        # octile length of the chord so that a straight grid run never fails)
        dr = abs(path[hi, 0] - path[lo, 0])
        dc = abs(path[hi, 1] - path[lo, 1])
        octile = max(dr, dc) + (_SQRT2 - 1.0) * min(dr, dc)
        if local > (1.0 + slack) * octile + 1e-9:
            if _segment_free_cells(
                free,
                path[lo, 1] + 0.5,
                path[lo, 0] + 0.5,
                path[hi, 1] + 0.5,
                path[hi, 0] + 0.5,
            ):
                ok = False
    return path, via, ok


@njit(cache=True, nogil=True, inline="always")
def _consume_point(
    alive: np.ndarray, row: float, col: float, step: int, offset: int, tube_cells: float
) -> None:
    """Mark dead the via lattice points within ``tube_cells`` of the point ``(row, col)``.

    Lattice point ``(i, j)`` is the cell ``(offset + i * step, offset + j * step)``.
    """
    n_i, n_j = alive.shape
    t2 = tube_cells * tube_cells
    i_lo = max(int(math.ceil((row - tube_cells - offset) / step)), 0)
    i_hi = min(int(math.floor((row + tube_cells - offset) / step)), n_i - 1)
    j_lo = max(int(math.ceil((col - tube_cells - offset) / step)), 0)
    j_hi = min(int(math.floor((col + tube_cells - offset) / step)), n_j - 1)
    for i in range(i_lo, i_hi + 1):
        dr = offset + i * step - row
        for j in range(j_lo, j_hi + 1):
            dc = offset + j * step - col
            if dr * dr + dc * dc <= t2:
                alive[i, j] = False


@njit(cache=True, nogil=True)
def _consume_cells(
    alive: np.ndarray, cells: np.ndarray, step: int, offset: int, tube_cells: float
) -> None:
    # every third cell: consumption is a pruning heuristic, a cell more or less is immaterial
    n = cells.shape[0]
    for k in range(0, n + 2, 3):
        m = min(k, n - 1)
        _consume_point(alive, float(cells[m, 0]), float(cells[m, 1]), step, offset, tube_cells)


@njit(cache=True, nogil=True)
def _consume_polyline(
    alive: np.ndarray, polyline_xy: np.ndarray, step: int, offset: int, tube_cells: float
) -> None:
    """As :func:`_consume_cells` along a polyline in cell coordinates ``(x, y)``."""
    for k in range(polyline_xy.shape[0] - 1):
        x0 = polyline_xy[k, 0] - 0.5
        y0 = polyline_xy[k, 1] - 0.5
        dx = polyline_xy[k + 1, 0] - 0.5 - x0
        dy = polyline_xy[k + 1, 1] - 0.5 - y0
        n = max(int(math.ceil(math.hypot(dx, dy) / 3.0)), 1)
        for m in range(n + 1):
            _consume_point(alive, y0 + dy * m / n, x0 + dx * m / n, step, offset, tube_cells)


@njit(cache=True, nogil=True)
def _smooth_grid_path(
    cells: np.ndarray, free: np.ndarray, start_xy: np.ndarray, goal_xy: np.ndarray
) -> np.ndarray:
    """Shortcut a cell path; returns the polyline in cell coordinates ``(x, y)``."""
    n = cells.shape[0]
    points = np.empty((n, 2))
    for k in range(n):
        points[k, 0] = cells[k, 1] + 0.5
        points[k, 1] = cells[k, 0] + 0.5
    points[0, 0] = start_xy[0]
    points[0, 1] = start_xy[1]
    points[n - 1, 0] = goal_xy[0]
    points[n - 1, 1] = goal_xy[1]
    keep = _shortcut_kernel(free, points, 8)
    out = np.empty((keep.shape[0], 2))
    for k in range(keep.shape[0]):
        out[k, 0] = points[keep[k], 0]
        out[k, 1] = points[keep[k], 1]
    return out


@njit(cache=True, nogil=True)
def _select_kernel(
    forward: np.ndarray,
    backward: np.ndarray,
    free: np.ndarray,
    start_rc: np.ndarray,
    start_xy: np.ndarray,
    goal_xy: np.ndarray,
    via_rows: np.ndarray,
    via_cols: np.ndarray,
    alive: np.ndarray,
    lattice_i: np.ndarray,
    lattice_j: np.ndarray,
    step: int,
    offset: int,
    n_alternatives: int,
    max_stretch: float,
    max_overlap: float,
    tube_cells: float,
    consume_cells: float,
    window_cells: float,
    slack: float,
    overlap_spacing: float,
    max_traces: int,
):
    """The via-node selection loop (module docstring), all in cell units.

    Returns ``(polylines, vias, traces)``: the accepted polylines in cell coordinates
    ``(x, y)``, shortest first, their via cells (``-1`` for the shortest) and the number of
    via paths built.
    """
    buffer = np.empty((free.shape[0] * free.shape[1], 2), np.int64)
    n_short = _descend(backward, free, start_rc[0], start_rc[1], buffer)
    shortest_cells = buffer[:n_short].copy()
    shortest = _smooth_grid_path(shortest_cells, free, start_xy, goal_xy)
    shortest_length = _length(shortest)
    polylines = [shortest]
    lengths = [shortest_length]
    via_out = [(-1, -1)]
    _consume_cells(alive, shortest_cells, step, offset, consume_cells)
    _consume_polyline(alive, shortest, step, offset, consume_cells)
    traces = 0
    for k in range(via_rows.shape[0]):
        if len(polylines) > n_alternatives or traces >= max_traces:
            break
        i = lattice_i[k]
        j = lattice_j[k]
        if not alive[i, j]:
            continue
        alive[i, j] = False
        traces += 1
        cells, _via, local_ok = _via_path(
            forward, backward, free, via_rows[k], via_cols[k], window_cells, slack, buffer
        )
        if cells.shape[0] == 0 or not local_ok:
            continue
        polyline = _smooth_grid_path(cells, free, start_xy, goal_xy)
        length = _length(polyline)
        if length > max_stretch * shortest_length:
            continue
        distinct = True
        for other in polylines:
            if (
                _shared_fraction(polyline, other, tube_cells, overlap_spacing, max_overlap)
                > max_overlap
                or _shared_fraction(other, polyline, tube_cells, overlap_spacing, max_overlap)
                > max_overlap
            ):
                distinct = False
                break
        _consume_cells(alive, cells, step, offset, consume_cells)
        _consume_polyline(alive, polyline, step, offset, consume_cells)
        if not distinct:
            continue
        polylines.append(polyline)
        lengths.append(length)
        via_out.append((via_rows[k], via_cols[k]))
    return polylines, via_out, traces


# --------------------------------------------------------------------------- public API


def _two_fields(
    free: np.ndarray, start: tuple[int, int], goal: tuple[int, int]
) -> tuple[np.ndarray, int, np.ndarray, int]:
    """The forward and backward fields, side by side: the field kernel releases the GIL, so
    on two cores the pair takes about the time of one. Each field is what it would be
    alone (the searches share nothing)."""
    out: dict[str, Any] = {}

    def forward() -> None:
        try:
            out["forward"] = distance_field(free, start, return_expanded=True)
        except BaseException as error:  # re-raised in the caller's thread
            out["error"] = error

    thread = threading.Thread(target=forward, name="dpf-forward-field", daemon=True)
    thread.start()
    try:
        backward, n_backward = distance_field(free, goal, return_expanded=True)
    finally:
        thread.join()
    if "error" in out:
        raise out["error"]
    forward_field, n_forward = out["forward"]
    return forward_field, n_forward, backward, n_backward


def candidate_paths(
    free: np.ndarray,
    start: Sequence[int],
    goal: Sequence[int],
    map_prior: Mapping[str, Any],
    n_alternatives: int = 5,
    max_stretch: float = 1.3,
    max_overlap: float = 0.5,
    tube_cm: float = 10.0,
    consume_cm: float | None = 20.0,
    via_spacing_cm: float = 15.0,
    local_window_cm: float = 30.0,
    local_window_fraction: float = 0.2,
    local_slack: float = 0.05,
    start_cm: np.ndarray | None = None,
    goal_cm: np.ndarray | None = None,
    max_traces: int = 400,
) -> CandidateSet:
    """The shortest path and up to ``n_alternatives`` diverse alternatives (module docstring).

    Args:
        free: bool grid (True = passable): the static map inflated by the robot radius and
            any safety margin.
        start, goal: ``(row, col)`` cells (free).
        map_prior: gives ``resolution_cm`` and ``origin_cm``.
        n_alternatives: the most alternatives to return besides the shortest.
        max_stretch: bound on an alternative's cost and length relative to the shortest.
        max_overlap: bound on :func:`path_overlap` between any two candidates.
        tube_cm: width within which two paths count as overlapping.
        consume_cm: vias within this distance of a path already built are skipped
            (default ``tube_cm``).
        via_spacing_cm: spacing of the lattice of via candidates.
        local_window_cm: least half-width of the local-optimality test around the via.
        local_window_fraction: the half-width as a fraction of the shortest cost, when
            larger (Abraham et al. use a fraction of the shortest distance).
        local_slack: the T-test tolerance (relative).
        start_cm, goal_cm: exact end points (default: the cell centres).
        max_traces: cap on the via paths built (bounds the worst-case time).

    Raises:
        ValueError: the goal is unreachable from the start, or a bad argument.
    """
    _check_bounds(n_alternatives, max_stretch, max_overlap)
    query = _Query.solve(free, start, goal, map_prior, start_cm, goal_cm)
    polylines, via_list = _select(
        query,
        n_alternatives,
        max_stretch,
        max_overlap,
        tube_cm,
        consume_cm,
        via_spacing_cm,
        local_window_cm,
        local_window_fraction,
        local_slack,
        max_traces,
    )
    return _candidate_set(polylines, via_list, query)


@dataclass(frozen=True)
class _Query:
    """One start-goal query on the grid, with its two Dijkstra fields."""

    free: np.ndarray
    start: tuple[int, int]
    goal: tuple[int, int]
    #: the exact end points in (fractional) cells
    start_cells: np.ndarray
    goal_cells: np.ndarray
    origin: np.ndarray
    resolution: float
    forward: np.ndarray
    backward: np.ndarray
    nodes_expanded: int
    shortest_cost: float

    @classmethod
    def solve(
        cls,
        free: np.ndarray,
        start: Sequence[int],
        goal: Sequence[int],
        map_prior: Mapping[str, Any],
        start_cm: np.ndarray | None,
        goal_cm: np.ndarray | None,
    ) -> _Query:
        """Check the cells and compute both fields; ValueError if the goal is unreachable."""
        free = np.ascontiguousarray(free, dtype=np.bool_)
        resolution = float(map_prior["resolution_cm"])
        origin = np.asarray(map_prior["origin_cm"], dtype=np.float64)
        start = _as_cell("start", start, free)
        goal = _as_cell("goal", goal, free)
        centre = lambda rc: origin + (np.array([rc[1], rc[0]], dtype=np.float64) + 0.5) * resolution  # noqa: E731
        start_xy = centre(start) if start_cm is None else np.asarray(start_cm, dtype=np.float64)
        goal_xy = centre(goal) if goal_cm is None else np.asarray(goal_cm, dtype=np.float64)
        forward, n_forward, backward, n_backward = _two_fields(free, start, goal)
        shortest_cost = float(backward[start])
        if not math.isfinite(shortest_cost):
            raise ValueError(f"goal {goal} is unreachable from start {start} on the grid")
        to_cells = lambda xy: (np.asarray(xy, dtype=np.float64) - origin) / resolution  # noqa: E731
        return cls(
            free, start, goal, to_cells(start_xy), to_cells(goal_xy), origin, resolution,
            forward, backward, int(n_forward + n_backward), shortest_cost,
        )  # fmt: skip


def _select(
    query: _Query,
    n_alternatives: int,
    max_stretch: float,
    max_overlap: float,
    tube_cm: float,
    consume_cm: float | None,
    via_spacing_cm: float,
    local_window_cm: float,
    local_window_fraction: float,
    local_slack: float,
    max_traces: int,
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The selection kernel over the via lattice (in increasing via cost): the accepted
    polylines in cells and their via cells."""
    resolution = query.resolution
    shortest_cost = query.shortest_cost
    step = max(int(round(via_spacing_cm / resolution)), 1)
    offset = step // 2
    rows, cols, ok, lattice_i, lattice_j = _via_lattice(
        query.forward, query.backward, step, offset, max_stretch * shortest_cost
    )
    polylines, via_list, _traces = _select_kernel(
        query.forward,
        query.backward,
        query.free,
        np.array(query.start, dtype=np.int64),
        query.start_cells,
        query.goal_cells,
        np.ascontiguousarray(rows[lattice_i]),
        np.ascontiguousarray(cols[lattice_j]),
        ok.copy(),
        lattice_i,
        lattice_j,
        step,
        offset,
        int(n_alternatives),
        float(max_stretch),
        float(max_overlap),
        tube_cm / resolution,
        (tube_cm if consume_cm is None else consume_cm) / resolution,
        max(local_window_cm / resolution, local_window_fraction * shortest_cost),
        float(local_slack),
        max(1.0, 1.0 / resolution),
        int(max_traces),
    )
    return polylines, via_list


def _check_bounds(n_alternatives: int, max_stretch: float, max_overlap: float) -> None:
    if n_alternatives < 0:
        raise ValueError(f"n_alternatives={n_alternatives!r} must be >= 0")
    if max_stretch < 1.0:
        raise ValueError(f"max_stretch={max_stretch!r} must be >= 1")
    if not 0.0 <= max_overlap <= 1.0:
        raise ValueError(f"max_overlap={max_overlap!r} must be in [0, 1]")


def _via_lattice(
    forward: np.ndarray, backward: np.ndarray, step: int, offset: int, max_cost: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The lattice of via candidates, ``step`` cells apart from ``offset``: its rows and
    columns, which of its cells are within ``max_cost`` (via cost ``f + b``), and the
    lattice indices of those, in increasing via cost."""
    rows = np.arange(offset, forward.shape[0], step)
    cols = np.arange(offset, forward.shape[1], step)
    total = forward[np.ix_(rows, cols)] + backward[np.ix_(rows, cols)]
    ok = np.isfinite(total) & (total <= max_cost)
    lattice_i, lattice_j = np.nonzero(ok)
    order = np.argsort(total[lattice_i, lattice_j], kind="stable")
    lattice_i = np.ascontiguousarray(lattice_i[order])
    lattice_j = np.ascontiguousarray(lattice_j[order])
    return rows, cols, ok, lattice_i, lattice_j


def _candidate_set(
    polylines: Sequence[np.ndarray], via_list: Sequence[np.ndarray], query: _Query
) -> CandidateSet:
    """The selected paths (in cells) as a :class:`CandidateSet` in cm."""
    origin, resolution = query.origin, query.resolution
    forward, backward = query.forward, query.backward
    paths = [origin + np.asarray(p) * resolution for p in polylines]
    vias = [tuple(v) for v in via_list]
    lengths = [polyline_length(p) for p in paths]
    costs = [
        query.shortest_cost * resolution
        if v[0] < 0
        else (forward[v[0], v[1]] + backward[v[0], v[1]]) * resolution
        for v in vias
    ]
    return CandidateSet(
        paths_cm=tuple(paths),
        grid_costs_cm=np.array(costs),
        lengths_cm=np.array(lengths),
        via_cells=np.array(vias, dtype=np.int64).reshape(-1, 2),
        nodes_expanded=query.nodes_expanded,
        forward_field=forward,
        backward_field=backward,
    )
