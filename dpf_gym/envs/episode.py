"""Episode setup at reset: the world's size and static layer (fixed, or generated from the
seed), the map prior, start and goal, the static cost-to-go and shortest path, the moving
bodies, and the :class:`~dpf_gym.physics.WorldLayout` the physics is built from.

Every draw comes from the generator passed in (the env's ``np_random``) in a fixed order:
the random layout, the start's and the goal's jitter, the generated crossings, the bodies.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from dpf_gym.config import EnvConfig
from dpf_gym.envs.bodies import auto_crossing, keep_bodies_off, sample_bodies
from dpf_gym.grid import cells_to_cm, cm_to_cell, make_map_prior
from dpf_gym.maps.random_world import generate_random_layout
from dpf_gym.physics import WorldLayout, wall_rects
from dpf_gym.planning import polyline_length, shortcut_path
from dpf_gym.planning.goal_field import GoalField, GoalFieldMaker

__all__ = ["Episode", "MapData", "map_data", "setup_episode", "size_source", "world_size"]


@dataclass(frozen=True)
class MapData:
    """What an episode derives from its static layer alone (read-only arrays): kept
    across resets of a fixed map, built afresh for a generated one."""

    prior: dict[str, Any]
    #: ``~prior["inflated"]``: the cells a robot centre may occupy
    free: np.ndarray
    #: the cost-to-go fields of goals on ``free``
    fields: GoalFieldMaker


@dataclass
class Episode:
    """What reset has drawn and derived for one episode."""

    prior: dict[str, Any]
    start: np.ndarray
    goal: np.ndarray
    #: static cost-to-go (cm) of every settled cell (inf inside the inflated margin and on
    #: cells not settled yet: see ``goal_field``), read only
    cost_to_go_cm: np.ndarray
    #: the search behind ``cost_to_go_cm``, settled as far as the start's cell
    goal_field: GoalField
    shortest_path_cm: np.ndarray
    #: any-angle length (cm) of the static shortest path, for SPL
    shortest_length_cm: float
    static_rects: np.ndarray
    width_cm: float
    height_cm: float
    layout: WorldLayout


def world_size(config: EnvConfig) -> tuple[float, float]:
    """The world's width and height (cm): a MovingAI or ROS map's own, else the config's."""
    world = config.world
    if world.random is not None:
        from dpf_gym.maps.random_world import fixed_static_layer

        fixed = fixed_static_layer(world.random, config.episode.resolution_cm)
        if fixed is not None:  # a MovingAI or ROS map
            free, _, cell_cm = fixed
            rows, cols = free.shape
            return cols * cell_cm, rows * cell_cm
    return world.width_cm, world.height_cm


def size_source(config: EnvConfig) -> str:
    """What sets the world's size, for a size error."""
    random = config.world.random
    if random is not None and random.movingai_map is not None:
        return f"the MovingAI map {random.movingai_map} at cell_cm={random.cell_cm:g}"
    return "width_cm/height_cm"


def map_data(
    cache: dict[tuple, MapData], config: EnvConfig, rects: tuple, width: float, height: float
) -> MapData:
    """The map prior of a static layer and what the search needs of it (read-only
    arrays); a fixed map's is kept in ``cache`` (keyed on its rectangles and size) and
    rasterised once."""
    key = (rects, width, height)
    data = cache.get(key)
    if data is None:
        prior = make_map_prior(
            rects, width, height, config.episode.resolution_cm, config.robot.robot_radius_cm
        )
        for value in prior.values():
            if isinstance(value, np.ndarray):
                value.flags.writeable = False  # the cached copy: nobody may edit it
        free = ~prior["inflated"]
        free.flags.writeable = False
        data = MapData(prior=prior, free=free, fields=GoalFieldMaker(free))
        random = config.world.random
        if random is None or random.movingai_map is not None or random.ros_map is not None:
            cache[key] = data  # a fixed map: rasterise once
    return data


