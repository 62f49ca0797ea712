"""The shared local layer's velocity safety filter: one copy, switched on by a parameter.

docs/design.md's rule: planners differ in how they plan; what turns a plan into a safe command is
shared and named. Every planner agent (A*, Dijkstra, plain PF, Dynamic D-PF) takes the
parameters of :class:`SafetyParams`; with ``safety_filter=True`` its wanted velocity goes
through :class:`VelocitySafetyFilter` before it is sent, so an ablation of the filter is a
parameter, and a baseline can have the same filter as D-PF.

The filter (:func:`safe_velocity`, compiled) checks the wanted velocity against each
perceived body under constant velocity for a horizon and against the static
blocks for one second of travel; when it would lead to contact it picks, from a fixed fan of
directions (0, +-15, ..., +-150, 180 degrees) at full and half speed plus standing still,
the safe one most aligned with the wanted velocity, or, if none is safe, the one whose first
contact comes latest. It is a sampling velocity-obstacle filter in the spirit of Fiorini &
Shiller's velocity obstacles, not ORCA: bodies are assumed not to react.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from dpf_gym.agents.base import AgentParams
from dpf_gym.agents.tracking import PLAN_MARGIN_CM, StaticMap
from dpf_gym.planning.smoothing import _segment_free_cells

__all__ = [
    "SafetyParams",
    "VelocitySafetyFilter",
    "check_safety_params",
    "make_safety_filter",
    "policy_safety_filter",
    "safe_velocity",
]


@dataclass(frozen=True)
class SafetyParams(AgentParams):
    """Parameters of the shared velocity safety filter (a base of every planner's Params).

    Attributes:
        safety_filter: pass the planner's command through :class:`VelocitySafetyFilter`
            whenever a moving body is perceived.
        safety_horizon_cm: look-ahead of the filter, as the distance the robot covers at
            its maximum speed (cm); in seconds it is this over ``info["robot"]
            ["max_speed_cm_s"]`` (2.5 s at the default 8 cm/s). A slower robot needs longer
            to step out of a faster body's way, so a horizon fixed in seconds let bodies
            faster than a 5 cm/s robot ram it from behind: on 50 tune-split seeds of
            Dynamic600x600 at 5 cm/s D-PF succeeded 29 times with 2.5 s, 38 with 4 s (this
            rule), and at 12 cm/s 50 times either way; at 8 cm/s nothing changes.
        safety_margin_cm: clearance the filter keeps from the predicted bodies (cm).
    """

    safety_filter: bool = False
    safety_horizon_cm: float = 20.0
    safety_margin_cm: float = 3.0


def check_safety_params(params: SafetyParams, unset_means: str | None = None) -> None:
    """ValueError naming the field when a safety parameter is out of range. With
    ``unset_means`` (what None stands for, for the error message), ``safety_filter`` may also
    be None."""
    owner = type(params).__name__
    if not isinstance(params.safety_filter, bool) and not (
        unset_means is not None and params.safety_filter is None
    ):
        also = f", or unset ({unset_means})" if unset_means is not None else ""
        raise ValueError(
            f"{owner}.safety_filter={params.safety_filter!r} must be true or false{also}"
        )
    for name, low_ok in (("safety_horizon_cm", False), ("safety_margin_cm", True)):
        value = getattr(params, name)
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not math.isfinite(value)
        ):
            raise ValueError(f"{owner}.{name}={value!r} is invalid: must be a finite number")
        if value < 0 or (value == 0 and not low_ok):
            bound = ">= 0" if low_ok else "> 0"
            raise ValueError(f"{owner}.{name}={value!r} is invalid: must be {bound}")


@njit(cache=True, nogil=True)
def _time_to_contact(
    dx: float, dy: float, rvx: float, rvy: float, limit: float, horizon: float
) -> float:
    """First ``t`` in ``[0, horizon]`` with ``|d + rv t| < limit``; ``inf`` if none.

    ``d`` is the body's position relative to the robot, ``rv`` the body's velocity relative
    to the robot's candidate velocity. Already inside: inf if separating, else minus the
    closing speed (cm/s) / 1000, so that among candidates that all close in the slowest
    closing one ranks latest.
    """
    c = dx * dx + dy * dy - limit * limit
    b = dx * rvx + dy * rvy
    if c <= 0.0:
        if b >= 0.0:
            return math.inf
        return 1e-3 * b / max(math.sqrt(dx * dx + dy * dy), 1e-9)
    a = rvx * rvx + rvy * rvy
    if a <= 1e-12 or b >= 0.0:
        return math.inf
    disc = b * b - a * c
    if disc <= 0.0:
        return math.inf
    t = (-b - math.sqrt(disc)) / a
    return t if t <= horizon else math.inf


@njit(cache=True, nogil=True)
def _turned(want_x: float, want_y: float, angle: float, scale: float):
    """The wanted velocity turned by ``angle`` (rad) and scaled: one of the filter's fan."""
    ca = math.cos(angle)
    sa = math.sin(angle)
    return scale * (ca * want_x - sa * want_y), scale * (sa * want_x + ca * want_y)


@njit(cache=True, nogil=True)
def _first_contact(
    vx: float,
    vy: float,
    rel_pos: np.ndarray,
    vel: np.ndarray,
    radius: np.ndarray,
    mask: np.ndarray,
    robot_radius: float,
    margin: float,
    horizon: float,
) -> float:
    """The earliest contact (s) of the robot at velocity ``(vx, vy)`` with a perceived body
    under constant velocities, within ``horizon`` (inf: none)."""
    ttc = math.inf
    for k in range(mask.shape[0]):
        if mask[k] < 0.5:
            continue
        t = _time_to_contact(
            rel_pos[k, 0],
            rel_pos[k, 1],
            vel[k, 0] - vx,
            vel[k, 1] - vy,
            radius[k] + robot_radius + margin,
            horizon,
        )
        if t < ttc:
            ttc = t
    return ttc


@njit(cache=True, nogil=True)
def safe_velocity(
    px: float,
    py: float,
    want_x: float,
    want_y: float,
    rel_pos: np.ndarray,
    vel: np.ndarray,
    radius: np.ndarray,
    mask: np.ndarray,
    robot_radius: float,
    margin: float,
    horizon: float,
    free: np.ndarray,
    origin_x: float,
    origin_y: float,
    res: float,
    static_s: float,
):
    """The velocity (cm/s) nearest the wanted one that no perceived body meets within
    ``horizon`` seconds (constant velocities) and that keeps ``static_s`` seconds of travel
    on free cells of ``free``.

    Candidates: the wanted velocity turned by 0, +-15, +-30, +-45, +-60, +-90, +-120, +-150
    and 180 degrees at full and half its speed, and standing still. Among the safe ones the
    most aligned with the wanted velocity wins; if none is safe, the one whose first contact
    comes latest. Returns ``(vx, vy, n_unsafe_wanted)`` where the last is 1 when the wanted
    velocity itself was unsafe.
    """
    speed = math.hypot(want_x, want_y)
    angles = (0.0, 15.0, -15.0, 30.0, -30.0, 45.0, -45.0, 60.0, -60.0, 90.0, -90.0)
    angles2 = (120.0, -120.0, 150.0, -150.0, 180.0)
    best_score = -math.inf
    best_vx = 0.0
    best_vy = 0.0
    fallback_ttc = -math.inf
    fallback_vx = 0.0
    fallback_vy = 0.0
    wanted_unsafe = 0
    x0 = (px - origin_x) / res
    y0 = (py - origin_y) / res
    n_angles = len(angles) + len(angles2)
    for a_index in range(n_angles + 1):
        for s_index in range(2):
            if a_index == n_angles:
                if s_index == 1:
                    continue
                vx = 0.0
                vy = 0.0
            else:
                if a_index < len(angles):
                    angle = math.radians(angles[a_index])
                else:
                    angle = math.radians(angles2[a_index - len(angles)])
                vx, vy = _turned(want_x, want_y, angle, 1.0 if s_index == 0 else 0.5)
            ttc = _first_contact(vx, vy, rel_pos, vel, radius, mask, robot_radius, margin, horizon)
            static_ok = True
            if vx != 0.0 or vy != 0.0:
                static_ok = _segment_free_cells(
                    free, x0, y0, x0 + vx * static_s / res, y0 + vy * static_s / res
                )
            if a_index == 0 and s_index == 0 and (ttc < math.inf or not static_ok):
                wanted_unsafe = 1
            if not static_ok:
                continue
            alignment = 0.0
            if speed > 0.0:
                alignment = (vx * want_x + vy * want_y) / (speed * speed)
            if ttc == math.inf:
                if alignment > best_score:
                    best_score = alignment
                    best_vx = vx
                    best_vy = vy
            elif ttc > fallback_ttc:
                fallback_ttc = ttc
                fallback_vx = vx
                fallback_vy = vy
    if best_score > -math.inf:
        return best_vx, best_vy, wanted_unsafe
    return fallback_vx, fallback_vy, wanted_unsafe


class VelocitySafetyFilter:
    """:func:`safe_velocity` bound to a map and the robot: ``filter(observation, vx, vy)``.

    Args:
        free: bool grid of cells the robot's centre may occupy (e.g.
            :attr:`~dpf_gym.agents.tracking.StaticMap.safe_free`).
        map_prior: gives ``origin_cm`` and ``resolution_cm`` of ``free``.
        robot_radius_cm: the robot's radius (``info["robot"]["radius_cm"]``).
        params: horizon and margin (:class:`SafetyParams`).
        max_speed_cm_s: the robot's maximum speed (``info["robot"]["max_speed_cm_s"]``),
            which turns the horizon in cm into seconds.
    """

    def __init__(
        self,
        free: np.ndarray,
        map_prior: dict[str, Any],
        robot_radius_cm: float,
        params: SafetyParams,
        max_speed_cm_s: float,
        static_horizon_s: float = 1.0,
    ) -> None:
        self.free = np.ascontiguousarray(free, dtype=np.bool_)
        origin = np.asarray(map_prior["origin_cm"], dtype=np.float64)
        self.origin = (float(origin[0]), float(origin[1]))
        self.resolution = float(map_prior["resolution_cm"])
        self.robot_radius_cm = float(robot_radius_cm)
        self.max_speed_cm_s = float(max_speed_cm_s)
        self.horizon_s = float(params.safety_horizon_cm) / self.max_speed_cm_s
        self.margin_cm = float(params.safety_margin_cm)
        self.static_horizon_s = float(static_horizon_s)
        #: steps on which the wanted velocity was unsafe and the filter changed it
        self.interventions = 0

    def filter(
        self, observation: dict[str, np.ndarray], want_x: float, want_y: float
    ) -> tuple[float, float]:
        """The safe velocity (cm/s) nearest ``(want_x, want_y)``; unchanged when no body is
        perceived."""
        mask = observation["obstacles_mask"]
        if not mask.any():
            return want_x, want_y
        position = observation["position"]
        vx, vy, unsafe = safe_velocity(
            float(position[0]),
            float(position[1]),
            want_x,
            want_y,
            observation["obstacles_rel_pos"],
            observation["obstacles_vel"],
            observation["obstacles_radius"],
            mask,
            self.robot_radius_cm,
            self.margin_cm,
            self.horizon_s,
            self.free,
            self.origin[0],
            self.origin[1],
            self.resolution,
            self.static_horizon_s,
        )
        self.interventions += int(unsafe)
        return vx, vy

    def filter_command(self, observation: dict[str, np.ndarray], command: np.ndarray) -> np.ndarray:
        """:meth:`filter` for a normalised command (the env's action): scaled by the robot's
        maximum speed, filtered, scaled back."""
        if not observation["obstacles_mask"].any():
            return command
        speed = self.max_speed_cm_s
        vx, vy = self.filter(observation, float(command[0]) * speed, float(command[1]) * speed)
        return np.array([vx / speed, vy / speed], dtype=np.float32)


def make_safety_filter(
    static_map: Any, robot: Any, params: SafetyParams
) -> VelocitySafetyFilter | None:
    """The filter an agent with these parameters uses (None when ``safety_filter`` is off):
    on the map's ``safe_free`` grid (a :class:`~dpf_gym.agents.tracking.StaticMap`), for the
    robot of ``info["robot"]`` (:class:`~dpf_gym.agents.base.RobotFacts`)."""
    if not params.safety_filter:
        return None
    return VelocitySafetyFilter(
        static_map.safe_free, static_map.prior, robot.radius_cm, params, robot.max_speed_cm_s
    )


def policy_safety_filter(
    map_prior: Any, robot: Any, params: SafetyParams | None = None
) -> VelocitySafetyFilter:
    """The filter a learned policy is shielded with (``rl:safety_filter=true``, and its
    student in ``dpf-gym imitate --student-safety-filter``): the planners' safe grid at their
    default margin (:data:`~dpf_gym.agents.tracking.PLAN_MARGIN_CM`) for the robot of ``info["robot"]``
    (:class:`~dpf_gym.agents.base.RobotFacts`); ``params`` default to
    ``SafetyParams(safety_filter=True)``."""
    params = params if params is not None else SafetyParams(safety_filter=True)
    if not params.safety_filter:
        raise ValueError("policy_safety_filter: params.safety_filter is False; nothing to build")
    filter_ = make_safety_filter(StaticMap(map_prior, PLAN_MARGIN_CM), robot, params)
    assert filter_ is not None
    return filter_
