"""One run at a time per results folder: an advisory lock that names its holder.

Two ``dpf-gym compare`` or ``sweep`` runs into the same ``--out`` would both play every
episode and race on ``records.csv``; the second is refused, naming the first's PID. The lock is
``flock`` on ``OUT/.lock`` (released by the kernel when the holder exits, however it exits), so
a killed run never leaves a stale lock. Where ``fcntl`` does not exist (Windows) folders are
not locked.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import IO

from dpf_gym.evaluation.errors import EvaluationError

__all__ = ["LOCK_NAME", "hold_folder", "release_folder"]

#: the lock file inside a results folder
LOCK_NAME = ".lock"

#: folders this process holds, resolved path -> open lock file
_HELD: dict[Path, IO[str]] = {}


def hold_folder(folder: str | os.PathLike) -> None:
    """Take ``folder``'s lock for this process (a no-op when it already holds it).

    Raises:
        EvaluationError: another process holds it; the message names its PID.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows: no advisory locks
        return
    key = Path(folder).resolve()
    if key in _HELD:
        return
    handle = open(key / LOCK_NAME, "a+")  # noqa: SIM115 - held open while the run lasts
    try:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.seek(0)
        holder = handle.read().strip() or "unknown"
        handle.close()
        raise EvaluationError(
            f"{folder} is in use by another run (PID {holder}); wait for it to finish, "
            "or use another --out folder"
        ) from None
    handle.seek(0)
    handle.truncate()
    handle.write(f"{os.getpid()}\n")
    handle.flush()
    _HELD[key] = handle


def release_folder(folder: str | os.PathLike) -> None:
    """Give ``folder``'s lock back (a no-op when this process does not hold it)."""
    handle = _HELD.pop(Path(folder).resolve(), None)
    if handle is not None:
        handle.close()
