"""Potential fields on the static grid and around perceived moving bodies (arrays in, arrays out).

The repulsive potential is Khatib's (1986), written on the *surface clearance* ``rho`` (cm
between the robot's disc and the nearest obstacle surface)::

    U_rep(rho) = 1/2 * k_rep * (1/rho - 1/d0)**2     for rho < d0, else 0
    F_rep(rho) = -grad U_rep = k_rep * (1/rho - 1/d0) / rho**2 * n

with ``n`` the unit vector pointing *away* from the obstacle (``curPos - obs``). This is the
project's correction of the paper (docs/design.md, "Dynamic D-PF as implemented": the paper's errata): Algorithm 2's ``1/distance - d0``
becomes ``1/rho - 1/d0``, the force acts only inside ``d0``, and eq. 3's direction
``obs - curPos`` (which would attract) is reversed. ``k_rep`` is in cm^2, so ``U_rep`` is
dimensionless and ``integral U_rep ds`` along a path is in cm: that is the ``f_obs`` of the
paper's eq. 6, added to the length ``l(p)``. ``rho`` is floored at ``rho_min_cm`` so the
potential stays finite on contact.

Static part: :func:`static_field` runs one exact Euclidean distance transform
(``scipy.ndimage.distance_transform_edt`` with ``return_indices``) of the occupancy grid,
padded by one occupied ring for the map edge, and returns per cell the clearance of its
centre (cm, the same convention as :func:`dpf_gym.grid.inflate`) and the unit vector away
from the nearest occupied cell. Everything else is a table lookup; no per-cell Python loop.

Moving part: perceived bodies (position, velocity, bounding radius; the observation's
``obstacles_*`` arrays) with an optional short constant-velocity prediction. The per-step
kernels run in numba.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy import ndimage

__all__ = [
    "StaticField",
    "static_field",
    "repulsive_potential",
    "static_repulsion",
    "moving_repulsion",
    "sample_grid",
    "moving_path_potential",
]


@dataclass(frozen=True)
class StaticField:
    """The static layer as a distance field.

    Attributes:
        clearance_cm: ``(H, W)`` float64: distance from each cell centre to the nearest
            occupied cell (or map edge), minus half a cell, in cm (0 on occupied cells).
        away: ``(H, W, 2)`` float64: unit vector ``(x, y)`` pointing from the nearest occupied
            cell to the cell (the direction of ``grad clearance``); zero on occupied cells.
        resolution_cm: cell size.
        origin_cm: ``(2,)`` world position of the grid's lower-left corner.
    """

    clearance_cm: np.ndarray
    away: np.ndarray
    resolution_cm: float
    origin_cm: np.ndarray

    def inflated(self, radius_cm: float) -> np.ndarray:
        """Cells whose centre lies within ``radius_cm`` of a block: :func:`dpf_gym.grid.inflate`."""
        return self.clearance_cm < radius_cm


def static_field(
    occupancy: np.ndarray, resolution_cm: float, origin_cm: np.ndarray | None = None
) -> StaticField:
    """Distance transform of ``occupancy`` (True = block) with the map edge as a block."""
    occupancy = np.asarray(occupancy, dtype=bool)
    padded = np.pad(occupancy, 1, mode="constant", constant_values=True)
    distance, (rows, cols) = ndimage.distance_transform_edt(~padded, return_indices=True)
    distance = distance[1:-1, 1:-1]
    n_rows, n_cols = occupancy.shape
    own_rows = np.arange(1, n_rows + 1)[:, None]
    own_cols = np.arange(1, n_cols + 1)[None, :]
    away = np.empty((n_rows, n_cols, 2), np.float64)
    away[..., 0] = own_cols - cols[1:-1, 1:-1]
    away[..., 1] = own_rows - rows[1:-1, 1:-1]
    with np.errstate(invalid="ignore", divide="ignore"):
        away /= np.where(distance > 0, distance, 1.0)[..., None]
    clearance = np.where(occupancy, 0.0, (distance - 0.5) * float(resolution_cm))
    origin = np.zeros(2) if origin_cm is None else np.asarray(origin_cm, dtype=np.float64)
    return StaticField(
        clearance_cm=np.ascontiguousarray(clearance),
        away=np.ascontiguousarray(away),
        resolution_cm=float(resolution_cm),
        origin_cm=origin.copy(),
    )


def repulsive_potential(
    surface_clearance_cm: np.ndarray, k_rep_cm2: float, d0_cm: float, rho_min_cm: float = 0.5
) -> np.ndarray:
    """Khatib's ``U_rep`` (dimensionless) of a clearance array (vectorised)."""
    rho = np.maximum(np.asarray(surface_clearance_cm, dtype=np.float64), rho_min_cm)
    u = 0.5 * k_rep_cm2 * (1.0 / rho - 1.0 / d0_cm) ** 2
    return np.where(rho < d0_cm, u, 0.0)


