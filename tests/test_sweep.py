"""``dpf-gym sweep``: factors, cells, records with factor columns, resume, refusals, and the
same records on the local pool and on a local Ray."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import pytest

import dpf_gym  # noqa: F401
from dpf_gym.cli import main
from dpf_gym.config import EnvConfig
from dpf_gym.evaluation.backends import make_backend, run_jobs
from dpf_gym.evaluation.errors import EvaluationError
from dpf_gym.evaluation.factors import FactorError, cell_env_kwargs, resolve_factors
from dpf_gym.evaluation.plan import make_sweep_plan
from dpf_gym.evaluation.records import RECORD_FIELDS, TIMING_FIELDS

DYNAMIC = "dpf_gym/Dynamic600x600-v0"
RANDOM = "dpf_gym/Random-v0"
#: the cheapest agent: a 2 x 2 sweep of it runs in seconds
FAST = "astar"


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def _untimed(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in row.items() if k not in TIMING_FIELDS} for row in rows]


# -- factors ---------------------------------------------------------------------------------
def test_an_unknown_factor_lists_the_valid_ones(tmp_path, capsys):
    out = tmp_path / "sweep"
    args = ["sweep", "--env", DYNAMIC, "--factor", "n_movign=0,2", "--out", str(out)]
    assert main(args) == 2
    error = capsys.readouterr().err
    assert "unknown factor 'n_movign'" in error
    for name in ("n_moving", "speed_ratio", "crossing_phase", "max_speed_cm_s"):
        assert name in error
    assert set(EnvConfig.override_names()) <= set(error.replace(",", " ").split())
    assert not out.exists()  # refused before the results folder was made


@pytest.mark.parametrize(
    ("factor", "message"),
    [
        ("n_moving=0,two", "--factor n_moving: bad value 'two'"),
        ("speed_ratio=1,-0.5", "--factor speed_ratio: bad value '-0.5'"),
        ("crossing_phase=sideways", "crossing_phase=sideways"),
        ("max_speed_cm_s=0", "max_speed_cm_s=0.0"),
        ("n_moving=2,8", "use --env dpf_gym/Random-v0"),  # the preset has 7 bodies
        ("static_density=0.1", "Random-v0"),  # a random-world field on a preset
        ("n_moving", "expected NAME=V1,V2"),
    ],
)
def test_a_bad_value_names_its_factor(tmp_path, capsys, factor, message):
    out = tmp_path / "sweep"
    assert main(["sweep", "--env", DYNAMIC, "--factor", factor, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_a_factor_given_twice_is_refused():
    with pytest.raises(FactorError, match="twice"):
        resolve_factors(DYNAMIC, [("n_moving", ["0"]), ("n_moving", ["2"])])


def test_n_moving_on_a_preset_keeps_its_first_bodies():
    from dpf_gym.maps.presets import PRESETS

    bodies = PRESETS["dynamic_600x600"].world.moving_bodies
    kwargs = cell_env_kwargs(DYNAMIC, (("n_moving", 3),))
    assert kwargs == {"moving_bodies": bodies[:3]}
    assert cell_env_kwargs(RANDOM, (("n_moving", 12),)) == {"n_moving": 12}


@pytest.mark.parametrize("ratio", [0.5, 1.0, 1.5])
def test_speed_ratio_sets_the_bodies_mean_speed_over_the_robots(ratio):
    import gymnasium as gym

    for n_moving in (2, 7):
        cell = (("n_moving", n_moving), ("speed_ratio", ratio), ("max_speed_cm_s", 10.0))
        env = gym.make(DYNAMIC, **cell_env_kwargs(DYNAMIC, cell))
        config = env.unwrapped.config
        env.close()
        bodies = config.world.moving_bodies
        assert len(bodies) == n_moving
        if n_moving == 7:  # all the preset's bodies: their mean midpoint is r x robot speed
            mean_mid = sum(sum(b.speed_cm_s_range) / 2 for b in bodies) / len(bodies)
            assert mean_mid == pytest.approx(ratio * config.robot.max_speed_cm_s)
        # a body has the same speed in every n_moving cell of one ratio
        full = cell_env_kwargs(DYNAMIC, (("speed_ratio", ratio), ("max_speed_cm_s", 10.0)))
        assert bodies == full["moving_bodies"][:n_moving]
    low, high = cell_env_kwargs(RANDOM, (("speed_ratio", ratio),))["moving_speed_cm_s_range"]
    assert (low + high) / 2 == pytest.approx(ratio * 8.0) and high > low


# -- a whole sweep -----------------------------------------------------------------------------
def _sweep_args(out: Path, *extra: str) -> list[str]:
    return [
        "sweep",
        "--env",
        DYNAMIC,
        "--factor",
        "n_moving=0,3",
        "--factor",
        "speed_ratio=0.5,1.5",
        "--agents",
        f"{FAST},dijkstra",
        "--episodes",
        "2",
        "--workers",
        "1",
        "--out",
        str(out),
        "--quiet",
        *extra,
    ]


def test_a_sweep_writes_records_summary_report_and_figures(tmp_path):
    from PIL import Image

    out = tmp_path / "sweep"
    assert main(_sweep_args(out)) == 0
    rows = _rows(out / "records.csv")
    with open(out / "records.csv") as handle:
        header = handle.readline().strip().split(",")
    assert header == ["n_moving", "speed_ratio", *RECORD_FIELDS]
    assert len(rows) == 4 * 2 * 2  # cells x agents x episodes
    cells = list(dict.fromkeys((r["n_moving"], r["speed_ratio"]) for r in rows))
    assert cells == [("0", "0.5"), ("0", "1.5"), ("3", "0.5"), ("3", "1.5")]
    for cell in cells:  # every cell runs every agent on the same seeds
        seeds = {
            agent: [
                r["seed"]
                for r in rows
                if (r["n_moving"], r["speed_ratio"]) == cell and r["agent"] == agent
            ]
            for agent in (FAST, "dijkstra")
        }
        assert seeds[FAST] == seeds["dijkstra"] == ["1500000", "1500001"]
    # without moving bodies the speed ratio changes nothing
    by_cell = {
        c: [r for r in _untimed(rows) if (r["n_moving"], r["speed_ratio"]) == c] for c in cells
    }
    strip = lambda group: [{k: v for k, v in r.items() if k != "speed_ratio"} for r in group]  # noqa: E731
    assert strip(by_cell[("0", "0.5")]) == strip(by_cell[("0", "1.5")])
    summary = json.loads((out / "summary.json").read_text())
    assert [c["factors"] for c in summary["cells"]] == [
        {"n_moving": 0, "speed_ratio": 0.5},
        {"n_moving": 0, "speed_ratio": 1.5},
        {"n_moving": 3, "speed_ratio": 0.5},
        {"n_moving": 3, "speed_ratio": 1.5},
    ]
    entry = summary["cells"][2]["agents"][FAST]
    successes = sum(r["outcome"] == "success" for r in by_cell[("3", "0.5")] if r["agent"] == FAST)
    assert entry["counts"]["success"] == successes and entry["episodes"] == 2
    low, high = entry["rate_ci"]["success"]
    assert 0 <= low <= entry["rates"]["success"] <= high <= 1
    assert {"mean", "ci_low", "ci_high"} <= set(entry["metrics"]["travel_time_s"]["all"])
    assert "spl" in entry
    report = (out / "report.md").read_text()
    assert "Success per cell" in report and "speed_ratio" in report
    figures = summary["figures"]
    assert "success_vs_n_moving.png" in figures and "success_vs_speed_ratio.png" in figures
    assert "success_heatmap_n_moving_speed_ratio.png" in figures
    for name in figures:
        assert f"]({name})" in report
        with Image.open(out / name) as image:
            assert image.width > 200 and image.height > 150


def test_an_interrupted_sweep_resumes_and_another_configuration_is_refused(tmp_path, capsys):
    out = tmp_path / "sweep"
    args = _sweep_args(out, "--no-figures")
    assert main(args) == 0
    full = (out / "records.csv").read_text()
    lines = full.splitlines(keepends=True)
    (out / "records.csv").write_text("".join(lines[:6]) + lines[6][:20])  # 5 rows and a torn one
    capsys.readouterr()
    assert main(args) == 0
    assert "resuming" in capsys.readouterr().out
    resumed = (out / "records.csv").read_text()
    assert resumed.splitlines()[:6] == full.splitlines()[:6]  # kept rows were not rerun
    assert _untimed(_rows(out / "records.csv")) == _untimed(list(csv.DictReader(full.splitlines())))
    # other factor values: refused, nothing written
    other = [a if a != "n_moving=0,3" else "n_moving=0,2" for a in args]
    before = (out / "records.csv").read_bytes()
    assert main(other) == 2
    error = capsys.readouterr().err
    assert "another configuration" in error and "factors" in error
    assert (out / "records.csv").read_bytes() == before
    # a compare folder is not a sweep folder
    compare_out = tmp_path / "compare"
    compare_args = ["compare", "--env", DYNAMIC, "--agents", FAST, "--episodes", "1"]
    assert main([*compare_args, "--out", str(compare_out), "--quiet", "--no-figures"]) == 0
    assert main(_sweep_args(compare_out)) == 2
    assert "another configuration" in capsys.readouterr().err


# -- backends ------------------------------------------------------------------------------------
def test_ray_missing_fails_at_once_naming_the_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    out = tmp_path / "sweep"
    assert main([*_sweep_args(out), "--backend", "ray"]) == 2
    assert "dpf_gym[ray]" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize(
    ("address", "message"),
    [("nonsense", "--address 'nonsense' is not a Ray address"), ("127.0.0.1:1", "127.0.0.1:1")],
)
def test_a_bad_address_is_named(tmp_path, capsys, address, message):
    pytest.importorskip("ray")
    out = tmp_path / "sweep"
    assert main([*_sweep_args(out), "--backend", "ray", "--address", address]) == 2
    error = capsys.readouterr().err
    assert message in error
    assert not out.exists()
    with pytest.raises(EvaluationError, match="--backend ray"):
        make_backend("local", 2, address="auto")


def test_ray_gives_the_records_of_the_local_pool_and_resumes_a_local_run(tmp_path):
    """The ray extra is part of [all]; this machine's test suite runs it (local Ray, 2 CPUs)."""
    pytest.importorskip("ray")
    plan = make_sweep_plan(
        DYNAMIC,
        {"n_moving": [0, 2], "crossing_phase": ["shortest_path", "random"]},
        [FAST],
        episodes=3,
        note=lambda line: None,
    )
    jobs = plan.jobs()
    local_path = tmp_path / "local.csv"
    local = run_jobs(jobs, local_path, make_backend("local", 2), False, plan.extra_fields)
    # a local run stopped after 4 episodes (one row torn), resumed on Ray
    ray_path = tmp_path / "ray.csv"
    lines = local_path.read_text().splitlines(keepends=True)
    ray_path.write_text("".join(lines[:5]) + lines[5][:15])
    ray_backend = make_backend("ray", 2)
    ray_backend.chunk = 2  # several chunks even in this small sweep
    resumed = run_jobs(jobs, ray_path, ray_backend, False, plan.extra_fields)
    assert [r.without_timing() for r in resumed] == [r.without_timing() for r in local]
    assert resumed[:4] == local[:4]  # the kept rows, timings included
    assert _untimed(_rows(ray_path)) == _untimed(_rows(local_path))  # row for row


