"""Check that two runs wrote the same episodes: every record identical, timing columns aside.

    python scripts/same_records.py BEFORE/records.csv AFTER/records.csv [--subset]

With ``--subset``, AFTER may hold fewer episodes than BEFORE (a shorter run of the same
command: its seeds are the first of the same split); each of its records must match.

Wall-clock columns (``plan_time_*``, ``plan_cpu_s``) differ from run to run and are left out;
every other column must match exactly, episode by episode (matched on agent, env and seed).
Exit 0 when identical, 1 with the first differences listed otherwise.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

TIMING_COLUMNS = {"plan_time_s", "plan_time_offline_s", "plan_time_online_s", "plan_cpu_s"}
KEY = ("agent", "env_id", "seed")


def _read(path: Path) -> dict[tuple[str, ...], dict[str, str]]:
    with path.open(newline="") as handle:
        return {tuple(row[k] for k in KEY): row for row in csv.DictReader(handle)}


def differences(before: Path, after: Path, limit: int = 20, subset: bool = False) -> list[str]:
    """The first ``limit`` differences between two records files, as readable lines."""
    old, new = _read(before), _read(after)
    found: list[str] = []
    missing = (new.keys() - old.keys()) if subset else (old.keys() ^ new.keys())
    for key in sorted(missing):
        found.append(f"{key}: only in {'before' if key in old else 'after'}")
    for key in sorted(old.keys() & new.keys()):
        columns = (set(old[key]) | set(new[key])) - TIMING_COLUMNS
        for column in sorted(columns):
            if old[key].get(column) != new[key].get(column):
                found.append(f"{key} {column}: {old[key].get(column)} -> {new[key].get(column)}")
    return found[:limit] if limit else found


def main(argv: list[str] | None = None) -> int:
    args = list(argv if argv is not None else sys.argv[1:])
    subset = "--subset" in args
    args = [a for a in args if a != "--subset"]
    if len(args) != 2:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    before, after = (Path(a) for a in args)
    found = differences(before, after, limit=0, subset=subset)
    if found:
        print(f"{len(found)} differences; the first:\n" + "\n".join(found[:20]))
        return 1
    print(f"identical: {len(_read(after))} records (timing columns aside)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
