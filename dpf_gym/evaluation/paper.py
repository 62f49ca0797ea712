"""The paper's figures (Tables I and II) and, one line each, where ours differ and why."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

__all__ = ["DYNAMIC_ENV", "PAPER_TABLE_I", "PAPER_TABLE_II", "STATIC_ENV", "difference_notes"]

STATIC_ENV = "dpf_gym/Static300x150-v0"
DYNAMIC_ENV = "dpf_gym/Dynamic600x600-v0"

#: Table I of the paper (static 300x150 cm map, 100 runs): our agent -> its row
PAPER_TABLE_I: dict[str, dict[str, Any]] = {
    "astar": {"method": "A*", "time_s": 3.40, "nodes": 311, "length_cm": 350.0},
    "dijkstra": {"method": "Dijkstra", "time_s": 7.88, "nodes": 453, "length_cm": 365.0},
    # our Dynamic D-PF stands in the paper's Dijkstra-PF row
    "dpf": {"method": "Dijkstra-PF", "time_s": 6.04, "nodes": 440, "length_cm": 335.0},
}

#: Table II of the paper (Dynamic D-PF, 600x600 cm, robot 8 cm/s, 50 runs)
PAPER_TABLE_II: dict[str, dict[str, float]] = {
    "time_s": {"std": 2.2, "mean": 114.5, "median": 113.2, "min": 112.0},
    "nodes": {"std": 34.6, "mean": 1040.0, "median": 1025.0, "min": 1004.0},
    "length_cm": {"std": 18.3, "mean": 820.0, "median": 810.0, "min": 800.0},
}


def _mean(summary: Mapping[str, Any], env_id: str, agent: str, name: str, subset="success"):
    entry = summary.get(env_id, {}).get(agent)
    if entry is None:
        return None
    value = entry["metrics"][name][subset]["mean"]
    return None if value is None or math.isnan(value) else value


def difference_notes(
    summary: Mapping[str, Any], env_facts: Mapping[str, Mapping[str, Any]] | None = None
) -> dict[str, list[str]]:
    """One line per place where our figures differ from the paper's, and why.

    Args:
        summary: :func:`dpf_gym.evaluation.stats.summarize` of the sweep.
        env_facts: per env id, ``resolution_cm``, ``max_speed_cm_s``, ``free_cells`` and
            ``shortest_cm`` (the shortest collision-free path at reset), when known.

    Returns:
        ``{"table_i": [...], "table_ii": [...]}``; a table that was not run has no notes.
    """
    env_facts = env_facts or {}
    notes: dict[str, list[str]] = {"table_i": [], "table_ii": []}
    if STATIC_ENV in summary:
        notes["table_i"] = _table_i_notes(summary, env_facts.get(STATIC_ENV, {}))
    if DYNAMIC_ENV in summary and "dpf" in summary[DYNAMIC_ENV]:
        notes["table_ii"] = _table_ii_notes(summary, env_facts.get(DYNAMIC_ENV, {}))
    return notes


def _table_i_notes(summary: Mapping[str, Any], facts: Mapping[str, Any]) -> list[str]:
    """Where our static-map figures differ from the paper's Table I."""
    speed = facts.get("max_speed_cm_s", 8.0)
    out: list[str] = []
    out.append(
        "Time: the paper's 3.40-7.88 s cannot be driving time (335-365 cm at "
        f"{speed:g} cm/s takes {335 / speed:.0f}-{365 / speed:.0f} s), so it is likely "
        "their planning/visualisation wall time; our travel time is simulated driving "
        "time, our plan time is wall-clock time inside the agent's reset and predict."
    )
    resolution = facts.get("resolution_cm")
    free = facts.get("free_cells")
    grid = (
        f" on a {resolution:g} cm grid ({free} free cells after inflation)"
        if resolution is not None and free is not None
        else ""
    )
    out.append(
        "Nodes: the paper does not define its node count; ours is the number of cells "
        f"closed by the search{grid}, summed over every search of the episode, so it "
        "scales with the grid resolution and with replanning."
    )
    astar = _mean(summary, STATIC_ENV, "astar", "path_length_cm")
    dijkstra = _mean(summary, STATIC_ENV, "dijkstra", "path_length_cm")
    if astar is not None and dijkstra is not None:
        if abs(astar - dijkstra) <= 0.01 * max(astar, dijkstra):
            out.append(
                f"Length: A* ({astar:.1f} cm) and Dijkstra ({dijkstra:.1f} cm) are both "
                "optimal searches on the same grid and share one tracker, so they drive "
                "the same length; the paper's 350 vs 365 cm is not what two optimal "
                "searches give."
            )
        else:
            out.append(
                f"Length: our A* ({astar:.1f} cm) and Dijkstra ({dijkstra:.1f} cm) differ "
                "although both searches are optimal: equal-cost paths broken differently "
                "by tie-breaking, then tracked."
            )
    shortest = facts.get("shortest_cm")
    dpf = _mean(summary, STATIC_ENV, "dpf", "path_length_cm")
    if dpf is not None and astar is not None:
        if dpf > astar:
            out.append(
                f"Length: our D-PF ({dpf:.1f} cm) is longer than A* ({astar:.1f} cm), not "
                "shorter as the paper's 335 vs 350 cm: its path cost adds the repulsive "
                "potential (eq. 6), which trades length for clearance; a path shorter than "
                "the grid-optimal one is only possible by cutting corners."
            )
        else:
            out.append(
                f"Length: our D-PF ({dpf:.1f} cm) is as short as or shorter than A* "
                f"({astar:.1f} cm), as in the paper: its smoothed path cuts the grid's "
                "8-direction zig-zags."
            )
    if shortest is not None:
        where = "below" if shortest < 335 else ("within" if shortest <= 365 else "above")
        out.append(
            f"Length: the shortest grid path of our map is {shortest:.0f} cm (8-connected, "
            f"robot radius inflated; smoothing shortens it further), {where} the paper's "
            "335-365 cm: the paper does not publish its map, ours is a reconstruction of "
            "its size and layout, so lengths compare in ranking, not in value."
        )
    return out


