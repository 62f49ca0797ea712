"""The env's static cost-to-go to a goal: the field of :func:`~dpf_gym.planning.distance_field`
(without extra cost), bit for bit, computed only as far as it is read.

Dijkstra from the goal settles cells in order of their cost-to-go, and a value once settled
is final. :class:`GoalField` runs the same heap-free two-queue Dijkstra as
``distance_field`` (one FIFO queue per move cost, popped in the same order, so every value
is the same float) but stops as soon as the cell asked for is settled, and resumes from
where it stopped when a cell not yet settled is asked for: the env settles the start's
cell at reset (which settles every cell the shortest path descends through) and further
cells only when the robot reaches them. Values read are exact, and a robot that heads for
the goal never makes the search go much past the start's cost.

:class:`GoalFieldMaker` keeps what depends on the map only: the padded cell states (free
or blocked, with a blocked one-cell border). Each search holds its own cell states,
tentative costs and settled field (17 bytes per cell, 25 with a scale other than 1) and two
ring-buffer queues sized by the search front (grown when full), where ``distance_field``
reserves four queue entries per cell and move cost.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["GoalField", "GoalFieldMaker"]

_SQRT2 = math.sqrt(2.0)
# slots of GoalField._counters
_S_HEAD, _S_TAIL, _D_HEAD, _D_TAIL = range(4)
# what a run of _search ended on
_REACHED, _DONE, _FULL = range(3)


class GoalFieldMaker:
    """Cost-to-go fields of one free grid (True = passable), one goal at a time.

    Args:
        free: 2-D bool grid, ``[row, col]``; read once (later changes to it are not seen).

    Raises:
        ValueError: ``free`` is not 2-D.
    """

    def __init__(self, free: np.ndarray) -> None:
        free = np.ascontiguousarray(free, dtype=bool)
        if free.ndim != 2:
            raise ValueError(f"free must be a 2-D bool grid, got shape {free.shape}")
        self.shape: tuple[int, int] = (int(free.shape[0]), int(free.shape[1]))
        self._free = free.copy()
        self._free.flags.writeable = False
        self._state = _padded_state(self._free)
        self._state.flags.writeable = False

    def field(self, goal: tuple[int, int], scale: float = 1.0) -> GoalField:
        """The (lazily computed) cost-to-go to ``goal``; values are multiplied by ``scale``
        (cm per cell) in :attr:`GoalField.values`.

        Raises:
            ValueError: ``goal`` is outside the grid or on a blocked cell.
        """
        row, col = int(goal[0]), int(goal[1])
        n_rows, n_cols = self.shape
        if not (0 <= row < n_rows and 0 <= col < n_cols):
            raise ValueError(f"goal {(row, col)} is outside the grid of shape {self.shape}")
        if not self._free[row, col]:
            raise ValueError(f"goal {(row, col)} is a blocked cell of the grid")
        return GoalField(self._state, self.shape, (row, col), float(scale))


class GoalField:
    """Cost-to-go to one goal, settled on demand (see the module docstring).

    :attr:`cells` holds the cost in cells and :attr:`values` the cost times the scale
    (the same array when the scale is 1): settled cells carry their final value, every
    other cell ``inf`` until settled. Both are views that the search fills in place.
    """

    def __init__(
        self, state: np.ndarray, shape: tuple[int, int], goal: tuple[int, int], scale: float
    ) -> None:
        n_rows, n_cols = shape
        self.shape = shape
        self.scale = scale
        self._width = n_cols + 2
        self._template = state  # the map's, read only
        self._state = state.copy()  # 0 free and unseen, 1 pushed, 2 settled, 3 blocked
        self._dist = np.full(state.size, np.inf)
        self._cells = np.full(state.size, np.inf)
        self._values = self._cells if scale == 1.0 else np.full(state.size, np.inf)
        self._bind_views()
        capacity = 1
        while capacity < 4 * (n_rows + n_cols) + 64:
            capacity *= 2
        self._queues = [
            np.empty(capacity, np.int32),
            np.empty(capacity, np.float64),
            np.empty(capacity, np.int32),
            np.empty(capacity, np.float64),
        ]
        self._counters = np.zeros(4, np.int64)
        source = (goal[0] + 1) * self._width + goal[1] + 1
        self._dist[source] = 0.0
        self._state[source] = 1
        self._queues[0][0] = source
        self._queues[1][0] = 0.0
        self._counters[_S_TAIL] = 1
        self.complete = False

    def _bind_views(self) -> None:
        """:attr:`cells` and :attr:`values`: the padded arrays without their border."""
        n_rows, n_cols = self.shape
        self.cells = self._cells.reshape(n_rows + 2, n_cols + 2)[1:-1, 1:-1]
        self.values = self._values.reshape(n_rows + 2, n_cols + 2)[1:-1, 1:-1]

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        # views would unpickle as copies, cut off from the arrays the search fills
        del state["cells"], state["values"]
        if self._values is self._cells:
            del state["_values"]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if "_values" not in state:
            self._values = self._cells
        self._bind_views()

    def settle(self, cell: tuple[int, int]) -> float:
        """Search on until ``cell`` is settled (or, for a cell the goal cannot be reached
        from, to the end); its cost in cells (``inf`` for such a cell)."""
        row, col = int(cell[0]), int(cell[1])
        value = self.cells[row, col]
        if value < math.inf or self.complete:
            return float(value)
        self._run((row + 1) * self._width + col + 1)
        return float(self.cells[row, col])

    def path_from(self, start: tuple[int, int]) -> np.ndarray:
        """The shortest path ``(N, 2)`` of cells from ``start`` to the goal:
        ``path_from_field(field, free, start)`` of the finished field, read from the cells
        settled so far (settling ``start`` settles every cell it compares).

        Raises:
            ValueError: the goal cannot be reached from ``start``.
        """
        if self.settle(start) == math.inf:
            raise ValueError(f"start {tuple(start)} cannot reach the goal")
        width = self._width
        path, count = _descend(
            self._cells, self._template, width, (start[0] + 1) * width + start[1] + 1
        )
        return path[:count]

    def finish(self) -> None:
        """Settle every reachable cell (the field then equals ``distance_field``'s)."""
        if not self.complete:
            self._run(-1)

    def _run(self, target: int) -> None:
        while True:
            status = _search(
                self._dist, self._state, self._width, self._cells, self._values, self.scale,
                *self._queues, self._counters, target,
            )  # fmt: skip
            if status != _FULL:
                break
            self._grow()
        self.complete = status == _DONE

    def _grow(self) -> None:
        """Both queues at twice the capacity, their live entries moved to the front."""
        capacity = len(self._queues[0])
        counters = self._counters
        for queue, (head, tail) in ((0, (_S_HEAD, _S_TAIL)), (2, (_D_HEAD, _D_TAIL))):
            live = np.arange(counters[head], counters[tail]) & (capacity - 1)
            for part in (queue, queue + 1):
                grown = np.empty(2 * capacity, self._queues[part].dtype)
                grown[: len(live)] = self._queues[part][live]
                self._queues[part] = grown
            counters[head], counters[tail] = 0, len(live)


def _padded_state(free: np.ndarray) -> np.ndarray:
    """Flat cell states with a blocked one-cell border: 0 free, 3 blocked."""
    state = np.full((free.shape[0] + 2, free.shape[1] + 2), 3, dtype=np.uint8)
    state[1:-1, 1:-1][free] = 0
    return state.ravel()


# kernel length: one search loop, resumable; splitting it would pass the queues per cell
@njit(cache=True, nogil=True)
def _search(
    dist, state, width, cells, values, scale, s_node, s_key, d_node, d_key, counters, target
):  # fmt: skip
    """Two-queue Dijkstra (the pop order of ``planning.search._two_queue_field``: the
    smaller head first, the straight queue on a tie) until ``target`` (a padded index) is
    settled, to the end with ``target = -1``, or until a queue could overflow. Returns
    :data:`_REACHED`, :data:`_DONE` or :data:`_FULL`; the heads and tails are kept in
    ``counters``."""
    s_head, s_tail = counters[_S_HEAD], counters[_S_TAIL]
    d_head, d_tail = counters[_D_HEAD], counters[_D_TAIL]
    offsets = np.array(
        [-width, width, -1, 1, -width - 1, -width + 1, width - 1, width + 1], np.int64
    )
    side_a = np.array([0, 0, 0, 0, -width, -width, width, width], np.int64)
    side_b = np.array([0, 0, 0, 0, -1, 1, -1, 1], np.int64)
    capacity = len(s_node)
    mask = capacity - 1
    status = _DONE
    while s_head < s_tail or d_head < d_tail:
        if s_tail - s_head + 4 > capacity or d_tail - d_head + 4 > capacity:
            status = _FULL  # the caller grows the queues and calls again
            break
        if d_head >= d_tail or (s_head < s_tail and s_key[s_head & mask] <= d_key[d_head & mask]):
            u = s_node[s_head & mask]
            key = s_key[s_head & mask]
            s_head += 1
        else:
            u = d_node[d_head & mask]
            key = d_key[d_head & mask]
            d_head += 1
        if state[u] == 2 or key > dist[u]:
            continue  # stale
        state[u] = 2
        cells[u] = key
        values[u] = key * scale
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
                s_node[s_tail & mask] = v
                s_key[s_tail & mask] = g_v
                s_tail += 1
            else:
                g_v = key + _SQRT2
                if g_v >= dist[v]:
                    continue
                dist[v] = g_v
                d_node[d_tail & mask] = v
                d_key[d_tail & mask] = g_v
                d_tail += 1
            state[v] = 1
        if u == target:
            status = _REACHED
            break
    counters[_S_HEAD], counters[_S_TAIL] = s_head, s_tail
    counters[_D_HEAD], counters[_D_TAIL] = d_head, d_tail
    if status == _REACHED and not (s_head < s_tail or d_head < d_tail):
        status = _DONE
    return status


@njit(cache=True, nogil=True)
def _descend(cells, template, width, start):
    """Greedy descent of the settled field from the padded index ``start`` to the goal:
    the rule of ``planning.search.descend_into`` (the legal neighbour with the smallest
    ``step + cost``, the first in move order on a tie). Returns the unpadded cells and
    their count."""
    offsets = np.array(
        [-width, width, -1, 1, -width - 1, -width + 1, width - 1, width + 1], np.int64
    )
    side_a = np.array([0, 0, 0, 0, -width, -width, width, width], np.int64)
    side_b = np.array([0, 0, 0, 0, -1, 1, -1, 1], np.int64)
    capacity = 1024
    path = np.empty((capacity, 2), np.int64)
    u = start
    count = 0
    here = cells[u]
    while True:
        if count == capacity:
            grown = np.empty((2 * capacity, 2), np.int64)
            grown[:count] = path
            path = grown
            capacity *= 2
        path[count, 0] = u // width - 1
        path[count, 1] = u % width - 1
        count += 1
        if here == 0.0:
            return path, count
        best = np.inf
        best_k = -1
        for k in range(8):
            v = u + offsets[k]
            if template[v] == 3:
                continue
            if k >= 4 and (template[u + side_a[k]] == 3 or template[u + side_b[k]] == 3):
                continue
            total = (1.0 if k < 4 else _SQRT2) + cells[v]
            if total < best:
                best = total
                best_k = k
        if best_k < 0 or not cells[u + offsets[best_k]] < here:
            raise ValueError("the field cannot be descended: not a cost-to-go field")
        u = u + offsets[best_k]
        here = cells[u]
