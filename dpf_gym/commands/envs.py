"""``dpf-gym envs``: list the registered env ids, the bundled scenario files and MovingAI maps."""

from __future__ import annotations

import argparse

HELP = "list the dpf_gym env ids, bundled scenario files and bundled MovingAI maps"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    del parser  # no options


def run(args: argparse.Namespace) -> int:
    from dpf_gym.envs.ids import ENV_IDS, SCENARIO_ENV_ID
    from dpf_gym.maps.bundled import movingai_names, movingai_path, scenario_names
    from dpf_gym.maps.movingai import load_map
    from dpf_gym.maps.presets import MAX_EPISODE_STEPS, PRESET_DESCRIPTIONS

    width = max(len(env_id) for env_id in (*ENV_IDS, SCENARIO_ENV_ID))
    for env_id, preset in ENV_IDS.items():
        steps = MAX_EPISODE_STEPS[preset]
        print(f"{env_id:<{width}}  {PRESET_DESCRIPTIONS[preset]} [max {steps} steps]")
    print(
        f"{SCENARIO_ENV_ID:<{width}}  a YAML scenario file: "
        f'gym.make("{SCENARIO_ENV_ID}", scenario="world.yaml") [max steps from the file]'
    )
    print(f"\nbundled scenario files (scenario=NAME): {', '.join(scenario_names())}")
    print("\nbundled MovingAI maps (movingai_map=NAME, or movingai: NAME in a scenario):")
    for name in movingai_names():
        rows, cols = load_map(movingai_path(name)).shape
        print(f"  {name:<24} {cols}x{rows} cells")
    return 0
