"""The observation encoding of RL training and inference: its layouts and their settings.

No stable-baselines3 or torch here: the encoder is plain numpy, so :class:`RLAgent
<dpf_gym.rl.agent.RLAgent>` applies exactly the transform used in training from the
observation alone, and these modules import without the ``rl`` extra.
:class:`EncoderConfig` (here) holds the settings saved with a policy;
:class:`~dpf_gym.rl.encoder.ObservationEncoder` applies them;
:mod:`dpf_gym.rl.route_features` computes version 4's route direction and the coarse map
patch.

## The encoded observation (:class:`~dpf_gym.rl.encoder.ObservationEncoder`)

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
:meth:`~dpf_gym.rl.encoder.ObservationEncoder.reset` takes the env's reset ``info`` (``map_prior`` and ``robot``,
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
Dynamic300x150, Random-v0, den312d and the dense blocks (docs/rl.md, "On the test split").

### Version 5: version 4 whose action is a correction to the route

Version 5 encodes exactly version 4's vector; what changes is the meaning of the policy's
output ``u`` (in [-1, 1]^2, as SB3 clips it): the action is
``clip(route_direction + RESIDUAL_SCALE * u, -1, 1)`` (:meth:`~dpf_gym.rl.encoder.ObservationEncoder.decode_action`,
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
(:meth:`~dpf_gym.rl.encoder.ObservationEncoder.encode_label`); ``dpf-gym train`` (PPO) does not take version 5.

No frame stacking: the observation already carries the robot's and every tracked body's
velocity, which is what a stack of frames would let the policy infer.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

__all__ = [
    "DEFAULT_CPA_HORIZON_S",
    "ENCODER_VERSIONS",
    "FEATURE_BOUND",
    "OBSERVATION_KEYS",
    "RESIDUAL_SCALE",
    "V4_PATCH",
    "EncoderConfig",
    "observation_signature",
]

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
