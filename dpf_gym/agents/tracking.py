"""The shared path tracker: a path in cm -> the normalised velocity command of the env.

Every planner agent hands its path to one :class:`PathTracker`, so the agents differ only in
how they plan. Each control step the tracker

1. projects the robot onto the path, searching a window of arc length around the last
   projection (so a path that doubles back on itself is not short-cut);
2. places a look-ahead point ("carrot") ``lookahead_cm`` further along the path (pure
   pursuit for a holonomic robot: the command points straight at it);
3. guards against corner cutting: if the straight segment robot -> carrot crosses a blocked
   cell of the *safety grid* (the static map inflated by the robot radius plus ``0.75``
   cell, so that every point of a free segment keeps the robot's disc off the blocks), the
   carrot is the farthest of ``GUARD_STEPS`` (16) evenly spaced look-aheads whose segment
   is free, then half the shortest; if none is free it is the robot's projection onto the
   path (drive back onto it). Earlier releases halved the look-ahead instead: rounding a
   corner, the carrot then jumped between the full and the half look-ahead step after
   step, and each jump turned the robot (docs/tuning_dpf_plus.md, the corner guard);
4. sets the speed: ``speed_fraction`` of the maximum, into the goal: the env ends the
   episode once the robot is within ``goal_tolerance_cm`` (5 cm) of the goal, a disc that a
   robot moving at most 0.8 cm per step cannot overshoot, and the oracle, the yardstick of
   every time ratio, drives into it at full speed (so did the paper's D-PF: its force is
   normalised to magnitude 1). A ramp down before the goal cost every tracker agent about
   0.8 s per episode at equal success (docs/notes/goal_slowdown.md).

The action is ``speed * unit(carrot - position)``; the env multiplies it by its maximum
speed (8 cm/s by default) and clips it to the unit disc. All the geometry runs in one
numba kernel per step.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numba import njit

from dpf_gym.planning.fields import StaticField, repulsive_potential, static_field
from dpf_gym.planning.obstacles import carve_disc
from dpf_gym.planning.smoothing import _segment_free_cells

__all__ = ["PLAN_MARGIN_CM", "PathTracker", "StaticMap", "safety_grid"]

#: the planners' default extra inflation of the static map beyond the robot radius (cm):
#: the search agents' ``margin_cm`` and the safe grid of a learned policy's safety filter
PLAN_MARGIN_CM = 2.0

#: extra inflation (in cells) of the safety grid: a cell centre at clearance >= r + 0.75
#: cell keeps every point of the cell (at most sqrt(2)/2 cell away) at clearance >= r.
SAFETY_CELLS = 0.75

#: look-aheads the corner guard tries, evenly spaced up to ``lookahead_cm`` (see step 3 of
#: the module docstring)
GUARD_STEPS = 16


def safety_grid(occupancy: np.ndarray, robot_radius_cm: float, resolution_cm: float) -> np.ndarray:
    """Free cells (True) where the robot's centre can be anywhere in the cell without contact."""
    from dpf_gym.grid import inflate

    return ~inflate(occupancy, robot_radius_cm + SAFETY_CELLS * resolution_cm, resolution_cm)


def map_key(map_prior: Mapping[str, Any]) -> str:
    """A hex digest of what identifies a fixed map: the prior's occupancy, resolution and
    origin (the same map in every episode of a fixed-map env, another for each random one)."""
    occupancy = np.asarray(map_prior["occupancy"], dtype=bool)
    digest = hashlib.blake2b(digest_size=16)
    digest.update(np.packbits(occupancy).tobytes())
    digest.update(np.asarray(occupancy.shape, dtype=np.int64).tobytes())
    digest.update(np.asarray([float(map_prior["resolution_cm"])], dtype=np.float64).tobytes())
    digest.update(np.asarray(map_prior["origin_cm"], dtype=np.float64).tobytes())
    return digest.hexdigest()


