"""dpf_gym: a Gymnasium benchmark for path planning among moving obstacles.

Importing the package registers its environments (idempotently)::

    import gymnasium as gym
    import dpf_gym  # noqa: F401

    env = gym.make("dpf_gym/Dynamic600x600-v0")
    env = gym.make("dpf_gym/Scenario-v0", scenario="world.yaml")  # a YAML scenario file
"""

from __future__ import annotations

from dpf_gym.envs.ids import ENV_IDS, SCENARIO_ENV_ID

__version__ = "0.1.0"


def _register_envs() -> None:
    """Register every id once; importing the package again is a no-op."""
    from gymnasium.envs.registration import WrapperSpec, register, registry

    from dpf_gym.envs.registered import entry_point_of
    from dpf_gym.maps.presets import MAX_EPISODE_STEPS

    for env_id, preset in ENV_IDS.items():
        if env_id in registry:
            continue
        register(
            id=env_id,
            # the id's preset is fixed by its entry point: a preset= option is refused
            entry_point=entry_point_of(env_id),
            max_episode_steps=MAX_EPISODE_STEPS[preset],
            # outside TimeLimit: stepping a finished episode raises until reset()
            additional_wrappers=(
                WrapperSpec("EpisodeGuard", "dpf_gym.envs.guard:EpisodeGuard", {}),
            ),
        )
    if SCENARIO_ENV_ID not in registry:
        # the file's max_episode_steps is applied by the entry point (a TimeLimit inside)
        register(id=SCENARIO_ENV_ID, entry_point="dpf_gym.envs.scenario_env:make_scenario_env")


_register_envs()

__all__ = ["ENV_IDS", "SCENARIO_ENV_ID", "__version__"]
