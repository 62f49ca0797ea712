"""Checks of an env config that span its sections (the world against the episode rules and
the robot): run when an env is built, so ``gym.make`` refuses or warns before any episode."""

from __future__ import annotations

import math
import warnings

from dpf_gym.config import EnvConfig, EpisodeConfig, RobotConfig, WorldConfig

__all__ = ["check_body_speeds", "check_env_config", "check_extents", "check_goal_tolerance"]


def check_env_config(
    config: EnvConfig, width_cm: float, height_cm: float, size_source: str = "width_cm/height_cm"
) -> None:
    """Every cross-section check of ``config``, in a world ``width_cm`` x ``height_cm``
    (a MovingAI or ROS map's own size on ``Random-v0``, which ``size_source`` names).

    Raises:
        ValueError: a world too small for the robot, a goal tolerance that reaches from the
            start to the goal, or a start/goal jitter the world cannot hold.
    """
    diameter_cm = 2.0 * config.robot.robot_radius_cm
    if min(width_cm, height_cm) <= diameter_cm:
        raise ValueError(
            f"the world is {width_cm:g} x {height_cm:g} cm (set by {size_source}), too small for "
            f"the robot ({diameter_cm:g} cm across); make it larger"
            + (" (raise cell_cm)" if "cell_cm" in size_source else "")
        )
    check_goal_tolerance(config.world, config.episode, math.hypot(width_cm, height_cm))
    check_body_speeds(config.world, config.robot, config.episode)
    check_extents(config.world, width_cm, height_cm)


def check_extents(world: WorldConfig, width_cm: float, height_cm: float) -> None:
    """Refuse a start/goal jitter whose square does not fit in the world (every draw would
    land outside it and the jitter silently fall back to none), and warn about a random
    world's ``min_start_goal_distance_cm`` beyond the world's diagonal (no start and goal
    are ever that far apart, so every episode takes less: shorter distances than asked are
    otherwise taken only where a drawn start has no free point that far)."""
    half_side = min(width_cm, height_cm) / 2.0
    if world.random is None and world.start_goal_jitter_cm >= half_side:
        raise ValueError(
            f"WorldConfig.start_goal_jitter_cm={world.start_goal_jitter_cm!r} is invalid: must "
            f"be below half the world's shorter side ({half_side:g} cm), or the jittered "
            "start and goal fall outside the world"
        )
    diagonal = math.hypot(width_cm, height_cm)
    if world.random is not None and world.random.min_start_goal_distance_cm >= diagonal:
        warnings.warn(
            "RandomWorldConfig.min_start_goal_distance_cm="
            f"{world.random.min_start_goal_distance_cm:g} is beyond this world's diagonal "
            f"({diagonal:g} cm), the farthest any start and goal can be: each episode's start "
            "and goal are drawn as far apart as its map allows; lower it to silence this",
            UserWarning,
            stacklevel=4,
        )


def check_goal_tolerance(world: WorldConfig, episode: EpisodeConfig, diagonal_cm: float) -> None:
    """Refuse a goal tolerance that reaches from the start to the goal: every episode would
    succeed before the robot moves. A random world's start and goal lie at least
    ``min_start_goal_distance_cm`` apart, but never farther than its ``diagonal_cm``."""
    tolerance = episode.goal_tolerance_cm
    if world.random is not None:
        reach = world.random.min_start_goal_distance_cm
        what = f"RandomWorldConfig.min_start_goal_distance_cm={reach:g}"
        if reach <= 0 or reach > diagonal_cm:
            reach = diagonal_cm
            what = f"the map's diagonal ({reach:g} cm)"
    else:
        reach = math.dist(world.start_cm, world.goal_cm)
        what = f"the distance from start_cm to goal_cm ({reach:g} cm)"
    if tolerance >= reach:
        raise ValueError(
            f"EpisodeConfig.goal_tolerance_cm={tolerance!r} is invalid: must be below {what}, "
            "or every episode succeeds before the robot moves"
        )


def check_body_speeds(world: WorldConfig, robot: RobotConfig, episode: EpisodeConfig) -> None:
    """Warn about moving bodies so fast that one physics substep carries them farther than
    their own size plus the robot's radius: contacts with the robot may then be missed."""
    substep_s = episode.control_dt_s / episode.physics_substeps
    bodies = [
        (f"moving body {i} speed_cm_s_range", max(b.speed_cm_s_range), min(b.half_extent_cm))
        for i, b in enumerate(world.moving_bodies)
    ]
    if world.random is not None:
        rnd = world.random
        bodies.append(
            (
                "RandomWorldConfig.moving_speed_cm_s_range",
                max(rnd.moving_speed_cm_s_range),
                min(rnd.moving_radius_cm_range),
            )
        )
    for what, speed, half_cm in bodies:
        gap_cm = half_cm + robot.robot_radius_cm
        if speed * substep_s > gap_cm:
            warnings.warn(
                f"{what} reaches {speed:g} cm/s: one physics substep "
                f"({substep_s:g} s) carries the body {speed * substep_s:g} cm, farther than "
                f"its half size plus the robot's radius ({gap_cm:g} cm), so contacts may be "
                f"missed; keep it at or below {gap_cm / substep_s:g} cm/s or raise "
                "physics_substeps",
                UserWarning,
                stacklevel=3,
            )
