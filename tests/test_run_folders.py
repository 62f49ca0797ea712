"""A results folder is never overwritten, shared or orphaned: what ``compare`` and ``sweep``
do with ``--out`` when it holds something else, or another run, or when they are killed."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from processes import alive, children, wait_for_episodes

from dpf_gym.cli import main
from dpf_gym.evaluation.errors import EvaluationError
from dpf_gym.evaluation.folder_lock import hold_folder, release_folder

DYNAMIC = "Dynamic600x600-v0"
QUICK = ["--agents", "astar", "--episodes", "1", "--quiet", "--no-figures"]


def test_a_foreign_config_json_is_kept_and_the_run_refused(tmp_path, capsys):
    out = tmp_path / "trained"
    out.mkdir()
    foreign = {"format": 1, "env_id": "dpf_gym/Static300x150-v0", "algo": "ppo"}
    (out / "config.json").write_text(json.dumps(foreign))
    for command in (["compare", "--env", DYNAMIC], ["sweep", "--env", DYNAMIC]):
        extra = ["--factor", "n_moving=1"] if command[0] == "sweep" else []
        assert main([*command, *QUICK, *extra, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert "another configuration" in err and "not a compare or sweep" in err
        assert json.loads((out / "config.json").read_text()) == foreign
        assert not (out / "records.csv").exists()


def test_an_empty_out_is_refused_before_anything_is_written(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for command in ("compare", "sweep", "explain"):
        with pytest.raises(SystemExit) as stop:
            main([command, "--out", " "])
        assert stop.value.code == 2
        assert "--out: is empty" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_folder_another_process_holds_is_refused_naming_its_pid(tmp_path, capsys):
    out = tmp_path / "busy"
    out.mkdir()
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from dpf_gym.evaluation.folder_lock import hold_folder; "
            f"hold_folder({str(out)!r}); print('held', flush=True); time.sleep(60)",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(EvaluationError, match=f"PID {holder.pid}"):
            hold_folder(out)
        assert main(["compare", "--env", DYNAMIC, *QUICK, "--out", str(out)]) == 2
        assert f"in use by another run (PID {holder.pid})" in capsys.readouterr().err
        assert not (out / "config.json").exists()
    finally:
        holder.kill()
        holder.wait()
    hold_folder(out)  # the kernel released the killed holder's lock
    release_folder(out)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc and pgrep")
def test_sigkill_of_compare_leaves_no_worker_behind(tmp_path):
    out = tmp_path / "results"
    args = [sys.executable, "-m", "dpf_gym.cli", "compare", "--env", DYNAMIC, "--agents"]
    args += ["astar", "--episodes", "30", "--workers", "2", "--out", str(out), "--quiet"]
    args += ["--no-figures"]
    process = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    records = out / "records.csv"
    wait_for_episodes(records, 2)
    spawned = [c for c in children(process.pid) if alive(c)]
    assert spawned, "the compare never started its workers"
    os.kill(process.pid, signal.SIGKILL)
    process.wait(timeout=10)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and any(alive(pid) for pid in spawned):
        time.sleep(0.2)
    assert not [pid for pid in spawned if alive(pid)], "processes outlived a killed compare"


def test_a_scenario_file_edited_during_a_run_stops_it_and_nothing_mixes(tmp_path):
    import shutil

    from dpf_gym.evaluation.compare import make_plan, run_compare
    from dpf_gym.maps.bundled import scenario_path

    world = tmp_path / "world.yaml"
    shutil.copy(scenario_path("dynamic_300x150"), world)
    plan = make_plan([f"Scenario-v0:scenario={world}"], agents=["astar"], episodes=2)
    original = world.read_text()
    world.write_text(original.replace("max_episode_steps:", "max_episode_steps: 900 #", 1))
    out = tmp_path / "out"
    with pytest.raises(RuntimeError, match="changed since this run started"):
        run_compare(plan, out, workers=1, progress=False, figures=False)
    records = out / "records.csv"
    assert not records.exists() or len(records.read_text().splitlines()) <= 1
    world.write_text(original)  # restored: the same run finishes
    run_compare(plan, out, workers=1, progress=False, figures=False)
    assert len((out / "records.csv").read_text().splitlines()) == 3


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc and pgrep")
def test_sigterm_as_the_pool_starts_ends_the_run_in_one_line(tmp_path):
    # the moment the workers exist and episodes wait in the pool's queue: cancelling those
    # made the pool's manager thread print an InvalidStateError traceback
    for attempt in range(3):
        out = tmp_path / f"run{attempt}"
        args = [sys.executable, "-m", "dpf_gym.cli", "compare", "--env", DYNAMIC, "--agents"]
        args += ["astar", "--episodes", "20", "--workers", "2", "--out", str(out), "--quiet"]
        process = subprocess.Popen(
            [*args, "--no-figures"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
        )
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(children(process.pid)) < 2:
            time.sleep(0.01)
        time.sleep(0.05)
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=60)
        assert process.returncode == 143, err
        assert "Traceback" not in err and "InvalidStateError" not in err, err
        assert "run the same command again to resume" in err
