"""A simple goal-seeking controller that acts from the observation and the map prior only.

Like Gymnasium's ``lunar_lander.heuristic``: a baseline that shows the env works, used by
``dpf-gym render``. It descends the static cost-to-go to the goal (one Dijkstra field on the
inflated prior) towards a point ``lookahead_cells`` ahead, and is blind to moving bodies.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dpf_gym.grid import cells_to_cm, cm_to_cell, inflate
from dpf_gym.planning import distance_field, path_from_field

__all__ = ["GoalSeeker"]


class GoalSeeker:
    """Follow the shortest static path to the goal (planned once per episode)."""

    def __init__(self, lookahead_cm: float = 8.0, margin_cm: float = 4.0) -> None:
        self.lookahead_cm = lookahead_cm
        self.margin_cm = margin_cm
        self._path_cm = np.zeros((0, 2))
        self._index = 0

    def reset(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        prior = info["map_prior"]
        free = ~inflate(
            prior["occupancy"], prior["robot_radius_cm"] + self.margin_cm, prior["resolution_cm"]
        )
        goal_cell = tuple(cm_to_cell(observation["goal"], prior))
        start_cell = tuple(cm_to_cell(observation["position"], prior))
        free[goal_cell] = free[start_cell] = True
        field = distance_field(free, goal_cell)
        if not np.isfinite(field[start_cell]):
            free = ~prior["inflated"]
            free[goal_cell] = free[start_cell] = True
            field = distance_field(free, goal_cell)
        path = path_from_field(field, free, start_cell)
        self._path_cm = cells_to_cm(path, prior)
        self._index = 0

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        position = observation["position"].astype(np.float64)
        path = self._path_cm
        last = True
        if len(path) == 0:
            target = observation["goal"].astype(np.float64)
        else:
            window = path[self._index : self._index + 200]
            nearest = self._index + int(np.argmin(np.hypot(*(window - position).T)))
            self._index = nearest
            ahead = min(nearest + int(self.lookahead_cm / 1.0), len(path) - 1)
            target = path[ahead]
            last = ahead == len(path) - 1
        delta = target - position
        distance = float(np.hypot(*delta))
        if distance < 1e-9:
            return np.zeros(2, dtype=np.float32)
        speed = min(1.0, distance / 10.0) if last else 1.0
        return (delta / distance * speed).astype(np.float32)
