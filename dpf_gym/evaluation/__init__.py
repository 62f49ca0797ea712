"""Evaluation: episode runner, metric records, comparison sweeps, tables and plots."""

from dpf_gym.evaluation.records import OUTCOMES, RECORD_FIELDS, EpisodeRecord
from dpf_gym.evaluation.runner import run_episode

__all__ = ["EpisodeRecord", "OUTCOMES", "RECORD_FIELDS", "run_episode"]
