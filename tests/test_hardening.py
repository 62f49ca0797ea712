"""Issue 15 (hardening): nothing accepted that breaks the physics, no run overwritten, one
clear line for every bad input. One test per behaviour a user relies on."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from processes import alive, children, wait_for_episodes

import dpf_gym.rl  # noqa: F401 - registers the "rl" agent (and the env ids)
from dpf_gym.cli import main

ZERO = np.zeros(2, dtype=np.float32)


# -- 11. Gymnasium conventions ---------------------------------------------------------------
def test_step_after_termination_raises_until_reset() -> None:
    # start 5.5 cm from the goal: one full-speed step towards it (0.8 cm) ends the episode
    env = gym.make("dpf_gym/Static300x150-v0", start_cm=(274.5, 130.0), start_goal_jitter_cm=0.0)
    env.reset(seed=0)
    *_, terminated, truncated, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
    assert terminated and info["metrics"]["outcome"] == "success"
    for stepper in (env, env.unwrapped):  # through the registered wrappers and without them
        with pytest.raises(RuntimeError, match="reset"):
            stepper.step(ZERO)
    env.reset(seed=1)
    env.step(ZERO)  # a new episode steps again


def test_step_after_collision_termination_raises() -> None:
    env = gym.make("dpf_gym/Static300x150-v0").unwrapped
    env.reset(seed=0)
    terminated = False
    for _ in range(400):
        *_, terminated, _, info = env.step(np.array([0.0, -1.0], dtype=np.float32))
        if terminated:
            break
    assert terminated and info["metrics"]["outcome"] == "collision"
    with pytest.raises(RuntimeError, match="reset"):
        env.step(ZERO)


def test_step_after_truncation_raises_until_reset() -> None:
    env = gym.make("dpf_gym/Static300x150-v0", max_episode_steps=3)
    env.reset(seed=0)
    truncated = [env.step(ZERO)[3] for _ in range(3)]
    assert truncated == [False, False, True]
    with pytest.raises(RuntimeError, match="truncated.*reset"):
        env.step(ZERO)
    env.reset(seed=0)
    env.step(ZERO)


def test_human_render_without_display_warns_once_naming_rgb_array(monkeypatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setenv("MPLBACKEND", "agg")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gym.make("dpf_gym/Static300x150-v0", render_mode="human")
        env.reset(seed=0)
        for _ in range(3):
            env.step(ZERO)
        assert env.render() is None
    messages = [str(w.message) for w in caught if "display" in str(w.message)]
    assert len(messages) == 1 and "rgb_array" in messages[0]
    assert env.unwrapped._renderer is None  # no figure drawn for nobody


# -- 9. one line, no traceback -----------------------------------------------------------------
def _cli(argv: list[str], capsys) -> tuple[int, str, str]:
    """Run ``dpf-gym ARGV`` in-process: (exit status, stdout, stderr)."""
    from dpf_gym.cli import main

    try:
        code = main(argv)
    except SystemExit as stop:  # argparse exits by itself
        code = stop.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


TINY_MAP = "type octile\nheight 1\nwidth 3\nmap\n.@.\n"
TINY_SCEN = "version 1\n0\ttiny.map\t3\t1\t0\t0\t2\t0\t2.00000000\n"


@pytest.fixture
def bad_inputs(tmp_path) -> list[tuple[list[str], str]]:
    """Each subcommand with each kind of bad input it can get, and a word the message has."""
    from dpf_gym.evaluation.compare import make_plan, prepare_out_dir

    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder")
    earlier_run = tmp_path / "earlier_run"
    earlier_run.mkdir()
    (earlier_run / "config.json").write_text("{}")
    (tmp_path / "tiny.map").write_text(TINY_MAP)
    (tmp_path / "tiny.scen").write_text(TINY_SCEN)
    (tmp_path / "other.scen").write_text(TINY_SCEN.replace("tiny.map", "other.map"))
    (tmp_path / "empty.scen").write_text("version 1\n")
    bad_records = {}
    for name, body in (("utf8", b"\xff\xfe\x00garbage\n"), ("outcome", None)):
        out = tmp_path / f"records_{name}"
        plan = make_plan(["Static300x150-v0"], ["astar"], 1, 0)
        prepare_out_dir(out, plan)
        if body is None:
            from dpf_gym.evaluation.records import RECORD_FIELDS

            row = ["astar", "dpf_gym/Static300x150-v0", "0", "exploded"] + ["0"] * (
                len(RECORD_FIELDS) - 4
            )
            body = (",".join(RECORD_FIELDS) + "\n" + ",".join(row) + "\n").encode()
        (out / "records.csv").write_bytes(body)
        bad_records[name] = out
    compare = ["compare", "--env", "Static300x150-v0", "--agents", "astar", "--episodes", "1"]
    compare += ["--quiet", "--no-figures", "--workers", "1"]
    train = ["train", "--env", "dpf_gym/Static300x150-v0", "--timesteps", "64"]
    gif = str(tmp_path / "x.gif")
    return [
        (["nope"], "invalid choice"),
        (["envs", "--what"], "unrecognized"),
        (["render", "--out", gif, "--fps", "0"], "--fps"),
        (["render", "--out", gif, "--every", "-1"], "--every"),
        (["render", "--out", gif, "--seed", "-3"], "--seed"),
        (["render", "--out", str(tmp_path / "x.txt")], ".gif or .png"),
        (["render", "--out", str(a_file / "x.gif")], "not a folder"),
        (["render", "--out", gif, "--env", "Nope-v0"], "unknown env id"),
        ([*compare, "--out", str(a_file / "sub")], "not a folder"),
        ([*compare, "--out", "/proc/no_such_place/out"], "cannot be created"),
        ([*compare, "--out", str(tmp_path / "c"), "--env", "Nope-v0"], "unknown env id"),
        ([*compare, "--out", str(tmp_path / "c"), "--agents", "nope"], "nope"),
        ([*compare, "--out", str(tmp_path / "c"), "--workers", "0"], "--workers"),
        ([*compare, "--out", str(bad_records["utf8"])], "UTF-8"),
        ([*compare, "--out", str(bad_records["outcome"])], "exploded"),
        # --env is repeatable (several ids train one general policy): these give one id only
        (
            ["train", "--timesteps", "64", "--out", str(tmp_path / "t"), "--env", "CartPole-v1"],
            "not a dpf_gym env",
        ),
        (
            [
                "train",
                "--timesteps",
                "64",
                "--out",
                str(tmp_path / "t"),
                "--env",
                "dpf_gym/Nope-v0",
            ],
            "unknown env id",
        ),
        ([*train, "--out", str(tmp_path / "t"), "--timesteps", "0"], "timesteps"),
        ([*train, "--out", str(tmp_path / "t"), "--algo", "dqn"], "dqn"),
        ([*train, "--out", str(tmp_path / "t"), "--env-kwargs", "{bad"], "JSON"),
        ([*train, "--out", str(tmp_path / "t"), "--env-kwargs", '{"max_speed_cm_s": -1}'], "max"),
        ([*train, "--out", str(a_file / "t")], "not a folder"),
        ([*train, "--out", str(earlier_run)], "--resume"),
        ([*train, "--out", str(earlier_run), "--resume"], "model.zip"),
        (["movingai", str(tmp_path / "missing.map"), str(tmp_path / "tiny.scen")], "missing.map"),
        (["movingai", str(tmp_path / "tiny.map"), str(tmp_path / "empty.scen")], "no scenarios"),
        (["movingai", str(tmp_path / "tiny.map"), str(tmp_path / "other.scen")], "other.map"),
        (
            ["movingai", str(tmp_path / "tiny.map"), str(tmp_path / "tiny.scen"), "--limit", "0"],
            "--limit",
        ),  # noqa: E501
        (["movingai", str(tmp_path / "tiny.map"), str(a_file)], "version 1"),
        (["bench", "nope"], "invalid choice"),
    ]


def test_every_subcommand_reports_bad_input_in_one_line_with_exit_2(bad_inputs, capsys) -> None:
    pytest.importorskip("stable_baselines3")  # train validates its options with SB3
    failures = []
    for argv, word in bad_inputs:
        code, _, err = _cli(argv, capsys)
        lines = err.strip().splitlines()
        if code != 2 or len(lines) != 1 or word not in lines[0] or "Traceback" in err:
            failures.append(f"dpf-gym {' '.join(argv)} -> exit {code}, stderr {err!r}")
    assert not failures, "\n".join(failures)


# -- 7. MovingAI tool ----------------------------------------------------------------------------
def test_movingai_json_is_strict_with_null_for_unreachable(tmp_path, capsys) -> None:
    (tmp_path / "tiny.map").write_text(TINY_MAP)  # the goal is walled off
    (tmp_path / "tiny.scen").write_text(TINY_SCEN)
    code, out, _ = _cli(
        ["movingai", str(tmp_path / "tiny.map"), str(tmp_path / "tiny.scen"), "--json"], capsys
    )
    assert code == 1

    def refuse(constant: str):
        raise AssertionError(f"{constant} is not JSON")

    summary = json.loads(out, parse_constant=refuse)
    assert summary["mismatch_list"][0]["computed"] is None
    assert summary["mismatch_list"][0]["expected"] == 2.0


def test_movingai_refuses_a_scen_of_another_map_naming_both(tmp_path, capsys) -> None:
    (tmp_path / "tiny.map").write_text(TINY_MAP)
    (tmp_path / "other.scen").write_text(TINY_SCEN.replace("tiny.map", "maps/other.map"))
    code, _, err = _cli(
        ["movingai", str(tmp_path / "tiny.map"), str(tmp_path / "other.scen")], capsys
    )
    assert code == 2 and "'other.map'" in err and "'tiny.map'" in err
    code, _, _ = _cli(
        ["movingai", str(tmp_path / "tiny.map"), str(tmp_path / "other.scen"), "--ignore-map-name"],
        capsys,
    )
    assert code == 1  # checked, and the unreachable goal is a mismatch


def test_movingai_empty_scen_is_an_error(tmp_path, capsys) -> None:
    (tmp_path / "tiny.map").write_text(TINY_MAP)
    (tmp_path / "empty.scen").write_text("version 1\n")
    code, out, err = _cli(
        ["movingai", str(tmp_path / "tiny.map"), str(tmp_path / "empty.scen")], capsys
    )
    assert code == 2 and "no scenarios" in err and out == ""


# -- 5. no run overwritten -----------------------------------------------------------------------
def _tiny_train_argv(out) -> list[str]:
    argv = ["train", "--env", "dpf_gym/Static300x150-v0", "--n-envs", "1", "--out", str(out)]
    argv += ["--algo-kwargs", json.dumps({"n_steps": 64, "batch_size": 64, "n_epochs": 1})]
    argv += ["--timesteps", "64", "--eval-episodes", "1", "--final-eval-episodes", "1"]
    argv += ["--env-kwargs", json.dumps({"max_episode_steps": 50}), "--no-progress-bar", "--quiet"]
    return argv


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A 64-step PPO run on Static300x150-v0 (read only: copy it to change it)."""
    pytest.importorskip("stable_baselines3")
    from dpf_gym.cli import main

    out = tmp_path_factory.mktemp("tiny") / "run"
    assert main(_tiny_train_argv(out)) == 0
    return out


