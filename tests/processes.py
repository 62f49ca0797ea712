"""Process helpers for the tests that signal or kill a run (Linux: pgrep and /proc)."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path


def children(pid: int) -> list[int]:
    """The PIDs of ``pid``'s direct children."""
    found = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    return [int(line) for line in found.split()]


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie has ended)."""
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


def wait_for_episodes(records: Path, episodes: int, timeout_s: float = 120.0) -> None:
    """Wait until the ``records.csv`` at ``records`` holds ``episodes`` rows, or the time is up."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if records.exists() and len(records.read_text().splitlines()) > episodes:
            return
        time.sleep(0.2)
