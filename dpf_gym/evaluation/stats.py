"""Summary statistics of episode records: the paper's Table II rows, rates and bootstrap CIs.

* :func:`describe`: n, mean, sample standard deviation (``ddof=1``, the usual estimate from
  a sample of runs; 0 for a single value), median, lowest and highest value, and a seeded
  percentile-bootstrap confidence interval of the mean.
* :func:`bootstrap_mean_ci`: that interval alone; deterministic for a given seed.
* :func:`outcome_rates`: the share of episodes per outcome.
* :func:`summarize`: all of it for every (env id, agent) of a sweep.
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
    "outcome_rates",
    "summarize",
]

#: numeric record fields summarised per (env, agent)
METRICS: tuple[str, ...] = (
    "path_length_cm",
    "travel_time_s",
    "plan_time_s",
    "nodes_expanded",
    "switches",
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


def summarize(
    records: Iterable[EpisodeRecord],
    confidence: float = 0.95,
    n_resamples: int = DEFAULT_RESAMPLES,
    seed: int = 0,
) -> dict[str, dict[str, dict[str, Any]]]:
    """Statistics of every (env id, agent): ``summary[env_id][agent]``.

    Each entry holds ``episodes``, ``counts`` and ``rates`` per outcome, ``failure_rate``
    (1 - success rate), and ``metrics[name]["all"]`` / ``["success"]``: :func:`describe` of
    the metric over all episodes and over the successful ones. Env ids and agents keep the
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
            for name in METRICS:
                metrics[name] = {
                    "all": describe(
                        [getattr(r, name) for r in group], confidence, n_resamples, seed
                    ),
                    "success": describe(
                        [getattr(r, name) for r in successes], confidence, n_resamples, seed
                    ),
                }
            summary[env_id][agent] = {
                "episodes": len(group),
                "counts": {outcome: outcomes.count(outcome) for outcome in OUTCOMES},
                "rates": rates,
                "failure_rate": 1.0 - rates["success"],
                "metrics": metrics,
            }
    return summary
