"""Paired comparison of agent specs on tune seeds, read from ``dpf-gym compare`` records.

``tune_dpf_plus.py`` prints each spec's aggregates; a choice between two specs whose
aggregates are close needs the paired view: on the same seeds, how many episodes only one
of them solved (exact McNemar test), and over the seeds both solved, the mean difference
of travel time, length and smoothness with percentile-bootstrap 95% intervals. Every other
spec is compared with the reference spec (default: the first one in the records), per env
id and, for successes, pooled over the env ids.

    dpf-gym compare --split tune --seed 1200 --episodes 800 --env Dynamic300x150-v0 \\
        --agents dpf_plus,dpf_plus:yielding.max_s=3 --no-figures --out runs/a
    python scripts/paired_tune.py runs/a [runs/b ...] [--reference dpf_plus]

Records of test seeds are refused: choices are made on the train and tune splits only
(docs/protocol.md, "Seeds").
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from dpf_gym.evaluation.env_specs import env_short_name
from dpf_gym.evaluation.records import EpisodeRecord, read_records
from dpf_gym.evaluation.stats import mcnemar_exact, paired_comparison
from dpf_gym.seeds import split_of

METRICS = ("travel_time_s", "path_length_cm", "smoothness")


def _load(paths: list[str]) -> list[EpisodeRecord]:
    records: list[EpisodeRecord] = []
    for name in paths:
        path = Path(name)
        if path.is_dir():
            path = path / "records.csv"
        if not path.is_file():
            raise SystemExit(f"{name}: no records.csv there; pass a dpf-gym compare --out folder")
        records.extend(read_records(path))
    test = sorted({r.seed for r in records if split_of(r.seed) == "test"})
    if test:
        raise SystemExit(
            f"{len(test)} seeds of the test split (first {test[0]}) are in the records; "
            "choices are made on tune seeds only: rerun compare with --split tune"
        )
    return records


def _interval(diff: dict, digits: int) -> str:
    if not diff["n"]:
        return "-"
    return (
        f"{diff['mean']:+.{digits}f} [{diff['ci_low']:+.{digits}f}, {diff['ci_high']:+.{digits}f}]"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="+", help="dpf-gym compare --out folders or CSVs")
    parser.add_argument("--reference", help="the spec the others are compared with")
    args = parser.parse_args(argv)
    records = _load(args.results)
    agents = list(dict.fromkeys(r.agent for r in records))
    reference = args.reference or agents[0]
    if reference not in agents:
        raise SystemExit(f"--reference {reference!r} is not in the records: {agents}")
    env_ids = list(dict.fromkeys(r.env_id for r in records))
    pooled: dict[str, list[int]] = {a: [0, 0] for a in agents if a != reference}
    for env_id in env_ids:
        print(f"# {env_short_name(env_id)}, against {reference}")
        base = [
            r.travel_time_s
            for r in records
            if r.env_id == env_id and r.agent == reference and r.outcome == "success"
        ]
        mean_time = float(np.mean(base)) if base else float("nan")
        for agent in agents:
            if agent == reference:
                continue
            entry = paired_comparison(records, agent, reference, env_id, metrics=METRICS)
            if not entry["seeds"]:
                continue
            cells, diff = entry["success_table"], entry["differences"]
            pooled[agent][0] += cells["only_agent"]
            pooled[agent][1] += cells["only_reference"]
            time = diff["travel_time_s"]
            relative = {k: v / mean_time for k, v in time.items() if k != "n"} | {"n": time["n"]}
            print(
                f"{agent}: seeds {entry['seeds']}, ok {cells['both'] + cells['only_agent']} "
                f"against {cells['both'] + cells['only_reference']} "
                f"(only it {cells['only_agent']}, only {reference} {cells['only_reference']}, "
                f"McNemar p {entry['mcnemar_p']:.3g}); on {time['n']} both solved: "
                f"travel {_interval(time, 2)} s = {_interval(relative, 4)} of "
                f"{reference}'s {mean_time:.1f} s, length {_interval(diff['path_length_cm'], 1)}"
                f" cm, smoothness {_interval(diff['smoothness'], 3)} rad/m"
            )
    if len(env_ids) > 1:
        print(f"# pooled over {len(env_ids)} env ids, against {reference}")
        for agent, (mine, theirs) in pooled.items():
            print(
                f"{agent}: only it {mine}, only {reference} {theirs}, "
                f"McNemar p {mcnemar_exact(mine, theirs):.3g}"
            )


if __name__ == "__main__":
    main()
