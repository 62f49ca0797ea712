"""The paper's scenarios as presets, registered by name in :data:`PRESETS`.

``static_300x150``, ``dynamic_300x150`` and ``dynamic_600x600`` are defined by the bundled
scenario files ``dpf_gym/data/scenarios/NAME.yaml`` (one source of truth: their geometry, the
moving bodies, the description and the episode length all come from there; the files say why
each block and body is where it is). ``static_300x150`` is the paper's experiment 1 (Table I),
``dynamic_600x600`` its experiment 2 (Table II). ``random`` is the seeded generator
(``dpf_gym/Random-v0``), whose options are code, not a layout.

``tests/test_scenario_files.py`` shows that the YAML-defined presets give bit-identical
episodes to the Python definitions they replaced (fingerprints recorded before the switch).
"""

from __future__ import annotations

from dpf_gym.config import EnvConfig, RandomWorldConfig, WorldConfig
from dpf_gym.maps.bundled import scenario_path
from dpf_gym.maps.scenario import load_scenario

__all__ = ["PRESETS", "PRESET_DESCRIPTIONS", "MAX_EPISODE_STEPS", "SCENARIO_PRESETS", "preset"]

#: the presets defined by bundled scenario files
SCENARIO_PRESETS: tuple[str, ...] = ("static_300x150", "dynamic_300x150", "dynamic_600x600")

_SPECS = {name: load_scenario(scenario_path(name)) for name in SCENARIO_PRESETS}

_RANDOM = WorldConfig(
    name="random",
    width_cm=400.0,
    height_cm=300.0,
    random=RandomWorldConfig(),
)

#: preset name -> full env configuration
PRESETS: dict[str, EnvConfig] = {
    **{name: spec.config for name, spec in _SPECS.items()},
    "random": EnvConfig(world=_RANDOM),
}

#: preset name -> TimeLimit steps at the default 0.1 s control period: about 3x the time a
#: robot at 8 cm/s needs on the shortest path (300x150: ~38 s; 600x600: ~103 s).
MAX_EPISODE_STEPS: dict[str, int] = {
    **{name: spec.max_episode_steps for name, spec in _SPECS.items()},
    "random": 2000,
}

#: preset name -> one-line description (``dpf-gym envs``)
PRESET_DESCRIPTIONS: dict[str, str] = {
    **{name: spec.description for name, spec in _SPECS.items()},
    "random": "seeded random map (size, density, moving bodies configurable; MovingAI and ROS maps too)",
}


def preset(name: str) -> EnvConfig:
    """Return the preset ``name``; raises ValueError listing the valid names."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown preset {name!r}; valid presets: {sorted(PRESETS)}") from None