class StaticMap:
    """What a planner derives from ``info["map_prior"]``: one distance transform, three grids.

    * ``field``: :class:`~dpf_gym.planning.fields.StaticField` of the occupancy (clearance
      and direction away from the nearest block, for potential fields);
    * ``plan_free``: free cells of the occupancy re-inflated by ``robot_radius + margin_cm``
      (:func:`dpf_gym.grid.inflate`'s rule, from the same distance transform), the grid the
      planners search, so tracking error and look-ahead chords never reach the blocks;
    * ``safe_free``: inflated by ``robot_radius + 0.75`` cell: the tracker's corner guard;
    * ``prior_free``: the env's inflated grid (robot radius only), negated.

    The static map is known a priori and identical across the episodes of a fixed-map env,
    so the derived arrays are cached per map (keyed by a hash of the occupancy bytes and the
    geometry); random maps simply miss the cache. The cache holds a few maps.
    """

    _cache: dict[tuple, tuple[StaticField, np.ndarray, np.ndarray]] = {}
    _potentials: dict[tuple, np.ndarray] = {}
    _CACHE_SIZE = 4

    def __init__(self, map_prior: Mapping[str, Any], margin_cm: float) -> None:
        occupancy = np.asarray(map_prior["occupancy"], dtype=bool)
        self.prior = map_prior
        self.resolution_cm = float(map_prior["resolution_cm"])
        self.origin_cm = np.asarray(map_prior["origin_cm"], dtype=np.float64)
        self.robot_radius_cm = float(map_prior["robot_radius_cm"])
        self.margin_cm = float(margin_cm)
        #: identifies the fixed map (:func:`map_key`), e.g. for its traffic prior
        self.map_key = map_key(map_prior)
        key = (self.map_key, self.robot_radius_cm, self.margin_cm)
        self._key = key
        cached = StaticMap._cache.get(key)
        if cached is None:
            field = static_field(occupancy, self.resolution_cm, self.origin_cm)
            plan_free = field.clearance_cm >= self.robot_radius_cm + self.margin_cm
            safe_free = field.clearance_cm >= (
                self.robot_radius_cm + SAFETY_CELLS * self.resolution_cm
            )
            plan_free &= ~occupancy
            safe_free &= ~occupancy
            cached = (field, plan_free, safe_free)
            if len(StaticMap._cache) >= StaticMap._CACHE_SIZE:
                StaticMap._cache.pop(next(iter(StaticMap._cache)))
            StaticMap._cache[key] = cached
        self.field, self.plan_free, self.safe_free = cached
        self.prior_free = ~np.asarray(map_prior["inflated"], dtype=bool)

    def static_potential(self, k_rep_cm2: float, d0_cm: float, rho_min_cm: float) -> np.ndarray:
        """Khatib's ``U_rep`` of the static blocks per cell (robot surface clearance),
        computed once per map and parameter set (:func:`~dpf_gym.planning.fields.repulsive_potential`)."""
        key = (self._key, float(k_rep_cm2), float(d0_cm), float(rho_min_cm))
        grid = StaticMap._potentials.get(key)
        if grid is None:
            grid = repulsive_potential(
                self.field.clearance_cm - self.robot_radius_cm, k_rep_cm2, d0_cm, rho_min_cm
            )
            if len(StaticMap._potentials) >= 2 * StaticMap._CACHE_SIZE:
                StaticMap._potentials.pop(next(iter(StaticMap._potentials)))
            StaticMap._potentials[key] = grid
        return grid

    @classmethod
    def clear_cache(cls) -> None:
        """Forget the cached maps (benchmarks time a cold start with it)."""
        cls._cache.clear()
        cls._potentials.clear()

    def cell(self, xy_cm: np.ndarray) -> tuple[int, int]:
        """``(row, col)`` of the cell containing a point (clipped into the grid)."""
        n_rows, n_cols = self.plan_free.shape
        col = int(math.floor((float(xy_cm[0]) - self.origin_cm[0]) / self.resolution_cm))
        row = int(math.floor((float(xy_cm[1]) - self.origin_cm[1]) / self.resolution_cm))
        return min(max(row, 0), n_rows - 1), min(max(col, 0), n_cols - 1)

    def cells(self, points_cm: np.ndarray) -> np.ndarray:
        """``(N, 2)`` cells ``(row, col)`` of points ``(N, 2)`` (clipped into the grid)."""
        n_rows, n_cols = self.plan_free.shape
        xy = (np.asarray(points_cm, dtype=np.float64) - self.origin_cm) / self.resolution_cm
        col = np.clip(np.floor(xy[:, 0]).astype(np.int64), 0, n_cols - 1)
        row = np.clip(np.floor(xy[:, 1]).astype(np.int64), 0, n_rows - 1)
        return np.stack([row, col], axis=1)

    def endpoint_grid(self, free: np.ndarray, *points_cm: np.ndarray) -> np.ndarray:
        """``free`` with each point's surroundings carved back to the env's inflated grid
        where the point's own cell is blocked in ``free`` (a start or goal closer to a
        block than the margin), so a search can leave and reach them."""
        out = free
        for point in points_cm:
            if not out[self.cell(point)]:
                out = carve_disc(
                    out,
                    self.prior_free,
                    point,
                    self.margin_cm + 2.0 * self.resolution_cm,
                    self.origin_cm,
                    self.resolution_cm,
                )
        return out


