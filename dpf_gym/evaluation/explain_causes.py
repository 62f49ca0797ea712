"""The cause of a failed episode, named from the episode's state at the failure.

:class:`FailureState` holds what the diagnosis reads (the episode's history and its last
moment); :func:`diagnose` applies the rules that the docstring of
:mod:`dpf_gym.evaluation.explain` lists, in that order, and returns a :class:`Cause`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dpf_gym.evaluation.records import EpisodeRecord

__all__ = ["CAUSES", "Cause", "FailureState", "body_gaps", "diagnose", "heading_cm_s"]

#: the robot's heading and speed: its displacement over this long before the last step (s)
HEADING_WINDOW_S = 0.5
#: a body this close (surface to surface, cm) counts as near (evading, waiting behind)
NEAR_BODY_CM = 30.0
#: a static block this close to the robot's surface while it touches a body: squeezed (cm)
SQUEEZE_GAP_CM = 1.0
#: below this fraction of the maximum speed the robot counts as standing
STANDING_FRACTION = 0.2
#: a body slower than this (cm/s) counts as stopped
STILL_BODY_CM_S = 1.0
#: a block within this on the line to the goal makes a stall a local minimum (cm)
BLOCK_AHEAD_CM = 60.0
#: path driven / diagonal of the visited box above which a stall is oscillating
OSCILLATION_RATIO = 3.0
#: ... and at least this much driven over the window (cm)
OSCILLATION_MIN_CM = 30.0
#: path / shortest path at or above which a timeout is a detour
DETOUR_RATIO = 1.5
#: share of standing steps at or above which a timeout is waiting
WAITED_FRACTION = 0.3

#: cause code -> (outcome, one-line label); the rules: the docstring of dpf_gym.evaluation.explain
CAUSES: dict[str, tuple[str, str]] = {
    "squeezed": ("collision", "squeezed between a body and a block"),
    "hit_static_evading": ("collision", "hit a static block while evading a body"),
    "hit_static": ("collision", "hit a static block"),
    "struck_standing": ("collision", "struck while standing still"),
    "body_stopped": ("collision", "drove into a stopped body"),
    "rammed_from_behind": ("collision", "rammed from behind by a faster body"),
    "head_on": ("collision", "head-on"),
    "ran_into_slower": ("collision", "ran into a slower body ahead"),
    "crossing_side": ("collision", "side impact while crossing (entered a crossing too late)"),
    "crossing_front": ("collision", "drove into a crossing body"),
    "collision_unclassified": ("collision", "collision without a contact (unclassified)"),
    "waiting_for_body": ("stuck", "waiting behind a body that never cleared"),
    "local_minimum": ("stuck", "trapped in a local minimum"),
    "oscillating": ("stuck", "oscillating"),
    "stalled": ("stuck", "stalled in the open"),
    "detour": ("timeout", "detour"),
    "waited": ("timeout", "too slow: waited"),
    "too_slow": ("timeout", "too slow"),
}


# -- the state at failure ------------------------------------------------------------------------
@dataclass
class FailureState:
    """What the diagnosis and the picture read: the episode's history and its last moment.

    Arrays in cm and cm/s, world frame; index ``t`` is the state after step ``t`` (0: reset).
    """

    record: EpisodeRecord
    map_prior: dict[str, Any]
    start_cm: np.ndarray
    goal_cm: np.ndarray
    #: (T+1, 2) robot centre per step
    positions_cm: np.ndarray
    #: (T+1, K, 2) body centres and (T+1, K, 2) body velocities per step
    body_positions_cm: np.ndarray
    body_velocities_cm_s: np.ndarray
    #: (K, 2) half extents ((r, r) for discs), (K,) disc or box
    body_half_extent_cm: np.ndarray
    body_is_circle: np.ndarray
    #: (M, 4) static blocks and map edge boxes; the first ``n_static`` are the blocks
    blocking_rects_cm: np.ndarray
    n_static: int
    #: what the robot touches at the last step: static box indices, body indices
    touching_static: tuple[int, ...]
    touching_bodies: tuple[int, ...]
    robot_radius_cm: float
    max_speed_cm_s: float
    control_dt_s: float
    stuck_window_steps: int
    #: each body's motion model (``linear``, ``patrol``, ``crossing``, ``random_walk``)
    body_motion: tuple[str, ...] = ()
    #: the agent's plan at the last step (planned_path_cm, candidate_paths_cm, ...)
    plan: dict[str, Any] = field(default_factory=dict)

    @property
    def steps(self) -> int:
        return len(self.positions_cm) - 1

    @property
    def robot_cm(self) -> np.ndarray:
        return self.positions_cm[-1]


@dataclass(frozen=True)
class Cause:
    """A diagnosis: a code of :data:`CAUSES`, a line of numbers behind it, the body involved."""

    code: str
    detail: str = ""
    body: int | None = None

    @property
    def label(self) -> str:
        return CAUSES[self.code][1]

    @property
    def line(self) -> str:
        """The one-line cause: label, then the numbers."""
        return f"{self.label}: {self.detail}" if self.detail else self.label


# -- geometry ------------------------------------------------------------------------------------
def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between two vectors in degrees (0 for a zero vector)."""
    na, nb = float(np.hypot(*a)), float(np.hypot(*b))
    if na == 0.0 or nb == 0.0:
        return 0.0
    return math.degrees(math.acos(max(-1.0, min(1.0, float(a @ b) / (na * nb)))))


