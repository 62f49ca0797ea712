"""``dpf-gym compare`` and the sweep behind it (:mod:`dpf_gym.evaluation.compare`).

What a user relies on: one run writes every result file; the records do not depend on
``--workers``; a killed run resumes without losing or duplicating an episode; a results
folder of another configuration is refused; bad names are refused before any work.
"""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from dpf_gym.agents import AGENTS
from dpf_gym.cli import main
from dpf_gym.evaluation import compare
from dpf_gym.evaluation.compare import CompareError, Job, make_plan, sweep
from dpf_gym.evaluation.records import (
    RECORD_FIELDS,
    TIMING_FIELDS,
    RecordsFileError,
    read_records,
    write_records,
)

STATIC = "dpf_gym/Static300x150-v0"
DYNAMIC = "dpf_gym/Dynamic600x600-v0"

# the fast planners; D-PF joins the end-to-end run when it is registered, so Table II shows
FAST_AGENTS = [name for name in ("astar", "dijkstra") if name in AGENTS]
pytestmark = pytest.mark.skipif(not FAST_AGENTS, reason="no A*/Dijkstra agent registered")


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def _jobs(env_id: str, agents: list[str], seeds: range) -> list[Job]:
    return [Job(env_id, agent, seed) for agent in agents for seed in seeds]


# -- end to end -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def compare_run(tmp_path_factory) -> tuple[Path, list[str], int]:
    out = tmp_path_factory.mktemp("compare") / "results"
    agents = FAST_AGENTS[:1] + (["dpf"] if "dpf" in AGENTS else FAST_AGENTS[1:2])
    status = main(
        ["compare", "--env", STATIC, "--env", DYNAMIC, "--agents", ",".join(agents)]
        + ["--episodes", "2", "--out", str(out), "--quiet"]
    )
    return out, agents, status


def test_compare_writes_records_with_one_row_per_episode(compare_run):
    out, agents, status = compare_run
    assert status == 0
    rows = _rows(out / "records.csv")
    assert list(rows[0]) == list(RECORD_FIELDS)
    keys = [(r["env_id"], r["agent"], int(r["seed"])) for r in rows]
    expected = [
        (env, agent, seed)
        for env in (STATIC, DYNAMIC)
        for agent in agents
        for seed in (1_500_000, 1_500_001)  # the first seeds of the test split
    ]
    assert keys == expected  # every agent meets the same seeds, in a fixed order
    assert {r["outcome"] for r in rows} <= {"success", "collision", "timeout", "stuck"}
    # the file reads back as records equal to the summary's source
    assert len(read_records(out / "records.csv")) == len(expected)


def test_compare_writes_summary_report_and_every_figure(compare_run):
    from PIL import Image

    out, agents, _ = compare_run
    summary = json.loads((out / "summary.json").read_text())
    assert summary["config"] == json.loads((out / "config.json").read_text())
    for env_id in (STATIC, DYNAMIC):
        for agent in agents:
            entry = summary["stats"][env_id][agent]
            assert entry["episodes"] == 2
            assert sum(entry["counts"].values()) == 2
            assert set(entry["metrics"]["path_length_cm"]["all"]) >= {
                "mean",
                "std",
                "median",
                "min",
                "ci_low",
                "ci_high",
            }
    report = (out / "report.md").read_text()
    assert "Table I" in report and "A* (astar)" in report and "3.40" in report
    if "dpf" in agents:
        assert "Table II" in report and "114.5" in report
    figures = summary["figures"]
    prefixes = ("fig4_", "fig5_", "fig7_", "fig8_", "metrics_", "episode_")
    for prefix in prefixes:
        assert any(name.startswith(prefix) for name in figures), f"no {prefix}* figure"
    for name in figures:
        assert f"]({name})" in report  # embedded in the report
        with Image.open(out / name) as image:
            assert image.width > 100 and image.height > 100
            if name.endswith(".gif"):
                assert image.n_frames > 5
    gif = next(out / name for name in figures if name.endswith(".gif"))
    assert gif.stat().st_size < 8_000_000


