"""The results folder of a run: ``config.json`` (what ran), ``records.csv`` (the episodes),
resume, and the refusal of a folder that holds another configuration.

A plan (:class:`~dpf_gym.evaluation.plan.ComparePlan` or
:class:`~dpf_gym.evaluation.plan.SweepPlan`) tells this module what it stores
(``to_json()``), how its keys are called in a message (``config_labels()``) and the factor
columns of its records (``extra_fields``).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Protocol

from dpf_gym.evaluation.errors import EvaluationError
from dpf_gym.evaluation.folder_lock import hold_folder, release_folder
from dpf_gym.evaluation.records import RecordsFileError, read_rows

__all__ = [
    "CONFIG_NAME",
    "RECORDS_NAME",
    "StoredPlan",
    "config_differences",
    "jsonable",
    "prepare_out_dir",
    "run_files",
]

RECORDS_NAME = "records.csv"
CONFIG_NAME = "config.json"


class StoredPlan(Protocol):
    """What a results folder needs of a plan."""

    extra_fields: tuple[str, ...]

    def to_json(self) -> dict[str, Any]: ...

    def config_labels(self) -> dict[str, str]: ...


def run_files(out_dir: Path, figures: list[str]) -> dict[str, Path]:
    """Every file a finished compare or sweep leaves in ``out_dir``, by name: records,
    configuration, summary, report, and the named figures."""
    files = {
        "records": out_dir / RECORDS_NAME,
        "config": out_dir / CONFIG_NAME,
        "summary": out_dir / "summary.json",
        "report": out_dir / "report.md",
    }
    files.update({name: out_dir / name for name in figures})
    return files


def prepare_out_dir(out_dir: str | os.PathLike, plan: StoredPlan) -> int:
    """Create ``out_dir`` or check that it holds this plan's run; returns episodes done.

    Writes ``config.json`` for a new folder. A folder whose ``config.json`` (or whose
    ``records.csv`` without a ``config.json``) belongs to another configuration is refused,
    so that a resume never mixes two runs.

    Raises:
        EvaluationError: the folder holds another run (the message says what differs).
    """
    from dpf_gym.outputs import OutputPathError, prepare_folder

    out_dir = Path(out_dir)
    try:
        prepare_folder(out_dir, "--out")
    except OutputPathError as error:
        raise EvaluationError(str(error)) from None
    hold_folder(out_dir)
    try:
        return _check_or_start(out_dir, plan)
    except BaseException:
        release_folder(out_dir)
        raise


def _run_kind(config: Any) -> str | None:
    """``"compare"`` or ``"sweep"`` for a configuration these commands wrote; None for any
    other JSON (a ``dpf-gym train`` run's, a user's)."""
    if not isinstance(config, dict) or "format" not in config or "agents" not in config:
        return None
    if config.get("kind") == "sweep" and "factors" in config:
        return "sweep"
    return "compare" if "env_ids" in config and "kind" not in config else None


def _check_or_start(out_dir: Path, plan: StoredPlan) -> int:
    config_path = out_dir / CONFIG_NAME
    records_path = out_dir / RECORDS_NAME
    wanted = plan.to_json()
    if config_path.exists():
        try:
            stored = json.loads(config_path.read_text())
        except (OSError, json.JSONDecodeError) as error:
            raise EvaluationError(
                f"{config_path} is unreadable ({error}); delete it or use another --out"
            ) from None
        kind, stored_kind = _run_kind(wanted), _run_kind(stored)
        if stored_kind != kind:
            what = f"a {stored_kind} run's" if stored_kind else "not a compare or sweep run's"
            raise EvaluationError(
                f"{out_dir} holds another configuration ({config_path} is {what}, and is "
                "kept as it is); use another --out folder for this run"
            )
        differences = config_differences(stored, wanted, plan.config_labels())
        if differences and not _holds_episodes(records_path, plan):
            # nothing was run under the stored configuration: nothing to lose by reusing it
            config_path.write_text(json.dumps(wanted, indent=2) + "\n")
            differences = []
        if differences:
            raise EvaluationError(
                f"{out_dir} holds results of another configuration ({'; '.join(differences)}); "
                "rerun with the same options to resume it, or use another --out folder"
            )
    elif records_path.exists() and records_path.stat().st_size > 0:
        raise EvaluationError(
            f"{records_path} exists but {config_path} does not, so its configuration is "
            "unknown; use another --out folder or delete that file"
        )
    else:
        config_path.write_text(json.dumps(wanted, indent=2) + "\n")
    try:
        rows = read_rows(records_path, extra_fields=tuple(plan.extra_fields))
    except RecordsFileError as error:
        raise EvaluationError(f"cannot resume: {error}") from None
    return len({(extra, r.env_id, r.agent, r.seed) for extra, r in rows})


def _holds_episodes(records_path: Path, plan: StoredPlan) -> bool:
    """Whether ``records_path`` holds at least one finished episode (an unreadable file
    counts as holding some, so that it is never silently replaced)."""
    if not records_path.exists() or records_path.stat().st_size == 0:
        return False
    try:
        return bool(read_rows(records_path, extra_fields=tuple(plan.extra_fields)))
    except RecordsFileError:
        return True


#: configuration keys whose order carries no meaning (a resume with ``--agents b,a`` is the
#: run started with ``--agents a,b``)
_UNORDERED_KEYS = ("agents", "agents_by_env")


def _canonical(key: str, value: Any) -> Any:
    if key not in _UNORDERED_KEYS:
        return value
    if isinstance(value, dict):
        return {k: sorted(v) if isinstance(v, list) else v for k, v in value.items()}
    return sorted(value) if isinstance(value, list) else value


def config_differences(
    stored: dict[str, Any], wanted: dict[str, Any], labels: dict[str, str]
) -> list[str]:
    """``"label: stored X, now Y"`` for every key of ``wanted`` that ``stored`` differs on
    (the order of the agents is not a difference)."""
    return [
        f"{labels.get(key, key)}: stored {stored.get(key)!r}, now {wanted[key]!r}"
        for key in wanted
        if _canonical(key, stored.get(key)) != _canonical(key, wanted[key])
    ]


def jsonable(value: Any) -> Any:
    """JSON-safe copy: NaN and infinities become null, numpy scalars plain numbers."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
