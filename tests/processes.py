"""Process helpers for the tests that signal or kill a run (Linux: pgrep and /proc)."""

from __future__ import annotations

import subprocess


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
