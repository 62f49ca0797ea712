"""The env's observation: its space, the compiled call that fills it each step (sensing,
episode metrics and the static cost-to-go in one), and the metrics reported in ``info``."""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from gymnasium import spaces

from dpf_gym.config import EnvConfig
from dpf_gym.sensors import sense_kernel

__all__ = [
    "VELOCITY_BOUND_CM_S",
    "cost_at",
    "episode_metrics",
    "grid_cell",
    "new_metric_state",
    "observation_params",
    "observation_space",
    "observe_kernel",
]

VELOCITY_BOUND_CM_S = 200.0

# slots of the episode-metric state array advanced by observe_kernel
_PATH_LENGTH, _TURN, _HEADING, _HAS_HEADING, _MIN_CLEARANCE, _CLEARANCE_SUM = range(6)
_N_METRICS = 6


# slots of the per-episode parameter array handed to observe_kernel
_P_RESOLUTION, _P_RADIUS, _P_WIDTH, _P_HEIGHT, _P_LIDAR_RANGE, _P_TRACKING_RANGE = range(6)


def observation_space(config: EnvConfig, width: float, height: float) -> spaces.Dict:
    """The ``Dict`` space of a world ``width`` x ``height`` cm (see the env's docstring)."""
    sensors = config.sensors
    k = sensors.max_tracked
    extent = float(max(width, height)) * 2.0 + 100.0
    return spaces.Dict(
        {
            "position": spaces.Box(0.0, np.array([width, height], np.float32), dtype=np.float32),
            "velocity": spaces.Box(-VELOCITY_BOUND_CM_S, VELOCITY_BOUND_CM_S, (2,), np.float32),
            "goal": spaces.Box(0.0, np.array([width, height], np.float32), dtype=np.float32),
            "lidar": spaces.Box(0.0, sensors.lidar_range_cm, (sensors.n_beams,), np.float32),
            "obstacles_rel_pos": spaces.Box(-extent, extent, (k, 2), np.float32),
            "obstacles_vel": spaces.Box(
                -VELOCITY_BOUND_CM_S, VELOCITY_BOUND_CM_S, (k, 2), np.float32
            ),
            "obstacles_radius": spaces.Box(0.0, extent, (k,), np.float32),
            "obstacles_mask": spaces.Box(0.0, 1.0, (k,), np.float32),
        }
    )


def observation_params(
    config: EnvConfig, resolution_cm: float, width: float, height: float
) -> np.ndarray:
    """The per-episode numbers :func:`observe_kernel` reads, in its slot order."""
    params = np.zeros(6)
    params[_P_RESOLUTION] = resolution_cm
    params[_P_RADIUS] = config.robot.robot_radius_cm
    params[_P_WIDTH], params[_P_HEIGHT] = width, height
    params[_P_LIDAR_RANGE] = config.sensors.lidar_range_cm
    params[_P_TRACKING_RANGE] = config.sensors.tracking_range_cm
    return params


def new_metric_state() -> np.ndarray:
    """The episode-metric state at reset: nothing travelled, no clearance seen yet."""
    state = np.zeros(_N_METRICS)
    state[_MIN_CLEARANCE] = math.inf
    return state


