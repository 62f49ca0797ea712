"""``dpf_plus``: Dynamic D-PF with the changes that measured better on the tune split.

Every departure from ``dpf`` (the paper's method) is a field of
:class:`~dpf_gym.agents.dpf.plus_params.DPFPlusParams` with its ablation, and
docs/tuning_dpf_plus.md logs each one: what it changes, why, its tune-split evidence and
the spec that turns it off. In brief:

* ``local_controller="orca"``: the shared pure-pursuit tracker's command goes through the
  ORCA layer (``orca``, :class:`~dpf_gym.agents.orca_agent.ORCALocalLayer`) instead of the
  potential field and the safety filter;
* ``replan=false``; ``taut_passes=4`` (every candidate pulled taut);
* ``switch_cost="time"``: a switch compares length plus the predicted wait for the bodies;
* ``join_range_cm=150``: a switch may join another candidate from where the robot stands;
* ``block_predict_s=1``: the blocking test extrapolates the bodies for at most 1 s;
* ``yielding``: wait before a body's crossing, except in the open;
* ``traffic``: the route costs add the time the robot was seen to lose on each stretch.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from dpf_gym.agents.base import AgentParams
from dpf_gym.agents.dpf.agent import DynamicDPFAgent
from dpf_gym.agents.dpf.paths import Route
from dpf_gym.agents.dpf.plus_params import DPFPlusParams
from dpf_gym.agents.dpf.selection import time_cost
from dpf_gym.agents.dpf.tracker import pursuit_command
from dpf_gym.agents.tracking import StaticMap
from dpf_gym.agents.traffic import route_traffic
from dpf_gym.planning.fields import sample_grid
from dpf_gym.planning.obstacles import perceived_conflict_ahead
from dpf_gym.planning.smoothing import taut_path

__all__ = ["DynamicDPFPlusAgent"]


class DynamicDPFPlusAgent(DynamicDPFAgent):
    """``dpf_plus``: Dynamic D-PF with the departures of :class:`DPFPlusParams` (see the
    module docstring and docs/tuning_dpf_plus.md)."""

    name: ClassVar[str] = "dpf_plus"
    Params: ClassVar[type[AgentParams]] = DPFPlusParams

    def __init__(self, observation_space: Any, action_space: Any, **params: Any) -> None:
        super().__init__(observation_space, action_space, **params)
        if self.params.local_controller == "orca":  # fail now, naming the extra
            from dpf_gym.agents.orca_agent import navground_core

            navground_core()

    # -- the hooks of DynamicDPFAgent ------------------------------------------------------
    def _traffic_grid(self, static_map: StaticMap) -> np.ndarray | None:
        traffic = self.params.traffic
        return route_traffic(static_map, traffic.weight, traffic.shrink, self.robot.max_speed_cm_s)

    def _reset_local_layer(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        self._orca = None
        self._yield_steps = 0
        if self.params.local_controller == "orca":
            from dpf_gym.agents.orca_agent import ORCALocalLayer

            with self.offline():
                self._orca = ORCALocalLayer(
                    info["map_prior"],
                    self.robot,
                    self.params.orca,
                    len(observation["obstacles_mask"]),
                )

    def _shape_candidates(self, paths: list[np.ndarray]) -> list[np.ndarray]:
        passes = self.params.taut_passes
        if passes <= 0:
            return paths
        return [
            taut_path(path, self._plan_free, self._map.prior, max_passes=passes) for path in paths
        ]

    def _block_predict_s(self) -> float:
        params: DPFPlusParams = self.params  # type: ignore[assignment]
        return params.predict_s if params.block_predict_s is None else params.block_predict_s

    def _join_range_cm(self) -> float:
        params: DPFPlusParams = self.params  # type: ignore[assignment]
        return params.join_range_cm or params.paths.max_link_cm

    def _timed(self) -> bool:
        return self.params.switch_cost == "time"

    def _switch_cost(
        self, route: Route, progress_cm: float, observation: dict[str, np.ndarray]
    ) -> float:
        params: DPFPlusParams = self.params  # type: ignore[assignment]
        if params.switch_cost != "time":
            return self._route_cost(route, progress_cm, observation)
        return time_cost(
            route,
            progress_cm,
            observation,
            params,
            self._map.robot_radius_cm,
            self._speed_cm_s,
            params.wait_horizon_s,
        )

    def _command(
        self, observation: dict[str, np.ndarray], route: Route, px: float, py: float, seen: bool
    ) -> np.ndarray:
        if self.params.local_controller == "potential_field":
            return super()._command(observation, route, px, py, seen)
        # a switch or a replan just replaced the route: project onto the new one
        # (otherwise the projection and carrot of this step stand)
        if self._route is not route:
            self._tracker.update(observation["position"])
        return self._tracker_command(observation, px, py, seen)

    # -- the tracker through the ORCA layer (or the safety filter) -------------------------
    def _tracker_command(
        self, observation: dict[str, np.ndarray], px: float, py: float, seen: bool
    ) -> np.ndarray:
        """``local_controller`` ``"tracker"`` or ``"orca"``: the shared pure-pursuit tracker
        on the selected route (its carrot for this step), then the ORCA layer or the safety
        filter; no potential-field forces, so no zig-zag near block corners. ``seen``:
        whether the observation holds a perceived body."""
        max_speed = self.robot.max_speed_cm_s
        want = pursuit_command(
            self._tracker,
            px,
            py,
            max_speed,
            lambda: seen and self._yield_to_crossing(observation, px, py),
        )
        if want is None:
            return np.zeros(2, dtype=np.float32)
        want_x, want_y = want
        if self._orca is not None:
            out = self._orca.command(observation, np.array([want_x, want_y]))
            want_x, want_y = float(out[0]), float(out[1])
            self._last_command = (want_x, want_y)
        elif self._safety is not None and seen:
            want_x, want_y = self._safety.filter(observation, want_x, want_y)
        return np.array([want_x / max_speed, want_y / max_speed], dtype=np.float32)

    def _yield_to_crossing(self, observation: dict[str, np.ndarray], px: float, py: float) -> bool:
        """``yielding``: whether to wait for a body about to cross the route ahead (called
        only when the observation holds a perceived body)."""
        params: DPFPlusParams = self.params  # type: ignore[assignment]
        rule = params.yielding
        if rule.horizon_cm <= 0.0:
            self._yield_steps = 0
            return False
        route = self._route.samples
        progress = self._tracker.progress_cm
        index, body, lo, hi = perceived_conflict_ahead(
            route.samples_cm,
            route.arc_cm,
            progress,
            rule.horizon_cm,
            px,
            py,
            observation,
            self._map.robot_radius_cm,
            params.block_margin_cm,
            self._speed_cm_s,
            params.predict_s,
        )
        if hi - lo < 2:
            self._yield_steps = 0
            return False
        crossing = False
        samples = route.samples_cm
        # not yet in its way: the first conflict at least a robot radius ahead
        if index >= 0 and route.arc_cm[index] - progress >= self._map.robot_radius_cm:
            a = samples[max(index - 1, lo)]
            b = samples[min(index + 1, hi - 1)]
            tx, ty = float(b[0] - a[0]), float(b[1] - a[1])
            vx, vy = (float(v) for v in observation["obstacles_vel"][body])
            norms = math.hypot(tx, ty) * math.hypot(vx, vy)
            crossing = norms > 1e-9 and abs(tx * vx + ty * vy) < math.sqrt(0.5) * norms
        if (
            crossing
            and rule.open_clearance_cm is not None
            and self._prior_clearance_cm(samples[index]) >= rule.open_clearance_cm
        ):
            self._yield_steps = 0
            return False  # in the open: ORCA goes round the body
        if crossing and self._yield_steps * self.robot.control_dt_s < rule.max_s:
            self._yield_steps += 1
            return True
        if not crossing:
            self._yield_steps = 0
        return False

    def _prior_clearance_cm(self, point_cm: np.ndarray) -> float:
        """The map prior's clearance (cm, from the static field) at the cell of ``point_cm``."""
        field = self._map.field
        return float(
            sample_grid(
                field.clearance_cm,
                float(point_cm[0]),
                float(point_cm[1]),
                field.origin_cm[0],
                field.origin_cm[1],
                field.resolution_cm,
            )
        )
