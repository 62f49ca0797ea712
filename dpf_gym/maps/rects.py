"""Cover the blocked cells of a grid with few axis-aligned rectangles (world cm).

Shared by every reader of a grid map (MovingAI in :mod:`dpf_gym.maps.random_world`, ROS in
:mod:`dpf_gym.maps.ros_map`), which turn the grid into a world's static blocks.
"""

from __future__ import annotations

import numpy as np

from dpf_gym.config import Rect

__all__ = ["grid_to_rects"]


def grid_to_rects(blocked: np.ndarray, cell_cm: float) -> tuple[Rect, ...]:
    """Cover the blocked cells of a grid (row 0 = bottom) with few axis-aligned rectangles.

    Runs of blocked cells in each row are merged, then identical runs in consecutive rows
    are merged into one rectangle: a vectorised run-length pass per row, no loop per cell.
    """
    rects: list[Rect] = []
    open_runs: dict[tuple[int, int], int] = {}  # (c0, c1) -> first row
    n_rows = blocked.shape[0]
    for row in range(n_rows + 1):
        runs: set[tuple[int, int]] = set()
        if row < n_rows:
            padded = np.concatenate([[False], blocked[row], [False]]).astype(np.int8)
            edges = np.flatnonzero(np.diff(padded))
            runs = {(int(a), int(b)) for a, b in zip(edges[0::2], edges[1::2])}
        for run in list(open_runs):
            if run not in runs:
                r0 = open_runs.pop(run)
                rects.append((run[0] * cell_cm, r0 * cell_cm, run[1] * cell_cm, row * cell_cm))
        for run in runs:
            open_runs.setdefault(run, row)
    return tuple(sorted(rects))
