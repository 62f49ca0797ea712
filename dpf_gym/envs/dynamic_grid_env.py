"""``DynamicGridEnv``: a holonomic disc robot among static blocks and moving bodies.

## Description

The robot must drive from a start to a goal in a 2-D world (cm, origin bottom-left) whose
static blocks are known a priori (the paper's "static offline map", handed over in
``info["map_prior"]`` at reset) and whose moving bodies are known only as perceived by the
robot's lidar and tracker. Physics is pymunk; the static layer is also rasterised into an
occupancy grid at ``resolution_cm``.

## Action space

``Box(-1, 1, (2,), float32)``: a velocity command normalised by the robot's maximum speed,
``v = action * max_speed_cm_s``, then clipped to the disc of radius ``max_speed_cm_s``. A NaN
or infinite action raises ValueError.

## Observation space

A ``Dict`` (all float32, cm and cm/s, world frame):

| key | shape | meaning |
|---|---|---|
| ``position`` | (2,) | robot centre |
| ``velocity`` | (2,) | robot velocity over the last control period |
| ``goal`` | (2,) | goal position |
| ``lidar`` | (n_beams,) | range to the first obstacle per beam, capped at ``lidar_range_cm``; beam 0 along +x, counter-clockwise over 360 degrees |
| ``obstacles_rel_pos`` | (max_tracked, 2) | tracked moving bodies, position relative to the robot, nearest first |
| ``obstacles_vel`` | (max_tracked, 2) | their velocities |
| ``obstacles_radius`` | (max_tracked,) | their bounding radii |
| ``obstacles_mask`` | (max_tracked,) | 1 for a valid row, 0 for padding |

A body is tracked when its surface is within ``tracking_range_cm`` and its centre is in line
of sight (not hidden behind a static block).

## Rewards

Per step, the sum of the terms reported in ``info["reward_terms"]``: ``progress``
(``progress_per_cm`` x decrease of the static cost-to-go to the goal, measured on the
inflated grid, so driving into a wall never pays), ``goal`` (bonus on arrival),
``collision`` (minus ``collision_penalty`` per new contact event), ``time``
(minus ``time_penalty_per_s`` x control period).

## Episode end

``terminated`` when the robot centre is within ``goal_tolerance_cm`` of the goal (outcome
``success``) or, with ``on_collision="terminate"`` (default), at the first collision event
(outcome ``collision``). ``truncated`` by Gymnasium's ``TimeLimit`` at the id's
``max_episode_steps``.

## Info

At reset: ``map_prior`` (occupancy, inflated occupancy, resolution_cm, origin_cm, width_cm,
height_cm, robot_radius_cm: plain arrays and numbers; moving bodies are never in it),
``start_cm``, ``goal_cm``, ``metrics``. Every step: ``metrics`` (outcome, path_length_cm,
travel_time_s, collisions, min_clearance_cm, mean_clearance_cm, smoothness in rad/m,
steps), ``reward_terms``, ``collision_events`` (new this step).

## Arguments

``gym.make(id, render_mode=None, **overrides)``: any field of the config dataclasses in
:mod:`dpf_gym.config` (for example ``max_speed_cm_s=10``, ``n_beams=64``,
``on_collision="continue"``, ``static_density=0.2`` for the random id). Unknown names raise
TypeError listing the valid ones.

## Version History

* v0: initial release; the privileged channel (``privileged_info``, off by default)
  added later, changing nothing of an episode without it.
"""

from __future__ import annotations

import math
import os
import sys
from typing import Any

import gymnasium as gym
import numba
import numpy as np
from gymnasium import spaces

from dpf_gym.config import EnvConfig, MovingBodyConfig
from dpf_gym.grid import cells_to_cm, check_grid_size, cm_to_cell, make_map_prior
from dpf_gym.maps.presets import preset as get_preset
from dpf_gym.maps.random_world import crossing_segment, generate_random_layout
from dpf_gym.physics import (
    MOTION_CODES,
    BodyArrays,
    World,
    WorldLayout,
    body_path_is_free,
    path_position,
    wall_rects,
)
from dpf_gym.planning import distance_field, path_from_field, polyline_length, shortcut_path
from dpf_gym.rendering import OVERLAY_KEYS
from dpf_gym.sensors import beam_angles, beam_directions, sense_kernel

__all__ = ["DynamicGridEnv", "display_available"]

