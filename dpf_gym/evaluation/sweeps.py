"""``dpf-gym sweep``: difficulty curves over scenario factors, on a local pool or on Ray.

A thin front end over the evaluation parts, as :mod:`~dpf_gym.evaluation.compare` is:
:func:`~dpf_gym.evaluation.plan.make_sweep_plan` checks the env id, factors and agents,
:mod:`~dpf_gym.evaluation.backends` runs every (cell, agent, seed) on the chosen backend into
``records.csv`` (the factor values lead each row), :mod:`~dpf_gym.evaluation.results` keeps
the folder (``config.json``, resume, refusal of another configuration), then
:func:`summarize_sweep` (per cell and agent: outcome rates with Wilson intervals, metric
means with bootstrap intervals, SPL), :mod:`~dpf_gym.evaluation.sweep_report` and
:mod:`~dpf_gym.evaluation.plots` report it.

The module is ``sweeps`` (plural) so that ``dpf_gym.evaluation.sweep`` stays the function.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dpf_gym.evaluation.backends import make_backend, run_jobs
from dpf_gym.evaluation.factors import Cell
from dpf_gym.evaluation.plan import (
    DEFAULT_SPLIT,
    DEFAULT_SWEEP_EPISODES,
    Job,
    SweepPlan,
    make_sweep_plan,
)
from dpf_gym.evaluation.records import EpisodeRecord, write_rows
from dpf_gym.evaluation.results import (
    RECORDS_NAME,
    jsonable,
    prepare_out_dir,
    run_files,
)

__all__ = [
    "SweepResult",
    "join_oracle_per_cell",
    "make_sweep_figures",
    "run_sweep",
    "summarize_sweep",
    "sweep",
]


@dataclass
class SweepResult:
    """What :func:`run_sweep` produced."""

    plan: SweepPlan
    records: list[EpisodeRecord]
    #: ``cells[i]``: ``{"factors": {name: value}, "agents": {agent: statistics}}``
    cells: list[dict[str, Any]]
    files: dict[str, Path]
    timings_s: dict[str, float]
    backend: str
    workers: int


def join_oracle_per_cell(
    jobs: Sequence[Job], records: Sequence[EpisodeRecord]
) -> list[EpisodeRecord]:
    """:func:`~dpf_gym.evaluation.oracle_join.join_oracle` within each cell (an oracle's
    record says nothing of another cell's world); records stay in job order."""
    from dpf_gym.evaluation.oracle_join import join_oracle

    by_cell: dict[Cell, list[int]] = {}
    for index, job in enumerate(jobs):
        by_cell.setdefault(job.cell, []).append(index)
    joined = list(records)
    for indices in by_cell.values():
        for index, record in zip(indices, join_oracle([records[i] for i in indices]), strict=True):
            joined[index] = record
    return joined


def summarize_sweep(
    plan: SweepPlan, records: Sequence[EpisodeRecord], seed: int = 0
) -> list[dict[str, Any]]:
    """Statistics per cell and agent, in the plan's cell order.

    ``records`` are in :meth:`SweepPlan.jobs` order. Each agent's entry is
    :func:`dpf_gym.evaluation.stats.summarize`'s: ``rates`` and ``rate_ci`` (Wilson 95%),
    ``spl``, ``metrics[name]["all" | "success"]`` with ``mean``, ``ci_low``, ``ci_high``
    (percentile bootstrap of the mean).
    """
    from dpf_gym.evaluation.stats import summarize

    jobs = plan.jobs()
    if len(jobs) != len(records):
        raise ValueError(f"expected {len(jobs)} records (one per job), got {len(records)}")
    by_cell: dict[Cell, list[EpisodeRecord]] = {}
    for job, record in zip(jobs, records, strict=True):
        by_cell.setdefault(job.cell, []).append(record)
    cells = []
    for cell in plan.cells():
        stats = summarize(by_cell.get(cell, []), seed=seed).get(plan.env_id, {})
        cells.append({"factors": dict(cell), "agents": stats})
    return cells


def make_sweep_figures(
    plan: SweepPlan, cells: Sequence[Mapping[str, Any]], out_dir: Path
) -> list[tuple[str, str]]:
    """Success versus each factor (Wilson bands, a panel per agent) and, with two factors or
    more, a success heat map of the first two (a panel per agent); returns
    ``[(file name, caption)]``."""
    from dpf_gym.evaluation import plots

    figures = []
    names = plan.factor_names
    for name in names:
        series = next((other for other in names if other != name), None)
        file_name = f"success_vs_{name}.png"
        plots.plot_success_vs_factor(cells, plan.agents, name, series, out_dir / file_name)
        pooled = [other for other in names if other not in (name, series)]
        caption = f"Success rate versus {name}" + (f", a line per {series}" if series else "")
        caption += (f", pooled over {', '.join(pooled)}" if pooled else "") + " (Wilson 95% bands)"
        figures.append((file_name, caption))
    if len(names) >= 2:
        file_name = f"success_heatmap_{names[0]}_{names[1]}.png"
        plots.plot_success_heatmap(cells, plan.agents, names[0], names[1], out_dir / file_name)
        figures.append((file_name, f"Success rate per agent over {names[0]} x {names[1]}"))
    return figures


def run_sweep(
    plan: SweepPlan,
    out_dir: str | os.PathLike = "sweep",
    backend: str = "local",
    workers: int = 1,
    address: str | None = None,
    progress: bool = True,
    figures: bool = True,
    console: Any = None,
) -> SweepResult:
    """Run a planned sweep into ``out_dir`` and report it.

    Resumes ``out_dir`` if it holds an interrupted run of the same plan (on any backend),
    writes ``records.csv``, ``config.json``, ``summary.json``, ``report.md`` and the figures,
    and prints the success table to ``console`` (a rich Console; None for stdout).

    Raises:
        EvaluationError: a bad backend, worker count or address, Ray not installed, or
            ``out_dir`` holds another run (all before any episode runs).
        SweepInterrupted, RuntimeError: see :func:`~dpf_gym.evaluation.backends.run_jobs`.
    """
    from rich.console import Console

    from dpf_gym.evaluation import sweep_report

    runner = make_backend(backend, workers, address)
    console = console or Console()
    out_dir = Path(out_dir)
    started = time.perf_counter()
    done_before = prepare_out_dir(out_dir, plan)
    jobs = plan.jobs()
    if done_before:
        console.print(
            f"resuming {out_dir}: {done_before} of {len(jobs)} episodes already done",
            soft_wrap=True,
        )
    records = run_jobs(
        jobs,
        out_dir / RECORDS_NAME,
        runner,
        progress=progress,
        extra_fields=plan.extra_fields,
        what="sweep",
    )
    records = join_oracle_per_cell(jobs, records)
    write_rows(
        out_dir / RECORDS_NAME,
        ((job.extra, record) for job, record in zip(jobs, records, strict=True)),
        plan.extra_fields,
    )
    timings = {"sweep": time.perf_counter() - started}
    cells = summarize_sweep(plan, records, seed=plan.seed)
    figure_list: list[tuple[str, str]] = []
    if figures:
        figures_started = time.perf_counter()
        figure_list = make_sweep_figures(plan, cells, out_dir)
        timings["figures"] = time.perf_counter() - figures_started
    timings["total"] = time.perf_counter() - started
    run_facts = {
        "backend": runner.name,
        "workers": runner.workers,
        "address": address,
        "episodes_resumed": done_before,
        "wall_time_s": timings,
    }
    files = _write_summary_and_report(plan, out_dir, cells, figure_list, run_facts)
    result = SweepResult(plan, records, cells, files, timings, runner.name, runner.workers)
    console.print(sweep_report.success_table(plan, cells).to_rich())
    console.print(
        f"{len(records)} episodes ({done_before} resumed), --backend {runner.name} "
        f"--workers {runner.workers}: "
        + ", ".join(f"{k} {v:.1f} s" for k, v in timings.items())
        + f". Results in {out_dir}/ (report.md, records.csv, summary.json)",
        highlight=False,
        soft_wrap=True,  # one line whatever the width: status lines are grepped in logs
    )
    return result


def _write_summary_and_report(
    plan: SweepPlan,
    out_dir: Path,
    cells: list[dict[str, Any]],
    figure_list: list[tuple[str, str]],
    run_facts: dict[str, Any],
) -> dict[str, Path]:
    """Write ``summary.json`` and ``report.md``; returns every file of the run by name."""
    from dpf_gym.evaluation import sweep_report

    files = run_files(out_dir, [name for name, _ in figure_list])
    payload = {
        "config": plan.to_json(),
        "skipped": plan.skipped,
        **run_facts,
        "figures": [name for name, _ in figure_list],
        "cells": cells,
    }
    files["summary"].write_text(json.dumps(jsonable(payload), indent=2) + "\n")
    files["report"].write_text(
        sweep_report.render_sweep_markdown(plan, cells, figure_list, run_facts)
    )
    return files


def sweep(
    env_id: str,
    factors: Mapping[str, Sequence[Any]] | Iterable[tuple[str, Sequence[Any]]],
    agents: Sequence[str] | None = None,
    episodes: int = DEFAULT_SWEEP_EPISODES,
    out_dir: str | os.PathLike = "sweep",
    split: str = DEFAULT_SPLIT,
    seed: int = 0,
    backend: str = "local",
    workers: int = 1,
    address: str | None = None,
    progress: bool = True,
    figures: bool = True,
    console: Any = None,
    note: Callable[[str], None] | None = None,
) -> SweepResult:
    """Plan and run a sweep (``dpf-gym sweep`` in Python).

    Example::

        from dpf_gym.evaluation import sweep

        result = sweep(
            "dpf_gym/Dynamic600x600-v0",
            {"n_moving": [0, 2, 4, 7], "speed_ratio": [0.5, 1.0, 1.5]},
            agents=["dpf", "astar"],
            episodes=10,
            out_dir="sweep_dynamic",
            workers=2,
        )

    See :func:`~dpf_gym.evaluation.plan.make_sweep_plan` for the arguments of the plan and
    :func:`run_sweep` for the rest. With ``workers > 1`` on the local backend the episodes
    run in spawned processes: guard a script's entry point with
    ``if __name__ == "__main__":``.
    """
    make_backend(backend, workers, address)  # a missing Ray or a bad address: before planning
    plan = make_sweep_plan(env_id, factors, agents, episodes, seed, split, note=note)
    return run_sweep(plan, out_dir, backend, workers, address, progress, figures, console)
