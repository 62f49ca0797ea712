"""``dpf-gym movingai MAP [SCEN]``: check our search against a MovingAI scenario file.

MAP is a path or a bundled map name (``den312d``); SCEN defaults to the bundled map's own.

Runs every scenario (or the first ``--limit``), compares each cost with the file's optimal
length (tolerance :data:`dpf_gym.maps.movingai.LENGTH_REL_TOL`), prints the mismatches, the
total expansions and the time. Exit status: 0 all match, 1 any mismatch, 2 bad input (a
malformed or unreadable file, a ``.scen`` with no scenarios, one written for another map
(by name, unless ``--ignore-map-name``) or a scenario that does not fit the map).
``--json`` output is strict JSON: an unreachable cost is ``null``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dpf_gym.maps.bundled import movingai_scen_path, resolve_movingai_map
from dpf_gym.maps.movingai import Scenario, length_matches, load_map, load_scenarios
from dpf_gym.planning import METHODS, shortest_path

HELP = "check A*/Dijkstra against a MovingAI .map/.scen pair (optimal lengths)"


@dataclass(frozen=True)
class ScenarioOutcome:
    """One scenario solved: what the file says and what the search found."""

    index: int
    scenario: Scenario
    cost: float
    nodes_expanded: int
    time_s: float

    @property
    def matches(self) -> bool:
        return length_matches(self.cost, self.scenario.optimal_length)


def check_sizes(free: np.ndarray, scenarios: Sequence[Scenario]) -> None:
    """Raise ValueError if a scenario declares another map size than ``free``'s."""
    height, width = free.shape
    for index, scenario in enumerate(scenarios):
        if (scenario.width, scenario.height) != (width, height):
            raise ValueError(
                f"scenario {index} (bucket {scenario.bucket}) declares a "
                f"{scenario.width}x{scenario.height} map (width x height) but the map is "
                f"{width}x{height}"
            )


def check_fits(free: np.ndarray, scenarios: Sequence[Scenario]) -> None:
    """Raise ValueError if a scenario does not belong to the map (size, blocked endpoint)."""
    check_sizes(free, scenarios)
    check_endpoints(free, scenarios)


def check_endpoints(free: np.ndarray, scenarios: Sequence[Scenario]) -> None:
    """Raise ValueError if a scenario's start or goal is a blocked cell of ``free``."""
    for index, scenario in enumerate(scenarios):
        for name, (row, col) in (("start", scenario.start), ("goal", scenario.goal)):
            if not free[row, col]:
                raise ValueError(
                    f"scenario {index} (bucket {scenario.bucket}): {name} (x={col}, y={row}) "
                    "is a blocked map cell"
                )


def check_map_name(map_path: Path, scenarios: Sequence[Scenario]) -> None:
    """Raise ValueError if a scenario names another map file than ``map_path``.

    Compares file names only (scenario files often write ``maps/dao/arena.map``), so a
    ``.scen`` written for another map of the same size is refused instead of reporting its
    lengths as the planner's mismatches.
    """
    for index, scenario in enumerate(scenarios):
        named = scenario.map_name.replace("\\", "/").rsplit("/", 1)[-1]
        if named != map_path.name:
            raise ValueError(
                f"scenario {index} (bucket {scenario.bucket}) was written for map {named!r}, "
                f"not {map_path.name!r}; give the .scen of that map (or pass "
                "--ignore-map-name if the map file was renamed)"
            )


def _json_number(value: float) -> float | None:
    """JSON has no Infinity or NaN: an unreachable cost is written as null."""
    return value if math.isfinite(value) else None


