"""One record per episode: the metrics every agent is scored on (DESIGN.md, "Metrics")."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

__all__ = ["EpisodeRecord", "OUTCOMES", "RECORD_FIELDS"]

#: possible episode outcomes
OUTCOMES = ("success", "collision", "timeout", "stuck")


@dataclass(frozen=True)
class EpisodeRecord:
    """The scored result of one episode of one agent on one env id and seed."""

    agent: str
    env_id: str
    seed: int
    outcome: str
    path_length_cm: float
    travel_time_s: float
    plan_time_s: float
    nodes_expanded: int
    switches: int
    replans: int
    collisions: int
    min_clearance_cm: float
    mean_clearance_cm: float
    smoothness: float
    steps: int

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


#: column order of records.csv
RECORD_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(EpisodeRecord))
