"""Env specs ``ID:KEY=VALUE...`` for ``dpf-gym compare`` (and where its env id flows): parsing
and typing, refusals naming the key, the canonical name in records, resume, the oracle join,
every backend making the env with the spec's options, and explain replaying a spec'd failure."""

from __future__ import annotations

import csv
import dataclasses
import json
import pickle
from pathlib import Path

import gymnasium as gym
import pytest

import dpf_gym  # noqa: F401 - registers the ids
from dpf_gym.cli import main
from dpf_gym.evaluation import backends, compare
from dpf_gym.evaluation.env_specs import (
    EnvSpecError,
    canonical_env_spec,
    env_kwargs,
    env_slug,
    parse_env_spec,
    split_env_spec,
)
from dpf_gym.evaluation.errors import CompareError, EvaluationError
from dpf_gym.evaluation.oracle_join import join_oracle
from dpf_gym.evaluation.plan import Job, make_plan, make_sweep_plan
from dpf_gym.evaluation.records import read_records
from dpf_gym.seeds import split_seeds

#: a tiny held-out world (a 32 x 32 MovingAI map at 10 cm a cell, one moving body), written in
#: a non-canonical order
GIVEN = "Random-v0:movingai_map=empty-32-32:cell_cm=10:n_moving=1"
CANONICAL = "dpf_gym/Random-v0:cell_cm=10:movingai_map=empty-32-32:n_moving=1"
#: the same id and map with two moving bodies: another env
OTHER = "dpf_gym/Random-v0:cell_cm=10:movingai_map=empty-32-32:n_moving=2"
AGENTS = "astar,oracle"


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


# -- parsing and typing ----------------------------------------------------------------------
def test_values_are_typed_and_the_canonical_name_sorts_the_keys():
    spec = split_env_spec(
        "Random-v0:static_density=0.2:n_moving=6:movingai_map=den312d:"
        "moving_speed_cm_s_range=[4,12]:skip_contact_free_physics=false:ros_map=none"
    )
    assert spec.env_id == "dpf_gym/Random-v0"
    assert spec.kwargs == {
        "movingai_map": "den312d",
        "moving_speed_cm_s_range": [4, 12],
        "n_moving": 6,
        "ros_map": None,
        "skip_contact_free_physics": False,
        "static_density": 0.2,
    }
    assert [type(v) for v in spec.kwargs.values()] == [list, str, int, type(None), bool, float]
    assert spec.name == (  # keys sorted as Python sorts strings ("_" before "a")
        "dpf_gym/Random-v0:moving_speed_cm_s_range=[4,12]:movingai_map=den312d:n_moving=6:"
        "ros_map=none:skip_contact_free_physics=false:static_density=0.2"
    )
    # the canonical name reads back as itself, with the same options
    assert split_env_spec(spec.name) == spec
    assert canonical_env_spec(GIVEN) == CANONICAL
    assert canonical_env_spec(f"dpf_gym/{GIVEN}") == CANONICAL
    spaced = " Random-v0 : n_moving = 1 : cell_cm=10:movingai_map=empty-32-32"
    assert canonical_env_spec(spaced) == CANONICAL
    # a plain id is its full id, as before
    assert canonical_env_spec("Dynamic300x150-v0") == "dpf_gym/Dynamic300x150-v0"
    assert env_kwargs("dpf_gym/Dynamic300x150-v0") == {}
    assert env_slug(CANONICAL) == "Random-v0_cell_cm=10_movingai_map=empty-32-32_n_moving=1"
    assert env_slug("dpf_gym/Static300x150-v0") == "Static300x150-v0"


# -- refusals, naming the key -------------------------------------------------------------------
def test_an_unknown_option_is_refused_naming_the_key_and_the_valid_ones():
    with pytest.raises(EnvSpecError) as caught:
        parse_env_spec("Random-v0:n_moving=2:bogus=3")
    message = str(caught.value)
    assert "'Random-v0:n_moving=2:bogus=3'" in message  # the spec
    assert "refuses option 'bogus'" in message  # the bad key, alone
    assert "static_density" in message  # the valid names
    assert isinstance(caught.value, CompareError)


