"""The env's static cost-to-go to a goal: the field of :func:`~dpf_gym.planning.distance_field`
(without extra cost), bit for bit, computed with less memory and less set-up per goal.

The env computes one field per episode, on a map that often stays the same from one
episode to the next. :class:`GoalFieldMaker` keeps what depends on the map only (the padded
cell states, the neighbour offsets) and computes each goal's field with the same heap-free
two-queue Dijkstra as ``distance_field`` (one FIFO queue per move cost, popped in the same
order, so every value is the same float), into queues that are ring buffers sized by the
search front rather than by four entries per cell: about 17 bytes per cell in all (cell
states, tentative costs, the field) where ``distance_field`` holds about 120.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["GoalFieldMaker"]

_SQRT2 = math.sqrt(2.0)


class GoalFieldMaker:
    """Cost-to-go fields of one free grid (True = passable), one goal at a time.

    Args:
        free: 2-D bool grid, ``[row, col]``; read once (later changes to it are not seen).
    """

    def __init__(self, free: np.ndarray) -> None:
        free = np.ascontiguousarray(free, dtype=bool)
        if free.ndim != 2:
            raise ValueError(f"free must be a 2-D bool grid, got shape {free.shape}")
        self.shape: tuple[int, int] = (int(free.shape[0]), int(free.shape[1]))
        padded = np.zeros((free.shape[0] + 2, free.shape[1] + 2), dtype=np.uint8)
        padded[:] = 3  # blocked border (and blocked cells)
        padded[1:-1, 1:-1][free] = 0
        self._state = padded.ravel()
        self._state.flags.writeable = False

    def field(self, goal: tuple[int, int]) -> np.ndarray:
        """Cost-to-go (cells) of every cell to ``goal``: ``distance_field(free, goal)``.

        Raises:
            ValueError: ``goal`` is outside the grid or on a blocked cell.
        """
        row, col = int(goal[0]), int(goal[1])
        n_rows, n_cols = self.shape
        if not (0 <= row < n_rows and 0 <= col < n_cols):
            raise ValueError(f"goal {(row, col)} is outside the grid of shape {self.shape}")
        if self._state[(row + 1) * (n_cols + 2) + col + 1] != 0:
            raise ValueError(f"goal {(row, col)} is a blocked cell of the grid")
        return _field_kernel(self._state, n_rows, n_cols, row, col)


# kernel length: one search loop; splitting it would pass the queues through calls per cell
@njit(cache=True, nogil=True)
def _field_kernel(template: np.ndarray, n_rows: int, n_cols: int, goal_r: int, goal_c: int):
    """Two-queue Dijkstra from the goal (the algorithm and pop order of
    ``planning.search._two_queue_field``) with ring-buffer queues; returns the unpadded
    field, inf on blocked and unreachable cells."""
    width = n_cols + 2
    state = template.copy()  # 0 free and unseen, 1 pushed, 2 settled, 3 blocked
    dist = np.full(template.size, np.inf, np.float64)
    offsets = np.array(
        [-width, width, -1, 1, -width - 1, -width + 1, width - 1, width + 1], np.int64
    )
    side_a = np.array([0, 0, 0, 0, -width, -width, width, width], np.int64)
    side_b = np.array([0, 0, 0, 0, -1, 1, -1, 1], np.int64)
    capacity = 1
    while capacity < 4 * (n_rows + n_cols) + 64:
        capacity *= 2
    s_node = np.empty(capacity, np.int32)
    s_key = np.empty(capacity, np.float64)
    d_node = np.empty(capacity, np.int32)
    d_key = np.empty(capacity, np.float64)
    s_head = s_tail = d_head = d_tail = 0  # counts; slot = count & (capacity - 1)
    source = (goal_r + 1) * width + goal_c + 1
    dist[source] = 0.0
    s_node[0] = source
    s_key[0] = 0.0
    s_tail = 1
    state[source] = 1
    while s_head < s_tail or d_head < d_tail:
        mask = capacity - 1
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
        if s_tail - s_head + 4 > capacity or d_tail - d_head + 4 > capacity:
            s_node, s_key, s_head, s_tail, d_node, d_key, d_head, d_tail, capacity = _grow(
                s_node, s_key, s_head, s_tail, d_node, d_key, d_head, d_tail, capacity
            )
            mask = capacity - 1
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
    return dist.reshape(n_rows + 2, width)[1:-1, 1:-1].copy()


@njit(cache=True, nogil=True)
def _grow(s_node, s_key, s_head, s_tail, d_node, d_key, d_head, d_tail, capacity):
    """Both ring buffers at twice the capacity, their live entries moved to the front."""
    new = capacity * 2
    mask = capacity - 1
    s_node2 = np.empty(new, np.int32)
    s_key2 = np.empty(new, np.float64)
    d_node2 = np.empty(new, np.int32)
    d_key2 = np.empty(new, np.float64)
    for i in range(s_tail - s_head):
        s_node2[i] = s_node[(s_head + i) & mask]
        s_key2[i] = s_key[(s_head + i) & mask]
    for i in range(d_tail - d_head):
        d_node2[i] = d_node[(d_head + i) & mask]
        d_key2[i] = d_key[(d_head + i) & mask]
    return (
        s_node2, s_key2, 0, s_tail - s_head, d_node2, d_key2, 0, d_tail - d_head, new,
    )  # fmt: skip
