"""What a world is built from: the moving bodies' arrays, the layout, the map edge.

All random draws of an episode are made before these are filled (by the env at reset), so a
:class:`WorldLayout` fixes the episode's world completely.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["BodyArrays", "WorldLayout", "MOTION_CODES", "wall_rects"]

#: motion model name -> code used by the compiled kernel
MOTION_CODES = {"linear": 0, "patrol": 1, "crossing": 2, "random_walk": 3}

_WALL_THICKNESS_CM = 50.0


@dataclass
class BodyArrays:
    """The moving bodies of one episode, one row each (all draws already made)."""

    position_cm: np.ndarray  # (K, 2)
    half_extent_cm: np.ndarray  # (K, 2): box half sizes; (r, r) for circles
    is_circle: np.ndarray  # (K,) bool
    motion: np.ndarray  # (K,) int: MOTION_CODES
    speed_cm_s: np.ndarray  # (K,)
    heading_rad: np.ndarray  # (K,)
    heading_noise_rad: np.ndarray  # (K,): std of the heading change per control step
    waypoints_cm: np.ndarray  # (K, P, 2), padded
    waypoint_arc_cm: np.ndarray  # (K, P): cumulative arc length at each waypoint
    n_waypoints: np.ndarray  # (K,) int
    arc_cm: np.ndarray  # (K,): position on the back-and-forth cycle, in [0, 2L)

    @property
    def count(self) -> int:
        return int(self.position_cm.shape[0])

    @property
    def bounding_radius_cm(self) -> np.ndarray:
        """Radius of the circle around each body (what a tracker reports)."""
        return np.where(self.is_circle, self.half_extent_cm[:, 0], np.hypot(*self.half_extent_cm.T))

    def copy(self) -> BodyArrays:
        return BodyArrays(**{k: np.array(v, copy=True) for k, v in self.__dict__.items()})

    @staticmethod
    def empty() -> BodyArrays:
        return BodyArrays(
            position_cm=np.zeros((0, 2)),
            half_extent_cm=np.zeros((0, 2)),
            is_circle=np.zeros(0, dtype=bool),
            motion=np.zeros(0, dtype=np.int64),
            speed_cm_s=np.zeros(0),
            heading_rad=np.zeros(0),
            heading_noise_rad=np.zeros(0),
            waypoints_cm=np.zeros((0, 2, 2)),
            waypoint_arc_cm=np.zeros((0, 2)),
            n_waypoints=np.zeros(0, dtype=np.int64),
            arc_cm=np.zeros(0),
        )


@dataclass
class WorldLayout:
    """Everything needed to build the world of one episode."""

    width_cm: float
    height_cm: float
    static_rects_cm: np.ndarray  # (M, 4) xmin, ymin, xmax, ymax
    robot_start_cm: np.ndarray  # (2,)
    robot_radius_cm: float
    max_speed_cm_s: float
    control_dt_s: float
    physics_substeps: int
    bodies: BodyArrays = field(default_factory=BodyArrays.empty)

    @property
    def wall_rects_cm(self) -> np.ndarray:
        return wall_rects(self.width_cm, self.height_cm)


def wall_rects(width_cm: float, height_cm: float) -> np.ndarray:
    """The four boxes just outside a map that form its edge, ``(4, 4)``."""
    w, h, t = width_cm, height_cm, _WALL_THICKNESS_CM
    return np.array(
        [[-t, -t, w + t, 0.0], [-t, h, w + t, h + t], [-t, 0.0, 0.0, h], [w, 0.0, w + t, h]],
        dtype=np.float64,
    )
