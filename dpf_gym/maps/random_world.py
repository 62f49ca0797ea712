"""The seeded random scenario generator (``dpf_gym/Random-v0``) and MovingAI worlds.

Every draw comes from the generator passed in (the env's ``np_random``), so the same seed
gives the same world. Layouts are always solvable: start and goal lie in one 4-connected
component of the inflated free grid (4-connectivity implies a path under the 8-connected,
no-corner-cutting move rule), otherwise the generator draws again, up to
``max_attempts`` times, then raises ValueError.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass

import numpy as np
from numba import njit

from dpf_gym.config import MovingBodyConfig, RandomWorldConfig, Rect
from dpf_gym.grid import inflate_rects
from dpf_gym.maps.rects import grid_to_rects

__all__ = [
    "RandomLayout",
    "fixed_static_layer",
    "generate_random_layout",
    "grid_to_rects",
    "movingai_world_rects",
    "ros_world_rects",
]

#: motion models of the generated bodies, cycled (one ``crossing`` is placed by the env on
#: the shortest path once it is known)
_FREE_MOTIONS = ("linear", "random_walk")


@dataclass(frozen=True)
class RandomLayout:
    width_cm: float
    height_cm: float
    rects_cm: tuple[Rect, ...]
    start_cm: tuple[float, float]
    goal_cm: tuple[float, float]
    bodies: tuple[MovingBodyConfig, ...]
    #: how many crossing bodies the env should place across the shortest path
    n_crossing: int


def movingai_world_rects(path: str, cell_cm: float) -> tuple[np.ndarray, tuple[Rect, ...]]:
    """Read a MovingAI map as a world: ``(free grid with row 0 at the bottom, rectangles)``.

    The file's first map line is the top of the world (MovingAI's y grows downwards).
    ``path`` may also name a bundled map (``"den312d"``, see :mod:`dpf_gym.maps.bundled`).
    Cached: every reset of a MovingAI world reuses one read (the grid is read-only), keyed
    by the resolved path, size and modification time, so an edited file is read again.
    """
    from dpf_gym.maps.bundled import resolve_movingai_map

    resolved = resolve_movingai_map(path)
    return _movingai_world_rects(_file_key(resolved), str(resolved), cell_cm)


def _file_key(*paths) -> tuple:
    """What identifies the content of files for a cache: resolved path, size and
    modification time of each (a file that cannot be read keys as missing, so that its
    loader reports it)."""
    key = []
    for path in paths:
        try:
            stat = os.stat(path)
            key.append((os.path.realpath(path), stat.st_size, stat.st_mtime_ns))
        except OSError:
            key.append((str(path), -1, -1))
    return tuple(key)


@functools.lru_cache(maxsize=8)
def _movingai_world_rects(
    key: tuple, path: str, cell_cm: float
) -> tuple[np.ndarray, tuple[Rect, ...]]:
    del key  # only part of the cache key
    from dpf_gym.maps.movingai import load_map

    free_top_first = load_map(path)
    free = np.ascontiguousarray(free_top_first[::-1])
    free.flags.writeable = False
    return free, grid_to_rects(~free, cell_cm)


movingai_world_rects.cache_info = _movingai_world_rects.cache_info  # type: ignore[attr-defined]
movingai_world_rects.cache_clear = _movingai_world_rects.cache_clear  # type: ignore[attr-defined]


def ros_world_rects(
    path: str, grid_resolution_cm: float
) -> tuple[np.ndarray, tuple[Rect, ...], float]:
    """Read a ROS ``map_server`` map as a world: ``(free grid, row 0 at the bottom,
    rectangles, cm per cell)``. Cached like :func:`movingai_world_rects`, keyed by the
    YAML's and its image's path, size and modification time."""
    image = _ros_image_path(path)
    paths = (path,) if image is None else (path, image)
    return _ros_world_rects(_file_key(*paths), str(path), grid_resolution_cm)


def _ros_image_path(path: str) -> str | None:
    """The image a ROS map YAML names (None when it cannot be read: the loader reports it)."""
    import yaml

    try:
        with open(path, encoding="utf-8") as handle:
            data = yaml.safe_load(handle)
        image = data["image"]
    except Exception:  # noqa: BLE001 - load_ros_map gives the real error
        return None
    if not isinstance(image, str):
        return None
    return image if os.path.isabs(image) else os.path.join(os.path.dirname(path), image)


@functools.lru_cache(maxsize=8)
def _ros_world_rects(
    key: tuple, path: str, grid_resolution_cm: float
) -> tuple[np.ndarray, tuple[Rect, ...], float]:
    del key  # only part of the cache key
    from dpf_gym.maps.ros_map import load_ros_map

    ros = load_ros_map(path, grid_resolution_cm=grid_resolution_cm)
    free = ~ros.occupied
    free.flags.writeable = False
    return free, ros.rects_cm(), ros.resolution_cm


def fixed_static_layer(
    options: RandomWorldConfig, grid_resolution_cm: float
) -> tuple[np.ndarray, tuple[Rect, ...], float] | None:
    """The static layer a random world reads from a file (``movingai_map`` or ``ros_map``):
    ``(free grid, row 0 at the bottom, rectangles, cm per cell)``; None for random blocks."""
    if options.movingai_map is not None:
        free, rects = movingai_world_rects(options.movingai_map, options.cell_cm)
        return free, rects, options.cell_cm
    if options.ros_map is not None:
        return ros_world_rects(options.ros_map, grid_resolution_cm)
    return None


def _random_rects(
    options: RandomWorldConfig, width_cm: float, height_cm: float, rng: np.random.Generator
) -> list[Rect]:
    target_area = options.static_density * width_cm * height_cm
    low, high = options.block_size_cm_range
    rects: list[Rect] = []
    area = 0.0
    while area < target_area and len(rects) < options.n_blocks_max:
        w, h = rng.uniform(low, high, 2)
        x = rng.uniform(0.0, max(width_cm - w, 1e-9))
        y = rng.uniform(0.0, max(height_cm - h, 1e-9))
        rects.append((float(x), float(y), float(x + w), float(y + h)))
        area += w * h
    return rects


def generate_random_layout(
    options: RandomWorldConfig,
    width_cm: float,
    height_cm: float,
    robot_radius_cm: float,
    resolution_cm: float,
    rng: np.random.Generator,
) -> RandomLayout:
    """Draw a solvable random layout (or a MovingAI one with drawn start, goal, bodies)."""
    fixed_free: np.ndarray | None = None
    fixed = fixed_static_layer(options, resolution_cm)
    if fixed is not None:
        fixed_free, fixed_rects, cell_cm = fixed
        height_cm = fixed_free.shape[0] * cell_cm
        width_cm = fixed_free.shape[1] * cell_cm
    no_free = crowded = 0  # failed attempts, by reason (for the error message)
    for _ in range(options.max_attempts):
        rects = (
            list(fixed_rects)
            if fixed_free is not None
            else _random_rects(options, width_cm, height_cm, rng)
        )
        # a margin beyond the radius keeps start and goal off the blocks' very edge
        free = ~inflate_rects(rects, width_cm, height_cm, resolution_cm, robot_radius_cm + 2.0)
        cells = ComponentCells(free, resolution_cm)
        if cells.count == 0:
            no_free += 1
            continue
        start = cells.point(int(rng.integers(cells.count)))
        threshold = min(options.min_start_goal_distance_cm, cells.max_distance(start))
        near_start = cells.near(start, threshold, strict=True)
        goal = cells.point_outside(int(rng.integers(cells.count_outside(near_start))), near_start)
        bodies = _random_bodies(options, cells, start, goal, robot_radius_cm, rng)
        if bodies is None:
            crowded += 1
            continue
        return RandomLayout(
            width_cm=float(width_cm),
            height_cm=float(height_cm),
            rects_cm=tuple(rects),
            start_cm=(float(start[0]), float(start[1])),
            goal_cm=(float(goal[0]), float(goal[1])),
            bodies=bodies,
            n_crossing=1 if options.n_moving > 0 else 0,
        )
    if no_free == options.max_attempts:
        raise ValueError(
            f"the {width_cm:g}x{height_cm:g} cm world has no free cell for the robot's "
            f"{robot_radius_cm:g} cm disc (plus a 2 cm margin) in {options.max_attempts} "
            "attempts; raise width_cm/height_cm, or lower robot_radius_cm or static_density"
        )
    if crowded:
        raise ValueError(
            f"could not place {options.n_moving - 1} free moving bodies off the robot's start "
            f"and goal in {crowded} of {options.max_attempts} attempts ({width_cm:g}x"
            f"{height_cm:g} cm world); lower n_moving (now {options.n_moving}) or "
            "moving_radius_cm_range, or raise width_cm/height_cm"
        )
    raise ValueError(
        f"could not draw a solvable random layout in {options.max_attempts} attempts "
        f"(static_density={options.static_density}); lower static_density or raise max_attempts"
    )


def _random_bodies(
    options: RandomWorldConfig,
    cells: ComponentCells,
    start: np.ndarray,
    goal: np.ndarray,
    robot_radius_cm: float,
    rng: np.random.Generator,
) -> tuple[MovingBodyConfig, ...] | None:
    """Free-moving bodies at free points away from start and goal (one slot is the crossing);
    None where no free point keeps a body off the robot at start and goal."""
    bodies = []
    keep_away_cm = 4.0 * robot_radius_cm + options.moving_radius_cm_range[1]
    near = (cells.near(start, keep_away_cm), cells.near(goal, keep_away_cm))
    n_away = cells.count_outside(*near)
    if not n_away and options.n_moving > 1:
        # a small world: settle for bodies that merely do not touch the robot at start or goal
        touching_cm = robot_radius_cm + min(options.moving_radius_cm_range[1], robot_radius_cm + 2)
        near = (cells.near(start, touching_cm + 1.0), cells.near(goal, touching_cm + 1.0))
        n_away = cells.count_outside(*near)
        if not n_away:
            return None  # no room: the caller draws another layout
    if not n_away:
        near = ()  # every free point is a candidate
        n_away = cells.count
    low, high = options.moving_speed_cm_s_range
    for index in range(max(options.n_moving - 1, 0)):
        radius = float(rng.uniform(*options.moving_radius_cm_range))
        # keep the body's disc inside the free region the robot's disc fits in
        radius = min(radius, robot_radius_cm + 2.0)
        position = cells.point_outside(int(rng.integers(n_away)), *near)
        bodies.append(
            MovingBodyConfig(
                motion=_FREE_MOTIONS[index % len(_FREE_MOTIONS)],
                radius_cm=radius,
                position_cm=(float(position[0]), float(position[1])),
                speed_cm_s_range=(float(low), float(high)),
            )
        )
    return tuple(bodies)


def crossing_segment(
    path_cm: np.ndarray,
    blocking_rects: np.ndarray,
    body_radius_cm: float,
    half_length_cm: float = 80.0,
    fraction: float = 0.5,
) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """A free segment across a path at ``fraction`` of its length, for a crossing body.

    The segment is perpendicular to the path there and extends on each side until the body
    would touch a block (at most ``half_length_cm``). None if no room.
    """
    from dpf_gym.geometry import circle_hits_rects

    if len(path_cm) < 3:
        return None
    steps = np.hypot(*np.diff(path_cm, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(steps)])
    i = int(np.clip(np.searchsorted(arc, fraction * arc[-1]), 1, len(path_cm) - 2))
    centre = path_cm[i]
    direction = path_cm[min(i + 3, len(path_cm) - 1)] - path_cm[max(i - 3, 0)]
    norm = math.hypot(*direction)
    if norm == 0:
        return None
    normal = np.array([-direction[1], direction[0]]) / norm
    if circle_hits_rects(centre[0], centre[1], body_radius_cm, blocking_rects):
        return None
    ends = []
    for sign in (1.0, -1.0):
        reach = 0.0
        for t in np.arange(1.0, half_length_cm + 1.0, 1.0):
            p = centre + sign * t * normal
            if circle_hits_rects(p[0], p[1], body_radius_cm + 0.5, blocking_rects):
                break
            reach = t
        ends.append(centre + sign * reach * normal)
    if math.hypot(*(ends[0] - ends[1])) < 2 * body_radius_cm:
        return None
    return (float(ends[0][0]), float(ends[0][1])), (float(ends[1][0]), float(ends[1][1]))


class ComponentCells:
    """The cells of the largest 4-connected component of a free grid, as the points
    ``cells_to_cm`` gives their centres (origin 0), in row-major order, without listing
    them: the component is held as runs of free cells, one row at a time.

    Where the draws need "the k-th point" or "the points within a distance", these answer
    from the runs (binary searches along each run on the distance, which is monotone on
    either side of the point), with the same float64 arithmetic the whole point array
    would use (``np.hypot`` of the coordinate differences), so a seed draws the same world
    at any map size in time that grows with the number of runs, not of cells. Ties of
    component size go to the component met first in row-major order, as with
    ``scipy.ndimage.label`` and ``argmax`` of its sizes.
    """

    def __init__(self, free: np.ndarray, resolution_cm: float) -> None:
        rows, starts, ends = _largest_component_runs(np.ascontiguousarray(free, dtype=bool))
        self.rows, self.starts, self.ends = rows, starts, ends
        self.resolution_cm = float(resolution_cm)
        self.count = int((ends - starts + 1).sum())

    def point(self, index: int) -> np.ndarray:
        """Centre (cm) of the ``index``-th cell."""
        return self.point_outside(index)

    def max_distance(self, point: np.ndarray) -> float:
        """Largest distance (cm) from ``point`` to a cell centre."""
        return float(
            _max_distance(
                self.rows,
                self.starts,
                self.ends,
                float(point[0]),
                float(point[1]),
                self.resolution_cm,
            )
        )

    def near(self, point: np.ndarray, distance_cm: float, strict: bool = False) -> np.ndarray:
        """Per run, the inclusive column interval ``(first, last)`` of cells whose centre lies
        within ``distance_cm`` of ``point`` (closer than it with ``strict``); ``first > last``
        where none does."""
        return _near_intervals(
            self.rows, self.starts, self.ends, float(point[0]), float(point[1]),
            self.resolution_cm, float(distance_cm), strict,
        )  # fmt: skip

    def count_outside(self, *near: np.ndarray) -> int:
        """How many cells lie outside every interval of ``near`` (one or two from :meth:`near`)."""
        first, second = _two(near, len(self.rows))
        return int(_count_outside(self.starts, self.ends, first, second))

    def point_outside(self, index: int, *near: np.ndarray) -> np.ndarray:
        """Centre (cm) of the ``index``-th cell outside every interval of ``near``."""
        first, second = _two(near, len(self.rows))
        row, col = _cell_outside(self.rows, self.starts, self.ends, first, second, index)
        resolution = self.resolution_cm
        return np.array([0.0 + (col + 0.5) * resolution, 0.0 + (row + 0.5) * resolution])


def _two(near: tuple[np.ndarray, ...], n_runs: int) -> tuple[np.ndarray, np.ndarray]:
    """Exactly two interval arrays (empty intervals for those not given)."""
    empty = np.tile(np.array([[1, 0]], dtype=np.int64), (n_runs, 1))
    padded = [*near, empty, empty]
    return padded[0], padded[1]


@njit(cache=True, nogil=True)
def _largest_component_runs(free: np.ndarray):
    """``(rows, starts, ends)`` of the runs of the largest 4-connected free component."""
    n_rows, n_cols = free.shape
    capacity = 1024
    rows = np.empty(capacity, np.int64)
    starts = np.empty(capacity, np.int64)
    ends = np.empty(capacity, np.int64)
    row_first = np.zeros(n_rows + 1, np.int64)
    n = 0
    for r in range(n_rows):
        row_first[r] = n
        c = 0
        while c < n_cols:
            if not free[r, c]:
                c += 1
                continue
            first = c
            while c < n_cols and free[r, c]:
                c += 1
            if n == capacity:
                capacity *= 2
                rows = _grown(rows, capacity)
                starts = _grown(starts, capacity)
                ends = _grown(ends, capacity)
            rows[n], starts[n], ends[n] = r, first, c - 1
            n += 1
    row_first[n_rows] = n
    parent = np.arange(n)
    for r in range(1, n_rows):
        i, i_end = row_first[r - 1], row_first[r]
        j, j_end = row_first[r], row_first[r + 1]
        while i < i_end and j < j_end:
            if starts[i] <= ends[j] and starts[j] <= ends[i]:
                _union(parent, i, j)
            if ends[i] < ends[j]:
                i += 1
            else:
                j += 1
    size = np.zeros(n, np.int64)
    for k in range(n):
        size[_find(parent, k)] += ends[k] - starts[k] + 1
    best = -1
    for k in range(n):  # roots in order of their first run: ties go to the first met
        root = _find(parent, k)
        if best < 0 or size[root] > size[best]:
            best = root
    keep = np.zeros(n, np.bool_)
    for k in range(n):
        keep[k] = _find(parent, k) == best
    return rows[:n][keep], starts[:n][keep], ends[:n][keep]


@njit(cache=True, nogil=True)
def _grown(values: np.ndarray, capacity: int) -> np.ndarray:
    out = np.empty(capacity, values.dtype)
    out[: len(values)] = values
    return out


@njit(cache=True, nogil=True)
def _find(parent: np.ndarray, k: int) -> int:
    root = k
    while parent[root] != root:
        root = parent[root]
    while parent[k] != root:  # path compression
        parent[k], k = root, parent[k]
    return root


@njit(cache=True, nogil=True)
def _union(parent: np.ndarray, a: int, b: int) -> None:
    root_a, root_b = _find(parent, a), _find(parent, b)
    if root_a != root_b:  # the smaller index stays the root
        parent[max(root_a, root_b)] = min(root_a, root_b)


@njit(cache=True, nogil=True)
def _distance(row: int, col: int, px: float, py: float, resolution: float) -> float:
    """Distance from ``(px, py)`` to the centre of a cell, as ``np.hypot`` of the
    differences with ``cells_to_cm``'s centre."""
    return math.hypot(0.0 + (col + 0.5) * resolution - px, 0.0 + (row + 0.5) * resolution - py)


