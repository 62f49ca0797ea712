"""Output folders and files: checked (and created) before any work is spent on them."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["OutputPathError", "prepare_folder", "prepare_parent"]


class OutputPathError(ValueError):
    """An output path that cannot be written: a file in the way, or no permission."""


def _blocking_file(path: Path) -> Path | None:
    """The first existing non-folder among ``path`` and its parents, if any."""
    for candidate in (path, *path.parents):
        if candidate.exists():
            return None if candidate.is_dir() else candidate
    return None


def prepare_folder(
    path: str | Path, option: str = "--out", given: str | Path | None = None
) -> Path:
    """Create the folder ``path`` (and its parents) or raise :class:`OutputPathError`.

    The message names ``option`` with the value the user gave (``given``, default ``path``),
    what is in the way and what to do.
    """
    if not str(path).strip():
        raise OutputPathError(
            f"{option} is empty; give a folder name (an empty {option} would write into the "
            "current folder)"
        )
    folder = Path(path)
    shown = f"{option} {given if given is not None else folder}"
    blocker = _blocking_file(folder)
    if blocker is not None:
        raise OutputPathError(
            f"{shown}: {blocker} is a file, not a folder; choose another {option}"
        )
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        reason = error.strerror or str(error)
        raise OutputPathError(
            f"{shown}: {folder} cannot be created ({reason}); choose a place you can write to"
        ) from None
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputPathError(f"{shown}: {folder} is not writable; choose a place you can write to")
    return folder


def prepare_parent(path: str | Path, option: str = "--out") -> Path:
    """Make sure the file ``path`` can be written: its folder exists and is writable."""
    if not str(path).strip():
        raise OutputPathError(f"{option} is empty; give a file name")
    file_path = Path(path)
    if file_path.is_dir():
        raise OutputPathError(f"{option} {file_path} is a folder; give a file name")
    prepare_folder(file_path.parent, option, given=file_path)
    return file_path
