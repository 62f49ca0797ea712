"""The compiled kernels of the grid search (:mod:`dpf_gym.planning.search`).

One binary-heap search serves A* and Dijkstra (:func:`_search_kernel`); a two-queue
Dijkstra fills distance fields; :func:`descend_into` reads a path off a field. The move
model, costs and tie-breaking are those of :mod:`dpf_gym.planning.search`'s docstring.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["descend_into"]

_SQRT2 = math.sqrt(2.0)
# Relative width of an A* f-tie (see _search_kernel); far below any real cost difference.
_TIE_REL = 1e-12

# Cell states in the kernel's flat array.
_UNSEEN = np.uint8(0)
_OPEN = np.uint8(1)
_CLOSED = np.uint8(2)
_BLOCKED = np.uint8(3)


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


# kernel length: the whole A*/Dijkstra loop (indexed heap, moves, tie rule), compiled as one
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