@njit(cache=True, nogil=True)
def _max_distance(rows, starts, ends, px, py, resolution):
    """Largest distance to a cell: along a run it peaks at an end."""
    best = 0.0
    for k in range(len(rows)):
        best = max(best, _distance(rows[k], starts[k], px, py, resolution))
        best = max(best, _distance(rows[k], ends[k], px, py, resolution))
    return best


@njit(cache=True, nogil=True)
def _is_near(row, col, px, py, resolution, limit, strict) -> bool:
    d = _distance(row, col, px, py, resolution)
    return d < limit if strict else d <= limit


@njit(cache=True, nogil=True)
def _near_intervals(rows, starts, ends, px, py, resolution, limit, strict):
    """Per run, the interval of cells near the point (see ComponentCells.near)."""
    out = np.empty((len(rows), 2), np.int64)
    for k in range(len(rows)):
        row, a, b = rows[k], starts[k], ends[k]
        # the distance falls towards the cell under px and rises after it
        m = min(max(int(math.floor(px / resolution)), a), b)
        if not _is_near(row, m, px, py, resolution, limit, strict):
            out[k, 0], out[k, 1] = 1, 0
            continue
        lo, hi = a, m
        while lo < hi:
            mid = (lo + hi) // 2
            if _is_near(row, mid, px, py, resolution, limit, strict):
                hi = mid
            else:
                lo = mid + 1
        out[k, 0] = lo
        lo, hi = m, b
        while lo < hi:
            mid = (lo + hi + 1) // 2
            if _is_near(row, mid, px, py, resolution, limit, strict):
                lo = mid
            else:
                hi = mid - 1
        out[k, 1] = lo
    return out


