"""Configuration: frozen dataclasses with units in field names, validated on construction.

One dataclass per concern (world layout, robot, sensors, reward, episode), gathered in
:class:`EnvConfig`. Presets live in :data:`PRESETS` (built in :mod:`dpf_gym.maps.presets`).
``gym.make(id, **overrides)`` resolves overrides with :func:`EnvConfig.with_overrides`, which
finds the one sub-config that owns each field name and applies ``dataclasses.replace``, so
a misspelled key raises :class:`TypeError` instead of passing silently (unlike a
``dict.update`` config).

Units: centimetres, seconds, degrees where named ``_deg``. Origin bottom-left, x right, y up.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

__all__ = [
    "Rect",
    "StaticBlock",
    "MovingBodyConfig",
    "WorldConfig",
    "RandomWorldConfig",
    "RobotConfig",
    "SensorConfig",
    "RewardConfig",
    "EpisodeConfig",
    "EnvConfig",
    "MOTION_MODELS",
    "CROSSING_PHASES",
    "CONTACT_SLOP_CM",
    "CONTACT_BIAS",
    "MAX_OVERLAP_FRACTION",
    "robot_contact_overlap_cm",
    "max_safe_speed_cm_s",
    "check_physics_step",
]

#: ``(xmin_cm, ymin_cm, xmax_cm, ymax_cm)``
Rect = tuple[float, float, float, float]
MotionModel = Literal["linear", "patrol", "crossing", "random_walk"]
MOTION_MODELS: tuple[str, ...] = ("linear", "patrol", "crossing", "random_walk")
CROSSING_PHASES: tuple[str, ...] = ("shortest_path", "random")


def _is_real(value: Any) -> bool:
    """A real number: Python or numpy ints and floats; booleans are not numbers here."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _is_int(value: Any) -> bool:
    """A whole number: Python or numpy integers, not booleans."""
    return isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))


