"""The explain folder's summary: ``explain.md``, ``explain.json``, picture names, and the
causes per agent appended to a compare report."""

from __future__ import annotations

import json
import re
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dpf_gym.evaluation.explain_causes import CAUSES, Cause
from dpf_gym.evaluation.records import EpisodeRecord

__all__ = [
    "Explanation",
    "append_summary_to_report",
    "cause_counts",
    "picture_name",
    "write_summary",
]


@dataclass(frozen=True)
class Explanation:
    """One explained failure."""

    record: EpisodeRecord
    cause: Cause
    picture: str
    replay_matches: bool

    def as_dict(self) -> dict[str, Any]:
        r = self.record
        return {
            "agent": r.agent,
            "env_id": r.env_id,
            "seed": r.seed,
            "outcome": r.outcome,
            "time_s": r.travel_time_s,
            "cause": self.cause.code,
            "cause_label": self.cause.label,
            "detail": self.cause.detail,
            "body": self.cause.body,
            "picture": self.picture,
            "replay_matches": self.replay_matches,
        }


def picture_name(record: EpisodeRecord) -> str:
    """``AGENT_ENV_SEED.png`` with anything but letters, digits, ``.``, ``-`` made ``_``
    (``ENV`` the env id or spec without ``dpf_gym/``)."""
    from dpf_gym.evaluation.env_specs import env_short_name

    env = env_short_name(record.env_id)
    raw = f"{record.agent}_{env}_{record.seed}"
    return re.sub(r"[^A-Za-z0-9.\-]+", "_", raw) + ".png"


def cause_counts(explanations: Sequence[Explanation]) -> dict[str, dict[str, int]]:
    """agent -> cause code -> count (most frequent first)."""
    counts: dict[str, Counter] = {}
    for e in explanations:
        counts.setdefault(e.record.agent, Counter())[e.cause.code] += 1
    return {agent: dict(c.most_common()) for agent, c in counts.items()}


def write_summary(
    explanations: Sequence[Explanation],
    out_dir: str | Path,
    episodes: Mapping[str, int] | None = None,
) -> tuple[Path, Path]:
    """Write ``explain.md`` and ``explain.json`` for ``explanations`` into ``out_dir``.

    ``episodes`` (agent -> episodes looked at) adds the failure share to the summary.
    """
    out = Path(out_dir)
    counts = cause_counts(explanations)
    data = {
        "failures": [e.as_dict() for e in explanations],
        "counts": counts,
        "episodes": dict(episodes or {}),
        "causes": {code: {"outcome": o, "label": label} for code, (o, label) in CAUSES.items()},
    }
    json_path = out / "explain.json"
    json_path.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    lines = ["# Failures explained", ""]
    if episodes:
        looked = ", ".join(f"{a}: {n}" for a, n in episodes.items())
        lines += [f"Episodes looked at per agent: {looked}.", ""]
    lines += ["## Causes per agent", ""]
    if not explanations:
        lines += ["No failed episode.", ""]
    else:
        lines += ["| agent | failures | cause | count |", "|---|---|---|---|"]
        for agent, by_cause in counts.items():
            total = sum(by_cause.values())
            for index, (code, n) in enumerate(by_cause.items()):
                lines.append(
                    f"| {agent if index == 0 else ''} | {total if index == 0 else ''} | "
                    f"{CAUSES[code][1]} (`{code}`) | {n} |"
                )
        lines += ["", "## Every failure", ""]
        lines += [
            "| agent | env | seed | outcome | t (s) | cause | picture |",
            "|---|---|---|---|---|---|---|",
        ]
        for e in explanations:
            r = e.record
            cause = e.cause.line.replace("|", "/")
            if not e.replay_matches:
                cause += " (replay differs from the record)"
            lines.append(
                f"| {r.agent} | {r.env_id} | {r.seed} | {r.outcome} | {r.travel_time_s:.1f} | "
                f"{cause} | [{e.picture}]({e.picture}) |"
            )
    lines += [
        "",
        "Causes are computed from the true env state at the failure by the rules of "
        "`dpf_gym/evaluation/explain.py` (its docstring lists each rule).",
        "",
    ]
    md_path = out / "explain.md"
    md_path.write_text("\n".join(lines), encoding="utf-8")
    return md_path, json_path


def append_summary_to_report(report_path: str | Path, explain_dir: str | Path) -> None:
    """Append the causes per agent (from ``explain_dir/explain.json``) to a compare
    ``report.md``, with a link to the full ``explain.md``: what ``compare --explain`` does."""
    report_path, explain_dir = Path(report_path), Path(explain_dir)
    data = json.loads((explain_dir / "explain.json").read_text(encoding="utf-8"))
    relative = explain_dir.name if explain_dir.parent == report_path.parent else str(explain_dir)
    lines = ["", "## Failures explained", ""]
    counts = data.get("counts", {})
    if not counts:
        lines.append("No failed episode.")
    else:
        lines += ["| agent | failures | cause | count |", "|---|---:|---|---:|"]
        for agent, by_cause in counts.items():
            total = sum(by_cause.values())
            for index, (code, n) in enumerate(by_cause.items()):
                label = CAUSES[code][1] if code in CAUSES else code
                lines.append(
                    f"| {agent if index == 0 else ''} | {total if index == 0 else ''} | "
                    f"{label} | {n} |"
                )
    lines += [
        "",
        f"Every failure, with its picture: [{relative}/explain.md]({relative}/explain.md)",
        "",
    ]
    with open(report_path, "a", encoding="utf-8") as handle:
        handle.write("\n".join(lines))