def test_train_refuses_an_out_holding_a_run_unless_resume_or_overwrite(
    tiny_run, tmp_path, capsys
) -> None:
    out = tmp_path / "run"
    shutil.copytree(tiny_run, out)
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}

    code, _, err = _cli(_tiny_train_argv(out), capsys)
    assert code == 2 and "--resume" in err and "--overwrite" in err
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before

    assert _cli([*_tiny_train_argv(out), "--resume"], capsys)[0] == 0
    record = json.loads((out / "config.json").read_text())
    trained_before = json.loads(before["config.json"])["results"]["timesteps_trained"]
    assert record["init_from"]["timesteps"] == trained_before
    assert record["results"]["timesteps_trained"] >= trained_before + 64


# -- 6. a policy knows its env -------------------------------------------------------------------
def test_policy_refuses_another_env_id_naming_both_unless_allowed(tiny_run) -> None:
    from dpf_gym.agents import make_agent
    from dpf_gym.rl.policy import PolicyEnvMismatchError

    env = gym.make("dpf_gym/Dynamic300x150-v0")  # the same observation shapes
    model = str(tiny_run / "model.zip")
    spaces_ = (env.observation_space, env.action_space)
    with pytest.raises(PolicyEnvMismatchError) as caught:
        make_agent("rl", *spaces_, model_path=model, env_id="dpf_gym/Dynamic300x150-v0")
    message = str(caught.value)
    assert "dpf_gym/Static300x150-v0" in message and "dpf_gym/Dynamic300x150-v0" in message
    assert "allow_other_env" in message
    agent = make_agent(
        "rl", *spaces_, model_path=model, env_id="dpf_gym/Dynamic300x150-v0", allow_other_env=True
    )
    observation, info = env.reset(seed=0)
    agent.reset(observation, info)
    assert env.action_space.contains(agent.predict(observation)[0])