@njit(cache=True, nogil=True)
def sample_grid(
    values: np.ndarray, x_cm: float, y_cm: float, origin_x: float, origin_y: float, res: float
) -> float:
    """Value of the cell containing ``(x, y)`` (clipped into the grid)."""
    n_rows, n_cols = values.shape
    col = int(math.floor((x_cm - origin_x) / res))
    row = int(math.floor((y_cm - origin_y) / res))
    col = min(max(col, 0), n_cols - 1)
    row = min(max(row, 0), n_rows - 1)
    return values[row, col]


@njit(cache=True, nogil=True)
def static_repulsion(
    x_cm: float,
    y_cm: float,
    clearance_cm: np.ndarray,
    away: np.ndarray,
    origin_x: float,
    origin_y: float,
    res: float,
    robot_radius_cm: float,
    k_rep_cm2: float,
    d0_cm: float,
    rho_min_cm: float,
):
    """Khatib force ``(fx, fy)`` (1/cm) of the nearest static block at ``(x, y)``."""
    n_rows, n_cols = clearance_cm.shape
    col = min(max(int(math.floor((x_cm - origin_x) / res)), 0), n_cols - 1)
    row = min(max(int(math.floor((y_cm - origin_y) / res)), 0), n_rows - 1)
    rho = clearance_cm[row, col] - robot_radius_cm
    if rho >= d0_cm:
        return 0.0, 0.0
    rho = max(rho, rho_min_cm)
    magnitude = k_rep_cm2 * (1.0 / rho - 1.0 / d0_cm) / (rho * rho)
    return magnitude * away[row, col, 0], magnitude * away[row, col, 1]


@njit(cache=True, nogil=True)
def moving_repulsion(
    x_cm: float,
    y_cm: float,
    rel_pos: np.ndarray,
    vel: np.ndarray,
    radius: np.ndarray,
    mask: np.ndarray,
    robot_radius_cm: float,
    k_rep_cm2: float,
    d0_cm: float,
    rho_min_cm: float,
    predict_s: float,
    robot_vx: float,
    robot_vy: float,
):
    """Khatib force ``(fx, fy)`` (1/cm) of the perceived moving bodies.

    Each body repels from the point of closest approach within ``predict_s`` seconds,
    assuming both it and the robot keep their current velocities (a short constant-velocity
    prediction; ``predict_s = 0`` uses current positions only). The direction is from that
    predicted body position to the robot's predicted position at the same time.
    """
    fx = 0.0
    fy = 0.0
    for k in range(mask.shape[0]):
        if mask[k] < 0.5:
            continue
        dx = -rel_pos[k, 0]
        dy = -rel_pos[k, 1]
        dvx = robot_vx - vel[k, 0]
        dvy = robot_vy - vel[k, 1]
        t = 0.0
        speed2 = dvx * dvx + dvy * dvy
        if predict_s > 0.0 and speed2 > 1e-9:
            t = -(dx * dvx + dy * dvy) / speed2
            t = min(max(t, 0.0), predict_s)
        px = dx + dvx * t
        py = dy + dvy * t
        centre = math.hypot(px, py)
        rho = centre - radius[k] - robot_radius_cm
        if rho >= d0_cm:
            continue
        rho = max(rho, rho_min_cm)
        magnitude = k_rep_cm2 * (1.0 / rho - 1.0 / d0_cm) / (rho * rho)
        if centre > 1e-9:
            fx += magnitude * px / centre
            fy += magnitude * py / centre
    return fx, fy


@njit(cache=True, nogil=True)
def moving_path_potential(
    samples_cm: np.ndarray,
    arc_ahead_cm: np.ndarray,
    robot_x: float,
    robot_y: float,
    rel_pos: np.ndarray,
    vel: np.ndarray,
    radius: np.ndarray,
    mask: np.ndarray,
    robot_radius_cm: float,
    k_rep_cm2: float,
    d0_cm: float,
    rho_min_cm: float,
    speed_cm_s: float,
    predict_s: float,
    spacing_cm: float,
    out: np.ndarray,
) -> float:
    """``integral U_rep ds`` (cm) of the perceived bodies along path samples ahead.

    Sample ``i`` lies ``arc_ahead_cm[i]`` ahead of the robot along the path; the robot is
    assumed to reach it after ``arc / speed`` seconds, and each body is placed where it
    will be then under constant velocity, the prediction capped at ``predict_s``. Writes
    each sample's potential to ``out`` and returns the sum times ``spacing_cm``.
    """
    total = 0.0
    for i in range(samples_cm.shape[0]):
        t = min(arc_ahead_cm[i] / speed_cm_s, predict_s)
        u = 0.0
        for k in range(mask.shape[0]):
            if mask[k] < 0.5:
                continue
            bx = robot_x + rel_pos[k, 0] + vel[k, 0] * t
            by = robot_y + rel_pos[k, 1] + vel[k, 1] * t
            rho = math.hypot(samples_cm[i, 0] - bx, samples_cm[i, 1] - by)
            rho -= radius[k] + robot_radius_cm
            if rho < d0_cm:
                rho = max(rho, rho_min_cm)
                inv = 1.0 / rho - 1.0 / d0_cm
                u += 0.5 * k_rep_cm2 * inv * inv
        out[i] = u
        total += u
    return total * spacing_cm
