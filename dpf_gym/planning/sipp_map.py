"""The static part of a SIPP problem (:mod:`dpf_gym.planning.sipp`): the coarse grid of
cell centres, its 16 moves, and which moves keep the robot's disc clear of the static
layer (:func:`build_sipp_map`, once per map, independent of the bodies and the goal)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from dpf_gym.grid import clearance_grid

__all__ = ["MOVES", "SippMap", "build_sipp_map"]

#: the 16 moves as (d_row, d_col): 8-connected, then the knight moves
MOVES = np.array(
    [
        (0, 1), (1, 0), (0, -1), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1),
        (1, 2), (2, 1), (-1, 2), (-2, 1), (1, -2), (2, -1), (-1, -2), (-2, -1),
    ],
    dtype=np.int64,
)  # fmt: skip
_N_MOVES = 16
#: static segment samples (cm)
_SAMPLE_CM = 0.5


@dataclass(frozen=True)
class SippMap:
    """The static part of a SIPP problem (per map, independent of the bodies and the goal).

    Attributes:
        cell_cm: coarse cell size.
        n_rows, n_cols: coarse grid shape (row grows with y, col with x; cell (0, 0) at the
            map's bottom-left corner).
        free: ``(n_rows, n_cols)`` bool, centre clear of the static layer.
        move_ok: ``(n_rows * n_cols, 16)`` bool, the move's segment is clear (see MOVES).
        clearance_cm: ``(H, W)`` the map prior's clearance grid (distance from each 1 cm
            cell to the nearest block or the edge), for moves from an exact position.
        resolution_cm: the map prior's resolution.
        robot_radius_cm, static_margin_cm: what ``free`` and ``move_ok`` were built with.
    """

    cell_cm: float
    n_rows: int
    n_cols: int
    free: np.ndarray
    move_ok: np.ndarray
    clearance_cm: np.ndarray
    resolution_cm: float
    robot_radius_cm: float
    static_margin_cm: float

    def centre(self, cell: int) -> np.ndarray:
        row, col = divmod(int(cell), self.n_cols)
        return np.array([(col + 0.5) * self.cell_cm, (row + 0.5) * self.cell_cm])

    def cell_of(self, xy_cm: np.ndarray) -> int:
        col = min(max(int(math.floor(xy_cm[0] / self.cell_cm)), 0), self.n_cols - 1)
        row = min(max(int(math.floor(xy_cm[1] / self.cell_cm)), 0), self.n_rows - 1)
        return row * self.n_cols + col


@numba.njit(cache=True)
def _point_clearance(x, y, clearance, resolution):
    n_rows, n_cols = clearance.shape
    col = int(math.floor(x / resolution))
    row = int(math.floor(y / resolution))
    if row < 0 or col < 0 or row >= n_rows or col >= n_cols:
        return -1.0
    return clearance[row, col]


@numba.njit(cache=True)
def _segment_clear(x0, y0, x1, y1, clearance, resolution, threshold):
    length = math.hypot(x1 - x0, y1 - y0)
    n = int(math.ceil(length / _SAMPLE_CM)) + 1
    for i in range(n + 1):
        f = i / n
        if _point_clearance(x0 + f * (x1 - x0), y0 + f * (y1 - y0), clearance, resolution) < (
            threshold
        ):
            return False
    return True


@numba.njit(cache=True)
def _static_moves(n_rows, n_cols, cell, clearance, resolution, threshold, moves, free, move_ok):
    for row in range(n_rows):
        for col in range(n_cols):
            x = (col + 0.5) * cell
            y = (row + 0.5) * cell
            free[row, col] = _point_clearance(x, y, clearance, resolution) >= threshold
    for row in range(n_rows):
        for col in range(n_cols):
            if not free[row, col]:
                continue
            x = (col + 0.5) * cell
            y = (row + 0.5) * cell
            for m in range(moves.shape[0]):
                r2 = row + moves[m, 0]
                c2 = col + moves[m, 1]
                if r2 < 0 or c2 < 0 or r2 >= n_rows or c2 >= n_cols or not free[r2, c2]:
                    continue
                move_ok[row * n_cols + col, m] = _segment_clear(
                    x, y, (c2 + 0.5) * cell, (r2 + 0.5) * cell, clearance, resolution, threshold
                )


def build_sipp_map(
    map_prior: dict[str, Any], cell_cm: float, static_margin_cm: float, robot_radius_cm: float
) -> SippMap:
    """The coarse grid and its statically allowed moves for a map prior (see the module
    docstring). ``robot_radius_cm`` is the robot's (``info["robot"]["radius_cm"]``)."""
    occupancy = np.asarray(map_prior["occupancy"], dtype=bool)
    resolution = float(map_prior["resolution_cm"])
    clearance = np.ascontiguousarray(clearance_grid(occupancy, resolution), dtype=np.float64)
    n_rows = int(math.ceil(float(map_prior["height_cm"]) / cell_cm - 1e-9))
    n_cols = int(math.ceil(float(map_prior["width_cm"]) / cell_cm - 1e-9))
    free = np.zeros((n_rows, n_cols), dtype=np.bool_)
    move_ok = np.zeros((n_rows * n_cols, _N_MOVES), dtype=np.bool_)
    _static_moves(
        n_rows, n_cols, float(cell_cm), clearance, resolution,
        float(robot_radius_cm + static_margin_cm), MOVES, free, move_ok,
    )  # fmt: skip
    for array in (free, move_ok, clearance):
        array.flags.writeable = False
    return SippMap(
        cell_cm=float(cell_cm),
        n_rows=n_rows,
        n_cols=n_cols,
        free=free,
        move_ok=move_ok,
        clearance_cm=clearance,
        resolution_cm=resolution,
        robot_radius_cm=float(robot_radius_cm),
        static_margin_cm=float(static_margin_cm),
    )
