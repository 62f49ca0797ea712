"""One record per episode: the metrics every agent is scored on (docs/protocol.md, "Metrics").

Records are stored one per line in ``records.csv`` (columns :data:`RECORD_FIELDS`, after the
factor columns of a sweep when there are any: see ``extra_fields``). The file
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
    "format_value",
    "read_records",
    "read_rows",
    "write_records",
    "write_rows",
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


def format_value(value: Any) -> str:
    """A value as records.csv writes it: floats with ``repr`` (read back exactly), the rest
    with ``str``. Factor columns of a sweep hold their values written this way."""
    return repr(value) if isinstance(value, float) else str(value)


def _row_text(record: EpisodeRecord, extra: tuple[str, ...] = ()) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow(
        [*extra, *(format_value(getattr(record, name)) for name in RECORD_FIELDS)]
    )
    return buffer.getvalue()


def _header_text(extra_fields: tuple[str, ...] = ()) -> str:
    return ",".join((*extra_fields, *RECORD_FIELDS)) + "\n"


def _parse_row(values: list[str], path: Path, line_number: int) -> EpisodeRecord:
    if len(values) != len(RECORD_FIELDS):
        raise RecordsFileError(
            f"{path}:{line_number}: expected {len(RECORD_FIELDS)} columns, got {len(values)}"
        )
    # the outcome first: a row of another tool says most clearly what is wrong there
    outcome = values[RECORD_FIELDS.index("outcome")]
    if outcome not in OUTCOMES:
        raise RecordsFileError(
            f"{path}:{line_number}: unknown outcome {outcome!r}; valid outcomes: "
            f"{', '.join(OUTCOMES)} (delete the line or use another --out folder)"
        )
    try:
        fields = {
            name: _FIELD_TYPES[name](value)
            for name, value in zip(RECORD_FIELDS, values, strict=True)
        }
    except ValueError as error:
        raise RecordsFileError(f"{path}:{line_number}: {error}") from None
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
    return [record for _, record in read_rows(path, repair)]


def read_rows(
    path: str | os.PathLike, repair: bool = False, extra_fields: tuple[str, ...] = ()
) -> list[tuple[tuple[str, ...], EpisodeRecord]]:
    """Read a records file whose rows start with ``extra_fields`` columns (a sweep's factor
    values): ``[(extra values as written, record)]``. See :func:`read_records`.

    Raises:
        RecordsFileError: the header is not ``extra_fields`` + :data:`RECORD_FIELDS`, or a
            complete line is malformed.
    """
    path = Path(path)
    extra_fields = tuple(extra_fields)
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
    header = ",".join((*extra_fields, *RECORD_FIELDS))
    if lines[0] != header:
        raise RecordsFileError(
            f"{path} is not a dpf_gym records file of this run: its header is {lines[0]!r}, "
            f"expected {header!r}"
        )
    rows = csv.reader(lines[1:])
    width = len(extra_fields)
    out = []
    for number, values in enumerate(rows, start=2):
        extra = tuple(values[:width])
        out.append((extra, _parse_row(values[width:], path, number)))
    return out


class RecordWriter:
    """Appends records to a CSV file, one flushed line per record (crash-safe)."""

    def __init__(self, path: str | os.PathLike, extra_fields: tuple[str, ...] = ()) -> None:
        self.path = Path(path)
        self.extra_fields = tuple(extra_fields)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self._handle: TextIO = open(self.path, "a", encoding="utf-8", newline="")
        if new:
            self._handle.write(_header_text(self.extra_fields))
            self._handle.flush()

    def write(self, record: EpisodeRecord, extra: tuple[str, ...] = ()) -> None:
        """Append one row; ``extra`` holds the values of the ``extra_fields`` columns."""
        if len(extra) != len(self.extra_fields):
            raise ValueError(f"expected {len(self.extra_fields)} extra values, got {extra!r}")
        # one write call per line, so a kill leaves at most one unterminated line
        self._handle.write(_row_text(record, tuple(extra)))
        self._handle.flush()

    def close(self) -> None:
        self._handle.close()

    def __enter__(self) -> RecordWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_records(path: str | os.PathLike, records: Iterable[EpisodeRecord]) -> None:
    """Write a whole records file atomically (a temporary file, then a rename)."""
    write_rows(path, (((), record) for record in records))


def write_rows(
    path: str | os.PathLike,
    rows: Iterable[tuple[tuple[str, ...], EpisodeRecord]],
    extra_fields: tuple[str, ...] = (),
) -> None:
    """Write a whole records file of ``(extra values, record)`` rows atomically."""
    path = Path(path)
    temporary = path.with_name(path.name + ".tmp")
    with open(temporary, "w", encoding="utf-8", newline="") as handle:
        handle.write(_header_text(tuple(extra_fields)))
        for extra, record in rows:
            handle.write(_row_text(record, tuple(extra)))
    os.replace(temporary, path)
