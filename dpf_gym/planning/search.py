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

Dijkstra is A* with a zero heuristic: both run :func:`_search_kernel`. A* uses the octile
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
Dijkstra (:func:`_two_queue_field`: one FIFO queue per move cost, each sorted by
construction), which computes bitwise the same field and expansion count as the heap search
in linear time, about 5x faster on a 600x600 grid.

Implementation: the grid is copied once into a flat ``uint8`` state array with a blocked
one-cell border, so the inner loop uses precomputed neighbour offsets and no bounds checks.
The open list is an indexed binary heap (decrease-key, at most one entry per cell) held in
flat ``float64``/``int32`` arrays. Kernels are compiled with ``cache=True``, so a second
process loads the machine code from ``__pycache__`` instead of recompiling.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numba import njit

from dpf_gym import grid as _grid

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

_SQRT2 = math.sqrt(2.0)
# Relative width of an A* f-tie (see _search_kernel); far below any real cost difference.
_TIE_REL = 1e-12

# Cell states in the kernel's flat array.
_UNSEEN = np.uint8(0)
_OPEN = np.uint8(1)
_CLOSED = np.uint8(2)
_BLOCKED = np.uint8(3)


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


# --------------------------------------------------------------------------- kernels


@njit(cache=True, nogil=True)
def _pad_state(free: np.ndarray) -> np.ndarray:
    """Flat uint8 state of the grid with a blocked border: 0 free, 3 blocked."""
    n_rows, n_cols = free.shape
    width = n_cols + 2
    state = np.full((n_rows + 2) * width, 3, np.uint8)
    for r in range(n_rows):
        base = (r + 1) * width + 1
        for c in range(n_cols):
            if free[r, c]:
                state[base + c] = 0
    return state


@njit(cache=True, nogil=True)
def _pad_values(values: np.ndarray, fill: float) -> np.ndarray:
    """Flat float64 copy of a 2-D array with a one-cell border of ``fill``."""
    n_rows, n_cols = values.shape
    width = n_cols + 2
    out = np.full((n_rows + 2) * width, fill, np.float64)
    for r in range(n_rows):
        base = (r + 1) * width + 1
        for c in range(n_cols):
            out[base + c] = values[r, c]
    return out


@njit(cache=True, nogil=True)
def _unpad(flat: np.ndarray, n_rows: int, n_cols: int) -> np.ndarray:
    width = n_cols + 2
    out = np.empty((n_rows, n_cols), np.float64)
    for r in range(n_rows):
        base = (r + 1) * width + 1
        for c in range(n_cols):
            out[r, c] = flat[base + c]
    return out


@njit(cache=True, nogil=True, inline="always")
def _pops_before(f_a: float, g_a: float, f_b: float, g_b: float, tie_rel: float) -> bool:
    """Heap order: smaller f first; f equal within ``tie_rel`` (relative): larger g first."""
    slack = tie_rel * f_b
    if f_a < f_b - slack:
        return True
    if f_a > f_b + slack:
        return False
    return g_a > g_b


