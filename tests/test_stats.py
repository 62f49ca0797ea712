"""Statistics of episode records (:mod:`dpf_gym.evaluation.stats`) against numpy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dpf_gym.evaluation.records import EpisodeRecord
from dpf_gym.evaluation.stats import bootstrap_mean_ci, describe, outcome_rates, summarize

# the paper's Table II length figures are of this kind: a few runs around 820 cm
LENGTHS = [812.0, 805.5, 830.25, 800.0, 846.0, 819.0, 824.5, 809.0]


def test_describe_matches_numpy():
    stats = describe(LENGTHS)
    data = np.array(LENGTHS)
    assert stats["n"] == len(LENGTHS)
    assert stats["mean"] == pytest.approx(np.mean(data), rel=1e-12)
    assert stats["std"] == pytest.approx(np.std(data, ddof=1), rel=1e-12)
    assert stats["median"] == pytest.approx(np.median(data), rel=1e-12)
    assert stats["min"] == 800.0  # the paper's "Lowest Value"
    assert stats["max"] == 846.0


def test_describe_leaves_out_non_finite_values_and_handles_tiny_samples():
    stats = describe([1.0, math.inf, 3.0, math.nan])
    assert stats["n"] == 2
    assert stats["mean"] == 2.0
    single = describe([5.0])
    assert single["std"] == 0.0 and single["ci_low"] == single["ci_high"] == 5.0
    empty = describe([])
    assert empty["n"] == 0 and math.isnan(empty["mean"]) and math.isnan(empty["ci_low"])


def test_bootstrap_ci_contains_the_mean_and_is_deterministic_for_a_seed():
    low, high = bootstrap_mean_ci(LENGTHS, seed=7)
    assert low < np.mean(LENGTHS) < high
    assert min(LENGTHS) <= low and high <= max(LENGTHS)
    assert bootstrap_mean_ci(LENGTHS, seed=7) == (low, high)
    # the seed matters: another seed resamples differently
    assert bootstrap_mean_ci(LENGTHS, seed=8) != (low, high)


def test_bootstrap_ci_narrows_with_more_data_and_widens_with_confidence():
    rng = np.random.default_rng(0)
    small = rng.normal(100.0, 10.0, 10)
    large = rng.normal(100.0, 10.0, 1000)
    width = lambda ci: ci[1] - ci[0]  # noqa: E731
    assert width(bootstrap_mean_ci(large)) < width(bootstrap_mean_ci(small))
    assert width(bootstrap_mean_ci(small, confidence=0.99)) > width(
        bootstrap_mean_ci(small, confidence=0.8)
    )
    # about 1.96 standard errors each side for a normal sample
    expected = 2 * 1.96 * np.std(large, ddof=1) / math.sqrt(large.size)
    assert width(bootstrap_mean_ci(large)) == pytest.approx(expected, rel=0.15)


def test_bootstrap_refuses_bad_arguments():
    with pytest.raises(ValueError, match="confidence"):
        bootstrap_mean_ci(LENGTHS, confidence=1.5)
    with pytest.raises(ValueError, match="n_resamples"):
        bootstrap_mean_ci(LENGTHS, n_resamples=0)


def test_outcome_rates_cover_every_outcome():
    rates = outcome_rates(["success", "success", "collision", "stuck"])
    assert rates == {"success": 0.5, "collision": 0.25, "timeout": 0.0, "stuck": 0.25}
    with pytest.raises(ValueError, match="unknown outcome"):
        outcome_rates(["success", "crashed"])


def _record(agent: str, seed: int, outcome: str, length: float) -> EpisodeRecord:
    return EpisodeRecord(
        agent=agent,
        env_id="dpf_gym/Static300x150-v0",
        seed=seed,
        outcome=outcome,
        path_length_cm=length,
        shortest_length_cm=290.0,
        travel_time_s=length / 8.0,
        plan_time_s=0.01,
        plan_time_offline_s=0.004,
        plan_time_online_s=0.006,
        plan_cpu_s=0.01,
        nodes_expanded=100 + seed,
        switches=0,
        switches_link=0,
        replans=0,
        collisions=int(outcome == "collision"),
        min_clearance_cm=1.0,
        mean_clearance_cm=10.0,
        smoothness=0.5,
        steps=int(length / 0.8),
    )


def test_summarize_groups_by_env_and_agent_and_separates_successes():
    records = [
        _record("astar", 0, "success", 300.0),
        _record("astar", 1, "success", 310.0),
        _record("astar", 2, "collision", 50.0),
        _record("pf", 0, "stuck", 120.0),
    ]
    summary = summarize(records)
    astar = summary["dpf_gym/Static300x150-v0"]["astar"]
    assert astar["episodes"] == 3
    assert astar["counts"] == {"success": 2, "collision": 1, "timeout": 0, "stuck": 0}
    assert astar["failure_rate"] == pytest.approx(1 / 3)
    # a collided run stopped short: the success statistics leave it out
    assert astar["metrics"]["path_length_cm"]["success"]["mean"] == 305.0
    assert astar["metrics"]["path_length_cm"]["all"]["mean"] == pytest.approx(220.0)
    assert astar["metrics"]["nodes_expanded"]["all"]["median"] == 101.0
    # SPL: (290/300 + 290/310 + 0) / 3; the Wilson interval of 2 of 3
    assert astar["spl"] == pytest.approx((290 / 300 + 290 / 310) / 3)
    low, high = astar["rate_ci"]["success"]
    assert (round(low, 3), round(high, 3)) == (0.208, 0.939)
    pf = summary["dpf_gym/Static300x150-v0"]["pf"]
    assert pf["rates"]["stuck"] == 1.0
    assert pf["metrics"]["path_length_cm"]["success"]["n"] == 0
