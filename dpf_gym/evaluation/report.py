"""Tables and the written report of a comparison: ours beside the paper's figures.

Tables are built once as plain data (:class:`Table`) and rendered twice: to the terminal
with rich and to ``report.md`` as Markdown. The paper's numbers are in :data:`PAPER_TABLE_I`
and :data:`PAPER_TABLE_II`; :func:`difference_notes` explains, one line each, where ours
differ and why.

The paper's "Time" is the duration of a run in its ROS/Rviz simulation, so it is set beside
our simulated travel time (``travel_time_s``); our planning wall time (``plan_time_s``) is a
column of its own. Driving metrics (travel time, length, smoothness) are taken over the
*successful* episodes (a collided run stops short, which would shorten the mean path);
planning effort (plan time, nodes) over all episodes, and so are the rates.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from dpf_gym.evaluation.env_specs import env_short_name
from dpf_gym.evaluation.paper import (
    DYNAMIC_ENV,
    PAPER_TABLE_I,
    PAPER_TABLE_II,
    STATIC_ENV,
    difference_notes,
)
from dpf_gym.evaluation.plan import agent_label, order_agents

__all__ = [
    "PAPER_TABLE_I",
    "PAPER_TABLE_II",
    "STATIC_ENV",
    "DYNAMIC_ENV",
    "Table",
    "ablation_readings",
    "ablation_table",
    "difference_notes",
    "paired_table",
    "metrics_table",
    "table_i",
    "table_ii",
    "render_markdown",
]

_DASH = "—"


def fmt(value: Any, digits: int = 1) -> str:
    """A number for a table: fixed decimals, a dash for None/NaN."""
    if value is None:
        return _DASH
    value = float(value)
    if not math.isfinite(value):
        return _DASH if math.isnan(value) else ("inf" if value > 0 else "-inf")
    text = f"{value:.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text  # no "-0.0"


def fmt_rate(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return _DASH
    return f"{100.0 * float(value):.0f}%"


@dataclass
class Table:
    """A titled table of strings, rendered to the terminal (rich) or to Markdown."""

    title: str
    columns: list[str]
    rows: list[list[str]] = field(default_factory=list)
    caption: str = ""

    def to_markdown(self) -> str:
        lines = [f"### {self.title}", ""]
        lines.append("| " + " | ".join(c.replace("\n", " ") for c in self.columns) + " |")
        lines.append(
            "|" + "|".join("---" if i == 0 else "---:" for i in range(len(self.columns))) + "|"
        )
        for row in self.rows:
            lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |")
        if self.caption:
            lines += ["", self.caption]
        return "\n".join(lines) + "\n"

    def to_rich(self):
        from rich.markup import escape
        from rich.table import Table as RichTable

        table = RichTable(
            title=escape(self.title),
            caption=escape(self.caption) if self.caption else None,
            caption_justify="left",
        )
        for index, column in enumerate(self.columns):
            table.add_column(
                escape(column), justify="left" if index == 0 else "right", overflow="fold"
            )
        for row in self.rows:
            table.add_row(*(escape(cell) for cell in row))
        return table


def _metric(entry: Mapping[str, Any] | None, name: str, subset: str = "success") -> dict:
    if entry is None:
        return {}
    return entry["metrics"][name][subset]


#: the ablation variants' one-line readings: spec -> what removing the part measures
_ABLATION_PARTS = {
    "dpf:switching=false": "switching between candidate paths",
    "dpf:safety_filter=false": "the shared velocity safety filter",
    "dpf:replan=false": "replanning around perceived bodies",
}


def ablation_table(summary: Mapping[str, Any], env_id: str) -> Table | None:
    """D-PF beside its ablations (and A* beside A* with D-PF's replanning and local layer)."""
    by_agent = summary.get(env_id, {})
    variants = [a for a in _ordered(list(by_agent)) if ":" in a]
    if not variants:
        return None
    bases = [b for b in dict.fromkeys(a.split(":", 1)[0] for a in variants) if b in by_agent]
    agents = []
    for base in bases:
        agents += [base] + [a for a in variants if a.split(":", 1)[0] == base]
    agents += [a for a in variants if a not in agents]
    table = metrics_table(
        summary, env_id, agents=agents, title=f"Ablations on {env_short_name(env_id)}"
    )
    return table


def ablation_readings(summary: Mapping[str, Any], env_id: str) -> list[str]:
    """One line per ablation: what the removed part of D-PF is worth, in success points
    (with both Wilson intervals), and A*'s gain from D-PF's local layer and replanning."""
    by_agent = summary.get(env_id, {})
    lines = []
    dpf = by_agent.get("dpf")
    for spec, part in _ABLATION_PARTS.items():
        entry = by_agent.get(spec)
        if dpf is None or entry is None:
            continue
        delta = 100 * (dpf["rates"]["success"] - entry["rates"]["success"])
        lines.append(
            f"Without {part}, D-PF succeeds in {fmt_rate_ci(entry)} of episodes against "
            f"{fmt_rate_ci(dpf)} with it: {part} is worth {delta:+.0f} points of success."
        )
    astar_plus = by_agent.get("astar:replan=on_block:safety_filter=true")
    astar = by_agent.get("astar")
    if astar_plus is not None and astar is not None:
        lines.append(
            f"A* given replanning on block and the same safety filter succeeds in "
            f"{fmt_rate_ci(astar_plus)} (blind A*: {fmt_rate_ci(astar)}"
            + (f"; D-PF: {fmt_rate_ci(dpf)}" if dpf is not None else "")
            + "): the gap to D-PF is what D-PF's planning adds over a replanning baseline "
            "with the same local layer."
        )
    if dpf is not None:
        switches = dpf["metrics"]["switches"]["all"]
        links = dpf["metrics"]["switches_link"]["all"]
        if switches.get("n"):
            total = switches["mean"] * switches["n"]
            linked = links["mean"] * links["n"]
            lines.append(
                f"D-PF switched {total:.0f} times over {switches['n']} episodes: "
                f"{linked:.0f} over a path-net link, {total - linked:.0f} by a direct join."
            )
    return lines


def paired_table(paired: Mapping[str, Any], env_id: str) -> Table | None:
    """Every agent against the reference on the same seeds (McNemar, paired differences)."""
    by_agent = paired.get(env_id)
    if not by_agent:
        return None
    agents = _ordered(list(by_agent))
    reference = next(iter(by_agent.values()))["reference"]
    table = Table(
        title=f"Paired against {reference} on {env_short_name(env_id)} (same seeds)",
        columns=[
            "agent",
            "seeds",
            "both ok",
            "only agent",
            f"only {reference}",
            "neither",
            "McNemar p",
            "Δ travel (s) [95% CI]",
            "Δ length (cm) [95% CI]",
        ],
        caption=(
            "Exact McNemar test on success; differences agent minus reference over the "
            "seeds both reached the goal, with percentile-bootstrap 95% intervals."
        ),
    )
    for agent in agents:
        entry = by_agent[agent]
        cells = entry["success_table"]
        row = [
            agent_label(agent),
            str(entry["seeds"]),
            str(cells["both"]),
            str(cells["only_agent"]),
            str(cells["only_reference"]),
            str(cells["neither"]),
            f"{entry['mcnemar_p']:.3g}",
        ]
        for name, digits in (("travel_time_s", 1), ("path_length_cm", 1)):
            diff = entry["differences"][name]
            if diff["n"]:
                row.append(
                    f"{fmt(diff['mean'], digits)} [{fmt(diff['ci_low'], digits)}, "
                    f"{fmt(diff['ci_high'], digits)}]"
                )
            else:
                row.append(_DASH)
        table.rows.append(row)
    return table


def _ordered(agents: Sequence[str]) -> list[str]:
    """Agent specs in the order of the tables (:func:`~dpf_gym.evaluation.plan.order_agents`)."""
    return order_agents(agents)


def _rate_brackets(entry: Mapping[str, Any], outcome: str = "success") -> str:
    """``"[84, 98]"``: the Wilson 95% interval of a rate in percent ("" when unknown)."""
    low, high = entry.get("rate_ci", {}).get(outcome, (None, None))
    if low is None or (isinstance(low, float) and math.isnan(low)):
        return ""
    return f"[{100 * low:.0f}, {100 * high:.0f}]"


def fmt_rate_ci(entry: Mapping[str, Any], outcome: str = "success") -> str:
    """``"94% [84, 98]"``: a rate with its Wilson 95% interval in percent."""
    return f"{fmt_rate(entry['rates'][outcome])} {_rate_brackets(entry, outcome)}".rstrip()


#: which episodes each paper-comparable metric is taken over: driving metrics over the
#: successful episodes (a collided run stops short), planning effort over all of them
_SUBSET = {
    "travel_time_s": "success",
    "path_length_cm": "success",
    "plan_time_s": "all",
    "plan_time_online_s": "all",
    "plan_time_offline_s": "paid",
    "nodes_expanded": "all",
}


def _paper_rows_order(by_agent: Mapping[str, Any]) -> list[str]:
    agents = _ordered(list(by_agent))
    return [a for a in PAPER_TABLE_I if a in by_agent] + [
        a for a in agents if a not in PAPER_TABLE_I
    ]


def table_i(summary: Mapping[str, Any], env_id: str = STATIC_ENV) -> Table | None:
    """The paper's Table I beside ours, one column per method (None if ``env_id`` was not run).

    Rows pair each paper figure with ours: Time with our travel time (and our plan time),
    Cost (node) with our nodes expanded, Length with our path length.
    """
    by_agent = summary.get(env_id)
    if not by_agent:
        return None
    agents = _paper_rows_order(by_agent)
    headers = [
        f"{PAPER_TABLE_I[a]['method']} ({a})" if a in PAPER_TABLE_I else agent_label(a)
        for a in agents
    ]
    table = Table(
        title=f"Table I: static map {env_short_name(env_id)}, paper vs ours",
        columns=["", *headers],
        caption=(
            "Ours: means; travel and length over the successful episodes, plan time and "
            "nodes over all. Paper Time = duration of a ROS/Rviz run; ours: simulated travel "
            "time, and planning wall time apart."
        ),
    )

    def paper(key: str, digits: int) -> list[str]:
        return [fmt(PAPER_TABLE_I[a][key], digits) if a in PAPER_TABLE_I else _DASH for a in agents]

    def ours(name: str, digits: int) -> list[str]:
        return [fmt(_metric(by_agent[a], name, _SUBSET[name]).get("mean"), digits) for a in agents]

    table.rows = [
        ["success"]
        + [
            f"{by_agent[a]['counts']['success']}/{by_agent[a]['episodes']} "
            f"{_rate_brackets(by_agent[a])}".rstrip()
            for a in agents
        ],
        ["Time (s) paper", *paper("time_s", 2)],
        ["travel (s) ours", *ours("travel_time_s", 2)],
        ["plan online (s) ours", *ours("plan_time_online_s", 3)],
        ["plan offline (s/map) ours", *ours("plan_time_offline_s", 3)],
        ["Cost (node) paper", *paper("nodes", 0)],
        ["nodes ours", *ours("nodes_expanded", 0)],
        ["Length (cm) paper", *paper("length_cm", 0)],
        ["length (cm) ours", *ours("path_length_cm", 1)],
    ]
    return table


def table_ii(
    summary: Mapping[str, Any], env_id: str = DYNAMIC_ENV, agent: str = "dpf"
) -> Table | None:
    """The paper's Table II beside ours for one agent (None if it was not run)."""
    entry = summary.get(env_id, {}).get(agent)
    if entry is None:
        return None
    n_ok = entry["counts"]["success"]
    statistics = (("STD", "std"), ("Mean", "mean"), ("Median", "median"), ("Lowest", "min"))
    table = Table(
        title=f"Table II: Dynamic D-PF ({agent}) on {env_short_name(env_id)}, paper vs ours",
        columns=["", *(label for label, _ in statistics)],
        caption=(
            f"Ours: travel and length over the {n_ok} successful of {entry['episodes']} "
            f"episodes (success rate {fmt_rate_ci(entry)}, Wilson 95%), plan time and "
            "nodes over all; std with ddof=1."
        ),
    )

    def paper(key: str, digits: int) -> list[str]:
        return [fmt(PAPER_TABLE_II[key][s], digits) for _, s in statistics]

    def ours(name: str, digits: int) -> list[str]:
        stats = _metric(entry, name, _SUBSET[name])
        return [fmt(stats.get(s), digits) for _, s in statistics]

    table.rows = [
        ["Time (s) paper", *paper("time_s", 1)],
        ["travel (s) ours", *ours("travel_time_s", 1)],
        ["plan online (s) ours", *ours("plan_time_online_s", 3)],
        ["Cost (node) paper", *paper("nodes", 1)],
        ["nodes ours", *ours("nodes_expanded", 1)],
        ["Length (cm) paper", *paper("length_cm", 1)],
        ["length (cm) ours", *ours("path_length_cm", 1)],
    ]
    return table


#: (row label, metric, subset, decimals) of the per-env table
_FULL_ROWS: tuple[tuple[str, str, str, int], ...] = (
    ("SPL", "spl", "all", 3),
    ("travel time (s) [ok]", "travel_time_s", "success", 1),
    ("plan time online (s/episode)", "plan_time_online_s", "all", 3),
    ("plan time offline (s/map)", "plan_time_offline_s", "paid", 3),
    ("plan CPU time (s)", "plan_cpu_s", "all", 3),
    ("nodes expanded", "nodes_expanded", "all", 0),
    ("path length (cm) [ok]", "path_length_cm", "success", 1),
    ("shortest path (cm)", "shortest_length_cm", "all", 1),
    ("switches", "switches", "all", 2),
    ("switches over a path-net link", "switches_link", "all", 2),
    ("replans", "replans", "all", 2),
    ("collision events", "collisions", "all", 2),
    ("min clearance (cm)", "min_clearance_cm", "all", 1),
    ("mean clearance (cm)", "mean_clearance_cm", "all", 1),
    ("smoothness (rad/m) [ok]", "smoothness", "success", 2),
)


def metrics_table(
    summary: Mapping[str, Any],
    env_id: str,
    with_ci: bool = False,
    agents: Sequence[str] | None = None,
    title: str | None = None,
) -> Table | None:
    """Agents on one env (one column each): outcome rates with their Wilson 95% intervals,
    SPL and every metric's mean.

    With ``with_ci`` each mean carries its 95% bootstrap interval ``[low, high]``. By default
    the plain agents (no ``:`` variants, which the ablation table shows).
    """
    by_agent = summary.get(env_id)
    if not by_agent:
        return None
    if agents is None:
        agents = [a for a in _ordered(list(by_agent)) if ":" not in a]
    agents = [a for a in agents if a in by_agent]
    if not agents:
        return None
    table = Table(
        title=title or f"All agents on {env_short_name(env_id)}",
        columns=["", *(agent_label(a) for a in agents)],
        caption=(
            "Rates with Wilson 95% intervals; means; [ok] over the successful episodes only, "
            "offline plan time over the episodes that computed the map's preprocessing, the "
            "rest over all."
            + (" Brackets after means: 95% bootstrap CI of the mean." if with_ci else "")
        ),
    )
    table.rows.append(["episodes", *(str(by_agent[a]["episodes"]) for a in agents)])
    for outcome in ("success", "collision", "timeout", "stuck"):
        table.rows.append([f"{outcome} rate", *(fmt_rate_ci(by_agent[a], outcome) for a in agents)])
    for label, name, subset, digits in _FULL_ROWS:
        row = [label]
        for agent in agents:
            if name == "spl":
                row.append(fmt(by_agent[agent].get("spl"), digits))
                continue
            stats = _metric(by_agent[agent], name, subset)
            cell = fmt(stats.get("mean"), digits)
            if with_ci and stats.get("n", 0) > 1:
                cell += f" [{fmt(stats['ci_low'], digits)}, {fmt(stats['ci_high'], digits)}]"
            row.append(cell)
        table.rows.append(row)
    return table


def render_markdown(
    plan_json: Mapping[str, Any],
    summary: Mapping[str, Any],
    notes: Mapping[str, list[str]],
    figures: Sequence[tuple[str, str]],
    timings: Mapping[str, float],
    skipped: Mapping[str, Mapping[str, str]] | None = None,
    paired: Mapping[str, Any] | None = None,
) -> str:
    """The whole ``report.md``: configuration, both paper tables, every agent, ablations,
    paired comparisons, figures."""
    from dpf_gym.seeds import SPLITS

    lines = ["# dpf-gym compare", ""]
    split = plan_json.get("split", "test")
    first = SPLITS[split].start + plan_json["seed"]
    lines.append(
        f"Env ids: {', '.join(plan_json['env_ids'])}; episodes per env: "
        + ", ".join(f"{env_short_name(k)} {v}" for k, v in plan_json["episodes"].items())
        + f"; seeds of the **{split}** split from {first}; agents: "
        + f"{', '.join(plan_json['agents'])}."
    )
    lines.append("")
    if timings:
        lines.append(
            "Wall time of the run that wrote this report: "
            + ", ".join(
                f"{name} {value:.1f} s" for name, value in timings.items() if value is not None
            )
            + "."
        )
        lines.append("")
    for env_id, by_agent in (skipped or {}).items():
        for agent, reason in by_agent.items():
            lines.append(f"- Skipped {agent} on {env_id}: {reason}")
    if skipped:
        lines.append("")
    first = table_i(summary)
    if first is not None:
        lines.append(first.to_markdown())
        lines += [f"- {note}" for note in notes.get("table_i", [])] + [""]
    second = table_ii(summary)
    if second is not None:
        lines.append(second.to_markdown())
        lines += [f"- {note}" for note in notes.get("table_ii", [])] + [""]
    for env_id in plan_json["env_ids"]:
        table = metrics_table(summary, env_id, with_ci=True)
        if table is not None:
            lines.append(table.to_markdown())
            ran = plan_json.get("policies", {}).get(env_id, {})
            if ran:
                lines += [f"- {agent} played {policy}" for agent, policy in ran.items()] + [""]
    for env_id in plan_json["env_ids"]:
        table = ablation_table(summary, env_id)
        if table is not None:
            lines.append(table.to_markdown())
            lines += [f"- {line}" for line in ablation_readings(summary, env_id)] + [""]
    if paired:
        lines += ["## Paired comparisons", ""]
        for env_id in plan_json["env_ids"]:
            table = paired_table(paired, env_id)
            if table is not None:
                lines.append(table.to_markdown())
    if figures:
        lines += ["## Figures", ""]
        for file_name, caption in figures:
            lines += [f"**{caption}**", "", f"![{caption}]({file_name})", ""]
    return "\n".join(lines)
