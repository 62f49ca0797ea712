"""Explain every failure: replay a failed episode, draw its last moment, name its cause.

For each failed episode (outcome ``collision``, ``stuck`` or ``timeout``) the episode is
replayed (same env id, agent spec and seed give the same episode; the replayed record is
checked against the given one with :meth:`EpisodeRecord.without_timing`, and a mismatch is
reported, never hidden), the true env state at the failure is read from ``env.unwrapped``
(the evaluator may: it is not an agent), and

* a picture of the moment of failure is drawn (``AGENT_ENV_SEED.png``): the whole map and a
  close-up around the robot, with the robot, its executed path (black dotted), its current
  plan (``agent.stats()["planned_path_cm"]``, red) and candidate paths (grey dotted), every
  moving body (blue) with its velocity arrow and, for those near the robot, its
  constant-velocity predicted motion over the next :data:`PREDICTION_S` seconds (dashed,
  with the body's outline where it will be), the static blocks (black), start (orange) and
  goal (green);
* a one-line cause is computed from that state by the rules below (:func:`diagnose`).

Writes, into one folder, the pictures, ``explain.md`` (a table of every failure and a count
of causes per agent) and ``explain.json`` (the same, machine-readable).

## Causes

Symbols: ``T`` the last step; the robot's *heading* ``h`` and speed ``s_r`` are those of its
displacement over the :data:`HEADING_WINDOW_S` seconds before the last step (the impact step
itself is left out: contact deflects it); ``v_b`` a body's velocity over the last control
period; ``n`` the direction from the robot's centre to the nearest point of the body;
*bearing* the angle between ``n`` and ``h`` (0 deg: the body is dead ahead; 180 deg: right
behind); *course* the angle between ``v_b`` and ``h`` (0 deg: same direction; 180 deg:
opposite). The bodies and blocks the robot touches are the physics world's contacts at
``T``. Rules are tried in the order listed; the first that holds names the cause.

**collision**

* ``squeezed``, *squeezed between a body and a block*: the robot touches a moving body and,
  at the same time, a static block or the map edge (its surface within
  :data:`SQUEEZE_GAP_CM` of one).
* ``hit_static_evading``, *hit a static block while evading a body*: it touches only static
  blocks or the map edge, and a moving body's surface is within :data:`NEAR_BODY_CM` of the
  robot's.
* ``hit_static``, *hit a static block*: it touches only static blocks or the map edge.
* ``struck_standing``, *struck while standing still*: it touches a body and ``s_r`` is below
  :data:`STANDING_FRACTION` of the robot's maximum speed (it waited, and the body drove
  into it).
* ``body_stopped``, *drove into a stopped body*: the body it touches moves slower than
  :data:`STILL_BODY_CM_S`.
* ``rammed_from_behind``, *rammed from behind by a faster body*: bearing >= 90 deg (the body
  is behind the robot's beam) and the body's speed along ``h``, ``v_b . h``, exceeds ``s_r``
  (it caught up with the robot).
* ``head_on``, *head-on*: course >= 135 deg.
* ``ran_into_slower``, *ran into a slower body ahead*: course <= 45 deg (same direction,
  the robot caught up with it).
* ``crossing_side``, *side impact while crossing (entered a crossing too late)*: 45 < course
  < 135 deg and bearing >= 45 deg: a body crossing the robot's way hit its side.
* ``crossing_front``, *drove into a crossing body*: 45 < course < 135 deg and bearing < 45
  deg: the robot drove into the flank of a body crossing in front of it (it did not wait).
* ``collision_unclassified``: no contact found (should not happen: it would be a bug).

**stuck** (the env's rule: no progress in cost-to-go over its stuck window, 30 s by default;
the rules look at the robot over that window)

* ``waiting_for_body``, *waiting behind a body that never cleared*: a moving body's surface
  was within :data:`NEAR_BODY_CM` of the robot's in at least half of the window's steps.
* ``local_minimum``, *trapped in a local minimum*: a static block lies on the straight line
  from the robot to the goal within :data:`BLOCK_AHEAD_CM` (the robot's disc swept along
  that line touches it): the goal's pull is balanced by the block's push.
* ``oscillating``, *oscillating*: the robot drove at least :data:`OSCILLATION_RATIO` times the
  diagonal of the box its positions filled over the window (and at least
  :data:`OSCILLATION_MIN_CM`): back and forth without progress.
* ``stalled``, *stalled in the open*: none of the above (the robot stood still with no block
  or body in the way: the agent chose to).

**timeout** (the id's step limit)

* ``detour``, *detour*: the path driven is at least :data:`DETOUR_RATIO` times the static
  shortest path.
* ``waited``, *too slow: waited*: the robot moved slower than :data:`STANDING_FRACTION` of its
  maximum speed in at least :data:`WAITED_FRACTION` of the steps.
* ``too_slow``, *too slow*: none of the above (it drove, slowly).
"""

