"""Route features of the map-general encoders: the route direction a policy is shown (version
4 and 5) and the coarse occupancy of the local map patch (version 3 on)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["RouteGuide", "coarse_occupancy"]


class RouteGuide:
    """Version 4's route features: the static cost-to-go to the goal (one compiled Dijkstra
    per goal) and a bounded compiled descent from the robot's cell each step.

    The field is searched on the prior inflated by the robot radius, with a clearance cost:
    entering a cell whose clearance beyond the radius is ``g < margin_cm`` costs
    ``clearance_weight * (1 - g / margin_cm)`` extra per unit step, so the descent keeps off
    the blocks where there is room, and from a robot already close to one it leads away.
    """

    #: clearance (cm) beyond the robot radius below which cells cost extra
    margin_cm = 8.0
    #: extra cost per unit step on a cell touching the radius (0 clearance)
    clearance_weight = 4.0

    #: clearance (cm) beyond the robot radius of the straight chords of ``line_of_sight``
    sight_clearance_cm = 1.0

    def __init__(self, lookahead_cm: float, line_of_sight: bool = False) -> None:
        self.lookahead_cm = float(lookahead_cm)
        self.line_of_sight = bool(line_of_sight)
        self._sight_free: np.ndarray | None = None
        self._free: np.ndarray | None = None
        self._field: np.ndarray | None = None
        self._goal_cell: tuple[int, int] | None = None

    def reset(self, prior: Mapping[str, Any]) -> None:
        from dpf_gym.agents.tracking import StaticMap

        static_map = StaticMap(prior, 0.0)  # cached per map: its clearance transform
        self._free = np.ascontiguousarray(static_map.prior_free)
        gap = static_map.field.clearance_cm - static_map.robot_radius_cm
        self._extra = np.ascontiguousarray(
            self.clearance_weight * np.clip(1.0 - gap / self.margin_cm, 0.0, 1.0)
        )
        if self.line_of_sight:
            self._sight_free = np.ascontiguousarray(gap >= self.sight_clearance_cm)
        self._resolution = float(prior["resolution_cm"])
        self._origin = np.asarray(prior.get("origin_cm", (0.0, 0.0)), dtype=np.float64)
        self._field = None
        self._goal_cell = None
        steps = int(math.ceil(self.lookahead_cm / self._resolution)) + 1
        self._buffer = np.empty((max(steps, 2), 2), dtype=np.int64)

    def _cell(self, xy: np.ndarray) -> tuple[int, int]:
        n_rows, n_cols = self._free.shape
        col = int(math.floor((xy[0] - self._origin[0]) / self._resolution))
        row = int(math.floor((xy[1] - self._origin[1]) / self._resolution))
        return min(max(row, 0), n_rows - 1), min(max(col, 0), n_cols - 1)

    def plan(self, goal: np.ndarray) -> None:
        """The route's cost-to-go field to ``goal`` (one compiled Dijkstra field), unless the
        goal's cell is the one it was computed for."""
        from dpf_gym.planning.search import distance_field

        if self._free is None:
            raise RuntimeError("encoder version 4: call reset(info) before encoding")
        goal_cell = self._cell(goal)
        if goal_cell != self._goal_cell:
            self._goal_cell = goal_cell
            self._field = (
                distance_field(self._free, goal_cell, extra_cost=self._extra)
                if self._free[goal_cell]
                else None
            )

    def guide(self, position: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray | None, float]:
        """(unit direction to the look-ahead point, cost-to-go), or (None, 0) where the
        robot's cell (or the goal's) has no finite cost (touching a block)."""
        from dpf_gym.planning.search import descend_into
        from dpf_gym.planning.smoothing import farthest_visible

        self.plan(goal)
        if self._field is None:
            return None, 0.0
        row, col = self._cell(position)
        cost = float(self._field[row, col])
        if not math.isfinite(cost):
            return None, 0.0
        count, _ = descend_into(self._field, self._free, row, col, self._extra, True, self._buffer)
        end = self._buffer[count - 1]
        if self.line_of_sight and count > 1:
            cell_xy = (np.asarray(position, np.float64) - self._origin) / self._resolution
            seen = farthest_visible(
                self._sight_free, float(cell_xy[0]), float(cell_xy[1]), self._buffer, count
            )
            end = self._buffer[max(seen, 1)]
        point = self._origin + (np.array([end[1], end[0]], np.float64) + 0.5) * self._resolution
        if count == 1 or cost == 0.0:  # at the goal's cell: head for the goal itself
            point = goal
        vector = point - position
        norm = float(math.hypot(vector[0], vector[1]))
        if norm < 1e-9:
            return np.zeros(2), cost * self._resolution
        return vector / norm, cost * self._resolution


def coarse_occupancy(
    occupancy: np.ndarray, resolution_cm: float, coarse_resolution_cm: float, pad: int
) -> np.ndarray:
    """The occupancy grid (rows along +y) pooled onto cells of ``coarse_resolution_cm``: a
    coarse cell is 1 if any map cell it overlaps is occupied (also when the map's cells are
    the larger), padded by ``pad`` blocked cells on every side. float32; a summed-area table
    and index arrays, no per-cell Python loop."""
    grid = np.asarray(occupancy, dtype=bool)
    n_rows, n_cols = grid.shape
    ratio = coarse_resolution_cm / resolution_cm
    coarse_rows = max(int(math.ceil(n_rows / ratio - 1e-9)), 1)
    coarse_cols = max(int(math.ceil(n_cols / ratio - 1e-9)), 1)

    def spans(count: int, limit: int) -> tuple[np.ndarray, np.ndarray]:
        edges = np.arange(count + 1) * ratio
        start = np.clip(np.floor(edges[:-1] + 1e-9).astype(np.int64), 0, limit - 1)
        stop = np.clip(np.ceil(edges[1:] - 1e-9).astype(np.int64), start + 1, limit)
        return start, stop

    row_start, row_stop = spans(coarse_rows, n_rows)
    col_start, col_stop = spans(coarse_cols, n_cols)
    table = np.zeros((n_rows + 1, n_cols + 1), dtype=np.int64)
    table[1:, 1:] = np.cumsum(np.cumsum(grid, axis=0), axis=1)
    counts = (
        table[np.ix_(row_stop, col_stop)]
        - table[np.ix_(row_start, col_stop)]
        - table[np.ix_(row_stop, col_start)]
        + table[np.ix_(row_start, col_start)]
    )
    return np.pad((counts > 0).astype(np.float32), pad, constant_values=1.0)