#: matplotlib backends that never open a window
_NON_INTERACTIVE_BACKENDS = frozenset({"agg", "pdf", "pgf", "ps", "svg", "cairo", "template"})


def display_available() -> bool:
    """Whether ``render_mode="human"`` can open a window here.

    False on Linux/BSD without ``DISPLAY`` or ``WAYLAND_DISPLAY``, and wherever ``MPLBACKEND``
    names a backend that draws into files only (``agg``, ``pdf``, ...).
    """
    backend = os.environ.get("MPLBACKEND", "").strip().lower()
    if backend in _NON_INTERACTIVE_BACKENDS or backend.startswith("module://"):
        return False
    if sys.platform.startswith(("linux", "freebsd", "openbsd", "netbsd")):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


_VELOCITY_BOUND_CM_S = 200.0

# slots of the episode-metric state array advanced by _observe_kernel
_PATH_LENGTH, _TURN, _HEADING, _HAS_HEADING, _MIN_CLEARANCE, _CLEARANCE_SUM = range(6)
_N_METRICS = 6


# slots of the per-episode parameter array handed to _observe_kernel
_P_RESOLUTION, _P_RADIUS, _P_WIDTH, _P_HEIGHT, _P_LIDAR_RANGE, _P_TRACKING_RANGE = range(6)


