"""The observation encoder: a dpf_gym observation Dict -> one flat unit-scaled vector, as the
:class:`~dpf_gym.rl.encoder_config.EncoderConfig` saved with a policy lays it out (the
layouts are described in :mod:`dpf_gym.rl.encoder_config`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

from dpf_gym.planning.obstacles import constant_velocity_cpa
from dpf_gym.rl.encoder_config import (
    FEATURE_BOUND,
    RESIDUAL_SCALE,
    EncoderConfig,
    observation_signature,
)
from dpf_gym.rl.route_features import RouteGuide, coarse_occupancy

__all__ = ["ObservationEncoder"]


class ObservationEncoder:
    """Dict observation -> flat float32 vector (see the module docstring for the layout)."""

    def __init__(self, config: EncoderConfig) -> None:
        self.config = config
        if config.version >= 3:
            self.size = 8 + config.n_beams + 6 * config.max_tracked + config.patch_cells**2
            if config.version >= 4:
                self.size += 3 + 6 * config.max_tracked
        else:
            self.size = 9 + config.n_beams + 6 * config.max_tracked
        if config.version == 2:
            self.size += 6 * config.max_tracked
        self.observation_space = spaces.Box(
            -FEATURE_BOUND, FEATURE_BOUND, (self.size,), dtype=np.float32
        )
        self._map_size = np.array([config.map_width_cm, config.map_height_cm], np.float64)
        self._distance_scale = float(max(config.map_width_cm, config.map_height_cm))
        # version 3, set by reset(): the padded coarse grid, its origin and the robot
        self._coarse: np.ndarray | None = None
        self._origin = np.zeros(2)
        self._max_speed = float(config.velocity_scale_cm_s)
        self._robot_features = np.ones(3)
        # version 4: the free grid, the cost-to-go to the current goal, a descent buffer
        self._route = (
            RouteGuide(config.route_lookahead_cm, config.route_line_of_sight)
            if config.version >= 4
            else None
        )
        #: version 4 and 5: the route direction of the last encoded observation
        self.route_direction: np.ndarray | None = None

    def reset(self, info: Mapping[str, Any]) -> None:
        """Start an episode from the env's reset ``info`` (``map_prior`` and ``robot``).

        Versions 1 and 2 need nothing (a no-op). Version 3 pools the map prior into its coarse
        grid and reads the robot facts.

        Raises:
            ValueError: version 3 and ``info`` lacks ``map_prior`` or ``robot``.
        """
        cfg = self.config
        self.route_direction = None
        if cfg.version < 3:
            return
        missing = [key for key in ("map_prior", "robot") if key not in info]
        if missing:
            raise ValueError(
                f"encoder version 3 needs the env's reset info with 'map_prior' and 'robot'; "
                f"it lacks {missing}"
            )
        prior, robot = info["map_prior"], info["robot"]
        self._coarse = coarse_occupancy(
            prior["occupancy"],
            float(prior["resolution_cm"]),
            float(cfg.patch_resolution_cm),
            pad=cfg.patch_cells // 2,
        )
        self._origin = np.asarray(prior.get("origin_cm", (0.0, 0.0)), dtype=np.float64)
        if self._route is not None:
            self._route.reset(prior)
        self._max_speed = float(robot["max_speed_cm_s"])
        self._robot_features = np.array(
            [
                self._max_speed / cfg.velocity_scale_cm_s,
                float(robot["radius_cm"]) / cfg.robot_radius_scale_cm,
                float(robot["control_dt_s"]) / cfg.control_dt_scale_s,
            ]
        )

    def local_patch(self, position: np.ndarray) -> np.ndarray:
        """Version 3: the ``(P, P)`` local map around ``position`` (cm), a view of the coarse
        grid (see the module docstring for the indexing)."""
        if self._coarse is None:
            raise RuntimeError(
                "encoder version 3 has no map prior: call encoder.reset(info) with the env's "
                "reset info before encoding (FlatObservation and the RL agent do it at reset)"
            )
        p = self.config.patch_cells
        cell = np.floor(
            (np.asarray(position, dtype=np.float64) - self._origin)
            / self.config.patch_resolution_cm
        ).astype(np.int64)
        n_rows, n_cols = self._coarse.shape
        row = int(np.clip(cell[1], 0, n_rows - p))  # padded grid: row r of the map is r + P/2
        col = int(np.clip(cell[0], 0, n_cols - p))
        return self._coarse[row : row + p, col : col + p]

    def check_space(self, observation_space: spaces.Space) -> None:
        """Raise ValueError if ``observation_space`` does not have the shapes encoded here."""
        signature = observation_signature(observation_space)
        k = self.config.max_tracked
        expected = {
            "position": [2],
            "velocity": [2],
            "goal": [2],
            "lidar": [self.config.n_beams],
            "obstacles_rel_pos": [k, 2],
            "obstacles_vel": [k, 2],
            "obstacles_radius": [k],
            "obstacles_mask": [k],
        }
        wrong = [
            f"{key} {tuple(signature[key])} (encoder expects {tuple(shape)})"
            for key, shape in expected.items()
            if signature[key] != shape
        ]
        if wrong:
            raise ValueError("observation shapes do not match the encoder: " + "; ".join(wrong))

    def plan_route(self, observation: Mapping[str, np.ndarray]) -> None:
        """Compute the route's field to the observation's goal now (versions 4 and 5; a no-op
        otherwise), so that the first :meth:`encode` of an episode costs what the others do.
        The encoding is the same either way: the field is computed once per goal."""
        if self._route is not None:
            self._route.plan(np.asarray(observation["goal"], dtype=np.float64))

    def encode(self, observation: Mapping[str, np.ndarray]) -> np.ndarray:
        """Encode one observation (a dpf_gym Dict observation) into the flat vector."""
        cfg = self.config
        if cfg.version >= 3:
            return self._encode_v3(observation)
        position = np.asarray(observation["position"], dtype=np.float64)
        goal = np.asarray(observation["goal"], dtype=np.float64)
        to_goal = goal - position
        goal_distance = float(math.hypot(to_goal[0], to_goal[1]))
        direction = to_goal / goal_distance if goal_distance > 1e-9 else np.zeros(2)
        mask = np.asarray(observation["obstacles_mask"], dtype=np.float64)
        rows = mask[:, None]
        parts = [
            2.0 * position / self._map_size - 1.0,
            to_goal / self._distance_scale,
            direction,
            [goal_distance / self._distance_scale],
            np.asarray(observation["velocity"], dtype=np.float64) / cfg.velocity_scale_cm_s,
            np.asarray(observation["lidar"], dtype=np.float64) / cfg.lidar_range_cm,
            (np.asarray(observation["obstacles_rel_pos"], dtype=np.float64) * rows).ravel()
            / cfg.obstacle_range_cm,
            (np.asarray(observation["obstacles_vel"], dtype=np.float64) * rows).ravel()
            / cfg.velocity_scale_cm_s,
            np.asarray(observation["obstacles_radius"], dtype=np.float64)
            * mask
            / cfg.obstacle_range_cm,
            mask,
        ]
        if cfg.version >= 2:
            parts.append(self.closest_approach(observation, direction))
        vector = np.concatenate([np.ravel(part) for part in parts])
        return np.clip(vector, -FEATURE_BOUND, FEATURE_BOUND).astype(np.float32)

    def _encode_v3(self, observation: Mapping[str, np.ndarray]) -> np.ndarray:
        cfg = self.config
        patch = self.local_patch(observation["position"])  # raises before reset()
        position = np.asarray(observation["position"], dtype=np.float64)
        to_goal = np.asarray(observation["goal"], dtype=np.float64) - position
        goal_distance = float(math.hypot(to_goal[0], to_goal[1]))
        direction = to_goal / goal_distance if goal_distance > 1e-9 else np.zeros(2)
        velocity = np.asarray(observation["velocity"], dtype=np.float64)
        mask = np.asarray(observation["obstacles_mask"], dtype=np.float64)
        rows = mask[:, None]
        relative_velocity = np.asarray(observation["obstacles_vel"], np.float64) - velocity
        route: list[Any] = []
        if self._route is not None:
            route_direction, route_distance = self._route.guide(
                position, np.asarray(observation["goal"], dtype=np.float64)
            )
            if route_direction is None:
                route_direction, route_distance = direction, goal_distance
            self.route_direction = np.asarray(route_direction, dtype=np.float64)
            route = [route_direction, [route_distance / cfg.distance_scale_cm]]
        parts = [
            direction,
            [goal_distance / cfg.distance_scale_cm],
            *route,
            velocity / self._max_speed,
            self._robot_features,
            np.asarray(observation["lidar"], dtype=np.float64) / cfg.lidar_range_cm,
            (np.asarray(observation["obstacles_rel_pos"], dtype=np.float64) * rows).ravel()
            / cfg.obstacle_range_cm,
            (relative_velocity * rows).ravel() / self._max_speed,
            np.asarray(observation["obstacles_radius"], dtype=np.float64)
            * mask
            / cfg.obstacle_range_cm,
            mask,
            *([self.closest_approach(observation, route[0])] if route else []),
            patch.ravel(),
        ]
        vector = np.concatenate([np.ravel(part) for part in parts])
        return np.clip(vector, -FEATURE_BOUND, FEATURE_BOUND).astype(np.float32)

    @property
    def residual(self) -> bool:
        """Version 5: the policy's output is a correction to the route direction."""
        return self.config.version >= 5

    def _last_route(self) -> np.ndarray:
        if self.route_direction is None:
            raise RuntimeError(
                "encoder version 5 decodes actions relative to the route of the last encoded "
                "observation: call encode(observation) first"
            )
        return self.route_direction

    def decode_action(self, output: np.ndarray) -> np.ndarray:
        """The action (normalised velocity, float32 ``(2,)``) for the policy's output on the
        last encoded observation: the output itself, or for version 5
        ``clip(route_direction + RESIDUAL_SCALE * output, -1, 1)``."""
        output = np.asarray(output, dtype=np.float64).reshape(2)
        if not self.residual:
            return output.astype(np.float32)
        action = self._last_route() + RESIDUAL_SCALE * output
        return np.clip(action, -1.0, 1.0).astype(np.float32)

    def encode_label(self, action: np.ndarray) -> np.ndarray:
        """The policy output that :meth:`decode_action` turns into ``action`` (an expert's
        normalised velocity, in [-1, 1]^2) on the last encoded observation: the action itself,
        or for version 5 ``(action - route_direction) / RESIDUAL_SCALE``, in [-1, 1]^2."""
        action = np.asarray(action, dtype=np.float64).reshape(2)
        if not self.residual:
            return action.astype(np.float32)
        return ((action - self._last_route()) / RESIDUAL_SCALE).astype(np.float32)

    def closest_approach(
        self, observation: Mapping[str, np.ndarray], goal_direction: np.ndarray | None = None
    ) -> np.ndarray:
        """Version-2 features: ``(max_tracked, 3, 2)`` array of ``(tau, gap)`` per tracked body
        and robot velocity (current; full speed towards the goal; zero), flattened.

        The body keeps its velocity and the robot the hypothesised one; with ``p`` the relative
        position and ``w`` the relative velocity (body minus robot), the closest approach is at
        ``t = clip(-p.w / |w|^2, 0, H)`` (0 when ``|w|`` is ~0) with centre distance ``|p + w t|``
        (:func:`constant_velocity_cpa`).
        """
        cfg = self.config
        horizon = float(cfg.cpa_horizon_s)
        mask = np.asarray(observation["obstacles_mask"], dtype=np.float64) > 0.5
        rel = np.asarray(observation["obstacles_rel_pos"], dtype=np.float64)
        body_vel = np.asarray(observation["obstacles_vel"], dtype=np.float64)
        radius = np.asarray(observation["obstacles_radius"], dtype=np.float64)
        if goal_direction is None:
            to_goal = np.asarray(observation["goal"], np.float64) - np.asarray(
                observation["position"], np.float64
            )
            norm = float(math.hypot(to_goal[0], to_goal[1]))
            goal_direction = to_goal / norm if norm > 1e-9 else np.zeros(2)
        robot_velocities = np.stack(
            [
                np.asarray(observation["velocity"], dtype=np.float64),
                np.asarray(goal_direction, dtype=np.float64) * cfg.velocity_scale_cm_s,
                np.zeros(2),
            ]
        )  # (3, 2)
        t, distance = constant_velocity_cpa(rel, body_vel, robot_velocities, horizon)  # (k, 3)
        gap = np.clip((distance - radius[:, None]) / cfg.obstacle_range_cm, -1.0, 1.0)
        tau = t / horizon
        features = np.stack([tau, gap], axis=-1)  # (k, 3, 2)
        features[~mask] = 1.0
        return features.ravel()