from __future__ import annotations

import json
import math
import re
import sys
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dpf_gym.evaluation.records import EpisodeRecord
from dpf_gym.evaluation.runner import run_episode

__all__ = [
    "CAUSES",
    "Cause",
    "Explanation",
    "FailureState",
    "diagnose",
    "explain_failures",
    "explain_records",
    "explain_states",
    "plot_failure",
    "replay",
]

#: seconds of constant-velocity prediction drawn for each body near the robot
PREDICTION_S = 2.5
#: bodies whose surface is within this of the robot's get a prediction in the picture (cm)
PICTURE_NEAR_CM = 150.0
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

#: cause code -> (outcome, one-line label); the rules are in the module docstring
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

_ROBOT_BLUE = "#1f5fbf"
_OBSTACLE_BLUE = "#4f8fe0"
_CULPRIT = "magenta"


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


@dataclass(frozen=True)
class Explanation:
    """One explained failure."""

    record: EpisodeRecord
    cause: Cause
    picture: str
    replay_matches: bool

    def as_dict(self) -> dict[str, Any]:
        r = self.record
        return {
            "agent": r.agent,
            "env_id": r.env_id,
            "seed": r.seed,
            "outcome": r.outcome,
            "time_s": r.travel_time_s,
            "cause": self.cause.code,
            "cause_label": self.cause.label,
            "detail": self.cause.detail,
            "body": self.cause.body,
            "picture": self.picture,
            "replay_matches": self.replay_matches,
        }


# -- replay --------------------------------------------------------------------------------------
_PLAN_KEYS = ("planned_path_cm", "candidate_paths_cm", "path_net_cm", "switch_points_cm")


def _copy_plan(stats: Mapping[str, Any]) -> dict[str, Any]:
    plan: dict[str, Any] = {}
    for key in _PLAN_KEYS:
        value = stats.get(key)
        if value is None:
            continue
        if isinstance(value, np.ndarray):
            plan[key] = np.array(value, dtype=float)
        else:
            plan[key] = [np.array(p, dtype=float) for p in value]
    return plan


