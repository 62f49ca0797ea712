"""YAML scenario files: a world a user can share, diff and vary (as in IR-SIM and navground).

A scenario file describes one env: the map (boxes, a MovingAI map or a ROS map), the robot,
start and goal, the moving bodies with their motion models and the ranges the env draws
values from per seed, and the episode length. The paper presets are such files
(``dpf_gym/data/scenarios/``). Load one with :func:`load_scenario`, or make an env with
``gym.make("dpf_gym/Scenario-v0", scenario="world.yaml")``.

Schema (every key not listed is an error; ``[a, b]`` where a range is allowed means "drawn
uniformly in [a, b] at every reset", a single number fixes the value):

```yaml
name: my_world                    # optional, default the file's stem
description: one line             # optional (dpf-gym envs shows it)
map:                              # required: exactly one of size_cm, movingai, ros_map
  size_cm: [300, 150]             # world width, height (cm), with blocks
  blocks:                         # optional static boxes, cm
    - [x_min, y_min, x_max, y_max]
    - {name: U-cup, rects_cm: [[...], [...]]}   # or a named union of boxes
  movingai: den312d               # or a bundled MovingAI name or .map path ...
  cell_cm: 10                     # ... with the cell size (default 5)
  ros_map: path/to/map.yaml       # or a ROS map_server YAML ...
  max_memory_mb: 2048             # ... and the memory it may take (default 2048)
robot: {radius_cm: 10, max_speed_cm_s: 8}       # optional
start_cm: [20, 75]                # required
goal_cm: [280, 75]                # required
jitter_cm: 4                      # optional: start and goal moved by U(-j, j) per axis
moving:                           # optional list of bodies
  - shape: circle                 # circle (radius_cm) or box (size_cm: [w, h])
    radius_cm: 10
    motion: linear                # linear | patrol | crossing | random_walk
    start_cm: [150, 20]           # linear, random_walk: the start position
    velocity_cm_s: [0, 6]         # linear, random_walk: fixed velocity, or instead:
    speed_cm_s: [4, 9]            #   speed (number or range) and
    heading_deg: [0, 360]         #   heading (number or range, default [0, 360])
    heading_noise_deg_per_sqrt_s: 60   # random_walk only
    waypoints_cm: [[100, 100], [200, 100]]  # patrol (>= 2 points), crossing (exactly 2)
    crossing_jitter_s: 2          # crossing only
max_episode_steps: 1200           # optional, default 2000
sensors: {n_beams: 32, lidar_range_cm: 150, max_tracked: 8, tracking_range_cm: 150}
reward: {progress_per_cm: 0.1, goal_bonus: 10, collision_penalty: 10, time_penalty_per_s: 0.1}
episode: {control_dt_s: 0.1, physics_substeps: 2, resolution_cm: 1, goal_tolerance_cm: 5,
          on_collision: terminate, skip_contact_free_physics: true}
```

Relative paths inside a file (``movingai``, ``ros_map``) resolve against the file's folder.
Every error is a :class:`ScenarioError` (a ValueError) naming the file, the line and the key
path (``moving[1].speed_cm_s``).
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dpf_gym.config import (
    MOTION_MODELS,
    EnvConfig,
    EpisodeConfig,
    MovingBodyConfig,
    RewardConfig,
    RobotConfig,
    SensorConfig,
    StaticBlock,
    WorldConfig,
)
from dpf_gym.maps.scenario_reader import KeyPath, Reader, ScenarioError, kind_of, line_table
from dpf_gym.maps.yaml_loader import strict_loader

__all__ = ["ScenarioError", "ScenarioSpec", "load_scenario", "parse_scenario", "DEFAULT_MAX_STEPS"]

DEFAULT_MAX_STEPS = 2000

_TOP_KEYS = {
    "name",
    "description",
    "map",
    "robot",
    "start_cm",
    "goal_cm",
    "jitter_cm",
    "moving",
    "max_episode_steps",
    "sensors",
    "reward",
    "episode",
}
_MAP_KEYS = {"size_cm", "blocks", "movingai", "cell_cm", "ros_map", "max_memory_mb"}
_ROBOT_KEYS = {"radius_cm": "robot_radius_cm", "max_speed_cm_s": "max_speed_cm_s"}
_BODY_KEYS = {
    "shape",
    "radius_cm",
    "size_cm",
    "motion",
    "start_cm",
    "velocity_cm_s",
    "speed_cm_s",
    "heading_deg",
    "heading_noise_deg_per_sqrt_s",
    "waypoints_cm",
    "crossing_jitter_s",
}
_SECTIONS = {"sensors": SensorConfig, "reward": RewardConfig, "episode": EpisodeConfig}


@dataclass(frozen=True)
class ScenarioSpec:
    """A loaded scenario: the env config and what ``gym.make`` needs beside it."""

    name: str
    description: str
    config: EnvConfig
    max_episode_steps: int
    path: Path | None = None


def load_scenario(path: str | Path) -> ScenarioSpec:
    """Read and check a scenario file (see the module docstring for the schema).

    Raises:
        TypeError: ``path`` is not a path (a number, say).
        FileNotFoundError: the file does not exist.
        IsADirectoryError: ``path`` is a folder.
        ScenarioError: unreadable YAML or a schema violation, naming file, line and key.
    """
    import yaml

    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(
            "scenario must be the path of a YAML scenario file or a bundled scenario's "
            f"name, got {type(path).__name__} {path!r}"
        )
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(
            f"scenario {str(path)!r} is a folder; give the path of a .yaml scenario file in it"
        )
    if not path.is_file():
        raise FileNotFoundError(f"scenario file {str(path)!r} does not exist")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as error:
        raise ScenarioError(f"{path}: not a UTF-8 text file ({error.reason})") from None
    loader = strict_loader()
    try:
        node = yaml.compose(text, Loader=loader)
        data = yaml.load(text, Loader=loader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f"{path}: line {mark.line + 1}" if mark is not None else str(path)
        problem = getattr(error, "problem", None) or str(error)
        raise ScenarioError(f"{where}: not valid YAML: {problem}") from None
    return parse_scenario(
        data, source=str(path), lines=line_table(node), folder=path.parent, default_name=path.stem
    )


def parse_scenario(
    data: Any,
    source: str = "<scenario>",
    lines: Mapping[KeyPath, int] | None = None,
    folder: Path | None = None,
    default_name: str = "scenario",
) -> ScenarioSpec:
    """Check an already-parsed scenario (a dict as YAML gives it) and build its config.

    ``source`` names it in errors, ``lines`` maps key paths to lines, ``folder`` is where
    relative paths resolve.
    """
    reader = Reader(source, lines or {}, folder)
    if isinstance(data, dict) and {"image", "resolution"} <= set(data):
        raise reader.error(
            (),
            "this is a ROS map_server YAML, not a scenario; use it from a scenario as "
            "'map: {ros_map: FILE}' or as gym.make(\"dpf_gym/Random-v0\", ros_map=FILE)",
        )
    top = reader.mapping(data, (), _TOP_KEYS)
    name = top.get("name", default_name)
    if not isinstance(name, str) or not name:
        raise reader.error(("name",), f"must be text, found {name!r}")
    description = top.get("description", "")
    if not isinstance(description, str):
        raise reader.error(("description",), f"must be text, found {description!r}")

    width_cm, height_cm, blocks = _read_map(reader, reader.required(top, "map", ()), top)
    robot_raw = reader.mapping(top.get("robot", {}), ("robot",), set(_ROBOT_KEYS))
    robot = _build(
        reader,
        ("robot",),
        RobotConfig,
        {
            field: reader.number(robot_raw[key], ("robot", key))
            for key, field in _ROBOT_KEYS.items()
            if key in robot_raw
        },
    )
    start = reader.point(reader.required(top, "start_cm", ()), ("start_cm",))
    goal = reader.point(reader.required(top, "goal_cm", ()), ("goal_cm",))
    for key, point in (("start_cm", start), ("goal_cm", goal)):
        _check_point(reader, (key,), point, width_cm, height_cm, blocks)
    _check_apart(reader, start, goal, top)
    jitter = reader.number(
        top.get("jitter_cm", WorldConfig.start_goal_jitter_cm), ("jitter_cm",), 0
    )
    moving = top.get("moving", [])
    if not isinstance(moving, list):
        raise reader.error(("moving",), f"must be a list of bodies, found {kind_of(moving)}")
    bodies = tuple(_read_body(reader, item, ("moving", i)) for i, item in enumerate(moving))
    steps = reader.integer(top.get("max_episode_steps", DEFAULT_MAX_STEPS), ("max_episode_steps",))
    sections = {}
    for section, cls in _SECTIONS.items():
        if section in top:
            sections[section] = _read_section(reader, top[section], section, cls)
    world = _build(
        reader,
        ("map",),
        WorldConfig,
        {
            "name": name,
            "width_cm": width_cm,
            "height_cm": height_cm,
            "blocks": blocks,
            "start_cm": start,
            "goal_cm": goal,
            "start_goal_jitter_cm": jitter,
            "moving_bodies": bodies,
        },
    )
    config = EnvConfig(world=world, robot=robot, **sections)
    return ScenarioSpec(
        name=name,
        description=description,
        config=config,
        max_episode_steps=steps,
        path=Path(source) if folder is not None else None,
    )


def _build(reader: Reader, key_path: KeyPath, cls: type, kwargs: dict[str, Any]) -> Any:
    """Construct a config dataclass; its own range checks become errors at ``key_path``."""
    try:
        return cls(**kwargs)
    except ValueError as error:
        raise reader.error(key_path, str(error)) from None


def _read_map(reader: Reader, raw: Any, top: dict[str, Any]):
    raw = reader.mapping(raw, ("map",), _MAP_KEYS)
    sources = [key for key in ("size_cm", "movingai", "ros_map") if key in raw]
    if len(sources) != 1:
        found = f"found {sources}" if sources else "found none"
        raise reader.error(
            ("map",), f"needs exactly one of size_cm (with blocks), movingai, ros_map; {found}"
        )
    if "cell_cm" in raw and "movingai" not in raw:
        raise reader.error(("map", "cell_cm"), "applies only with movingai")
    if "max_memory_mb" in raw and "ros_map" not in raw:
        raise reader.error(("map", "max_memory_mb"), "applies only with ros_map")
    blocks: list[StaticBlock] = []
    if "size_cm" in raw:
        width_cm, height_cm = reader.numbers(
            raw["size_cm"], ("map", "size_cm"), 2, "[width_cm, height_cm]"
        )
    elif "movingai" in raw:
        from dpf_gym.maps.random_world import movingai_world_rects

        cell_cm = reader.number(raw.get("cell_cm", 5.0), ("map", "cell_cm"))
        if cell_cm <= 0:
            raise reader.error(("map", "cell_cm"), f"must be > 0, found {cell_cm:g}")
        where = reader.path(raw["movingai"], ("map", "movingai"))
        try:
            free, rects = movingai_world_rects(where, cell_cm)
        except (OSError, ValueError) as error:
            raise reader.error(("map", "movingai"), str(error)) from None
        height_cm, width_cm = free.shape[0] * cell_cm, free.shape[1] * cell_cm
        if rects:
            blocks.append(StaticBlock(rects_cm=rects, name="movingai"))
    else:
        from dpf_gym.maps.ros_map import DEFAULT_MAX_MEMORY_MB, load_ros_map

        limit = reader.number(
            raw.get("max_memory_mb", DEFAULT_MAX_MEMORY_MB), ("map", "max_memory_mb")
        )
        # the memory estimate counts the grid the env rasterises at episode.resolution_cm
        grid_cm = EpisodeConfig.resolution_cm
        episode = top.get("episode")
        if isinstance(episode, dict) and "resolution_cm" in episode:
            grid_cm = reader.number(episode["resolution_cm"], ("episode", "resolution_cm"))
            if grid_cm <= 0:
                raise reader.error(("episode", "resolution_cm"), f"must be > 0, found {grid_cm:g}")
        where = reader.path(raw["ros_map"], ("map", "ros_map"))
        try:
            ros = load_ros_map(where, grid_resolution_cm=grid_cm, max_memory_mb=limit)
        except (OSError, ValueError) as error:
            raise reader.error(("map", "ros_map"), str(error)) from None
        width_cm, height_cm = ros.width_cm, ros.height_cm
        rects = ros.rects_cm()
        if rects:
            blocks.append(StaticBlock(rects_cm=rects, name="ros_map"))
    raw_blocks = raw.get("blocks", [])
    if not isinstance(raw_blocks, list):
        raise reader.error(
            ("map", "blocks"), f"must be a list of boxes, found {kind_of(raw_blocks)}"
        )
    for index, item in enumerate(raw_blocks):
        key_path = ("map", "blocks", index)
        if isinstance(item, dict):
            item = reader.mapping(item, key_path, {"name", "rects_cm"})
            rects_raw = reader.required(item, "rects_cm", key_path)
            if not isinstance(rects_raw, list) or not rects_raw:
                raise reader.error((*key_path, "rects_cm"), "must be a non-empty list of boxes")
            rects = tuple(
                _box(reader, rect, (*key_path, "rects_cm", i)) for i, rect in enumerate(rects_raw)
            )
            block_name = item.get("name", "")
            if not isinstance(block_name, str):
                raise reader.error((*key_path, "name"), f"must be text, found {block_name!r}")
        else:
            rects, block_name = (_box(reader, item, key_path),), ""
        blocks.append(StaticBlock(rects_cm=rects, name=block_name))
    return width_cm, height_cm, tuple(blocks)


def _check_apart(reader: Reader, start, goal, top: dict[str, Any]) -> None:
    """A goal within the goal tolerance of the start would end every episode at once."""
    episode = top.get("episode")
    tolerance = EpisodeConfig.goal_tolerance_cm
    if isinstance(episode, dict) and "goal_tolerance_cm" in episode:
        tolerance = reader.number(episode["goal_tolerance_cm"], ("episode", "goal_tolerance_cm"), 0)
    gap = math.dist(start, goal)
    if gap <= tolerance:
        raise reader.error(
            ("goal_cm",),
            f"{goal} is {gap:g} cm from start_cm {start}, within goal_tolerance_cm "
            f"({tolerance:g} cm): the episode would succeed before the robot moves; put the "
            "goal farther away or lower goal_tolerance_cm",
        )


def _box(reader: Reader, value: Any, key_path: KeyPath) -> tuple[float, float, float, float]:
    x0, y0, x1, y1 = reader.numbers(value, key_path, 4, "a box [x_min, y_min, x_max, y_max] (cm)")
    if not (x0 < x1 and y0 < y1):
        raise reader.error(key_path, f"box needs x_min < x_max and y_min < y_max, found {value!r}")
    return (x0, y0, x1, y1)


def _check_point(reader, key_path, point, width_cm, height_cm, blocks) -> None:
    x, y = point
    if not (0.0 <= x <= width_cm and 0.0 <= y <= height_cm):
        raise reader.error(
            key_path, f"{list(point)} is outside the {width_cm:g} x {height_cm:g} cm map"
        )
    for block in blocks:
        for x0, y0, x1, y1 in block.rects_cm:
            if x0 <= x <= x1 and y0 <= y <= y1:
                label = f"block {block.name!r}" if block.name else "a block"
                raise reader.error(
                    key_path,
                    f"{list(point)} lies inside {label} [{x0:g}, {y0:g}, {x1:g}, {y1:g}]; "
                    "move it into free space",
                )


def _read_body(reader: Reader, raw: Any, key_path: KeyPath) -> MovingBodyConfig:
    raw = reader.mapping(raw, key_path, _BODY_KEYS)
    motion = reader.required(raw, "motion", key_path)
    if motion not in MOTION_MODELS:
        raise reader.error(
            (*key_path, "motion"),
            f"unknown motion model {motion!r}; use one of {list(MOTION_MODELS)}",
        )
    kwargs: dict[str, Any] = {"motion": motion, **_read_body_shape(reader, raw, key_path)}
    free_motion = motion in ("linear", "random_walk")
    only = {
        "start_cm": free_motion,
        "velocity_cm_s": free_motion,
        "heading_deg": free_motion,
        "waypoints_cm": not free_motion,
        "heading_noise_deg_per_sqrt_s": motion == "random_walk",
        "crossing_jitter_s": motion == "crossing",
    }
    for key, allowed in only.items():
        if key in raw and not allowed:
            raise reader.error((*key_path, key), f"does not apply to motion {motion!r}")
    if free_motion:
        kwargs["position_cm"] = reader.point(
            reader.required(raw, "start_cm", key_path), (*key_path, "start_cm")
        )
    else:
        kwargs["waypoints_cm"] = _read_waypoints(reader, raw, key_path, motion)
    kwargs.update(_read_body_speed(reader, raw, key_path))
    return _build(reader, key_path, MovingBodyConfig, kwargs)


def _read_body_shape(reader: Reader, raw: dict, key_path: KeyPath) -> dict[str, Any]:
    """A body's ``shape`` and its size (``radius_cm`` of a circle, ``size_cm`` of a box)."""
    shape = raw.get("shape", "circle")
    if shape not in ("circle", "box"):
        raise reader.error((*key_path, "shape"), f"must be circle or box, found {shape!r}")
    kwargs: dict[str, Any] = {"shape": shape}
    if shape == "circle":
        if "size_cm" in raw:
            raise reader.error(
                (*key_path, "size_cm"), "applies to shape: box (a circle has radius_cm)"
            )
        if "radius_cm" in raw:
            kwargs["radius_cm"] = reader.number(raw["radius_cm"], (*key_path, "radius_cm"))
    else:
        if "radius_cm" in raw:
            raise reader.error(
                (*key_path, "radius_cm"), "applies to shape: circle (a box has size_cm)"
            )
        if "size_cm" in raw:
            kwargs["size_cm"] = reader.numbers(
                raw["size_cm"], (*key_path, "size_cm"), 2, "[width_cm, height_cm]"
            )
    return kwargs