def setup_episode(
    config: EnvConfig,
    rng: np.random.Generator,
    data_of: Callable[[tuple, float, float], MapData],
) -> Episode:
    """Draw and derive one episode's world (see the module docstring); ``data_of`` gives
    the :class:`MapData` of ``(rects, width, height)``."""
    world_cfg = config.world
    rects, width, height, start_nominal, goal_nominal, body_configs, n_crossing_auto, jitter = (
        _static_layer(config, rng)
    )
    data = data_of(rects, width, height)
    prior, free = data.prior, data.free
    start = _jitter(start_nominal, jitter, free, prior, rng)
    goal = _jitter(goal_nominal, jitter, free, prior, rng)
    goal_cell = tuple(cm_to_cell(goal, prior))
    start_cell = tuple(cm_to_cell(start, prior))
    # cells -> cm as the search settles them (at 1 cm cells the same array)
    goal_field = data.fields.field(goal_cell, scale=prior["resolution_cm"])
    if not math.isfinite(goal_field.settle(start_cell)):
        raise ValueError(f"start {start} and goal {goal} are disconnected in the inflated map")
    shortest_cm = cells_to_cm(goal_field.path_from(start_cell), prior)
    shortest_length_cm = _any_angle_length(shortest_cm, start, goal, free, prior)

    static_rects = np.array(rects, dtype=np.float64).reshape(-1, 4)
    walls = wall_rects(prior["width_cm"], prior["height_cm"])
    blocking = np.concatenate([static_rects, walls])
    robot = config.robot
    for _ in range(n_crossing_auto):
        body_configs = body_configs + (
            auto_crossing(shortest_cm, blocking, world_cfg.random, rng, robot.robot_radius_cm),
        )
    bodies = sample_bodies(
        body_configs,
        shortest_cm,
        rng,
        config.episode.control_dt_s,
        world_cfg.crossing_phase,
        robot.max_speed_cm_s,
    )
    keep_bodies_off(bodies, body_configs, start, goal, robot.robot_radius_cm)
    layout = WorldLayout(
        width_cm=float(width),
        height_cm=float(height),
        static_rects_cm=static_rects,
        robot_start_cm=start,
        robot_radius_cm=robot.robot_radius_cm,
        max_speed_cm_s=robot.max_speed_cm_s,
        control_dt_s=config.episode.control_dt_s,
        physics_substeps=config.episode.physics_substeps,
        bodies=bodies,
    )
    return Episode(
        prior=prior,
        start=start,
        goal=goal,
        cost_to_go_cm=goal_field.values,
        goal_field=goal_field,
        shortest_path_cm=shortest_cm,
        shortest_length_cm=shortest_length_cm,
        static_rects=static_rects,
        width_cm=float(width),
        height_cm=float(height),
        layout=layout,
    )


def _static_layer(config: EnvConfig, rng: np.random.Generator) -> tuple:
    """``(rects, width, height, start, goal, bodies, n_crossing, jitter)`` of the episode:
    generated from ``rng`` for a random world (whose crossings the caller adds once the
    shortest path is known), the config's own otherwise."""
    world_cfg = config.world
    if world_cfg.random is not None:
        layout = generate_random_layout(
            world_cfg.random,
            world_cfg.width_cm,
            world_cfg.height_cm,
            config.robot.robot_radius_cm,
            config.episode.resolution_cm,
            rng,
        )
        return (
            layout.rects_cm,
            layout.width_cm,
            layout.height_cm,
            np.array(layout.start_cm),
            np.array(layout.goal_cm),
            layout.bodies,
            layout.n_crossing,
            0.0,
        )
    return (
        world_cfg.static_rects_cm,
        world_cfg.width_cm,
        world_cfg.height_cm,
        np.array(world_cfg.start_cm),
        np.array(world_cfg.goal_cm),
        world_cfg.moving_bodies,
        0,
        world_cfg.start_goal_jitter_cm,
    )


def _jitter(
    nominal: np.ndarray, jitter: float, free: np.ndarray, prior: dict, rng: np.random.Generator
) -> np.ndarray:
    """Nominal point moved by a uniform draw; redrawn (then nominal) if it lands blocked."""
    if jitter <= 0:
        return nominal.astype(np.float64)
    for _ in range(10):
        point = nominal + rng.uniform(-jitter, jitter, 2)
        if free[tuple(cm_to_cell(point, prior))]:
            return point
    return nominal.astype(np.float64)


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