def _plain(value: Any) -> Any:
    """numpy scalars (and tuples of them) as the Python numbers the dataclasses hold."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, tuple):
        return tuple(_plain(v) for v in value)
    return value


def _fail(owner: str, name: str, value: Any, allowed: str) -> None:
    raise ValueError(f"{owner}.{name}={value!r} is invalid: {allowed}")


def _finite(owner: str, name: str, value: float) -> None:
    if isinstance(value, (bool, np.bool_)):
        _fail(owner, name, value, "must be a number, not a boolean")
    if not _is_real(value) or not math.isfinite(value):
        _fail(owner, name, value, "must be a finite number")


def _positive(owner: str, name: str, value: float) -> None:
    _finite(owner, name, value)
    if value <= 0:
        _fail(owner, name, value, "must be > 0")


def _non_negative(owner: str, name: str, value: float) -> None:
    _finite(owner, name, value)
    if value < 0:
        _fail(owner, name, value, "must be >= 0")


def _range_pair(owner: str, name: str, pair: Sequence[float], low: float = 0.0) -> None:
    if len(pair) != 2 or not all(_is_real(v) for v in pair):
        _fail(owner, name, pair, "must be a pair (low, high) of numbers")
    if not (low <= pair[0] <= pair[1]) or not all(math.isfinite(v) for v in pair):
        _fail(owner, name, pair, f"must satisfy {low} <= low <= high (finite)")


def _point(owner: str, name: str, xy: Sequence[float]) -> None:
    if len(xy) != 2 or not all(_is_real(v) and math.isfinite(v) for v in xy):
        _fail(owner, name, xy, "must be a pair (x_cm, y_cm) of finite numbers")


@dataclass(frozen=True)
class StaticBlock:
    """A static obstacle: the union of axis-aligned rectangles (so concave shapes work)."""

    rects_cm: tuple[Rect, ...]
    name: str = ""

    def __post_init__(self) -> None:
        if not self.rects_cm:
            _fail("StaticBlock", "rects_cm", self.rects_cm, "needs at least one rectangle")
        for rect in self.rects_cm:
            if len(rect) != 4 or not all(_is_real(v) and math.isfinite(v) for v in rect):
                _fail("StaticBlock", "rects_cm", rect, "each rect is (xmin, ymin, xmax, ymax)")
            if not (rect[0] < rect[2] and rect[1] < rect[3]):
                _fail("StaticBlock", "rects_cm", rect, "each rect needs xmin < xmax, ymin < ymax")


@dataclass(frozen=True)
class MovingBodyConfig:
    """A moving obstacle on a kinematic body and the ranges its episode values are drawn from.

    Motion models:

    * ``linear``: constant velocity from ``position_cm`` with a heading drawn from
      ``heading_deg_range``; reflects off the map edge and static blocks.
    * ``patrol``: back and forth along ``waypoints_cm`` (a polyline, at least 2 points),
      starting at a phase drawn uniformly along it.
    * ``crossing``: back and forth along the segment ``waypoints_cm[0] -> waypoints_cm[1]``,
      phased at reset so that it crosses the shortest start-goal path about when a robot at
      full speed reaches that point (plus ``crossing_jitter_s``): the obstacle that
      "appears accidentally" in the paper.
    * ``random_walk``: like ``linear`` with the heading changed every control step by a
      normal draw of std ``heading_noise_deg_per_sqrt_s * sqrt(dt)``.
    """

    motion: MotionModel
    shape: Literal["circle", "box"] = "circle"
    radius_cm: float = 10.0
    size_cm: tuple[float, float] = (20.0, 20.0)
    position_cm: tuple[float, float] | None = None
    waypoints_cm: tuple[tuple[float, float], ...] = ()
    speed_cm_s_range: tuple[float, float] = (6.0, 10.0)
    heading_deg_range: tuple[float, float] = (0.0, 360.0)
    heading_noise_deg_per_sqrt_s: float = 60.0
    crossing_jitter_s: float = 2.0

    def __post_init__(self) -> None:
        owner = "MovingBodyConfig"
        if self.motion not in MOTION_MODELS:
            _fail(owner, "motion", self.motion, f"must be one of {MOTION_MODELS}")
        if self.shape not in ("circle", "box"):
            _fail(owner, "shape", self.shape, "must be 'circle' or 'box'")
        _positive(owner, "radius_cm", self.radius_cm)
        if len(self.size_cm) != 2:
            _fail(owner, "size_cm", self.size_cm, "must be (width_cm, height_cm)")
        for v in self.size_cm:
            _positive(owner, "size_cm", v)
        _range_pair(owner, "speed_cm_s_range", self.speed_cm_s_range)
        _range_pair(owner, "heading_deg_range", self.heading_deg_range, low=-720.0)
        _non_negative(owner, "heading_noise_deg_per_sqrt_s", self.heading_noise_deg_per_sqrt_s)
        _non_negative(owner, "crossing_jitter_s", self.crossing_jitter_s)
        if self.motion in ("linear", "random_walk"):
            if self.position_cm is None:
                _fail(owner, "position_cm", None, f"is required for motion {self.motion!r}")
            _point(owner, "position_cm", self.position_cm)
        else:
            needed = 2
            if len(self.waypoints_cm) < needed or (
                self.motion == "crossing" and len(self.waypoints_cm) != 2
            ):
                _fail(
                    owner,
                    "waypoints_cm",
                    self.waypoints_cm,
                    "patrol needs >= 2 waypoints, crossing exactly 2 (the segment's ends)",
                )
            for xy in self.waypoints_cm:
                _point(owner, "waypoints_cm", xy)

    @property
    def half_extent_cm(self) -> tuple[float, float]:
        """Half width and half height of the body's bounding box."""
        if self.shape == "circle":
            return (self.radius_cm, self.radius_cm)
        return (self.size_cm[0] / 2.0, self.size_cm[1] / 2.0)

    @property
    def bounding_radius_cm(self) -> float:
        """Radius of the smallest circle around the body (what the tracker reports)."""
        if self.shape == "circle":
            return self.radius_cm
        return math.hypot(self.size_cm[0] / 2.0, self.size_cm[1] / 2.0)


