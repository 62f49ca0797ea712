"""What the robot perceives: a 2-D lidar and a tracker of moving bodies.

Both run in one compiled kernel per step (:func:`sense_kernel`, called by the env's
observation kernel) over the obstacle arrays of :mod:`dpf_gym.geometry`: no per-beam or
per-body Python loop.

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

from dpf_gym.geometry import cast_rays, ray_directions, segment_blocked, surface_distance

__all__ = ["beam_angles", "beam_directions", "sense_kernel"]


def beam_angles(n_beams: int) -> np.ndarray:
    """Beam directions in radians: beam 0 along +x, counter-clockwise, 360 degrees."""
    return np.linspace(0.0, 2.0 * math.pi, int(n_beams), endpoint=False)


def beam_directions(n_beams: int) -> np.ndarray:
    """Unit vectors of :func:`beam_angles`, ``(n_beams, 2)``, as :func:`sense_kernel` takes."""
    return ray_directions(beam_angles(n_beams))


@numba.njit(cache=True)
def sense_kernel(
    robot_x,
    robot_y,
    directions,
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
    """Lidar ranges and the tracked bodies into the ``*_out`` arrays (zeroed by the caller).

    ``blocking_rects`` are the static blocks plus the map edge (what the lidar hits);
    ``static_rects`` the blocks alone (what hides a body from the tracker). Returns the
    distance from the robot *centre* to the nearest obstacle surface.
    """
    cast_rays(
        robot_x,
        robot_y,
        directions,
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