def _box_distance(points: np.ndarray, rects: np.ndarray) -> np.ndarray:
    """(P, M) distance from each point to each box (0 inside)."""
    points = np.reshape(points, (-1, 2))
    rects = np.reshape(rects, (-1, 4))
    ex = np.maximum(
        np.maximum(rects[None, :, 0] - points[:, None, 0], points[:, None, 0] - rects[None, :, 2]),
        0.0,
    )
    ey = np.maximum(
        np.maximum(rects[None, :, 1] - points[:, None, 1], points[:, None, 1] - rects[None, :, 3]),
        0.0,
    )
    return np.hypot(ex, ey)


def _nearest_point_of_body(state: FailureState, k: int, step: int = -1) -> np.ndarray:
    centre = state.body_positions_cm[step, k]
    robot = state.positions_cm[step]
    half = state.body_half_extent_cm[k]
    if state.body_is_circle[k]:
        offset = robot - centre
        norm = float(np.hypot(*offset))
        return centre if norm == 0 else centre + offset / norm * half[0]
    return np.clip(robot, centre - half, centre + half)


def body_gaps(state: FailureState, step: int | slice = -1) -> np.ndarray:
    """Surface-to-surface distance from the robot to each body, ``(K,)`` or ``(S, K)``."""
    robot = state.positions_cm[step]
    centres = state.body_positions_cm[step]
    half = state.body_half_extent_cm
    offset = robot[..., None, :] - centres
    disc = np.hypot(offset[..., 0], offset[..., 1]) - half[:, 0]
    box = np.hypot(*np.moveaxis(np.maximum(np.abs(offset) - half, 0.0), -1, 0))
    return np.where(state.body_is_circle, disc, box) - state.robot_radius_cm


def _static_gap(state: FailureState) -> float:
    """Robot surface to the nearest static block or map edge (cm)."""
    if not len(state.blocking_rects_cm):
        return math.inf
    return float(_box_distance(state.robot_cm, state.blocking_rects_cm).min()) - (
        state.robot_radius_cm
    )


def heading_cm_s(state: FailureState) -> np.ndarray:
    """The robot's velocity over :data:`HEADING_WINDOW_S` before its last step (cm/s)."""
    p = state.positions_cm
    n = max(1, int(round(HEADING_WINDOW_S / state.control_dt_s)))
    end = max(len(p) - 2, 0)
    begin = max(end - n, 0)
    if end == begin:  # a one-step episode: its only step
        begin, end = 0, len(p) - 1
    if end == begin:
        return np.zeros(2)
    return (p[end] - p[begin]) / ((end - begin) * state.control_dt_s)