@njit(cache=True, nogil=True)
def _outside_run(a, b, first, second, k) -> int:
    """How many cells of the run ``[a, b]`` (run ``k``) lie outside both of its intervals."""
    lo1, hi1 = max(first[k, 0], a), min(first[k, 1], b)
    lo2, hi2 = max(second[k, 0], a), min(second[k, 1], b)
    covered = max(hi1 - lo1 + 1, 0) + max(hi2 - lo2 + 1, 0)
    lo, hi = max(lo1, lo2), min(hi1, hi2)
    if lo1 <= hi1 and lo2 <= hi2 and lo <= hi:
        covered -= hi - lo + 1
    return b - a + 1 - covered


@njit(cache=True, nogil=True)
def _count_outside(starts, ends, first, second):
    total = 0
    for k in range(len(starts)):
        total += _outside_run(starts[k], ends[k], first, second, k)
    return total


@njit(cache=True, nogil=True)
def _cell_outside(rows, starts, ends, first, second, index):
    """``(row, col)`` of the ``index``-th cell (row-major) outside both intervals."""
    for k in range(len(rows)):
        n = _outside_run(starts[k], ends[k], first, second, k)
        if index >= n:
            index -= n
            continue
        for col in range(starts[k], ends[k] + 1):
            inside = first[k, 0] <= col <= first[k, 1] or second[k, 0] <= col <= second[k, 1]
            if not inside:
                if index == 0:
                    return rows[k], col
                index -= 1
    return -1, -1