def replay(
    env_id: str,
    agent: str,
    seed: int,
    env_kwargs: Mapping[str, Any] | None = None,
    agent_params: Mapping[str, Any] | None = None,
) -> FailureState:
    """Play one episode (as :func:`~dpf_gym.evaluation.runner.run_episode` does, so the same
    id, spec and seed give the same episode) and keep what :func:`diagnose` and
    :func:`plot_failure` need, the env's true state at the end included.

    ``env_id`` may be an env spec (a record's canonical name, ``ID:KEY=VALUE...``): the env
    is made with its options, and ``env_kwargs`` are added to them."""
    from dpf_gym.evaluation.env_specs import make_env
    from dpf_gym.physics import MOTION_CODES

    motion_names = {code: name for name, code in MOTION_CODES.items()}
    if agent_params is None:
        from dpf_gym.evaluation.plan import agent_params_for

        agent_params = agent_params_for(agent, env_id)
    env = make_env(env_id, **dict(env_kwargs or {}))
    positions: list[np.ndarray] = []
    body_positions: list[np.ndarray] = []
    body_velocities: list[np.ndarray] = []
    state: dict[str, Any] = {}

    def on_step(env_: Any, agent_: Any, observation: dict, info: dict) -> None:
        world = env_.unwrapped._world
        if "reset_info" not in state:
            state["reset_info"] = info
        state["agent"] = agent_
        positions.append(np.array(world.robot_xy, dtype=float))
        body_positions.append(np.array(world.bodies.position_cm, dtype=float))
        body_velocities.append(np.array(world.moving_velocities_cm_s, dtype=float))

    try:
        record = run_episode(
            env_id, agent, seed, agent_params=dict(agent_params), on_step=on_step, env=env
        )
        inner = env.unwrapped
        world = inner._world
        n_blocking = len(world.blocking_rects_cm)
        touching = sorted(int(k) for k in world._touching)
        info = state["reset_info"]
        k = world.bodies.count
        return FailureState(
            record=record,
            map_prior=info["map_prior"],
            start_cm=np.asarray(info["start_cm"], dtype=float),
            goal_cm=np.asarray(info["goal_cm"], dtype=float),
            positions_cm=np.array(positions),
            body_positions_cm=np.array(body_positions).reshape(len(positions), k, 2),
            body_velocities_cm_s=np.array(body_velocities).reshape(len(positions), k, 2),
            body_half_extent_cm=np.array(world.bodies.half_extent_cm, dtype=float),
            body_is_circle=np.array(world.bodies.is_circle, dtype=bool),
            blocking_rects_cm=np.array(world.blocking_rects_cm, dtype=float),
            n_static=int(len(inner._static_rects)),
            touching_static=tuple(i for i in touching if i < n_blocking),
            touching_bodies=tuple(i - n_blocking for i in touching if i >= n_blocking),
            robot_radius_cm=float(world.layout.robot_radius_cm),
            max_speed_cm_s=float(world.layout.max_speed_cm_s),
            control_dt_s=float(world.layout.control_dt_s),
            stuck_window_steps=int(inner._stuck_window_steps),
            body_motion=tuple(motion_names.get(int(m), "?") for m in world.bodies.motion),
            plan=_copy_plan(state["agent"].stats()) if "agent" in state else {},
        )
    finally:
        env.close()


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


def _body_gaps(state: FailureState, step: int | slice = -1) -> np.ndarray:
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