@njit(cache=True, nogil=True)
def _search_kernel(
    free: np.ndarray,
    source_r: int,
    source_c: int,
    target_r: int,
    target_c: int,
    use_heuristic: bool,
    extra: np.ndarray,
    has_extra: bool,
    reverse: bool,
    want_parent: bool,
):
    """A* / Dijkstra from ``source`` on the padded grid.

    ``target_r < 0`` searches the whole component (the distance field). With ``reverse`` the
    move cost uses the penalty of the cell being expanded rather than the cell entered: a
    search from the goal over reversed moves, so ``dist`` is the cost-to-go of
    ``u -> ... -> goal`` under the forward cost model. Returns the padded ``dist`` and
    ``parent`` arrays and the number of closed cells.
    """
    n_rows, n_cols = free.shape
    width = n_cols + 2
    n_cells = (n_rows + 2) * width
    state = _pad_state(free)
    if has_extra:
        penalty = _pad_values(extra, 0.0)
    else:
        penalty = np.zeros(1, np.float64)
    dist = np.full(n_cells, np.inf, np.float64)
    parent = np.full(n_cells if want_parent else 1, -1, np.int32)

    # Neighbour tables: 4 orthogonal moves first, then 4 diagonals, each diagonal with the
    # two orthogonal cells that must be free (no corner cutting).
    offsets = np.array(
        [-width, width, -1, 1, -width - 1, -width + 1, width - 1, width + 1], np.int64
    )
    side_a = np.array([0, 0, 0, 0, -width, -width, width, width], np.int64)
    side_b = np.array([0, 0, 0, 0, -1, 1, -1, 1], np.int64)
    row_step = np.array([-1, 1, 0, 0, -1, -1, 1, 1], np.int64)
    step_len = np.array([1.0, 1.0, 1.0, 1.0, _SQRT2, _SQRT2, _SQRT2, _SQRT2], np.float64)

    # Indexed binary heap: heap_key = f, heap_g = g (tie-break), heap_node = cell;
    # heap_pos[cell] = slot while the cell is open.
    heap_key = np.empty(n_cells, np.float64)
    heap_g = np.empty(n_cells, np.float64)
    heap_node = np.empty(n_cells, np.int32)
    heap_pos = np.empty(n_cells, np.int32)
    size = 0

    source = (source_r + 1) * width + source_c + 1
    target = -1
    tr = 0
    tc = 0
    if target_r >= 0:
        tr = target_r + 1
        tc = target_c + 1
        target = tr * width + tc
    diag_extra = _SQRT2 - 2.0
    # A*'s f = g + h of cells on equally short paths differ in the last bits (g sums 1 and
    # sqrt(2) in different orders), so f values within _TIE_REL count as ties; Dijkstra
    # (f == g) keeps exact order.
    tie_rel = _TIE_REL if use_heuristic else 0.0

    dist[source] = 0.0
    h0 = 0.0
    if use_heuristic:
        dr = abs(source_r + 1 - tr)
        dc = abs(source_c + 1 - tc)
        h0 = dr + dc + diag_extra * min(dr, dc)
    heap_key[0] = h0
    heap_g[0] = 0.0
    heap_node[0] = source
    heap_pos[source] = 0
    size = 1
    state[source] = 1
    expanded = 0

    while size > 0:
        u = heap_node[0]
        # pop: move the last entry into the root hole and sift it down
        size -= 1
        if size > 0:
            key = heap_key[size]
            g_last = heap_g[size]
            node = heap_node[size]
            hole = 0
            while True:
                child = 2 * hole + 1
                if child >= size:
                    break
                right = child + 1
                if right < size:
                    kr = heap_key[right]
                    kc = heap_key[child]
                    if _pops_before(kr, heap_g[right], kc, heap_g[child], tie_rel):
                        child = right
                kc = heap_key[child]
                if _pops_before(kc, heap_g[child], key, g_last, tie_rel):
                    heap_key[hole] = kc
                    heap_g[hole] = heap_g[child]
                    moved = heap_node[child]
                    heap_node[hole] = moved
                    heap_pos[moved] = hole
                    hole = child
                else:
                    break
            heap_key[hole] = key
            heap_g[hole] = g_last
            heap_node[hole] = node
            heap_pos[node] = hole
        state[u] = 2
        expanded += 1
        if u == target:
            break
        g_u = dist[u]
        mult_u = 1.0
        if has_extra and reverse:
            mult_u = 1.0 + penalty[u]
        ur = u // width if use_heuristic else 0
        for k in range(8):
            v = u + offsets[k]
            s_v = state[v]
            if s_v >= 2:
                continue  # closed or blocked
            if k >= 4 and (state[u + side_a[k]] == 3 or state[u + side_b[k]] == 3):
                continue  # would cut a corner
            if has_extra:
                if reverse:
                    g_v = g_u + step_len[k] * mult_u
                else:
                    g_v = g_u + step_len[k] * (1.0 + penalty[v])
            else:
                g_v = g_u + step_len[k]
            if s_v == 1 and g_v >= dist[v]:
                continue
            dist[v] = g_v
            if want_parent:
                parent[v] = u
            f_v = g_v
            if use_heuristic:
                vr = ur + row_step[k]
                vc = v - vr * width
                dr = abs(vr - tr)
                dc = abs(vc - tc)
                f_v = g_v + (dr + dc + diag_extra * min(dr, dc))
            if s_v == 0:
                state[v] = 1
                hole = size
                size += 1
            else:
                hole = heap_pos[v]
            # sift up from the hole (new entry or decreased key)
            while hole > 0:
                up = (hole - 1) >> 1
                ku = heap_key[up]
                if _pops_before(f_v, g_v, ku, heap_g[up], tie_rel):
                    heap_key[hole] = ku
                    heap_g[hole] = heap_g[up]
                    moved = heap_node[up]
                    heap_node[hole] = moved
                    heap_pos[moved] = hole
                    hole = up
                else:
                    break
            heap_key[hole] = f_v
            heap_g[hole] = g_v
            heap_node[hole] = v
            heap_pos[v] = hole
    return dist, parent, expanded


