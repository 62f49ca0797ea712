"""Checks of a fixed world's geometry, made when the env is built so that an impossible
world fails at construction rather than at the first reset: start and goal in free space
and connected, every moving body clear of the blocks and the map edge."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dpf_gym.config import MovingBodyConfig
from dpf_gym.grid import cm_to_cell
from dpf_gym.physics import body_path_is_free, wall_rects
from dpf_gym.planning import distance_field

__all__ = ["check_bodies", "check_endpoints"]


def check_endpoints(prior: dict[str, Any], start: np.ndarray, goal: np.ndarray) -> None:
    """Raise ValueError unless start and goal lie in the map, outside the inflated blocks,
    and are connected in the inflated static map."""
    width, height = prior["width_cm"], prior["height_cm"]
    for name, point in (("start", start), ("goal", goal)):
        if not (0.0 <= point[0] <= width and 0.0 <= point[1] <= height):
            raise ValueError(
                f"{name} {tuple(point.round(2))} cm is outside the {width:g}x{height:g} cm map; "
                f"move {name}_cm inside it"
            )
        cell = tuple(cm_to_cell(point, prior))
        if prior["inflated"][cell]:
            raise ValueError(
                f"{name} {tuple(point.round(2))} cm is inside an inflated block (the robot's "
                f"{prior['robot_radius_cm']:g} cm disc would overlap a block or the map edge); "
                f"move {name}_cm into free space"
            )
    free = ~prior["inflated"]
    field = distance_field(free, tuple(cm_to_cell(goal, prior)))
    if not math.isfinite(field[tuple(cm_to_cell(start, prior))]):
        raise ValueError(
            f"start {tuple(start.round(2))} and goal {tuple(goal.round(2))} are disconnected in "
            "the inflated static map: no collision-free path exists; move one of them or "
            "remove blocks"
        )


def check_bodies(
    static_rects_cm: tuple, bodies: tuple[MovingBodyConfig, ...], prior: dict[str, Any]
) -> None:
    """Raise ValueError naming the first moving body whose start, or any leg of whose path,
    overlaps a static block or the map edge."""
    layout_rects = np.concatenate(
        [
            np.array(static_rects_cm, dtype=np.float64).reshape(-1, 4),
            wall_rects(prior["width_cm"], prior["height_cm"]),
        ]
    )
    for index, body in enumerate(bodies):
        hx, hy = body.half_extent_cm
        circle = body.shape == "circle"
        if body.motion in ("linear", "random_walk"):
            segments = [(body.position_cm, body.position_cm)]
        else:
            # each leg checked all along (a swept test), so a thin block between two
            # sample points cannot hide
            segments = list(zip(body.waypoints_cm[:-1], body.waypoints_cm[1:]))
        for (ax, ay), (bx, by) in segments:
            if not body_path_is_free(
                float(ax), float(ay), float(bx), float(by), hx, hy, circle, layout_rects
            ):
                where = f"({ax:.1f}, {ay:.1f})" + (
                    "" if (ax, ay) == (bx, by) else f"-({bx:.1f}, {by:.1f})"
                )
                raise ValueError(
                    f"moving body {index} ({body.motion}, {body.shape}) overlaps a static "
                    f"block or the map edge at {where} cm; move its "
                    "position_cm/waypoints_cm into free space"
                )
