"""Evaluation: episode runner, metric records, comparison sweeps, statistics, tables, plots.

* :func:`run_episode`: one agent, one env id, one seed -> one :class:`EpisodeRecord`.
* :mod:`~dpf_gym.evaluation.env_specs`: env specs ``ID:KEY=VALUE...`` (an id with
  ``gym.make`` options) and their canonical names, which name the env in every record.
* :func:`make_plan`, :func:`run_compare`: every agent over the same seeds, resumable and
  parallel (``dpf-gym compare``).
* :func:`sweep` (:func:`make_sweep_plan`, :func:`run_sweep`): every agent over a grid of
  scenario factors, on a local pool or on Ray (``dpf-gym sweep``).
* The parts under both: :mod:`~dpf_gym.evaluation.plan` (what runs: the comparison's plan,
  with :mod:`~dpf_gym.evaluation.sweep_plan`, :mod:`~dpf_gym.evaluation.jobs` and the names
  of :mod:`~dpf_gym.evaluation.naming`), :mod:`~dpf_gym.evaluation.backends` (how it runs),
  :mod:`~dpf_gym.evaluation.results` (the folder), :mod:`~dpf_gym.evaluation.records`,
  :mod:`~dpf_gym.evaluation.stats`.
* :func:`summarize`, :func:`describe`, :func:`bootstrap_mean_ci`: the statistics.
* :mod:`~dpf_gym.evaluation.report` (with the paper's figures, :mod:`~dpf_gym.evaluation.paper`),
  :mod:`~dpf_gym.evaluation.plots`, :mod:`~dpf_gym.evaluation.animation`: tables, figures,
  GIF (matplotlib loads only there).
* :mod:`~dpf_gym.evaluation.explain`: why each failure failed (its causes, pictures and
  summary in ``explain_causes``, ``explain_pictures``, ``explain_summary``).
"""

import dpf_gym.rl  # noqa: F401 - registers the "rl" agent for every run built by name
from dpf_gym.evaluation.compare import run_compare
from dpf_gym.evaluation.errors import CompareError, EvaluationError, SweepInterrupted
from dpf_gym.evaluation.plan import ComparePlan, Job, SweepPlan, make_plan, make_sweep_plan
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
from dpf_gym.evaluation.sweeps import run_sweep, sweep

__all__ = [
    "CompareError",
    "ComparePlan",
    "EpisodeRecord",
    "EvaluationError",
    "Job",
    "OUTCOMES",
    "RECORD_FIELDS",
    "SweepInterrupted",
    "SweepPlan",
    "TIMING_FIELDS",
    "bootstrap_mean_ci",
    "describe",
    "make_plan",
    "make_sweep_plan",
    "read_records",
    "run_compare",
    "run_episode",
    "run_sweep",
    "summarize",
    "sweep",
    "write_records",
]
