"""Planning algorithms on plain arrays (no env, no agents).

Grid search and distance fields (:mod:`~dpf_gym.planning.search`, compiled in
:mod:`~dpf_gym.planning.search_kernels`), potential fields (:mod:`~dpf_gym.planning.fields`),
perceived bodies against paths and grids (:mod:`~dpf_gym.planning.obstacles`), smoothing
(:mod:`~dpf_gym.planning.smoothing`), candidate paths (:mod:`~dpf_gym.planning.alternatives`)
with their overlap (:mod:`~dpf_gym.planning.overlap`) and the path-net
(:mod:`~dpf_gym.planning.path_net`), incremental search (:mod:`~dpf_gym.planning.dstar_lite`),
safe interval path planning on the bodies' known future (:mod:`~dpf_gym.planning.sipp`, the
oracle's, on the static grid of :mod:`~dpf_gym.planning.sipp_map`), and rectangles and
outlines of an occupancy grid (:mod:`~dpf_gym.planning.rectangles`).
"""

from __future__ import annotations

from dpf_gym.planning.alternatives import (
    CandidateSet,
    PathNet,
    build_path_net,
    candidate_paths,
    path_overlap,
)
from dpf_gym.planning.fields import StaticField, repulsive_potential, static_field
from dpf_gym.planning.obstacles import carve_disc, first_conflict, stamp_discs, wait_to_clear
from dpf_gym.planning.search import (
    METHODS,
    PathResult,
    distance_field,
    path_from_field,
    path_length,
    path_to_cm,
    shortest_path,
)
from dpf_gym.planning.smoothing import (
    polyline_length,
    resample_polyline,
    segment_is_free,
    segments_free,
    shortcut_path,
    taut_path,
)

__all__ = [
    "METHODS",
    "PathResult",
    "distance_field",
    "path_from_field",
    "path_length",
    "path_to_cm",
    "shortest_path",
    # fields
    "StaticField",
    "static_field",
    "repulsive_potential",
    # obstacles
    "first_conflict",
    "wait_to_clear",
    "stamp_discs",
    "carve_disc",
    # alternatives and the path-net
    "CandidateSet",
    "PathNet",
    "candidate_paths",
    "build_path_net",
    "path_overlap",
    # smoothing
    "shortcut_path",
    "taut_path",
    "segment_is_free",
    "segments_free",
    "polyline_length",
    "resample_polyline",
]
