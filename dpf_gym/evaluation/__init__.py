"""Evaluation: episode runner, metric records, comparison sweeps, statistics, tables, plots.

* :func:`run_episode`: one agent, one env id, one seed -> one :class:`EpisodeRecord`.
* :func:`make_plan`, :func:`sweep`, :func:`run_compare`: every agent over the same seeds,
  resumable and parallel (``dpf-gym compare``).
* :func:`summarize`, :func:`describe`, :func:`bootstrap_mean_ci`: the statistics.
* :mod:`~dpf_gym.evaluation.report`, :mod:`~dpf_gym.evaluation.plots`,
  :mod:`~dpf_gym.evaluation.animation`: tables, figures, GIF (matplotlib loads only there).
"""

from dpf_gym.evaluation.compare import (
    CompareError,
    ComparePlan,
    Job,
    make_plan,
    run_compare,
    sweep,
)
from dpf_gym.evaluation.records import (
    OUTCOMES,
    RECORD_FIELDS,
    TIMING_FIELDS,
    EpisodeRecord,
    read_records,
    write_records,
)
from dpf_gym.evaluation.runner import run_episode
from dpf_gym.evaluation.stats import bootstrap_mean_ci, describe, summarize

__all__ = [
    "CompareError",
    "ComparePlan",
    "EpisodeRecord",
    "Job",
    "OUTCOMES",
    "RECORD_FIELDS",
    "TIMING_FIELDS",
    "bootstrap_mean_ci",
    "describe",
    "make_plan",
    "read_records",
    "run_compare",
    "run_episode",
    "summarize",
    "sweep",
    "write_records",
]
