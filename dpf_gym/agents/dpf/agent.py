"""The ``dpf`` agent: Dynamic D-PF as the paper has it, from the parts of this package.

Reset: the candidate paths and the path-net (:mod:`~dpf_gym.agents.dpf.paths`), eq. 6 picks
one (:mod:`~dpf_gym.agents.dpf.selection`). Each step: the blocking test and, when a body
blocks the route, a switch or a replan (:mod:`~dpf_gym.agents.dpf.switching`), then the
potential-field controller and the safety filter (:mod:`~dpf_gym.agents.dpf.tracker`).
``dpf_plus`` (:mod:`~dpf_gym.agents.dpf.plus`) overrides the hooks marked below.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any, ClassVar

import numpy as np

from dpf_gym.agents.astar_agent import plan_on_grid
from dpf_gym.agents.base import Agent, AgentParams
from dpf_gym.agents.dpf.params import DPFParams
from dpf_gym.agents.dpf.paths import Route, generate_candidates
from dpf_gym.agents.dpf.selection import eq6_cost
from dpf_gym.agents.dpf.switching import Candidates, blocked, switch_options
from dpf_gym.agents.dpf.tracker import potential_field_command
from dpf_gym.agents.safety import make_safety_filter
from dpf_gym.agents.tracking import PathTracker, StaticMap
from dpf_gym.planning.alternatives import build_path_net
from dpf_gym.planning.obstacles import stamp_perceived

__all__ = ["DynamicDPFAgent"]


class DynamicDPFAgent(Agent):
    """Dynamic D-PF: candidate paths, path-net, eq. 6 selection, switching; see
    :mod:`dpf_gym.agents.dpf`."""

    name: ClassVar[str] = "dpf"
    Params: ClassVar[type[AgentParams]] = DPFParams

    # -- hooks (dpf_plus overrides them) ---------------------------------------------------
    def _traffic_grid(self, static_map: StaticMap) -> np.ndarray | None:
        """The traffic prior's cost per cm of each cell (None: none, the paper's costs)."""
        return None

    def _reset_local_layer(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        """Build a local layer other than the potential field and its state (none here)."""

    def _shape_candidates(self, paths: list[np.ndarray]) -> list[np.ndarray]:
        """The candidates as the routes use them (as generated here)."""
        return paths

    def _block_predict_s(self) -> float:
        """The prediction cap of the blocking test."""
        return self.params.predict_s  # type: ignore[attr-defined]

    def _join_range_cm(self) -> float:
        """The longest direct join from the robot onto another candidate when switching."""
        return self.params.paths.max_link_cm  # type: ignore[attr-defined]

    def _timed(self) -> bool:
        """Whether switching compares predicted waits instead of eq. 6."""
        return False

    def _switch_cost(
        self, route: Route, progress_cm: float, observation: dict[str, np.ndarray]
    ) -> float:
        """What a switch compares for the rest of a route (eq. 6 here)."""
        return self._route_cost(route, progress_cm, observation)

    def _command(
        self, observation: dict[str, np.ndarray], route: Route, px: float, py: float, seen: bool
    ) -> np.ndarray:
        """The step's action: the potential field on the route, then the safety filter."""
        params: DPFParams = self.params  # type: ignore[assignment]
        max_speed = self.robot.max_speed_cm_s
        want = potential_field_command(
            observation,
            self._tracker,
            self._map,
            params,
            max_speed,
            self._last_command,
            self._safety,
        )
        if want is None:
            return np.zeros(2, dtype=np.float32)
        self._last_command = want
        scale = 1.0 / max_speed
        return np.array([want[0] * scale, want[1] * scale], dtype=np.float32)

    # -- reset: path generation, path-net, selection ---------------------------------------
    def _reset(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        params: DPFParams = self.params  # type: ignore[assignment]
        with self.offline():
            self._map = static_map = StaticMap(info["map_prior"], params.margin_cm)
            self._potential = static_map.static_potential(
                params.k_rep_cm2, params.static_d0_cm, params.rho_min_cm
            )
        self._safety = make_safety_filter(static_map, self.robot, params)
        with self.offline():
            traffic = self._traffic_grid(static_map)
        self._reset_local_layer(observation, info)
        self._goal = np.asarray(observation["goal"], dtype=np.float64)
        start = np.asarray(observation["position"], dtype=np.float64)
        self._tracker = PathTracker(
            lookahead_cm=params.local.lookahead_cm, speed_fraction=params.local.speed_fraction
        )
        self._tracker.set_safety_grid(static_map.safe_free, static_map.prior)
        self._speed_cm_s = self.robot.max_speed_cm_s * params.local.speed_fraction
        self._step = 0
        self._last_command: tuple[float, float] | None = None
        self._blocked_steps = 0
        self._last_eval_step = -(10**9)
        self._switch_points: list[np.ndarray] = []
        self._stats["switch_points_cm"] = np.zeros((0, 2))

        candidates, self._plan_free = generate_candidates(
            static_map, start, self._goal, params.paths
        )
        if candidates is None:
            self._stats["stuck"] = True
            net = build_path_net([], self._plan_free, static_map.prior)
            self._found = Candidates([], [], net, static_map, self._potential, traffic)
            self._set_route(Route(start[None, :], self._potential, static_map, -1, traffic=traffic))
            self._publish_plan()
            return
        self._stats["nodes_expanded"] += candidates.nodes_expanded
        paths = self._shape_candidates(list(candidates.paths_cm))
        net = build_path_net(
            paths, self._plan_free, static_map.prior, **params.paths.path_net_kwargs()
        )
        routes = [
            Route(path, self._potential, static_map, index, traffic=traffic)
            for index, path in enumerate(paths)
        ]
        self._found = Candidates(paths, routes, net, static_map, self._potential, traffic)
        # eq. 6 over the candidates, with the bodies perceived now
        costs = [self._route_cost(route, 0.0, observation) for route in routes]
        self._stats["candidate_costs_cm"] = np.array(costs)
        self._set_route(routes[int(np.argmin(costs))])
        self._publish_plan()

    def _publish_plan(self) -> None:
        self._stats["candidate_paths_cm"] = [p.copy() for p in self._found.paths]
        self._stats["path_net_cm"] = self._found.net.polylines()

    def _set_route(self, route: Route, progress_cm: float = 0.0) -> None:
        self._route = route
        self._tracker.set_path(route.path_cm, progress_cm)
        self._stats["planned_path_cm"] = route.path_cm.copy()
        self._stats["selected_path"] = route.base

    def _route_cost(
        self, route: Route, progress_cm: float, observation: dict[str, np.ndarray]
    ) -> float:
        """Eq. 6 on the rest of a route (:func:`~dpf_gym.agents.dpf.selection.eq6_cost`)."""
        return eq6_cost(
            route,
            progress_cm,
            observation,
            self.params,  # type: ignore[arg-type]
            self._map.robot_radius_cm,
            self._speed_cm_s,
        )

    # -- per step ------------------------------------------------------------------------
    def _predict(self, observation: dict[str, np.ndarray], deterministic: bool) -> np.ndarray:
        self._step += 1
        position = observation["position"]
        px, py = float(position[0]), float(position[1])
        tracker = self._tracker
        tracker.update(position)
        route = self._route
        mask = observation["obstacles_mask"]
        seen = any(mask.tolist())  # mask.any() at a fraction of its call cost on 8 rows
        if seen and self._found.paths:
            if self._blocked(observation, route, tracker.progress_cm):
                self._blocked_steps += 1
                self._on_block(observation)
            else:
                self._blocked_steps = 0
        return self._command(observation, route, px, py, seen)

    def _blocked(
        self, observation: dict[str, np.ndarray], route: Route, progress_cm: float
    ) -> bool:
        params: DPFParams = self.params  # type: ignore[assignment]
        return blocked(
            observation,
            route,
            progress_cm,
            params.block_horizon_cm,
            params.block_margin_cm,
            self._map.robot_radius_cm,
            self._speed_cm_s,
            self._block_predict_s(),
        )

    # -- switching -----------------------------------------------------------------------
    def _on_block(self, observation: dict[str, np.ndarray]) -> None:
        params: DPFParams = self.params  # type: ignore[assignment]
        interval = params.reevaluate_s / self.robot.control_dt_s
        if self._step - self._last_eval_step < interval:
            return
        self._last_eval_step = self._step
        progress = self._tracker.progress_cm
        timed = self._timed()
        stay = self._switch_cost(self._route, progress, observation)
        best_cost, best_route, best_point, best_kind = math.inf, None, None, None
        options = self._switch_options(observation) if params.switching else ()
        for option, point, kind in options:
            if not timed and self._blocked(observation, option, 0.0):
                continue  # "time" counts the option's own wait instead
            cost = self._switch_cost(option, 0.0, observation)
            if cost < best_cost:
                best_cost, best_route, best_point, best_kind = cost, option, point, kind
        if best_route is not None and best_cost < stay - params.switch_hysteresis_cm:
            self._set_route(best_route)
            self._stats["switches"] += 1
            self._stats["switches_link"] += int(best_kind == "link")
            self._switch_points.append(np.asarray(best_point, dtype=np.float64))
            self._stats["switch_points_cm"] = np.array(self._switch_points)
            self._blocked_steps = 0
            return
        if params.replan and self._blocked_steps * self.robot.control_dt_s >= params.replan_after_s:
            self._replan(observation)

    def _switch_options(
        self, observation: dict[str, np.ndarray]
    ) -> Iterator[tuple[Route, np.ndarray, str]]:
        """:func:`~dpf_gym.agents.dpf.switching.switch_options` from where the robot stands."""
        return switch_options(
            self._found,
            np.asarray(observation["position"], dtype=np.float64),
            self._route,
            self._tracker.progress_cm,
            self.params.block_horizon_cm,  # type: ignore[attr-defined]
            self._join_range_cm(),
            self._timed(),
        )

    def _replan(self, observation: dict[str, np.ndarray]) -> None:
        """Every alternative blocked too long: search around the perceived bodies."""
        params: DPFParams = self.params  # type: ignore[assignment]
        position = np.asarray(observation["position"], dtype=np.float64)
        free = stamp_perceived(
            self._plan_free,
            position,
            observation,
            (self._map.robot_radius_cm, params.margin_cm, params.block_margin_cm),
            self._map.origin_cm,
            self._map.resolution_cm,
            1.0,
        )
        path, _cost, expanded = plan_on_grid(self._map, free, position, self._goal, "astar")
        self._stats["nodes_expanded"] += expanded
        self._stats["replans"] += 1
        self._blocked_steps = 0
        if path is not None:
            found = self._found
            self._set_route(Route(path, found.potential, self._map, -1, traffic=found.traffic))
