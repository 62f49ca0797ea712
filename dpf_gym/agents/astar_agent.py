"""A* and Dijkstra agents: plan once on the static map, then track the path (the paper's baselines).

Planning: at reset the agent re-inflates ``map_prior["occupancy"]`` by the robot radius plus
``margin_cm`` (so the look-ahead chords of the tracker and its small tracking error never
bring the disc onto a block) and runs :func:`dpf_gym.planning.shortest_path` from the
robot's cell to the goal's cell, with the octile heuristic (``"astar"``) or none
(``"dijkstra"``). Both return an optimal grid path (equal cost); A* closes fewer cells.
``nodes_expanded`` is the search's closed-cell count (the paper's "Cost (node)").

Smoothing: the 8-connected grid path zig-zags; it is shortened by greedy line-of-sight
shortcutting on the same inflated grid (:func:`dpf_gym.planning.smoothing.shortcut_path`),
so the robot drives an any-angle polyline that keeps the margin and whose length is what a
real robot would travel. Its first and last points are the exact start and goal.

Execution: the shared :class:`~dpf_gym.agents.tracking.PathTracker`, optionally followed by
the shared velocity safety filter (``safety_filter=True``,
:class:`~dpf_gym.agents.safety.VelocitySafetyFilter`, the same one D-PF uses). The agents
are blind to moving bodies by default (``replan="never"``, ``safety_filter=False``, as in
the paper). With
``replan="on_block"``, when a perceived body conflicts with the path within
``block_horizon_cm`` ahead (space-time check under constant velocity, see
:func:`dpf_gym.planning.obstacles.first_conflict`), the agent stamps every perceived body
(inflated by the robot radius plus margins, swept along ``sweep_s`` of its velocity) into
the grid as a temporary obstacle and searches again from where it stands: one replan, at
most one per ``replan_interval_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np

from dpf_gym.agents.base import Agent, AgentParams
from dpf_gym.agents.safety import SafetyParams, check_safety_params, make_safety_filter
from dpf_gym.agents.tracking import PLAN_MARGIN_CM, PathTracker, RouteSamples, StaticMap
from dpf_gym.planning.obstacles import perceived_conflict_ahead, stamp_perceived
from dpf_gym.planning.search import path_to_cm, shortest_path
from dpf_gym.planning.smoothing import shortcut_path

__all__ = ["SearchAgent", "AStarAgent", "DijkstraAgent", "SearchParams", "plan_on_grid"]


def _check_positive(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{owner}.{name}={value!r} is invalid: must be a finite number > 0")


def _check_non_negative(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise ValueError(f"{owner}.{name}={value!r} is invalid: must be a finite number >= 0")


@dataclass(frozen=True)
class SearchParams(SafetyParams):
    """Parameters of the A* and Dijkstra agents (plus the shared safety filter's,
    :class:`~dpf_gym.agents.safety.SafetyParams`, off by default).

    Attributes:
        margin_cm: extra inflation of the static map beyond the robot radius (cm).
        lookahead_cm: tracker look-ahead (cm).
        speed_fraction: cruising speed as a fraction of the env's maximum speed.
        smooth: shortcut the grid path (line of sight on the inflated grid).
        replan: ``"never"`` (blind to moving bodies, as in the paper) or ``"on_block"``.
        block_horizon_cm: path length ahead checked for perceived bodies (``on_block``).
        block_margin_cm: clearance to a body's predicted disc that still counts as blocking.
        predict_s: cap of the constant-velocity prediction of perceived bodies (s).
        sweep_s: how far along its velocity a body is stamped as a temporary obstacle (s).
        replan_interval_s: minimum time between two replans (s).
        traffic_weight: weight of the traffic prior (:mod:`dpf_gym.agents.traffic`, learnt
            by ``dpf_plus`` on ``train`` seeds of this very map) in the search: a move into
            a cell costs its length times ``1 + weight * prior``, the prior being the time
            lost per cm there (in cm at full speed). 0 (the default) = off; on a map without a
            prior the search is as with 0. What ``dpf_plus``'s ``traffic.weight`` adds to
            its route costs, offered here so that the baselines can use it too.
        traffic_shrink: how strongly a rarely observed cell of the prior is pulled towards
            the map's mean (see :class:`~dpf_gym.agents.dpf.plus_params.TrafficParams`).

    The robot's speed and control period come from ``info["robot"]``, not from here.
    """

    margin_cm: float = PLAN_MARGIN_CM
    lookahead_cm: float = 12.0
    speed_fraction: float = 1.0
    smooth: bool = True
    replan: Literal["never", "on_block"] = "never"
    block_horizon_cm: float = 80.0
    block_margin_cm: float = 3.0
    predict_s: float = 2.0
    sweep_s: float = 1.0
    replan_interval_s: float = 1.0
    traffic_weight: float = 0.0
    traffic_shrink: float = 100.0

    def __post_init__(self) -> None:
        owner = type(self).__name__
        check_safety_params(self)
        _check_positive(
            owner,
            lookahead_cm=self.lookahead_cm,
            block_horizon_cm=self.block_horizon_cm,
        )
        _check_non_negative(
            owner,
            margin_cm=self.margin_cm,
            block_margin_cm=self.block_margin_cm,
            predict_s=self.predict_s,
            sweep_s=self.sweep_s,
            replan_interval_s=self.replan_interval_s,
            traffic_weight=self.traffic_weight,
            traffic_shrink=self.traffic_shrink,
        )
        if not 0 < self.speed_fraction <= 1:
            raise ValueError(f"{owner}.speed_fraction={self.speed_fraction!r} must be in (0, 1]")
        if self.replan not in ("never", "on_block"):
            raise ValueError(f"{owner}.replan={self.replan!r} must be 'never' or 'on_block'")


def plan_on_grid(
    static_map: StaticMap,
    free: np.ndarray,
    start_cm: np.ndarray,
    goal_cm: np.ndarray,
    method: str,
    smooth: bool = True,
    extra_cost: np.ndarray | None = None,
) -> tuple[np.ndarray | None, float, int]:
    """Search ``free`` (carved at the endpoints) and return the smoothed path in cm;
    ``extra_cost`` as :func:`~dpf_gym.planning.search.shortest_path`'s (a cell's added cost
    per unit of move length).

    Returns ``(path_cm, grid_cost_cm, nodes_expanded)``; ``path_cm`` is None when the goal
    is unreachable. The path's first and last points are ``start_cm`` and ``goal_cm``.
    """
    grid = static_map.endpoint_grid(free, start_cm, goal_cm)
    start = static_map.cell(start_cm)
    goal = static_map.cell(goal_cm)
    if not (grid[start] and grid[goal]):
        return None, math.inf, 0
    result = shortest_path(grid, start, goal, method=method, extra_cost=extra_cost)
    if not result.found:
        return None, math.inf, result.nodes_expanded
    path = path_to_cm(result.path, static_map.prior)
    path[0] = start_cm
    path[-1] = goal_cm
    if smooth:
        path = shortcut_path(path, grid, static_map.prior)
    return path, result.cost * static_map.resolution_cm, result.nodes_expanded


class SearchAgent(Agent):
    """Plan one grid path at reset (A* or Dijkstra) and track it; see the module docstring."""

    name: ClassVar[str] = ""
    method: ClassVar[str] = "astar"
    Params: ClassVar[type[AgentParams]] = SearchParams

    def _reset(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        params: SearchParams = self.params  # type: ignore[assignment]
        with self.offline():
            self._map = StaticMap(info["map_prior"], params.margin_cm)
        self._safety = make_safety_filter(self._map, self.robot, params)
        from dpf_gym.agents.traffic import route_traffic

        with self.offline():
            self._traffic = route_traffic(
                self._map, params.traffic_weight, params.traffic_shrink, self.robot.max_speed_cm_s
            )
        self._goal = np.asarray(observation["goal"], dtype=np.float64)
        self._tracker = PathTracker(
            lookahead_cm=params.lookahead_cm,
            speed_fraction=params.speed_fraction,
        )
        self._tracker.set_safety_grid(self._map.safe_free, self._map.prior)
        self._steps_since_replan = 10**9
        start = np.asarray(observation["position"], dtype=np.float64)
        extra = self._traffic
        path, cost, expanded = plan_on_grid(
            self._map, self._map.plan_free, start, self._goal, self.method, params.smooth, extra
        )
        if path is None:  # the margin closed a passage: fall back to the env's grid
            path, cost, expanded2 = plan_on_grid(
                self._map, self._map.prior_free, start, self._goal, self.method, params.smooth,
                extra,
            )  # fmt: skip
            expanded += expanded2
        self._stats["nodes_expanded"] += expanded
        self._stats["plan_cost_cm"] = cost
        if path is None:
            self._stats["stuck"] = True
            path = start[None, :].copy()
        self._set_route(path)
        self._stats["candidate_paths_cm"] = []
        self._stats["path_net_cm"] = []
        self._stats["switch_points_cm"] = np.zeros((0, 2))

    def _set_route(self, path_cm: np.ndarray) -> None:
        self._tracker.set_path(path_cm)
        self._route = RouteSamples(path_cm, 4.0) if self.params.replan == "on_block" else None
        self._stats["planned_path_cm"] = np.asarray(path_cm, dtype=np.float64).copy()

    def _predict(self, observation: dict[str, np.ndarray], deterministic: bool) -> np.ndarray:
        position = observation["position"]
        if self._route is not None:
            self._steps_since_replan += 1
            if self._blocked(observation):
                self._replan(observation)
        command = self._tracker.command(position)
        if self._safety is not None:
            command = self._safety.filter_command(observation, command)
        return command

    # -- replanning around perceived bodies ------------------------------------------------
    def _blocked(self, observation: dict[str, np.ndarray]) -> bool:
        params: SearchParams = self.params  # type: ignore[assignment]
        mask = observation["obstacles_mask"]
        if not mask.any():
            return False
        interval = params.replan_interval_s / self.robot.control_dt_s
        if self._steps_since_replan < interval:
            return False
        position = observation["position"]
        route = self._route
        index, _, _, _ = perceived_conflict_ahead(
            route.samples_cm,
            route.arc_cm,
            self._tracker.progress_cm,
            params.block_horizon_cm,
            float(position[0]),
            float(position[1]),
            observation,
            self._map.robot_radius_cm,
            params.block_margin_cm,
            self.robot.max_speed_cm_s * params.speed_fraction,
            params.predict_s,
        )
        return index >= 0

    def _replan(self, observation: dict[str, np.ndarray]) -> None:
        params: SearchParams = self.params  # type: ignore[assignment]
        position = np.asarray(observation["position"], dtype=np.float64)
        free = stamp_perceived(
            self._map.plan_free,
            position,
            observation,
            (self._map.robot_radius_cm, params.margin_cm, params.block_margin_cm),
            self._map.origin_cm,
            self._map.resolution_cm,
            params.sweep_s,
        )
        path, cost, expanded = plan_on_grid(
            self._map, free, position, self._goal, self.method, params.smooth, self._traffic
        )
        self._stats["nodes_expanded"] += expanded
        self._stats["replans"] += 1
        self._steps_since_replan = 0
        if path is not None:
            self._set_route(path)


class AStarAgent(SearchAgent):
    """A* (octile heuristic) on the inflated static grid, then path tracking."""

    name: ClassVar[str] = "astar"
    method: ClassVar[str] = "astar"


class DijkstraAgent(SearchAgent):
    """Dijkstra (A* with a zero heuristic) on the inflated static grid, then path tracking."""

    name: ClassVar[str] = "dijkstra"
    method: ClassVar[str] = "dijkstra"
