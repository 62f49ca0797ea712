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

import sys
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from dpf_gym.evaluation.explain_causes import (
    BLOCK_AHEAD_CM,
    CAUSES,
    DETOUR_RATIO,
    HEADING_WINDOW_S,
    NEAR_BODY_CM,
    OSCILLATION_MIN_CM,
    OSCILLATION_RATIO,
    SQUEEZE_GAP_CM,
    STANDING_FRACTION,
    STILL_BODY_CM_S,
    WAITED_FRACTION,
    Cause,
    FailureState,
    diagnose,
)
from dpf_gym.evaluation.explain_pictures import PICTURE_NEAR_CM, PREDICTION_S, plot_failure
from dpf_gym.evaluation.explain_summary import (
    Explanation,
    append_summary_to_report,
    cause_counts,
    picture_name,
    write_summary,
)
from dpf_gym.evaluation.records import EpisodeRecord
from dpf_gym.evaluation.runner import run_episode

__all__ = [
    "BLOCK_AHEAD_CM",
    "CAUSES",
    "DETOUR_RATIO",
    "HEADING_WINDOW_S",
    "NEAR_BODY_CM",
    "OSCILLATION_MIN_CM",
    "OSCILLATION_RATIO",
    "PICTURE_NEAR_CM",
    "PREDICTION_S",
    "SQUEEZE_GAP_CM",
    "STANDING_FRACTION",
    "STILL_BODY_CM_S",
    "WAITED_FRACTION",
    "Cause",
    "Explanation",
    "FailureState",
    "append_summary_to_report",
    "cause_counts",
    "diagnose",
    "explain_failures",
    "explain_records",
    "explain_states",
    "picture_name",
    "plot_failure",
    "replay",
    "write_summary",
]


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
