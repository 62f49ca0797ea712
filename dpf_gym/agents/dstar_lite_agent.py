"""D* Lite agent: incremental replanning around perceived bodies (Koenig & Likhachev 2002).

S. Koenig and M. Likhachev, "D* Lite", AAAI 2002. The planner
(:class:`dpf_gym.planning.dstar_lite.DStarLite`) searches backwards from the goal on the
static map inflated by the robot radius plus ``margin_cm`` (the A* agent's grid,
:class:`~dpf_gym.agents.tracking.StaticMap`), so the first plan is A*'s in cost. Every
``update_interval_s`` (0: every control step) the agent stamps every perceived body into a
copy of that grid as a temporary obstacle (its disc inflated by the robot radius,
``margin_cm`` and ``body_margin_cm``, swept ``sweep_s`` along its velocity:
:func:`dpf_gym.planning.obstacles.stamp_discs`), hands the grid and the robot's cell to the
planner, which repairs only around the cells that changed, and when the grid changed reads
the new path, shortcut on the stamped grid. The shared
:class:`~dpf_gym.agents.tracking.PathTracker` switches to it when the path it follows has
become blocked, or when the new one is shorter by more than ``switch_gain_cm``.
``nodes_expanded`` is the planner's count of every expansion (the first search included);
``replans`` counts the switches to a new path.

Departures from the paper:

* the paper's robot moves cell to cell along the path; this one follows the smoothed path
  with the shared tracker (and, with ``safety_filter=True``, the shared velocity safety
  filter), so it can stand in a cell off the last path; the planner then repairs for the
  new start even without a change in the grid (see the planning module);
* the paper's robot always moves along the current optimal path; this one keeps the path
  it follows while that stays free unless the new one is shorter by more than
  ``switch_gain_cm``. The default 0 is nearly the paper's rule and won on the tune split
  (378 of 400 on 200 seeds per dynamic map, against 363 for 20 and 291 for ``inf``;
  docs/tuning_baselines.md); ``switch_gain_cm=inf`` (switch only when the
  followed path is blocked) is what gets the robot past a body that patrols across the
  corridor of the shortest route, where re-choosing the optimum every step flips it
  between two routes until the stuck rule ends the episode (tests/test_baselines.py);
* edge costs change only through perceived bodies (the static map is known); a body's
  stamp is a space-time approximation (its swept disc), not a time-indexed cost;
* when a stamp covers the robot's own cell (a body closing in), the cells within
  ``robot radius`` of the robot are given back to the static grid so that the search can
  leave; when a stamp cuts the goal off, the robot keeps its last path (the filter, if on,
  keeps it off the body).

``repair="scratch"`` is the ablation: the same stamps at the same moments, each answered by
a fresh A* search (:func:`dpf_gym.planning.shortest_path`), so the two differ only in
incremental repair versus search from scratch.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np

from dpf_gym.agents.astar_agent import _check_non_negative, _check_positive
from dpf_gym.agents.base import Agent, AgentParams
from dpf_gym.agents.safety import SafetyParams, check_safety_params, make_safety_filter
from dpf_gym.agents.tracking import PathTracker, StaticMap
from dpf_gym.planning.dstar_lite import DStarLite
from dpf_gym.planning.obstacles import carve_disc, stamp_perceived
from dpf_gym.planning.search import path_to_cm, shortest_path
from dpf_gym.planning.smoothing import polyline_length, segments_free, shortcut_path

__all__ = ["DStarLiteAgent", "DStarLiteParams"]


@dataclass(frozen=True)
class DStarLiteParams(SafetyParams):
    """Parameters of the D* Lite agent (plus the shared safety filter's).

    Attributes:
        margin_cm: extra inflation of the static map beyond the robot radius (cm).
        lookahead_cm: tracker look-ahead (cm).
        speed_fraction: cruising speed as a fraction of the env's maximum speed.
        smooth: shortcut each grid path on the stamped grid.
        body_margin_cm: clearance added to a perceived body's stamp beyond the robot radius
            and ``margin_cm`` (cm).
        sweep_s: how far along its velocity a body is stamped (s).
        update_interval_s: time between two stamp-and-repair updates (s); 0: every step.
        repair: ``"incremental"`` (D* Lite) or ``"scratch"`` (A* from scratch: the ablation).
        switch_gain_cm: while the path being followed is still free on the stamped grid, a
            new path replaces it only if it is shorter by more than this (cm; ``inf``: only
            when the followed path becomes blocked).

    Defaults tuned on the tune split (``scripts/tune_baselines.py``, docs/tuning_baselines.md).
    """

    safety_filter: bool = True
    margin_cm: float = 2.0
    lookahead_cm: float = 12.0
    speed_fraction: float = 1.0
    smooth: bool = True
    body_margin_cm: float = 3.0
    sweep_s: float = 1.0
    update_interval_s: float = 0.0
    repair: Literal["incremental", "scratch"] = "incremental"
    switch_gain_cm: float = 0.0

    def __post_init__(self) -> None:
        owner = type(self).__name__
        check_safety_params(self)
        _check_positive(owner, lookahead_cm=self.lookahead_cm)
        _check_non_negative(
            owner,
            margin_cm=self.margin_cm,
            body_margin_cm=self.body_margin_cm,
            sweep_s=self.sweep_s,
            update_interval_s=self.update_interval_s,
        )
        if not 0 < self.speed_fraction <= 1:
            raise ValueError(f"{owner}.speed_fraction={self.speed_fraction!r} must be in (0, 1]")
        gain = self.switch_gain_cm
        if isinstance(gain, bool) or not isinstance(gain, (int, float)) or not gain >= 0:
            raise ValueError(f"{owner}.switch_gain_cm={gain!r} must be a number >= 0 (inf allowed)")
        if not isinstance(self.smooth, bool):
            raise ValueError(f"{owner}.smooth={self.smooth!r} must be true or false")
        if self.repair not in ("incremental", "scratch"):
            raise ValueError(f"{owner}.repair={self.repair!r} must be 'incremental' or 'scratch'")


class DStarLiteAgent(Agent):
    """D* Lite on the inflated grid with perceived bodies stamped in; see the module docstring."""

    name: ClassVar[str] = "dstar_lite"
    Params: ClassVar[type[AgentParams]] = DStarLiteParams

    def _reset(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        params: DStarLiteParams = self.params  # type: ignore[assignment]
        with self.offline():
            self._map = StaticMap(info["map_prior"], params.margin_cm)
        self._safety = make_safety_filter(self._map, self.robot, params)
        self._goal = np.asarray(observation["goal"], dtype=np.float64)
        start = np.asarray(observation["position"], dtype=np.float64)
        self._tracker = PathTracker(
            lookahead_cm=params.lookahead_cm,
            speed_fraction=params.speed_fraction,
        )
        self._tracker.set_safety_grid(self._map.safe_free, self._map.prior)
        base = self._map.endpoint_grid(self._map.plan_free, start, self._goal)
        if not (base[self._map.cell(start)] and base[self._map.cell(self._goal)]):
            base = self._map.endpoint_grid(self._map.prior_free, start, self._goal)
        self._base = base
        self._goal_cell = self._map.cell(self._goal)
        self._grid = base
        self._steps_since_update = 10**9
        self._stats["plan_cost_cm"] = float("inf")
        self._planner: DStarLite | None = None
        path = None
        start_cell = self._map.cell(start)
        if base[start_cell] and base[self._goal_cell]:
            if params.repair == "incremental":
                self._planner = DStarLite(base, start_cell, self._goal_cell)
                self._stats["nodes_expanded"] += self._planner.plan()
                cells, cost = self._planner.path()
            else:
                result = shortest_path(base, start_cell, self._goal_cell, method="astar")
                self._stats["nodes_expanded"] += result.nodes_expanded
                cells, cost = result.path, result.cost
            if len(cells):
                path = self._to_cm(cells, start, base)
                self._stats["plan_cost_cm"] = cost * self._map.resolution_cm
        if path is None:
            self._stats["stuck"] = True
            path = start[None, :].copy()
        self._set_path(path)
        self._stats["candidate_paths_cm"] = []
        self._stats["path_net_cm"] = []
        self._stats["switch_points_cm"] = np.zeros((0, 2))

    def _to_cm(self, cells: np.ndarray, position: np.ndarray, grid: np.ndarray) -> np.ndarray:
        path = path_to_cm(cells, self._map.prior)
        path[0] = position
        path[-1] = self._goal
        if self.params.smooth:
            path = shortcut_path(path, grid, self._map.prior)
        return path

    def _set_path(self, path_cm: np.ndarray) -> None:
        self._tracker.set_path(path_cm)
        self._stats["planned_path_cm"] = np.asarray(path_cm, dtype=np.float64).copy()

    def _stamped(self, observation: dict[str, np.ndarray], position: np.ndarray) -> np.ndarray:
        params: DStarLiteParams = self.params  # type: ignore[assignment]
        if not (observation["obstacles_mask"] > 0.5).any():
            return self._base
        grid = stamp_perceived(
            self._base,
            position,
            observation,
            (self._map.robot_radius_cm, params.margin_cm, params.body_margin_cm),
            self._map.origin_cm,
            self._map.resolution_cm,
            params.sweep_s,
        )
        for point in (position, self._goal):
            if not grid[self._map.cell(point)]:
                grid = carve_disc(
                    grid,
                    self._base,
                    point,
                    self._map.robot_radius_cm,
                    self._map.origin_cm,
                    self._map.resolution_cm,
                )
        return grid

    def _update(self, observation: dict[str, np.ndarray]) -> None:
        params: DStarLiteParams = self.params  # type: ignore[assignment]
        position = np.asarray(observation["position"], dtype=np.float64)
        grid = self._stamped(observation, position)
        changed = grid is not self._grid and not np.array_equal(grid, self._grid)
        cell = self._map.cell(position)
        if not grid[cell]:  # the robot stands on a cell its own grid blocks: wait for it
            return
        if params.repair == "incremental":
            if self._planner is None:
                return
            self._stats["nodes_expanded"] += self._planner.update(cell, grid if changed else None)
            if not changed:
                return
            cells, cost = self._planner.path()
        else:
            if not changed:
                return
            result = shortest_path(grid, cell, self._goal_cell, method="astar")
            self._stats["nodes_expanded"] += result.nodes_expanded
            cells, cost = result.path, result.cost
        self._grid = grid
        if not len(cells):
            return
        path = self._to_cm(cells, position, grid)
        if self._current_path_free(grid):
            gain = self._tracker.remaining_cm - polyline_length(path)
            if not gain > params.switch_gain_cm:
                return  # commit to the path being followed (no flip-flopping)
        self._set_path(path)
        self._stats["replans"] += 1
        self._stats["plan_cost_cm"] = cost * self._map.resolution_cm

    def _current_path_free(self, grid: np.ndarray) -> bool:
        """Whether the rest of the followed path (from the robot's projection) is free."""
        tracker = self._tracker
        path, cum = tracker.path_cm, tracker.cum_cm
        if len(path) < 2:
            return False
        progress = tracker.progress_cm
        here = np.array(
            [np.interp(progress, cum, path[:, 0]), np.interp(progress, cum, path[:, 1])]
        )
        ahead = path[cum > progress]
        points = np.vstack([here[None, :], ahead])
        if len(points) < 2:
            return True
        return bool(segments_free(grid, points[:-1], points[1:], self._map.prior).all())

    def _predict(self, observation: dict[str, np.ndarray], deterministic: bool) -> np.ndarray:
        params: DStarLiteParams = self.params  # type: ignore[assignment]
        self._steps_since_update += 1
        if self._steps_since_update * self.robot.control_dt_s >= params.update_interval_s - 1e-9:
            self._steps_since_update = 0
            self._update(observation)
        position = observation["position"]
        command = self._tracker.command(position)
        if self._safety is not None:
            command = self._safety.filter_command(observation, command)
        return command