@njit(cache=True, nogil=True)
def _trace_path(parent: np.ndarray, n_cols: int, target: int) -> np.ndarray:
    """Cells ``(row, col)`` from the source to padded cell ``target`` via ``parent``."""
    width = n_cols + 2
    count = 0
    node = target
    while node >= 0:
        count += 1
        node = parent[node]
    path = np.empty((count, 2), np.int64)
    node = target
    for i in range(count - 1, -1, -1):
        r = node // width
        path[i, 0] = r - 1
        path[i, 1] = node - r * width - 1
        node = parent[node]
    return path


@njit(cache=True, nogil=True)
def _two_queue_field(free: np.ndarray, source_r: int, source_c: int):
    """Dijkstra from one source with only two edge weights (1 and sqrt(2)): two FIFO queues.

    A cell settled with cost ``d`` pushes its straight neighbours at ``d + 1`` onto one queue
    and its diagonal neighbours at ``d + sqrt(2)`` onto the other. Cells are settled in
    non-decreasing ``d``, so each queue's keys arrive in non-decreasing order (rounding is
    monotone too): both queues stay sorted with no heap, and the smaller of the two heads is
    the global minimum. Stale entries (a cell already settled, or re-pushed with a smaller
    key) are skipped when popped. Every cell's cost is ``min`` over its earlier-settled
    neighbours ``u`` of ``dist[u] + step``, the same floating-point values the heap search
    computes, so the field is bitwise identical to it, in O(cells) instead of
    O(cells log cells).
    """
    n_rows, n_cols = free.shape
    width = n_cols + 2
    n_cells = (n_rows + 2) * width
    state = _pad_state(free)  # 0 free and unseen, 1 pushed, 2 settled, 3 blocked
    dist = np.full(n_cells, np.inf, np.float64)
    offsets = np.array(
        [-width, width, -1, 1, -width - 1, -width + 1, width - 1, width + 1], np.int64
    )
    side_a = np.array([0, 0, 0, 0, -width, -width, width, width], np.int64)
    side_b = np.array([0, 0, 0, 0, -1, 1, -1, 1], np.int64)
    # each settled cell pushes at most 4 entries onto each queue
    capacity = 4 * (n_rows * n_cols) + 1
    straight_node = np.empty(capacity, np.int32)
    straight_key = np.empty(capacity, np.float64)
    diagonal_node = np.empty(capacity, np.int32)
    diagonal_key = np.empty(capacity, np.float64)
    s_head = 0
    s_tail = 0
    d_head = 0
    d_tail = 0
    source = (source_r + 1) * width + source_c + 1
    dist[source] = 0.0
    straight_node[0] = source
    straight_key[0] = 0.0
    s_tail = 1
    state[source] = 1
    expanded = 0
    while s_head < s_tail or d_head < d_tail:
        # pop the smaller head (straight first on a tie: a fixed order)
        if d_head >= d_tail or (s_head < s_tail and straight_key[s_head] <= diagonal_key[d_head]):
            u = straight_node[s_head]
            key = straight_key[s_head]
            s_head += 1
        else:
            u = diagonal_node[d_head]
            key = diagonal_key[d_head]
            d_head += 1
        if state[u] == 2 or key > dist[u]:
            continue  # stale
        state[u] = 2
        expanded += 1
        for k in range(8):
            v = u + offsets[k]
            if state[v] >= 2:
                continue  # settled or blocked
            if k >= 4 and (state[u + side_a[k]] == 3 or state[u + side_b[k]] == 3):
                continue  # would cut a corner
            if k < 4:
                g_v = key + 1.0
                if g_v >= dist[v]:
                    continue
                dist[v] = g_v
                straight_node[s_tail] = v
                straight_key[s_tail] = g_v
                s_tail += 1
            else:
                g_v = key + _SQRT2
                if g_v >= dist[v]:
                    continue
                dist[v] = g_v
                diagonal_node[d_tail] = v
                diagonal_key[d_tail] = g_v
                d_tail += 1
            state[v] = 1
    return dist, expanded