def _table_ii_notes(summary: Mapping[str, Any], facts: Mapping[str, Any]) -> list[str]:
    """Where our Dynamic D-PF figures differ from the paper's Table II."""
    speed = facts.get("max_speed_cm_s", 8.0)
    out: list[str] = []
    travel = _mean(summary, DYNAMIC_ENV, "dpf", "travel_time_s")
    length = _mean(summary, DYNAMIC_ENV, "dpf", "path_length_cm")
    out.append(
        f"Time: the paper's 114.5 s is about 103 s of driving ({820 / speed:.0f} s for "
        f"820 cm at {speed:g} cm/s) plus decision time in ROS; our simulation waits for "
        "the planner, so travel time holds no decision time, which is the plan time "
        "column instead"
        + (f" (ours: {travel:.1f} s for {length:.0f} cm)." if travel and length else ".")
    )
    free = facts.get("free_cells")
    resolution = facts.get("resolution_cm")
    grid = (
        f" on a {resolution:g} cm grid with {free} free cells"
        if free is not None and resolution is not None
        else ""
    )
    out.append(
        "Cost (node): ours counts the cells closed by every search of an episode"
        f"{grid} (the candidate paths, the path-net and each replan included), so it is "
        "orders of magnitude above the paper's ~1040, whose count the paper does not "
        "define (a coarser graph, or one search only)."
    )
    shortest = facts.get("shortest_cm")
    if shortest is not None and length is not None:
        out.append(
            f"Length: the shortest grid path of our reconstructed map is {shortest:.0f} cm "
            f"and our D-PF drives {length:.0f} cm on average (paper: 820 cm); the spread "
            "comes from the ±5 cm start/goal jitter and from detours and switches around "
            "moving bodies."
        )
    std = summary[DYNAMIC_ENV]["dpf"]["metrics"]["travel_time_s"]["success"]["std"]
    if std is not None and not math.isnan(std) and std > 2 * PAPER_TABLE_II["time_s"]["std"]:
        out.append(
            f"Spread: our travel-time std ({std:.1f} s) exceeds the paper's 2.2 s because "
            "our moving bodies are drawn at random per seed (speeds, headings, phases), "
            "some runs wait or detour, others do not."
        )
    return out
