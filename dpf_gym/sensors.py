"""What the robot perceives: a 2-D lidar and a tracker of moving bodies.

Both run in one compiled kernel per step (:func:`sense`) over the obstacle arrays of
:mod:`dpf_gym.geometry`: no per-beam or per-body Python loop.

* Lidar: ``n_beams`` rays from the robot centre, evenly spread over 360 degrees, beam 0
  along +x and counter-clockwise; each range is the distance from the robot centre to the
  first static block, moving body or map edge, capped at the lidar range.
* Tracker: the moving bodies whose surface lies within the tracking range of the robot
  centre and whose centre is in line of sight (not hidden behind a static block), nearest
  first, as fixed-size arrays with a validity mask. What is reported is what a tracker on a
  real robot estimates now: relative position, velocity and a bounding radius; never the
  future trajectory.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from dpf_gym.geometry import cast_rays, segment_blocked, surface_distance

__all__ = ["Lidar", "SensorFrame", "sense", "beam_angles"]


def beam_angles(n_beams: int) -> np.ndarray:
    """Beam directions in radians: beam 0 along +x, counter-clockwise, 360 degrees."""
    return np.linspace(0.0, 2.0 * math.pi, int(n_beams), endpoint=False)


@numba.njit(cache=True)
def _sense_kernel(
    robot_x,
    robot_y,
    angles,
    lidar_range,
    blocking_rects,
    static_rects,
    body_pos,
    body_half,
    body_circle,
    body_vel,
    body_radius,
    tracking_range,
    lidar_out,
    rel_out,
    vel_out,
    radius_out,
    mask_out,
):
    cast_rays(
        robot_x,
        robot_y,
        angles,
        lidar_range,
        blocking_rects,
        body_pos,
        body_half,
        body_circle,
        lidar_out,
    )
    n = body_pos.shape[0]
    distance = np.empty(n)
    for k in range(n):
        d = math.hypot(body_pos[k, 0] - robot_x, body_pos[k, 1] - robot_y) - body_radius[k]
        if d > tracking_range or segment_blocked(
            robot_x, robot_y, body_pos[k, 0], body_pos[k, 1], static_rects
        ):
            distance[k] = math.inf
        else:
            distance[k] = d
    order = np.argsort(distance, kind="mergesort")  # stable: ties go to the lower index
    slots = mask_out.shape[0]
    for i in range(min(n, slots)):
        k = order[i]
        if distance[k] == math.inf:
            break
        rel_out[i, 0] = body_pos[k, 0] - robot_x
        rel_out[i, 1] = body_pos[k, 1] - robot_y
        vel_out[i, 0] = body_vel[k, 0]
        vel_out[i, 1] = body_vel[k, 1]
        radius_out[i] = body_radius[k]
        mask_out[i] = 1.0
    return surface_distance(robot_x, robot_y, blocking_rects, body_pos, body_half, body_circle)


class SensorFrame:
    """One step's perception (float32 arrays) and the robot's clearance."""

    __slots__ = (
        "lidar_cm",
        "relative_position_cm",
        "velocity_cm_s",
        "radius_cm",
        "mask",
        "surface_cm",
    )

    def __init__(self, n_beams: int, max_tracked: int) -> None:
        self.lidar_cm = np.empty(n_beams, dtype=np.float32)
        self.relative_position_cm = np.zeros((max_tracked, 2), dtype=np.float32)
        self.velocity_cm_s = np.zeros((max_tracked, 2), dtype=np.float32)
        self.radius_cm = np.zeros(max_tracked, dtype=np.float32)
        self.mask = np.zeros(max_tracked, dtype=np.float32)
        self.surface_cm = math.inf


def sense(
    robot_cm: tuple[float, float],
    angles_rad: np.ndarray,
    lidar_range_cm: float,
    blocking_rects: np.ndarray,
    static_rects: np.ndarray,
    body_pos: np.ndarray,
    body_half: np.ndarray,
    body_circle: np.ndarray,
    body_vel: np.ndarray,
    body_radius: np.ndarray,
    tracking_range_cm: float,
    max_tracked: int,
) -> SensorFrame:
    """Lidar, tracked bodies and distance to the nearest surface from the robot centre.

    ``blocking_rects`` are the static blocks plus the map edge (what the lidar hits);
    ``static_rects`` the blocks alone (what hides a body from the tracker).
    ``surface_cm`` is the distance from the robot *centre* to the nearest obstacle surface.
    """
    frame = SensorFrame(angles_rad.shape[0], max_tracked)
    frame.surface_cm = _sense_kernel(
        robot_cm[0],
        robot_cm[1],
        angles_rad,
        lidar_range_cm,
        blocking_rects,
        static_rects,
        body_pos,
        body_half,
        body_circle,
        body_vel,
        body_radius,
        tracking_range_cm,
        frame.lidar_cm,
        frame.relative_position_cm,
        frame.velocity_cm_s,
        frame.radius_cm,
        frame.mask,
    )
    return frame


class Lidar:
    """A standalone planar 360-degree lidar (the env uses :func:`sense`, which fuses it)."""

    def __init__(self, n_beams: int, range_cm: float) -> None:
        self.n_beams = int(n_beams)
        self.range_cm = float(range_cm)
        self.angles_rad = beam_angles(n_beams)

    def scan(
        self,
        origin_cm: np.ndarray,
        rects: np.ndarray,
        body_pos: np.ndarray | None = None,
        body_half: np.ndarray | None = None,
        body_circle: np.ndarray | None = None,
    ) -> np.ndarray:
        """Ranges in cm, ``(n_beams,)`` float64."""
        if body_pos is None:
            body_pos, body_half, body_circle = np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, bool)
        out = np.empty(self.n_beams, dtype=np.float64)
        cast_rays(
            float(origin_cm[0]),
            float(origin_cm[1]),
            self.angles_rad,
            self.range_cm,
            np.ascontiguousarray(rects, dtype=np.float64),
            body_pos,
            body_half,
            body_circle,
            out,
        )
        return out
