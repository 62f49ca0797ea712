"""The registered env ids of dpf_gym and the preset each plays.

:mod:`dpf_gym` registers them with Gymnasium when it is imported; this module only names
them, so every layer that needs the ids reads them here instead of from the root package.
"""

from __future__ import annotations

__all__ = ["ENV_IDS", "ENV_METADATA", "SCENARIO_ENV_ID"]

#: env id -> preset name (see dpf_gym.maps.presets)
ENV_IDS: dict[str, str] = {
    "dpf_gym/Static300x150-v0": "static_300x150",
    "dpf_gym/Dynamic300x150-v0": "dynamic_300x150",
    "dpf_gym/Dynamic600x600-v0": "dynamic_600x600",
    "dpf_gym/Random-v0": "random",
}

#: the id that loads a YAML scenario file: gym.make(SCENARIO_ENV_ID, scenario="world.yaml")
SCENARIO_ENV_ID = "dpf_gym/Scenario-v0"

#: the render modes and frame rate of every dpf_gym env (``DynamicGridEnv.metadata``, and
#: what the ids' entry points show ``gym.make`` before an env exists)
ENV_METADATA: dict = {"render_modes": ["human", "rgb_array"], "render_fps": 10}
