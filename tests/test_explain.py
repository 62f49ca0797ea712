"""``dpf-gym explain``: failures built with a known cause are named that cause, and the
command writes one picture per failure and lists each in explain.md."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from dpf_gym.cli import main
from dpf_gym.config import MovingBodyConfig
from dpf_gym.evaluation.explain import (
    CAUSES,
    FailureState,
    diagnose,
    explain_failures,
    explain_records,
    picture_name,
    replay,
)
from dpf_gym.evaluation.records import EpisodeRecord, read_records, write_records

STATIC = "dpf_gym/Static300x150-v0"
SEED = 1_500_000  # the test split's first seed


def _linear(position, heading_deg, speed, radius=10.0):
    return MovingBodyConfig(
        motion="linear",
        position_cm=position,
        heading_deg_range=(heading_deg, heading_deg),
        speed_cm_s_range=(speed, speed),
        radius_cm=radius,
    )


# -- real episodes with a known cause ------------------------------------------------------------
# Blind A* on the static map drives its first leg from about (19, 18) towards (104, 96), at
# 42.7 degrees, at full speed (8 cm/s).


def test_body_driven_head_on_into_astar_is_head_on():
    body = _linear((100.0, 92.0), 180.0 + 42.7, 5.0)
    state = replay(STATIC, "astar", SEED, env_kwargs={"moving_bodies": (body,)})
    assert state.record.outcome == "collision"
    cause = diagnose(state)
    assert cause.code == "head_on", cause.line
    assert cause.body == 0
    assert state.touching_bodies == (0,)


def test_body_heading_west_down_the_last_leg_is_head_on():
    # the brief's set-up: a body at 5 cm/s heading 180 degrees down A*'s eastward last leg
    body = _linear((240.0, 128.0), 180.0, 5.0)
    state = replay(STATIC, "astar", SEED, env_kwargs={"moving_bodies": (body,)})
    assert state.record.outcome == "collision"
    assert diagnose(state).code == "head_on"


def test_faster_body_from_behind_on_the_same_line_rams_from_behind():
    body = _linear((20.0, 19.0), 43.0, 14.0, radius=8.0)
    kwargs = {"start_cm": (45.0, 42.0), "moving_bodies": (body,)}
    state = replay(STATIC, "astar", SEED, env_kwargs=kwargs)
    assert state.record.outcome == "collision"
    cause = diagnose(state)
    assert cause.code == "rammed_from_behind", cause.line
    assert "14.0 cm/s" in cause.detail


def test_slower_body_from_behind_does_not_catch_the_robot():
    # the control: the same body at 5 cm/s never reaches a robot driving away at 8
    body = _linear((20.0, 19.0), 43.0, 5.0, radius=8.0)
    kwargs = {"start_cm": (45.0, 42.0), "moving_bodies": (body,)}
    state = replay(STATIC, "astar", SEED, env_kwargs=kwargs)
    assert state.record.outcome == "success"
    with pytest.raises(ValueError, match="nothing to explain"):
        diagnose(state)


def test_plain_pf_in_the_u_cup_is_trapped_in_a_local_minimum():
    state = replay(STATIC, "pf", SEED)
    assert state.record.outcome == "stuck"
    cause = diagnose(state)
    assert cause.code == "local_minimum", cause.line
    # it is inside the cup (x 148-200, y 55-105), facing the cup's inner wall
    x, y = state.robot_cm
    assert 148.0 < x < 200.0 and 55.0 < y < 105.0


# -- the rules, on states built by hand ----------------------------------------------------------
def _record(outcome="collision", path_length=100.0, shortest=100.0, steps=50):
    return EpisodeRecord(
        agent="astar", env_id=STATIC, seed=1, outcome=outcome, path_length_cm=path_length,
        shortest_length_cm=shortest, travel_time_s=steps * 0.1, plan_time_s=0.0,
        plan_time_offline_s=0.0, plan_time_online_s=0.0, plan_cpu_s=0.0, nodes_expanded=0,
        switches=0, switches_link=0, replans=0, collisions=1, min_clearance_cm=0.0,
        mean_clearance_cm=10.0, smoothness=0.0, steps=steps,
    )  # fmt: skip


def _state(
    positions,
    bodies=(),
    velocities=(),
    touching_static=(),
    touching_bodies=(),
    rects=((0.0, -50.0, 300.0, 0.0),),
    n_static=0,
    record=None,
    goal=(280.0, 75.0),
):
    positions = np.asarray(positions, dtype=float)
    t = len(positions)
    k = len(bodies)
    body_pos = np.repeat(np.asarray(bodies, dtype=float).reshape(1, k, 2), t, axis=0)
    body_vel = np.repeat(np.asarray(velocities, dtype=float).reshape(1, k, 2), t, axis=0)
    prior = {
        "occupancy": np.zeros((15, 30), bool), "inflated": np.zeros((15, 30), bool),
        "resolution_cm": 10.0, "origin_cm": np.zeros(2), "width_cm": 300.0,
        "height_cm": 150.0, "robot_radius_cm": 10.0,
    }  # fmt: skip
    return FailureState(
        record=record or _record(steps=t - 1),
        map_prior=prior,
        start_cm=positions[0],
        goal_cm=np.asarray(goal, dtype=float),
        positions_cm=positions,
        body_positions_cm=body_pos,
        body_velocities_cm_s=body_vel,
        body_half_extent_cm=np.full((k, 2), 10.0),
        body_is_circle=np.ones(k, bool),
        blocking_rects_cm=np.asarray(rects, dtype=float).reshape(-1, 4),
        n_static=n_static,
        touching_static=tuple(touching_static),
        touching_bodies=tuple(touching_bodies),
        robot_radius_cm=10.0,
        max_speed_cm_s=8.0,
        control_dt_s=0.1,
        stuck_window_steps=300,
    )


def _east(steps=20, speed=8.0, y=75.0):
    """A robot driving east at ``speed``, ending at (100, y)."""
    return [(100.0 - speed * 0.1 * (steps - i), y) for i in range(steps + 1)]


@pytest.mark.parametrize(
    ("body", "velocity", "code"),
    [
        ((120.0, 75.0), (-5.0, 0.0), "head_on"),
        ((80.0, 75.0), (14.0, 0.0), "rammed_from_behind"),
        ((120.0, 75.0), (3.0, 0.0), "ran_into_slower"),
        ((100.0, 95.0), (0.0, -6.0), "crossing_side"),  # came down onto the robot's flank
        ((118.0, 85.0), (0.0, -6.0), "crossing_front"),  # the robot drove into its flank
        ((120.0, 75.0), (0.0, 0.0), "body_stopped"),
    ],
)
def test_collision_rules(body, velocity, code):
    state = _state(_east(), bodies=[body], velocities=[velocity], touching_bodies=[0])
    cause = diagnose(state)
    assert cause.code == code, cause.line
    assert cause.body == 0


def test_a_crossing_body_hitting_the_rear_quarter_is_not_rammed_from_behind():
    # behind the beam, but slower than the robot along its heading: a crossing body
    state = _state(_east(), bodies=[(88.0, 91.0)], velocities=[(2.0, -7.0)], touching_bodies=[0])
    assert diagnose(state).code == "crossing_side"


def test_a_standing_robot_is_struck_whatever_the_geometry():
    still = [(100.0, 75.0)] * 21
    state = _state(still, bodies=[(120.0, 75.0)], velocities=[(-5.0, 0.0)], touching_bodies=[0])
    assert diagnose(state).code == "struck_standing"


def test_static_contacts_and_squeezes():
    rects = ((100.0, 85.0, 150.0, 120.0), (0.0, -50.0, 300.0, 0.0))
    static = _state(_east(), rects=rects, n_static=1, touching_static=[0])
    cause = diagnose(static)
    assert cause.code == "hit_static" and "block 0" in cause.detail
    evading = _state(
        _east(), bodies=[(60.0, 75.0)], velocities=[(5.0, 0.0)], rects=rects, n_static=1,
        touching_static=[0],
    )  # fmt: skip
    assert diagnose(evading).code == "hit_static_evading"
    squeezed = _state(
        _east(), bodies=[(100.0, 55.0)], velocities=[(0.0, 5.0)], rects=rects, n_static=1,
        touching_static=[0], touching_bodies=[0],
    )  # fmt: skip
    cause = diagnose(squeezed)
    assert cause.code == "squeezed" and "block 0" in cause.detail
    edge = _state(_east(), rects=rects, n_static=1, touching_static=[1])
    assert "map edge" in diagnose(edge).detail


def test_stuck_rules():
    stuck = _record(outcome="stuck", steps=300)
    # a body beside the robot all the window
    still = [(100.0, 75.0)] * 301
    waiting = _state(still, bodies=[(125.0, 75.0)], velocities=[(0.0, 0.0)], record=stuck)
    assert diagnose(waiting).code == "waiting_for_body"
    # the same body 100 cm away, nothing ahead: stalled in the open
    far = _state(still, bodies=[(125.0, 175.0)], velocities=[(0.0, 0.0)], record=stuck)
    assert diagnose(far).code == "stalled"
    # back and forth over 10 cm
    wobble = [(100.0 + 10.0 * (i % 2), 75.0) for i in range(301)]
    assert diagnose(_state(wobble, record=stuck)).code == "oscillating"
    # a block between the robot and the goal, 20 cm ahead
    block = ((130.0, 40.0, 140.0, 110.0),)
    trapped = _state(wobble, rects=block, n_static=1, record=stuck)
    cause = diagnose(trapped)
    assert cause.code == "local_minimum" and "block 20 cm ahead" in cause.detail


def test_timeout_rules():
    positions = _east(steps=100, speed=4.0)
    slow = _state(positions, record=_record(outcome="timeout", path_length=40.0, steps=100))
    assert diagnose(slow).code == "too_slow"
    detour = _state(positions, record=_record(outcome="timeout", path_length=400.0, shortest=200.0))
    assert diagnose(detour).code == "detour"
    waited = [positions[0]] * 60 + positions[:41]
    stood = _state(waited, record=_record(outcome="timeout", path_length=40.0, steps=100))
    assert diagnose(stood).code == "waited"


def test_every_rule_in_the_docstring():
    import dpf_gym.evaluation.explain as module

    for code in CAUSES:
        assert f"``{code}``" in module.__doc__, code


def test_picture_names_are_plain():
    record = replace(_record(), agent="dpf:switching=false", seed=1500007)
    assert picture_name(record) == "dpf_switching_false_Static300x150-v0_1500007.png"


# -- files and the command -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def pf_records():
    """Two plain-pf episodes on the static map (both stuck in the cup), one A* success."""
    from dpf_gym.evaluation.runner import run_episode

    records = [run_episode(STATIC, "pf", SEED + i) for i in range(2)]
    records.append(run_episode(STATIC, "astar", SEED))
    assert [r.outcome for r in records] == ["stuck", "stuck", "success"]
    return records


def test_explain_failures_writes_one_picture_per_failure(tmp_path, pf_records):
    out = tmp_path / "explained"
    explanations = explain_failures(pf_records, out)
    assert [e.record.seed for e in explanations] == [SEED, SEED + 1]
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == [f"pf_Static300x150-v0_{SEED}.png", f"pf_Static300x150-v0_{SEED + 1}.png"]
    for name in pngs:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = (out / "explain.md").read_text()
    for name in pngs:
        assert f"]({name})" in text
    assert text.count("trapped in a local minimum") == 3  # two rows and the summary
    data = json.loads((out / "explain.json").read_text())
    assert data["counts"] == {"pf": {"local_minimum": 2}}
    assert data["episodes"] == {"pf": 2, "astar": 1}
    assert all(f["replay_matches"] for f in data["failures"])


def test_a_replay_that_differs_from_its_record_is_reported(tmp_path, pf_records):
    changed = replace(pf_records[0], path_length_cm=pf_records[0].path_length_cm + 1.0)
    notes = []
    [explanation] = explain_records([changed], tmp_path, note=notes.append)
    assert not explanation.replay_matches
    assert len(notes) == 1 and "differs from its record" in notes[0]
    assert "path_length_cm" in notes[0]


def test_command_on_a_results_folder(tmp_path, pf_records, capsys):
    write_records(tmp_path / "records.csv", pf_records)
    assert main(["explain", str(tmp_path), "--agents", "pf", "--max-per-agent", "1"]) == 0
    out = tmp_path / "explain"
    assert sorted(p.name for p in out.glob("*.png")) == [f"pf_Static300x150-v0_{SEED}.png"]
    assert "local minimum" in (out / "explain.md").read_text()
    assert "pf: 1 of 2 episodes explained: local_minimum 1" in capsys.readouterr().out


def test_command_running_episodes(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["explain", "--env", "Static300x150-v0", "--agents", "pf", "--episodes", "1"]
    assert main(argv + ["--out", str(out)]) == 0
    assert [p.name for p in out.glob("*.png")] == [f"pf_Static300x150-v0_{SEED}.png"]
    assert [r.outcome for r in read_records(out / "records.csv")] == ["stuck"]
    assert f"| pf | {STATIC} | {SEED} | stuck |" in (out / "explain.md").read_text()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["explain"], "give RESULTS"),
        (["explain", "/nonexistent/folder"], "no records.csv there"),
        (["explain", "--env", "Nowhere-v0"], "unknown env id 'Nowhere-v0'"),
        (["explain", "--env", "Static300x150-v0", "--agents", "nobody"], "unknown agent"),
    ],
)
def test_user_errors_are_one_line(argv, message, capsys):
    assert main(argv) == 2
    error = capsys.readouterr().err
    assert message in error and error.count("\n") == 1, error


def test_run_options_are_refused_with_a_results_folder(tmp_path, pf_records, capsys):
    write_records(tmp_path / "records.csv", pf_records)
    assert main(["explain", str(tmp_path), "--episodes", "3"]) == 2
    assert "--episodes choose episodes to run" in capsys.readouterr().err
    assert main(["explain", str(tmp_path), "--agents", "dpf"]) == 2
    assert "no episodes of dpf" in capsys.readouterr().err


def test_heading_uses_the_steps_before_the_impact():
    # a robot that drove east, then was knocked north in its last step
    positions = _east() + [(100.0, 85.0)]
    state = _state(positions, bodies=[(120.0, 85.0)], velocities=[(-5.0, 0.0)], touching_bodies=[0])
    assert diagnose(state).code == "head_on"
    assert math.isclose(float(np.hypot(*np.diff(state.positions_cm[-7:-1], axis=0)[0])), 0.8)


def test_compare_explain_flag(tmp_path, capsys):
    out = tmp_path / "cmp"
    argv = ["compare", "--env", "Static300x150-v0", "--agents", "pf,astar", "--episodes", "1"]
    argv += ["--workers", "1", "--no-figures", "--quiet", "--explain", "--out", str(out)]
    assert main(argv) == 0
    assert [p.name for p in (out / "explain").glob("*.png")] == [f"pf_Static300x150-v0_{SEED}.png"]
    data = json.loads((out / "explain" / "explain.json").read_text())
    assert data["counts"] == {"pf": {"local_minimum": 1}}
    # the causes per agent join report.md, with a link to the pictures
    report = (out / "report.md").read_text()
    assert "## Failures explained" in report
    assert "](explain/explain.md)" in report
    section = report.split("## Failures explained", 1)[1]
    assert "| pf | 1 |" in section and "astar" not in section.split("Every failure")[0]
