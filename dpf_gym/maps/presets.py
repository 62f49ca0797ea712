"""The paper's scenarios as presets, registered by name in :data:`PRESETS`.

``static_300x150`` is the paper's experiment 1 (Table I): a 300 x 150 cm static map. The
straight start-goal line is blocked by a U-shaped block whose opening faces the start, so a
plain potential field drifts into the cup and stalls in its local minimum, while the
shortest collision-free path (over the cup) is about 8% longer than the straight line.

``dynamic_600x600`` is the paper's experiment 2 (Table II): 600 x 600 cm, start and goal near
opposite corners, a central block with flanking blocks that leave two short corridors
(north-west and south-east of the centre) and two longer outer ones, and seven moving
bodies of all four motion models, two of them ``crossing``. The central block is cut back on
its north-west side so that the north-west route is the unique shortest (about 814 cm on the
1 cm inflated grid; the paper reports 800-840 cm) and the south-east one an alternative 1.4%
longer: every optimal planner takes the north-west corridor, where the first crossing body
sweeps.
"""

from __future__ import annotations

from dpf_gym.config import (
    EnvConfig,
    MovingBodyConfig,
    RandomWorldConfig,
    StaticBlock,
    WorldConfig,
)

__all__ = ["PRESETS", "PRESET_DESCRIPTIONS", "MAX_EPISODE_STEPS", "preset"]

_STATIC_300x150_BLOCKS = (
    # The cup: opening toward the start (left), centred on the straight start-goal line.
    StaticBlock(
        rects_cm=(
            (190.0, 45.0, 200.0, 115.0),
            (148.0, 105.0, 200.0, 115.0),
            (148.0, 45.0, 200.0, 55.0),
        ),
        name="U-cup",
    ),
    StaticBlock(rects_cm=((60.0, 95.0, 85.0, 150.0),), name="pillar-nw"),
    StaticBlock(rects_cm=((225.0, 0.0, 250.0, 55.0),), name="pillar-se"),
    StaticBlock(rects_cm=((95.0, 0.0, 120.0, 25.0),), name="bar-sw"),
)

_STATIC_300x150 = WorldConfig(
    name="static_300x150",
    width_cm=300.0,
    height_cm=150.0,
    blocks=_STATIC_300x150_BLOCKS,
    start_cm=(20.0, 20.0),
    goal_cm=(280.0, 130.0),
    start_goal_jitter_cm=4.0,
)

_DYNAMIC_300x150 = WorldConfig(
    name="dynamic_300x150",
    width_cm=300.0,
    height_cm=150.0,
    blocks=_STATIC_300x150_BLOCKS,
    start_cm=(20.0, 20.0),
    goal_cm=(280.0, 130.0),
    start_goal_jitter_cm=4.0,
    moving_bodies=(
        # Crosses the corridor over the cup, timed to meet the robot there.
        MovingBodyConfig(
            motion="crossing",
            radius_cm=8.0,
            waypoints_cm=((212.0, 68.0), (212.0, 140.0)),
            speed_cm_s_range=(5.0, 8.0),
        ),
        MovingBodyConfig(
            motion="linear",
            radius_cm=8.0,
            position_cm=(120.0, 60.0),
            speed_cm_s_range=(4.0, 8.0),
        ),
        MovingBodyConfig(
            motion="patrol",
            shape="box",
            size_cm=(16.0, 16.0),
            waypoints_cm=((110.0, 70.0), (110.0, 140.0)),
            speed_cm_s_range=(3.0, 6.0),
        ),
    ),
)

_DYNAMIC_600x600 = WorldConfig(
    name="dynamic_600x600",
    width_cm=600.0,
    height_cm=600.0,
    blocks=(
        StaticBlock(rects_cm=((240.0, 230.0, 370.0, 360.0),), name="centre"),
        StaticBlock(rects_cm=((60.0, 280.0, 140.0, 440.0),), name="west"),
        StaticBlock(rects_cm=((280.0, 60.0, 440.0, 140.0),), name="south"),
        StaticBlock(rects_cm=((450.0, 310.0, 530.0, 420.0),), name="east"),
        StaticBlock(rects_cm=((310.0, 450.0, 420.0, 530.0),), name="north"),
    ),
    start_cm=(40.0, 40.0),
    goal_cm=(560.0, 560.0),
    start_goal_jitter_cm=5.0,
    moving_bodies=(
        # Sweeps the north-west corridor between the west and centre blocks.
        MovingBodyConfig(
            motion="crossing",
            radius_cm=12.0,
            waypoints_cm=((153.0, 320.0), (227.0, 320.0)),
            speed_cm_s_range=(6.0, 9.0),
        ),
        # Sweeps the final approach that every route shares.
        MovingBodyConfig(
            motion="crossing",
            shape="box",
            size_cm=(20.0, 20.0),
            waypoints_cm=((440.0, 540.0), (540.0, 440.0)),
            speed_cm_s_range=(5.0, 8.0),
        ),
        MovingBodyConfig(
            motion="linear", radius_cm=10.0, position_cm=(300.0, 185.0), speed_cm_s_range=(5.0, 9.0)
        ),
        MovingBodyConfig(
            motion="linear",
            shape="box",
            size_cm=(24.0, 16.0),
            position_cm=(520.0, 200.0),
            speed_cm_s_range=(4.0, 8.0),
        ),
        MovingBodyConfig(
            motion="patrol",
            radius_cm=10.0,
            waypoints_cm=((280.0, 395.0), (280.0, 590.0)),
            speed_cm_s_range=(4.0, 7.0),
        ),
        MovingBodyConfig(
            motion="random_walk",
            radius_cm=8.0,
            position_cm=(500.0, 90.0),
            speed_cm_s_range=(4.0, 8.0),
        ),
        MovingBodyConfig(
            motion="random_walk",
            radius_cm=8.0,
            position_cm=(90.0, 520.0),
            speed_cm_s_range=(4.0, 8.0),
        ),
    ),
)

_RANDOM = WorldConfig(
    name="random",
    width_cm=400.0,
    height_cm=300.0,
    random=RandomWorldConfig(),
)

#: preset name -> full env configuration
PRESETS: dict[str, EnvConfig] = {
    "static_300x150": EnvConfig(world=_STATIC_300x150),
    "dynamic_300x150": EnvConfig(world=_DYNAMIC_300x150),
    "dynamic_600x600": EnvConfig(world=_DYNAMIC_600x600),
    "random": EnvConfig(world=_RANDOM),
}

#: preset name -> TimeLimit steps at the default 0.1 s control period: about 3x the time a
#: robot at 8 cm/s needs on the shortest path (300x150: ~38 s; 600x600: ~103 s).
MAX_EPISODE_STEPS: dict[str, int] = {
    "static_300x150": 1200,
    "dynamic_300x150": 1200,
    "dynamic_600x600": 3000,
    "random": 2000,
}

#: preset name -> one-line description (``dpf-gym envs``)
PRESET_DESCRIPTIONS: dict[str, str] = {
    "static_300x150": "paper experiment 1: 300x150 cm static map with a U-shaped trap (Table I)",
    "dynamic_300x150": "the 300x150 cm map with 3 moving bodies (crossing, linear, patrol)",
    "dynamic_600x600": "paper experiment 2: 600x600 cm, 3+ corridors, 7 moving bodies (Table II)",
    "random": "seeded random map (size, density, moving bodies configurable; MovingAI maps too)",
}


def preset(name: str) -> EnvConfig:
    """Return the preset ``name``; raises ValueError listing the valid names."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown preset {name!r}; valid presets: {sorted(PRESETS)}") from None