@dataclass(frozen=True)
class RandomWorldConfig:
    """Options of the seeded random scenario generator (``dpf_gym/Random-v0``).

    With ``movingai_map`` set (a ``.map`` file or a bundled map's name such as
    ``"den312d"``), the static layer is read from that MovingAI map (each cell ``cell_cm``
    wide; the file's top row becomes the top of the world) instead of random blocks, and start
    and goal are drawn among its connected free cells. ``ros_map`` (a ROS ``map_server`` YAML,
    see :mod:`dpf_gym.maps.ros_map`) does the same with a ROS map at its own resolution.
    """

    static_density: float = 0.12
    n_blocks_max: int = 40
    block_size_cm_range: tuple[float, float] = (15.0, 60.0)
    n_moving: int = 4
    moving_speed_cm_s_range: tuple[float, float] = (4.0, 12.0)
    moving_radius_cm_range: tuple[float, float] = (6.0, 14.0)
    min_start_goal_distance_cm: float = 150.0
    movingai_map: str | None = None
    cell_cm: float = 5.0
    max_attempts: int = 50
    ros_map: str | None = None

    def __post_init__(self) -> None:
        owner = "RandomWorldConfig"
        _finite(owner, "static_density", self.static_density)
        if not 0.0 <= self.static_density <= 0.5:
            _fail(owner, "static_density", self.static_density, "must be in [0, 0.5]")
        if not _is_int(self.n_blocks_max) or self.n_blocks_max < 0:
            _fail(owner, "n_blocks_max", self.n_blocks_max, "must be an int >= 0")
        _range_pair(owner, "block_size_cm_range", self.block_size_cm_range, low=1.0)
        if not _is_int(self.n_moving) or not 0 <= self.n_moving <= 32:
            _fail(owner, "n_moving", self.n_moving, "must be an int in [0, 32]")
        _range_pair(owner, "moving_speed_cm_s_range", self.moving_speed_cm_s_range)
        _range_pair(owner, "moving_radius_cm_range", self.moving_radius_cm_range, low=1.0)
        _non_negative(owner, "min_start_goal_distance_cm", self.min_start_goal_distance_cm)
        _positive(owner, "cell_cm", self.cell_cm)
        if not _is_int(self.max_attempts) or self.max_attempts < 1:
            _fail(owner, "max_attempts", self.max_attempts, "must be an int >= 1")
        if self.ros_map is not None and self.movingai_map is not None:
            _fail(owner, "ros_map", self.ros_map, "cannot be combined with movingai_map")