def _heading(state: FailureState) -> np.ndarray:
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
    heading = _heading(state)
    speed = float(np.hypot(*heading))
    bodies = list(state.touching_bodies)
    if not bodies and not state.touching_static:
        gaps = _body_gaps(state)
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
    gaps = _body_gaps(state)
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
        gaps = _body_gaps(state, recent)  # (S, K)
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
    """The cause of a failed episode from its state at failure (rules: module docstring).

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


# -- picture -------------------------------------------------------------------------------------
def _body_patch(state: FailureState, k: int, centre: np.ndarray, **style):
    from matplotlib.patches import Circle, Rectangle

    hx, hy = state.body_half_extent_cm[k]
    if state.body_is_circle[k]:
        return Circle(tuple(centre), hx, **style)
    return Rectangle((centre[0] - hx, centre[1] - hy), 2 * hx, 2 * hy, **style)


def _draw_panel(ax, state: FailureState, cause: Cause, zoom: bool) -> None:
    from matplotlib.patches import Circle

    from dpf_gym.evaluation.plots import draw_endpoints, draw_map, draw_polyline, draw_polylines

    draw_map(ax, state.map_prior)
    draw_polylines(
        ax, state.plan.get("candidate_paths_cm"), color="0.45", ls=":", lw=1.0, label="candidates"
    )
    draw_polyline(ax, state.plan.get("planned_path_cm"), color="red", lw=1.5, label="planned path")
    draw_polyline(ax, state.positions_cm, color="black", ls=":", lw=1.8, label="executed")
    draw_endpoints(ax, state.start_cm, state.goal_cm)
    robot = state.robot_cm
    ax.add_patch(
        Circle(
            tuple(robot), state.robot_radius_cm, fc=_ROBOT_BLUE, ec="black", lw=1.0, alpha=0.9,
            zorder=6, label="robot",
        )
    )  # fmt: skip
    heading = _heading(state)
    ax.quiver(
        [robot[0]], [robot[1]], [heading[0]], [heading[1]], color="black", angles="xy",
        scale_units="xy", scale=0.25, width=0.005, zorder=8,
    )  # fmt: skip
    ahead = robot + PREDICTION_S * heading
    ax.plot([robot[0], ahead[0]], [robot[1], ahead[1]], "--", color="black", lw=1.0, zorder=6)
    ax.add_patch(
        Circle(tuple(ahead), state.robot_radius_cm, fill=False, ec="black", ls="--", lw=1.0)
    )
    gaps = _body_gaps(state) if state.body_half_extent_cm.shape[0] else np.zeros(0)
    times = np.linspace(0.0, PREDICTION_S, 11)
    predicted = False
    for k in range(len(gaps)):
        centre = state.body_positions_cm[-1, k]
        velocity = state.body_velocities_cm_s[-1, k]
        culprit = cause.body == k
        near = gaps[k] <= PICTURE_NEAR_CM
        ax.add_patch(
            _body_patch(
                state, k, centre, fc=_OBSTACLE_BLUE, alpha=0.75 if near else 0.35,
                ec=_CULPRIT if culprit else "none", lw=2.0, zorder=5,
                label="moving body" if k == 0 else None,
            )
        )  # fmt: skip
        ax.quiver(
            [centre[0]], [centre[1]], [velocity[0]], [velocity[1]], color=_ROBOT_BLUE,
            angles="xy", scale_units="xy", scale=0.25, width=0.006, zorder=7,
        )  # fmt: skip
        if near:
            track = centre + times[:, None] * velocity
            ax.plot(
                track[:, 0], track[:, 1], "--", color=_ROBOT_BLUE, lw=1.2, zorder=5,
                label=f"next {PREDICTION_S:g} s at constant velocity" if not predicted else None,
            )  # fmt: skip
            predicted = True
            ax.add_patch(
                _body_patch(
                    state, k, track[-1], fill=False, ec=_OBSTACLE_BLUE, ls="--", lw=1.0, zorder=5
                )
            )
        if zoom or near:
            ax.annotate(
                str(k), tuple(centre), xytext=(4, 4), textcoords="offset points", fontsize=8,
                color=_CULPRIT if culprit else _ROBOT_BLUE, zorder=9,
            )  # fmt: skip
    if zoom:
        half = 80.0
        width, height = float(state.map_prior["width_cm"]), float(state.map_prior["height_cm"])
        x0 = min(max(robot[0] - half, 0.0), max(width - 2 * half, 0.0))
        y0 = min(max(robot[1] - half, 0.0), max(height - 2 * half, 0.0))
        ax.set_xlim(x0, min(x0 + 2 * half, width))
        ax.set_ylim(y0, min(y0 + 2 * half, height))
        ax.set_title(
            f"close-up; dashed: robot and bodies in {PREDICTION_S:g} s at constant velocity\n"
            "magenta outline: the body the cause names",
            fontsize=8,
        )
    else:
        ax.set_title("map", fontsize=9)
    ax.set_xlabel("x (cm)", fontsize=8)
    ax.tick_params(labelsize=7)


def plot_failure(state: FailureState, cause: Cause, path: str | Path) -> Path:
    """Draw the moment of failure: the whole map and a close-up around the robot."""
    from dpf_gym.evaluation.plots import new_figure, save_figure

    prior = state.map_prior
    aspect = float(prior["height_cm"]) / float(prior["width_cm"])
    figure = new_figure(11.0, max(5.0 * min(aspect, 1.4), 3.0) + 1.4)
    full, zoom = figure.subplots(1, 2, gridspec_kw={"width_ratios": [1.0, 0.75]})
    _draw_panel(full, state, cause, zoom=False)
    _draw_panel(zoom, state, cause, zoom=True)
    handles, labels = full.get_legend_handles_labels()
    figure.legend(handles, labels, loc="lower center", ncol=min(len(labels), 5), fontsize=8)
    r = state.record
    figure.suptitle(
        f"{r.agent} on {r.env_id}, seed {r.seed}: {r.outcome} at t = {r.travel_time_s:.1f} s\n"
        f"{cause.line}",
        fontsize=10,
    )
    return save_figure(figure, Path(path))


# -- many failures -------------------------------------------------------------------------------
def picture_name(record: EpisodeRecord) -> str:
    """``AGENT_ENV_SEED.png`` with anything but letters, digits, ``.``, ``-`` made ``_``
    (``ENV`` the env id or spec without ``dpf_gym/``)."""
    from dpf_gym.evaluation.env_specs import env_short_name

    env = env_short_name(record.env_id)
    raw = f"{record.agent}_{env}_{record.seed}"
    return re.sub(r"[^A-Za-z0-9.\-]+", "_", raw) + ".png"


def _stderr(line: str) -> None:
    print(line, file=sys.stderr)


def _explain_state(state: FailureState, out: Path, matches: bool) -> Explanation:
    cause = diagnose(state)
    name = picture_name(state.record)
    plot_failure(state, cause, out / name)
    return Explanation(state.record, cause, name, matches)


def explain_records(
    records: Iterable[EpisodeRecord],
    out_dir: str | Path,
    env_kwargs: Mapping[str, Any] | None = None,
    check_replay: bool = True,
    note: Callable[[str], None] | None = None,
) -> list[Explanation]:
    """Replay, diagnose and draw each failed record (successes are skipped); no summary files.

    Args:
        records: episodes (``records.csv`` rows); only those whose outcome is not success.
        out_dir: folder for the pictures (must exist).
        env_kwargs: the ``gym.make`` overrides the records were made with.
        check_replay: compare each replay with its record (without timing) and report a
            mismatch through ``note``.
        note: called with warnings (default: stderr).
    """
    note = note or _stderr
    out = Path(out_dir)
    explanations = []
    for record in records:
        if record.outcome == "success":
            continue
        state = replay(record.env_id, record.agent, record.seed, env_kwargs)
        replayed = state.record.without_timing()
        matches = replayed == record.without_timing()
        if check_replay and not matches:
            changed = [
                f"{k} {v!r} -> {replayed[k]!r}"
                for k, v in record.without_timing().items()
                if replayed[k] != v
            ]
            note(
                f"warning: the replay of {record.agent} on {record.env_id} seed {record.seed} "
                f"differs from its record ({'; '.join(changed[:4])}); the picture shows the "
                "replay"
            )
        if state.record.outcome == "success":
            note(
                f"warning: {record.agent} on {record.env_id} seed {record.seed} succeeded "
                "when replayed: nothing to draw"
            )
            continue
        explanations.append(_explain_state(state, out, matches or not check_replay))
    return explanations


def _first_per_agent(records: list[EpisodeRecord], limit: int | None) -> list[EpisodeRecord]:
    if limit is None:
        return records
    kept: Counter = Counter()
    chosen = []
    for r in records:
        if kept[r.agent] < limit:
            kept[r.agent] += 1
            chosen.append(r)
    return chosen


def cause_counts(explanations: Sequence[Explanation]) -> dict[str, dict[str, int]]:
    """agent -> cause code -> count (most frequent first)."""
    counts: dict[str, Counter] = {}
    for e in explanations:
        counts.setdefault(e.record.agent, Counter())[e.cause.code] += 1
    return {agent: dict(c.most_common()) for agent, c in counts.items()}


def write_summary(
    explanations: Sequence[Explanation],
    out_dir: str | Path,
    episodes: Mapping[str, int] | None = None,
) -> tuple[Path, Path]:
    """Write ``explain.md`` and ``explain.json`` for ``explanations`` into ``out_dir``.

    ``episodes`` (agent -> episodes looked at) adds the failure share to the summary.
    """
    out = Path(out_dir)
    counts = cause_counts(explanations)
    data = {
        "failures": [e.as_dict() for e in explanations],
        "counts": counts,
        "episodes": dict(episodes or {}),
        "causes": {code: {"outcome": o, "label": label} for code, (o, label) in CAUSES.items()},
    }
    json_path = out / "explain.json"
    json_path.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    lines = ["# Failures explained", ""]
    if episodes:
        looked = ", ".join(f"{a}: {n}" for a, n in episodes.items())
        lines += [f"Episodes looked at per agent: {looked}.", ""]
    lines += ["## Causes per agent", ""]
    if not explanations:
        lines += ["No failed episode.", ""]
    else:
        lines += ["| agent | failures | cause | count |", "|---|---|---|---|"]
        for agent, by_cause in counts.items():
            total = sum(by_cause.values())
            for index, (code, n) in enumerate(by_cause.items()):
                lines.append(
                    f"| {agent if index == 0 else ''} | {total if index == 0 else ''} | "
                    f"{CAUSES[code][1]} (`{code}`) | {n} |"
                )
        lines += ["", "## Every failure", ""]
        lines += [
            "| agent | env | seed | outcome | t (s) | cause | picture |",
            "|---|---|---|---|---|---|---|",
        ]
        for e in explanations:
            r = e.record
            cause = e.cause.line.replace("|", "/")
            if not e.replay_matches:
                cause += " (replay differs from the record)"
            lines.append(
                f"| {r.agent} | {r.env_id} | {r.seed} | {r.outcome} | {r.travel_time_s:.1f} | "
                f"{cause} | [{e.picture}]({e.picture}) |"
            )
    lines += [
        "",
        "Causes are computed from the true env state at the failure by the rules of "
        "`dpf_gym/evaluation/explain.py` (its docstring lists each rule).",
        "",
    ]
    md_path = out / "explain.md"
    md_path.write_text("\n".join(lines), encoding="utf-8")
    return md_path, json_path


def explain_failures(
    records: Iterable[EpisodeRecord],
    out_dir: str | Path,
    env_kwargs: Mapping[str, Any] | None = None,
    note: Callable[[str], None] | None = None,
    max_per_agent: int | None = None,
) -> list[Explanation]:
    """Explain every failed episode of ``records`` into ``out_dir`` (created): one picture per
    failure, ``explain.md`` and ``explain.json``. What a compare report calls.

    Args:
        records: episodes, e.g. :func:`~dpf_gym.evaluation.records.read_records` of a
            compare folder's ``records.csv``; successes are counted, not replayed.
        out_dir: the output folder.
        env_kwargs: ``gym.make`` overrides the records were made with (none for compare's).
        note: warnings, e.g. a replay that differs from its record (default: stderr).
        max_per_agent: explain at most this many failures per agent (the first, in the
            records' order).
    """
    from dpf_gym.outputs import prepare_folder

    records = list(records)
    out = prepare_folder(out_dir)
    failed = _first_per_agent([r for r in records if r.outcome != "success"], max_per_agent)
    explanations = explain_records(failed, out, env_kwargs=env_kwargs, note=note)
    write_summary(explanations, out, dict(Counter(r.agent for r in records)))
    return explanations


def explain_states(
    records: Iterable[EpisodeRecord],
    states: Mapping[tuple[str, str, int], FailureState],
    out_dir: str | Path,
    max_per_agent: int | None = None,
) -> list[Explanation]:
    """:func:`explain_failures` for episodes just played with :func:`replay`: ``states``
    (record key -> state) holds the failures' states, so nothing is played again."""
    from dpf_gym.outputs import prepare_folder

    records = list(records)
    out = prepare_folder(out_dir)
    failed = _first_per_agent([r for r in records if r.outcome != "success"], max_per_agent)
    explanations = [_explain_state(states[r.key], out, True) for r in failed]
    write_summary(explanations, out, dict(Counter(r.agent for r in records)))
    return explanations


def append_summary_to_report(report_path: str | Path, explain_dir: str | Path) -> None:
    """Append the causes per agent (from ``explain_dir/explain.json``) to a compare
    ``report.md``, with a link to the full ``explain.md``: what ``compare --explain`` does."""
    report_path, explain_dir = Path(report_path), Path(explain_dir)
    data = json.loads((explain_dir / "explain.json").read_text(encoding="utf-8"))
    relative = explain_dir.name if explain_dir.parent == report_path.parent else str(explain_dir)
    lines = ["", "## Failures explained", ""]
    counts = data.get("counts", {})
    if not counts:
        lines.append("No failed episode.")
    else:
        lines += ["| agent | failures | cause | count |", "|---|---:|---|---:|"]
        for agent, by_cause in counts.items():
            total = sum(by_cause.values())
            for index, (code, n) in enumerate(by_cause.items()):
                label = CAUSES[code][1] if code in CAUSES else code
                lines.append(
                    f"| {agent if index == 0 else ''} | {total if index == 0 else ''} | "
                    f"{label} | {n} |"
                )
    lines += [
        "",
        f"Every failure, with its picture: [{relative}/explain.md]({relative}/explain.md)",
        "",
    ]
    with open(report_path, "a", encoding="utf-8") as handle:
        handle.write("\n".join(lines))