@pytest.mark.parametrize(
    ("spec", "key", "why"),
    [
        ("Random-v0:cell_cm=10:n_moving=abc", "n_moving", "must be an int"),
        ("Random-v0:n_moving=40", "n_moving", "must be an int in [0, 32]"),
        ("Random-v0:n_moving=1:movingai_map=nowhere", "movingai_map", "bundled maps"),
        ("Random-v0:moving_speed_cm_s_range=[4,", "moving_speed_cm_s_range", "not valid JSON"),
        ("Random-v0:privileged_info=true", "privileged_info", "cannot be set in a spec"),
        ("Random-v0:n_moving", "n_moving", "is not KEY=VALUE"),
        ("Random-v0:n_moving=1:n_moving=2", "n_moving", "twice"),
    ],
)
def test_a_bad_value_is_refused_naming_the_key(spec, key, why):
    with pytest.raises(EnvSpecError) as caught:
        parse_env_spec(spec)
    message = str(caught.value)
    assert repr(spec) in message and repr(key) in message and why in message
    if "refuses" in message:
        assert f"refuses option {key!r}" in message  # not the good keys beside it


def test_the_cli_reports_a_bad_spec_and_exits_before_any_work(tmp_path, capsys):
    out = tmp_path / "results"
    status = main(["compare", "--env", "Random-v0:n_moving=1:bogus=3", "--agents", "astar",
                   "--out", str(out), "--workers", "1", "--quiet"])  # fmt: skip
    assert status == 2
    error = capsys.readouterr().err
    assert error.startswith("dpf-gym compare: error: env spec 'Random-v0:n_moving=1:bogus=3'")
    assert "'bogus'" in error
    assert not out.exists()  # refused before the results folder was made
    status = main(["compare", "--env", "Nowhere-v0:n_moving=1", "--out", str(out)])
    assert status == 2
    assert "unknown env id 'Nowhere-v0'" in capsys.readouterr().err


def test_sweep_refuses_a_spec_and_says_to_use_factors():
    with pytest.raises(EvaluationError, match="factor"):
        make_sweep_plan(GIVEN, {"n_moving": [1]}, ["astar"], episodes=1)


# -- plans and jobs --------------------------------------------------------------------------------
def test_a_plan_names_the_env_by_its_canonical_spec():
    plan = make_plan([GIVEN, CANONICAL, "Static300x150-v0"], ["astar"], note=lambda _: None)
    assert plan.env_ids == (CANONICAL, "dpf_gym/Static300x150-v0")  # one env, not two
    assert set(plan.episodes) == {CANONICAL, "dpf_gym/Static300x150-v0"}
    job = plan.jobs()[0]
    assert job.env_id == CANONICAL
    assert job.env_kwargs == {"cell_cm": 10, "movingai_map": "empty-32-32", "n_moving": 1}
    assert pickle.loads(pickle.dumps(job)) == job  # what a worker process or Ray task gets


def _shortest(spec_kwargs: dict, seed: int) -> float:
    env = gym.make("dpf_gym/Random-v0", **spec_kwargs)
    try:
        _, info = env.reset(seed=seed)
        return float(info["metrics"]["shortest_length_cm"])
    finally:
        env.close()


def test_every_backend_makes_the_env_with_the_specs_options():
    seeds = split_seeds("test", 2)
    jobs = [Job(CANONICAL, "astar", seed) for seed in seeds]
    wanted = [_shortest(env_kwargs(CANONICAL), seed) for seed in seeds]
    assert wanted != [_shortest({}, seed) for seed in seeds]  # the options change the episode
    in_process = [backends.run_job(job) for job in jobs]
    by_chunk = backends.run_chunk(jobs)  # what a Ray task runs
    pooled: list = []
    backends.LocalBackend(2).run(jobs, lambda job, record: pooled.append((job, record)))
    pooled = [record for job in jobs for j, record in pooled if j == job]
    for records in (in_process, by_chunk, pooled):
        assert [r.env_id for r in records] == [CANONICAL, CANONICAL]
        assert [r.shortest_length_cm for r in records] == pytest.approx(wanted)
        assert [r.without_timing() for r in records] == [r.without_timing() for r in in_process]


