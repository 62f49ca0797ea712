"""The path-net: connection links between candidate paths.

From points every ``link_spacing_cm`` along each path, a straight segment to the nearest
point of each other path, kept when it is between ``min_link_cm`` and ``max_link_cm`` long
and free on the grid (:func:`build_path_net`). A robot on one path can take a link to
another mid-route.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from dpf_gym.planning.overlap import polyline_distances
from dpf_gym.planning.smoothing import _segment_free_cells, polyline_length, resample_polyline

__all__ = ["PathNet", "build_path_net"]


@dataclass(frozen=True)
class PathNet:
    """Connection links between candidate paths.

    Attributes:
        from_path, to_path: ``(L,)`` int: the path each link leaves and joins.
        from_arc_cm, to_arc_cm: ``(L,)`` arc length of each end along its path.
        from_cm, to_cm: ``(L, 2)`` the link's end points.
        length_cm: ``(L,)`` link length.
    """

    from_path: np.ndarray
    to_path: np.ndarray
    from_arc_cm: np.ndarray
    to_arc_cm: np.ndarray
    from_cm: np.ndarray
    to_cm: np.ndarray
    length_cm: np.ndarray

    @property
    def count(self) -> int:
        return int(self.from_path.shape[0])

    def polylines(self) -> list[np.ndarray]:
        """Each link as a ``(2, 2)`` polyline (for a renderer)."""
        return list(np.stack([self.from_cm, self.to_cm], axis=1))

    def connected(self, n_paths: int) -> bool:
        """Whether the graph with the paths as nodes and the links as edges is connected."""
        parent = list(range(n_paths))

        def find(i: int) -> int:
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        for a, b in zip(self.from_path.tolist(), self.to_path.tolist()):
            parent[find(a)] = find(b)
        return len({find(i) for i in range(n_paths)}) <= 1


def build_path_net(
    paths_cm: Sequence[np.ndarray],
    free: np.ndarray,
    map_prior: Mapping[str, Any],
    link_spacing_cm: float = 20.0,
    max_link_cm: float = 60.0,
    min_link_cm: float = 5.0,
) -> PathNet:
    """Connection links between every ordered pair of candidate paths (module docstring).

    Args:
        paths_cm: the candidate polylines.
        free: the grid a link must be free on.
        map_prior: gives ``resolution_cm`` and ``origin_cm``.
        link_spacing_cm: spacing of the link start points along each path.
        max_link_cm: longest link kept.
        min_link_cm: shortest link kept (shorter ones join paths that already coincide).
    """
    free = np.ascontiguousarray(free, dtype=np.bool_)
    columns: dict[str, list] = {k: [] for k in ("fp", "tp", "fa", "ta", "fc", "tc", "len")}
    polylines = [np.ascontiguousarray(p, dtype=np.float64) for p in paths_cm]
    cums = [_arc_lengths(p) for p in polylines]
    origin = np.asarray(map_prior["origin_cm"], dtype=np.float64)
    resolution = float(map_prior["resolution_cm"])
    for i, a in enumerate(polylines):
        if polyline_length(a) <= 0:
            continue
        samples = resample_polyline(a, link_spacing_cm)
        # the samples run along a in order, vertices included: their arc is the running sum
        sample_arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(samples, axis=0).T))])
        for j, b in enumerate(polylines):
            if i == j:
                continue
            idx, arc_b, ends, distance = _links_kernel(
                samples, b, cums[j], free, origin, resolution, min_link_cm, max_link_cm
            )
            if idx.shape[0] == 0:
                continue
            columns["fp"].append(np.full(idx.shape[0], i, dtype=np.int64))
            columns["tp"].append(np.full(idx.shape[0], j, dtype=np.int64))
            columns["fa"].append(sample_arc[idx])
            columns["ta"].append(arc_b)
            columns["fc"].append(samples[idx])
            columns["tc"].append(ends)
            columns["len"].append(distance)

    def column(name: str, dtype: type, shape: tuple[int, ...]) -> np.ndarray:
        parts = columns[name]
        return np.concatenate(parts).astype(dtype) if parts else np.zeros(shape, dtype)

    return PathNet(
        from_path=column("fp", np.int64, (0,)),
        to_path=column("tp", np.int64, (0,)),
        from_arc_cm=column("fa", np.float64, (0,)),
        to_arc_cm=column("ta", np.float64, (0,)),
        from_cm=column("fc", np.float64, (0, 2)).reshape(-1, 2),
        to_cm=column("tc", np.float64, (0, 2)).reshape(-1, 2),
        length_cm=column("len", np.float64, (0,)),
    )


def _arc_lengths(polyline: np.ndarray) -> np.ndarray:
    """Arc length at each vertex of a polyline."""
    if len(polyline) < 2:
        return np.zeros(len(polyline))
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(polyline, axis=0).T))])


@njit(cache=True, nogil=True)
def _links_kernel(
    samples: np.ndarray,
    polyline: np.ndarray,
    cum: np.ndarray,
    free: np.ndarray,
    origin: np.ndarray,
    resolution: float,
    min_link: float,
    max_link: float,
):
    """The links from ``samples`` (points along one path) to another ``polyline``: for each
    sample, the straight segment to the polyline's nearest point, kept when it is
    ``min_link``-``max_link`` long and free on ``free``. Returns the kept samples' indices,
    the arcs of their ends on ``polyline``, the ends and the lengths. Compiled, so that the
    path-net of the 600x600 map (30 ordered pairs of paths) costs no Python per pair beyond
    one call: the same arithmetic as :func:`polyline_distances`, ``np.interp`` and
    :func:`~dpf_gym.planning.smoothing.segments_free`."""
    distance, arcs = polyline_distances(samples, polyline)
    n = samples.shape[0]
    idx = np.empty(n, np.int64)
    ends = np.empty((n, 2))
    count = 0
    for k in range(n):
        if not (distance[k] >= min_link and distance[k] <= max_link):
            continue
        if polyline.shape[0] == 1:
            ex = polyline[0, 0]
            ey = polyline[0, 1]
        else:
            ex = np.interp(arcs[k], cum, polyline[:, 0])
            ey = np.interp(arcs[k], cum, polyline[:, 1])
        if not _segment_free_cells(
            free,
            (samples[k, 0] - origin[0]) / resolution,
            (samples[k, 1] - origin[1]) / resolution,
            (ex - origin[0]) / resolution,
            (ey - origin[1]) / resolution,
        ):
            continue
        idx[count] = k
        ends[count, 0] = ex
        ends[count, 1] = ey
        count += 1
    idx = idx[:count].copy()
    return idx, arcs[idx], ends[:count].copy(), distance[idx]
