"""Planner speed: our numba Dijkstra/A* against ``scipy.sparse.csgraph.dijkstra`` (C).

For each grid (a 300x150 and a 600x600 cm layout at 1 cm cells, inflated by 10 cm, and the
MovingAI map Berlin_1_256) it prints:

* the full distance field (``distance_field``) against scipy's Dijkstra from the same cell
  on the same graph (8 moves, no corner cutting), and their ratio. scipy's graph build is
  timed and printed separately and is not part of its search time;
* a corner-to-corner single-pair query with A* and with Dijkstra: time and expansions;
* in a fresh process: the import time and the first call, once loading the compiled kernels
  from numba's on-disk cache and once compiling them into an empty cache directory.

Times are medians over ``--repeats`` runs. Run with ``dpf-gym bench planners`` or
``python benchmarks/planner_speed.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from dpf_gym import grid
from dpf_gym.planning import distance_field, shortest_path

_REPO_ROOT = Path(__file__).resolve().parents[2]
_DEFAULT_MOVINGAI_DIR = _REPO_ROOT.parent / "shared" / "benchmarks" / "movingai"
_INFLATE_CM = 10.0

# Representative static layouts (xmin, ymin, xmax, ymax) in cm.
_LAYOUT_300x150 = [(60, 0, 80, 90), (140, 60, 160, 150), (210, 20, 250, 60), (220, 100, 260, 120)]
_LAYOUT_600x600 = [
    (100, 0, 130, 400),
    (200, 200, 230, 600),
    (300, 50, 500, 80),
    (320, 150, 350, 450),
    (420, 250, 600, 280),
    (400, 380, 520, 410),
    (80, 480, 180, 510),
    (470, 480, 500, 560),
]


def octile_graph(free: np.ndarray) -> csr_matrix:
    """The 8-connected, no-corner-cutting move graph of ``free`` as a CSR matrix.

    Node ``r * n_cols + c`` for every cell (blocked cells are isolated nodes); built with
    numpy, one vectorised pass per move direction.
    """
    n_rows, n_cols = free.shape
    padded = np.pad(free, 1, constant_values=False)
    index = np.arange(n_rows * n_cols).reshape(n_rows, n_cols)
    sources, targets, weights = [], [], []
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr == 0 and dc == 0:
                continue

            def shifted(a: int, b: int) -> np.ndarray:
                return padded[1 + a : 1 + a + n_rows, 1 + b : 1 + b + n_cols]

            legal = free & shifted(dr, dc)
            if dr != 0 and dc != 0:
                legal &= shifted(dr, 0) & shifted(0, dc)
            rows, cols = np.nonzero(legal)
            sources.append(index[rows, cols])
            targets.append(index[rows + dr, cols + dc])
            weights.append(np.full(len(rows), np.sqrt(2.0) if dr and dc else 1.0))
    return csr_matrix(
        (np.concatenate(weights), (np.concatenate(sources), np.concatenate(targets))),
        shape=(n_rows * n_cols, n_rows * n_cols),
    )


def _nearest_free(free: np.ndarray, corner: tuple[int, int]) -> tuple[int, int]:
    rows, cols = np.nonzero(free)
    best = np.argmin(np.abs(rows - corner[0]) + np.abs(cols - corner[1]))
    return int(rows[best]), int(cols[best])


def _median_time(function: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _layout_grid(rects: list[tuple[float, float, float, float]], width: float, height: float):
    occupancy = grid.rasterize_rects(rects, width, height, 1.0)
    return ~grid.inflate(occupancy, _INFLATE_CM, 1.0)


def _grids(movingai_dir: Path) -> list[tuple[str, np.ndarray]]:
    grids = [
        ("300x150 cm @1 cm", _layout_grid(_LAYOUT_300x150, 300, 150)),
        ("600x600 cm @1 cm", _layout_grid(_LAYOUT_600x600, 600, 600)),
    ]
    berlin = movingai_dir / "Berlin_1_256.map"
    if berlin.is_file():
        from dpf_gym.maps.movingai import load_map

        grids.append(("Berlin_1_256", load_map(berlin)))
    else:
        print(f"(Berlin_1_256 skipped: {berlin} not found)")
    return grids


def measure_grid(free: np.ndarray, repeats: int) -> dict[str, float | int | str]:
    """Time one grid: field vs scipy, and corner-to-corner A* and Dijkstra."""
    n_rows, n_cols = free.shape
    start = _nearest_free(free, (0, 0))
    goal = _nearest_free(free, (n_rows - 1, n_cols - 1))
    distance_field(free, goal)  # compile / load outside the timing

    start_build = time.perf_counter()
    graph = octile_graph(free)
    build_s = time.perf_counter() - start_build
    goal_index = goal[0] * n_cols + goal[1]
    ours_s = _median_time(lambda: distance_field(free, goal), repeats)
    scipy_s = _median_time(lambda: dijkstra(graph, directed=True, indices=goal_index), repeats)

    ours = distance_field(free, goal)
    reference = dijkstra(graph, directed=True, indices=goal_index).reshape(free.shape)
    finite = np.isfinite(reference)
    if not (
        np.array_equal(finite, np.isfinite(ours)) and np.allclose(ours[finite], reference[finite])
    ):
        raise RuntimeError("distance_field disagrees with scipy's Dijkstra")

    record: dict[str, float | int | str] = {
        "shape": f"{n_rows}x{n_cols}",
        "free_cells": int(free.sum()),
        "edges": int(graph.nnz),
        "scipy_graph_build_s": build_s,
        "scipy_dijkstra_s": scipy_s,
        "distance_field_s": ours_s,
        "ratio_ours_over_scipy": ours_s / scipy_s,
        "query": f"{start} -> {goal}",
    }
    for method in ("astar", "dijkstra"):
        result = shortest_path(free, start, goal, method)
        record[f"{method}_s"] = _median_time(
            lambda method=method: shortest_path(free, start, goal, method), repeats
        )
        record[f"{method}_expanded"] = result.nodes_expanded
        record[f"{method}_cost"] = result.cost
    return record


_FRESH_PROCESS_CODE = """
import time
t0 = time.perf_counter()
from dpf_gym import grid
from dpf_gym.planning import distance_field, shortest_path
t1 = time.perf_counter()
occupancy = grid.rasterize_rects({rects!r}, 300, 150, 1.0)
free = ~grid.inflate(occupancy, {inflate!r}, 1.0)
t2 = time.perf_counter()
distance_field(free, (20, 280))
t3 = time.perf_counter()
shortest_path(free, (12, 12), (137, 287), "astar")
t4 = time.perf_counter()
print(t1 - t0, t3 - t2, t4 - t3)
"""


def fresh_process(cache_dir: str | None) -> dict[str, float]:
    """Import and first-call times in a new interpreter.

    ``cache_dir=None`` uses numba's normal cache (``__pycache__``, warm after this run's
    earlier calls); a path to an empty directory forces compilation.
    """
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(_REPO_ROOT), env.get("PYTHONPATH")]))
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    code = _FRESH_PROCESS_CODE.format(rects=_LAYOUT_300x150, inflate=_INFLATE_CM)
    start = time.perf_counter()
    output = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    ).stdout
    total = time.perf_counter() - start
    import_s, first_field_s, first_astar_s = (float(x) for x in output.split())
    return {
        "process_total_s": total,
        "import_s": import_s,
        "first_distance_field_s": first_field_s,
        "first_shortest_path_s": first_astar_s,
    }


def _print_records(records: list[tuple[str, dict]], fresh: dict[str, dict]) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    if not console.is_terminal:
        console.width = 120  # piped output: keep the tables unwrapped
    table = Table(title="distance_field vs scipy.sparse.csgraph.dijkstra (median)")
    for column in ("grid", "free", "edges", "scipy build", "scipy", "ours", "ours/scipy"):
        table.add_column(column, justify="right")
    for name, r in records:
        table.add_row(
            name,
            str(r["free_cells"]),
            str(r["edges"]),
            f"{r['scipy_graph_build_s'] * 1e3:.2f} ms",
            f"{r['scipy_dijkstra_s'] * 1e3:.2f} ms",
            f"{r['distance_field_s'] * 1e3:.2f} ms",
            f"{r['ratio_ours_over_scipy']:.2f}",
        )
    console.print(table)

    table = Table(title="corner-to-corner shortest_path (median)")
    for column in (
        "grid",
        "query",
        "A* time",
        "A* expanded",
        "Dijkstra time",
        "Dijkstra exp.",
        "cost",
    ):
        table.add_column(column, justify="right")
    for name, r in records:
        table.add_row(
            name,
            str(r["query"]),
            f"{r['astar_s'] * 1e3:.3f} ms",
            str(r["astar_expanded"]),
            f"{r['dijkstra_s'] * 1e3:.3f} ms",
            str(r["dijkstra_expanded"]),
            f"{r['astar_cost']:.3f}",
        )
    console.print(table)

    table = Table(title="fresh process (300x150 grid)")
    for column in ("numba cache", "import", "first distance_field", "first A*", "process total"):
        table.add_column(column, justify="right")
    for name, r in fresh.items():
        table.add_row(
            name,
            f"{r['import_s']:.3f} s",
            f"{r['first_distance_field_s']:.3f} s",
            f"{r['first_shortest_path_s']:.3f} s",
            f"{r['process_total_s']:.3f} s",
        )
    console.print(table)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; returns 0 (1 if our field disagreed with scipy's)."""
    parser = argparse.ArgumentParser(
        prog="dpf-gym bench planners", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--repeats", type=int, default=9, help="timed repeats per figure (median)")
    parser.add_argument(
        "--movingai-dir",
        type=Path,
        default=_DEFAULT_MOVINGAI_DIR,
        help="folder with Berlin_1_256.map",
    )
    parser.add_argument(
        "--no-subprocess", action="store_true", help="skip the fresh-process timings"
    )
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args(list(argv) if argv is not None else None)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")

    records = []
    try:
        for name, free in _grids(args.movingai_dir):
            records.append((name, measure_grid(free, args.repeats)))
    except RuntimeError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    fresh: dict[str, dict] = {}
    if not args.no_subprocess:
        fresh["warm (on-disk cache)"] = fresh_process(None)
        with tempfile.TemporaryDirectory() as empty_cache:
            fresh["cold (empty cache: compile)"] = fresh_process(empty_cache)
    if args.json:
        print(json.dumps({"grids": dict(records), "fresh_process": fresh}, indent=2))
    else:
        _print_records(records, fresh)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
