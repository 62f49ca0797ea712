"""Observation encoding and env construction for RL training and inference.

No stable-baselines3 or torch here: the encoder is plain numpy, so :class:`RLAgent
<dpf_gym.agents.rl_agent.RLAgent>` applies exactly the transform used in training from the
observation alone, and this module imports without the ``rl`` extra.

## The encoded observation (:class:`ObservationEncoder`)

The env's ``Dict`` observation (cm, cm/s, world frame) becomes one float32 vector, every
entry scaled to roughly unit range by constants fixed at training time and saved in the
run's ``config.json`` (so inference uses the training scales, not the new env's):

| slice | size | encoding |
|---|---|---|
| position | 2 | ``2 * position / map_size - 1``: in [-1, 1]; on a fixed map this is what lets an MLP learn the map's static cost-to-go |
| goal, relative | 2 | ``(goal - position) / max(map_size)`` |
| goal direction | 2 | unit vector from robot to goal (zero at the goal) |
| goal distance | 1 | ``|goal - position| / max(map_size)`` |
| velocity | 2 | ``velocity / velocity_scale_cm_s`` (the robot's maximum speed) |
| lidar | n_beams | ``range / lidar_range_cm``: in [0, 1], 1 = nothing in range |
| obstacles, relative position | 2 k | ``rel_pos / obstacle_range_cm``, zero in padding rows |
| obstacles, velocity | 2 k | ``velocity / velocity_scale_cm_s``, zero in padding rows |
| obstacles, radius | k | ``radius / obstacle_range_cm``, zero in padding rows |
| obstacles, mask | k | 1 for a tracked body, 0 for padding |

| closest approach (version 2 only) | 6 k | per tracked body, for three robot velocities (its current velocity; full speed straight at the goal; standing still): ``tau = clip(t_cpa, 0, H) / H`` and ``gap = clip((d(t) - radius) / obstacle_range_cm, -1, 1)`` at ``t = clip(t_cpa, 0, H)``, where ``t_cpa`` is the time of closest approach of the body moving at constant relative velocity and ``H = cpa_horizon_s``; padding rows read ``tau = 1, gap = 1`` (no threat) |

(k = ``max_tracked``.) ``EncoderConfig.version`` selects the layout: 1 (the default, and what a
configuration without ``version`` means) is the table without the closest-approach rows; 2
appends them. The vector is clipped to [-:data:`FEATURE_BOUND`, +FEATURE_BOUND].

### Version 3: map-general, robot-centred

Versions 1 and 2 scale the absolute position by the map size, so a policy learns one map by
heart. Version 3 has no absolute position and no map-size scale: everything is relative to
the robot, and the static map enters as a local patch of the map prior. The robot frame is
robot-centred and axis-aligned with the world: the robot is a holonomic disc with no heading,
and its action is a world-frame velocity, so a rotated frame would have to rotate the action
back and would make the patch an interpolated (not sliced) resample; a translation-only frame
keeps the observation and the action in the same axes. The encoder is stateful per episode:
:meth:`ObservationEncoder.reset` takes the env's reset ``info`` (``map_prior`` and ``robot``,
nothing else: the fairness boundary) and must be called before the first ``encode``
(:class:`FlatObservation` and the RL agent do it at every reset).

| slice | size | encoding |
|---|---|---|
| goal direction | 2 | unit vector from robot to goal (zero at the goal) |
| goal distance | 1 | ``|goal - position| / distance_scale_cm`` (a fixed constant, not the map size) |
| velocity | 2 | ``velocity / max_speed``, ``max_speed`` = this episode's ``info["robot"]["max_speed_cm_s"]`` |
| robot facts | 3 | ``info["robot"]``: ``max_speed_cm_s / velocity_scale_cm_s``, ``radius_cm / robot_radius_scale_cm``, ``control_dt_s / control_dt_scale_s`` (1, 1, 1 for the training robot) |
| lidar | n_beams | ``range / lidar_range_cm`` |
| obstacles, relative position | 2 k | ``rel_pos / obstacle_range_cm``, zero in padding rows |
| obstacles, relative velocity | 2 k | ``(velocity - robot velocity) / max_speed``, zero in padding rows |
| obstacles, radius | k | ``radius / obstacle_range_cm``, zero in padding rows |
| obstacles, mask | k | 1 for a tracked body, 0 for padding |
| local map | P x P | the static occupancy of the map prior on a coarse grid of ``patch_resolution_cm`` cells (a coarse cell is 1 if any map cell it overlaps is occupied; outside the map reads 1), the P x P cells around the robot's coarse cell: patch row ``i``, column ``j`` is coarse cell ``(r + i - P/2, c + j - P/2)`` where ``(r, c)`` holds the robot; rows run along +y, columns along +x, flattened row-major |

(P = ``patch_cells``, default 32 cells of 4 cm: 128 cm across, inside the lidar range.) The
coarse grid is pooled once per reset (a summed-area table) and padded by P/2 blocked
cells, so each step takes the patch with one numpy slice. The policy is an MLP on the flat
vector, as for versions 1 and 2.
### Version 4: version 3 with a route to follow and closest-approach features

A map-general policy that sees only a 128 cm patch cannot know which way round a wall the
goal lies, and one without the closest-approach rows collides where version 2 does not
(tune-split probe of a version-3 run after 2.4M steps: 0/10 on Dynamic300x150, 7/10 of
Random-v0 episodes stuck in front of a block). Version 4 is version 3 with

| slice (after goal distance) | size | encoding |
|---|---|---|
| route direction | 2 | unit vector from the robot to the point ``route_lookahead_cm`` ahead on the steepest descent of the static cost-to-go to the goal (:func:`dpf_gym.planning.search.distance_field` on the map prior inflated by the robot radius, with an extra cost on cells within 8 cm of that inflation so that the route keeps off the blocks where there is room; computed once per goal; the descent is compiled and bounded by the look-ahead); the goal direction where the robot's cell has no finite cost (touching a block) |
| route distance | 1 | that cost-to-go (cm, clearance cost included) ``/ distance_scale_cm``; the straight distance where it has none |

and version 2's closest-approach rows (``6 k``, before the patch) with the route direction,
not the goal direction, as the "full speed" hypothesis. This is what a robot computes from its
map prior alone (every planner here does more), so it stays inside the fairness boundary;
it makes the learned part a local planner that follows a global route, the usual split in
learned navigation (CrowdNav and navground-learning give the policy a goal or a waypoint).
Its default patch is 16 x 16 cells of 8 cm (the same 128 cm, a quarter of the inputs).

``EncoderConfig.route_line_of_sight`` (off in ``general_dagger``, on in ``general_ensemble``,
the general policy ``rl`` plays) points the route direction
at the farthest descent point within the look-ahead that the robot reaches in a straight line
with 1 cm to spare (:func:`dpf_gym.planning.smoothing.farthest_visible`, compiled), not at the
descent's end: through a 25 cm door the chord to the end cuts the door's corner, and a 20 cm
robot has 2.5 cm on each side. Following the route through the safety filter on 50 tune seeds
of room-32-32-4 at 25 cm cells (``scripts/probe_route_follower.py --route-line-of-sight``),
that took 22/50 to 37/50, and changed nothing on the same seeds of Dynamic600x600,
Dynamic300x150, Random-v0, den312d and the dense blocks (README, "What limits the general
policy").

### Version 5: version 4 whose action is a correction to the route

Version 5 encodes exactly version 4's vector; what changes is the meaning of the policy's
output ``u`` (in [-1, 1]^2, as SB3 clips it): the action is
``clip(route_direction + RESIDUAL_SCALE * u, -1, 1)`` (:meth:`ObservationEncoder.decode_action`,
``RESIDUAL_SCALE`` = 2 so that any action in the box stays reachable), a residual policy
(Silver et al., "Residual Policy Learning", 2018; Johannink et al., ICRA 2019). Why: a
version-4 policy has to learn wall avoidance from a 128 cm patch, and on maps it never saw
(narrow doors, 20-30 cm corridors for a 20 cm robot) its small imitation errors end in a wall
or a stall. The route direction alone already keeps off every block (it descends a field on
the inflated prior): on 20 tune seeds per held-out world, following it with the safety filter
reached 15/20 on den312d, 9/20 on room-32-32-4 and 16/20 on the dense blocks, where every
collision was with a moving body. With ``u = 0`` the policy follows the route, so what it
has to learn is the correction for the moving bodies, which does not depend on the map.
Imitation fits ``u`` to ``(expert action - route direction) / RESIDUAL_SCALE``
(:meth:`ObservationEncoder.encode_label`); ``dpf-gym train`` (PPO) does not take version 5.

No frame stacking: the observation already carries the robot's and every tracked body's
velocity, which is what a stack of frames would let the policy infer.

## Seeds: training and evaluation ranges are disjoint

* Training: the ``k``-th episode of vec-env worker ``r`` resets with seed
  ``(S + r + k * n_envs) mod TRAIN_SEED_END`` where ``S`` is ``--seed``
  (:class:`TrainingSeeds`). Every training seed is below :data:`TRAIN_SEED_END`.
* Training over several env ids (version 3, :class:`WorldCycle`): each worker plays the ids
  in turn, episode by episode (worker ``r`` starts on id ``r mod n``), with the same seeds.
* Model selection during training (the evaluation callback): seeds
  ``EVAL_SEED_START + i`` (with several ids, seed ``i`` on id ``i mod n``).
* The reported figure (final evaluation, shipped-policy report): seeds
  ``REPORT_SEED_START + i``, disjoint from both the training and the selection seeds.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from dpf_gym.planning.obstacles import constant_velocity_cpa  # re-exported here
from dpf_gym.seeds import SPLITS

__all__ = [
    "EVAL_SEED_START",
    "FEATURE_BOUND",
    "ClearanceShaping",
    "REPORT_SEED_START",
    "RESIDUAL_SCALE",
    "RiskShaping",
    "TRAIN_SEED_END",
    "EncoderConfig",
    "EnvFactory",
    "FlatObservation",
    "ObservationEncoder",
    "TrainingSeeds",
    "WorldCycle",
    "constant_velocity_cpa",
    "observation_signature",
]

#: training episode seeds lie in [0, TRAIN_SEED_END): the ``train`` split
TRAIN_SEED_END = SPLITS["train"].stop
#: evaluation seeds used for model selection during training: EVAL_SEED_START + i (``tune``)
EVAL_SEED_START = SPLITS["tune"].start
#: evaluation seeds used for the reported success rate: REPORT_SEED_START + i (``test``)
REPORT_SEED_START = SPLITS["test"].start
#: every encoded feature is clipped to [-FEATURE_BOUND, FEATURE_BOUND]
FEATURE_BOUND = 5.0

#: encoder layouts (:attr:`EncoderConfig.version`)
ENCODER_VERSIONS = (1, 2, 3, 4, 5)
#: version 5: the policy's output u decodes to the action ``clip(route + RESIDUAL_SCALE * u)``
RESIDUAL_SCALE = 2.0
#: version 2: default horizon (s) capping the time to closest approach
DEFAULT_CPA_HORIZON_S = 20.0

#: the fields version 3 adds (versions 1 and 2 write none of them)
_V3_FIELDS = (
    "distance_scale_cm",
    "robot_radius_scale_cm",
    "control_dt_scale_s",
    "patch_cells",
    "patch_resolution_cm",
)
#: the field version 4 adds to version 3's
_V4_FIELDS = ("route_lookahead_cm",)
#: optional fields written only when switched on (older configurations lack them)
_OPTIONAL_FIELDS = {"route_line_of_sight": False}
#: version 4's default local patch: 16 cells of 8 cm
V4_PATCH = {"patch_cells": 16, "patch_resolution_cm": 8.0}

#: the keys of the dpf_gym observation Dict, in encoding order
OBSERVATION_KEYS = (
    "position",
    "velocity",
    "goal",
    "lidar",
    "obstacles_rel_pos",
    "obstacles_vel",
    "obstacles_radius",
    "obstacles_mask",
)


def observation_signature(observation_space: spaces.Space) -> dict[str, list[int]]:
    """The shapes of a dpf_gym observation Dict, as plain lists (JSON-friendly).

    Raises:
        ValueError: if the space is not a dpf_gym observation Dict.
    """
    if not isinstance(observation_space, spaces.Dict):
        raise ValueError(
            f"expected the dpf_gym Dict observation space, got {type(observation_space).__name__}"
        )
    missing = [key for key in OBSERVATION_KEYS if key not in observation_space.spaces]
    if missing:
        raise ValueError(
            f"observation space lacks the dpf_gym keys {missing}; it has "
            f"{sorted(observation_space.spaces)}"
        )
    return {key: list(observation_space[key].shape) for key in OBSERVATION_KEYS}


@dataclasses.dataclass(frozen=True)
class EncoderConfig:
    """The constants of the observation encoding (saved with every trained model).

    Attributes:
        map_width_cm: map width used to scale positions.
        map_height_cm: map height used to scale positions.
        lidar_range_cm: lidar cap; ranges are divided by it.
        obstacle_range_cm: scale of tracked-body positions and radii.
        velocity_scale_cm_s: scale of robot and body velocities (the robot's maximum speed).
        n_beams: lidar beams the encoder expects.
        max_tracked: tracked-body rows the encoder expects.
        version: encoding layout: 1 (default; older configurations have no ``version``
            field and mean 1) or 2 (adds the closest-approach features per tracked body).
        cpa_horizon_s: version 2: horizon that caps the time to closest approach.
        distance_scale_cm: version 3: scale of the goal distance.
        robot_radius_scale_cm: version 3: reference robot radius (the training robot's).
        control_dt_scale_s: version 3: reference control period (the training robot's).
        patch_cells: version 3: side of the local map patch in cells (even, >= 2).
        patch_resolution_cm: version 3: cell size of the local map patch.
        route_lookahead_cm: version 4: how far along the static route its direction points.
        route_line_of_sight: versions 4 and 5: point the route direction at the farthest
            point of the look-ahead descent that the robot's centre reaches in a straight
            line with 1 cm to spare beyond its radius, not at the descent's end. Off (as
            ``general_dagger`` encodes), the chord to the end cuts the corners of doors only
            a little wider than the robot; see the module docstring. Written to a
            configuration only when on (``general_ensemble``'s has it).
    """

    map_width_cm: float
    map_height_cm: float
    lidar_range_cm: float
    obstacle_range_cm: float
    velocity_scale_cm_s: float
    n_beams: int
    max_tracked: int
    version: int = 1
    cpa_horizon_s: float = DEFAULT_CPA_HORIZON_S
    distance_scale_cm: float = 200.0
    robot_radius_scale_cm: float = 10.0
    control_dt_scale_s: float = 0.1
    patch_cells: int = 32
    patch_resolution_cm: float = 4.0
    route_lookahead_cm: float = 12.0
    route_line_of_sight: bool = False

    def __post_init__(self) -> None:
        for name in (
            "map_width_cm",
            "map_height_cm",
            "lidar_range_cm",
            "obstacle_range_cm",
            "velocity_scale_cm_s",
            "cpa_horizon_s",
            "distance_scale_cm",
            "robot_radius_scale_cm",
            "control_dt_scale_s",
            "patch_resolution_cm",
            "route_lookahead_cm",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"EncoderConfig.{name}={value!r}: must be a finite number > 0")
        for name in ("n_beams", "max_tracked"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 0):
                raise ValueError(f"EncoderConfig.{name}={value!r}: must be an integer >= 0")
        if self.version not in ENCODER_VERSIONS:
            raise ValueError(
                f"EncoderConfig.version={self.version!r}: valid versions {list(ENCODER_VERSIONS)}"
            )
        if not isinstance(self.route_line_of_sight, bool):
            raise ValueError(
                f"EncoderConfig.route_line_of_sight={self.route_line_of_sight!r}: must be true "
                "or false"
            )
        if self.route_line_of_sight and self.version < 4:
            raise ValueError(
                f"EncoderConfig.route_line_of_sight=True needs encoder version 4 or 5 (the "
                f"route features); got version {self.version}"
            )
        value = self.patch_cells
        if not (isinstance(value, int) and value >= 2 and value % 2 == 0):
            raise ValueError(f"EncoderConfig.patch_cells={value!r}: must be an even integer >= 2")

    @classmethod
    def from_space(
        cls,
        observation_space: spaces.Dict,
        velocity_scale_cm_s: float = 8.0,
        version: int = 1,
        robot: Mapping[str, float] | None = None,
    ) -> EncoderConfig:
        """Scales read from an env's observation space (map size, lidar range, sizes) and,
        for version 3, the reference robot from its reset ``info["robot"]``."""
        signature = observation_signature(observation_space)
        position_high = np.asarray(observation_space["position"].high, dtype=np.float64)
        lidar_range = float(np.max(observation_space["lidar"].high))
        return cls(
            map_width_cm=float(position_high[0]),
            map_height_cm=float(position_high[1]),
            lidar_range_cm=lidar_range,
            obstacle_range_cm=lidar_range,
            velocity_scale_cm_s=float(velocity_scale_cm_s),
            n_beams=int(signature["lidar"][0]),
            max_tracked=int(signature["obstacles_mask"][0]),
            version=int(version),
            **(
                {
                    "robot_radius_scale_cm": float(robot["radius_cm"]),
                    "control_dt_scale_s": float(robot["control_dt_s"]),
                }
                if robot is not None and int(version) >= 3
                else {}
            ),
            **(V4_PATCH if int(version) >= 4 else {}),
        )

    def to_dict(self) -> dict[str, Any]:
        """The fields as a dict; a version-1 encoder writes exactly the pre-version fields."""
        data = dataclasses.asdict(self)
        for name, default in _OPTIONAL_FIELDS.items():
            if data[name] == default:
                del data[name]
        if self.version < 4:
            for name in _V4_FIELDS:
                del data[name]
        if self.version < 3:
            for name in _V3_FIELDS:
                del data[name]
        if self.version == 1:
            del data["version"], data["cpa_horizon_s"]
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EncoderConfig:
        valid = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - valid)
        if unknown:
            raise ValueError(f"unknown encoder fields {unknown}; valid fields: {sorted(valid)}")
        return cls(**data)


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
            _RouteGuide(config.route_lookahead_cm, config.route_line_of_sight)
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


class _RouteGuide:
    """Version 4's route features: the static cost-to-go to the goal (one compiled Dijkstra
    per goal) and a bounded compiled descent from the robot's cell each step.

    The field is searched on the prior inflated by the robot radius, with a clearance cost:
    entering a cell whose clearance beyond the radius is ``g < margin_cm`` costs
    ``clearance_weight * (1 - g / margin_cm)`` extra per unit step, so the descent keeps off
    the blocks where there is room, and from a robot already close to one it leads away.
    """

    #: clearance (cm) beyond the robot radius below which cells cost extra
    margin_cm = 8.0
    #: extra cost per unit step on a cell touching the radius (0 clearance)
    clearance_weight = 4.0

    #: clearance (cm) beyond the robot radius of the straight chords of ``line_of_sight``
    sight_clearance_cm = 1.0

    def __init__(self, lookahead_cm: float, line_of_sight: bool = False) -> None:
        self.lookahead_cm = float(lookahead_cm)
        self.line_of_sight = bool(line_of_sight)
        self._sight_free: np.ndarray | None = None
        self._free: np.ndarray | None = None
        self._field: np.ndarray | None = None
        self._goal_cell: tuple[int, int] | None = None

    def reset(self, prior: Mapping[str, Any]) -> None:
        from dpf_gym.agents.tracking import StaticMap

        static_map = StaticMap(prior, 0.0)  # cached per map: its clearance transform
        self._free = np.ascontiguousarray(static_map.prior_free)
        gap = static_map.field.clearance_cm - static_map.robot_radius_cm
        self._extra = np.ascontiguousarray(
            self.clearance_weight * np.clip(1.0 - gap / self.margin_cm, 0.0, 1.0)
        )
        if self.line_of_sight:
            self._sight_free = np.ascontiguousarray(gap >= self.sight_clearance_cm)
        self._resolution = float(prior["resolution_cm"])
        self._origin = np.asarray(prior.get("origin_cm", (0.0, 0.0)), dtype=np.float64)
        self._field = None
        self._goal_cell = None
        steps = int(math.ceil(self.lookahead_cm / self._resolution)) + 1
        self._buffer = np.empty((max(steps, 2), 2), dtype=np.int64)

    def _cell(self, xy: np.ndarray) -> tuple[int, int]:
        n_rows, n_cols = self._free.shape
        col = int(math.floor((xy[0] - self._origin[0]) / self._resolution))
        row = int(math.floor((xy[1] - self._origin[1]) / self._resolution))
        return min(max(row, 0), n_rows - 1), min(max(col, 0), n_cols - 1)

    def plan(self, goal: np.ndarray) -> None:
        """The route's cost-to-go field to ``goal`` (one compiled Dijkstra field), unless the
        goal's cell is the one it was computed for."""
        from dpf_gym.planning.search import distance_field

        if self._free is None:
            raise RuntimeError("encoder version 4: call reset(info) before encoding")
        goal_cell = self._cell(goal)
        if goal_cell != self._goal_cell:
            self._goal_cell = goal_cell
            self._field = (
                distance_field(self._free, goal_cell, extra_cost=self._extra)
                if self._free[goal_cell]
                else None
            )

    def guide(self, position: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray | None, float]:
        """(unit direction to the look-ahead point, cost-to-go), or (None, 0) where the
        robot's cell (or the goal's) has no finite cost (touching a block)."""
        from dpf_gym.planning.search import descend_into
        from dpf_gym.planning.smoothing import farthest_visible

        self.plan(goal)
        if self._field is None:
            return None, 0.0
        row, col = self._cell(position)
        cost = float(self._field[row, col])
        if not math.isfinite(cost):
            return None, 0.0
        count, _ = descend_into(self._field, self._free, row, col, self._extra, True, self._buffer)
        end = self._buffer[count - 1]
        if self.line_of_sight and count > 1:
            cell_xy = (np.asarray(position, np.float64) - self._origin) / self._resolution
            seen = farthest_visible(
                self._sight_free, float(cell_xy[0]), float(cell_xy[1]), self._buffer, count
            )
            end = self._buffer[max(seen, 1)]
        point = self._origin + (np.array([end[1], end[0]], np.float64) + 0.5) * self._resolution
        if count == 1 or cost == 0.0:  # at the goal's cell: head for the goal itself
            point = goal
        vector = point - position
        norm = float(math.hypot(vector[0], vector[1]))
        if norm < 1e-9:
            return np.zeros(2), cost * self._resolution
        return vector / norm, cost * self._resolution


def coarse_occupancy(
    occupancy: np.ndarray, resolution_cm: float, coarse_resolution_cm: float, pad: int
) -> np.ndarray:
    """The occupancy grid (rows along +y) pooled onto cells of ``coarse_resolution_cm``: a
    coarse cell is 1 if any map cell it overlaps is occupied (also when the map's cells are
    the larger), padded by ``pad`` blocked cells on every side. float32; a summed-area table
    and index arrays, no per-cell Python loop."""
    grid = np.asarray(occupancy, dtype=bool)
    n_rows, n_cols = grid.shape
    ratio = coarse_resolution_cm / resolution_cm
    coarse_rows = max(int(math.ceil(n_rows / ratio - 1e-9)), 1)
    coarse_cols = max(int(math.ceil(n_cols / ratio - 1e-9)), 1)

    def spans(count: int, limit: int) -> tuple[np.ndarray, np.ndarray]:
        edges = np.arange(count + 1) * ratio
        start = np.clip(np.floor(edges[:-1] + 1e-9).astype(np.int64), 0, limit - 1)
        stop = np.clip(np.ceil(edges[1:] - 1e-9).astype(np.int64), start + 1, limit)
        return start, stop

    row_start, row_stop = spans(coarse_rows, n_rows)
    col_start, col_stop = spans(coarse_cols, n_cols)
    table = np.zeros((n_rows + 1, n_cols + 1), dtype=np.int64)
    table[1:, 1:] = np.cumsum(np.cumsum(grid, axis=0), axis=1)
    counts = (
        table[np.ix_(row_stop, col_stop)]
        - table[np.ix_(row_start, col_stop)]
        - table[np.ix_(row_stop, col_start)]
        + table[np.ix_(row_start, col_start)]
    )
    return np.pad((counts > 0).astype(np.float32), pad, constant_values=1.0)


class FlatObservation(gym.ObservationWrapper):
    """Gymnasium wrapper applying :class:`ObservationEncoder` to every observation.

    At every reset it hands the reset ``info`` to :meth:`ObservationEncoder.reset` (version 3
    reads ``map_prior`` and ``robot`` from it) before encoding the first observation.
    """

    def __init__(self, env: gym.Env, encoder: ObservationEncoder) -> None:
        super().__init__(env)
        encoder.check_space(env.observation_space)
        self.encoder = encoder
        self.observation_space = encoder.observation_space

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        observation, info = self.env.reset(seed=seed, options=options)
        self.encoder.reset(info)
        return self.observation(observation), info

    def observation(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return self.encoder.encode(observation)


class TrainingSeeds(gym.Wrapper):
    """Give every training episode an explicit seed from the training range.

    Episode ``k`` of worker ``rank`` resets with ``(base + rank + k * n_envs) mod
    TRAIN_SEED_END``. An explicit ``reset(seed=s)`` (SB3 seeds the vec env once, with
    ``base + rank``) restarts the count from ``s``; a seed outside the training range raises,
    so training can never draw an evaluation seed. At episode end it also sets
    ``info["is_success"]`` (SB3 logs it as ``rollout/success_rate``).
    """

    def __init__(self, env: gym.Env, base_seed: int, rank: int, n_envs: int) -> None:
        super().__init__(env)
        self._next_seed = (int(base_seed) + int(rank)) % TRAIN_SEED_END
        self._stride = int(n_envs)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            if not 0 <= int(seed) < TRAIN_SEED_END:
                raise ValueError(
                    f"training seed {seed} is outside the training range [0, {TRAIN_SEED_END})"
                )
            self._next_seed = int(seed)
        seed = self._next_seed
        self._next_seed = (self._next_seed + self._stride) % TRAIN_SEED_END
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        if terminated or truncated:
            # SB3 reads ``is_success`` at episode end into ``rollout/success_rate``
            info["is_success"] = info["metrics"]["outcome"] == "success"
        return observation, reward, terminated, truncated, info


class _ShapingTerm(gym.Wrapper):
    """A training-only reward term: ``term(observation)`` after every step, added to the
    reward and reported as ``info["reward_terms"][key]``; the robot radius comes from the
    reset's ``map_prior``."""

    key: str = ""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._radius_cm = 0.0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        observation, info = self.env.reset(seed=seed, options=options)
        self._radius_cm = float(info["map_prior"]["robot_radius_cm"])
        return observation, info

    def term(self, observation: Mapping[str, np.ndarray]) -> float:
        raise NotImplementedError

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        term = self.term(observation) + 0.0  # + 0.0: no -0.0 in the info
        info = dict(info)
        info["reward_terms"] = {**info.get("reward_terms", {}), self.key: term}
        return observation, reward + term, terminated, truncated, info


class ClearanceShaping(_ShapingTerm):
    """Training-only reward term: a penalty for passing close to any obstacle.

    Per step, ``-penalty * clip((margin_cm - gap_cm) / margin_cm, 0, 1)`` where ``gap_cm`` is
    the shortest lidar range minus the robot radius (lidar sees static blocks, walls and
    moving bodies). It is added to the env reward and reported as
    ``info["reward_terms"]["clearance"]``. Inference never sees rewards, so the RL agent needs
    nothing of it; it only teaches the policy to keep a margin instead of cutting corners.
    """

    key = "clearance"

    def __init__(self, env: gym.Env, penalty: float, margin_cm: float) -> None:
        super().__init__(env)
        if penalty < 0 or margin_cm <= 0:
            raise ValueError(
                f"clearance shaping needs penalty >= 0 and margin_cm > 0, got {penalty}, "
                f"{margin_cm}"
            )
        self.penalty = float(penalty)
        self.margin_cm = float(margin_cm)

    def term(self, observation: Mapping[str, np.ndarray]) -> float:
        gap_cm = float(np.min(observation["lidar"])) - self._radius_cm
        return -self.penalty * min(max((self.margin_cm - gap_cm) / self.margin_cm, 0.0), 1.0)


class RiskShaping(_ShapingTerm):
    """Training-only reward term: a penalty for a predicted close approach to a moving body.

    Per step, for every tracked body of the observation (``obstacles_mask``), the closest
    approach at constant velocities (the body's ``obstacles_vel``, the robot's current
    ``velocity``; :func:`constant_velocity_cpa` capped at ``horizon_s``) gives a time ``t`` and
    a surface gap ``gap_cm = distance - body radius - robot radius``; the term is

        ``-penalty * max over bodies of [gap_cm < margin_cm] * (1 - t / horizon_s)``

    so a collision course due now costs the full penalty, one due at the horizon nothing, and a
    body moving away (closest now) costs only while it is within the margin already. It is
    added to the env reward and reported as ``info["reward_terms"]["risk"]``. The robot's own
    velocity enters the prediction, so slowing down or turning away (yielding) removes the
    penalty where keeping full speed does not. Inference never sees it (like
    :class:`ClearanceShaping`).
    """

    key = "risk"

    def __init__(
        self, env: gym.Env, penalty: float, horizon_s: float = 3.0, margin_cm: float = 10.0
    ) -> None:
        super().__init__(env)
        if not (math.isfinite(penalty) and penalty >= 0):
            raise ValueError(f"risk shaping needs a finite penalty >= 0, got {penalty}")
        if not (math.isfinite(horizon_s) and horizon_s > 0):
            raise ValueError(f"risk shaping needs a finite horizon_s > 0, got {horizon_s}")
        if not (math.isfinite(margin_cm) and margin_cm >= 0):
            raise ValueError(f"risk shaping needs a finite margin_cm >= 0, got {margin_cm}")
        self.penalty = float(penalty)
        self.horizon_s = float(horizon_s)
        self.margin_cm = float(margin_cm)

    def risk(self, observation: Mapping[str, np.ndarray]) -> float:
        """The term's weight in [0, 1] for one Dict observation (before ``-penalty``)."""
        mask = np.asarray(observation["obstacles_mask"], dtype=np.float64) > 0.5
        if not mask.any():
            return 0.0
        t, distance = constant_velocity_cpa(
            np.asarray(observation["obstacles_rel_pos"])[mask],
            np.asarray(observation["obstacles_vel"])[mask],
            np.asarray(observation["velocity"], dtype=np.float64)[None, :],
            self.horizon_s,
        )  # (tracked, 1)
        radius = np.asarray(observation["obstacles_radius"], dtype=np.float64)[mask]
        gap_cm = distance[:, 0] - radius - self._radius_cm
        weight = np.where(gap_cm < self.margin_cm, 1.0 - t[:, 0] / self.horizon_s, 0.0)
        return float(np.max(weight))

    def term(self, observation: Mapping[str, np.ndarray]) -> float:
        return -self.penalty * self.risk(observation)


class WorldCycle(gym.Env):
    """Several dpf_gym envs behind one: episode ``k`` plays on ``envs[(offset + k) % n]``.

    Training over a distribution of worlds (``dpf-gym train`` with several ``--env``). The
    envs must share their observation shapes and action space (checked here); the Dict
    observation space reported is the first env's (its position bounds differ per map, which
    the version-3 encoder never reads).
    """

    def __init__(self, envs: list[gym.Env], offset: int = 0) -> None:
        if not envs:
            raise ValueError("WorldCycle needs at least one env")
        first = observation_signature(envs[0].observation_space)
        for env in envs[1:]:
            if observation_signature(env.observation_space) != first:
                raise ValueError(
                    "WorldCycle envs differ in observation shapes: "
                    f"{first} vs {observation_signature(env.observation_space)}"
                )
            if env.action_space != envs[0].action_space:
                raise ValueError(
                    f"WorldCycle envs differ in action space: {envs[0].action_space} vs "
                    f"{env.action_space}"
                )
        self.envs = list(envs)
        self.observation_space = envs[0].observation_space
        self.action_space = envs[0].action_space
        self.metadata = dict(envs[0].metadata)
        self._episode = int(offset)
        self.active = self.envs[self._episode % len(self.envs)]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.active = self.envs[self._episode % len(self.envs)]
        self._episode += 1
        return self.active.reset(seed=seed, options=options)

    def step(self, action):
        return self.active.step(action)

    def close(self) -> None:
        for env in self.envs:
            env.close()


@dataclasses.dataclass(frozen=True, eq=False)
class EnvFactory:
    """Picklable env constructor for a vec env worker.

    Imports :mod:`dpf_gym` inside the worker process before ``gym.make`` so the ids are
    registered there too (a ``SubprocVecEnv`` worker started with ``forkserver`` or
    ``spawn`` does not inherit the parent's registry). With a tuple of ids, the worker plays
    them in turn (:class:`WorldCycle`, worker ``rank`` starting on id ``rank % n``), every
    episode seeded by :class:`TrainingSeeds` from the train split.
    """

    env_id: str | tuple[str, ...]
    env_kwargs: Mapping[str, Any]
    encoder: EncoderConfig
    base_seed: int = 0
    rank: int = 0
    n_envs: int = 1
    clearance_penalty: float = 0.0
    clearance_margin_cm: float = 5.0
    risk_penalty: float = 0.0
    risk_horizon_s: float = 3.0
    risk_margin_cm: float = 10.0
    monitor: bool = True

    def __call__(self) -> gym.Env:
        import dpf_gym  # noqa: F401  (registers the env ids in this process)

        if isinstance(self.env_id, str):
            env = gym.make(self.env_id, **dict(self.env_kwargs))
        else:
            envs = [gym.make(env_id, **dict(self.env_kwargs)) for env_id in self.env_id]
            env = WorldCycle(envs, offset=self.rank)
        if self.clearance_penalty > 0:
            env = ClearanceShaping(env, self.clearance_penalty, self.clearance_margin_cm)
        if self.risk_penalty > 0:
            env = RiskShaping(env, self.risk_penalty, self.risk_horizon_s, self.risk_margin_cm)
        env = TrainingSeeds(env, self.base_seed, self.rank, self.n_envs)
        env = FlatObservation(env, ObservationEncoder(self.encoder))
        if self.monitor:
            from stable_baselines3.common.monitor import Monitor

            env = Monitor(env)
        return env