def test_policy_refuses_another_world_at_reset(tiny_run) -> None:
    from dpf_gym.agents import make_agent
    from dpf_gym.rl.policy import PolicyEnvMismatchError

    record = json.loads((tiny_run / "config.json").read_text())
    assert record["world"]["width_cm"] == 300.0 and record["world"]["static_layout_sha256"]
    model = str(tiny_run / "model.zip")
    # same shapes, same size, one block moved: the layout the policy learned is gone
    from dpf_gym.config import StaticBlock

    block = StaticBlock(((100.0, 0.0, 120.0, 60.0),))
    env = gym.make("dpf_gym/Static300x150-v0", blocks=(block,))
    agent = make_agent("rl", env.observation_space, env.action_space, model_path=model)
    observation, info = env.reset(seed=0)
    with pytest.raises(PolicyEnvMismatchError, match="Static300x150-v0.*static layout"):
        agent.reset(observation, info)
    same = gym.make("dpf_gym/Static300x150-v0")
    observation, info = same.reset(seed=5)
    agent.reset(observation, info)  # the world it was trained in


# -- 10. numbers ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "overrides",
    [
        {"max_speed_cm_s": np.float32(10)},
        {"max_speed_cm_s": np.int64(10)},
        {"n_beams": np.int64(16), "max_tracked": np.int32(4)},
        {"goal_cm": (np.float64(270.0), np.float32(120.0))},
        {"control_dt_s": np.float64(0.1)},
    ],
)
def test_numpy_scalars_are_accepted_as_plain_numbers(overrides) -> None:
    env = gym.make("dpf_gym/Static300x150-v0", **overrides)
    config = env.unwrapped.config
    for key, value in overrides.items():
        section = config.override_names()[key]
        stored = getattr(getattr(config, section), key)
        assert stored == (tuple(v.item() for v in value) if isinstance(value, tuple) else value)
        assert not isinstance(stored, np.generic)  # JSON-able, same arithmetic as Python's
    env.reset(seed=0)
    env.step(ZERO)


