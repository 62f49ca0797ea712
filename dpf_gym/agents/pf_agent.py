"""Plain artificial potential field (Khatib 1986), the reactive baseline that Dynamic D-PF fixes.

The robot moves along the normalised total force (the paper's Algorithm 2, corrected as
docs/design.md's errata of the paper say), at ``speed_fraction`` of the maximum speed (the paper normalises
the force to magnitude 1), into the goal (see :mod:`dpf_gym.agents.tracking` for why no
ramp):

* attraction to the goal, the standard conic-quadratic form (Choset et al., *Principles of
  Robot Motion*, 2005, sec. 4.1): ``F_att = k_attr * (goal - x)`` within
  ``attraction_radius_cm`` of the goal (quadratic potential, the paper's eq. 1), of constant
  magnitude ``k_attr * attraction_radius_cm`` beyond it (conic potential), so the far goal
  does not drown the repulsion;
* repulsion from the static blocks, Khatib's ``F_rep = k_rep * (1/rho - 1/d0) / rho**2 * n``
  for surface clearance ``rho < d0``, with ``rho`` and the direction ``n`` (away from the
  nearest block, ``curPos - obs``) read from one distance transform of the static grid
  computed at reset (:func:`dpf_gym.planning.fields.static_field`); per step it is a table
  lookup;
* the same repulsion from every perceived moving body, at its current position (a plain
  potential field has no prediction).

Default parameters (a standard parameterisation, not tuned to the trap): ``k_attr = 0.02``
/cm with ``attraction_radius_cm = 50`` (unit attraction far from the goal), ``d0 = 30`` cm
(three robot radii), ``k_rep = 150`` cm^2, which balances the unit attraction at a
stand-off of 5 cm from a wall. Any potential field whose repulsion is local (``d0`` smaller
than the trap) has a minimum inside a cup that opens toward the start, whatever its gains:
on ``dpf_gym/Static300x150-v0`` the robot drives into the U-shaped block and stops there.

Local minimum detection: the agent reports ``stuck`` in its statistics when its best
distance to the goal has not improved by ``min_progress_cm`` over the last
``stuck_window_s`` seconds (settling at a minimum or oscillating around it). It does not end
the episode: the env judges ``stuck`` for every agent alike
(:class:`~dpf_gym.config.EpisodeConfig`'s ``stuck_window_s`` and ``stuck_progress_cm``).

With ``safety_filter=True`` the command goes through the shared velocity safety filter
(:mod:`dpf_gym.agents.safety`), as for every planner.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numba import njit

from dpf_gym.agents.astar_agent import _check_non_negative, _check_positive
from dpf_gym.agents.base import Agent, AgentParams
from dpf_gym.agents.safety import SafetyParams, check_safety_params, make_safety_filter
from dpf_gym.agents.tracking import StaticMap
from dpf_gym.planning.fields import moving_repulsion, static_repulsion

__all__ = ["PotentialFieldAgent", "PotentialFieldParams", "potential_field_force"]


@dataclass(frozen=True)
class PotentialFieldParams(SafetyParams):
    """Parameters of the plain potential field.

    Attributes:
        k_attr_per_cm: attraction gain (1/cm).
        attraction_radius_cm: distance to the goal beyond which the attraction is conic.
        k_rep_cm2: repulsion gain (cm^2), static blocks and moving bodies.
        d0_cm: influence distance of the repulsion (surface clearance, cm).
        rho_min_cm: floor of the clearance in the force (keeps it finite on contact).
        speed_fraction: cruising speed as a fraction of the env's maximum speed.
        stuck_window_s: time window of the local-minimum test (s).
        min_progress_cm: progress toward the goal the window must show (cm).

    The robot's speed and control period come from ``info["robot"]``, not from here.
    """

    k_attr_per_cm: float = 0.02
    attraction_radius_cm: float = 50.0
    k_rep_cm2: float = 150.0
    d0_cm: float = 30.0
    rho_min_cm: float = 0.5
    speed_fraction: float = 1.0
    stuck_window_s: float = 5.0
    min_progress_cm: float = 5.0

    def __post_init__(self) -> None:
        owner = type(self).__name__
        check_safety_params(self)
        _check_positive(
            owner,
            k_attr_per_cm=self.k_attr_per_cm,
            attraction_radius_cm=self.attraction_radius_cm,
            d0_cm=self.d0_cm,
            rho_min_cm=self.rho_min_cm,
            stuck_window_s=self.stuck_window_s,
        )
        _check_non_negative(
            owner,
            k_rep_cm2=self.k_rep_cm2,
            min_progress_cm=self.min_progress_cm,
        )
        if not 0 < self.speed_fraction <= 1:
            raise ValueError(f"{owner}.speed_fraction={self.speed_fraction!r} must be in (0, 1]")


@njit(cache=True, nogil=True)
def potential_field_force(
    x: float,
    y: float,
    goal_x: float,
    goal_y: float,
    k_attr: float,
    attraction_radius: float,
    clearance: np.ndarray,
    away: np.ndarray,
    origin_x: float,
    origin_y: float,
    res: float,
    robot_radius: float,
    k_rep: float,
    d0: float,
    rho_min: float,
    rel_pos: np.ndarray,
    vel: np.ndarray,
    radius: np.ndarray,
    mask: np.ndarray,
):
    """Total force ``(fx, fy)`` (1/cm): conic-quadratic attraction plus Khatib repulsion."""
    gx = goal_x - x
    gy = goal_y - y
    distance = math.hypot(gx, gy)
    fx = k_attr * gx
    fy = k_attr * gy
    if distance > attraction_radius:
        scale = attraction_radius / distance
        fx *= scale
        fy *= scale
    sx, sy = static_repulsion(
        x, y, clearance, away, origin_x, origin_y, res, robot_radius, k_rep, d0, rho_min
    )
    mx, my = moving_repulsion(
        x, y, rel_pos, vel, radius, mask, robot_radius, k_rep, d0, rho_min, 0.0, 0.0, 0.0
    )
    return fx + sx + mx, fy + sy + my


class PotentialFieldAgent(Agent):
    """Plain potential field toward the goal; see the module docstring."""

    name: ClassVar[str] = "pf"
    Params: ClassVar[type[AgentParams]] = PotentialFieldParams

    def _reset(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        params: PotentialFieldParams = self.params  # type: ignore[assignment]
        with self.offline():
            self._map = StaticMap(info["map_prior"], 0.0)
        self._safety = make_safety_filter(self._map, self.robot, params)
        self._goal = np.asarray(observation["goal"], dtype=np.float64)
        self._window = max(int(round(params.stuck_window_s / self.robot.control_dt_s)), 1)
        # best distance to the goal at each of the last window + 1 steps
        self._best_history: deque[float] = deque(maxlen=self._window + 1)
        self._best = math.inf
        position = np.asarray(observation["position"], dtype=np.float64)
        self._stats["planned_path_cm"] = np.stack([position, self._goal])
        self._stats["candidate_paths_cm"] = []
        self._stats["path_net_cm"] = []
        self._stats["switch_points_cm"] = np.zeros((0, 2))

    def _predict(self, observation: dict[str, np.ndarray], deterministic: bool) -> np.ndarray:
        params: PotentialFieldParams = self.params  # type: ignore[assignment]
        x = float(observation["position"][0])
        y = float(observation["position"][1])
        field = self._map.field
        fx, fy = potential_field_force(
            x,
            y,
            self._goal[0],
            self._goal[1],
            params.k_attr_per_cm,
            params.attraction_radius_cm,
            field.clearance_cm,
            field.away,
            field.origin_cm[0],
            field.origin_cm[1],
            field.resolution_cm,
            self._map.robot_radius_cm,
            params.k_rep_cm2,
            params.d0_cm,
            params.rho_min_cm,
            observation["obstacles_rel_pos"],
            observation["obstacles_vel"],
            observation["obstacles_radius"],
            observation["obstacles_mask"],
        )
        distance = math.hypot(self._goal[0] - x, self._goal[1] - y)
        self._update_stuck(distance, params)
        norm = math.hypot(fx, fy)
        if norm < 1e-12:
            return np.zeros(2, dtype=np.float32)
        speed = params.speed_fraction
        command = np.array([fx / norm * speed, fy / norm * speed], dtype=np.float32)
        if self._safety is not None:
            command = self._safety.filter_command(observation, command)
        return command

    def _update_stuck(self, distance: float, params: PotentialFieldParams) -> None:
        self._best = min(self._best, distance)
        history = self._best_history
        history.append(self._best)
        if len(history) == history.maxlen and history[0] - self._best < params.min_progress_cm:
            self._stats["stuck"] = True
