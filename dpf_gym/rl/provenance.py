"""Where a run ran, for its record, and the shipped layout of a finished run's files."""

from __future__ import annotations

import platform
import shutil
from pathlib import Path
from typing import Any

__all__ = ["export_policy", "provenance"]


def _versions() -> dict[str, str]:
    import gymnasium
    import numpy
    import stable_baselines3
    import torch

    import dpf_gym

    return {
        "python": platform.python_version(),
        "dpf_gym": dpf_gym.__version__,
        "gymnasium": gymnasium.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "numpy": numpy.__version__,
    }


def provenance() -> dict[str, Any]:
    """What a run record says about where it ran: library ``versions`` and the ``machine``."""
    return {
        "versions": _versions(),
        "machine": {"platform": platform.platform(), "cpu_count": _cpu_count()},
    }


def _cpu_count() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def export_policy(
    run_dir: str | Path,
    policy_dir: str | Path,
    stem: str,
    figure_dir: str | Path | None = None,
) -> list[Path]:
    """Copy a training run's files into ``policy_dir`` under ``stem`` (the shipped layout).

    ``model.zip`` -> ``STEM.zip``, ``config.json`` -> ``STEM.config.json``,
    ``vecnormalize.pkl`` -> ``STEM.vecnormalize.pkl``, ``learning_curve.json`` ->
    ``STEM.learning_curve.json``, ``hyperparameters.json`` -> ``STEM.hyperparameters.json``; with ``figure_dir``, ``learning_curve.png`` ->
    ``figure_dir/learning_curve_STEM.png``. Returns the written paths.
    """
    run_dir, policy_dir = Path(run_dir), Path(policy_dir)
    policy_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for source, suffix in (
        ("model.zip", "zip"),
        ("config.json", "config.json"),
        ("vecnormalize.pkl", "vecnormalize.pkl"),
        ("learning_curve.json", "learning_curve.json"),
        ("hyperparameters.json", "hyperparameters.json"),
    ):
        if (run_dir / source).exists():
            target = policy_dir / f"{stem}.{suffix}"
            shutil.copyfile(run_dir / source, target)
            written.append(target)
    if figure_dir is not None and (run_dir / "learning_curve.png").exists():
        figure = Path(figure_dir) / f"learning_curve_{stem}.png"
        figure.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(run_dir / "learning_curve.png", figure)
        written.append(figure)
    if not (policy_dir / f"{stem}.zip").exists():
        raise FileNotFoundError(f"{run_dir} holds no model.zip; is it a `dpf-gym train` run?")
    return written
