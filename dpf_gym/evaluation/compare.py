"""``dpf-gym compare``: every agent on every env id over the same seeds, resumable, parallel.

A thin front end over the evaluation parts: :mod:`~dpf_gym.evaluation.plan` decides what
runs (:func:`make_plan`: names checked, episodes per env, the agents that can run on each
env), :mod:`~dpf_gym.evaluation.backends` runs it into ``records.csv`` (one flushed line per
finished episode), :mod:`~dpf_gym.evaluation.results` keeps the folder (``config.json``,
resume, refusal of another configuration), then :mod:`~dpf_gym.evaluation.stats`,
:mod:`~dpf_gym.evaluation.report` and :mod:`~dpf_gym.evaluation.plots` report it.
:func:`run_compare` does the whole ``dpf-gym compare``.

Fairness: every agent of an env meets the same seeds (by default the first ones of the
``test`` split, :mod:`dpf_gym.seeds`), so the same start/goal jitter and the same
moving-body draws. Agents are named by specs (``dpf``, ``dpf:switching=false``); on an env
with moving bodies the default agent list adds the ablations of :data:`ABLATIONS`. Records are identical whatever the number
of worker processes (timing columns aside), because an episode depends only on its env id,
agent and seed.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dpf_gym.evaluation import backends
from dpf_gym.evaluation.backends import run_job
from dpf_gym.evaluation.env_specs import env_slug, file_slug
from dpf_gym.evaluation.errors import CompareError, SweepInterrupted
from dpf_gym.evaluation.plan import (
    ABLATIONS,
    AGENT_ORDER,
    DEFAULT_EPISODES,
    DEFAULT_SPLIT,
    FORMAT_VERSION,
    PAPER_EPISODES,
    ComparePlan,
    Job,
    agent_params_for,
    make_plan,
    registered_agents,
    resolve_agents,
    resolve_env_id,
    valid_env_ids,
)
from dpf_gym.evaluation.records import EpisodeRecord, write_records
from dpf_gym.evaluation.results import (
    CONFIG_NAME,
    RECORDS_NAME,
    jsonable,
    prepare_out_dir,
    run_files,
)

__all__ = [
    "ABLATIONS",
    "AGENT_ORDER",
    "CONFIG_NAME",
    "CompareError",
    "ComparePlan",
    "CompareResult",
    "DEFAULT_EPISODES",
    "DEFAULT_SPLIT",
    "FORMAT_VERSION",
    "Job",
    "PAPER_EPISODES",
    "RECORDS_NAME",
    "SweepInterrupted",
    "agent_params_for",
    "env_facts",
    "make_figures",
    "make_plan",
    "prepare_out_dir",
    "registered_agents",
    "resolve_agents",
    "resolve_env_id",
    "run_compare",
    "run_job",
    "sweep",
    "valid_env_ids",
]


def sweep(
    jobs: Sequence[Job],
    records_path: str | os.PathLike,
    workers: int = 1,
    progress: bool = True,
) -> list[EpisodeRecord]:
    """Run a comparison's jobs on the local backend into ``records_path`` (resumable).

    :func:`dpf_gym.evaluation.backends.run_jobs` on ``workers`` local processes; with one
    worker the episodes run here through this module's :func:`run_job`.

    Raises:
        CompareError: ``workers < 1``, or the file holds episodes of another comparison.
        SweepInterrupted: on Ctrl-C; the finished episodes stay in the file.
        RuntimeError: an episode failed (names the agent, env and seed).
    """
    backend = backends.make_backend("local", workers, runner=_run_job_here)
    return backends.run_jobs(jobs, records_path, backend, progress=progress)


def _run_job_here(job: Job) -> EpisodeRecord:
    # looked up at call time, so that a test may wrap this module's run_job
    return run_job(job)


# -- the whole comparison ---------------------------------------------------------------------
@dataclass
class CompareResult:
    """What :func:`run_compare` produced."""

    plan: ComparePlan
    records: list[EpisodeRecord]
    summary: dict[str, Any]
    notes: dict[str, list[str]]
    files: dict[str, Path]
    timings_s: dict[str, float]
    paired: dict[str, Any] = field(default_factory=dict)


def env_facts(env_id: str, seed: int) -> dict[str, Any]:
    """Facts the report quotes about an env (id or spec): speed, grid, shortest path at
    ``seed``."""
    import numpy as np

    from dpf_gym.evaluation.env_specs import make_env
    from dpf_gym.grid import cm_to_cell
    from dpf_gym.planning import shortest_path

    env = make_env(env_id)
    try:
        _, info = env.reset(seed=seed)
        prior = info["map_prior"]
        free = ~np.asarray(prior["inflated"], dtype=bool)
        start = tuple(int(v) for v in cm_to_cell(info["start_cm"], prior))
        goal = tuple(int(v) for v in cm_to_cell(info["goal_cm"], prior))
        result = shortest_path(free, start, goal, "astar")
        config = env.unwrapped.config
        return {
            "max_speed_cm_s": float(config.robot.max_speed_cm_s),
            "control_dt_s": float(config.episode.control_dt_s),
            "resolution_cm": float(prior["resolution_cm"]),
            "free_cells": int(free.sum()),
            "shortest_cm": float(result.cost * prior["resolution_cm"]) if result.found else None,
            "n_moving_bodies": len(config.world.moving_bodies),
        }
    finally:
        env.close()


def _figure_targets(plan: ComparePlan) -> tuple[str, str, str | None]:
    """(static env, dynamic env, showcase agent on the dynamic env) for the figures."""
    from dpf_gym.evaluation.report import DYNAMIC_ENV, STATIC_ENV

    static_env = STATIC_ENV if STATIC_ENV in plan.env_ids else plan.env_ids[0]
    dynamic_env = DYNAMIC_ENV if DYNAMIC_ENV in plan.env_ids else plan.env_ids[-1]
    agents = plan.agents_by_env[dynamic_env]
    showcase = "dpf" if "dpf" in agents else (agents[0] if agents else None)
    return static_env, dynamic_env, showcase


def make_figures(
    plan: ComparePlan,
    records: Sequence[EpisodeRecord],
    out_dir: Path,
    gif_frames: int = 75,
) -> tuple[list[tuple[str, str]], list[str]]:
    """Write every figure into ``out_dir``; returns ``[(file name, caption)]`` and warnings.

    Traced episodes use the plan's first seed, so they replay episodes of ``records.csv``;
    a replay that differs from its record is reported as a warning (non-determinism).
    """
    from dpf_gym.evaluation import plots

    by_key = {r.key: r for r in records}
    figures: list[tuple[str, str]] = []
    warnings: list[str] = []
    seed = plan.first_seed

    def check(trace) -> None:
        stored = by_key.get(trace.record.key)
        if stored is not None and stored.without_timing() != trace.record.without_timing():
            warnings.append(
                f"replaying {trace.record.agent} on {trace.record.env_id} seed {seed} for a "
                "figure gave another episode than records.csv: the agent or env is not "
                "deterministic"
            )

    static_env, dynamic_env, showcase = _figure_targets(plan)
    figures += _static_figures(plan, static_env, seed, check, out_dir)
    if showcase is not None:
        figures += _showcase_figures(
            dynamic_env,
            showcase,
            seed,
            by_key.get((dynamic_env, showcase, seed)),
            check,
            out_dir,
            gif_frames,
        )
    for env_id in plan.env_ids:
        if not plan.agents_by_env[env_id]:
            continue
        name = f"metrics_{env_slug(env_id)}.png"
        plots.plot_metric_boxes(records, env_id, out_dir / name)
        figures.append((name, f"Metrics per agent on {env_id}"))
    return figures, warnings


def _static_figures(
    plan: ComparePlan,
    static_env: str,
    seed: int,
    check: Callable[[Any], None],
    out_dir: Path,
) -> list[tuple[str, str]]:
    """Fig. 7 (every agent's paths on the static env) and Fig. 4 (its potential field)."""
    from dpf_gym.evaluation import plots
    from dpf_gym.evaluation.trace import trace_episode

    figures: list[tuple[str, str]] = []
    static_slug = env_slug(static_env)
    traces = {}
    for agent in plan.agents_by_env[static_env]:
        traces[agent] = trace_episode(
            static_env, agent, seed, agent_params=agent_params_for(agent, static_env)
        )
        check(traces[agent])
    if traces:
        name = f"fig7_paths_{static_slug}.png"
        plots.plot_static_paths(traces, out_dir / name, static_env)
        figures.append(
            (name, f"Fig. 7: planned and executed paths of every agent, {static_env}, seed {seed}")
        )
        first = next(iter(traces.values()))
        name = f"fig4_potential_{static_slug}.png"
        plots.plot_potential_surface(first.map_prior, first.goal_cm, out_dir / name)
        figures.append(
            (name, f"Fig. 4: potential field of the static map of {static_env} (2-D and 3-D)")
        )
    return figures


def _showcase_figures(
    dynamic_env: str,
    showcase: str,
    seed: int,
    stored: EpisodeRecord | None,
    check: Callable[[Any], None],
    out_dir: Path,
    gif_frames: int,
) -> list[tuple[str, str]]:
    """Fig. 5 (heat map), Fig. 8 (snapshots) and an animation of one showcase episode on the
    dynamic env; ``stored`` is its record, whose step count sets the animation's stride."""
    import math

    from dpf_gym.evaluation import plots
    from dpf_gym.evaluation.animation import save_gif
    from dpf_gym.evaluation.trace import trace_episode

    figures: list[tuple[str, str]] = []
    dynamic_slug = env_slug(dynamic_env)
    steps = stored.steps if stored is not None else 1000
    every = max(1, math.ceil(steps / gif_frames))
    trace = trace_episode(
        dynamic_env,
        showcase,
        seed,
        agent_params=agent_params_for(showcase, dynamic_env),
        frame_every=every,
    )
    check(trace)
    name = f"fig5_heatmap_{dynamic_slug}.png"
    plots.plot_potential_heatmap(trace, out_dir / name)
    figures.append(
        (name, f"Fig. 5: potential heat map with the perceived moving obstacles, {dynamic_env}")
    )
    name = f"fig8_snapshots_{file_slug(showcase)}_{dynamic_slug}.png"
    plots.plot_snapshots(trace, out_dir / name)
    figures.append((name, f"Fig. 8: snapshots of {showcase} on {dynamic_env}, seed {seed}"))
    name = f"episode_{file_slug(showcase)}_{dynamic_slug}.gif"
    save_gif(trace.frames, out_dir / name, max_frames=gif_frames)
    figures.append((name, f"One {showcase} episode on {dynamic_env}, seed {seed} (animated)"))
    return figures


def run_compare(
    plan: ComparePlan,
    out_dir: str | os.PathLike = "results",
    workers: int = 1,
    progress: bool = True,
    figures: bool = True,
    console: Any = None,
) -> CompareResult:
    """Run a planned comparison into ``out_dir`` and report it.

    Resumes ``out_dir`` if it holds an interrupted run of the same plan, writes
    ``records.csv``, ``config.json``, ``summary.json``, ``report.md`` and the figures, and
    prints the tables (paper beside ours) to ``console`` (a rich Console; None for stdout).

    Raises:
        CompareError: ``out_dir`` holds another comparison, or ``workers < 1``.
        SweepInterrupted, RuntimeError: see :func:`sweep`.
    """
    import time

    from rich.console import Console

    from dpf_gym.evaluation import oracle_join, report
    from dpf_gym.evaluation.stats import paired_comparisons, summarize

    if workers < 1:
        raise CompareError(f"--workers must be >= 1, got {workers}")
    workers = backends.local_workers(workers)  # what runs is what summary.json records
    console = console or Console()
    out_dir = Path(out_dir)
    started = time.perf_counter()
    done_before = prepare_out_dir(out_dir, plan)
    total = len(plan.jobs())
    if done_before:
        console.print(
            f"resuming {out_dir}: {done_before} of {total} episodes already done", soft_wrap=True
        )
    records = sweep(plan.jobs(), out_dir / RECORDS_NAME, workers=workers, progress=progress)
    records = oracle_join.join_oracle(records)  # oracle_solvable, oracle_travel_time_s
    write_records(out_dir / RECORDS_NAME, records)
    timings = {"sweep": time.perf_counter() - started}
    if done_before:
        console.print(
            f"{total - done_before} episodes run now, {done_before} resumed: the sweep time "
            "covers only the episodes run now",
            soft_wrap=True,
        )
    summary = summarize(records, seed=plan.seed)
    paired = paired_comparisons(records, reference="dpf", seed=plan.seed)
    facts = {env_id: env_facts(env_id, plan.first_seed) for env_id in plan.env_ids}
    notes = report.difference_notes(summary, facts)
    figure_list: list[tuple[str, str]] = []
    warnings: list[str] = []
    if figures:
        figures_started = time.perf_counter()
        figure_list, warnings = make_figures(plan, records, out_dir)
        timings["figures"] = time.perf_counter() - figures_started
    timings["total"] = time.perf_counter() - started
    files = _write_summary_and_report(
        plan,
        out_dir,
        records,
        summary,
        paired,
        facts,
        notes,
        figure_list,
        warnings,
        timings,
        workers,
        done_before,
    )
    result = CompareResult(plan, records, summary, notes, files, timings, paired)
    print_report(result, console, workers)
    for warning in warnings:
        console.print(f"[yellow]warning:[/] {warning}")
    return result


def _write_summary_and_report(
    plan: ComparePlan,
    out_dir: Path,
    records: Sequence[EpisodeRecord],
    summary: dict[str, Any],
    paired: dict[str, Any],
    facts: dict[str, dict[str, Any]],
    notes: dict[str, list[str]],
    figure_list: list[tuple[str, str]],
    warnings: list[str],
    timings: dict[str, float],
    workers: int,
    done_before: int,
) -> dict[str, Path]:
    """Write ``summary.json`` and ``report.md``; returns every file of the run by name."""
    from dpf_gym.evaluation import oracle_join, report

    files = run_files(out_dir, [name for name, _ in figure_list])
    payload = {
        "config": plan.to_json(),
        "skipped": plan.skipped,
        "workers": workers,
        "episodes_resumed": done_before,
        "wall_time_s": timings,
        "env_facts": facts,
        "paper": {"table_i": report.PAPER_TABLE_I, "table_ii": report.PAPER_TABLE_II},
        "notes": notes,
        "warnings": warnings,
        "figures": [name for name, _ in figure_list],
        "stats": summary,
        "paired": paired,
        "oracle": {env_id: oracle_join.yardstick(records, env_id) for env_id in plan.env_ids},
    }
    files["summary"].write_text(json.dumps(jsonable(payload), indent=2) + "\n")
    markdown = report.render_markdown(
        plan.to_json(), summary, notes, figure_list, timings, plan.skipped, paired
    )
    markdown += oracle_join.yardstick_markdown(records, plan.env_ids)
    if warnings:
        markdown += "\n## Warnings\n\n" + "\n".join(f"- {w}" for w in warnings) + "\n"
    files["report"].write_text(markdown)
    return files


def print_report(result: CompareResult, console: Any, workers: int) -> None:
    """The tables, the notes on differences and the timings, on a rich console."""
    from dpf_gym.evaluation import oracle_join, report

    summary = result.summary
    first = report.table_i(summary)
    if first is not None:
        console.print(first.to_rich())
        for note in result.notes.get("table_i", []):
            console.print(f"  • {note}", highlight=False)
    second = report.table_ii(summary)
    if second is not None:
        console.print(second.to_rich())
        for note in result.notes.get("table_ii", []):
            console.print(f"  • {note}", highlight=False)
    for env_id in result.plan.env_ids:
        table = report.metrics_table(summary, env_id)
        if table is not None:
            console.print(table.to_rich())
        table = report.ablation_table(summary, env_id)
        if table is not None:
            console.print(table.to_rich())
            for line in report.ablation_readings(summary, env_id):
                console.print(f"  • {line}", highlight=False)
        table = report.paired_table(result.paired, env_id)
        if table is not None:
            console.print(table.to_rich())
        table = oracle_join.yardstick_table(result.records, env_id)
        if table is not None:
            console.print(table.to_rich())
    timings = ", ".join(f"{k} {v:.1f} s" for k, v in result.timings_s.items())
    console.print(
        f"{len(result.records)} episodes, --workers {workers}: {timings}. "
        f"Results in {result.files['report'].parent}/ (report.md, records.csv, summary.json)",
        highlight=False,
        soft_wrap=True,  # one line whatever the width: status lines are grepped in logs
    )
