"""The ``oracle``: optimal arrival with the true future of the moving bodies (privileged).

It is the benchmark's yardstick, not a competitor: it reads the env's privileged channel
(``info["future_bodies"]``, every body's position at every control period), which no other
agent may know (docs/design.md, the fairness boundary), and says how early the goal can be
reached without any contact. Every table marks its rows "(privileged)".

Planning: Safe Interval Path Planning (M. Phillips and M. Likhachev, "SIPP: Safe Interval
Path Planning for Dynamic Environments", ICRA 2011) in :mod:`dpf_gym.planning.sipp`, once at
reset, from the robot's exact start to the goal's cell, at the robot's full speed with wait
actions. The module docstring there lists the discretisation and every departure from the
paper (16-connected grid, exact static-time heuristic, continuous time with obstacles
sampled at the control period, exact transit checks, goal reached on arrival).

Execution: at control step ``k`` the agent commands the chord to the plan's position at
step ``k + 1``, ``v = (p_plan(k+1) - p_robot) / dt`` (clipped to the speed limit), so a
holonomic robot follows the timed path exactly, corners cut by at most half a period's
travel. If the robot is ever more than ``replan_drift_cm`` from the plan (a contact, a
clipped command), it plans again from where it stands at the current step: one replan.

Margins (what makes execution contact-free although the plan is discrete):

* ``static_margin_cm`` (1.5 cm): every move's segment keeps the disc this far from blocks,
  measured on the 1 cm clearance grid of the map prior (whose own error is under 1 cm).
* ``dynamic_margin_cm`` (2 cm): at every control step the robot's planned position clears
  every body's footprint by this much. Between two steps a body moves at most
  ``speed * dt`` (0.9 cm at 9 cm/s) and the robot 0.8 cm, and the chord cuts a corner by at
  most 0.4 cm, so a contact in between needs more than the margin.

Discretisation slack (what "optimal" is relative to): the path is a 16-connected chain of
``cell_cm`` cells, at most 2.8% longer than the straight line between its ends, plus the
margins and the first and last part-cells (the goal counts as reached at its cell's centre,
at most ``cell_cm / sqrt(2)`` from it). Against an agent that drives any-angle paths at
full speed the oracle may be later by about 3% of the travel time plus a few periods:
:data:`TRAVEL_TIME_SLACK` is the bound the tests hold it to.

If no safe timed path exists within the horizon (for example a body faster than the robot
that runs it down, or a body that parks on the only route), ``stats()["oracle_solvable"]`` is
False and the robot drives the timed path to the reached state nearest the goal (by static
travel time), then stands still: a best effort, never a claim of safety.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from dpf_gym.agents.base import Agent, AgentParams
from dpf_gym.planning.sipp import (
    SippMap,
    SippResult,
    build_sipp_map,
    plan_sipp,
    safe_intervals,
)

__all__ = ["OracleAgent", "OracleParams", "TRAVEL_TIME_SLACK"]

#: (relative, absolute s): the oracle's travel time is at most ``(1 + rel) * t + abs`` for any
#: other agent's successful travel time ``t`` on the same seed (see the module docstring)
TRAVEL_TIME_SLACK = (0.03, 1.0)


@dataclass(frozen=True)
class OracleParams(AgentParams):
    """Parameters of the oracle (chosen on the ``tune`` split).

    Attributes:
        cell_cm: SIPP grid cell (cm); at most 7 cm, so the goal cell's centre lies within
            the env's 5 cm goal tolerance.
        static_margin_cm: clearance kept from blocks and the map edge beyond the radius.
        dynamic_margin_cm: clearance kept from moving bodies beyond the radius, at every
            control step.
        replan_drift_cm: distance from the plan that triggers a replan.
        max_expansions: search budget (states expanded) per plan.
    """

    cell_cm: float = 5.0
    static_margin_cm: float = 1.5
    dynamic_margin_cm: float = 2.0
    replan_drift_cm: float = 1.0
    max_expansions: int = 2_000_000

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for name in ("cell_cm", "static_margin_cm", "dynamic_margin_cm", "replan_drift_cm"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"{owner}.{name}={value!r} is invalid: must be a number")
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"{owner}.{name}={value!r} is invalid: must be finite and >= 0")
        if not 0.5 <= self.cell_cm <= 7.0:
            raise ValueError(
                f"{owner}.cell_cm={self.cell_cm!r} is invalid: must be in [0.5, 7] cm (the goal "
                "cell's centre must lie within the env's 5 cm goal tolerance)"
            )
        if self.replan_drift_cm <= 0:
            raise ValueError(f"{owner}.replan_drift_cm={self.replan_drift_cm!r} must be > 0")
        if (
            isinstance(self.max_expansions, bool)
            or not isinstance(self.max_expansions, int)
            or self.max_expansions < 1
        ):
            raise ValueError(f"{owner}.max_expansions={self.max_expansions!r} must be an int >= 1")


class OracleAgent(Agent):
    """SIPP on the bodies' true future; see the module docstring."""

    name: ClassVar[str] = "oracle"
    Params: ClassVar[type[AgentParams]] = OracleParams
    privileged: ClassVar[bool] = True
    params: OracleParams

    #: (occupancy digest, resolution, cell, margin, radius) -> SippMap (per-map preprocessing)
    _maps: ClassVar[dict[tuple, SippMap]] = {}

    @classmethod
    def clear_cache(cls) -> None:
        cls._maps.clear()

    def _sipp_map(self, prior: dict[str, Any]) -> SippMap:
        occupancy = np.ascontiguousarray(prior["occupancy"], dtype=bool)
        key = (
            hashlib.sha1(occupancy.tobytes()).hexdigest(),
            occupancy.shape,
            float(prior["resolution_cm"]),
            float(prior["width_cm"]),
            float(prior["height_cm"]),
            self.params.cell_cm,
            self.params.static_margin_cm,
            self.robot.radius_cm,
        )
        grid = self._maps.get(key)
        if grid is None:
            with self.offline():
                grid = build_sipp_map(
                    prior, self.params.cell_cm, self.params.static_margin_cm, self.robot.radius_cm
                )
            if len(self._maps) > 16:
                self._maps.clear()
            self._maps[key] = grid
        return grid

    def _reset(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        future = info.get("future_bodies")
        if not isinstance(future, dict) or "position_cm" not in future:
            raise ValueError(
                "the oracle is a privileged agent: its reset info needs 'future_bodies' (make "
                "the env with gym.make(id, privileged_info=True) and pass that entry along; "
                "dpf_gym.evaluation.run_episode does this for agents with privileged = True)"
            )
        if "map_prior" not in info:
            raise ValueError("the oracle needs info['map_prior'] (the static map) at reset")
        dt = float(future.get("control_dt_s", self.robot.control_dt_s))
        if abs(dt - self.robot.control_dt_s) > 1e-12:
            raise ValueError(
                f"future_bodies has a period of {dt} s but the robot's control period is "
                f"{self.robot.control_dt_s} s; they must come from the same env"
            )
        self._positions = np.ascontiguousarray(future["position_cm"], dtype=np.float64)
        self._half = np.ascontiguousarray(future["half_extent_cm"], dtype=np.float64)
        self._circle = np.ascontiguousarray(future["is_circle"], dtype=bool)
        self._grid = self._sipp_map(info["map_prior"])
        self._intervals = safe_intervals(
            self._grid, self._positions, self._half, self._circle, self.params.dynamic_margin_cm
        )
        self._goal = np.asarray(observation["goal"], dtype=np.float64).copy()
        self._step = 0
        self._plan = self._make_plan(np.asarray(observation["position"], dtype=np.float64), 0)
        self._stats["oracle_solvable"] = bool(self._plan.found)
        self._stats["oracle_reason"] = self._plan.reason
        self._stats["oracle_planned_arrival_s"] = self._plan.arrival_steps * self.robot.control_dt_s

    def _make_plan(self, position: np.ndarray, step: int) -> SippResult:
        plan = plan_sipp(
            self._grid,
            self._intervals,
            self._positions,
            self._half,
            self._circle,
            position,
            self._goal,
            self.robot.max_speed_cm_s * self.robot.control_dt_s,
            start_step=float(step),
            max_expansions=self.params.max_expansions,
        )
        self._stats["nodes_expanded"] += plan.expansions
        self._stats["planned_path_cm"] = plan.points_cm.copy()
        return plan

    def _predict(self, observation: dict[str, np.ndarray], deterministic: bool) -> np.ndarray:
        position = np.asarray(observation["position"], dtype=np.float64)
        step = self._step
        self._step += 1
        expected = self._plan.position_at(step)
        if np.hypot(*(position - expected)) > self.params.replan_drift_cm:
            self._plan = self._make_plan(position, step)
            self._stats["replans"] += 1
        target = self._plan.position_at(step + 1)
        velocity = (target - position) / self.robot.control_dt_s
        speed = float(np.hypot(*velocity))
        limit = self.robot.max_speed_cm_s
        if speed > limit:
            velocity *= limit / speed
        return velocity / limit