@dataclass(frozen=True)
class WorldConfig:
    """The map: size, static blocks, start, goal and moving bodies.

    ``start_cm``/``goal_cm`` are the nominal positions; every reset moves each by a uniform
    draw in ``[-start_goal_jitter_cm, +start_goal_jitter_cm]`` per axis. When ``random`` is
    set, the layout is generated from the seed instead and ``blocks``, ``start_cm``,
    ``goal_cm`` and ``moving_bodies`` are ignored.
    """

    name: str = "custom"
    width_cm: float = 300.0
    height_cm: float = 150.0
    blocks: tuple[StaticBlock, ...] = ()
    start_cm: tuple[float, float] = (20.0, 20.0)
    goal_cm: tuple[float, float] = (280.0, 130.0)
    start_goal_jitter_cm: float = 4.0
    moving_bodies: tuple[MovingBodyConfig, ...] = ()
    random: RandomWorldConfig | None = None
    #: how ``crossing`` bodies are phased at reset: ``"shortest_path"`` (they meet the
    #: static shortest start-goal path about when a robot at full speed gets there: the
    #: obstacle that "appears accidentally", aimed at planners that drive that path) or
    #: ``"random"`` (a phase drawn uniformly from the seed, independent of any path)
    crossing_phase: Literal["shortest_path", "random"] = "shortest_path"

    def __post_init__(self) -> None:
        owner = "WorldConfig"
        if self.crossing_phase not in CROSSING_PHASES:
            _fail(owner, "crossing_phase", self.crossing_phase, f"must be one of {CROSSING_PHASES}")
        _positive(owner, "width_cm", self.width_cm)
        _positive(owner, "height_cm", self.height_cm)
        if self.width_cm > 20000 or self.height_cm > 20000:
            _fail(owner, "width_cm/height_cm", (self.width_cm, self.height_cm), "<= 20000 cm")
        _point(owner, "start_cm", self.start_cm)
        _point(owner, "goal_cm", self.goal_cm)
        _non_negative(owner, "start_goal_jitter_cm", self.start_goal_jitter_cm)
        for block in self.blocks:
            if not isinstance(block, StaticBlock):
                _fail(owner, "blocks", block, "must hold StaticBlock instances")
        for body in self.moving_bodies:
            if not isinstance(body, MovingBodyConfig):
                _fail(owner, "moving_bodies", body, "must hold MovingBodyConfig instances")

    @property
    def static_rects_cm(self) -> tuple[Rect, ...]:
        """All rectangles of all static blocks."""
        return tuple(rect for block in self.blocks for rect in block.rects_cm)


@dataclass(frozen=True)
class RobotConfig:
    """The robot: a holonomic disc driven by a velocity command."""

    robot_radius_cm: float = 10.0
    max_speed_cm_s: float = 8.0

    def __post_init__(self) -> None:
        _positive("RobotConfig", "robot_radius_cm", self.robot_radius_cm)
        _positive("RobotConfig", "max_speed_cm_s", self.max_speed_cm_s)


@dataclass(frozen=True)
class SensorConfig:
    """What the robot perceives: a lidar and a tracker of moving bodies."""

    n_beams: int = 32
    lidar_range_cm: float = 150.0
    max_tracked: int = 8
    tracking_range_cm: float = 150.0

    def __post_init__(self) -> None:
        owner = "SensorConfig"
        if not _is_int(self.n_beams) or not 1 <= self.n_beams <= 4096:
            _fail(owner, "n_beams", self.n_beams, "must be an int in [1, 4096]")
        _positive(owner, "lidar_range_cm", self.lidar_range_cm)
        if not _is_int(self.max_tracked) or not 0 <= self.max_tracked <= 64:
            _fail(owner, "max_tracked", self.max_tracked, "must be an int in [0, 64]")
        _positive(owner, "tracking_range_cm", self.tracking_range_cm)


@dataclass(frozen=True)
class RewardConfig:
    """Reward terms (reported one by one in ``info["reward_terms"]``).

    ``progress``: ``progress_per_cm`` times the decrease of the static cost-to-go to the goal
    (cm along the inflated grid), so pushing into a wall earns nothing. ``goal``: the bonus on
    arrival. ``collision``: minus the penalty per new collision event. ``time``: minus
    ``time_penalty_per_s`` times the control period.
    """

    progress_per_cm: float = 0.1
    goal_bonus: float = 10.0
    collision_penalty: float = 10.0
    time_penalty_per_s: float = 0.1

    def __post_init__(self) -> None:
        for name in ("progress_per_cm", "goal_bonus", "collision_penalty", "time_penalty_per_s"):
            _non_negative("RewardConfig", name, getattr(self, name))


