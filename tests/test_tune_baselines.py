"""scripts/tune_baselines.py: the baselines' defaults are rows of its grids (the default row
drives as the shipped agent), the choice rule
is dpf_plus's (a lead beyond noise, or level or ahead and faster), and a small run on the
tune split resumes from its records and gives the same table."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "tune_baselines.py"


@pytest.fixture(scope="module")
def tune():
    spec = importlib.util.spec_from_file_location("tune_baselines", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("agent", ["orca", "dwa", "dstar_lite"])
def test_the_default_row_drives_as_the_shipped_agent(tune, agent):
    # the row the table marks as the defaults must measure the agent a user gets: a default
    # changed without re-tuning (or a grid that drops it) fails here, not after an hour
    pytest.importorskip("navground.core", reason="orca needs the baselines extra")
    from dpf_gym.evaluation.runner import run_episode

    spec = tune._default_spec(agent)
    assert spec != agent  # the row spells its grid's values out
    keys = ("outcome", "travel_time_s", "path_length_cm", "steps", "collisions")
    row, shipped = (run_episode(tune.ENVS[0], name, 1_000_001) for name in (spec, agent))
    assert [getattr(row, k) for k in keys] == [getattr(shipped, k) for k in keys]


def _row(spec, success, only, only_default, default=False, collision=0, time_s=50.0):
    from dpf_gym.evaluation.stats import mcnemar_exact

    return {
        "spec": spec,
        "success": success,
        "collision": collision,
        "time_s": time_s,
        "only": only,
        "only_default": only_default,
        "p": mcnemar_exact(only, only_default),
        "default": default,
    }


def test_the_defaults_stay_on_a_lead_within_noise_that_is_slower(tune):
    rows = [
        _row("a:x=1", 776, 0, 0, default=True),
        _row("a:x=2", 777, 10, 9, time_s=52.0),  # one more of 800, but slower: noise
        _row("a:x=3", 770, 4, 10, time_s=40.0),  # faster, but behind
    ]
    assert tune._best(rows)["spec"] == "a:x=1"


def test_a_faster_row_level_or_ahead_within_noise_replaces_the_defaults(tune):
    # dpf_plus's rule: at least as many successes and less travel time qualifies; of the
    # rows that qualify the most successes win
    rows = [
        _row("a:x=1", 359, 0, 0, default=True, time_s=157.0),
        _row("a:x=2", 359, 14, 14, time_s=156.7),
        _row("a:x=3", 362, 23, 20, time_s=154.7),
        _row("a:x=4", 358, 10, 11, time_s=150.0),  # fastest, one behind: out
    ]
    best = tune._best(rows)
    assert best["spec"] == "a:x=3" and best["p"] > tune.SIGNIFICANT_P
    rows[2]["time_s"] = 157.5  # now slower than the defaults: the level faster row wins
    assert tune._best(rows)["spec"] == "a:x=2"


def test_a_significant_lead_replaces_the_defaults_and_the_most_successes_win(tune):
    rows = [
        _row("a:x=1", 700, 0, 0, default=True),
        _row("a:x=2", 730, 35, 5),
        _row("a:x=3", 740, 45, 5),
        _row("a:x=4", 703, 4, 1),  # ahead, but not beyond noise
    ]
    best = tune._best(rows)
    assert best["spec"] == "a:x=3" and best["p"] < tune.SIGNIFICANT_P


def test_a_small_run_resumes_from_its_records_with_the_same_table(tune, tmp_path, capsys):
    argv = ["--episodes", "1", "--agents", "dwa", "--out", str(tmp_path)]
    assert tune.main(argv) == 0
    first = capsys.readouterr().out
    records = (tmp_path / "dwa.csv").read_text()
    settings = sum(math.prod(map(len, grid.values())) for grid in tune.GRIDS["dwa"])
    assert settings == 18
    assert records.count("\n") == 1 + settings * 2  # header, settings x 2 maps x 1 seed
    assert tune.main(argv) == 0  # every episode is in the file: nothing runs again
    second = capsys.readouterr().out
    assert (tmp_path / "dwa.csv").read_text() == records

    def table(out):  # the rows without the wall-clock columns and the run's timing line
        return [line.rsplit("|", 3)[0] for line in out.splitlines() if line.startswith("| `")]

    assert table(first) == table(second) and len(table(first)) == settings
    assert sum("**(chosen)**" in line for line in table(first)) == 1


@pytest.mark.parametrize(
    "argv, named",
    [
        (["--episodes", "0"], "--episodes"),
        (["--workers", "0"], "--workers"),
        (["--agents", "nope"], "nope"),
        (["--episodes", "200", "--confirm", "100"], "--confirm"),
    ],
)
def test_bad_options_are_named(tune, capsys, argv, named):
    with pytest.raises(SystemExit):
        tune.main(argv)
    assert named in capsys.readouterr().err


def _full_row(envs, spec, success, only, only_default, time_s, default=False):
    row = _row(spec, success, only, only_default, default=default, time_s=time_s)
    per_map = {"success": success, "n": 1, "ci": (0.0, 1.0), "collision": 0, "other": 0,
               "time_s": time_s}  # fmt: skip
    return {**row, "maps": dict.fromkeys(envs, per_map), "spl": 0.5, "decide_ms": 0.1}


@pytest.mark.parametrize("confirmed", [True, False])
def test_confirm_reruns_a_winner_beside_the_defaults_on_more_seeds(tune, monkeypatch, capsys,
                                                                   confirmed):  # fmt: skip
    # a faster row level with the defaults on 200 seeds wins there; on 1200 it replaces them
    # only if it is still level or ahead and faster (as every dpf_plus departure was checked)
    calls = []

    def fake_tune(agent, envs, episodes, workers, out, specs=None, records_name=None):
        calls.append((episodes, specs, records_name))
        default = tune._default_spec(agent)
        if specs is None:
            return [_full_row(envs, default, 359, 0, 0, 157.0, default=True),
                    _full_row(envs, "dwa:x=2", 362, 23, 20, 154.7)]  # fmt: skip
        later = 2170 if confirmed else 2155
        return [_full_row(envs, default, 2165, 0, 0, 158.0, default=True),
                _full_row(envs, "dwa:x=2", later, 110, 120, 155.5)]  # fmt: skip

    monkeypatch.setattr(tune, "tune", fake_tune)
    assert tune.main(["--agents", "dwa", "--episodes", "200", "--confirm", "1200"]) == 0
    out = capsys.readouterr().out
    assert calls[1][0] == 1200 and calls[1][2] == "dwa_confirm"
    assert calls[1][1] == [tune._default_spec("dwa"), "dwa:x=2"]
    verdict = out.split("### dwa")[1].splitlines()[0]
    assert ("(confirmed)" in verdict) == confirmed
    assert ("the defaults stay" in verdict) != confirmed
    chosen = [line for line in out.split("### dwa")[1].splitlines() if "**(chosen)**" in line]
    assert len(chosen) == 1 and (("dwa:x=2" in chosen[0]) == confirmed)
