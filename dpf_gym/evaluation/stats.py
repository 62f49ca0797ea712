"""Summary statistics of episode records: the paper's Table II rows, rates and bootstrap CIs.

* :func:`describe`: n, mean, sample standard deviation (``ddof=1``, the usual estimate from
  a sample of runs; 0 for a single value), median, lowest and highest value, and a seeded
  percentile-bootstrap confidence interval of the mean.
* :func:`bootstrap_mean_ci`: that interval alone; deterministic for a given seed.
* :func:`outcome_rates`: the share of episodes per outcome.
* :func:`wilson_interval`: the Wilson score interval of a rate (every rate carries one).
* :func:`mcnemar_exact`: the exact McNemar test of two agents' successes on the same seeds.
* :func:`paired_comparison`: an agent against a reference on the same seeds (McNemar on
  success, bootstrap intervals of the paired differences on the seeds both succeed).
* :func:`summarize`: all of it for every (env id, agent) of a sweep, SPL included.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from dpf_gym.evaluation.records import OUTCOMES, EpisodeRecord

__all__ = [
    "METRICS",
    "SUCCESS_METRICS",
    "bootstrap_mean_ci",
    "describe",
    "mcnemar_exact",
    "outcome_rates",
    "paired_comparison",
    "paired_comparisons",
    "summarize",
    "wilson_interval",
]

#: numeric record fields summarised per (env, agent)
METRICS: tuple[str, ...] = (
    "path_length_cm",
    "shortest_length_cm",
    "spl",
    "travel_time_s",
    "plan_time_s",
    "plan_time_offline_s",
    "plan_time_online_s",
    "plan_cpu_s",
    "nodes_expanded",
    "switches",
    "switches_link",
    "replans",
    "collisions",
    "min_clearance_cm",
    "mean_clearance_cm",
    "smoothness",
    "steps",
)

#: metrics that only mean something for an episode that reached the goal (a collided run's
#: path is short because it stopped); their ``success`` statistics drive the paper tables
SUCCESS_METRICS: tuple[str, ...] = ("path_length_cm", "travel_time_s", "smoothness", "steps")

DEFAULT_RESAMPLES = 2000


def bootstrap_mean_ci(
    values: Sequence[float] | np.ndarray,
    confidence: float = 0.95,
    n_resamples: int = DEFAULT_RESAMPLES,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile-bootstrap confidence interval of the mean.

    ``n_resamples`` resamples of the values with replacement, drawn from
    ``numpy.random.default_rng(seed)``, so the same values and seed always give the same
    interval. One value gives a zero-width interval; none gives ``(nan, nan)``.
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if n_resamples < 1:
        raise ValueError(f"n_resamples must be >= 1, got {n_resamples}")
    data = np.asarray(values, dtype=np.float64).ravel()
    if data.size == 0:
        return (math.nan, math.nan)
    if data.size == 1 or np.all(data == data[0]):
        return (float(data[0]), float(data[0]))
    rng = np.random.default_rng(seed)
    indices = rng.integers(0, data.size, size=(n_resamples, data.size))
    means = data[indices].mean(axis=1)
    alpha = (1.0 - confidence) / 2.0
    low, high = np.quantile(means, [alpha, 1.0 - alpha])
    return (float(low), float(high))


def describe(
    values: Sequence[float] | np.ndarray,
    confidence: float = 0.95,
    n_resamples: int = DEFAULT_RESAMPLES,
    seed: int = 0,
) -> dict[str, float]:
    """n, mean, std (``ddof=1``), median, min, max and the bootstrap CI of the mean.

    Non-finite values (an infinite clearance when nothing was in sensor range) are left
    out; ``n`` counts the values used. With no values every statistic is NaN.
    """
    data = np.asarray(values, dtype=np.float64).ravel()
    data = data[np.isfinite(data)]
    if data.size == 0:
        nan = math.nan
        return {
            "n": 0,
            "mean": nan,
            "std": nan,
            "median": nan,
            "min": nan,
            "max": nan,
            "ci_low": nan,
            "ci_high": nan,
        }
    low, high = bootstrap_mean_ci(data, confidence, n_resamples, seed)
    return {
        "n": int(data.size),
        "mean": float(np.mean(data)),
        "std": float(np.std(data, ddof=1)) if data.size > 1 else 0.0,
        "median": float(np.median(data)),
        "min": float(np.min(data)),
        "max": float(np.max(data)),
        "ci_low": low,
        "ci_high": high,
    }


def outcome_rates(outcomes: Iterable[str]) -> dict[str, float]:
    """Share of episodes per outcome (every outcome of :data:`OUTCOMES` present, 0 if none)."""
    outcomes = list(outcomes)
    unknown = sorted(set(outcomes) - set(OUTCOMES))
    if unknown:
        raise ValueError(f"unknown outcome(s) {unknown}; valid outcomes: {list(OUTCOMES)}")
    total = len(outcomes)
    return {
        outcome: (outcomes.count(outcome) / total if total else math.nan) for outcome in OUTCOMES
    }


def wilson_interval(successes: int, total: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a proportion ``successes / total`` (Wilson 1927), from
    :meth:`scipy.stats.binomtest`'s ``proportion_ci(method="wilson")``.

    Unlike the normal approximation it stays inside [0, 1] and is not degenerate at 0 or
    ``total`` successes. ``(nan, nan)`` for ``total == 0``.
    """
    from scipy.stats import binomtest

    if total <= 0:
        return (math.nan, math.nan)
    if not 0 <= successes <= total:
        raise ValueError(f"need 0 <= successes <= total, got {successes} of {total}")
    interval = binomtest(int(successes), int(total)).proportion_ci(confidence, method="wilson")
    return (float(interval.low), float(interval.high))


