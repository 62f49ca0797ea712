"""Grid search: A*, Dijkstra and the Dijkstra distance field, on one numba kernel.

Move model (the MovingAI octile rules, see ``shared/benchmarks/movingai/SOURCES.md``):

* 8-connected moves on a ``[row, col]`` grid whose ``free`` cells (True) are passable.
* A straight move costs 1, a diagonal move costs ``sqrt(2)``.
* No corner cutting: a diagonal move ``(r, c) -> (r + dr, c + dc)`` is legal only if the target
  and both orthogonal neighbours ``(r + dr, c)`` and ``(r, c + dc)`` are free.

Extra cost (optional, the hook for potential fields): with ``extra_cost`` (a non-negative
float array of the grid's shape), the move ``u -> v`` costs ``step_len(u, v) * (1 +
extra_cost[v])``: the penalty of the cell entered, scaled by the step length. The start's own
penalty is never paid; the goal's is. Without ``extra_cost`` a cost is the octile path length.

Dijkstra is A* with a zero heuristic: both run one kernel
(:mod:`~dpf_gym.planning.search_kernels`). A* uses the octile
distance to the goal, which is admissible and consistent for these moves, and stays so with
``extra_cost >= 0`` (moves only get dearer). A cell is final when popped (closed); the search
stops when the goal is popped. ``nodes_expanded`` counts the closed cells, the goal included,
so a start equal to the goal expands 1 cell.

Tie-breaking (deterministic): the open list is a binary heap keyed on ``f = g + h``; among
equal ``f`` the larger ``g`` pops first (the cell nearer the goal, so on open ground A*
closes little more than the path itself). For A*, ``f`` values within a relative 1e-12 count
as equal, because cells on equally short paths get ``f`` values that differ only in the last
bits; costs are therefore optimal up to that relative rounding. Dijkstra (``f == g``) keeps
the exact order and the rule is void. Cells still tied pop in the heap's fixed sift order, and
neighbours are generated in the fixed ``(drow, dcol)`` order (-1,0), (+1,0), (0,-1), (0,+1),
then the diagonals (-1,-1), (-1,+1), (+1,-1), (+1,+1), so the same inputs always give the
same path and the same expansion count.

The distance field without extra cost has only two move costs, so it runs a heap-free
Dijkstra (``_two_queue_field``: one FIFO queue per move cost, each sorted by
construction), which computes bitwise the same field and expansion count as the heap search
in linear time, about 5x faster on a 600x600 grid.

Implementation: the grid is copied once into a flat ``uint8`` state array with a blocked
one-cell border, so the inner loop uses precomputed neighbour offsets and no bounds checks.
The open list is an indexed binary heap (decrease-key, at most one entry per cell) held in
flat ``float64``/``int32`` arrays. Kernels are compiled with ``cache=True``, so a second
process loads the machine code from ``__pycache__`` instead of recompiling.
"""

from __future__ import annotations

import operator
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from dpf_gym import grid as _grid
from dpf_gym.planning.search_kernels import (
    _SQRT2,
    _descend_kernel,
    _distance_field_kernel,
    _shortest_path_kernel,
)
from dpf_gym.planning.search_kernels import descend_into as descend_into

__all__ = [
    "PathResult",
    "shortest_path",
    "distance_field",
    "path_from_field",
    "path_to_cm",
    "path_length",
    "METHODS",
]

#: The search methods :func:`shortest_path` accepts.
METHODS: tuple[str, ...] = ("astar", "dijkstra")


@dataclass(frozen=True)
class PathResult:
    """The outcome of one :func:`shortest_path` query.

    Attributes:
        found: whether the goal is reachable from the start.
        path: ``(N, 2)`` int64 cells ``(row, col)`` from start to goal inclusive; shape
            ``(0, 2)`` when not found.
        cost: the path's cost (its octile length without ``extra_cost``); ``inf`` when not
            found.
        nodes_expanded: cells popped off the open list and closed, the goal included (the
            paper's "Cost (node)").
        method: ``"astar"`` or ``"dijkstra"``.
    """

    found: bool
    path: np.ndarray
    cost: float
    nodes_expanded: int
    method: str


# --------------------------------------------------------------------------- validation


def _as_free(free: Any) -> np.ndarray:
    """``free`` as a C-contiguous 2-D bool array, or ValueError."""
    try:
        array = np.asarray(free)
    except Exception as error:  # ragged lists and the like
        raise ValueError(f"free must be a 2-D bool array (True = passable): {error}") from None
    if array.ndim != 2:
        raise ValueError(
            f"free must be a 2-D bool array (True = passable); got {array.ndim} dimensions "
            f"with shape {array.shape}"
        )
    if (array.shape[0] + 2) * (array.shape[1] + 2) >= 2**31:
        raise ValueError(f"free has shape {array.shape}: grids past 2**31 cells are not supported")
    if array.dtype == np.bool_:
        return np.ascontiguousarray(array)
    if array.dtype.kind in "iuf":
        if np.all((array == 0) | (array == 1)):
            return np.ascontiguousarray(array != 0)
        raise ValueError(
            "free must be a 2-D bool array (True = passable); a numeric array is accepted "
            f"only if it holds 0 and 1, got dtype {array.dtype} with other values"
        )
    raise ValueError(
        f"free must be a 2-D bool array (True = passable); got dtype {array.dtype}, which "
        "does not convert to bool"
    )


