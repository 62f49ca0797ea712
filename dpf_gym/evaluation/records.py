"""One record per episode: the metrics every agent is scored on (DESIGN.md, "Metrics").

Records are stored one per line in ``records.csv`` (columns :data:`RECORD_FIELDS`). The file
is written append-only, one flushed line per finished episode, so a run killed at any point
leaves every finished episode on disk and at most one torn (unterminated) last line, which
:func:`read_records` drops. Floats are written with ``repr``, so a record read back equals
the record written.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

__all__ = [
    "EpisodeRecord",
    "OUTCOMES",
    "RECORD_FIELDS",
    "TIMING_FIELDS",
    "JOINED_FIELDS",
    "RecordsFileError",
    "RecordWriter",
    "read_records",
    "write_records",
]

#: possible episode outcomes
OUTCOMES = ("success", "collision", "timeout", "stuck")


@dataclass(frozen=True)
class EpisodeRecord:
    """The scored result of one episode of one agent on one env id and seed."""

    agent: str
    env_id: str
    seed: int
    outcome: str
    path_length_cm: float
    #: the static shortest path's length from the episode's start to its goal (SPL's l_i)
    shortest_length_cm: float
    travel_time_s: float
    plan_time_s: float
    plan_time_offline_s: float
    plan_time_online_s: float
    plan_cpu_s: float
    nodes_expanded: int
    switches: int
    #: switches that travelled a path-net link (the rest were direct joins)
    switches_link: int
    replans: int
    collisions: int
    min_clearance_cm: float
    mean_clearance_cm: float
    smoothness: float
    steps: int
    #: on dynamic ids: whether the oracle found a safe timed path for this (env, seed), and
    #: its travel time when it succeeded (joined from the oracle's records by
    #: :mod:`dpf_gym.evaluation.oracle_join`; None where no oracle ran or it failed; None,
    #: not NaN, so that equal records compare equal)
    oracle_solvable: bool | None = None
    oracle_travel_time_s: float | None = None

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @property
    def key(self) -> tuple[str, str, int]:
        """``(env_id, agent, seed)``: what identifies an episode in a sweep."""
        return (self.env_id, self.agent, self.seed)

    @property
    def spl(self) -> float:
        """Success weighted by path length: ``S * l / max(p, l)`` (Anderson et al. 2018)."""
        if self.outcome != "success":
            return 0.0
        shortest = self.shortest_length_cm
        return shortest / max(self.path_length_cm, shortest) if shortest > 0 else 1.0

    def without_timing(self) -> dict[str, Any]:
        """The record minus wall-clock columns and the columns joined from the oracle's
        record (:data:`JOINED_FIELDS`): equal across runs of the same episode."""
        return {
            k: v
            for k, v in self.as_dict().items()
            if k not in TIMING_FIELDS and (k not in JOINED_FIELDS or self.agent == "oracle")
        }


#: column order of records.csv
RECORD_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(EpisodeRecord))

#: columns that hold wall-clock measurements (differ between otherwise identical runs)
TIMING_FIELDS: tuple[str, ...] = (
    "plan_time_s",
    "plan_time_offline_s",
    "plan_time_online_s",
    "plan_cpu_s",
)

#: columns copied from the oracle's record of the same (env, seed) after a sweep
JOINED_FIELDS: tuple[str, ...] = ("oracle_solvable", "oracle_travel_time_s")


# field types as written in the class (strings under ``from __future__ import annotations``)
def _optional_bool(text: str) -> bool | None:
    if text in ("", "None"):
        return None
    if text in ("True", "False"):
        return text == "True"
    raise ValueError(f"expected True, False or None, got {text!r}")


def _optional_float(text: str) -> float | None:
    return None if text in ("", "None") else float(text)


_FIELD_TYPES = {
    f.name: {
        "str": str,
        "int": int,
        "float": float,
        "bool | None": _optional_bool,
        "float | None": _optional_float,
    }[str(f.type)]
    for f in dataclasses.fields(EpisodeRecord)
}


class RecordsFileError(ValueError):
    """A records file that cannot be read back (wrong header, malformed row)."""


def _format(value: Any) -> str:
    return repr(value) if isinstance(value, float) else str(value)


def _row_text(record: EpisodeRecord) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow(
        [_format(getattr(record, name)) for name in RECORD_FIELDS]
    )
    return buffer.getvalue()


def _header_text() -> str:
    return ",".join(RECORD_FIELDS) + "\n"


def _parse_row(values: list[str], path: Path, line_number: int) -> EpisodeRecord:
    if len(values) != len(RECORD_FIELDS):
        raise RecordsFileError(
            f"{path}:{line_number}: expected {len(RECORD_FIELDS)} columns, got {len(values)}"
        )
    try:
        fields = {
            name: _FIELD_TYPES[name](value)
            for name, value in zip(RECORD_FIELDS, values, strict=True)
        }
    except ValueError as error:
        raise RecordsFileError(f"{path}:{line_number}: {error}") from None
    if fields["outcome"] not in OUTCOMES:
        raise RecordsFileError(
            f"{path}:{line_number}: unknown outcome {fields['outcome']!r}; valid outcomes: "
            f"{', '.join(OUTCOMES)} (delete the line or use another --out folder)"
        )
    return EpisodeRecord(**fields)


def read_records(path: str | os.PathLike, repair: bool = False) -> list[EpisodeRecord]:
    """Read ``records.csv``; a missing file reads as no records.

    Args:
        path: the file.
        repair: drop a torn last line (one without its newline, left by a killed run) from
            the file itself, so that appending continues on a clean line. Without it the
            torn line is only ignored.

    Raises:
        RecordsFileError: the header is not :data:`RECORD_FIELDS`, or a complete line is
            malformed.
    """
    path = Path(path)
    if not path.exists():
        return []
    data = path.read_bytes()
    complete = data[: data.rfind(b"\n") + 1]  # everything up to the last newline
    if repair and len(complete) != len(data):
        with open(path, "r+b") as handle:
            handle.truncate(len(complete))
    try:
        text = complete.decode("utf-8")
    except UnicodeDecodeError as error:
        line_number = complete[: error.start].count(b"\n") + 1
        raise RecordsFileError(
            f"{path}:{line_number}: not UTF-8 text (byte {complete[error.start]:#04x}); it is "
            "not a dpf_gym records file: delete it or use another --out folder"
        ) from None
    if not text:
        return []
    lines = text.splitlines()
    if lines[0] != ",".join(RECORD_FIELDS):
        raise RecordsFileError(
            f"{path} is not a dpf_gym records file: its header is {lines[0]!r}, "
            f"expected {','.join(RECORD_FIELDS)!r}"
        )
    rows = csv.reader(lines[1:])
    return [_parse_row(values, path, number) for number, values in enumerate(rows, start=2)]


class RecordWriter:
    """Appends records to a CSV file, one flushed line per record (crash-safe)."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self._handle: TextIO = open(self.path, "a", encoding="utf-8", newline="")
        if new:
            self._handle.write(_header_text())
            self._handle.flush()

    def write(self, record: EpisodeRecord) -> None:
        # one write call per line, so a kill leaves at most one unterminated line
        self._handle.write(_row_text(record))
        self._handle.flush()

    def close(self) -> None:
        self._handle.close()

    def __enter__(self) -> RecordWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_records(path: str | os.PathLike, records: Iterable[EpisodeRecord]) -> None:
    """Write a whole records file atomically (a temporary file, then a rename)."""
    path = Path(path)
    temporary = path.with_name(path.name + ".tmp")
    with open(temporary, "w", encoding="utf-8", newline="") as handle:
        handle.write(_header_text())
        for record in records:
            handle.write(_row_text(record))
    os.replace(temporary, path)