# -- one evaluation core ---------------------------------------------------------------------------
def _evaluation_imports() -> dict[str, set[str]]:
    """Module -> the dpf_gym.evaluation modules it imports (at the top or inside functions)."""
    import ast

    folder = Path(dpf_gym.__file__).parent / "evaluation"
    graph: dict[str, set[str]] = {}
    for path in sorted(folder.glob("*.py")):
        if path.stem == "__init__":
            continue
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                if node.module.startswith("dpf_gym.evaluation."):
                    found.add(node.module.split(".")[2])
                elif node.module == "dpf_gym.evaluation":
                    found.update(alias.name for alias in node.names)
        graph[path.stem] = found - {path.stem}
    return graph


def test_the_front_ends_are_imported_by_no_part():
    # compare and sweeps sit on top of the evaluation parts (import cycles: test_architecture)
    graph = _evaluation_imports()
    assert {"plan", "backends", "results", "sweeps", "compare"} <= set(graph)
    assert not any({"compare", "sweeps"} & imports for imports in graph.values())


def test_no_evaluation_module_imports_another_ones_private_names():
    import ast

    folder = Path(dpf_gym.__file__).parent
    offenders = []
    users = [*(folder / "evaluation").glob("*.py"), *(folder / "commands").glob("*.py")]
    for path in sorted(users):
        for node in ast.walk(ast.parse(path.read_text())):
            module = node.module or "" if isinstance(node, ast.ImportFrom) else ""
            if module.startswith("dpf_gym.evaluation") or module.startswith("dpf_gym.commands"):
                offenders += [
                    f"{path.relative_to(folder)}: {node.module}.{alias.name}"
                    for alias in node.names
                    if alias.name.startswith("_") and alias.name != "__version__"
                ]
    assert not offenders, offenders


def test_the_python_function_runs_a_sweep(tmp_path):
    from rich.console import Console

    from dpf_gym.evaluation import sweep

    result = sweep(
        DYNAMIC,
        {"n_moving": [0, 1]},
        agents=[FAST],
        episodes=1,
        out_dir=tmp_path / "sweep",
        progress=False,
        figures=False,
        console=Console(quiet=True),
    )
    assert [cell["factors"] for cell in result.cells] == [{"n_moving": 0}, {"n_moving": 1}]
    assert [r.seed for r in result.records] == [1_500_000, 1_500_000]
    assert result.backend == "local" and (tmp_path / "sweep" / "report.md").exists()