@dataclass(frozen=True)
class EpisodeConfig:
    """Simulation rates, grid resolution and episode-end rules.

    Truncation is Gymnasium's ``TimeLimit``: each registered id sets ``max_episode_steps``
    (see :data:`dpf_gym.maps.presets.MAX_EPISODE_STEPS`), and ``gym.make(id,
    max_episode_steps=N)`` changes it the standard way.

    Stuck (judged by the env, equally for every agent): when the best static cost-to-go
    reached so far has not fallen by ``stuck_progress_cm`` over the last ``stuck_window_s``
    seconds, the env truncates the episode with outcome ``"stuck"`` (a local minimum, a
    robot that gave up, or one that oscillates without getting closer). The best value, not
    the current one, is compared, so a detour that first climbs the cost-to-go counts as
    not progressing only for as long as it stays above the best point. ``stuck_window_s=0``
    turns the rule off.

    Privileged channel (for oracles only, off by default): ``privileged_info=True`` adds
    ``info["future_bodies"]`` at reset, every moving body's shape, size and position at every
    control period up to ``privileged_horizon_steps`` (None: the id's ``max_episode_steps``).
    The evaluation runner turns it on only for agents that declare ``privileged = True``.
    """

    control_dt_s: float = 0.1
    physics_substeps: int = 2
    #: skip pymunk in periods where no contact is possible (see :mod:`dpf_gym.physics`);
    #: False steps the pymunk space every period
    skip_contact_free_physics: bool = True
    resolution_cm: float = 1.0
    goal_tolerance_cm: float = 5.0
    on_collision: Literal["terminate", "continue"] = "terminate"
    stuck_window_s: float = 30.0
    stuck_progress_cm: float = 10.0
    privileged_info: bool = False
    privileged_horizon_steps: int | None = None

    def __post_init__(self) -> None:
        owner = "EpisodeConfig"
        if not isinstance(self.privileged_info, bool):
            _fail(owner, "privileged_info", self.privileged_info, "must be a bool")
        horizon = self.privileged_horizon_steps
        if horizon is not None and (
            isinstance(horizon, bool) or not isinstance(horizon, int) or not 1 <= horizon <= 10**6
        ):
            _fail(owner, "privileged_horizon_steps", horizon, "must be None or an int in [1, 1e6]")
        _positive(owner, "control_dt_s", self.control_dt_s)
        if self.control_dt_s > 2.0:
            _fail(owner, "control_dt_s", self.control_dt_s, "must be <= 2.0 s")
        if not _is_int(self.physics_substeps) or not 1 <= self.physics_substeps <= 100:
            _fail(owner, "physics_substeps", self.physics_substeps, "must be an int in [1, 100]")
        if not isinstance(self.skip_contact_free_physics, bool):
            _fail(
                owner, "skip_contact_free_physics", self.skip_contact_free_physics, "must be a bool"
            )
        _positive(owner, "resolution_cm", self.resolution_cm)
        if self.resolution_cm > 50:
            _fail(owner, "resolution_cm", self.resolution_cm, "must be <= 50 cm")
        _positive(owner, "goal_tolerance_cm", self.goal_tolerance_cm)
        if self.on_collision not in ("terminate", "continue"):
            _fail(owner, "on_collision", self.on_collision, "must be 'terminate' or 'continue'")
        _non_negative(owner, "stuck_window_s", self.stuck_window_s)
        _non_negative(owner, "stuck_progress_cm", self.stuck_progress_cm)


#: pymunk's contact defaults, which the world keeps (``pymunk.Space().collision_slop``, the
#: overlap a contact leaves alone, and ``.collision_bias``, the fraction of the rest left
#: uncorrected after 1 s: ``(1 - 0.1) ** 60``); a test checks them against pymunk
CONTACT_SLOP_CM = 0.1
CONTACT_BIAS = (1.0 - 0.1) ** 60
#: the deepest a robot may sink into a wall, a block or the map edge, as a fraction of its
#: radius: the safety factor of the physics bound (see :func:`check_physics_step`)
MAX_OVERLAP_FRACTION = 0.5