@njit(cache=True, nogil=True)
def _distance_field_kernel(
    free: np.ndarray, goal_r: int, goal_c: int, extra: np.ndarray, has_extra: bool
):
    if has_extra:  # many distinct move costs: the heap search
        dist, _parent, expanded = _search_kernel(
            free, goal_r, goal_c, -1, -1, False, extra, has_extra, True, False
        )
    else:
        dist, expanded = _two_queue_field(free, goal_r, goal_c)
    return _unpad(dist, free.shape[0], free.shape[1]), expanded


@njit(cache=True, nogil=True)
def _shortest_path_kernel(
    free: np.ndarray,
    start_r: int,
    start_c: int,
    goal_r: int,
    goal_c: int,
    use_heuristic: bool,
    extra: np.ndarray,
    has_extra: bool,
):
    dist, parent, expanded = _search_kernel(
        free, start_r, start_c, goal_r, goal_c, use_heuristic, extra, has_extra, False, True
    )
    target = (goal_r + 1) * (free.shape[1] + 2) + goal_c + 1
    cost = dist[target]
    if cost == np.inf:
        return np.empty((0, 2), np.int64), cost, expanded
    return _trace_path(parent, free.shape[1], target), cost, expanded


@njit(cache=True, nogil=True)
def descend_into(
    field: np.ndarray,
    free: np.ndarray,
    start_r: int,
    start_c: int,
    extra: np.ndarray,
    has_extra: bool,
    out: np.ndarray,
):
    """Greedy descent of a cost-to-go field into the ``(capacity, 2)`` buffer ``out``.

    Returns ``(count, status)``; the path is ``out[:count]``. Status 0: reached a zero of the
    field; 1: start unreachable (inf); 2: stuck (the field is not a cost-to-go field of
    these moves: no legal neighbour strictly lower) or ``out`` is full. Compiled callers
    (the alternative-path search) reuse one buffer for many descents.
    """
    n_rows, n_cols = free.shape
    dr_table = (-1, 1, 0, 0, -1, -1, 1, 1)
    dc_table = (0, 0, -1, 1, -1, 1, -1, 1)
    r = start_r
    c = start_c
    out[0, 0] = r
    out[0, 1] = c
    count = 1
    here = field[r, c]
    if not here < np.inf:
        return 0, 1
    while here != 0.0:
        best = np.inf
        best_k = -1
        for k in range(8):
            nr = r + dr_table[k]
            nc = c + dc_table[k]
            if nr < 0 or nr >= n_rows or nc < 0 or nc >= n_cols or not free[nr, nc]:
                continue
            if k >= 4 and (not free[nr, c] or not free[r, nc]):
                continue
            step = 1.0 if k < 4 else _SQRT2
            if has_extra:
                step = step * (1.0 + extra[nr, nc])
            total = step + field[nr, nc]
            if total < best:
                best = total
                best_k = k
        if best_k < 0 or count >= out.shape[0]:
            return count, 2
        nr = r + dr_table[best_k]
        nc = c + dc_table[best_k]
        if not field[nr, nc] < here:
            return count, 2
        r = nr
        c = nc
        here = field[r, c]
        out[count, 0] = r
        out[count, 1] = c
        count += 1
    return count, 0


@njit(cache=True, nogil=True)
def _descend_kernel(
    field: np.ndarray,
    free: np.ndarray,
    start_r: int,
    start_c: int,
    extra: np.ndarray,
    has_extra: bool,
):
    """Greedy descent of a cost-to-go field; returns (path, status) (see descend_into)."""
    # a descent visits each cell at most once: the grid size bounds its length
    out = np.empty((free.shape[0] * free.shape[1], 2), np.int64)
    count, status = descend_into(field, free, start_r, start_c, extra, has_extra, out)
    return out[:count].copy(), status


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