def _as_cell(name: str, cell: Any, free: np.ndarray) -> tuple[int, int]:
    """Validate an endpoint ``(row, col)``: integers, inside the grid, on a free cell."""
    shape = free.shape
    try:
        if len(cell) != 2:
            raise TypeError
        row, col = operator.index(cell[0]), operator.index(cell[1])
    except TypeError:
        raise ValueError(
            f"{name} must be a (row, col) pair of integers, got {cell!r} (grid shape {shape})"
        ) from None
    if not (0 <= row < shape[0] and 0 <= col < shape[1]):
        raise ValueError(
            f"{name} {(row, col)} is outside the grid of shape {shape} "
            f"(rows 0..{shape[0] - 1}, cols 0..{shape[1] - 1})"
        )
    if not free[row, col]:
        raise ValueError(
            f"{name} {(row, col)} is a blocked cell of the grid of shape {shape}; "
            "choose a free cell (free[row, col] must be True)"
        )
    return row, col


def _as_extra(extra_cost: Any, shape: tuple[int, ...]) -> tuple[np.ndarray, bool]:
    """``extra_cost`` as C-contiguous float64 of ``shape`` (or an empty placeholder)."""
    if extra_cost is None:
        return np.zeros((0, 0), np.float64), False
    try:
        extra = np.ascontiguousarray(extra_cost, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"extra_cost must be a float array: {error}") from None
    if extra.shape != shape:
        raise ValueError(f"extra_cost must have the grid's shape {shape}, got shape {extra.shape}")
    if np.isnan(extra).any():
        raise ValueError("extra_cost contains NaN; every entry must be a number >= 0")
    if (extra < 0).any():
        raise ValueError(
            f"extra_cost must be >= 0 everywhere (got minimum {extra.min()!r}); a negative "
            "penalty would break Dijkstra's and A*'s optimality"
        )
    return extra, True


# --------------------------------------------------------------------------- public API


