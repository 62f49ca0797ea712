"""Planning algorithms on plain arrays (no env, no agents): grid search and distance fields."""

from __future__ import annotations

from dpf_gym.planning.search import (
    METHODS,
    PathResult,
    distance_field,
    path_from_field,
    path_length,
    path_to_cm,
    shortest_path,
)

__all__ = [
    "METHODS",
    "PathResult",
    "distance_field",
    "path_from_field",
    "path_length",
    "path_to_cm",
    "shortest_path",
]