@numba.njit(cache=True)
def observe_kernel(
    x, y, px, py, vx, vy, stepped, body_pos, lidar, rel, vel, radius, mask, position, velocity,
    state, cost_cm, params, directions, blocking_rects, static_rects, body_half, body_circle,
    body_vel, body_radius,
):  # fmt: skip
    """Fill the observation arrays, advance the episode metrics, look up the cost-to-go.

    One compiled call per step, into arrays the caller allocates (a fresh set per step:
    numba would box arrays it allocated itself at several times the cost). The arguments
    from ``state`` on are the same objects all episode long, passed as one tuple. Metrics: path
    length, summed absolute heading change (of steps longer than 1e-3 cm), minimum and summed
    clearance (robot surface to nearest obstacle surface).

    Returns the static cost-to-go (cm) of the robot's cell (inf inside the inflated margin)
    and the metric sums as plain floats: path length, turn, minimum clearance, clearance sum.
    """
    rel[:] = 0.0
    vel[:] = 0.0
    radius[:] = 0.0
    mask[:] = 0.0
    surface = sense_kernel(
        x, y, directions, params[_P_LIDAR_RANGE], blocking_rects, static_rects, body_pos,
        body_half, body_circle, body_vel, body_radius, params[_P_TRACKING_RANGE], lidar, rel,
        vel, radius, mask,
    )  # fmt: skip
    position[0] = min(max(x, 0.0), params[_P_WIDTH])
    position[1] = min(max(y, 0.0), params[_P_HEIGHT])
    velocity[0] = min(max(vx, -VELOCITY_BOUND_CM_S), VELOCITY_BOUND_CM_S)
    velocity[1] = min(max(vy, -VELOCITY_BOUND_CM_S), VELOCITY_BOUND_CM_S)
    clearance = surface - params[_P_RADIUS]
    if stepped:
        dx = x - px
        dy = y - py
        step = math.sqrt(dx * dx + dy * dy)
        state[_PATH_LENGTH] += step
        if step > 1e-3:
            heading = math.atan2(dy, dx)
            if state[_HAS_HEADING] > 0.0:
                turn = (heading - state[_HEADING] + math.pi) % (2.0 * math.pi) - math.pi
                state[_TURN] += abs(turn)
            state[_HEADING] = heading
            state[_HAS_HEADING] = 1.0
    state[_MIN_CLEARANCE] = min(state[_MIN_CLEARANCE], clearance)
    state[_CLEARANCE_SUM] += clearance
    n_rows, n_cols = cost_cm.shape
    resolution = params[_P_RESOLUTION]
    row = min(max(int(y // resolution), 0), n_rows - 1)
    col = min(max(int(x // resolution), 0), n_cols - 1)
    return (
        cost_cm[row, col],
        state[_PATH_LENGTH],
        state[_TURN],
        state[_MIN_CLEARANCE],
        state[_CLEARANCE_SUM],
    )


def episode_metrics(
    outcome: str,
    metric_values: tuple[float, float, float, float],
    steps: int,
    control_dt_s: float,
    collisions: int,
    shortest_length_cm: float,
) -> dict[str, Any]:
    """``info["metrics"]`` from the sums :func:`observe_kernel` returned last."""
    path_length, turn, min_clearance, clearance_sum = metric_values
    return {
        "outcome": outcome,
        "path_length_cm": path_length,
        "travel_time_s": steps * control_dt_s,
        "collisions": collisions,
        "min_clearance_cm": min_clearance,
        "mean_clearance_cm": clearance_sum / (steps + 1),
        "smoothness": turn / (path_length / 100.0) if path_length > 0 else 0.0,
        "steps": steps,
        "shortest_length_cm": shortest_length_cm,
    }


def grid_cell(grid: np.ndarray, position: Any, resolution_cm: float) -> tuple[int, int]:
    """``(row, col)`` of the cell of ``grid`` under a position (clipped into the grid)."""
    n_rows, n_cols = grid.shape
    row = min(max(int(position[1] // resolution_cm), 0), n_rows - 1)
    col = min(max(int(position[0] // resolution_cm), 0), n_cols - 1)
    return row, col


def cost_at(cost_to_go_cm: np.ndarray, position: Any, resolution_cm: float) -> float:
    """Static cost-to-go (cm) at a position: a scalar lookup, no array conversion."""
    row, col = grid_cell(cost_to_go_cm, position, resolution_cm)
    value = float(cost_to_go_cm[row, col])
    if value == math.inf:
        value = _nearest_finite(cost_to_go_cm, row, col, resolution_cm)
    return value


@numba.njit(cache=True)
def _nearest_finite(cost_cm: np.ndarray, row: int, col: int, resolution_cm: float) -> float:
    """Cost-to-go for a cell without one (contact pushed the robot centre into the inflated
    margin): the nearest finite cell's value plus the distance to it, searched in a window
    that grows until it finds one. Only runs while the robot touches something."""
    n_rows, n_cols = cost_cm.shape
    half = 8
    while True:
        r0, r1 = max(row - half, 0), min(row + half + 1, n_rows)
        c0, c1 = max(col - half, 0), min(col + half + 1, n_cols)
        best = math.inf
        for r in range(r0, r1):
            for c in range(c0, c1):
                value = cost_cm[r, c]
                if value < math.inf:
                    best = min(best, value + math.hypot(r - row, c - col) * resolution_cm)
        if best < math.inf:
            return best
        if r0 == 0 and c0 == 0 and r1 == n_rows and c1 == n_cols:
            return 0.0  # no finite cell at all (cannot happen after reset's checks)
        half *= 2