@njit(cache=True, nogil=True)
def _point_at(path: np.ndarray, cum: np.ndarray, arc: float):
    n = path.shape[0]
    if arc <= 0.0:
        return path[0, 0], path[0, 1]
    if arc >= cum[n - 1]:
        return path[n - 1, 0], path[n - 1, 1]
    lo = 0
    hi = n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if cum[mid] <= arc:
            lo = mid
        else:
            hi = mid
    seg = cum[hi] - cum[lo]
    f = 0.0 if seg <= 0.0 else (arc - cum[lo]) / seg
    return (
        path[lo, 0] + f * (path[hi, 0] - path[lo, 0]),
        path[lo, 1] + f * (path[hi, 1] - path[lo, 1]),
    )


@njit(cache=True, nogil=True)
def project_on_path(
    path: np.ndarray,
    cum: np.ndarray,
    px: float,
    py: float,
    arc_min: float,
    arc_max: float,
):
    """Nearest point of the path to ``(px, py)`` among arcs in ``[arc_min, arc_max]``.

    Returns ``(arc, distance)``.
    """
    n = path.shape[0]
    if n == 1:
        return 0.0, math.hypot(px - path[0, 0], py - path[0, 1])
    best_d2 = math.inf
    best_arc = 0.0
    for i in range(n - 1):
        if cum[i + 1] < arc_min or cum[i] > arc_max:
            continue
        ax = path[i, 0]
        ay = path[i, 1]
        dx = path[i + 1, 0] - ax
        dy = path[i + 1, 1] - ay
        seg2 = dx * dx + dy * dy
        t = 0.0
        if seg2 > 0.0:
            t = ((px - ax) * dx + (py - ay) * dy) / seg2
            t = min(max(t, 0.0), 1.0)
        arc = cum[i] + t * (cum[i + 1] - cum[i])
        if arc < arc_min or arc > arc_max:
            arc = min(max(arc, arc_min), arc_max)
            if cum[i + 1] > cum[i]:
                t = (arc - cum[i]) / (cum[i + 1] - cum[i])
        qx = ax + t * dx
        qy = ay + t * dy
        d2 = (px - qx) ** 2 + (py - qy) ** 2
        if d2 < best_d2:
            best_d2 = d2
            best_arc = arc
    return best_arc, math.sqrt(best_d2)


@njit(cache=True, nogil=True)
def _track_kernel(
    path: np.ndarray,
    cum: np.ndarray,
    progress: float,
    px: float,
    py: float,
    lookahead: float,
    back_window: float,
    forward_window: float,
    free: np.ndarray,
    origin_x: float,
    origin_y: float,
    res: float,
    has_free: bool,
):
    """One tracking step: new progress arc, carrot point, distance to the path."""
    arc, off = project_on_path(path, cum, px, py, progress - back_window, progress + forward_window)
    cx, cy = _point_at(path, cum, arc + lookahead)
    if has_free:
        x0 = (px - origin_x) / res
        y0 = (py - origin_y) / res
        # the farthest of GUARD_STEPS evenly spaced look-aheads whose segment is free, then
        # half the shortest of them, else the projection itself
        for k in range(GUARD_STEPS, -1, -1):
            step = lookahead * k / GUARD_STEPS if k > 0 else 0.5 * lookahead / GUARD_STEPS
            cx, cy = _point_at(path, cum, arc + step)
            if _segment_free_cells(free, x0, y0, (cx - origin_x) / res, (cy - origin_y) / res):
                return arc, cx, cy, off
        cx, cy = _point_at(path, cum, arc)
    return arc, cx, cy, off


