"""scripts/tune_baselines.py: the baselines' defaults are rows of its grids, the choice rule
moves a default only on a lead beyond noise, and a small run on the tune split resumes from
its records and gives the same table."""

from __future__ import annotations

import importlib.util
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
def test_every_agents_defaults_are_a_row_of_its_grid(tune, agent):
    # a default changed without re-tuning (or a grid that drops it) fails here, not after
    # an hour of episodes
    pytest.importorskip("navground.core", reason="orca needs the baselines extra")
    from dpf_gym.agents import AGENTS

    spec = tune._default_spec(agent)
    defaults = AGENTS[agent].Params()
    for part in spec.split(":")[1:]:
        name, value = part.split("=")
        assert str(getattr(defaults, name)).lower() == value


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


def test_the_defaults_stay_on_a_lead_within_noise(tune):
    rows = [
        _row("a:x=1", 776, 0, 0, default=True),
        _row("a:x=2", 777, 10, 9, time_s=40.0),  # one more of 800, faster: noise
        _row("a:x=3", 770, 4, 10),
    ]
    assert tune._best(rows)["spec"] == "a:x=1"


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
    assert records.count("\n") == 1 + 8 * 2  # header, 8 settings x 2 maps x 1 seed
    assert tune.main(argv) == 0  # every episode is in the file: nothing runs again
    second = capsys.readouterr().out
    assert (tmp_path / "dwa.csv").read_text() == records

    def table(out):  # the rows without the wall-clock columns and the run's timing line
        return [line.rsplit("|", 3)[0] for line in out.splitlines() if line.startswith("| `")]

    assert table(first) == table(second) and len(table(first)) == 8
    assert sum("**(chosen)**" in line for line in table(first)) == 1


@pytest.mark.parametrize(
    "argv, named",
    [
        (["--episodes", "0"], "--episodes"),
        (["--workers", "0"], "--workers"),
        (["--agents", "nope"], "nope"),
    ],
)
def test_bad_options_are_named(tune, capsys, argv, named):
    with pytest.raises(SystemExit):
        tune.main(argv)
    assert named in capsys.readouterr().err
