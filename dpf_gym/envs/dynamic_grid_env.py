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
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from dpf_gym.config import EnvConfig
from dpf_gym.envs.checks import check_bodies, check_endpoints
from dpf_gym.envs.config_checks import check_env_config
from dpf_gym.envs.display import NO_DISPLAY_WARNING, display_available, draw_world, new_renderer
from dpf_gym.envs.episode import MapData, map_data, setup_episode, size_source, world_size
from dpf_gym.envs.ids import ENV_METADATA
from dpf_gym.envs.observation import (
    cost_at,
    episode_metrics,
    grid_cell,
    new_metric_state,
    observation_params,
    observation_space,
    observe_kernel,
)
from dpf_gym.envs.privileged import future_bodies
from dpf_gym.envs.reward import StuckRule, reward_terms
from dpf_gym.grid import check_grid_size
from dpf_gym.maps.presets import preset as get_preset
from dpf_gym.physics import World
from dpf_gym.rendering import OVERLAY_KEYS
from dpf_gym.sensors import beam_angles, beam_directions

__all__ = ["DynamicGridEnv", "display_available"]


class DynamicGridEnv(gym.Env):
    """Path planning among moving obstacles (see the module docstring for the full spec)."""

    metadata = ENV_METADATA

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
            gym.logger.warn(NO_DISPLAY_WARNING)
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
        self._map_cache: dict[tuple, MapData] = {}

        world_width, world_height = world_size(cfg)
        check_grid_size(world_width, world_height, cfg.episode.resolution_cm, size_source(cfg))
        check_env_config(cfg, world_width, world_height, size_source(cfg))
        if cfg.world.random is None:
            # Fail at construction, not at the first reset, for impossible geometry.
            prior = self._map_data(
                cfg.world.static_rects_cm, cfg.world.width_cm, cfg.world.height_cm
            ).prior
            check_endpoints(prior, np.array(cfg.world.start_cm), np.array(cfg.world.goal_cm))
            check_bodies(cfg.world.static_rects_cm, cfg.world.moving_bodies, prior)
        width, height = world_size(cfg)
        self.observation_space: spaces.Dict = observation_space(cfg, width, height)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._world: World | None = None
        self._renderer = None
        self._overlay: dict[str, Any] = {}

    def _map_data(self, rects: tuple, width: float, height: float) -> MapData:
        return map_data(self._map_cache, self.config, rects, width, height)

    # -- Gymnasium API ---------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if options:
            raise ValueError(f"reset options are not supported, got {sorted(options)}")
        cfg = self.config
        rng = self.np_random
        episode = setup_episode(cfg, rng, self._map_data)
        prior, start, goal = episode.prior, episode.start, episode.goal
        self._cost_to_go_cm = episode.cost_to_go_cm
        self._goal_field = episode.goal_field
        self._resolution = prior["resolution_cm"]
        self._width, self._height = episode.width_cm, episode.height_cm
        self._params = observation_params(cfg, self._resolution, self._width, self._height)
        self._shortest_path_cm = episode.shortest_path_cm
        self._shortest_length_cm = episode.shortest_length_cm
        self._world = World(
            episode.layout,
            np.random.default_rng(rng.integers(2**63)),
            skip_contact_free=cfg.episode.skip_contact_free_physics,
        )
        self._start = start
        self._goal = goal
        self._goal_f32 = goal.astype(np.float32)
        self._goal_xy = (float(goal[0]), float(goal[1]))
        bodies = episode.layout.bodies
        self._radii = np.ascontiguousarray(bodies.bounding_radius_cm, dtype=np.float64)
        self._static_rects = episode.static_rects
        self._trajectory = [(float(start[0]), float(start[1]))]
        self._steps = 0
        self._outcome = "running"
        self._episode_over = False
        self._metric_state = new_metric_state()
        self._bind_observe_arrays()
        obs, cost_to_go = self._observe()
        self._last_cost = float(cost_to_go if cost_to_go != math.inf else self._cost_at(start))
        # env-side stuck rule: the best cost-to-go after each step
        self._stuck = StuckRule(self._stuck_window_steps, self._stuck_progress_cm, self._last_cost)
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
            info["future_bodies"] = future_bodies(
                self._world,
                cfg.episode.privileged_horizon_steps,
                self.spec.id if self.spec is not None else None,
                self._control_dt,
            )
        if self.render_mode == "human":
            self.render()
        return obs, info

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
            try:
                ax, ay = float(action[0]), float(action[1])
            except (TypeError, ValueError):
                ax, ay = action[0], action[1]  # named below
        try:
            finite = math.isfinite(ax) and math.isfinite(ay)
        except TypeError:
            raise TypeError(
                f"action {action!r} must hold two numbers (a normalised velocity in [-1, 1]), "
                f"got {type(ax).__name__} and {type(ay).__name__}"
            ) from None
        if not finite:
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
        goal = self._goal_xy
        reached = math.hypot(position[0] - goal[0], position[1] - goal[1]) <= self._goal_tolerance
        collided = new_events > 0 and self._terminate_on_collision
        terms = reward_terms(
            self._reward_cfg, self._last_cost, cost_to_go, reached, new_events, self._time_term
        )
        self._last_cost = cost_to_go
        no_progress = self._stuck.update(cost_to_go)
        stuck = False
        if collided:
            self._outcome = "collision"
        elif reached:
            self._outcome = "success"
        elif no_progress:
            stuck = True
            self._outcome = "stuck"
        info = {"metrics": self._metrics(), "reward_terms": terms, "collision_events": new_events}
        if self.render_mode == "human":
            self.render()
        reward = float(terms["progress"] + terms["goal"] + terms["collision"] + terms["time"])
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
    def _cost_at(self, position: Any) -> float:
        """Static cost-to-go (cm) at a position: the search settles its cell first; off
        the free grid (contact pushed the centre into the inflated margin), the nearest
        cell's value is read from the whole field."""
        field = self._goal_field
        if field.settle(grid_cell(self._cost_to_go_cm, position, self._resolution)) == math.inf:
            field.finish()
        return cost_at(self._cost_to_go_cm, position, self._resolution)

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
        result = observe_kernel(
            x, y, px, py, vx, vy, previous_xy is not None, world.bodies.position_cm,
            obs["lidar"], obs["obstacles_rel_pos"], obs["obstacles_vel"],
            obs["obstacles_radius"], obs["obstacles_mask"], obs["position"], obs["velocity"],
            *self._observe_arrays,
        )  # fmt: skip
        self._metric_values = result[1:]
        return obs, result[0]

    def _metrics(self) -> dict[str, Any]:
        return episode_metrics(
            self._outcome,
            self._metric_values,
            self._steps,
            self._control_dt,
            self._world.collision_events,
            self._shortest_length_cm,
        )

    def _bind_observe_arrays(self) -> None:
        """The observation kernel's per-episode arguments, gathered once: this episode's
        arrays and the world's, which it updates in place (see
        :func:`~dpf_gym.envs.observation.observe_kernel`)."""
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
            self._renderer = new_renderer(
                self._world,
                self._static_rects,
                self.config.robot.robot_radius_cm,
                interactive=self.render_mode == "human",
            )
        world = self._world
        draw_world(
            self._renderer,
            world,
            self._start,
            self._goal,
            self._trajectory,
            self._overlay,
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
            self._cost_to_go_cm = self._goal_field.values  # the view the search fills
            self._bind_observe_arrays()