def robot_contact_overlap_cm(
    max_speed_cm_s: float, control_dt_s: float, physics_substeps: int
) -> float:
    """How deep the robot sinks into a wall when driven straight into it at full speed.

    The env sets the robot's velocity to the command at every substep, so each substep moves
    it ``v * h`` (``h = control_dt_s / physics_substeps``) further in, and pymunk's contact
    pushes it back only by the fraction ``1 - CONTACT_BIAS ** h`` of the overlap beyond
    ``CONTACT_SLOP_CM``. The overlap grows until the two balance, at
    ``CONTACT_SLOP_CM + v * h / (1 - CONTACT_BIAS ** h)``: never less than one substep's
    displacement, and about ``v / 6.3`` cm however many substeps (the contact's relaxation
    time, not the substep, sets it). ``python -m dpf_gym.bench.tunnelling`` measures it; the
    formula matches the deepest overlap measured there to 0.01 cm.
    """
    h = control_dt_s / physics_substeps
    return CONTACT_SLOP_CM + max_speed_cm_s * h / (1.0 - CONTACT_BIAS**h)


def max_safe_speed_cm_s(
    robot_radius_cm: float, control_dt_s: float, physics_substeps: int
) -> float:
    """The highest ``max_speed_cm_s`` that :func:`check_physics_step` accepts (0 if none)."""
    allowed = MAX_OVERLAP_FRACTION * robot_radius_cm - CONTACT_SLOP_CM
    per_speed = robot_contact_overlap_cm(1.0, control_dt_s, physics_substeps) - CONTACT_SLOP_CM
    return max(allowed / per_speed, 0.0)


def check_physics_step(robot: RobotConfig, episode: EpisodeConfig) -> None:
    """Refuse a robot so fast that the physics would let it into a wall, a block or beyond
    the map edge.

    The bound: the robot's overlap with anything it is driven into
    (:func:`robot_contact_overlap_cm`) must stay within ``MAX_OVERLAP_FRACTION`` (half) of
    its radius, so its centre stays at least half a radius outside every block and inside
    the map at the end of every substep. Past a whole radius the centre enters the block,
    and the contact then pushes it out of the far side of a thin block or the edge: measured
    (``python -m dpf_gym.bench.tunnelling``) from 20 cm/s for a 2 cm robot and 50-100 cm/s for
    a 10 cm one at the default 0.1 s x 2 substeps. The factor 2 is the safety margin. Since
    the overlap is at least one substep's displacement, a robot inside the bound never steps
    over a block either, however thin: the block size does not enter the bound, so nothing
    is left to check when a random, MovingAI or ROS map is drawn at reset.

    Refused rather than derived: more substeps barely help (they lower the overlap from
    ``0.21 v`` to at most ``0.16 v`` at the default period, measured), so no substep count
    can save most configurations past the bound; a config inside the bound keeps its
    substeps exactly (the presets' episodes stay bit-identical). The default robot (10 cm,
    8 cm/s, 0.1 s x 2 substeps) sinks at most 1.6 cm and may go up to 26.6 cm/s.

    Moving bodies need no bound: they are kinematic, and each move is checked all along its
    segment (:func:`dpf_gym.physics.body_path_is_free`), so their speed ranges may be
    anything. A moving body that pushes the robot against a block can still squeeze it in
    (a kinematic body has infinite mass); with ``on_collision="terminate"`` (the default)
    the episode ends at the first contact.

    Raises:
        ValueError: past the bound; the message gives the overlap, the highest speed and the
            smallest radius allowed, and the options to change.
    """
    radius = robot.robot_radius_cm
    speed = robot.max_speed_cm_s
    dt, substeps = episode.control_dt_s, episode.physics_substeps
    overlap = robot_contact_overlap_cm(speed, dt, substeps)
    if overlap <= MAX_OVERLAP_FRACTION * radius:
        return
    fastest = max_safe_speed_cm_s(radius, dt, substeps)
    ceiling = max_safe_speed_cm_s(radius, dt, 10**6)
    smallest = math.ceil(overlap / MAX_OVERLAP_FRACTION * 100) / 100
    if fastest <= 0.0:
        raise ValueError(
            f"robot_radius_cm={radius:g} is too small for the physics: pymunk's contact leaves "
            f"{CONTACT_SLOP_CM:g} cm of overlap alone, more than half its radius, at any "
            f"max_speed_cm_s; raise robot_radius_cm to >= {smallest:g} (for "
            f"max_speed_cm_s={speed:g} at control_dt_s={dt:g}, physics_substeps={substeps})"
        )
    raise ValueError(
        f"max_speed_cm_s={speed:g} is too fast for robot_radius_cm={radius:g} at "
        f"control_dt_s={dt:g} with physics_substeps={substeps}: the contact would let the "
        f"robot sink {overlap:.2f} cm into a wall or block (more than half its radius; past "
        f"that it can pass through thin blocks and the map edge). Lower max_speed_cm_s to "
        f"<= {math.floor(fastest * 100) / 100:g}, or raise robot_radius_cm to >= "
        f"{smallest:g}; raising physics_substeps "
        f"or lowering control_dt_s helps only a little (never past "
        f"{math.floor(ceiling * 100) / 100:g} cm/s for this radius)"
    )


