"""D* Lite (Koenig & Likhachev, AAAI 2002): incremental shortest paths as the grid changes.

The search runs backwards from the goal, keeping for every cell ``g`` (its cost-to-go) and
``rhs`` (the one-step lookahead ``min over neighbours s' of c(s, s') + g(s')``); a cell is
*locally consistent* when the two agree. The priority queue holds the inconsistent cells
under the key ``[min(g, rhs) + h(start, s) + k_m, min(g, rhs)]`` (lexicographic), with the
octile heuristic ``h`` from the robot's current cell. When the robot moves, ``k_m`` grows by
``h(last start, new start)`` so that the keys already queued stay lower bounds; when cells
change (a perceived body stamped in or moved away), only the cells next to a change get
their ``rhs`` recomputed and queued, and :meth:`DStarLite.plan` repairs from there instead
of searching again from scratch.

Moves and costs are those of :mod:`dpf_gym.planning.search` (8-connected, straight 1,
diagonal ``sqrt(2)``, no corner cutting), so on a grid that never changes the cost of the
path D* Lite returns equals A*'s (:func:`dpf_gym.planning.shortest_path`).

This is the paper's optimised version (its Figure 4) with two departures:

* the start's ``k_m`` update and a repair run whenever the robot's *cell* changes, not only
  when edge costs change: the robot is driven by a tracker and a safety filter, so it can
  leave the last computed path, and its new cell must be consistent before a path is read;
* a change is a cell becoming blocked or free (every move into or out of it, and the
  diagonals that would cut its corner), handled by recomputing ``rhs`` of the cell and its
  8 neighbours from scratch (the paper's Figure 3 ``UpdateVertex``) rather than by the
  case analysis over old and new edge costs of Figure 4.

Keys compare lexicographically, their first components equal within a relative 1e-10
counting as a tie (as A*'s f-ties in :mod:`dpf_gym.planning.search`): ``g``, the heuristic
and ``k_m`` sum the same 1 and ``sqrt(2)`` steps in different orders, and an exact
comparison then stops the repair one expansion early with a stale ``g`` at the start.

``nodes_expanded`` counts every expansion: each pop that makes a cell consistent
(over-consistent: ``g := rhs``) or raises it (under-consistent: ``g := inf``); pops that
only re-key a cell are not expansions. The priority queue is an indexed binary heap
(decrease-key and removal), held with ``g``, ``rhs`` and the grid in flat arrays with a
blocked one-cell border, as in :mod:`dpf_gym.planning.search`; all loops are numba.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit

from dpf_gym.planning.search import _as_cell, _as_free
from dpf_gym.planning.search_kernels import _pad_state

__all__ = ["DStarLite"]

_SQRT2 = math.sqrt(2.0)
#: relative width of a tie between first key components: far above the rounding of sums of
#: a few thousand moves, far below the smallest real difference of such sums (~1e-4)
_TIE_REL = 1e-10


@njit(cache=True, nogil=True, inline="always")
def _less(a1: float, a2: float, b1: float, b2: float) -> bool:
    """Key order: first components equal within a relative ``_TIE_REL`` count as a tie
    (sums of 1 and sqrt(2) taken in different orders, the heuristic and ``k_m`` differ in
    the last bits for the same real number), then the second component decides."""
    slack = _TIE_REL * max(abs(b1), 1.0)
    if a1 < b1 - slack:
        return True
    if a1 > b1 + slack:
        return False
    return a2 < b2


@njit(cache=True, nogil=True, inline="always")
def _octile(a: int, b: int, width: int) -> float:
    ar = a // width
    br = b // width
    dr = abs(ar - br)
    dc = abs((a - ar * width) - (b - br * width))
    return max(dr, dc) + (_SQRT2 - 1.0) * min(dr, dc)


@njit(cache=True, nogil=True)
def _sift_up(hk1, hk2, hnode, hpos, hole, k1, k2, node):
    while hole > 0:
        up = (hole - 1) >> 1
        if _less(k1, k2, hk1[up], hk2[up]):
            hk1[hole] = hk1[up]
            hk2[hole] = hk2[up]
            moved = hnode[up]
            hnode[hole] = moved
            hpos[moved] = hole
            hole = up
        else:
            break
    hk1[hole] = k1
    hk2[hole] = k2
    hnode[hole] = node
    hpos[node] = hole


@njit(cache=True, nogil=True)
def _sift_down(hk1, hk2, hnode, hpos, size, hole, k1, k2, node):
    while True:
        child = 2 * hole + 1
        if child >= size:
            break
        right = child + 1
        if right < size and _less(hk1[right], hk2[right], hk1[child], hk2[child]):
            child = right
        if _less(hk1[child], hk2[child], k1, k2):
            hk1[hole] = hk1[child]
            hk2[hole] = hk2[child]
            moved = hnode[child]
            hnode[hole] = moved
            hpos[moved] = hole
            hole = child
        else:
            break
    hk1[hole] = k1
    hk2[hole] = k2
    hnode[hole] = node
    hpos[node] = hole


@njit(cache=True, nogil=True)
def _heap_remove(hk1, hk2, hnode, hpos, meta, node):
    pos = hpos[node]
    hpos[node] = -1
    size = meta[0] - 1
    meta[0] = size
    if pos == size:
        return
    last = hnode[size]
    k1 = hk1[size]
    k2 = hk2[size]
    if pos > 0 and _less(k1, k2, hk1[(pos - 1) >> 1], hk2[(pos - 1) >> 1]):
        _sift_up(hk1, hk2, hnode, hpos, pos, k1, k2, last)
    else:
        _sift_down(hk1, hk2, hnode, hpos, size, pos, k1, k2, last)


@njit(cache=True, nogil=True)
def _heap_insert(hk1, hk2, hnode, hpos, meta, node, k1, k2):
    hole = meta[0]
    meta[0] = hole + 1
    _sift_up(hk1, hk2, hnode, hpos, hole, k1, k2, node)


@njit(cache=True, nogil=True)
def _offsets(width: int):
    offsets = np.array(
        [-width, width, -1, 1, -width - 1, -width + 1, width - 1, width + 1], np.int64
    )
    side_a = np.array([0, 0, 0, 0, -width, -width, width, width], np.int64)
    side_b = np.array([0, 0, 0, 0, -1, 1, -1, 1], np.int64)
    step = np.array([1.0, 1.0, 1.0, 1.0, _SQRT2, _SQRT2, _SQRT2, _SQRT2], np.float64)
    return offsets, side_a, side_b, step


@njit(cache=True, nogil=True)
def _requeue(u, g, rhs, hk1, hk2, hnode, hpos, meta, start, km, width):
    """Queue ``u`` under its current key if inconsistent, drop it otherwise."""
    if hpos[u] >= 0:
        _heap_remove(hk1, hk2, hnode, hpos, meta, u)
    if g[u] != rhs[u]:
        m = min(g[u], rhs[u])
        _heap_insert(hk1, hk2, hnode, hpos, meta, u, m + _octile(start, u, width) + km, m)


@njit(cache=True, nogil=True)
def _update_vertex(u, state, g, rhs, hk1, hk2, hnode, hpos, meta, goal, start, km, width):
    """Recompute ``rhs(u)`` from its successors (Figure 3) and requeue it."""
    if state[u] == 3 and g[u] == np.inf and hpos[u] < 0:
        rhs[u] = np.inf
        return
    if u != goal:
        offsets, side_a, side_b, step = _offsets(width)
        best = np.inf
        if state[u] != 3:
            for k in range(8):
                v = u + offsets[k]
                if state[v] == 3:
                    continue
                if k >= 4 and (state[u + side_a[k]] == 3 or state[u + side_b[k]] == 3):
                    continue
                cand = g[v] + step[k]
                if cand < best:
                    best = cand
        rhs[u] = best
    _requeue(u, g, rhs, hk1, hk2, hnode, hpos, meta, start, km, width)


@njit(cache=True, nogil=True)
def _compute(state, g, rhs, hk1, hk2, hnode, hpos, meta, goal, start, km, width):
    """ComputeShortestPath; returns the number of expansions."""
    offsets, side_a, side_b, step = _offsets(width)
    expanded = 0
    while meta[0] > 0:
        top1 = hk1[0]
        top2 = hk2[0]
        ms = min(g[start], rhs[start])
        ks1 = ms + km  # h(start, start) = 0
        if not (_less(top1, top2, ks1, ms) or rhs[start] != g[start]):
            break
        u = hnode[0]
        _heap_remove(hk1, hk2, hnode, hpos, meta, u)
        mu = min(g[u], rhs[u])
        kn1 = mu + _octile(start, u, width) + km
        if _less(top1, top2, kn1, mu):
            _heap_insert(hk1, hk2, hnode, hpos, meta, u, kn1, mu)
        elif g[u] > rhs[u]:
            g[u] = rhs[u]
            expanded += 1
            gu = g[u]
            for k in range(8):
                s = u + offsets[k]
                if state[s] == 3 or s == goal:
                    continue
                if k >= 4 and (state[u + side_a[k]] == 3 or state[u + side_b[k]] == 3):
                    continue
                cand = gu + step[k]
                if cand < rhs[s]:
                    rhs[s] = cand
                    _requeue(s, g, rhs, hk1, hk2, hnode, hpos, meta, start, km, width)
        else:
            g[u] = np.inf
            expanded += 1
            _update_vertex(u, state, g, rhs, hk1, hk2, hnode, hpos, meta, goal, start, km, width)
            for k in range(8):
                _update_vertex(
                    u + offsets[k],
                    state,
                    g,
                    rhs,
                    hk1,
                    hk2,
                    hnode,
                    hpos,
                    meta,
                    goal,
                    start,
                    km,
                    width,
                )
    return expanded


@njit(cache=True, nogil=True)
def _apply_changes(
    changed, new_free, state, g, rhs, hk1, hk2, hnode, hpos, meta, goal, start, km, width
):
    """Set the changed cells (padded indices) to their new state, then update them and
    their neighbours."""
    for i in range(changed.shape[0]):
        state[changed[i]] = 0 if new_free[i] else 3
    offsets, _a, _b, _s = _offsets(width)
    for i in range(changed.shape[0]):
        u = changed[i]
        _update_vertex(u, state, g, rhs, hk1, hk2, hnode, hpos, meta, goal, start, km, width)
        for k in range(8):
            _update_vertex(
                u + offsets[k], state, g, rhs, hk1, hk2, hnode, hpos, meta, goal, start, km, width
            )


@njit(cache=True, nogil=True)
def _extract(state, g, goal, start, width):
    """Greedy descent ``argmin c + g`` from the start (padded indices -> (row, col))."""
    offsets, side_a, side_b, step = _offsets(width)
    limit = state.shape[0]
    cells = np.empty(limit, np.int64)
    cells[0] = start
    n = 1
    cost = 0.0
    u = start
    while u != goal:
        best = np.inf
        best_v = -1
        best_step = 0.0
        for k in range(8):
            v = u + offsets[k]
            if state[v] == 3:
                continue
            if k >= 4 and (state[u + side_a[k]] == 3 or state[u + side_b[k]] == 3):
                continue
            cand = g[v] + step[k]
            if cand < best:
                best = cand
                best_v = v
                best_step = step[k]
        if best_v < 0 or best == np.inf or n >= limit:
            return np.empty((0, 2), np.int64), np.inf
        cost += best_step
        u = best_v
        cells[n] = u
        n += 1
    out = np.empty((n, 2), np.int64)
    for i in range(n):
        r = cells[i] // width
        out[i, 0] = r - 1
        out[i, 1] = cells[i] - r * width - 1
    return out, cost


class DStarLite:
    """An incremental planner on one grid with a fixed goal and a moving start.

    Args:
        free: 2-D bool grid, True = passable (``[row, col]``), as in
            :func:`dpf_gym.planning.shortest_path`.
        start: ``(row, col)`` of the robot's cell.
        goal: ``(row, col)`` of the goal cell.

    Use :meth:`update` with the robot's current cell and the current grid (perceived bodies
    stamped in), then :meth:`path`. ``nodes_expanded`` is cumulative over the planner's life.

    Raises:
        ValueError: as :func:`~dpf_gym.planning.shortest_path`, for ``free``, ``start`` and
            ``goal``.
    """

    def __init__(self, free: np.ndarray, start: Sequence[int], goal: Sequence[int]) -> None:
        free_array = _as_free(free)
        start_rc = _as_cell("start", start, free_array)
        goal_rc = _as_cell("goal", goal, free_array)
        self.shape = free_array.shape
        n_rows, n_cols = self.shape
        self._width = n_cols + 2
        self._free = free_array.copy()
        self._state = _pad_state(free_array)
        n_cells = self._state.shape[0]
        self._g = np.full(n_cells, np.inf)
        self._rhs = np.full(n_cells, np.inf)
        self._hk1 = np.empty(n_cells)
        self._hk2 = np.empty(n_cells)
        self._hnode = np.empty(n_cells, np.int64)
        self._hpos = np.full(n_cells, -1, np.int64)
        self._meta = np.zeros(1, np.int64)
        self._goal = self._index(goal_rc)
        self._start = self._index(start_rc)
        self._last = self._start
        self.km = 0.0
        self.nodes_expanded = 0
        self._rhs[self._goal] = 0.0
        _heap_insert(
            self._hk1,
            self._hk2,
            self._hnode,
            self._hpos,
            self._meta,
            self._goal,
            _octile(self._start, self._goal, self._width),
            0.0,
        )
        self._dirty = True

    def _index(self, cell: tuple[int, int]) -> int:
        return (int(cell[0]) + 1) * self._width + int(cell[1]) + 1

    @property
    def free(self) -> np.ndarray:
        """The grid the planner currently holds (a copy)."""
        return self._free.copy()

    def update(self, start: Sequence[int], free: np.ndarray | None = None) -> int:
        """Move the start to ``start`` and, with ``free``, change the grid to it; repair.

        Cells of ``free`` that differ from the held grid are the changes. The start's cell
        must be free in the new grid (the caller carves it; see the agent). Returns the
        expansions of this repair.

        Raises:
            ValueError: ``free`` of another shape, or ``start`` outside the grid or blocked.
        """
        if free is not None:
            new = _as_free(free)
            if new.shape != self.shape:
                raise ValueError(
                    f"free must have the planner's shape {self.shape}, got {new.shape}"
                )
        else:
            new = self._free
        start_rc = _as_cell("start", start, new)
        start_index = self._index(start_rc)
        changed_rc = np.flatnonzero((new != self._free).ravel())
        if start_index != self._start or len(changed_rc):
            self._start = start_index
            self.km += _octile(self._last, self._start, self._width)
            self._last = self._start
        if len(changed_rc):
            n_cols = self.shape[1]
            rows, cols = np.divmod(changed_rc, n_cols)
            padded = (rows + 1) * self._width + cols + 1
            values = new.ravel()[changed_rc]
            _apply_changes(
                padded.astype(np.int64),
                values.astype(np.bool_),
                self._state,
                self._g,
                self._rhs,
                self._hk1,
                self._hk2,
                self._hnode,
                self._hpos,
                self._meta,
                self._goal,
                self._start,
                self.km,
                self._width,
            )
            self._free = new.copy()
        return self.plan()

    def plan(self) -> int:
        """ComputeShortestPath from the current start; returns this call's expansions."""
        expanded = int(
            _compute(
                self._state,
                self._g,
                self._rhs,
                self._hk1,
                self._hk2,
                self._hnode,
                self._hpos,
                self._meta,
                self._goal,
                self._start,
                self.km,
                self._width,
            )
        )
        self.nodes_expanded += expanded
        return expanded

    @property
    def cost(self) -> float:
        """Cost-to-go of the start (``inf`` when the goal is cut off)."""
        return float(self._g[self._start])

    def path(self) -> tuple[np.ndarray, float]:
        """``(cells (N, 2) int64 from start to goal, cost)``; ``((0, 2), inf)`` if cut off."""
        if not math.isfinite(self._g[self._start]):
            return np.empty((0, 2), np.int64), math.inf
        cells, cost = _extract(self._state, self._g, self._goal, self._start, self._width)
        return cells, float(cost)