@pytest.mark.parametrize(
    "overrides",
    [
        {"max_speed_cm_s": True},
        {"robot_radius_cm": np.True_},
        {"n_beams": True},
        {"physics_substeps": False},
        {"goal_cm": (True, 120.0)},
    ],
)
def test_booleans_are_refused_where_a_number_is_expected(overrides) -> None:
    (name,) = overrides
    with pytest.raises(ValueError, match=name):
        gym.make("dpf_gym/Static300x150-v0", **overrides)


# -- 2. every reset is a valid start ---------------------------------------------------------------
@pytest.mark.parametrize("size_cm", [(100.0, 100.0), (80.0, 80.0), (120.0, 60.0)])
def test_no_moving_body_starts_on_the_robot_or_the_goal_in_small_random_worlds(size_cm) -> None:
    width, height = size_cm
    with warnings.catch_warnings():  # the default start-goal distance exceeds the diagonal
        warnings.simplefilter("ignore", UserWarning)
        env = gym.make("dpf_gym/Random-v0", width_cm=width, height_cm=height).unwrapped
    radius = env.config.robot.robot_radius_cm
    valid = 0
    for seed in range(20):
        try:
            env.reset(seed=seed)
        except ValueError as error:  # impossible here: said clearly, with the option to change
            assert "n_moving" in str(error) and "width_cm" in str(error)
            continue
        valid += 1
        bodies = env._world.bodies
        for point in (env._start, env._goal):
            gap = np.hypot(*(bodies.position_cm - point).T) - bodies.bounding_radius_cm - radius
            assert (gap > 0).all(), f"seed {seed}: a body starts on {point}"
    assert valid >= 10  # most resets still give a world


def test_a_world_too_small_for_the_robot_names_the_size_not_static_density() -> None:
    with pytest.raises(ValueError, match=r"set by width_cm/height_cm\), too small for the robot"):
        gym.make("dpf_gym/Random-v0", width_cm=20.0, height_cm=20.0)


