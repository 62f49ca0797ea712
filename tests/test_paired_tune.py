"""scripts/paired_tune.py: a paired choice between agent specs on tune records.

It reads ``dpf-gym compare`` records, counts the seeds only one spec solved (with the exact
McNemar test), differences travel time, length and smoothness on the seeds both solved,
pools the discordant counts over env ids, and refuses records of test seeds, which no
choice may be made on.
"""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path

import pytest

from dpf_gym.evaluation.records import EpisodeRecord, write_records
from dpf_gym.evaluation.stats import mcnemar_exact, paired_comparison
from dpf_gym.seeds import split_seeds

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "paired_tune.py"


@pytest.fixture(scope="module")
def paired():
    spec = importlib.util.spec_from_file_location("paired_tune", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _record(agent: str, env_id: str, seed: int, outcome: str, **values) -> EpisodeRecord:
    fields = {f.name: 0 for f in dataclasses.fields(EpisodeRecord)}
    fields.update(
        agent=agent,
        env_id=env_id,
        seed=seed,
        outcome=outcome,
        path_length_cm=100.0,
        shortest_length_cm=100.0,
        travel_time_s=10.0,
        min_clearance_cm=5.0,
        mean_clearance_cm=5.0,
        smoothness=1.0,
        oracle_solvable=None,
        oracle_travel_time_s=None,
    )
    for name in fields:
        if isinstance(fields[name], int) and name != "seed" and name.endswith(("_s", "_cm")):
            fields[name] = float(fields[name])
    fields.update(values)
    return EpisodeRecord(**fields)


def _records(seeds, env_ids=("dpf_gym/A-v0", "dpf_gym/B-v0")):
    """On every env id: ``ref`` fails seed 0, ``new`` fails seeds 1 and 2; on the seeds both
    solve, ``new`` is 1 s slower, 2 cm shorter and turns 0.5 rad/m less."""
    records = []
    for env_id in env_ids:
        for i, seed in enumerate(seeds):
            records.append(_record("ref", env_id, seed, "collision" if i == 0 else "success"))
            records.append(
                _record(
                    "new",
                    env_id,
                    seed,
                    "stuck" if i in (1, 2) else "success",
                    travel_time_s=11.0,
                    path_length_cm=98.0,
                    smoothness=0.5,
                )
            )
    return records


def test_paired_comparison_differences_the_metrics_asked_for():
    records = _records(range(6), env_ids=("e",))
    result = paired_comparison(records, "new", "ref", "e", metrics=("smoothness",))
    assert set(result["differences"]) == {"smoothness"}
    turning = result["differences"]["smoothness"]
    assert turning["n"] == 3 and turning["mean"] == pytest.approx(-0.5)
    assert result["success_table"]["only_agent"] == 1
    assert result["success_table"]["only_reference"] == 2


def test_the_script_prints_the_paired_counts_and_differences(paired, tmp_path, capsys):
    path = tmp_path / "records.csv"
    write_records(path, _records(split_seeds("tune", 6)))
    paired.main([str(tmp_path), "--reference", "ref"])
    out = capsys.readouterr().out
    # per env: new solves 4, ref 5 (only new: seed 0; only ref: seeds 1, 2); 3 both solved
    assert out.count("new: seeds 6, ok 4 against 5 (only it 1, only ref 2") == 2
    assert out.count("travel +1.00 [+1.00, +1.00] s = +0.1000 [+0.1000, +0.1000]") == 2
    assert out.count("length -2.0 [-2.0, -2.0] cm, smoothness -0.500 [-0.500, -0.500]") == 2
    # pooled over both env ids: 2 against 4
    assert f"new: only it 2, only ref 4, McNemar p {mcnemar_exact(2, 4):.3g}" in out


def test_test_seeds_are_refused_by_name(paired, tmp_path):
    write_records(tmp_path / "records.csv", _records(split_seeds("test", 3)))
    with pytest.raises(SystemExit, match="test split.*--split tune"):
        paired.main([str(tmp_path)])


def test_a_missing_folder_or_an_unknown_reference_is_refused(paired, tmp_path):
    with pytest.raises(SystemExit, match="no records.csv"):
        paired.main([str(tmp_path / "nowhere")])
    write_records(tmp_path / "records.csv", _records(split_seeds("tune", 3)))
    with pytest.raises(SystemExit, match="--reference 'orca' is not in the records"):
        paired.main([str(tmp_path), "--reference", "orca"])
