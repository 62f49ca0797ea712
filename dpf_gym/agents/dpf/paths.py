"""Path generation (step 1 of Dynamic D-PF): the candidate paths, the path-net, and the
routes the robot follows on them.

On the static map re-inflated by the robot radius plus ``margin_cm``, two Dijkstra fields
(from the start and from the goal) give the shortest path and up to ``n_alternatives``
diverse alternatives by the via-node method
(:func:`dpf_gym.planning.alternatives.candidate_paths`: stretch <= ``max_stretch``, overlap
<= ``max_overlap``, local optimality), all smoothed by line-of-sight shortcutting. The
*path-net* adds straight, collision-free connection links between nearby points of
different candidates (:func:`dpf_gym.planning.alternatives.build_path_net`).
"""

from __future__ import annotations

import math

import numpy as np

from dpf_gym.agents.dpf.params import CandidateParams
from dpf_gym.agents.tracking import RouteSamples, StaticMap
from dpf_gym.planning.alternatives import CandidateSet, candidate_paths

__all__ = ["SAMPLE_SPACING_CM", "Route", "generate_candidates", "slice_polyline"]

#: spacing (cm) of the samples along a route at which its costs are evaluated
SAMPLE_SPACING_CM = 4.0


class Route:
    """A polyline being followed, with samples and the static ``f_obs`` per sample.

    ``base`` is the candidate the route ends on (-1 after a replan) and ``base_shift`` maps
    an arc on the route to an arc on that candidate (``arc + base_shift``), valid past
    ``join_arc``.
    """

    def __init__(
        self,
        path_cm: np.ndarray,
        static_potential: np.ndarray,
        static_map: StaticMap,
        base: int,
        base_shift: float = 0.0,
        join_arc: float = 0.0,
        traffic: np.ndarray | None = None,
    ) -> None:
        self.path_cm = np.ascontiguousarray(path_cm, dtype=np.float64)
        self.samples = RouteSamples(self.path_cm, SAMPLE_SPACING_CM)
        cells = static_map.cells(self.samples.samples_cm)
        # static f_obs still ahead of each sample
        self.static_ahead = self._ahead(static_potential, cells)
        # the traffic prior's cost (cm) still ahead of each sample
        self.traffic_ahead = None if traffic is None else self._ahead(traffic, cells)
        self.base = base
        self.base_shift = base_shift
        self.join_arc = join_arc

    @property
    def length_cm(self) -> float:
        """The route's length (cm)."""
        return self.samples.length_cm

    def _ahead(self, per_cm: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """A per-cell cost (per cm) summed over the samples ahead of each sample: reverse
        cumulative sum."""
        u = per_cm[cells[:, 0], cells[:, 1]] * self.samples.spacing_cm
        return np.concatenate([np.cumsum(u[::-1])[::-1][1:], [0.0]])

    def _at(self, ahead: np.ndarray, arc_cm: float) -> float:
        index = min(int(arc_cm / max(self.samples.spacing_cm, 1e-9)), len(ahead) - 1)
        return float(ahead[max(index, 0)])

    def static_cost_from(self, arc_cm: float) -> float:
        """The static ``f_obs`` of the route past ``arc_cm``."""
        return self._at(self.static_ahead, arc_cm)

    def traffic_cost_from(self, arc_cm: float) -> float:
        """The traffic prior's cost of the route past ``arc_cm`` (0 without a prior)."""
        return 0.0 if self.traffic_ahead is None else self._at(self.traffic_ahead, arc_cm)

    def static_costs_from(self, arcs_cm: np.ndarray) -> np.ndarray:
        """:meth:`static_cost_from` at many arcs (>= 0) at once."""
        index = (np.asarray(arcs_cm, dtype=np.float64) / max(self.samples.spacing_cm, 1e-9)).astype(
            np.int64
        )
        return self.static_ahead[np.clip(index, 0, len(self.static_ahead) - 1)]


def slice_polyline(path: np.ndarray, arc_from: float, arc_to: float = math.inf) -> np.ndarray:
    """The part of a polyline between two arc lengths, as a polyline."""
    seg = np.hypot(*np.diff(path, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    arc_to = min(arc_to, float(cum[-1]))
    arc_from = min(max(arc_from, 0.0), arc_to)
    inner = path[(cum > arc_from) & (cum < arc_to)]
    first = np.array([np.interp(arc_from, cum, path[:, 0]), np.interp(arc_from, cum, path[:, 1])])
    last = np.array([np.interp(arc_to, cum, path[:, 0]), np.interp(arc_to, cum, path[:, 1])])
    return np.vstack([first, inner, last])


def generate_candidates(
    static_map: StaticMap, start: np.ndarray, goal: np.ndarray, params: CandidateParams
) -> tuple[CandidateSet | None, np.ndarray]:
    """The candidate paths from ``start`` to ``goal`` (cm) and the free grid they were found
    on: the plan grid (the prior inflated by the robot radius plus ``margin_cm``), or, where
    start or goal is not free there or the goal unreachable, the env's own inflation.

    Returns:
        ``(candidates, free)``; ``candidates`` is None when no grid joins start and goal
        (``free`` is then the plan grid).
    """
    for free in (static_map.plan_free, static_map.prior_free):
        grid = static_map.endpoint_grid(free, start, goal)
        s_cell, g_cell = static_map.cell(start), static_map.cell(goal)
        if not (grid[s_cell] and grid[g_cell]):
            continue
        try:
            candidates = candidate_paths(
                grid,
                s_cell,
                g_cell,
                static_map.prior,
                start_cm=start,
                goal_cm=goal,
                **params.candidate_kwargs(),
            )
        except ValueError:
            continue  # unreachable on this grid: try the env's own inflation
        return candidates, grid
    return None, static_map.plan_free