def _body_name(state: FailureState, k: int) -> str:
    """``body K (MOTION)``: the index the picture labels and its motion model."""
    motion = state.body_motion[k] if k < len(state.body_motion) else ""
    return f"body {k} ({motion})" if motion else f"body {k}"


def _box_name(state: FailureState, index: int) -> str:
    return f"block {index}" if index < state.n_static else "the map edge"


def _block_ahead(state: FailureState) -> float:
    """Distance (cm) along the line to the goal at which the robot's disc would touch a static
    block, or inf beyond :data:`BLOCK_AHEAD_CM` (or past the goal)."""
    robot, goal = state.robot_cm, state.goal_cm
    to_goal = goal - robot
    length = float(np.hypot(*to_goal))
    if length == 0.0 or state.n_static == 0:
        return math.inf
    reach = min(BLOCK_AHEAD_CM, length)
    distances = np.arange(0.0, reach + 1e-9, 1.0)
    points = robot + distances[:, None] * (to_goal / length)
    gap = _box_distance(points, state.blocking_rects_cm[: state.n_static]).min(axis=1)
    hit = np.flatnonzero(gap <= state.robot_radius_cm)
    return float(distances[hit[0]]) if len(hit) else math.inf


# -- diagnosis -----------------------------------------------------------------------------------
def _diagnose_collision(state: FailureState) -> Cause:
    heading = heading_cm_s(state)
    speed = float(np.hypot(*heading))
    bodies = list(state.touching_bodies)
    if not bodies and not state.touching_static:
        gaps = body_gaps(state)
        near = int(np.argmin(gaps)) if len(gaps) else None
        return Cause("collision_unclassified", "no contact at the last step", near)
    if bodies:
        # the body the robot moves into most (largest closing speed)
        def closing(k: int) -> float:
            n = _nearest_point_of_body(state, k) - state.robot_cm
            n = n / max(float(np.hypot(*n)), 1e-9)
            return float((heading - state.body_velocities_cm_s[-1, k]) @ n)

        k = max(bodies, key=closing)
        v_body = state.body_velocities_cm_s[-1, k]
        body_speed = float(np.hypot(*v_body))
        contact = _nearest_point_of_body(state, k) - state.robot_cm
        bearing = _angle_deg(contact, heading) if speed > 0 else 0.0
        course = _angle_deg(v_body, heading) if speed > 0 and body_speed > 0 else 0.0
        numbers = (
            f"{_body_name(state, k)} at {body_speed:.1f} cm/s, course {course:.0f} deg, bearing "
            f"{bearing:.0f} deg; robot at {speed:.1f} cm/s"
        )
        static_gap = _static_gap(state)
        if state.touching_static or static_gap <= SQUEEZE_GAP_CM:
            where = (
                _box_name(state, state.touching_static[0])
                if state.touching_static
                else f"a block {max(static_gap, 0.0):.1f} cm away"
            )
            return Cause(
                "squeezed", f"{_body_name(state, k)} against {where}; robot at {speed:.1f} cm/s", k
            )
        if speed < STANDING_FRACTION * state.max_speed_cm_s:
            return Cause("struck_standing", numbers, k)
        if body_speed < STILL_BODY_CM_S:
            return Cause("body_stopped", numbers, k)
        along = float(v_body @ heading) / speed
        if bearing >= 90.0 and along > speed:
            return Cause(
                "rammed_from_behind",
                f"{_body_name(state, k)} at {body_speed:.1f} cm/s ({along:.1f} along the robot's heading), "
                f"bearing {bearing:.0f} deg; robot at {speed:.1f} cm/s",
                k,
            )
        if course >= 135.0:
            return Cause("head_on", numbers, k)
        if course <= 45.0:
            return Cause("ran_into_slower", numbers, k)
        if bearing >= 45.0:
            return Cause("crossing_side", numbers, k)
        return Cause("crossing_front", numbers, k)
    # static contact only
    gaps = body_gaps(state)
    where = _box_name(state, state.touching_static[0])
    if len(gaps) and float(gaps.min()) <= NEAR_BODY_CM:
        k = int(np.argmin(gaps))
        return Cause(
            "hit_static_evading",
            f"{where} at {speed:.1f} cm/s, {_body_name(state, k)} {max(float(gaps[k]), 0.0):.0f} cm away",
            k,
        )
    return Cause("hit_static", f"{where} at {speed:.1f} cm/s")