def _read_waypoints(
    reader: Reader, raw: dict, key_path: KeyPath, motion: str
) -> tuple[tuple[float, float], ...]:
    """The ``waypoints_cm`` of a path body (patrol: at least 2, crossing: exactly 2)."""
    waypoints = reader.required(raw, "waypoints_cm", key_path)
    if not isinstance(waypoints, list):
        raise reader.error(
            (*key_path, "waypoints_cm"), f"must be a list of points, found {waypoints!r}"
        )
    needed = "exactly 2" if motion == "crossing" else "at least 2"
    if len(waypoints) < 2 or (motion == "crossing" and len(waypoints) != 2):
        raise reader.error(
            (*key_path, "waypoints_cm"),
            f"{motion} needs {needed} points, found {len(waypoints)}",
        )
    return tuple(reader.point(p, (*key_path, "waypoints_cm", i)) for i, p in enumerate(waypoints))


def _read_body_speed(reader: Reader, raw: dict, key_path: KeyPath) -> dict[str, Any]:
    """Speed and heading (``velocity_cm_s``, or ``speed_cm_s``/``heading_deg`` as values or
    ranges) and the noise and jitter options of a body."""
    kwargs: dict[str, Any] = {}
    if "velocity_cm_s" in raw:
        for clash in ("speed_cm_s", "heading_deg"):
            if clash in raw:
                raise reader.error(
                    (*key_path, clash), "give either velocity_cm_s or speed_cm_s/heading_deg"
                )
        vx, vy = reader.numbers(
            raw["velocity_cm_s"], (*key_path, "velocity_cm_s"), 2, "[vx, vy] (cm/s)"
        )
        speed = math.hypot(vx, vy)
        heading = math.degrees(math.atan2(vy, vx))
        kwargs["speed_cm_s_range"] = (speed, speed)
        kwargs["heading_deg_range"] = (heading, heading)
    if "speed_cm_s" in raw:
        kwargs["speed_cm_s_range"] = reader.value_or_range(
            raw["speed_cm_s"], (*key_path, "speed_cm_s"), 0.0
        )
    if "heading_deg" in raw:
        kwargs["heading_deg_range"] = reader.value_or_range(
            raw["heading_deg"], (*key_path, "heading_deg")
        )
    for key in ("heading_noise_deg_per_sqrt_s", "crossing_jitter_s"):
        if key in raw:
            kwargs[key] = reader.number(raw[key], (*key_path, key), 0.0)
    return kwargs


def _read_section(reader: Reader, raw: Any, section: str, cls: type) -> Any:
    fields = {f.name: f for f in dataclasses.fields(cls)}
    raw = reader.mapping(raw, (section,), set(fields))
    kwargs: dict[str, Any] = {}
    for key, value in raw.items():
        default = fields[key].default
        key_path = (section, key)
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise reader.error(key_path, f"must be true or false, found {value!r}")
        elif isinstance(default, int):
            value = reader.integer(value, key_path, low=0)
        elif isinstance(default, float):
            value = reader.number(value, key_path)
        elif isinstance(default, str) and not isinstance(value, str):
            raise reader.error(key_path, f"must be text, found {value!r}")
        kwargs[key] = value
    return _build(reader, (section,), cls, kwargs)