def mcnemar_exact(only_a: int, only_b: int) -> float:
    """Two-sided exact McNemar p-value from the discordant pairs: seeds where only A
    succeeded and seeds where only B did (a binomial test of ``only_a`` of
    ``only_a + only_b`` at p = 1/2). 1.0 when there is no discordant pair."""
    from scipy.stats import binomtest

    n = only_a + only_b
    if n == 0:
        return 1.0
    return float(binomtest(only_a, n, 0.5, alternative="two-sided").pvalue)


#: metrics whose paired differences are reported on the seeds both agents succeed
PAIRED_METRICS: tuple[str, ...] = ("travel_time_s", "path_length_cm")


def paired_comparison(
    records: Sequence[EpisodeRecord],
    agent: str,
    reference: str,
    env_id: str,
    n_resamples: int = DEFAULT_RESAMPLES,
    seed: int = 0,
    metrics: Sequence[str] = PAIRED_METRICS,
) -> dict[str, Any]:
    """``agent`` against ``reference`` on the seeds both ran on ``env_id``.

    Returns the number of common seeds, the 2x2 success table (``both``, ``only_agent``,
    ``only_reference``, ``neither``), the exact McNemar p-value, and for each of
    :data:`PAIRED_METRICS` the mean of ``agent - reference`` over the seeds both succeeded
    on, with its percentile-bootstrap 95% interval (``metrics``: other record fields
    instead, e.g. ``smoothness``).
    """
    mine = {r.seed: r for r in records if r.env_id == env_id and r.agent == agent}
    theirs = {r.seed: r for r in records if r.env_id == env_id and r.agent == reference}
    common = sorted(set(mine) & set(theirs))
    table = {"both": 0, "only_agent": 0, "only_reference": 0, "neither": 0}
    both: list[int] = []
    for s in common:
        a, b = mine[s].outcome == "success", theirs[s].outcome == "success"
        key = "both" if a and b else "only_agent" if a else "only_reference" if b else "neither"
        table[key] += 1
        if a and b:
            both.append(s)
    differences = {}
    for name in metrics:
        values = [getattr(mine[s], name) - getattr(theirs[s], name) for s in both]
        low, high = bootstrap_mean_ci(values, 0.95, n_resamples, seed)
        differences[name] = {
            "n": len(values),
            "mean": float(np.mean(values)) if values else math.nan,
            "ci_low": low,
            "ci_high": high,
        }
    return {
        "agent": agent,
        "reference": reference,
        "seeds": len(common),
        "success_table": table,
        "mcnemar_p": mcnemar_exact(table["only_agent"], table["only_reference"]),
        "differences": differences,
    }