# -- compare end to end ------------------------------------------------------------------------------
def _compare_args(out: Path) -> list[str]:
    return ["compare", "--env", GIVEN, "--env", OTHER, "--agents", AGENTS, "--episodes", "2",
            "--out", str(out), "--workers", "1", "--quiet", "--no-figures"]  # fmt: skip


@pytest.fixture(scope="module")
def spec_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("env_specs") / "results"
    assert main(_compare_args(out)) == 0
    return out


def test_compare_names_the_env_by_its_canonical_spec_everywhere(spec_run):
    rows = _rows(spec_run / "records.csv")
    seeds = split_seeds("test", 2)
    assert [(r["env_id"], r["agent"], int(r["seed"])) for r in rows] == [
        (env, agent, seed) for env in (CANONICAL, OTHER) for agent in AGENTS.split(",")
        for seed in seeds
    ]  # fmt: skip
    config = json.loads((spec_run / "config.json").read_text())
    assert config["env_ids"] == [CANONICAL, OTHER]
    assert config["episodes"] == {CANONICAL: 2, OTHER: 2}
    summary = json.loads((spec_run / "summary.json").read_text())
    assert set(summary["stats"]) == {CANONICAL, OTHER}
    assert set(summary["oracle"]) == {CANONICAL, OTHER}
    report = (spec_run / "report.md").read_text()
    assert "All agents on Random-v0:cell_cm=10:movingai_map=empty-32-32:n_moving=1" in report


def test_the_episodes_really_used_the_options(spec_run):
    records = [r for r in read_records(spec_run / "records.csv") if r.env_id == CANONICAL]
    for record in records:
        assert record.shortest_length_cm == pytest.approx(
            _shortest(env_kwargs(CANONICAL), record.seed)
        )
    # and a replay with gym.make(id, **options) at the same seed gives the same record
    from dpf_gym.evaluation.runner import run_episode

    again = run_episode("dpf_gym/Random-v0", "astar", records[0].seed,
                        env_kwargs=env_kwargs(CANONICAL))  # fmt: skip
    assert dataclasses.replace(again, env_id=CANONICAL).without_timing() == (
        records[0].without_timing()
    )


def test_a_resume_of_the_same_folder_runs_nothing_new(spec_run, monkeypatch, capsys):
    before = _rows(spec_run / "records.csv")
    ran: list[Job] = []
    real_run_job = compare.run_job

    def counting_run_job(job: Job):
        ran.append(job)
        return real_run_job(job)

    monkeypatch.setattr(compare, "run_job", counting_run_job)
    # the options in another order name the same env: the same run
    args = _compare_args(spec_run)
    args[2] = "Random-v0:n_moving=1:cell_cm=10:movingai_map=empty-32-32"
    assert main(args) == 0
    assert ran == []
    assert "8 of 8 episodes already done" in " ".join(capsys.readouterr().out.split())
    assert _rows(spec_run / "records.csv") == before


def test_the_oracle_join_never_mixes_two_specs_of_one_id(spec_run):
    records = read_records(spec_run / "records.csv")
    oracle = {(r.env_id, r.seed): r for r in records if r.agent == "oracle"}
    for record in records:
        match = oracle[(record.env_id, record.seed)]
        assert record.oracle_solvable == match.oracle_solvable
        assert record.oracle_travel_time_s == match.oracle_travel_time_s
    # an oracle record of the other spec with another verdict is not joined
    astar = next(r for r in records if r.agent == "astar" and r.env_id == CANONICAL)
    stripped = dataclasses.replace(astar, oracle_solvable=None, oracle_travel_time_s=None)
    foreign = dataclasses.replace(
        oracle[(CANONICAL, astar.seed)], env_id=OTHER, oracle_solvable=False,
        oracle_travel_time_s=None,
    )  # fmt: skip
    joined = join_oracle([stripped, foreign])
    assert joined[0].oracle_solvable is None and joined[0].oracle_travel_time_s is None
    own = dataclasses.replace(foreign, env_id=CANONICAL)
    assert join_oracle([stripped, own])[0].oracle_solvable is False