# -- workers ---------------------------------------------------------------------------------
def test_workers_2_gives_the_records_of_workers_1(tmp_path):
    jobs = _jobs(STATIC, FAST_AGENTS, range(3)) + _jobs(DYNAMIC, FAST_AGENTS[:1], range(2))
    serial = sweep(jobs, tmp_path / "serial.csv", workers=1, progress=False)
    parallel = sweep(jobs, tmp_path / "parallel.csv", workers=2, progress=False)
    assert [r.without_timing() for r in parallel] == [r.without_timing() for r in serial]
    # the files too, row by row, timing columns aside
    untimed = [name for name in RECORD_FIELDS if name not in TIMING_FIELDS]
    serial_rows = [[r[k] for k in untimed] for r in _rows(tmp_path / "serial.csv")]
    parallel_rows = [[r[k] for k in untimed] for r in _rows(tmp_path / "parallel.csv")]
    assert parallel_rows == serial_rows


# -- resume ----------------------------------------------------------------------------------
def test_resume_after_a_kill_keeps_finished_episodes_and_runs_only_the_rest(tmp_path, monkeypatch):
    jobs = _jobs(STATIC, FAST_AGENTS, range(3))
    path = tmp_path / "records.csv"
    first = sweep(jobs, path, workers=1, progress=False)
    # a run killed after 2 episodes, in the middle of writing the third line
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:3]) + lines[3][: len(lines[3]) // 2])
    ran: list[Job] = []
    real_run_job = compare.run_job

    def counting_run_job(job: Job):
        ran.append(job)
        return real_run_job(job)

    monkeypatch.setattr(compare, "run_job", counting_run_job)
    resumed = sweep(jobs, path, workers=1, progress=False)
    assert ran == jobs[2:]  # the torn episode and the rest, nothing twice
    rows = _rows(path)
    assert [(r["agent"], int(r["seed"])) for r in rows] == [(j.agent, j.seed) for j in jobs]
    # the two finished episodes were kept as written, timings included
    assert resumed[:2] == first[:2]
    assert [r.without_timing() for r in resumed] == [r.without_timing() for r in first]


def test_resume_through_the_cli_finishes_the_run(tmp_path):
    out = tmp_path / "results"
    args = ["compare", "--env", STATIC, "--agents", FAST_AGENTS[0], "--episodes", "3"]
    args += ["--out", str(out), "--quiet", "--no-figures"]
    assert main(args) == 0
    full = (out / "records.csv").read_text()
    lines = full.splitlines(keepends=True)
    (out / "records.csv").write_text("".join(lines[:2]) + lines[2][:10])  # header, 1 row, torn
    assert main(args) == 0
    rows = _rows(out / "records.csv")
    assert [int(r["seed"]) for r in rows] == [1_500_000, 1_500_001, 1_500_002]
    assert rows[0] == _rows_from_text(full)[0]  # the kept row was not rerun


def _rows_from_text(text: str) -> list[dict[str, str]]:
    return list(csv.DictReader(text.splitlines()))


def test_a_records_file_of_another_configuration_is_refused(tmp_path, capsys):
    out = tmp_path / "results"
    base = ["compare", "--env", STATIC, "--agents", FAST_AGENTS[0], "--out", str(out)]
    assert main(base + ["--episodes", "1", "--quiet", "--no-figures"]) == 0
    before = (out / "records.csv").read_bytes()
    capsys.readouterr()
    assert main(base + ["--episodes", "2", "--quiet", "--no-figures"]) == 2
    error = capsys.readouterr().err
    assert "another configuration" in error and "episodes" in error
    assert (out / "records.csv").read_bytes() == before  # nothing run, nothing written
    # a records file without the configuration it came from is refused too
    (out / "config.json").unlink()
    assert main(base + ["--episodes", "1", "--quiet", "--no-figures"]) == 2
    assert "configuration is unknown" in capsys.readouterr().err


def test_sweep_refuses_a_records_file_with_foreign_episodes(tmp_path):
    path = tmp_path / "records.csv"
    records = sweep(_jobs(STATIC, FAST_AGENTS[:1], range(2)), path, progress=False)
    write_records(path, records)
    with pytest.raises(CompareError, match="not part of this comparison"):
        sweep(_jobs(STATIC, FAST_AGENTS[:1], range(1)), path, progress=False)


def test_records_round_trip_and_a_foreign_csv_is_rejected(tmp_path):
    path = tmp_path / "records.csv"
    records = sweep(_jobs(STATIC, FAST_AGENTS[:1], range(2)), path, progress=False)
    assert read_records(path) == records  # floats written with full precision
    other = tmp_path / "other.csv"
    other.write_text("a,b,c\n1,2,3\n")
    with pytest.raises(RecordsFileError, match="header"):
        read_records(other)


# -- refusals before any work ------------------------------------------------------------------
@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--agents", "astar,nosuch", "unknown agent 'nosuch'"),
        ("--env", "dpf_gym/Nowhere-v0", "unknown env id 'dpf_gym/Nowhere-v0'"),
    ],
)
def test_bad_names_are_refused_before_any_work(tmp_path, capsys, option, value, message):
    out = tmp_path / "results"
    assert main(["compare", option, value, "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert message in error
    valid = list(AGENTS) if option == "--agents" else [STATIC, DYNAMIC]
    assert all(name in error for name in valid)  # the message lists the valid names
    assert not out.exists()  # refused before the results folder was even made


@pytest.mark.parametrize("episodes", ["0", "-3", "two"])
def test_bad_episode_counts_are_refused_before_any_work(tmp_path, capsys, episodes):
    out = tmp_path / "results"
    with pytest.raises(SystemExit) as stop:
        main(["compare", "--episodes", episodes, "--out", str(out)])
    assert stop.value.code == 2
    assert "--episodes" in capsys.readouterr().err
    assert not out.exists()


def test_make_plan_checks_numbers_and_skips_agents_without_a_policy():
    with pytest.raises(CompareError, match="episodes"):
        make_plan([STATIC], FAST_AGENTS, episodes=0)
    notes: list[str] = []
    agents = FAST_AGENTS + (["rl"] if "rl" in AGENTS else [])
    plan = make_plan([STATIC], agents, episodes=2, note=notes.append)
    assert plan.seeds(STATIC) == [1_500_000, 1_500_001]
    assert set(FAST_AGENTS) <= set(plan.agents_by_env[STATIC])
    if "rl" in AGENTS and "rl" not in plan.agents_by_env[STATIC]:
        assert any("'rl'" in note for note in notes)  # skipped with a printed note


def test_default_plan_is_the_papers_two_experiments():
    plan = make_plan(note=lambda line: None)
    assert plan.env_ids == (STATIC, DYNAMIC)
    assert plan.episodes == {STATIC: 100, DYNAMIC: 50}
    registered = [a for a in compare.AGENT_ORDER if a in AGENTS]
    assert list(plan.agents)[: len(registered)] == registered


def test_module_and_console_script_are_the_same_command(tmp_path):
    console_script = shutil.which("dpf-gym")
    if console_script is None:
        pytest.skip("the dpf-gym console script is not installed")
    args = ["compare", "--agents", "nosuch", "--out", str(tmp_path / "x")]
    by_module = subprocess.run(
        [sys.executable, "-m", "dpf_gym.cli", *args], capture_output=True, text=True
    )
    by_script = subprocess.run([console_script, *args], capture_output=True, text=True)
    assert by_module.returncode == by_script.returncode == 2
    assert by_module.stderr == by_script.stderr
    assert "unknown agent 'nosuch'" in by_module.stderr


def test_an_agent_spec_holding_a_path_names_its_figures_in_the_results_folder(tmp_path):
    pytest.importorskip("stable_baselines3")
    from dpf_gym.rl.policy import shipped_general_policy

    spec = f"rl:model_path={shipped_general_policy()}"  # an absolute path: slashes, a colon
    out = tmp_path / "results"
    argv = ["compare", "--env", STATIC, "--agents", spec, "--episodes", "1"]
    assert main([*argv, "--out", str(out), "--workers", "1"]) == 0
    gifs = list(out.glob("episode_rl_model_path=*.gif"))
    snapshots = list(out.glob("fig8_snapshots_rl_model_path=*.png"))
    assert len(gifs) == 1 and len(snapshots) == 1, sorted(p.name for p in out.iterdir())