def solve_scenarios(
    free: np.ndarray, scenarios: Sequence[Scenario], method: str = "astar"
) -> list[ScenarioOutcome]:
    """Solve each scenario on ``free`` with ``method``; raises ValueError if one does not fit."""
    check_fits(free, scenarios)
    # load (or compile) the kernel before timing, so time_s is search time only
    shortest_path(np.ones((1, 1), dtype=bool), (0, 0), (0, 0), method)
    outcomes = []
    for index, scenario in enumerate(scenarios):
        start = time.perf_counter()
        result = shortest_path(free, scenario.start, scenario.goal, method)
        elapsed = time.perf_counter() - start
        outcomes.append(
            ScenarioOutcome(index, scenario, result.cost, result.nodes_expanded, elapsed)
        )
    return outcomes


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "map", help="MovingAI .map file, or a bundled map's name (den312d, arena, ...)"
    )
    parser.add_argument(
        "scen",
        type=Path,
        nargs="?",
        default=None,
        help="MovingAI .scen file for that map (default: the bundled map's own .scen)",
    )
    parser.add_argument("--method", choices=METHODS, default="astar", help="search method")
    parser.add_argument(
        "--limit", type=int, default=None, help="only the first N scenarios (N >= 1)"
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help="print a JSON summary (strict JSON: an unreachable cost is null)",
    )
    parser.add_argument(
        "--ignore-map-name",
        action="store_true",
        help="accept a .scen whose map name differs from the map file's name",
    )


def _mismatch_record(outcome: ScenarioOutcome) -> dict[str, object]:
    scenario = outcome.scenario
    return {
        "index": outcome.index,
        "bucket": scenario.bucket,
        "start_xy": [scenario.start[1], scenario.start[0]],
        "goal_xy": [scenario.goal[1], scenario.goal[0]],
        "expected": _json_number(scenario.optimal_length),
        "computed": _json_number(outcome.cost),
    }


def run(args: argparse.Namespace) -> int:
    if args.limit is not None and args.limit < 1:
        print(f"dpf-gym movingai: error: --limit must be >= 1, got {args.limit}", file=sys.stderr)
        return 2
    try:
        args.map = resolve_movingai_map(args.map)
        if args.scen is None:
            args.scen = movingai_scen_path(args.map.stem)
        free = load_map(args.map)
        scenarios = load_scenarios(args.scen)
        if not scenarios:
            raise ValueError(f"{args.scen} holds no scenarios (only its header); nothing to check")
        scenarios = scenarios[: args.limit]
        # size, then name, then cells: a .scen of another map of the same size fails the
        # cell check too, but its name says why
        check_sizes(free, scenarios)
        if not args.ignore_map_name:
            check_map_name(Path(args.map), scenarios)
        check_endpoints(free, scenarios)
        outcomes = solve_scenarios(free, scenarios, args.method)
    except (OSError, ValueError) as error:
        print(f"dpf-gym movingai: error: {error}", file=sys.stderr)
        return 2
    mismatches = [outcome for outcome in outcomes if not outcome.matches]
    summary = {
        "map": str(args.map),
        "scen": str(args.scen),
        "method": args.method,
        "scenarios": len(outcomes),
        "mismatches": len(mismatches),
        "nodes_expanded": sum(outcome.nodes_expanded for outcome in outcomes),
        "search_time_s": sum(outcome.time_s for outcome in outcomes),
    }
    if args.json:
        summary["mismatch_list"] = [_mismatch_record(outcome) for outcome in mismatches]
        print(json.dumps(summary, indent=2, allow_nan=False))
        return 1 if mismatches else 0

    from rich.console import Console
    from rich.table import Table

    console = Console()
    if mismatches:
        table = Table(title=f"{len(mismatches)} mismatches")
        for column in ("#", "bucket", "start (x,y)", "goal (x,y)", "expected", "computed"):
            table.add_column(column, justify="right")
        for outcome in mismatches:
            record = _mismatch_record(outcome)
            table.add_row(
                str(record["index"]),
                str(record["bucket"]),
                str(tuple(record["start_xy"])),
                str(tuple(record["goal_xy"])),
                f"{outcome.scenario.optimal_length:.8f}",
                f"{outcome.cost:.8f}",
            )
        console.print(table)
    console.print(
        f"{args.method}: {summary['scenarios']} scenarios on {args.map.name} "
        f"{free.shape[1]}x{free.shape[0]}, {summary['mismatches']} mismatches, "
        f"{summary['nodes_expanded']} nodes expanded, "
        f"{summary['search_time_s']:.3f} s searching"
    )
    return 1 if mismatches else 0