def _diagnose_stuck(state: FailureState) -> Cause:
    window = state.stuck_window_steps or state.steps
    window = max(1, min(window, state.steps))
    seconds = window * state.control_dt_s
    recent = slice(len(state.positions_cm) - window - 1, None)
    if state.body_positions_cm.shape[1]:
        gaps = body_gaps(state, recent)  # (S, K)
        near_share = (gaps <= NEAR_BODY_CM).mean(axis=0)
        k = int(np.argmax(near_share))
        if near_share[k] >= 0.5:
            return Cause(
                "waiting_for_body",
                f"{_body_name(state, k)} within {NEAR_BODY_CM:g} cm in {near_share[k]:.0%} of the last "
                f"{seconds:.0f} s (now {max(float(gaps[-1, k]), 0.0):.0f} cm)",
                k,
            )
    points = state.positions_cm[recent]
    extent = np.ptp(points, axis=0)
    driven = float(np.hypot(*np.diff(points, axis=0).T).sum())
    box = f"a {extent[0]:.0f} x {extent[1]:.0f} cm box"
    ahead = _block_ahead(state)
    if math.isfinite(ahead):
        return Cause(
            "local_minimum",
            f"a block {ahead:.0f} cm ahead on the line to the goal; drove {driven:.0f} cm "
            f"within {box} in the last {seconds:.0f} s",
        )
    if driven >= OSCILLATION_MIN_CM and driven >= OSCILLATION_RATIO * float(np.hypot(*extent)):
        return Cause("oscillating", f"drove {driven:.0f} cm within {box} in {seconds:.0f} s")
    return Cause("stalled", f"drove {driven:.0f} cm in the last {seconds:.0f} s, no block ahead")


def _diagnose_timeout(state: FailureState) -> Cause:
    record = state.record
    shortest = record.shortest_length_cm
    ratio = record.path_length_cm / shortest if shortest > 0 else 1.0
    speeds = np.hypot(*np.diff(state.positions_cm, axis=0).T) / state.control_dt_s
    standing = (
        float((speeds < STANDING_FRACTION * state.max_speed_cm_s).mean()) if len(speeds) else 0
    )
    left = float(np.hypot(*(state.goal_cm - state.robot_cm)))
    if ratio >= DETOUR_RATIO:
        return Cause(
            "detour",
            f"drove {record.path_length_cm:.0f} cm, {ratio:.2f} x the shortest path; "
            f"{left:.0f} cm from the goal",
        )
    if standing >= WAITED_FRACTION:
        return Cause("waited", f"stood still in {standing:.0%} of the steps; {left:.0f} cm left")
    mean = float(speeds.mean()) if len(speeds) else 0.0
    return Cause(
        "too_slow",
        f"mean speed {mean:.1f} of {state.max_speed_cm_s:g} cm/s; {left:.0f} cm left",
    )


def diagnose(state: FailureState) -> Cause:
    """The cause of a failed episode from its state at failure (rules: the docstring of
    :mod:`dpf_gym.evaluation.explain`).

    Raises:
        ValueError: the episode succeeded (nothing to explain).
    """
    outcome = state.record.outcome
    if outcome == "collision":
        return _diagnose_collision(state)
    if outcome == "stuck":
        return _diagnose_stuck(state)
    if outcome == "timeout":
        return _diagnose_timeout(state)
    raise ValueError(f"episode {state.record.key} has outcome {outcome!r}: nothing to explain")