@numba.njit(cache=True)
def _observe_kernel(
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
    velocity[0] = min(max(vx, -_VELOCITY_BOUND_CM_S), _VELOCITY_BOUND_CM_S)
    velocity[1] = min(max(vy, -_VELOCITY_BOUND_CM_S), _VELOCITY_BOUND_CM_S)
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


class DynamicGridEnv(gym.Env):
    """Path planning among moving obstacles (see the module docstring for the full spec)."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        preset: str = "static_300x150",
        render_mode: str | None = None,
        config: EnvConfig | None = None,
        **overrides: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode={render_mode!r} is not supported; use one of "
                f"{self.metadata['render_modes']} or None"
            )
        base = config if config is not None else get_preset(preset)
        self.config: EnvConfig = base.with_overrides(overrides)
        self.preset = preset
        self.render_mode = render_mode
        # human mode without a display: say so once, then draw nothing and never sleep
        self._no_window = render_mode == "human" and not display_available()
        if self._no_window:
            gym.logger.warn(
                'render_mode="human" needs a display, and none is available here (no DISPLAY '
                "or WAYLAND_DISPLAY, or a file-only MPLBACKEND): nothing will be shown. Use "
                'render_mode="rgb_array" and save the frames env.render() returns.'
            )
        self._episode_over = False
        cfg = self.config
        self._max_speed = cfg.robot.max_speed_cm_s
        self._max_tracked = cfg.sensors.max_tracked
        self._n_beams = cfg.sensors.n_beams
        self._control_dt = cfg.episode.control_dt_s
        self._reward_cfg = cfg.reward
        self._goal_tolerance = cfg.episode.goal_tolerance_cm
        self._terminate_on_collision = cfg.episode.on_collision == "terminate"
        self._stuck_window_steps = int(round(cfg.episode.stuck_window_s / cfg.episode.control_dt_s))
        self._stuck_progress_cm = float(cfg.episode.stuck_progress_cm)
        self._time_term = -cfg.reward.time_penalty_per_s * cfg.episode.control_dt_s
        self._beam_angles = beam_angles(cfg.sensors.n_beams)
        self._beam_directions = beam_directions(cfg.sensors.n_beams)
        self._prior_cache: dict[tuple, dict[str, Any]] = {}
        self._fixed_bodies_checked = False

        world_width, world_height = self._world_size()
        check_grid_size(world_width, world_height, cfg.episode.resolution_cm, self._size_source())
        if cfg.world.random is None:
            # Fail at construction, not at the first reset, for impossible geometry.
            prior = self._map_prior(
                cfg.world.static_rects_cm, cfg.world.width_cm, cfg.world.height_cm
            )
            self._check_endpoints(prior, np.array(cfg.world.start_cm), np.array(cfg.world.goal_cm))
            self._check_bodies(cfg.world.moving_bodies, prior)
        width, height = self._world_size()
        k = cfg.sensors.max_tracked
        extent = float(max(width, height)) * 2.0 + 100.0
        self.observation_space = spaces.Dict(
            {
                "position": spaces.Box(
                    0.0, np.array([width, height], np.float32), dtype=np.float32
                ),
                "velocity": spaces.Box(
                    -_VELOCITY_BOUND_CM_S, _VELOCITY_BOUND_CM_S, (2,), np.float32
                ),
                "goal": spaces.Box(0.0, np.array([width, height], np.float32), dtype=np.float32),
                "lidar": spaces.Box(
                    0.0, cfg.sensors.lidar_range_cm, (cfg.sensors.n_beams,), np.float32
                ),
                "obstacles_rel_pos": spaces.Box(-extent, extent, (k, 2), np.float32),
                "obstacles_vel": spaces.Box(
                    -_VELOCITY_BOUND_CM_S, _VELOCITY_BOUND_CM_S, (k, 2), np.float32
                ),
                "obstacles_radius": spaces.Box(0.0, extent, (k,), np.float32),
                "obstacles_mask": spaces.Box(0.0, 1.0, (k,), np.float32),
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._world: World | None = None
        self._renderer = None
        self._overlay: dict[str, Any] = {}

    # -- geometry helpers ------------------------------------------------------------
    def _world_size(self) -> tuple[float, float]:
        world = self.config.world
        if world.random is not None:
            from dpf_gym.maps.random_world import fixed_static_layer

            fixed = fixed_static_layer(world.random, self.config.episode.resolution_cm)
            if fixed is not None:  # a MovingAI or ROS map
                free, _, cell_cm = fixed
                rows, cols = free.shape
                return cols * cell_cm, rows * cell_cm
        return world.width_cm, world.height_cm

    def _size_source(self) -> str:
        """What sets the world's size, for a size error."""
        random = self.config.world.random
        if random is not None and random.movingai_map is not None:
            return f"the MovingAI map {random.movingai_map} at cell_cm={random.cell_cm:g}"
        return "width_cm/height_cm"

    def _map_prior(self, rects: tuple, width: float, height: float) -> dict[str, Any]:
        key = (rects, width, height)
        prior = self._prior_cache.get(key)
        if prior is None:
            prior = make_map_prior(
                rects,
                width,
                height,
                self.config.episode.resolution_cm,
                self.config.robot.robot_radius_cm,
            )
            for value in prior.values():
                if isinstance(value, np.ndarray):
                    value.flags.writeable = False  # the cached copy: nobody may edit it
            random = self.config.world.random
            if random is None or random.movingai_map is not None or random.ros_map is not None:
                self._prior_cache[key] = prior  # a fixed map: rasterise once
        return prior

    def _check_endpoints(self, prior: dict[str, Any], start: np.ndarray, goal: np.ndarray) -> None:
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

    def _check_bodies(self, bodies: tuple[MovingBodyConfig, ...], prior: dict[str, Any]) -> None:
        layout_rects = np.concatenate(
            [
                np.array(self.config.world.static_rects_cm, dtype=np.float64).reshape(-1, 4),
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

    # -- Gymnasium API ---------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if options:
            raise ValueError(f"reset options are not supported, got {sorted(options)}")
        cfg = self.config
        rng = self.np_random
        world_cfg = cfg.world
        n_crossing_auto = 0
        if world_cfg.random is not None:
            layout = generate_random_layout(
                world_cfg.random,
                world_cfg.width_cm,
                world_cfg.height_cm,
                cfg.robot.robot_radius_cm,
                cfg.episode.resolution_cm,
                rng,
            )
            rects, width, height = layout.rects_cm, layout.width_cm, layout.height_cm
            start_nominal, goal_nominal = np.array(layout.start_cm), np.array(layout.goal_cm)
            body_configs = layout.bodies
            n_crossing_auto = layout.n_crossing
            jitter = 0.0
        else:
            rects, width, height = (
                world_cfg.static_rects_cm,
                world_cfg.width_cm,
                world_cfg.height_cm,
            )
            start_nominal, goal_nominal = np.array(world_cfg.start_cm), np.array(world_cfg.goal_cm)
            body_configs = world_cfg.moving_bodies
            jitter = world_cfg.start_goal_jitter_cm
        prior = self._map_prior(rects, width, height)
        free = ~prior["inflated"]
        start = self._jitter(start_nominal, jitter, free, prior)
        goal = self._jitter(goal_nominal, jitter, free, prior)
        goal_cell = tuple(cm_to_cell(goal, prior))
        start_cell = tuple(cm_to_cell(start, prior))
        field = distance_field(free, goal_cell)
        if not math.isfinite(field[start_cell]):
            raise ValueError(f"start {start} and goal {goal} are disconnected in the inflated map")
        # cells -> cm (read only; at 1 cm cells the field itself, without a 3 MB copy)
        resolution = prior["resolution_cm"]
        self._cost_to_go_cm = field if resolution == 1.0 else field * resolution
        self._resolution = prior["resolution_cm"]
        self._width, self._height = float(width), float(height)
        params = np.zeros(6)
        params[_P_RESOLUTION] = self._resolution
        params[_P_RADIUS] = cfg.robot.robot_radius_cm
        params[_P_WIDTH], params[_P_HEIGHT] = self._width, self._height
        params[_P_LIDAR_RANGE] = cfg.sensors.lidar_range_cm
        params[_P_TRACKING_RANGE] = cfg.sensors.tracking_range_cm
        self._params = params
        shortest_cm = cells_to_cm(path_from_field(field, free, start_cell), prior)
        self._shortest_path_cm = shortest_cm
        self._shortest_length_cm = _any_angle_length(shortest_cm, start, goal, free, prior)

        static_rects = np.array(rects, dtype=np.float64).reshape(-1, 4)
        walls = wall_rects(prior["width_cm"], prior["height_cm"])
        blocking = np.concatenate([static_rects, walls])
        for _ in range(n_crossing_auto):
            body_configs = body_configs + (
                self._auto_crossing(shortest_cm, blocking, world_cfg.random, rng),
            )
        bodies = self._sample_bodies(body_configs, shortest_cm, rng)
        self._keep_bodies_off(bodies, body_configs, start, goal)
        layout = WorldLayout(
            width_cm=float(width),
            height_cm=float(height),
            static_rects_cm=static_rects,
            robot_start_cm=start,
            robot_radius_cm=cfg.robot.robot_radius_cm,
            max_speed_cm_s=cfg.robot.max_speed_cm_s,
            control_dt_s=cfg.episode.control_dt_s,
            physics_substeps=cfg.episode.physics_substeps,
            bodies=bodies,
        )
        self._world = World(
            layout,
            np.random.default_rng(rng.integers(2**63)),
            skip_contact_free=cfg.episode.skip_contact_free_physics,
        )
        self._start = start
        self._goal = goal
        self._goal_f32 = goal.astype(np.float32)
        self._goal_xy = (float(goal[0]), float(goal[1]))
        self._radii = np.ascontiguousarray(bodies.bounding_radius_cm, dtype=np.float64)
        self._static_rects = static_rects
        self._trajectory = [(float(start[0]), float(start[1]))]
        self._steps = 0
        self._outcome = "running"
        self._episode_over = False
        self._metric_state = np.zeros(_N_METRICS)
        self._metric_state[_MIN_CLEARANCE] = math.inf
        self._bind_observe_arrays()
        obs, cost_to_go = self._observe()
        self._last_cost = float(cost_to_go if cost_to_go != math.inf else self._cost_at(start))
        # env-side stuck rule: the best cost-to-go after each step (index = step)
        self._best_costs = [self._last_cost]
        self._overlay = {}
        self._renderer = None  # the static layer may have changed
        info = {
            # a fresh copy each reset: users keep what reset returns (Gymnasium's contract)
            "map_prior": {
                k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in prior.items()
            },
            "robot": self.robot_facts(),
            "start_cm": start.copy(),
            "goal_cm": goal.copy(),
            "metrics": self._metrics(),
        }
        if cfg.episode.privileged_info:
            info["future_bodies"] = self._future_bodies()
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _future_bodies(self) -> dict[str, Any]:
        """``info["future_bodies"]`` (the privileged channel; see the module docstring)."""
        horizon = self.config.episode.privileged_horizon_steps
        if horizon is None and self.spec is not None:
            # Gymnasium strips max_episode_steps from the unwrapped env's spec: read the
            # registered id's TimeLimit instead
            from gymnasium.envs.registration import registry

            registered = registry.get(self.spec.id)
            horizon = registered.max_episode_steps if registered is not None else None
        if horizon is None:
            raise ValueError(
                "privileged_info=True needs the episode's horizon, and this env has no "
                "max_episode_steps in its spec: pass privileged_horizon_steps=N as well"
            )
        bodies = self._world.bodies
        return {
            "position_cm": self._world.future_positions(int(horizon)),
            "shape": ["circle" if c else "box" for c in bodies.is_circle.tolist()],
            "is_circle": bodies.is_circle.copy(),
            "half_extent_cm": bodies.half_extent_cm.copy(),
            "radius_cm": bodies.bounding_radius_cm.copy(),
            "control_dt_s": float(self._control_dt),
            "horizon_steps": int(horizon),
        }

    def step(self, action):
        world = self._world
        if world is None:
            raise RuntimeError("call reset() before step()")
        if self._episode_over:
            raise RuntimeError(
                f"the episode is over (outcome {self._outcome!r}: terminated); call reset() "
                "before step() again"
            )
        if type(action) is np.ndarray and action.shape == (2,):
            ax, ay = action.tolist()  # the common case, without numpy scalars
        elif np.shape(action) != (2,):
            raise ValueError(
                f"action must have shape (2,) (a normalised velocity), got shape {np.shape(action)}"
            )
        else:
            ax, ay = float(action[0]), float(action[1])
        if not (math.isfinite(ax) and math.isfinite(ay)):
            raise ValueError(
                f"action {[ax, ay]} contains NaN or infinity; actions must be finite "
                "numbers in [-1, 1] (a normalised velocity)"
            )
        max_speed = self._max_speed
        command = (min(max(ax, -1.0), 1.0) * max_speed, min(max(ay, -1.0), 1.0) * max_speed)
        previous = world.robot_xy
        new_events = world.step(command)
        position = world.robot_xy
        self._steps += 1
        self._trajectory.append(position)
        obs, cost_to_go = self._observe(previous)
        if cost_to_go == math.inf:
            cost_to_go = self._cost_at(position)
        reward_cfg = self._reward_cfg
        progress = (self._last_cost - cost_to_go) * reward_cfg.progress_per_cm
        self._last_cost = cost_to_go
        goal = self._goal_xy
        reached = math.hypot(position[0] - goal[0], position[1] - goal[1]) <= self._goal_tolerance
        collided = new_events > 0 and self._terminate_on_collision
        progress = float(progress)
        goal_term = reward_cfg.goal_bonus if reached else 0.0
        collision_term = -reward_cfg.collision_penalty * new_events
        time_term = self._time_term
        terms = {
            "progress": progress,
            "goal": goal_term,
            "collision": collision_term,
            "time": time_term,
        }
        best = self._best_costs[-1]
        self._best_costs.append(cost_to_go if cost_to_go < best else best)
        stuck = False
        if collided:
            self._outcome = "collision"
        elif reached:
            self._outcome = "success"
        elif self._stuck_window_steps and self._steps >= self._stuck_window_steps:
            before = self._best_costs[self._steps - self._stuck_window_steps]
            if before - self._best_costs[-1] < self._stuck_progress_cm:
                stuck = True
                self._outcome = "stuck"
        info = {"metrics": self._metrics(), "reward_terms": terms, "collision_events": new_events}
        if self.render_mode == "human":
            self.render()
        reward = float(progress + goal_term + collision_term + time_term)  # = sum(terms)
        terminated = reached or collided
        self._episode_over = terminated or stuck
        return obs, reward, terminated, stuck, info

    def robot_facts(self) -> dict[str, float]:
        """What the robot knows about itself (``info["robot"]`` at reset): its maximum speed
        (cm/s, what an action of norm 1 commands), control period (s) and radius (cm).
        Agents read these instead of duplicating them in their parameters."""
        cfg = self.config
        return {
            "max_speed_cm_s": float(cfg.robot.max_speed_cm_s),
            "control_dt_s": float(cfg.episode.control_dt_s),
            "radius_cm": float(cfg.robot.robot_radius_cm),
        }

    # -- internals -------------------------------------------------------------------
    def _jitter(
        self, nominal: np.ndarray, jitter: float, free: np.ndarray, prior: dict
    ) -> np.ndarray:
        """Nominal point moved by a uniform draw; redrawn (then nominal) if it lands blocked."""
        if jitter <= 0:
            return nominal.astype(np.float64)
        for _ in range(10):
            point = nominal + self.np_random.uniform(-jitter, jitter, 2)
            if free[tuple(cm_to_cell(point, prior))]:
                return point
        return nominal.astype(np.float64)

    def _cost_at(self, position: np.ndarray) -> float:
        """Static cost-to-go (cm) at a position: a scalar lookup, no array conversion."""
        resolution = self._resolution
        n_rows, n_cols = self._cost_to_go_cm.shape
        row = min(max(int(position[1] // resolution), 0), n_rows - 1)
        col = min(max(int(position[0] // resolution), 0), n_cols - 1)
        value = float(self._cost_to_go_cm[row, col])
        if value == math.inf:
            value = _nearest_finite(self._cost_to_go_cm, row, col, resolution)
        return value

    def _sample_bodies(
        self,
        configs: tuple[MovingBodyConfig, ...],
        shortest_cm: np.ndarray,
        rng: np.random.Generator,
    ) -> BodyArrays:
        """Draw every body's episode values (speed, heading, phase) from its ranges."""
        n = len(configs)
        if n == 0:
            return BodyArrays.empty()
        p_max = max(max(len(c.waypoints_cm), 2) for c in configs)
        bodies = BodyArrays(
            position_cm=np.zeros((n, 2)),
            half_extent_cm=np.array([c.half_extent_cm for c in configs], dtype=np.float64),
            is_circle=np.array([c.shape == "circle" for c in configs]),
            motion=np.array([MOTION_CODES[c.motion] for c in configs], dtype=np.int64),
            speed_cm_s=np.zeros(n),
            heading_rad=np.zeros(n),
            heading_noise_rad=np.zeros(n),
            waypoints_cm=np.zeros((n, p_max, 2)),
            waypoint_arc_cm=np.zeros((n, p_max)),
            n_waypoints=np.zeros(n, dtype=np.int64),
            arc_cm=np.zeros(n),
        )
        dt = self.config.episode.control_dt_s
        path_arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(shortest_cm, axis=0).T))])
        for k, c in enumerate(configs):
            speed = float(rng.uniform(*c.speed_cm_s_range))
            bodies.speed_cm_s[k] = speed
            bodies.heading_rad[k] = math.radians(float(rng.uniform(*c.heading_deg_range)))
            bodies.heading_noise_rad[k] = math.radians(c.heading_noise_deg_per_sqrt_s) * math.sqrt(
                dt
            )
            if c.motion in ("linear", "random_walk"):
                bodies.position_cm[k] = c.position_cm
                continue
            wp = np.array(c.waypoints_cm, dtype=np.float64)
            seg = np.hypot(*np.diff(wp, axis=0).T)
            cum = np.concatenate([[0.0], np.cumsum(seg)])
            bodies.waypoints_cm[k, : len(wp)] = wp
            bodies.waypoint_arc_cm[k, : len(wp)] = cum
            bodies.n_waypoints[k] = len(wp)
            total = cum[-1]
            if c.motion == "patrol" or self.config.world.crossing_phase == "random":
                arc0 = float(rng.uniform(0.0, 2.0 * total))
            else:
                arc0 = self._crossing_phase(wp, total, speed, shortest_cm, path_arc, c, rng)
            bodies.arc_cm[k] = arc0
            bodies.position_cm[k] = path_position(wp, arc0)
        return bodies

    def _keep_bodies_off(
        self,
        bodies: BodyArrays,
        configs: tuple[MovingBodyConfig, ...],
        start: np.ndarray,
        goal: np.ndarray,
    ) -> None:
        """No body may start on the robot (at ``start``) or on the goal.

        A body on a path (patrol, crossing) moves on along it, deterministically (no draw),
        to the first point clear of both; a free body there, or a path with no such point,
        is an error naming the options to change. Worlds where no body starts on them (every
        preset's reset) are left exactly as drawn.
        """
        robot_radius = self.config.robot.robot_radius_cm
        radii = bodies.bounding_radius_cm
        points = np.array([start, goal], dtype=np.float64)

        def clear(xy: np.ndarray, k: int) -> bool:
            return bool((np.hypot(*(points - xy).T) > robot_radius + radii[k]).all())

        for k, config in enumerate(configs):
            if clear(bodies.position_cm[k], k):
                continue
            if config.motion in ("patrol", "crossing"):
                n = int(bodies.n_waypoints[k])
                waypoints = bodies.waypoints_cm[k, :n]
                total = float(bodies.waypoint_arc_cm[k, n - 1])
                for shift in np.arange(1.0, 2.0 * total, 1.0):
                    arc = float((bodies.arc_cm[k] + shift) % (2.0 * total))
                    xy = path_position(waypoints, arc)
                    if clear(np.asarray(xy), k):
                        bodies.arc_cm[k] = arc
                        bodies.position_cm[k] = xy
                        break
                else:
                    raise ValueError(
                        f"moving body {k} ({config.motion}) covers the robot's start or the goal "
                        "all along its waypoints_cm; move its waypoints, shrink it, or move "
                        "start_cm/goal_cm (Random-v0: lower n_moving or raise width_cm/height_cm)"
                    )
                continue
            raise ValueError(
                f"moving body {k} ({config.motion}, radius {radii[k]:g} cm) starts on the robot "
                f"at {_xy(start)} or the goal at {_xy(goal)}; move "
                "its position_cm or start_cm/goal_cm (Random-v0: lower n_moving or "
                "moving_radius_cm_range, or raise width_cm/height_cm)"
            )

    def _auto_crossing(self, shortest_cm, blocking, options, rng) -> MovingBodyConfig:
        """A crossing body across the shortest path of a generated world.

        Tries the middle of the path, then points nearer its ends; where no free segment
        fits, a linear body starting on the path takes its place.
        """
        radius = min(
            float(rng.uniform(*options.moving_radius_cm_range)), self.config.robot.robot_radius_cm
        )
        for fraction in (0.5, 0.4, 0.6, 0.3, 0.7):
            segment = crossing_segment(shortest_cm, blocking, radius, fraction=fraction)
            if segment is not None:
                return MovingBodyConfig(
                    motion="crossing",
                    radius_cm=radius,
                    waypoints_cm=segment,
                    speed_cm_s_range=options.moving_speed_cm_s_range,
                )
        middle = shortest_cm[len(shortest_cm) // 2]
        ends = shortest_cm[[0, -1]]
        reach = self.config.robot.robot_radius_cm + radius
        if (np.hypot(*(ends - middle).T) <= reach).any():
            # a short path: the point of it farthest from both ends, so it starts on neither
            gap = np.min(np.hypot(*(shortest_cm[:, None, :] - ends[None]).transpose(2, 0, 1)), 1)
            middle = shortest_cm[int(np.argmax(gap))]
        return MovingBodyConfig(
            motion="linear",
            radius_cm=radius,
            position_cm=(float(middle[0]), float(middle[1])),
            speed_cm_s_range=options.moving_speed_cm_s_range,
        )

    def _crossing_phase(self, wp, total, speed, shortest_cm, path_arc, c, rng) -> float:
        """Arc phase that puts the body where its segment meets the shortest path when a
        robot at full speed gets there (plus a uniform jitter of +-crossing_jitter_s)."""
        a, b = wp[0], wp[1]
        ab = b - a
        t = np.clip(((shortest_cm - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
        nearest = a + t[:, None] * ab
        gap = np.hypot(*(shortest_cm - nearest).T)
        i = int(np.argmin(gap))
        s_meet = float(t[i] * total)
        arrival_s = (
            path_arc[i] / self._max_speed + float(rng.uniform(-1.0, 1.0)) * c.crossing_jitter_s
        )
        return float((s_meet - speed * max(arrival_s, 0.0)) % (2.0 * total))

    def _observe(self, previous_xy: tuple[float, float] | None = None) -> tuple[dict, float]:
        """Observation of the current state, and the static cost-to-go (cm) at the robot.

        With ``previous_xy`` (a step was taken), the episode metrics advance too: the one
        compiled call senses, scores and looks up the cost-to-go. Refreshes
        ``self._metric_values`` (what :meth:`_metrics` reports).
        """
        world = self._world
        x, y = world.robot_xy
        vx, vy = world._velocity
        px, py = previous_xy if previous_xy is not None else (x, y)
        empty = np.empty
        f32 = np.float32
        k = self._max_tracked
        obs = {
            "position": empty(2, f32),
            "velocity": empty(2, f32),
            "goal": self._goal_f32.copy(),
            "lidar": empty(self._n_beams, f32),
            "obstacles_rel_pos": empty((k, 2), f32),
            "obstacles_vel": empty((k, 2), f32),
            "obstacles_radius": empty(k, f32),
            "obstacles_mask": empty(k, f32),
        }
        result = _observe_kernel(
            x,
            y,
            px,
            py,
            vx,
            vy,
            previous_xy is not None,
            world.bodies.position_cm,
            obs["lidar"],
            obs["obstacles_rel_pos"],
            obs["obstacles_vel"],
            obs["obstacles_radius"],
            obs["obstacles_mask"],
            obs["position"],
            obs["velocity"],
            *self._observe_arrays,
        )
        self._metric_values = result[1:]
        return obs, result[0]

    def _metrics(self) -> dict[str, Any]:
        path_length, turn, min_clearance, clearance_sum = self._metric_values
        steps = self._steps
        return {
            "outcome": self._outcome,
            "path_length_cm": path_length,
            "travel_time_s": steps * self._control_dt,
            "collisions": self._world.collision_events,
            "min_clearance_cm": min_clearance,
            "mean_clearance_cm": clearance_sum / (steps + 1),
            "smoothness": turn / (path_length / 100.0) if path_length > 0 else 0.0,
            "steps": steps,
            "shortest_length_cm": self._shortest_length_cm,
        }

    # -- rendering -------------------------------------------------------------------
    def set_render_overlay(self, **overlay: Any) -> None:
        """Data to draw over the world in the next frames (arrays in cm).

        Keys: ``planned_path_cm`` (N, 2) drawn red; ``candidate_paths_cm`` and
        ``path_net_cm`` (lists of (N, 2)) drawn grey dotted; ``markers_cm`` (N, 2), e.g.
        where the agent switched paths. Call with no arguments to clear. The env never
        imports agents: a runner reads an agent's plan and passes it here.
        """
        unknown = sorted(set(overlay) - set(OVERLAY_KEYS))
        if unknown:
            raise ValueError(f"unknown overlay keys {unknown}; valid keys: {list(OVERLAY_KEYS)}")
        self._overlay = {k: v for k, v in overlay.items() if v is not None}

    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render method without specifying any render mode. "
                "You can specify the render_mode at initialization, "
                f'e.g. gym.make("{self.spec.id if self.spec else "dpf_gym/..."}", render_mode="rgb_array")'
            )
            return None
        if self._world is None:
            raise RuntimeError("call reset() before render()")
        if self._no_window:
            return None  # warned at construction; drawing nowhere and sleeping would waste time
        if self._renderer is None:
            from dpf_gym.rendering import WorldRenderer

            self._renderer = WorldRenderer(
                self._world.layout.width_cm,
                self._world.layout.height_cm,
                self._static_rects,
                self.config.robot.robot_radius_cm,
                interactive=self.render_mode == "human",
            )
        world = self._world
        self._renderer.draw(
            robot_cm=world.robot_position_cm,
            start_cm=self._start,
            goal_cm=self._goal,
            body_positions_cm=world.bodies.position_cm,
            body_half_extents_cm=world.bodies.half_extent_cm,
            body_is_circle=world.bodies.is_circle,
            body_velocities_cm_s=world.moving_velocities_cm_s,
            trajectory_cm=np.array(self._trajectory),
            overlay=self._overlay,
            title=f"{self.config.world.name}  t={world.time_s:5.1f} s  {self._outcome}",
        )
        if self.render_mode == "human":
            self._renderer.show(self.metadata["render_fps"])
            return None
        return self._renderer.to_rgb_array()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_renderer"] = None  # figures are not picklable; rebuilt on the next render
        state.pop("_observe_arrays", None)  # rebound to the unpickled world's arrays
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if self._world is not None:  # the world unpickles into fresh arrays: look them up again
            self._bind_observe_arrays()

    def _bind_observe_arrays(self) -> None:
        """The observation kernel's per-episode arguments, gathered once: this episode's
        arrays and the world's, which it updates in place (see :func:`_observe_kernel`)."""
        world = self._world
        bodies = world.bodies
        self._observe_arrays = (
            self._metric_state,
            self._cost_to_go_cm,
            self._params,
            self._beam_directions,
            world.blocking_rects_cm,
            self._static_rects,
            bodies.half_extent_cm,
            bodies.is_circle,
            world.moving_velocities_cm_s,
            self._radii,
        )


def _any_angle_length(
    grid_path_cm: np.ndarray, start: np.ndarray, goal: np.ndarray, free: np.ndarray, prior: dict
) -> float:
    """Length (cm) of the static shortest path from ``start`` to ``goal``, for SPL: the
    octile grid path from the exact endpoints, shortened by line of sight on the inflated
    grid (the same smoothing the planners apply), so it is close to the any-angle geodesic
    rather than the octile cost, which overestimates it by up to 8%."""
    path = np.array(grid_path_cm, dtype=np.float64)
    if len(path) == 0:
        return 0.0
    path = np.vstack([start, path[1:-1], goal]) if len(path) >= 2 else np.vstack([start, goal])
    return polyline_length(shortcut_path(path, free, prior))


def _xy(point: np.ndarray) -> str:
    return f"({float(point[0]):.1f}, {float(point[1]):.1f}) cm"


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