def paired_comparisons(
    records: Sequence[EpisodeRecord],
    reference: str = "dpf",
    n_resamples: int = DEFAULT_RESAMPLES,
    seed: int = 0,
) -> dict[str, dict[str, dict[str, Any]]]:
    """:func:`paired_comparison` of every other agent against ``reference``, per env id
    (envs without the reference are left out)."""
    out: dict[str, dict[str, dict[str, Any]]] = {}
    agents_by_env: dict[str, list[str]] = {}
    for r in records:
        agents = agents_by_env.setdefault(r.env_id, [])
        if r.agent not in agents:
            agents.append(r.agent)
    for env_id, agents in agents_by_env.items():
        if reference not in agents:
            continue
        out[env_id] = {
            agent: paired_comparison(records, agent, reference, env_id, n_resamples, seed)
            for agent in agents
            if agent != reference
        }
    return out


def summarize(
    records: Iterable[EpisodeRecord],
    confidence: float = 0.95,
    n_resamples: int = DEFAULT_RESAMPLES,
    seed: int = 0,
) -> dict[str, dict[str, dict[str, Any]]]:
    """Statistics of every (env id, agent): ``summary[env_id][agent]``.

    Each entry holds ``episodes``, ``counts`` and ``rates`` per outcome, ``rate_ci`` (the
    Wilson 95% interval of each rate), ``failure_rate`` (1 - success rate), ``spl`` (mean
    success weighted by path length over all episodes), and ``metrics[name]["all"]`` /
    ``["success"]``: :func:`describe` of the metric over all episodes and over the
    successful ones. Env ids and agents keep the
    order of their first record.
    """
    groups: dict[str, dict[str, list[EpisodeRecord]]] = {}
    for record in records:
        groups.setdefault(record.env_id, {}).setdefault(record.agent, []).append(record)
    summary: dict[str, dict[str, dict[str, Any]]] = {}
    for env_id, by_agent in groups.items():
        summary[env_id] = {}
        for agent, group in by_agent.items():
            outcomes = [r.outcome for r in group]
            rates = outcome_rates(outcomes)
            successes = [r for r in group if r.outcome == "success"]
            metrics = {}
            total = len(group)
            rate_ci = {
                outcome: wilson_interval(outcomes.count(outcome), total, confidence)
                for outcome in OUTCOMES
            }
            for name in METRICS:
                metrics[name] = {
                    "all": describe(
                        [getattr(r, name) for r in group], confidence, n_resamples, seed
                    ),
                    "success": describe(
                        [getattr(r, name) for r in successes], confidence, n_resamples, seed
                    ),
                }
            # per-map preprocessing is paid by the first episode of a map in each process
            # (cached after): its cost per map is the mean over the episodes that paid it
            metrics["plan_time_offline_s"]["paid"] = describe(
                [r.plan_time_offline_s for r in group if r.plan_time_offline_s > 0],
                confidence,
                n_resamples,
                seed,
            )
            summary[env_id][agent] = {
                "episodes": len(group),
                "counts": {outcome: outcomes.count(outcome) for outcome in OUTCOMES},
                "rates": rates,
                "rate_ci": rate_ci,
                "failure_rate": 1.0 - rates["success"],
                "spl": float(np.mean([r.spl for r in group])) if group else math.nan,
                "metrics": metrics,
            }
    return summary