class PathTracker:
    """Pure-pursuit tracking of a polyline with a corner-cutting guard.

    Args:
        lookahead_cm: distance of the carrot along the path ahead of the robot's projection.
        speed_fraction: the cruising speed (fraction of the maximum).
        window_cm: arc window around the last projection searched each step.
    """

    def __init__(
        self,
        lookahead_cm: float = 12.0,
        speed_fraction: float = 1.0,
        window_cm: float = 40.0,
    ) -> None:
        if lookahead_cm <= 0:
            raise ValueError(f"lookahead_cm={lookahead_cm!r} must be > 0")
        if not 0 < speed_fraction <= 1:
            raise ValueError(f"speed_fraction={speed_fraction!r} must be in (0, 1]")
        self.lookahead_cm = float(lookahead_cm)
        self.speed_fraction = float(speed_fraction)
        self.window_cm = float(window_cm)
        self._free = np.ones((1, 1), dtype=np.bool_)
        self._has_free = False
        self._origin = (0.0, 0.0)
        self._res = 1.0
        self.path_cm = np.zeros((1, 2))
        self.cum_cm = np.zeros(1)
        self.progress_cm = 0.0
        self.off_path_cm = 0.0
        self.carrot_cm = (0.0, 0.0)

    def set_safety_grid(self, free: np.ndarray | None, map_prior: Mapping[str, Any]) -> None:
        """The grid the robot -> carrot segment must stay free on (None: no guard)."""
        if free is None:
            self._has_free = False
            self._free = np.ones((1, 1), dtype=np.bool_)
        else:
            self._has_free = True
            self._free = np.ascontiguousarray(free, dtype=np.bool_)
        origin = np.asarray(map_prior["origin_cm"], dtype=np.float64)
        self._origin = (float(origin[0]), float(origin[1]))
        self._res = float(map_prior["resolution_cm"])

    def set_path(self, path_cm: np.ndarray, progress_cm: float = 0.0) -> None:
        """Follow a new polyline ``(N, 2)`` (cm) from arc ``progress_cm``."""
        path = np.ascontiguousarray(np.asarray(path_cm, dtype=np.float64).reshape(-1, 2))
        if len(path) == 0:
            raise ValueError("cannot track an empty path")
        self.path_cm = path
        seg = np.hypot(*np.diff(path, axis=0).T) if len(path) > 1 else np.zeros(0)
        self.cum_cm = np.concatenate([[0.0], np.cumsum(seg)])
        self.progress_cm = float(progress_cm)
        self.off_path_cm = 0.0

    @property
    def length_cm(self) -> float:
        return float(self.cum_cm[-1])

    @property
    def remaining_cm(self) -> float:
        """Arc length from the robot's projection to the end, plus its distance to the path."""
        return max(self.length_cm - self.progress_cm, 0.0) + self.off_path_cm

    def update(self, position: np.ndarray) -> tuple[float, float]:
        """Advance the projection for ``position``; returns the carrot ``(x, y)`` in cm."""
        arc, cx, cy, off = _track_kernel(
            self.path_cm,
            self.cum_cm,
            self.progress_cm,
            float(position[0]),
            float(position[1]),
            self.lookahead_cm,
            self.window_cm,
            self.window_cm,
            self._free,
            self._origin[0],
            self._origin[1],
            self._res,
            self._has_free,
        )
        self.progress_cm = arc
        self.off_path_cm = off
        self.carrot_cm = (cx, cy)
        return cx, cy

    def speed(self) -> float:
        """The speed fraction of the command (the cruising speed, into the goal)."""
        return self.speed_fraction

    def command(self, position: np.ndarray) -> np.ndarray:
        """The normalised velocity command toward the carrot (updates the projection)."""
        cx, cy = self.update(position)
        dx = cx - float(position[0])
        dy = cy - float(position[1])
        norm = math.hypot(dx, dy)
        if norm < 1e-9:
            return np.zeros(2, dtype=np.float32)
        scale = self.speed() / norm
        return np.array([dx * scale, dy * scale], dtype=np.float32)


class RouteSamples:
    """A path resampled every ``spacing_cm`` (arc positions kept), for checks ahead of the robot.

    Args:
        path_cm: ``(N, 2)`` polyline.
        spacing_cm: sample spacing.
    """

    def __init__(self, path_cm: np.ndarray, spacing_cm: float) -> None:
        path = np.asarray(path_cm, dtype=np.float64).reshape(-1, 2)
        seg = np.hypot(*np.diff(path, axis=0).T) if len(path) > 1 else np.zeros(0)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        total = float(cum[-1])
        n = max(int(math.ceil(total / spacing_cm)), 1) + 1
        arcs = np.linspace(0.0, total, n)
        self.spacing_cm = total / (n - 1) if n > 1 else 0.0
        self.arc_cm = arcs
        if len(path) > 1:
            self.samples_cm = np.ascontiguousarray(
                np.stack([np.interp(arcs, cum, path[:, 0]), np.interp(arcs, cum, path[:, 1])], 1)
            )
        else:
            self.samples_cm = np.repeat(path[:1], n, axis=0)
        self.length_cm = total

    def ahead(self, progress_cm: float, horizon_cm: float) -> tuple[np.ndarray, np.ndarray]:
        """Samples within ``horizon_cm`` ahead of arc ``progress_cm`` and their arc ahead.

        Not on the per-step path (the per-step checks use
        :func:`~dpf_gym.planning.obstacles.conflict_ahead` on the whole arrays); the
        switch costs call it."""
        lo = int(np.searchsorted(self.arc_cm, progress_cm, side="left"))
        hi = int(np.searchsorted(self.arc_cm, progress_cm + horizon_cm, side="right"))
        return self.samples_cm[lo:hi], self.arc_cm[lo:hi] - progress_cm