def test_explain_replays_a_spec_failure_without_a_mismatch(spec_run, capsys):
    failed = [
        r for r in read_records(spec_run / "records.csv")
        if r.outcome != "success" and r.env_id == CANONICAL
    ]  # fmt: skip
    if not failed:
        pytest.skip("no failure on the spec'd env at these seeds")
    out = spec_run.parent / "explain"
    assert main(["explain", str(spec_run), "--env", GIVEN, "--out", str(out)]) == 0
    assert "differs from its record" not in capsys.readouterr().err
    explained = json.loads((out / "explain.json").read_text())["failures"]
    assert [(e["agent"], e["env_id"], e["seed"]) for e in explained] == [
        (r.agent, r.env_id, r.seed) for r in failed
    ]
    assert all(e["replay_matches"] for e in explained)
    assert all((out / e["picture"]).exists() for e in explained)


# -- scenario files ---------------------------------------------------------------------------
CORRIDOR = Path(__file__).resolve().parents[1] / "examples" / "scenarios" / "corridor.yaml"


def test_a_scenario_spec_needs_its_file_and_an_unknown_id_names_it():
    with pytest.raises(EnvSpecError, match="scenario=FILE.yaml"):
        parse_env_spec("Scenario-v0")
    with pytest.raises(EnvSpecError, match="Scenario-v0") as caught:
        parse_env_spec("Nowhere-v0")
    assert "dpf_gym/Scenario-v0" in str(caught.value)  # listed among the valid ids
    with pytest.raises(EnvSpecError, match="refuses option 'scenario'"):
        parse_env_spec("Scenario-v0:scenario=/no/such/world.yaml")


def test_compare_runs_a_scenario_file_as_gym_make_plays_it(tmp_path):
    # a YAML world is compared like any id: named by its spec, each episode the one that
    # gym.make("dpf_gym/Scenario-v0", scenario=FILE) gives at that seed
    from dpf_gym.evaluation.runner import run_episode

    spec = f"Scenario-v0:scenario={CORRIDOR}"
    out = tmp_path / "results"
    assert main(["compare", "--env", spec, "--agents", "astar", "--episodes", "2", "--out",
                 str(out), "--workers", "1", "--quiet", "--no-figures"]) == 0  # fmt: skip
    records = read_records(out / "records.csv")
    assert {r.env_id for r in records} == {f"dpf_gym/{spec}"}
    assert len(records) == 2
    again = run_episode("dpf_gym/Scenario-v0", "astar", records[0].seed,
                        env_kwargs={"scenario": str(CORRIDOR)})  # fmt: skip
    assert dataclasses.replace(again, env_id=records[0].env_id).without_timing() == (
        records[0].without_timing()
    )


def test_a_resume_refuses_a_scenario_file_that_changed(tmp_path, capsys):
    import shutil

    world = tmp_path / "world.yaml"
    shutil.copy(CORRIDOR, world)
    out = tmp_path / "results"
    args = ["compare", "--env", f"Scenario-v0:scenario={world}", "--agents", "astar",
            "--episodes", "1", "--out", str(out), "--workers", "1", "--quiet",
            "--no-figures"]  # fmt: skip
    assert main(args) == 0
    config = json.loads((out / "config.json").read_text())
    assert list(config["world_files"].values())[0].startswith("sha256:")
    assert main(args) == 0  # unchanged: resumes, nothing new
    text = world.read_text()
    assert "jitter_cm: 5" in text
    world.write_text(text.replace("jitter_cm: 5", "jitter_cm: 2"))
    assert main(args) == 2
    error = capsys.readouterr().err
    assert "scenario files' contents" in error and "another configuration" in error
