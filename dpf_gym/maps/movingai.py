"""MovingAI grid benchmarks: read ``.map`` and ``.scen`` files (https://movingai.com/benchmarks/).

Orientation: :func:`load_map` returns rows in *file order*: row 0 is the first map line of the
file (the top of the map as MovingAI draws it). MovingAI's ``(x, y)`` is therefore
``(col, row)``, and a :class:`Scenario` gives its endpoints as ``(row, col) = (y, x)``, ready
for :func:`dpf_gym.planning.shortest_path`. This differs from :mod:`dpf_gym.grid`, whose row 0
is the bottom of the world: whoever uses a MovingAI map as a world must flip it
(``free[::-1]``), which plain path-length checks do not need.

Terrain: ``.``, ``G`` (ground) and ``S`` (swamp) are passable; ``@``, ``O`` (out of bounds),
``T`` (trees) and ``W`` (water, not passable from ground) are blocked, as in the GPPC start kit
and HOG2. Any other character is an error.

Every malformed file raises :class:`ValueError` naming the file and the 1-based line number.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "Scenario",
    "load_map",
    "load_scenarios",
    "length_matches",
    "LENGTH_REL_TOL",
    "PASSABLE",
    "BLOCKED",
]

#: Terrain characters a path may enter.
PASSABLE = frozenset(".GS")
#: Terrain characters a path may not enter.
BLOCKED = frozenset("@OTW")

#: Relative (and, for zero lengths, absolute) tolerance when comparing a computed octile length
#: with a scenario's. The files print 8 decimals, but their own rounding is larger than that:
#: over all 5,777 lengths in ``shared/benchmarks/movingai`` an exact float64 search differs by
#: at most 6.3e-8 absolute, 1.7e-9 relative. 1e-7 relative leaves a 60x margin above that and
#: stays far below the smallest gap between two distinct octile lengths ``a + b*sqrt(2)`` of
#: these sizes (about 8.7e-4 at ``|b| <= 408``), so a wrong path length cannot pass.
LENGTH_REL_TOL = 1e-7

_MAP_HEADER_LINES = 4
_PASSABLE_TABLE = np.zeros(256, dtype=bool)
_PASSABLE_TABLE[[ord(char) for char in PASSABLE]] = True
_SCEN_FIELDS = 9


@dataclass(frozen=True)
class Scenario:
    """One line of a ``.scen`` file.

    Attributes:
        bucket: the file's bucket number (not sorted in MAPF scens).
        map_name: the map file name as written in the scenario.
        width: map width (columns) the scenario declares.
        height: map height (rows) the scenario declares.
        start: ``(row, col) = (y, x)`` of the start cell, file-order rows.
        goal: ``(row, col) = (y, x)`` of the goal cell.
        optimal_length: the octile optimal length the file gives (8 decimals).
    """

    bucket: int
    map_name: str
    width: int
    height: int
    start: tuple[int, int]
    goal: tuple[int, int]
    optimal_length: float


def _error(path: Path, line_number: int, message: str) -> ValueError:
    return ValueError(f"{path.name}: line {line_number}: {message}")


def _read_lines(path: str | Path) -> tuple[Path, list[str]]:
    path = Path(path)
    # latin-1 decodes any byte, so a stray non-ASCII byte is reported with its line number
    # (as an unknown terrain character or a bad header) instead of as a decoding error
    text = path.read_text(encoding="latin-1")
    # splitlines() handles \n and \r\n and a missing final newline alike
    return path, text.splitlines()


def _header_int(path: Path, lines: list[str], index: int, key: str) -> int:
    line_number = index + 1
    if index >= len(lines):
        raise _error(path, line_number, f"expected '{key} N', found end of file")
    parts = lines[index].split()
    if len(parts) != 2 or parts[0] != key:
        raise _error(path, line_number, f"expected '{key} N', found {lines[index]!r}")
    try:
        value = int(parts[1])
    except ValueError:
        raise _error(path, line_number, f"{key} must be an integer, found {parts[1]!r}") from None
    if value <= 0:
        raise _error(path, line_number, f"{key} must be positive, found {value}")
    return value


def load_map(path: str | Path) -> np.ndarray:
    """Read a MovingAI ``.map`` file as a bool grid (True = passable).

    The header is ``type octile``, ``height H``, ``width W``, ``map``; then exactly ``H``
    rows of exactly ``W`` terrain characters. Trailing blank lines and a missing final
    newline are accepted.

    Args:
        path: the ``.map`` file.

    Returns:
        ``(H, W)`` bool array in file order: ``free[y, x]``, row 0 = the file's first map line.

    Raises:
        ValueError: bad header, row count or length, or an unknown terrain character; the
            message names the file and line.
    """
    path, lines = _read_lines(path)
    if not lines or lines[0].split() != ["type", "octile"]:
        found = repr(lines[0]) if lines else "an empty file"
        raise _error(path, 1, f"expected 'type octile', found {found}")
    height = _header_int(path, lines, 1, "height")
    width = _header_int(path, lines, 2, "width")
    if len(lines) < 4 or lines[3].strip() != "map":
        found = repr(lines[3]) if len(lines) >= 4 else "end of file"
        raise _error(path, 4, f"expected 'map', found {found}")
    rows = lines[_MAP_HEADER_LINES : _MAP_HEADER_LINES + height]
    if len(rows) < height:
        raise _error(
            path,
            _MAP_HEADER_LINES + len(rows) + 1,
            f"expected {height} map rows (height {height}), found end of file after {len(rows)}",
        )
    for offset, extra in enumerate(lines[_MAP_HEADER_LINES + height :]):
        if extra.strip():
            raise _error(
                path,
                _MAP_HEADER_LINES + height + offset + 1,
                f"unexpected text after the {height} map rows: {extra[:40]!r}",
            )
    free = np.zeros((height, width), dtype=bool)
    known = PASSABLE | BLOCKED
    for row, line in enumerate(rows):
        line_number = _MAP_HEADER_LINES + row + 1
        if len(line) != width:
            raise _error(
                path, line_number, f"map row has {len(line)} characters, expected width {width}"
            )
        unknown = set(line) - known
        if unknown:
            char = min(unknown)
            raise _error(
                path,
                line_number,
                f"unknown terrain character {char!r} at column {line.index(char)} "
                f"(passable: {''.join(sorted(PASSABLE))}, blocked: {''.join(sorted(BLOCKED))})",
            )
        free[row] = _PASSABLE_TABLE[np.frombuffer(line.encode("ascii"), dtype=np.uint8)]
    return free


def length_matches(computed: float, expected: float) -> bool:
    """Whether a computed path length equals a scenario's ``optimal_length`` (see
    :data:`LENGTH_REL_TOL`)."""
    return math.isclose(computed, expected, rel_tol=LENGTH_REL_TOL, abs_tol=LENGTH_REL_TOL)


def load_scenarios(path: str | Path) -> list[Scenario]:
    """Read a MovingAI ``.scen`` file (``version 1`` format).

    The first line is ``version 1``; each other non-blank line has 9 tab-separated fields:
    bucket, map name, width, height, start x, start y, goal x, goal y, optimal length.

    Args:
        path: the ``.scen`` file.

    Returns:
        One :class:`Scenario` per line, in file order, endpoints as ``(row, col) = (y, x)``.

    Raises:
        ValueError: bad version line, wrong field count, non-numbers, endpoints outside the
            declared size, or a negative or non-finite length; the message names the file
            and line.
    """
    path, lines = _read_lines(path)
    if not lines or lines[0].split() not in (["version", "1"], ["version", "1.0"]):
        found = repr(lines[0]) if lines else "an empty file"
        raise _error(path, 1, f"expected 'version 1', found {found}")
    scenarios = []
    for index, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        fields = line.split("\t")
        if len(fields) != _SCEN_FIELDS:
            fields = line.split()
        if len(fields) != _SCEN_FIELDS:
            raise _error(
                path,
                index,
                f"expected {_SCEN_FIELDS} tab-separated fields (bucket, map, width, height, "
                f"start x, start y, goal x, goal y, length), found {len(fields)}",
            )
        names = ("bucket", "map", "width", "height", "start x", "start y", "goal x", "goal y")
        numbers = []
        for name, text in zip(names, fields[:8], strict=True):
            if name == "map":
                continue
            try:
                numbers.append(int(text))
            except ValueError:
                raise _error(path, index, f"{name} must be an integer, found {text!r}") from None
        bucket, width, height, start_x, start_y, goal_x, goal_y = numbers
        try:
            length = float(fields[8])
        except ValueError:
            raise _error(
                path, index, f"optimal length must be a number, found {fields[8]!r}"
            ) from None
        if not math.isfinite(length) or length < 0:
            raise _error(path, index, f"optimal length must be finite and >= 0, found {length}")
        if width <= 0 or height <= 0:
            raise _error(path, index, f"width and height must be positive, found {width}x{height}")
        for name, x, y in (("start", start_x, start_y), ("goal", goal_x, goal_y)):
            if not (0 <= x < width and 0 <= y < height):
                raise _error(
                    path,
                    index,
                    f"{name} (x={x}, y={y}) is outside the declared {width}x{height} map",
                )
        scenarios.append(
            Scenario(
                bucket=bucket,
                map_name=fields[1].strip(),
                width=width,
                height=height,
                start=(start_y, start_x),
                goal=(goal_y, goal_x),
                optimal_length=length,
            )
        )
    return scenarios
