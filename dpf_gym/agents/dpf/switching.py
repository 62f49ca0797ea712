"""Switching (Dynamic D-PF's reaction to a perceived body on the route): the blocking test,
the routes onto the other candidates over the path-net or a direct join, and the replan.

Every step the path ahead (``block_horizon_cm``) is checked against the perceived bodies in
space and time (:func:`dpf_gym.planning.obstacles.first_conflict`). When one blocks it, the
costs are re-evaluated (at most every ``reevaluate_s``): eq. 6 on the rest of the current
route, and on every other candidate joined over its nearest connection, that is the
cheapest in length plus static ``f_obs`` of the path-net links that leave the current
candidate ahead of the robot (within ``block_horizon_cm``) and of the direct collision-free
segments from the robot to the candidate (within ``max_link_cm``). If an unblocked
alternative is cheaper by ``switch_hysteresis_cm`` the robot takes it: one switch, its point
(the link's start, or the robot for a direct segment) recorded. If no alternative is better
the robot stays, slowing or waiting under the safety filter; if its path is still blocked
after ``replan_after_s`` it replans with the perceived bodies stamped into the grid as
temporary obstacles (A* from where it stands): one replan. Switches over a path-net link
are counted apart from direct joins (``switches_link``).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from dpf_gym.agents.dpf.paths import Route, slice_polyline
from dpf_gym.agents.tracking import StaticMap
from dpf_gym.planning.alternatives import PathNet
from dpf_gym.planning.obstacles import perceived_conflict_ahead
from dpf_gym.planning.smoothing import segments_free

__all__ = ["Candidates", "blocked", "switch_options"]


@dataclass
class Candidates:
    """What switching chooses among: the candidate polylines, their routes and the path-net,
    on the static map with its ``f_obs`` grid and the traffic prior's (None: none)."""

    paths: list[np.ndarray]
    routes: list[Route]
    net: PathNet
    static_map: StaticMap
    potential: np.ndarray
    traffic: np.ndarray | None


def blocked(
    observation: dict[str, np.ndarray],
    route: Route,
    progress_cm: float,
    horizon_cm: float,
    margin_cm: float,
    robot_radius_cm: float,
    speed_cm_s: float,
    predict_s: float,
) -> bool:
    """Whether a perceived body conflicts with ``route`` within ``horizon_cm`` ahead of
    ``progress_cm`` (space and time, constant velocity capped at ``predict_s``)."""
    position = observation["position"]
    samples = route.samples
    index, _, _, _ = perceived_conflict_ahead(
        samples.samples_cm,
        samples.arc_cm,
        float(progress_cm),
        horizon_cm,
        float(position[0]),
        float(position[1]),
        observation,
        robot_radius_cm,
        margin_cm,
        speed_cm_s,
        predict_s,
    )
    return index >= 0


def _best_link(
    found: Candidates, base: int, base_arc: float, j: int, horizon_cm: float, timed: bool
) -> tuple[float, tuple[str, int] | None, np.ndarray | None]:
    """The cheapest path-net link from candidate ``base`` (ahead of ``base_arc``, within
    ``horizon_cm``) onto candidate ``j``: ``(cost, ("link", k), start point)``."""
    net = found.net
    target = found.routes[j]
    ahead = net.from_arc_cm - base_arc
    pick = np.flatnonzero(
        (net.from_path == base) & (net.to_path == j) & (ahead >= 0.0) & (ahead <= horizon_cm)
    )
    if not len(pick):
        return math.inf, None, None
    to_arc = net.to_arc_cm[pick]
    costs = (ahead[pick] + net.length_cm[pick]) + (target.length_cm - to_arc)
    if not timed:
        costs = costs + target.static_costs_from(to_arc)
    first = int(np.argmin(costs))  # the first of equal costs, as a scan
    k = int(pick[first])
    return float(costs[first]), ("link", k), net.from_cm[k]


def _best_join(
    found: Candidates, position: np.ndarray, j: int, join_range_cm: float, timed: bool
) -> tuple[float, int]:
    """The cheapest direct free segment from the robot onto candidate ``j`` within
    ``join_range_cm``: ``(cost, sample index)``, ``(inf, -1)`` when there is none."""
    target = found.routes[j]
    samples = target.samples.samples_cm
    arcs = target.samples.arc_cm
    distance = np.hypot(samples[:, 0] - position[0], samples[:, 1] - position[1])
    near = np.flatnonzero(distance <= join_range_cm)
    if not len(near):
        return math.inf, -1
    free_mask = segments_free(
        found.static_map.safe_free,
        np.repeat(position[None, :], len(near), axis=0),
        samples[near],
        found.static_map.prior,
    )
    joins = near[free_mask]
    if not len(joins):
        return math.inf, -1
    costs = distance[joins] + (target.length_cm - arcs[joins])
    if not timed:
        costs = costs + target.static_costs_from(arcs[joins])
    first = int(np.argmin(costs))
    return float(costs[first]), int(joins[first])


def _joined_route(
    found: Candidates,
    position: np.ndarray,
    base: int,
    base_arc: float | None,
    j: int,
    connection: tuple[str, int],
) -> Route:
    """The route from the robot onto candidate ``j`` over a connection of :func:`_best_link`
    or :func:`_best_join`."""
    kind, k = connection
    target = found.routes[j]
    if kind == "link":
        net = found.net
        head = slice_polyline(found.paths[base], base_arc, float(net.from_arc_cm[k]))
        head = np.vstack([position, head[1:], net.to_cm[k]])
        join_arc_j = float(net.to_arc_cm[k])
    else:
        head = np.vstack([position, target.samples.samples_cm[k]])
        join_arc_j = float(target.samples.arc_cm[k])
    tail = slice_polyline(found.paths[j], join_arc_j)
    path = np.vstack([head, tail[1:]])
    head_length = float(np.sum(np.hypot(*np.diff(head, axis=0).T)))
    return Route(
        path,
        found.potential,
        found.static_map,
        j,
        base_shift=join_arc_j - head_length,
        join_arc=head_length,
        traffic=found.traffic,
    )


def switch_options(
    found: Candidates,
    position: np.ndarray,
    route: Route,
    progress_cm: float,
    horizon_cm: float,
    join_range_cm: float,
    timed: bool,
) -> Iterator[tuple[Route, np.ndarray, str]]:
    """Routes onto every other candidate over its nearest connection.

    Yields ``(route, switch_point, kind)`` with ``kind`` ``"link"`` (over a path-net link) or
    ``"direct"`` (a direct join); each route starts at the robot. For each candidate ``j``
    the connection is the cheapest (in length plus static ``f_obs``; in length alone when
    ``timed``) of: the path-net links from the current candidate that start ahead of the
    robot (driving on to the link, then along it), and direct free segments from the robot
    to points of ``j`` (within ``join_range_cm``).
    """
    base = route.base
    base_arc = progress_cm + route.base_shift if progress_cm >= route.join_arc else None
    for j in range(len(found.routes)):
        if j == base:
            continue
        best: tuple[float, tuple[str, int] | None, np.ndarray | None] = (math.inf, None, None)
        # path-net links ahead on the current candidate
        if base >= 0 and base_arc is not None and found.net.count:
            best = _best_link(found, base, base_arc, j, horizon_cm, timed)
        # direct joins from where the robot stands
        cost, k = _best_join(found, position, j, join_range_cm, timed)
        if k >= 0 and cost < best[0]:  # a link keeps a tie: it was scanned first
            best = (cost, ("direct", k), position)
        if best[1] is None:
            continue
        option = _joined_route(found, position, base, base_arc, j, best[1])
        yield option, best[2], best[1][0]