#: the sub-configs of EnvConfig, in the order their fields are searched
_SECTIONS: tuple[tuple[str, type], ...] = (
    ("world", WorldConfig),
    ("robot", RobotConfig),
    ("sensors", SensorConfig),
    ("reward", RewardConfig),
    ("episode", EpisodeConfig),
)


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines an env: one sub-config per concern."""

    world: WorldConfig = field(default_factory=WorldConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)

    def __post_init__(self) -> None:
        check_physics_step(self.robot, self.episode)

    @staticmethod
    def override_names() -> dict[str, str]:
        """Map of every field name accepted by :meth:`with_overrides` to its section.

        The fields of :class:`RandomWorldConfig` are accepted too (section ``random``).
        """
        names: dict[str, str] = {}
        for section, cls in _SECTIONS:
            for f in dataclasses.fields(cls):
                names[f.name] = section
        for f in dataclasses.fields(RandomWorldConfig):
            names.setdefault(f.name, "random")
        names.pop("random", None)
        names.pop("name", None)
        return names

    def with_overrides(self, overrides: Mapping[str, Any]) -> EnvConfig:
        """Return a copy with flat ``field=value`` overrides applied to their sections.

        Raises:
            TypeError: a key names no field; the message lists the valid names.
            ValueError: a value fails its section's validation.
        """
        names = self.override_names()
        unknown = sorted(set(overrides) - set(names))
        if unknown:
            raise TypeError(f"unknown env option(s) {unknown}; valid options are: {sorted(names)}")
        grouped: dict[str, dict[str, Any]] = {}
        for key, value in overrides.items():
            if isinstance(value, list):
                value = _to_tuple(value)
            value = _plain(value)
            grouped.setdefault(names[key], {})[key] = value
        updated: dict[str, Any] = {}
        for section, _cls in _SECTIONS:
            if section in grouped:
                updated[section] = dataclasses.replace(getattr(self, section), **grouped[section])
        if "random" in grouped:
            world = updated.get("world", self.world)
            if world.random is None:
                raise TypeError(
                    f"options {sorted(grouped['random'])} apply only to the random scenario "
                    "(dpf_gym/Random-v0)"
                )
            random = dataclasses.replace(world.random, **grouped["random"])
            updated["world"] = dataclasses.replace(world, random=random)
        return dataclasses.replace(self, **updated)


def _to_tuple(value: Any) -> Any:
    """Lists from JSON specs become the tuples the frozen dataclasses expect."""
    if isinstance(value, list):
        return tuple(_to_tuple(v) for v in value)
    return value
