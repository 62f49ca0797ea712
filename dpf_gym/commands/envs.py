"""``dpf-gym envs``: list the registered env ids with a one-line description each."""

from __future__ import annotations

import argparse

HELP = "list the dpf_gym env ids with a one-line description each"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    del parser  # no options


def run(args: argparse.Namespace) -> int:
    from dpf_gym import ENV_IDS
    from dpf_gym.maps.presets import MAX_EPISODE_STEPS, PRESET_DESCRIPTIONS

    width = max(len(env_id) for env_id in ENV_IDS)
    for env_id, preset in ENV_IDS.items():
        steps = MAX_EPISODE_STEPS[preset]
        print(f"{env_id:<{width}}  {PRESET_DESCRIPTIONS[preset]} [max {steps} steps]")
    return 0
