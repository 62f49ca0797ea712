"""Safe Interval Path Planning (SIPP; Phillips & Likhachev, ICRA 2011) for a disc robot
among moving bodies whose future is known.

The plan is a *timed* path: where the robot is at every instant, waits included, such that
its disc never touches a static block, the map edge, or a moving body at any sampled
instant, while it never drives faster than its speed limit. Arrays in, arrays out; no env.

Discretisation (documented, because it is what the plan's optimality is relative to):

* Space: a coarse grid of ``cell_cm`` cells (5 cm by default: 120 x 120 cells on the
  600 x 600 cm map) over the map, each cell a point at its centre. Moves go from a centre
  to one of its 16 neighbours' centres (8-connected plus the 8 knight moves
  ``(1, 2)``, ``(2, 1)``, ...). A 16-connected path is at most 2.8% longer than the
  straight line between its ends (8-connected: 8.2%): that is the path-length part of the
  oracle's discretisation slack. The first move leaves from the robot's exact position.
* Static check: a move is allowed when the whole segment keeps the robot's disc at least
  ``static_margin_cm`` away from every block and the map edge, on the exact clearance of
  the 1 cm map prior (samples every 0.5 cm along the segment).
* Time: moving bodies are known at every control period ``dt`` (``future_bodies``). A cell
  is *safe* at step ``t`` when a robot at its centre clears every body at step ``t`` by at
  least ``dynamic_margin_cm``. Its *safe intervals* are the maximal runs of safe steps, as
  in the paper: the search state is ``(cell, safe interval)``, and the only time kept per
  state is the earliest arrival, which dominates every later one because the robot can wait.
* Moves take ``length / speed`` (continuous time, the robot at full speed): the departure
  may be any time within the current cell's safe interval, the arrival must fall into one
  of the next cell's safe intervals. Departing at the earliest time such that the transit
  itself is clear is the paper's successor rule; the transit is checked exactly at every
  control step it spans (the robot's interpolated position against every body's footprint
  at that step, with the same margin), and a blocked transit departs one step later, until
  the current interval ends. A fast pre-check skips the exact test where neither end cell
  has any body within the margin plus half the move's length at that step.
* Between two control steps the robot and the bodies move less than a period's travel; the
  margins cover that (see :class:`dpf_gym.agents.oracle_agent.OracleParams`).

Departures from the paper: the grid is 16-connected instead of 4/8-connected; the
heuristic is the exact static travel time (a backward Dijkstra on the same moves, which is
admissible and consistent) instead of the Euclidean distance; time is continuous but
obstacles are sampled at the control period; the goal is reached on arrival in the goal's
cell (the episode ends there), so no infinite last interval is required.

The inner loops (interval stamping, the search, the transit checks) are compiled with numba.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numba
import numpy as np

from dpf_gym.planning.sipp_map import MOVES, SippMap, _segment_clear, build_sipp_map

__all__ = [
    "MOVES",
    "SippMap",
    "SafeIntervals",
    "SippResult",
    "build_sipp_map",
    "safe_intervals",
    "plan_sipp",
    "body_clearance",
]

#: flag bits of the (cell, step) table
_UNSAFE = 1
_NEAR = 2


# -- moving bodies -------------------------------------------------------------------------
@numba.njit(cache=True)
def body_clearance(x, y, bx, by, hx, hy, circle):
    """Distance (cm) from a point to a body's footprint (circle of radius ``hx``, or the
    axis-aligned box of half sizes ``hx, hy``); negative inside a circle."""
    if circle:
        return math.hypot(x - bx, y - by) - hx
    dx = max(abs(x - bx) - hx, 0.0)
    dy = max(abs(y - by) - hy, 0.0)
    return math.hypot(dx, dy)


@numba.njit(cache=True)
def _stamp(positions, half, circle, n_rows, n_cols, cell, threshold, near, flags, touched):
    n_steps = positions.shape[0]
    reach = threshold + near
    for t in range(n_steps):
        for k in range(positions.shape[1]):
            bx = positions[t, k, 0]
            by = positions[t, k, 1]
            hx = half[k, 0]
            hy = half[k, 0] if circle[k] else half[k, 1]
            c0 = max(int(math.floor((bx - hx - reach) / cell)), 0)
            c1 = min(int(math.floor((bx + hx + reach) / cell)), n_cols - 1)
            r0 = max(int(math.floor((by - hy - reach) / cell)), 0)
            r1 = min(int(math.floor((by + hy + reach) / cell)), n_rows - 1)
            for row in range(r0, r1 + 1):
                y = (row + 0.5) * cell
                for col in range(c0, c1 + 1):
                    d = body_clearance((col + 0.5) * cell, y, bx, by, hx, hy, circle[k])
                    if d < reach:
                        flags[row * n_cols + col, t] |= _NEAR
                        if d < threshold:
                            flags[row * n_cols + col, t] |= _UNSAFE
                            touched[row * n_cols + col] = True


@numba.njit(cache=True)
def _intervals(flags, free_flat, touched):
    """Safe intervals per cell; a cell no body ever made unsafe has one, the whole horizon
    (its row of ``flags`` is not read)."""
    n_cells, n_steps = flags.shape
    counts = np.zeros(n_cells + 1, dtype=np.int64)
    for c in range(n_cells):
        if not free_flat[c]:
            continue
        if not touched[c]:
            counts[c + 1] = 1
            continue
        inside = False
        for t in range(n_steps):
            safe = (flags[c, t] & _UNSAFE) == 0
            if safe and not inside:
                counts[c + 1] += 1
            inside = safe
    offsets = np.cumsum(counts)
    starts = np.empty(offsets[-1], dtype=np.int64)
    ends = np.empty(offsets[-1], dtype=np.int64)
    for c in range(n_cells):
        if not free_flat[c]:
            continue
        j = offsets[c]
        if not touched[c]:
            starts[j] = 0
            ends[j] = n_steps - 1
            continue
        inside = False
        for t in range(n_steps):
            safe = (flags[c, t] & _UNSAFE) == 0
            if safe and not inside:
                starts[j] = t
            if not safe and inside:
                ends[j] = t - 1
                j += 1
            inside = safe
        if inside:
            ends[j] = n_steps - 1
    return offsets, starts, ends


@dataclass(frozen=True)
class SafeIntervals:
    """Every cell's safe intervals, in control steps (inclusive), CSR-packed: cell ``c``
    owns ``starts[offsets[c]:offsets[c+1]]`` and the matching ``ends``, in time order.

    ``flags[c, t]`` has bit 1 where cell ``c`` is unsafe at step ``t`` and bit 2 where a
    body comes within the margin plus ``near_cm`` of its centre (the transit pre-check).
    """

    offsets: np.ndarray
    starts: np.ndarray
    ends: np.ndarray
    flags: np.ndarray
    threshold_cm: float
    near_cm: float

    @property
    def n_steps(self) -> int:
        return int(self.flags.shape[1])

    def of_cell(self, cell: int) -> list[tuple[int, int]]:
        lo, hi = self.offsets[cell], self.offsets[cell + 1]
        return [(int(s), int(e)) for s, e in zip(self.starts[lo:hi], self.ends[lo:hi])]


def safe_intervals(
    grid: SippMap,
    positions_cm: np.ndarray,
    half_extent_cm: np.ndarray,
    is_circle: np.ndarray,
    dynamic_margin_cm: float,
) -> SafeIntervals:
    """Safe intervals of every coarse cell against bodies at ``positions_cm`` ``(T+1, K, 2)``
    (step ``t`` at row ``t``), each inflated by the robot radius plus ``dynamic_margin_cm``."""
    positions = np.ascontiguousarray(positions_cm, dtype=np.float64).reshape(
        positions_cm.shape[0], -1, 2
    )
    n_cells = grid.n_rows * grid.n_cols
    flags = np.zeros((n_cells, positions.shape[0]), dtype=np.uint8)
    threshold = grid.robot_radius_cm + float(dynamic_margin_cm)
    # half the longest move (a knight move): see the module docstring
    near = 0.5 * math.sqrt(5.0) * grid.cell_cm
    touched = np.zeros(n_cells, dtype=np.bool_)
    if positions.shape[1]:
        _stamp(
            positions, np.ascontiguousarray(half_extent_cm, dtype=np.float64),
            np.ascontiguousarray(is_circle, dtype=np.bool_), grid.n_rows, grid.n_cols,
            grid.cell_cm, threshold, near, flags, touched,
        )  # fmt: skip
    offsets, starts, ends = _intervals(flags, grid.free.reshape(-1), touched)
    return SafeIntervals(offsets, starts, ends, flags, threshold, near)


# -- search -------------------------------------------------------------------------------------
@numba.njit(cache=True)
def _static_heuristic(goal, n_rows, n_cols, cell, move_ok, moves, steps_per_cm):
    """Travel time (steps) from every cell to ``goal`` at full speed, static moves only."""
    n = n_rows * n_cols
    h = np.full(n, np.inf)
    h[goal] = 0.0
    heap = [(0.0, goal)]
    while heap:
        d, c = heapq.heappop(heap)
        if d > h[c]:
            continue
        row = c // n_cols
        col = c % n_cols
        for m in range(moves.shape[0]):
            r2 = row + moves[m, 0]
            c2 = col + moves[m, 1]
            if r2 < 0 or c2 < 0 or r2 >= n_rows or c2 >= n_cols:
                continue
            if not move_ok[c, m]:  # moves are symmetric: c -> c2 allowed iff c2 -> c
                continue
            nxt = r2 * n_cols + c2
            nd = d + math.hypot(moves[m, 0], moves[m, 1]) * cell * steps_per_cm
            if nd < h[nxt]:
                h[nxt] = nd
                heapq.heappush(heap, (nd, nxt))
    return h


@numba.njit(cache=True)
def _point_clear(x, y, k_step, positions, half, circle, threshold):
    for k in range(positions.shape[1]):
        hx = half[k, 0]
        hy = half[k, 0] if circle[k] else half[k, 1]
        if (
            body_clearance(
                x, y, positions[k_step, k, 0], positions[k_step, k, 1], hx, hy, circle[k]
            )
            < threshold
        ):
            return False
    return True


@numba.njit(cache=True)
def _transit_clear(
    x0, y0, x1, y1, t0, t1, cell_a, cell_b, flags, positions, half, circle, threshold
):  # fmt: skip
    """The robot moving from (x0, y0) at step-time t0 to (x1, y1) at t1 clears every body at
    every whole step in [t0, t1]. ``cell_a`` < 0: the start is no cell centre (no pre-check)."""
    k0 = int(math.ceil(t0))
    k1 = int(math.floor(t1))
    span = t1 - t0
    for k in range(k0, k1 + 1):
        if k >= flags.shape[1]:
            return False
        if cell_a >= 0 and ((flags[cell_a, k] | flags[cell_b, k]) & _NEAR) == 0:
            continue
        f = (k - t0) / span if span > 0 else 1.0
        if not _point_clear(
            x0 + f * (x1 - x0), y0 + f * (y1 - y0), k, positions, half, circle, threshold
        ):
            return False
    return True


# kernel length: the whole SIPP loop (root interval, heap, moves, safe-interval successors)
@numba.njit(cache=True)
def _search(
    start_x, start_y, start_t, goal_cell, n_rows, n_cols, cell, move_ok, moves, free_flat,
    clearance, resolution, static_threshold, offsets, starts, ends, flags, positions, half,
    circle, threshold, steps_per_cm, h, max_expansions,
):  # fmt: skip
    n_iv = starts.shape[0]
    root = n_iv
    n_states = n_iv + 1
    g = np.full(n_states, np.inf)
    depart = np.full(n_states, np.nan)
    parent = np.full(n_states, -1, dtype=np.int64)
    closed = np.zeros(n_states, dtype=np.bool_)
    state_cell = np.empty(n_states, dtype=np.int64)
    for c in range(n_rows * n_cols):
        for j in range(offsets[c], offsets[c + 1]):
            state_cell[j] = c
    start_col = min(max(int(math.floor(start_x / cell)), 0), n_cols - 1)
    start_row = min(max(int(math.floor(start_y / cell)), 0), n_rows - 1)
    start_cell = start_row * n_cols + start_col
    state_cell[root] = start_cell
    # the root's interval: from now until the start point is first unsafe
    n_steps = flags.shape[1]
    root_end = -1.0
    k = int(math.ceil(start_t))
    while k < n_steps and _point_clear(start_x, start_y, k, positions, half, circle, threshold):
        root_end = float(k)
        k += 1
    g[root] = start_t
    best = root
    best_h = h[start_cell]
    expansions = 0
    found = -1
    if root_end < start_t:
        return found, best, expansions, g, depart, parent, state_cell
    heap = [(start_t + h[start_cell], root)]
    while heap:
        _f, s = heapq.heappop(heap)
        if closed[s]:
            continue
        closed[s] = True
        expansions += 1
        a = state_cell[s]
        if s != root and h[a] < best_h:
            best_h = h[a]
            best = s
        if a == goal_cell and s != root:
            found = s
            break
        if expansions >= max_expansions:
            break
        g_s = g[s]
        if s == root:
            ox, oy = start_x, start_y
            end_a = root_end
            pre_cell = -1
        else:
            ox = (a % n_cols + 0.5) * cell
            oy = (a // n_cols + 0.5) * cell
            end_a = float(ends[s])
            pre_cell = a
        row = a // n_cols
        col = a % n_cols
        n_options = moves.shape[0] + (1 if s == root else 0)
        for m in range(n_options):
            if m < moves.shape[0]:
                r2 = row + moves[m, 0]
                c2 = col + moves[m, 1]
            else:  # from the exact start to its own cell's centre
                r2 = row
                c2 = col
            if r2 < 0 or c2 < 0 or r2 >= n_rows or c2 >= n_cols:
                continue
            b = r2 * n_cols + c2
            if not free_flat[b] or h[b] == np.inf:
                continue
            bx = (c2 + 0.5) * cell
            by = (r2 + 0.5) * cell
            if s == root:
                if not _segment_clear(ox, oy, bx, by, clearance, resolution, static_threshold):
                    continue
            elif not move_ok[a, m]:
                continue
            duration = math.hypot(bx - ox, by - oy) * steps_per_cm
            if duration <= 0.0:
                continue
            t_lo = g_s + duration
            t_hi = end_a + duration
            for j in range(offsets[b], offsets[b + 1]):
                sb = float(starts[j])
                eb = float(ends[j])
                if eb < t_lo:
                    continue
                if sb > t_hi:
                    break
                if closed[j]:
                    continue
                t_arr = max(t_lo, sb)
                limit = min(eb, t_hi)
                while t_arr <= limit:
                    if _transit_clear(
                        ox, oy, bx, by, t_arr - duration, t_arr, pre_cell, b, flags, positions,
                        half, circle, threshold,
                    ):  # fmt: skip
                        break
                    t_arr = math.floor(t_arr) + 1.0
                if t_arr > limit or t_arr >= g[j]:
                    continue
                g[j] = t_arr
                depart[j] = t_arr - duration
                parent[j] = s
                heapq.heappush(heap, (t_arr + h[b], j))
    return found, best, expansions, g, depart, parent, state_cell


@dataclass(frozen=True)
class SippResult:
    """A timed path: the robot is at ``points_cm[i]`` at step-time ``times_steps[i]`` and
    moves linearly in between (equal consecutive points are waits).

    Attributes:
        found: a safe timed path to the goal cell exists (within the horizon).
        times_steps: ``(N,)`` non-decreasing, in control steps from the episode's start.
        points_cm: ``(N, 2)``.
        arrival_steps: step-time of arrival at the goal cell's centre (NaN if not found).
        expansions: states expanded (the paper's measure of effort).
        reason: why nothing was found (empty if found).
    """

    found: bool
    times_steps: np.ndarray
    points_cm: np.ndarray
    arrival_steps: float
    expansions: int
    reason: str = ""

    def position_at(self, t_steps: float) -> np.ndarray:
        """Where the plan has the robot at step-time ``t_steps`` (clamped to its ends)."""
        times = self.times_steps
        if t_steps <= times[0]:
            return self.points_cm[0].copy()
        if t_steps >= times[-1]:
            return self.points_cm[-1].copy()
        i = int(np.searchsorted(times, t_steps, side="right")) - 1
        span = times[i + 1] - times[i]
        f = 0.0 if span <= 0 else (t_steps - times[i]) / span
        return self.points_cm[i] + f * (self.points_cm[i + 1] - self.points_cm[i])


def plan_sipp(
    grid: SippMap,
    intervals: SafeIntervals,
    positions_cm: np.ndarray,
    half_extent_cm: np.ndarray,
    is_circle: np.ndarray,
    start_cm: np.ndarray,
    goal_cm: np.ndarray,
    speed_cm_per_step: float,
    start_step: float = 0.0,
    max_expansions: int = 5_000_000,
) -> SippResult:
    """The earliest-arrival safe timed path from ``start_cm`` (at ``start_step``) to the
    centre of ``goal_cm``'s cell (see the module docstring).

    When no safe path exists the result has ``found=False`` and the timed path to the
    reached state nearest the goal (by static travel time): a best effort.
    """
    if not (math.isfinite(speed_cm_per_step) and speed_cm_per_step > 0):
        raise ValueError(f"speed_cm_per_step={speed_cm_per_step!r} must be a finite number > 0")
    steps_per_cm = 1.0 / float(speed_cm_per_step)
    goal_cell = grid.cell_of(np.asarray(goal_cm, dtype=np.float64))
    h = _static_heuristic(
        goal_cell, grid.n_rows, grid.n_cols, grid.cell_cm, grid.move_ok, MOVES, steps_per_cm
    )
    positions = np.ascontiguousarray(positions_cm, dtype=np.float64).reshape(
        positions_cm.shape[0], -1, 2
    )
    start = np.asarray(start_cm, dtype=np.float64)
    found, best, expansions, g, depart, parent, state_cell = _search(
        float(start[0]), float(start[1]), float(start_step), goal_cell, grid.n_rows,
        grid.n_cols, grid.cell_cm, grid.move_ok, MOVES, grid.free.reshape(-1),
        grid.clearance_cm, grid.resolution_cm, grid.robot_radius_cm + grid.static_margin_cm,
        intervals.offsets, intervals.starts, intervals.ends, intervals.flags, positions,
        np.ascontiguousarray(half_extent_cm, dtype=np.float64),
        np.ascontiguousarray(is_circle, dtype=np.bool_), intervals.threshold_cm, steps_per_cm,
        h, int(max_expansions),
    )  # fmt: skip
    end = found if found >= 0 else best
    chain = []
    s = int(end)
    root = intervals.starts.shape[0]
    while s != root and s >= 0:
        chain.append(s)
        s = int(parent[s])
    chain.reverse()
    times = [float(start_step)]
    points = [start.copy()]
    for s in chain:
        centre = grid.centre(int(state_cell[s]))
        times.append(float(depart[s]))
        points.append(points[-1].copy())
        times.append(float(g[s]))
        points.append(centre)
    reason = ""
    if found < 0:
        if not np.isfinite(h[grid.cell_of(start)]) and not chain:
            reason = "the goal is unreachable on the static grid"
        elif expansions >= max_expansions:
            reason = f"search stopped after {expansions} expansions"
        else:
            reason = "no safe timed path within the horizon"
    return SippResult(
        found=found >= 0,
        times_steps=np.array(times),
        points_cm=np.array(points),
        arrival_steps=float(g[found]) if found >= 0 else math.nan,
        expansions=int(expansions),
        reason=reason,
    )