def shortest_path(
    free: np.ndarray,
    start: Sequence[int],
    goal: Sequence[int],
    method: Literal["astar", "dijkstra"] = "astar",
    extra_cost: np.ndarray | None = None,
) -> PathResult:
    """Optimal 8-connected path from ``start`` to ``goal`` (no corner cutting).

    Args:
        free: 2-D bool grid, True = passable (``[row, col]``).
        start: ``(row, col)`` of the start cell.
        goal: ``(row, col)`` of the goal cell.
        method: ``"astar"`` (octile heuristic) or ``"dijkstra"`` (zero heuristic). Both
            return an optimal cost; A* closes no more cells than Dijkstra.
        extra_cost: optional non-negative float array of the grid's shape; the move
            ``u -> v`` then costs ``step_len * (1 + extra_cost[v])``.

    Returns:
        A :class:`PathResult`; ``found=False`` with ``cost=inf`` and an empty path when the
        goal is unreachable.

    Raises:
        ValueError: ``free`` is not a 2-D bool-convertible array; ``start`` or ``goal`` is
            outside the grid or on a blocked cell; ``extra_cost`` has the wrong shape or
            holds negative or NaN values; ``method`` is unknown.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    free_array = _as_free(free)
    start_rc = _as_cell("start", start, free_array)
    goal_rc = _as_cell("goal", goal, free_array)
    extra, has_extra = _as_extra(extra_cost, free_array.shape)
    path, cost, expanded = _shortest_path_kernel(
        free_array, *start_rc, *goal_rc, method == "astar", extra, has_extra
    )
    cost = float(cost)
    return PathResult(
        found=bool(np.isfinite(cost)),
        path=path,
        cost=cost,
        nodes_expanded=int(expanded),
        method=method,
    )


def distance_field(
    free: np.ndarray,
    goal: Sequence[int],
    extra_cost: np.ndarray | None = None,
    return_expanded: bool = False,
) -> np.ndarray | tuple[np.ndarray, int]:
    """Cost-to-go of every cell to ``goal``: one full Dijkstra search from the goal.

    ``field[r, c]`` is the cost of the optimal path ``(r, c) -> goal`` under the same moves
    and cost model as :func:`shortest_path` (so ``field[start] ==
    shortest_path(free, start, goal, extra_cost=extra_cost).cost``); ``inf`` on blocked and
    unreachable cells, 0 at the goal. With ``extra_cost`` the search runs over reversed
    moves, so the asymmetric penalty (paid on entering a cell) is still honoured.

    Args:
        free: 2-D bool grid, True = passable.
        goal: ``(row, col)`` of the goal cell.
        extra_cost: optional non-negative penalty, as in :func:`shortest_path`.
        return_expanded: also return the number of cells closed (the reachable cells).

    Returns:
        The float64 field of ``free``'s shape, or ``(field, nodes_expanded)``.

    Raises:
        ValueError: as :func:`shortest_path`, for ``free``, ``goal`` and ``extra_cost``.
    """
    free_array = _as_free(free)
    goal_rc = _as_cell("goal", goal, free_array)
    extra, has_extra = _as_extra(extra_cost, free_array.shape)
    field, expanded = _distance_field_kernel(free_array, *goal_rc, extra, has_extra)
    if return_expanded:
        return field, int(expanded)
    return field


def path_from_field(
    field: np.ndarray,
    free: np.ndarray,
    start: Sequence[int],
    extra_cost: np.ndarray | None = None,
) -> np.ndarray:
    """Descend a cost-to-go field from ``start`` to its zero (the goal).

    Each step moves to the legal neighbour (8 moves, no corner cutting) minimising
    ``move_cost + field[neighbour]``, which for a field from :func:`distance_field` is an
    optimal next step. Ties go to the first neighbour in the ``(drow, dcol)`` order (-1,0),
    (+1,0), (0,-1), (0,+1), (-1,-1), (-1,+1), (+1,-1), (+1,+1), so the path is
    deterministic.

    Args:
        field: float cost-to-go array of ``free``'s shape (e.g. from :func:`distance_field`).
        free: 2-D bool grid the field was computed on.
        start: ``(row, col)`` start cell.
        extra_cost: the ``extra_cost`` the field was computed with, if any.

    Returns:
        ``(N, 2)`` int64 cells from ``start`` to the goal; shape ``(0, 2)`` if ``field[start]``
        is ``inf`` (goal unreachable).

    Raises:
        ValueError: bad ``free``/``start``/``extra_cost`` (as :func:`shortest_path`), a field
            of the wrong shape, or a field that cannot be descended to a zero (not a
            cost-to-go field of these moves).
    """
    free_array = _as_free(free)
    field_array = np.ascontiguousarray(field, dtype=np.float64)
    if field_array.shape != free_array.shape:
        raise ValueError(
            f"field must have the grid's shape {free_array.shape}, got {field_array.shape}"
        )
    start_rc = _as_cell("start", start, free_array)
    extra, has_extra = _as_extra(extra_cost, free_array.shape)
    path, status = _descend_kernel(field_array, free_array, *start_rc, extra, has_extra)
    if status == 2:
        raise ValueError(
            f"field cannot be descended from start {start_rc}: it stops at cell "
            f"{tuple(int(x) for x in path[-1])} with value {field_array[tuple(path[-1])]!r}, "
            "which has no strictly lower legal neighbour; pass a field from distance_field "
            "on the same grid (and the same extra_cost)"
        )
    return path


def path_to_cm(path_rc: np.ndarray, map_prior: Mapping[str, Any]) -> np.ndarray:
    """Cell centres ``(N, 2)`` in cm ``(x, y)`` of a path of cells ``(row, col)``."""
    path = np.asarray(path_rc)
    if path.ndim != 2 or path.shape[1] != 2:
        raise ValueError(f"path_rc must have shape (N, 2), got {path.shape}")
    return _grid.cells_to_cm(path, map_prior).reshape(-1, 2)


def path_length(path_rc: np.ndarray, resolution: float = 1.0) -> float:
    """Summed octile length of a path's steps, times ``resolution``.

    A step ``(dr, dc)`` has length ``max(|dr|, |dc|) + (sqrt(2) - 1) * min(|dr|, |dc|)``:
    1 or ``sqrt(2)`` for an 8-move, and the 8-connected grid length of a straight or
    diagonal run, so a path keeps its length when reduced to its turning points.

    Args:
        path_rc: ``(N, 2)`` cells ``(row, col)``; fewer than two cells have length 0.
        resolution: cell size (e.g. cm per cell).
    """
    path = np.asarray(path_rc, dtype=np.float64)
    if path.ndim != 2 or path.shape[1] != 2:
        raise ValueError(f"path_rc must have shape (N, 2), got {path.shape}")
    if len(path) < 2:
        return 0.0
    steps = np.abs(np.diff(path, axis=0))
    long_side = steps.max(axis=1)
    short_side = steps.min(axis=1)
    return float(np.sum(long_side + (_SQRT2 - 1.0) * short_side) * resolution)
