"""Occupancy grids: rasterise the static layer, inflate it, convert between cm and cells.

Conventions (used by every module that touches a grid):

* A grid is a 2-D array indexed ``[row, col]``; ``row`` grows with ``y`` and ``col`` with
  ``x``. Row 0 is the *bottom* of the world (``y = origin_y``), so ``imshow(..., origin="lower")``
  draws it the right way up.
* Cell ``(row, col)`` covers ``[x0 + col*res, x0 + (col+1)*res) x [y0 + row*res, y0 + (row+1)*res)``
  and its centre is at ``(x0 + (col + 0.5)*res, y0 + (row + 0.5)*res)``.
* ``occupancy`` is True where a cell's centre lies inside a static block or outside the map;
  ``inflated`` is True where a robot centre would put the robot's disc into a block, that is,
  cells within ``robot_radius_cm`` of an occupied cell or of the map edge.

The map prior that the env hands agents at reset (``info["map_prior"]``) is built by
:func:`make_map_prior` and holds only plain arrays and numbers.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from numba import njit
from scipy import ndimage

#: the most grid cells a world may have (width x height in cells): about 40 bytes per cell
#: live at once (occupancy, inflation and free grids, the goal search's cell states,
#: tentative costs and cost-to-go), so 16M cells ~ 0.7 GB (a reset of a 20,000 x 20,000 cm
#: ``Random-v0`` at 5 cm peaks at 0.66 GB resident, 0.62 GB above the imports)
MAX_GRID_CELLS = 16_000_000

__all__ = [
    "MAX_GRID_CELLS",
    "check_grid_size",
    "rasterize_rects",
    "clearance_grid",
    "inflate",
    "inflate_rects",
    "make_map_prior",
    "cm_to_cell",
    "cells_to_cm",
]


def check_grid_size(width_cm: float, height_cm: float, resolution_cm: float, source: str) -> int:
    """Estimate a world's grid before allocating it; ValueError past :data:`MAX_GRID_CELLS`.

    Args:
        source: what sets the size, for the message (e.g. ``"width_cm/height_cm"`` or a
            MovingAI map file with its ``cell_cm``).

    Returns:
        The number of cells.
    """
    cells = int(np.ceil(width_cm / resolution_cm)) * int(np.ceil(height_cm / resolution_cm))
    if cells > MAX_GRID_CELLS:
        gigabytes = cells * 40 / 1e9
        raise ValueError(
            f"a {width_cm:g}x{height_cm:g} cm world at resolution_cm={resolution_cm:g} needs "
            f"{cells:,} grid cells (about {gigabytes:.1f} GB), over the limit of "
            f"{MAX_GRID_CELLS:,}; raise resolution_cm or shrink the world ({source})"
        )
    return cells


def rasterize_rects(
    rects_cm: Iterable[tuple[float, float, float, float]],
    width_cm: float,
    height_cm: float,
    resolution_cm: float,
) -> np.ndarray:
    """Rasterise axis-aligned rectangles ``(xmin, ymin, xmax, ymax)`` in cm.

    Returns a bool array of shape ``(ceil(height/res), ceil(width/res))``, True where the
    cell centre lies inside (or on the edge of) a rectangle. Each rectangle is written as one
    slice, so the cost is one numpy assignment per rectangle, never a loop over cells.
    """
    n_rows, n_cols = _grid_shape(width_cm, height_cm, resolution_cm)
    occupancy = np.zeros((n_rows, n_cols), dtype=bool)
    for r0, r1, c0, c1 in _cell_rects(rects_cm, n_rows, n_cols, resolution_cm).tolist():
        occupancy[r0 : r1 + 1, c0 : c1 + 1] = True
    return occupancy


def _grid_shape(width_cm: float, height_cm: float, resolution_cm: float) -> tuple[int, int]:
    """``(rows, cols)`` of the grid of a world."""
    n_rows = int(np.ceil(height_cm / resolution_cm - 1e-9))
    n_cols = int(np.ceil(width_cm / resolution_cm - 1e-9))
    return n_rows, n_cols


def _cell_rects(
    rects_cm: Iterable[tuple[float, float, float, float]],
    n_rows: int,
    n_cols: int,
    resolution_cm: float,
) -> np.ndarray:
    """The cells each rectangle covers, ``(n, 4)`` int64 rows ``(r0, r1, c0, c1)`` inclusive
    and clipped into the grid; rectangles that cover no cell centre are left out."""
    rects = np.asarray(list(rects_cm), dtype=np.float64).reshape(-1, 4)
    # centre (c + 0.5) * res in [xmin, xmax]  <=>  c in [xmin/res - 0.5, xmax/res - 0.5]
    c0 = np.maximum(np.ceil(rects[:, 0] / resolution_cm - 0.5), 0)
    c1 = np.minimum(np.floor(rects[:, 2] / resolution_cm - 0.5), n_cols - 1)
    r0 = np.maximum(np.ceil(rects[:, 1] / resolution_cm - 0.5), 0)
    r1 = np.minimum(np.floor(rects[:, 3] / resolution_cm - 0.5), n_rows - 1)
    cells = np.stack([r0, r1, c0, c1], axis=1).astype(np.int64)
    return cells[(cells[:, 2] <= cells[:, 3]) & (cells[:, 0] <= cells[:, 1])]


def clearance_grid(occupancy: np.ndarray, resolution_cm: float) -> np.ndarray:
    """Distance (cm) from each free cell's centre to the nearest occupied cell or map edge.

    scipy's exact Euclidean distance transform on a grid padded by one occupied ring (the
    map edge), so no Python loop runs over cells. The distance between cell centres
    overestimates the distance to the occupied cell's boundary by half a cell, which is
    subtracted. Occupied cells get 0.
    """
    padded = np.pad(occupancy, 1, mode="constant", constant_values=True)
    distance_cells = ndimage.distance_transform_edt(~padded)[1:-1, 1:-1]
    return np.where(occupancy, 0.0, (distance_cells - 0.5) * resolution_cm)


def inflate(occupancy: np.ndarray, radius_cm: float, resolution_cm: float) -> np.ndarray:
    """Inflate an occupancy grid by a disc of ``radius_cm`` (configuration space).

    A free cell becomes blocked when its centre lies within ``radius_cm`` of the boundary of
    an occupied cell or of the map edge (:func:`clearance_grid`).
    """
    return occupancy | (clearance_grid(occupancy, resolution_cm) < radius_cm)


def inflate_rects(
    rects_cm: Iterable[tuple[float, float, float, float]],
    width_cm: float,
    height_cm: float,
    resolution_cm: float,
    radius_cm: float,
) -> np.ndarray:
    """``inflate(rasterize_rects(rects_cm, ...), radius_cm, resolution_cm)``, computed from
    the rectangles instead of a distance transform of the whole grid: the same cells.

    A free cell is inflated when the distance ``d`` (in cells) from its centre to the
    nearest occupied cell's centre (the map edge: a ring of occupied cells around the grid)
    has ``(d - 0.5) * resolution_cm < radius_cm``, the rule of :func:`inflate`. Squared
    distances between cell centres are integers, so the rule is one integer bound on
    ``d**2``, and each rectangle (and each side of the edge) is painted as a rounded
    rectangle, row by row. The cost grows with the painted area, not the map's.
    """
    n_rows, n_cols = _grid_shape(width_cm, height_cm, resolution_cm)
    cells = _cell_rects(rects_cm, n_rows, n_cols, resolution_cm)
    edge = np.array(
        [
            [-1, -1, -1, n_cols],
            [n_rows, n_rows, -1, n_cols],
            [-1, n_rows, -1, -1],
            [-1, n_rows, n_cols, n_cols],
        ],
        dtype=np.int64,
    )
    inflated = np.zeros((n_rows, n_cols), dtype=bool)
    _paint_rounded(
        inflated, np.concatenate([cells, edge]), _inflation_bound(radius_cm, resolution_cm)
    )
    return inflated


def _inflation_bound(radius_cm: float, resolution_cm: float) -> int:
    """The largest squared cell distance ``d2`` that :func:`inflate` blocks: the last
    integer with ``(sqrt(d2) - 0.5) * resolution_cm < radius_cm``, evaluated with the same
    float64 operations (the rule is monotone in ``d2``, so the blocked ones are a prefix)."""
    reach = int(math.ceil(radius_cm / resolution_cm + 0.5)) + 1
    candidates = np.arange((reach + 1) ** 2 + 1, dtype=np.float64)
    blocked = (np.sqrt(candidates) - 0.5) * resolution_cm < radius_cm
    return int(np.count_nonzero(blocked)) - 1


@njit(cache=True, nogil=True)
def _paint_rounded(out: np.ndarray, cells: np.ndarray, d2_max: int) -> None:
    """Set every cell of ``out`` whose squared distance (in cells) to a cell of one of the
    inclusive cell rectangles ``(r0, r1, c0, c1)`` is at most ``d2_max``."""
    n_rows, n_cols = out.shape
    reach = _isqrt(d2_max) if d2_max >= 0 else -1
    for k in range(cells.shape[0]):
        r0, r1, c0, c1 = cells[k, 0], cells[k, 1], cells[k, 2], cells[k, 3]
        for row in range(max(r0 - reach, 0), min(r1 + reach, n_rows - 1) + 1):
            dy = r0 - row if row < r0 else (row - r1 if row > r1 else 0)
            rest = d2_max - dy * dy
            if rest < 0:
                continue
            dx = _isqrt(rest)
            out[row, max(c0 - dx, 0) : min(c1 + dx, n_cols - 1) + 1] = True


@njit(cache=True, nogil=True)
def _isqrt(value: int) -> int:
    """The largest integer whose square is at most ``value`` (``value >= 0``)."""
    root = int(math.sqrt(value))
    while root * root > value:
        root -= 1
    while (root + 1) * (root + 1) <= value:
        root += 1
    return root


def make_map_prior(
    rects_cm: Iterable[tuple[float, float, float, float]],
    width_cm: float,
    height_cm: float,
    resolution_cm: float,
    robot_radius_cm: float,
) -> dict[str, Any]:
    """The static map as an agent may know it a priori: plain arrays and numbers only."""
    rects_cm = tuple(rects_cm)
    occupancy = rasterize_rects(rects_cm, width_cm, height_cm, resolution_cm)
    inflated = inflate_rects(rects_cm, width_cm, height_cm, resolution_cm, robot_radius_cm)
    return {
        "occupancy": occupancy,
        "inflated": inflated,
        "resolution_cm": float(resolution_cm),
        "origin_cm": np.zeros(2, dtype=np.float64),
        "width_cm": float(width_cm),
        "height_cm": float(height_cm),
        "robot_radius_cm": float(robot_radius_cm),
    }


def cm_to_cell(xy_cm: np.ndarray, map_prior: Mapping[str, Any]) -> np.ndarray:
    """Convert points ``(..., 2)`` in cm (x, y) to integer cells ``(..., 2)`` as (row, col).

    Points are clipped into the grid, so a point on the far edge maps to the last cell.
    """
    xy = np.asarray(xy_cm, dtype=np.float64)
    resolution = float(map_prior["resolution_cm"])
    origin = np.asarray(map_prior["origin_cm"], dtype=np.float64)
    n_rows, n_cols = np.shape(map_prior["occupancy"])
    col = np.floor((xy[..., 0] - origin[0]) / resolution).astype(np.int64)
    row = np.floor((xy[..., 1] - origin[1]) / resolution).astype(np.int64)
    return np.stack([np.clip(row, 0, n_rows - 1), np.clip(col, 0, n_cols - 1)], axis=-1)


def cells_to_cm(cells_rc: np.ndarray, map_prior: Mapping[str, Any]) -> np.ndarray:
    """Convert cells ``(..., 2)`` as (row, col) to their centres ``(..., 2)`` in cm (x, y)."""
    cells = np.asarray(cells_rc, dtype=np.float64)
    resolution = float(map_prior["resolution_cm"])
    origin = np.asarray(map_prior["origin_cm"], dtype=np.float64)
    x = origin[0] + (cells[..., 1] + 0.5) * resolution
    y = origin[1] + (cells[..., 0] + 0.5) * resolution
    return np.stack([x, y], axis=-1)
