"""The tables and ``report.md`` of a sweep (:mod:`~dpf_gym.evaluation.sweeps`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from dpf_gym.evaluation.factors import factor_meaning
from dpf_gym.evaluation.plan import SweepPlan
from dpf_gym.evaluation.report import Table, fmt, fmt_rate

__all__ = ["metric_table", "render_sweep_markdown", "success_table"]


def _rate_ci(entry: Mapping[str, Any] | None) -> str:
    if not entry:
        return "—"
    low, high = entry["rate_ci"]["success"]
    return f"{fmt_rate(entry['rates']['success'])} [{fmt_rate(low)[:-1]}, {fmt_rate(high)}]"


def success_table(plan: SweepPlan, cells: Sequence[Mapping[str, Any]]) -> Table:
    """A row per cell: the factor values, then each agent's success rate [Wilson 95%] and SPL."""
    columns = list(plan.factor_names)
    for agent in plan.agents:
        columns += [f"{agent}\nsuccess [95% CI]", f"{agent}\nSPL"]
    table = Table(
        f"Success per cell on {plan.env_id} ({plan.episodes} episodes per cell and agent, "
        f"{plan.split} seeds)",
        columns,
    )
    for cell in cells:
        row = [str(cell["factors"][name]) for name in plan.factor_names]
        for agent in plan.agents:
            entry = cell["agents"].get(agent)
            row += [_rate_ci(entry), fmt(entry["spl"], 2) if entry else "—"]
        table.rows.append(row)
    return table


def metric_table(
    plan: SweepPlan, cells: Sequence[Mapping[str, Any]], metric: str, label: str, digits: int = 1
) -> Table:
    """A row per cell: each agent's mean of ``metric`` over its successes [bootstrap 95%]."""
    columns = list(plan.factor_names) + [f"{agent}\n{label}" for agent in plan.agents]
    table = Table(f"{label} on successes, mean [bootstrap 95% CI]", columns)
    for cell in cells:
        row = [str(cell["factors"][name]) for name in plan.factor_names]
        for agent in plan.agents:
            entry = cell["agents"].get(agent)
            stats = entry["metrics"][metric]["success"] if entry else None
            if not stats or not stats["n"]:
                row.append("—")
            else:
                row.append(
                    f"{fmt(stats['mean'], digits)} [{fmt(stats['ci_low'], digits)}, "
                    f"{fmt(stats['ci_high'], digits)}]"
                )
        table.rows.append(row)
    return table


def render_sweep_markdown(
    plan: SweepPlan,
    cells: Sequence[Mapping[str, Any]],
    figures: Sequence[tuple[str, str]],
    run_facts: Mapping[str, Any],
) -> str:
    """The whole ``report.md`` of a sweep."""
    from dpf_gym.seeds import SPLITS

    first = SPLITS[plan.split].start + plan.seed
    seeds = f"{first}..{first + plan.episodes - 1}"
    lines = [f"# dpf-gym sweep: {plan.env_id}", ""]
    lines.append(
        f"{len(cells)} cells x {len(plan.agents)} agents x {plan.episodes} episodes "
        f"= {len(cells) * len(plan.agents) * plan.episodes} episodes; every cell and agent "
        f"meets the same seeds ({plan.split} split, {seeds})."
    )
    lines.append("")
    for name, values in plan.factors:
        meaning = factor_meaning(plan.env_id, name)
        lines.append(f"- `{name}` in {{{', '.join(str(v) for v in values)}}}: {meaning}")
    lines.append(f"- agents: {', '.join(f'`{a}`' for a in plan.agents)}")
    for agent, reason in plan.skipped.items():
        lines.append(f"- skipped `{agent}`: {reason}")
    timings = ", ".join(f"{k} {v:.1f} s" for k, v in run_facts.get("wall_time_s", {}).items())
    lines.append(
        f"- backend `{run_facts.get('backend')}`, {run_facts.get('workers')} workers"
        + (f", address {run_facts['address']}" if run_facts.get("address") else "")
        + f"; wall time {timings}"
        + (
            f" ({run_facts['episodes_resumed']} episodes resumed)"
            if run_facts.get("episodes_resumed")
            else ""
        )
    )
    lines.append("")
    lines.append(success_table(plan, cells).to_markdown())
    lines.append(metric_table(plan, cells, "travel_time_s", "travel time (s)").to_markdown())
    lines.append(metric_table(plan, cells, "plan_time_s", "plan time (s)", 3).to_markdown())
    if figures:
        lines += ["## Figures", ""]
        for name, caption in figures:
            lines += [f"![{caption}]({name})", "", caption, ""]
    return "\n".join(lines).rstrip() + "\n"
