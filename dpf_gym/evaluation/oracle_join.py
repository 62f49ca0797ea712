"""The yardstick: every record joined with the oracle's result on the same (env, seed).

The ``oracle`` agent (privileged: it knows the bodies' true future) says per episode whether
a contact-free timed path exists at all (``oracle_solvable``) and how early it arrives
(``oracle_travel_time_s``). :func:`join_oracle` copies both onto every record of the same
env id and seed (the env's full name: two env specs of one id, ``Random-v0:n_moving=2`` and
``Random-v0:n_moving=6``, are two envs and never join); :func:`yardstick` then gives, per agent, its success on the seeds the
oracle could solve (with a Wilson 95% interval) and the mean ratio of its travel time to the
oracle's over its successes. Privileged rows are labelled by :func:`agent_label`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence
from typing import Any

from dpf_gym.evaluation.env_specs import env_short_name
from dpf_gym.evaluation.plan import agent_label, order_agents
from dpf_gym.evaluation.records import EpisodeRecord
from dpf_gym.evaluation.report import Table, fmt, fmt_rate

__all__ = ["ORACLE_AGENT", "agent_label", "join_oracle", "yardstick", "yardstick_markdown"]

#: the agent spec whose records are the yardstick
ORACLE_AGENT = "oracle"


def join_oracle(records: Iterable[EpisodeRecord]) -> list[EpisodeRecord]:
    """Every record with ``oracle_solvable`` and ``oracle_travel_time_s`` of the oracle's
    record of the same (env id, seed); records without one are returned unchanged."""
    records = list(records)
    oracle = {(r.env_id, r.seed): r for r in records if r.agent == ORACLE_AGENT}
    joined = []
    for record in records:
        match = oracle.get((record.env_id, record.seed))
        if match is not None and record.agent != ORACLE_AGENT:
            record = dataclasses.replace(
                record,
                oracle_solvable=match.oracle_solvable,
                oracle_travel_time_s=match.oracle_travel_time_s,
            )
        joined.append(record)
    return joined


def yardstick(records: Sequence[EpisodeRecord], env_id: str) -> dict[str, dict[str, Any]]:
    """Per agent on ``env_id`` (records already joined): ``solvable`` seeds, ``success`` on
    them with its Wilson interval, and the travel-time ratio to the oracle over the agent's
    successes where the oracle succeeded (``time_ratio_mean``, ``time_ratio_n``). Empty when
    the oracle did not run on ``env_id``."""
    from dpf_gym.evaluation.stats import wilson_interval

    rows = [r for r in records if r.env_id == env_id]
    if not any(r.agent == ORACLE_AGENT for r in rows):
        return {}
    out: dict[str, dict[str, Any]] = {}
    for agent in dict.fromkeys(r.agent for r in rows):
        mine = [r for r in rows if r.agent == agent]
        solvable = [r for r in mine if r.oracle_solvable]
        wins = sum(r.outcome == "success" for r in solvable)
        low, high = wilson_interval(wins, len(solvable)) if solvable else (math.nan, math.nan)
        ratios = [
            r.travel_time_s / r.oracle_travel_time_s
            for r in mine
            if r.outcome == "success"
            and r.oracle_travel_time_s is not None
            and r.oracle_travel_time_s > 0
        ]
        out[agent] = {
            "episodes": len(mine),
            "solvable": len(solvable),
            "success_on_solvable": wins,
            "success_rate": wins / len(solvable) if solvable else math.nan,
            "ci_low": low,
            "ci_high": high,
            "time_ratio_mean": sum(ratios) / len(ratios) if ratios else math.nan,
            "time_ratio_n": len(ratios),
        }
    return out


def yardstick_table(records: Sequence[EpisodeRecord], env_id: str):
    """The yardstick of ``env_id`` as a :class:`~dpf_gym.evaluation.report.Table`."""
    by_agent = yardstick(records, env_id)
    if not by_agent:
        return None
    oracle = by_agent[ORACLE_AGENT]
    table = Table(
        title=f"Against the oracle on {env_short_name(env_id)}",
        columns=["agent", "success on oracle-solvable seeds", "time / oracle [ok]", "n [ok]"],
        caption=(
            f"The oracle (SIPP on the bodies' true future) found a safe timed path on "
            f"{oracle['solvable']} of {oracle['episodes']} seeds. Success with Wilson 95% "
            "intervals over those seeds; time ratio = travel time / the oracle's, mean over the "
            "agent's successes where the oracle succeeded (1.00 = as early as the oracle)."
        ),
    )
    for agent in order_agents(list(by_agent)):
        entry = by_agent[agent]
        rate = (
            f"{entry['success_on_solvable']}/{entry['solvable']} {fmt_rate(entry['success_rate'])} "
            f"[{fmt_rate(entry['ci_low'])}, {fmt_rate(entry['ci_high'])}]"
        )
        table.rows.append(
            [
                agent_label(agent),
                rate,
                fmt(entry["time_ratio_mean"], 3),
                str(entry["time_ratio_n"]),
            ]
        )
    return table


def yardstick_markdown(records: Sequence[EpisodeRecord], env_ids: Sequence[str]) -> str:
    """The report's section on the oracle (empty when the oracle ran on no env)."""
    tables = [yardstick_table(records, env_id) for env_id in env_ids]
    tables = [t for t in tables if t is not None]
    if not tables:
        return ""
    return "\n## The yardstick: the oracle\n\n" + "\n".join(t.to_markdown() for t in tables)
