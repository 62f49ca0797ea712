"""DWA agent: the Dynamic Window Approach for the holonomic disc, on the A* cost-to-go.

D. Fox, W. Burgard and S. Thrun, "The Dynamic Window Approach to Collision Avoidance",
IEEE Robotics & Automation Magazine 4(1), 1997, pp. 23-33.

Each control step the agent searches the *dynamic window*: velocities ``(vx, vy)`` on an
``n_side x n_side`` grid within ``accel_cm_s2 * control_dt`` of the robot's current
velocity (the observation's), clipped to the robot's maximum speed. Each is rolled out at
constant velocity over ``horizon_s`` (``n_rollout`` points) against

* the perceived bodies, each at constant velocity (the tracker's estimate);
* the static blocks, through the prior's clearance field
  (:attr:`StaticMap.field.clearance_cm <dpf_gym.agents.tracking.StaticMap>`).

A velocity is *admissible* (the paper's ``V_a``) when its rollout keeps a clearance of at
least ``static_margin_cm`` / ``body_margin_cm`` beyond the robot's radius, or else when the
robot could still stop before the first point that does not (``|v| <= sqrt(2 d a_brake)``,
``d`` the distance travelled to it, ``a_brake = accel_cm_s2``). Among the admissible ones
the agent takes the maximum of

``G(v) = w_progress * progress + w_clearance * clearance + w_speed * speed``

* ``progress``: the decrease of the cost-to-go to the goal from the robot to the rollout's
  end, over ``max speed * horizon``; the cost-to-go is the Dijkstra field from the goal on
  the grid the A* agent plans on (whose descent is the A* plan; cells only the env's
  thinner inflation allows cost ``off_plan_penalty_cm`` more), so this is progress along
  the global plan, with no local minima from the static map;
* ``clearance``: the smallest surface clearance to a body or block along the rollout, capped
  at ``clearance_cap_cm`` and divided by it;
* ``speed``: ``|v|`` over the maximum speed.

``nodes_expanded`` counts the cells the two cost-to-go fields close at reset (each a full
Dijkstra over the map); the window search expands no nodes.

If no velocity is admissible, the one whose first violation comes latest is taken (among
equals, the one that intrudes least into the margins). The
whole window is scored in one numba kernel (no per-sample Python).

Departures from the paper, for the benchmark's robot:

* holonomic disc: the window is a square in ``(vx, vy)`` around the current velocity and a
  rollout is a straight line, where the paper's synchro-drive robot has a window in
  ``(v, omega)`` and circular arcs;
* the paper's heading term (angle to the goal) is replaced by progress on the global
  cost-to-go field (as in Brock & Khatib's global DWA, 1999), so the robot does not stall in
  front of a block between it and the goal;
* moving bodies enter the rollout at constant velocity (the paper's obstacles are static);
* each term is scaled by a fixed bound instead of the paper's smoothing over the window.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numba import njit

from dpf_gym.agents.astar_agent import _check_non_negative, _check_positive, plan_on_grid
from dpf_gym.agents.base import Agent, AgentParams
from dpf_gym.agents.tracking import StaticMap
from dpf_gym.planning.search import distance_field

__all__ = ["DWAAgent", "DWAParams", "dwa_velocity"]


@dataclass(frozen=True)
class DWAParams(AgentParams):
    """Parameters of the DWA agent.

    Attributes:
        margin_cm: extra inflation of the static map for the cost-to-go field (cm).
        accel_cm_s2: acceleration bound: the window's half-width per control period and the
            braking deceleration of the admissibility test (cm/s^2).
        n_side: velocities per axis of the window (``n_side ** 2`` samples, odd: the
            current velocity is one of them).
        horizon_s: rollout length (s).
        n_rollout: points per rollout.
        body_margin_cm: clearance kept from the perceived bodies beyond the radii (cm).
        static_margin_cm: clearance kept from the static blocks beyond the robot radius (cm).
        w_progress, w_clearance, w_speed: weights of the objective's terms.
        clearance_cap_cm: clearance above which the clearance term saturates (cm).
        off_plan_penalty_cm: extra cost-to-go of cells inside the planning margin (cm).

    Defaults tuned on the tune split (``scripts/tune_baselines.py``, docs/tuning_baselines.md):
    18 settings of ``horizon_s`` (2-4 s), ``body_margin_cm`` (2-6 cm) and ``w_clearance`` on
    200 tune seeds per dynamic map, by the rule ``dpf_plus``'s departures were chosen by.
    3 s and 4 cm were level there and faster (362 against 359 of 400), but behind on 1200
    seeds per map (2155 against 2165 of 2400), so these defaults stayed.
    """

    margin_cm: float = 2.0
    accel_cm_s2: float = 80.0
    n_side: int = 11
    horizon_s: float = 2.0
    n_rollout: int = 10
    body_margin_cm: float = 6.0
    static_margin_cm: float = 1.0
    w_progress: float = 1.0
    w_clearance: float = 0.5
    w_speed: float = 0.1
    clearance_cap_cm: float = 30.0
    off_plan_penalty_cm: float = 50.0

    def __post_init__(self) -> None:
        owner = type(self).__name__
        _check_positive(
            owner,
            accel_cm_s2=self.accel_cm_s2,
            horizon_s=self.horizon_s,
            clearance_cap_cm=self.clearance_cap_cm,
        )
        _check_non_negative(
            owner,
            margin_cm=self.margin_cm,
            body_margin_cm=self.body_margin_cm,
            static_margin_cm=self.static_margin_cm,
            w_progress=self.w_progress,
            w_clearance=self.w_clearance,
            w_speed=self.w_speed,
            off_plan_penalty_cm=self.off_plan_penalty_cm,
        )
        for name in ("n_side", "n_rollout"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{owner}.{name}={value!r} must be a whole number >= 1")
        if self.n_side % 2 == 0 or self.n_side < 3:
            raise ValueError(
                f"{owner}.n_side={self.n_side!r} must be odd and >= 3 (the window's centre, the "
                "current velocity, is then a sample)"
            )
        if self.w_progress + self.w_clearance + self.w_speed <= 0:
            raise ValueError(
                f"{owner}: at least one of w_progress, w_clearance, w_speed must be > 0"
            )


@njit(cache=True, nogil=True, inline="always")
def _sample(grid: np.ndarray, x: float, y: float, ox: float, oy: float, res: float) -> float:
    col = int(math.floor((x - ox) / res))
    row = int(math.floor((y - oy) / res))
    if row < 0 or col < 0 or row >= grid.shape[0] or col >= grid.shape[1]:
        return -math.inf
    return grid[row, col]


# kernel length: every window velocity's rollout and score in one compiled double loop
@njit(cache=True, nogil=True)
def dwa_velocity(
    px: float,
    py: float,
    vx0: float,
    vy0: float,
    v_max: float,
    half_window: float,
    n_side: int,
    horizon_s: float,
    n_rollout: int,
    rel_pos: np.ndarray,
    vel: np.ndarray,
    radius: np.ndarray,
    mask: np.ndarray,
    robot_radius: float,
    body_margin: float,
    static_margin: float,
    clearance: np.ndarray,
    cost_to_go: np.ndarray,
    ox: float,
    oy: float,
    res: float,
    brake: float,
    w_progress: float,
    w_clearance: float,
    w_speed: float,
    clearance_cap: float,
):
    """The window's best velocity ``(vx, vy, n_admissible)`` (cm/s); see the module docstring.

    ``clearance`` is the distance of each cell centre to the nearest block (cm);
    ``cost_to_go`` the cost to the goal (cm, ``inf`` where unreachable). Outside the grid
    counts as a block.
    """
    d0 = _sample(cost_to_go, px, py, ox, oy, res)
    if d0 == -math.inf or d0 == math.inf:
        d0 = 0.0
    best_score = -math.inf
    best_vx = 0.0
    best_vy = 0.0
    fallback_t = -math.inf
    fallback_worst = -math.inf
    fallback_vx = 0.0
    fallback_vy = 0.0
    admissible = 0
    progress_scale = max(v_max * horizon_s, 1e-9)
    for i in range(n_side):
        for j in range(n_side):
            vx = vx0 + half_window * (2.0 * i / (n_side - 1) - 1.0)
            vy = vy0 + half_window * (2.0 * j / (n_side - 1) - 1.0)
            speed = math.hypot(vx, vy)
            if speed > v_max:
                vx *= v_max / speed
                vy *= v_max / speed
                speed = v_max
            t_violation = math.inf
            min_clear = clearance_cap
            worst = math.inf  # smallest clearance beyond the margins (fallback ranking)
            end_cost = d0
            for m in range(1, n_rollout + 1):
                t = horizon_s * m / n_rollout
                x = px + vx * t
                y = py + vy * t
                static_clear = _sample(clearance, x, y, ox, oy, res) - robot_radius
                if static_clear - static_margin < 0.0:
                    if t < t_violation:
                        t_violation = t
                    worst = min(worst, static_clear - static_margin)
                    break  # beyond a block the rollout means nothing
                min_clear = min(min_clear, static_clear)
                worst = min(worst, static_clear - static_margin)
                for k in range(mask.shape[0]):
                    if mask[k] < 0.5:
                        continue
                    bx = px + rel_pos[k, 0] + vel[k, 0] * t
                    by = py + rel_pos[k, 1] + vel[k, 1] * t
                    body_clear = math.hypot(x - bx, y - by) - radius[k] - robot_radius
                    min_clear = min(min_clear, body_clear)
                    worst = min(worst, body_clear - body_margin)
                    if body_clear - body_margin < 0.0 and t < t_violation:
                        t_violation = t
                if t_violation == math.inf:
                    end_cost = _sample(cost_to_go, x, y, ox, oy, res)
            ok = t_violation == math.inf
            if not ok:
                # the paper's admissibility: can the robot still stop before it? (distance
                # to the last rollout point that kept the margins)
                travelled = speed * (t_violation - horizon_s / n_rollout)
                ok = speed <= math.sqrt(2.0 * brake * max(travelled, 0.0))
            if not ok:
                # latest violation first; among equals the smallest intrusion
                if t_violation > fallback_t or (
                    t_violation == fallback_t and worst > fallback_worst
                ):
                    fallback_t = t_violation
                    fallback_worst = worst
                    fallback_vx = vx
                    fallback_vy = vy
                continue
            admissible += 1
            if end_cost == math.inf or end_cost == -math.inf:
                progress = -1.0
            else:
                progress = (d0 - end_cost) / progress_scale
            score = (
                w_progress * progress
                + w_clearance * max(min(min_clear, clearance_cap), 0.0) / clearance_cap
                + w_speed * speed / max(v_max, 1e-9)
            )
            if score > best_score:
                best_score = score
                best_vx = vx
                best_vy = vy
    if admissible > 0:
        return best_vx, best_vy, admissible
    return fallback_vx, fallback_vy, 0


class DWAAgent(Agent):
    """The Dynamic Window Approach on the global cost-to-go; see the module docstring."""

    name: ClassVar[str] = "dwa"
    Params: ClassVar[type[AgentParams]] = DWAParams

    def _reset(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        params: DWAParams = self.params  # type: ignore[assignment]
        with self.offline():
            self._map = StaticMap(info["map_prior"], params.margin_cm)
        self._goal = np.asarray(observation["goal"], dtype=np.float64)
        start = np.asarray(observation["position"], dtype=np.float64)
        goal_cell = self._map.cell(self._goal)
        res = self._map.resolution_cm
        plan_grid = self._map.endpoint_grid(self._map.plan_free, start, self._goal)
        prior_grid = self._map.endpoint_grid(self._map.prior_free, start, self._goal)
        field = np.full(plan_grid.shape, np.inf)
        expanded = 0
        if prior_grid[goal_cell]:
            coarse, expanded = distance_field(prior_grid, goal_cell, return_expanded=True)
            field = coarse * res + params.off_plan_penalty_cm
        if plan_grid[goal_cell]:
            fine, expanded2 = distance_field(plan_grid, goal_cell, return_expanded=True)
            expanded += expanded2
            field = np.where(np.isfinite(fine), fine * res, field)
        self._cost_to_go = np.ascontiguousarray(field)
        self._clearance = np.ascontiguousarray(self._map.field.clearance_cm, dtype=np.float64)
        self._stats["nodes_expanded"] += expanded
        start_cost = field[self._map.cell(start)]
        self._stats["plan_cost_cm"] = float(start_cost)
        if not math.isfinite(start_cost):
            self._stats["stuck"] = True
        # the A* plan the field descends, for the renderer only
        path, _cost, _expanded = plan_on_grid(
            self._map, self._map.plan_free, start, self._goal, "astar"
        )
        self._stats["planned_path_cm"] = start[None, :].copy() if path is None else path
        self._stats["candidate_paths_cm"] = []
        self._stats["path_net_cm"] = []
        self._stats["switch_points_cm"] = np.zeros((0, 2))

    def _predict(self, observation: dict[str, np.ndarray], deterministic: bool) -> np.ndarray:
        params: DWAParams = self.params  # type: ignore[assignment]
        position = observation["position"]
        velocity = observation["velocity"]
        speed = self.robot.max_speed_cm_s
        origin = self._map.origin_cm
        vx, vy, _admissible = dwa_velocity(
            float(position[0]),
            float(position[1]),
            float(velocity[0]),
            float(velocity[1]),
            speed,
            params.accel_cm_s2 * self.robot.control_dt_s,
            params.n_side,
            params.horizon_s,
            params.n_rollout,
            observation["obstacles_rel_pos"],
            observation["obstacles_vel"],
            observation["obstacles_radius"],
            observation["obstacles_mask"],
            self.robot.radius_cm,
            params.body_margin_cm,
            params.static_margin_cm,
            self._clearance,
            self._cost_to_go,
            float(origin[0]),
            float(origin[1]),
            self._map.resolution_cm,
            params.accel_cm_s2,
            params.w_progress,
            params.w_clearance,
            params.w_speed,
            params.clearance_cap_cm,
        )
        return np.array([vx / speed, vy / speed], dtype=np.float32)