# -- 3. resources checked before they are spent -----------------------------------------------------
def test_a_grid_over_the_limit_is_refused_before_allocation_naming_the_option() -> None:
    from dpf_gym.grid import MAX_GRID_CELLS

    with pytest.raises(ValueError, match=r"400,000,000 grid cells.*resolution_cm") as caught:
        gym.make("dpf_gym/Random-v0", width_cm=20000.0, height_cm=20000.0, resolution_cm=1.0)
    assert f"{MAX_GRID_CELLS:,}" in str(caught.value)


def test_the_grid_limit_applies_to_movingai_maps(tmp_path) -> None:
    path = tmp_path / "big.map"
    path.write_text("type octile\nheight 1000\nwidth 1000\nmap\n" + ("." * 1000 + "\n") * 1000)
    with pytest.raises(ValueError, match=r"25,000,000 grid cells.*big\.map.*cell_cm=5"):
        gym.make("dpf_gym/Random-v0", movingai_map=str(path), cell_cm=5.0, resolution_cm=1.0)


# -- 4. caches never serve stale data -----------------------------------------------------------------
def test_an_edited_movingai_map_is_read_again(tmp_path) -> None:
    import os

    path = tmp_path / "room.map"
    open_room = "type octile\nheight 8\nwidth 8\nmap\n" + "........\n" * 8
    path.write_text(open_room)
    first = gym.make("dpf_gym/Random-v0", movingai_map=str(path), cell_cm=20.0, n_moving=0)
    _, info = first.reset(seed=0)
    assert not info["map_prior"]["occupancy"].any()
    walled = open_room.replace("........\n", "...@@...\n", 1)  # same size, new blocks
    path.write_text(walled)
    stat = os.stat(path)
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000_000))  # a later edit
    second = gym.make("dpf_gym/Random-v0", movingai_map=str(path), cell_cm=20.0, n_moving=0)
    _, info = second.reset(seed=0)
    assert info["map_prior"]["occupancy"].any()


# -- item 8: processes and workers ------------------------------------------------------------


def test_sigterm_ends_every_worker_and_the_run_resumes(tmp_path):
    import signal
    import time

    out = tmp_path / "results"
    args = [sys.executable, "-m", "dpf_gym.cli", "compare", "--env", "Dynamic600x600-v0"]
    args += ["--agents", "astar", "--episodes", "30", "--workers", "2", "--out", str(out)]
    args += ["--quiet", "--no-figures"]
    process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    records = out / "records.csv"
    wait_for_episodes(records, 2)
    workers = [c for c in children(process.pid) if alive(c)]
    assert workers, "the compare never started its workers"
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 143, err
    assert "run the same command again to resume" in err
    time.sleep(1.0)
    assert not [w for w in workers if alive(w)], "worker processes outlived the run"
    kept = len(records.read_text().splitlines()) - 1
    assert 2 <= kept < 30
    finished = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert finished.returncode == 0, finished.stderr
    assert len(records.read_text().splitlines()) - 1 == 30


def test_workers_above_the_cpu_count_are_capped_with_a_warning(capsys):
    import os

    from dpf_gym.evaluation.backends import make_backend

    cpus = os.cpu_count() or 1
    backend = make_backend("local", cpus + 6)
    assert backend.workers == cpus
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"--workers {cpus + 6}" in err


def test_resume_does_not_care_about_the_order_of_agents(tmp_path, capsys):
    out = tmp_path / "results"
    base = ["compare", "--env", "Static300x150-v0", "--episodes", "2", "--out", str(out)]
    base += ["--quiet", "--no-figures"]
    assert main([*base, "--agents", "astar,dijkstra"]) == 0
    capsys.readouterr()
    assert main([*base, "--agents", "dijkstra,astar"]) == 0
    assert "4 of 4 episodes already done" in capsys.readouterr().out


def test_a_results_folder_without_episodes_can_be_reused_with_other_arguments(tmp_path):
    import json

    from dpf_gym.evaluation.compare import make_plan, prepare_out_dir

    out = tmp_path / "results"
    first = make_plan(["Static300x150-v0"], ["astar"], 3, note=lambda line: None)
    assert prepare_out_dir(out, first) == 0  # config.json written, no episode run
    second = make_plan(["Static300x150-v0"], ["dijkstra"], 5, note=lambda line: None)
    assert prepare_out_dir(out, second) == 0
    assert json.loads((out / "config.json").read_text())["agents"] == ["dijkstra"]
