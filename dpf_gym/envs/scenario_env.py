"""``dpf_gym/Scenario-v0``: an env from a YAML scenario file (:mod:`dpf_gym.maps.scenario`).

``gym.make("dpf_gym/Scenario-v0", scenario="world.yaml")`` reads the file, builds a
:class:`~dpf_gym.envs.dynamic_grid_env.DynamicGridEnv` from it and applies the file's
``max_episode_steps`` with Gymnasium's ``TimeLimit``. ``scenario`` may also name a bundled
scenario file (``"dynamic_600x600"``). Keyword overrides work as for every id
(``max_speed_cm_s=10``); an error found while building the world (a start in a block's
inflated margin, a body overlapping a block) is raised as a
:class:`~dpf_gym.maps.scenario.ScenarioError` that names the file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym

from dpf_gym.maps.scenario import ScenarioError, ScenarioSpec, load_scenario

__all__ = ["SCENARIO_ENV_ID", "make_scenario_env", "resolve_scenario"]

SCENARIO_ENV_ID = "dpf_gym/Scenario-v0"


def resolve_scenario(scenario: str | Path) -> ScenarioSpec:
    """Load a scenario from a path, or from a bundled scenario's name."""
    from dpf_gym.maps.bundled import scenario_names, scenario_path

    if not isinstance(scenario, (str, Path)):
        raise TypeError(
            "scenario must be the path of a YAML scenario file or a bundled scenario's name, "
            f"got {type(scenario).__name__} {scenario!r}"
        )
    path = Path(scenario)
    if not path.is_file() and str(scenario) in scenario_names():
        path = scenario_path(str(scenario))
    return load_scenario(path)


def make_scenario_env(
    scenario: str | None = None, render_mode: str | None = None, **overrides: Any
) -> gym.Env:
    """The entry point of ``dpf_gym/Scenario-v0`` (see the module docstring)."""
    from gymnasium.wrappers import TimeLimit

    from dpf_gym.envs.dynamic_grid_env import DynamicGridEnv

    if scenario is None:
        raise TypeError(
            f'{SCENARIO_ENV_ID} needs a scenario file: gym.make("{SCENARIO_ENV_ID}", '
            'scenario="world.yaml")'
        )
    spec = resolve_scenario(scenario)
    if overrides.get("privileged_info") and overrides.get("privileged_horizon_steps") is None:
        # the TimeLimit sits inside this entry point, so the env cannot read it from its spec
        overrides["privileged_horizon_steps"] = spec.max_episode_steps
    try:
        env = DynamicGridEnv(
            preset=spec.name, render_mode=render_mode, config=spec.config, **overrides
        )
    except ValueError as error:
        raise ScenarioError(f"{spec.path}: {error}") from None
    return TimeLimit(env, spec.max_episode_steps)
