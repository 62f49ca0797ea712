"""The static layer as geometry: rectangles and outline segments from an occupancy grid.

Velocity-obstacle methods (ORCA) take obstacles as polygons, not cells. The agents may know
only the occupancy grid of the map prior (never the env's config), so the geometry is
derived from it:

* :func:`occupancy_rectangles` covers the occupied cells exactly by axis-aligned rectangles
  (runs of each row, merged with identical runs of the rows above): the map's blocks when
  they are rectangles, a staircase of thin rectangles when they are not;
* :func:`outline_segments` returns the boundary between occupied and free cells (the map's
  edge counting as occupied) as maximal axis-aligned segments: the union's polygon edges,
  with no edges inside a block.

Both in cm, with the map prior's ``origin_cm`` and ``resolution_cm``; row 0 at the bottom.
"""

from __future__ import annotations

import numpy as np

__all__ = ["occupancy_rectangles", "outline_segments"]


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` index runs of True in a 1-D bool array."""
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(padded[1:] != padded[:-1])
    return list(zip(edges[0::2].tolist(), edges[1::2].tolist()))


def occupancy_rectangles(
    occupancy: np.ndarray, resolution_cm: float, origin_cm: np.ndarray | None = None
) -> np.ndarray:
    """Axis-aligned rectangles ``(N, 4)`` as ``(x0, y0, x1, y1)`` cm that cover exactly the
    occupied cells (True) of ``occupancy``, in a fixed order (by top row, then column)."""
    occ = np.asarray(occupancy, dtype=bool)
    if occ.ndim != 2:
        raise ValueError(f"occupancy must be a 2-D bool grid, got shape {occ.shape}")
    origin = np.zeros(2) if origin_cm is None else np.asarray(origin_cm, dtype=np.float64)
    open_rects: dict[tuple[int, int], int] = {}  # run -> first row
    done: list[tuple[int, int, int, int]] = []
    for row in range(occ.shape[0] + 1):
        runs = set(_runs(occ[row])) if row < occ.shape[0] else set()
        for run in sorted(set(open_rects) - runs):
            done.append((run[0], open_rects.pop(run), run[1], row))
        for run in sorted(runs - set(open_rects)):
            open_rects[run] = row
    rects = np.array(sorted(done, key=lambda r: (r[3], r[0])), dtype=np.float64).reshape(-1, 4)
    rects *= float(resolution_cm)
    rects[:, [0, 2]] += origin[0]
    rects[:, [1, 3]] += origin[1]
    return rects


def outline_segments(
    occupancy: np.ndarray, resolution_cm: float, origin_cm: np.ndarray | None = None
) -> np.ndarray:
    """Segments ``(N, 4)`` as ``(x0, y0, x1, y1)`` cm on the boundary between occupied and
    free cells, the outside of the grid counting as occupied (so the map's edge is a wall)."""
    occ = np.asarray(occupancy, dtype=bool)
    if occ.ndim != 2:
        raise ValueError(f"occupancy must be a 2-D bool grid, got shape {occ.shape}")
    origin = np.zeros(2) if origin_cm is None else np.asarray(origin_cm, dtype=np.float64)
    padded = np.pad(occ, 1, constant_values=True)
    n_rows, n_cols = occ.shape
    segments: list[tuple[float, float, float, float]] = []
    # horizontal edges at y = row boundary j (between padded rows j and j + 1)
    for j in range(n_rows + 1):
        below, above = padded[j, 1:-1], padded[j + 1, 1:-1]
        for side in (below & ~above, above & ~below):
            for c0, c1 in _runs(side):
                segments.append((c0, j, c1, j))
    # vertical edges at x = column boundary i
    for i in range(n_cols + 1):
        left, right = padded[1:-1, i], padded[1:-1, i + 1]
        for side in (left & ~right, right & ~left):
            for r0, r1 in _runs(side):
                segments.append((i, r0, i, r1))
    out = np.array(segments, dtype=np.float64).reshape(-1, 4) * float(resolution_cm)
    out[:, [0, 2]] += origin[0]
    out[:, [1, 3]] += origin[1]
    return out
