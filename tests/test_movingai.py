"""MovingAI import (:mod:`dpf_gym.maps.movingai`), the published optimal lengths, and the
``dpf-gym movingai`` command.

The benchmark files are bundled with the package (``dpf_gym/data/movingai``, provenance and
checksums in its SOURCES.md), so every test here runs in a plain clone.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from dpf_gym.commands import movingai as movingai_command
from dpf_gym.maps.bundled import (
    MOVINGAI_DIR,
    movingai_names,
    movingai_path,
    movingai_scen_path,
    resolve_movingai_map,
)
from dpf_gym.maps.movingai import Scenario, load_map, load_scenarios
from dpf_gym.planning import shortest_path

DATA_DIR = MOVINGAI_DIR

# map file -> (scen file, height, width, number of scenarios), from the files themselves
PAIRS = {
    "Berlin_1_256.map": ("Berlin_1_256-random-1.scen", 256, 256, 1000),
    "arena.map": ("arena.map.scen", 49, 49, 130),
    "den312d.map": ("den312d-random-1.scen", 81, 65, 1000),
    "empty-32-32.map": ("empty-32-32-random-1.scen", 32, 32, 512),
    "lak303d.map": ("lak303d-random-1.scen", 194, 194, 1000),
    "maze-32-32-2.map": ("maze-32-32-2-random-1.scen", 32, 32, 333),
    "random-32-32-10.map": ("random-32-32-10-random-1.scen", 32, 32, 461),
    "room-32-32-4.map": ("room-32-32-4-random-1.scen", 32, 32, 341),
    "warehouse-10-20-10-2-1.map": ("warehouse-10-20-10-2-1-random-1.scen", 63, 161, 1000),
}

# The files print lengths with 8 decimals but carry their generator's rounding too (up to
# 6.3e-8 absolute, 1.7e-9 relative on these 5,777 lengths); a wrong octile length differs by
# far more than 1e-7 relative (see dpf_gym.maps.movingai.LENGTH_REL_TOL).
REL_TOL = 1e-7


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# --------------------------------------------------------------------------- load_map


def test_load_map_rows_in_file_order_and_terrain_classes(tmp_path):
    path = write(
        tmp_path,
        "tiny.map",
        "type octile\nheight 3\nwidth 4\nmap\n.GS@\nOTW.\n....",  # no final newline
    )
    free = load_map(path)
    assert free.dtype == bool
    np.testing.assert_array_equal(
        free,
        [[True, True, True, False], [False, False, False, True], [True, True, True, True]],
    )


def test_load_map_accepts_crlf_and_trailing_blank_lines(tmp_path):
    path = tmp_path / "crlf.map"
    path.write_bytes(b"type octile\r\nheight 2\r\nwidth 2\r\nmap\r\n.@\r\n@.\r\n\r\n")
    np.testing.assert_array_equal(load_map(path), [[True, False], [False, True]])


def test_load_map_real_file_matches_its_text():
    path = DATA_DIR / "arena.map"
    lines = path.read_text().splitlines()[4:]
    free = load_map(path)
    assert free.shape == (49, 49)
    for row, line in enumerate(lines):
        assert [bool(x) for x in free[row]] == [char == "." for char in line]


@pytest.mark.parametrize("map_name", sorted(PAIRS))
def test_load_map_shapes(map_name):
    _, height, width, _ = PAIRS[map_name]
    free = load_map(DATA_DIR / map_name)
    assert free.shape == (height, width)
    assert free.any()
    assert free.all() == map_name.startswith("empty")  # only the empty map has no obstacle


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        ("type grid\nheight 1\nwidth 1\nmap\n.\n", 1, "type octile"),
        ("", 1, "type octile"),
        ("type octile\nheight x\nwidth 1\nmap\n.\n", 2, "integer"),
        ("type octile\nwidth 1\nheight 1\nmap\n.\n", 2, "height"),
        ("type octile\nheight 1\nwidth 0\nmap\n.\n", 3, "positive"),
        ("type octile\nheight 1\nwidth 1\nmop\n.\n", 4, "'map'"),
        ("type octile\nheight 2\nwidth 3\nmap\n...\n..\n", 6, "2 characters"),
        ("type octile\nheight 2\nwidth 3\nmap\n...\n....\n", 6, "4 characters"),
        ("type octile\nheight 2\nwidth 3\nmap\n...\n.X.\n", 6, "'X'"),
        ("type octile\nheight 3\nwidth 1\nmap\n.\n.\n", 7, "found end of file"),
        ("type octile\nheight 1\nwidth 1\nmap\n.\n.\n", 6, "unexpected text"),
    ],
    ids=[
        "type",
        "empty",
        "height-nan",
        "height-missing",
        "width-zero",
        "map-keyword",
        "short-row",
        "long-row",
        "unknown-char",
        "too-few-rows",
        "extra-row",
    ],
)
def test_load_map_errors_name_file_and_line(tmp_path, text, line, words):
    path = write(tmp_path, "bad.map", text)
    with pytest.raises(ValueError) as info:
        load_map(path)
    message = str(info.value)
    assert message.startswith(f"bad.map: line {line}:"), message
    assert words in message


# --------------------------------------------------------------------------- load_scenarios


def test_load_scenarios_fields_and_orientation(tmp_path):
    path = write(
        tmp_path,
        "tiny.scen",
        "version 1\n3\ttiny.map\t4\t3\t1\t2\t3\t0\t3.41421356\n\n",
    )
    assert load_scenarios(path) == [
        Scenario(
            bucket=3,
            map_name="tiny.map",
            width=4,
            height=3,
            start=(2, 1),  # (row, col) = (y, x)
            goal=(0, 3),
            optimal_length=3.41421356,
        )
    ]


def test_load_scenarios_real_file_first_line():
    scenarios = load_scenarios(DATA_DIR / "arena.map.scen")
    # first line: 0 arena.map 49 49 19 26 19 29 3.00000000 (x y order in the file)
    assert scenarios[0] == Scenario(0, "arena.map", 49, 49, (26, 19), (29, 19), 3.0)
    free = load_map(DATA_DIR / "arena.map")
    # the vertical 3-step path is only possible if y is the row
    assert shortest_path(free, scenarios[0].start, scenarios[0].goal).cost == 3.0


@pytest.mark.parametrize("map_name", sorted(PAIRS))
def test_load_scenarios_counts(map_name):
    scen_name, height, width, count = PAIRS[map_name]
    scenarios = load_scenarios(DATA_DIR / scen_name)
    assert len(scenarios) == count
    assert {(s.map_name, s.width, s.height) for s in scenarios} == {(map_name, width, height)}


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        ("version 2\n", 1, "version 1"),
        ("", 1, "version 1"),
        ("1\tm.map\t4\t3\t1\t2\t3\t0\t3.4\n", 1, "version 1"),
        ("version 1\n1\tm.map\t4\t3\t1\t2\t3\t0\t3.4\n1\tm.map\t4\t3\t1\t2\t3\n", 3, "found 7"),
        ("version 1\n1\tm.map\t4\t3\ta\t2\t3\t0\t3.4\n", 2, "start x"),
        ("version 1\n1\tm.map\t4\t3\t1\t2\t3\t0\tlong\n", 2, "length"),
        ("version 1\n1\tm.map\t4\t3\t1\t2\t3\t0\t-1\n", 2, ">= 0"),
        ("version 1\n1\tm.map\t4\t3\t4\t2\t3\t0\t3.4\n", 2, "outside"),
        ("version 1\n\n1\tm.map\t4\t3\t1\t2\t3\t3\t3.4\n", 3, "goal"),
    ],
    ids=[
        "version",
        "empty",
        "no-header",
        "field-count",
        "non-integer",
        "non-number",
        "negative",
        "start-outside",
        "goal-outside",
    ],
)
def test_load_scenarios_errors_name_file_and_line(tmp_path, text, line, words):
    path = write(tmp_path, "bad.scen", text)
    with pytest.raises(ValueError) as info:
        load_scenarios(path)
    message = str(info.value)
    assert message.startswith(f"bad.scen: line {line}:"), message
    assert words in message


# --------------------------------------------------------------------------- optimal lengths


def check_pair(map_name: str, step: int) -> None:
    """Every ``step``-th scenario: both methods hit the optimal length; A* <= Dijkstra."""
    scen_name = PAIRS[map_name][0]
    free = load_map(DATA_DIR / map_name)
    scenarios = load_scenarios(DATA_DIR / scen_name)[::step]
    failures = []
    for index, scenario in enumerate(scenarios):
        astar = shortest_path(free, scenario.start, scenario.goal, "astar")
        dijk = shortest_path(free, scenario.start, scenario.goal, "dijkstra")
        for result in (astar, dijk):
            if not math.isclose(
                result.cost, scenario.optimal_length, rel_tol=REL_TOL, abs_tol=REL_TOL
            ):
                failures.append(
                    f"#{index * step} {result.method}: {result.cost!r} != "
                    f"{scenario.optimal_length!r}"
                )
        if astar.nodes_expanded > dijk.nodes_expanded:
            failures.append(
                f"#{index * step}: A* expanded {astar.nodes_expanded} > "
                f"Dijkstra {dijk.nodes_expanded}"
            )
    assert not failures, f"{len(failures)} failures, first: {failures[:5]}"


@pytest.mark.parametrize("map_name", sorted(PAIRS))
def test_optimal_lengths_sample(map_name):
    check_pair(map_name, step=10)


@pytest.mark.slow
@pytest.mark.parametrize("map_name", sorted(PAIRS))
def test_optimal_lengths_all(map_name):
    check_pair(map_name, step=1)


# --------------------------------------------------------------------------- CLI command


def run_command(*argv: str) -> int:
    parser = argparse.ArgumentParser()
    movingai_command.add_arguments(parser)
    return movingai_command.run(parser.parse_args(list(argv)))


def test_cli_all_match_exits_0(capsys):
    code = run_command(
        str(DATA_DIR / "arena.map"), str(DATA_DIR / "arena.map.scen"), "--method", "dijkstra"
    )
    out = capsys.readouterr().out
    assert code == 0
    assert "130 scenarios" in out and "0 mismatches" in out


def test_cli_wrong_length_exits_1_and_lists_it(tmp_path, capsys):
    lines = (DATA_DIR / "arena.map.scen").read_text().splitlines()
    fields = lines[2].split("\t")
    fields[8] = "99.00000000"  # line 3 of the file: scenario #1
    lines[2] = "\t".join(fields)
    scen = write(tmp_path, "arena.map.scen", "\n".join(lines) + "\n")
    code = run_command(str(DATA_DIR / "arena.map"), str(scen), "--limit", "5", "--json")
    out = capsys.readouterr().out
    assert code == 1
    summary = json.loads(out)
    assert summary["scenarios"] == 5 and summary["mismatches"] == 1
    assert summary["mismatch_list"][0]["index"] == 1
    assert summary["mismatch_list"][0]["expected"] == 99.0


def test_cli_bad_files_exit_2_with_message(tmp_path, capsys):
    bad_map = write(tmp_path, "broken.map", "type octile\nheight 2\nwidth 2\nmap\n..\n.\n")
    code = run_command(str(bad_map), str(DATA_DIR / "arena.map.scen"))
    err = capsys.readouterr().err
    assert code == 2
    assert "broken.map: line 6" in err and "Traceback" not in err

    code = run_command(str(DATA_DIR / "arena.map"), str(DATA_DIR / "empty-32-32-random-1.scen"))
    err = capsys.readouterr().err
    assert code == 2 and "32x32" in err and "49x49" in err

    code = run_command(str(tmp_path / "missing.map"), str(DATA_DIR / "arena.map.scen"))
    assert code == 2 and "missing.map" in capsys.readouterr().err


# --------------------------------------------------------------------------- bundled copies


def _sources_table() -> dict[str, tuple[int, str]]:
    """file -> (bytes, sha256) from the table in the bundled SOURCES.md."""
    text = (DATA_DIR / "SOURCES.md").read_text()
    rows = re.findall(
        r"^\| `([^`]+)` \| (\d+) \| [AB] \| `[^`]+` \| `([0-9a-f]{64})` \|$", text, re.M
    )
    return {name: (int(size), digest) for name, size, digest in rows}


def test_bundled_files_match_their_checksums():
    table = _sources_table()
    bundled = sorted(p.name for p in DATA_DIR.iterdir() if p.suffix in (".map", ".scen"))
    # every bundled file is listed, and every listed file is bundled
    assert sorted(table) == bundled
    assert len(bundled) == 18
    for name, (size, digest) in table.items():
        data = (DATA_DIR / name).read_bytes()
        assert len(data) == size, name
        assert hashlib.sha256(data).hexdigest() == digest, f"{name} differs from its source"


def test_bundled_names_resolve_to_their_map_and_scen():
    assert len(movingai_names()) == 9
    for map_name, (scen_name, height, width, _) in PAIRS.items():
        stem = map_name[: -len(".map")]
        assert movingai_path(stem).name == map_name
        assert movingai_scen_path(stem).name == scen_name
        assert resolve_movingai_map(stem) == DATA_DIR / map_name
        assert load_map(resolve_movingai_map(map_name)).shape == (height, width)


def test_unknown_bundled_name_lists_the_names(tmp_path):
    with pytest.raises(FileNotFoundError, match="den312d"):
        resolve_movingai_map("den313d")
    with pytest.raises(ValueError, match="bundled maps"):
        movingai_path("nope")
    # a file of that name wins over the bundled map
    own = write(tmp_path, "arena.map", "type octile\nheight 1\nwidth 1\nmap\n.\n")
    assert resolve_movingai_map(own) == own


def test_cli_takes_a_bundled_name_and_finds_its_scen(capsys):
    code = run_command("arena", "--method", "dijkstra", "--limit", "20", "--json")
    summary = json.loads(capsys.readouterr().out)
    assert code == 0
    assert summary["scenarios"] == 20 and summary["mismatches"] == 0
    assert summary["scen"].endswith("arena.map.scen")
