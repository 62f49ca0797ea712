"""The privileged channel (for oracles only, off by default): ``info["future_bodies"]`` at
reset, every moving body's shape, size and true position at every control period of the
horizon. The bodies are scripted, so their future does not depend on the robot."""

from __future__ import annotations

from typing import Any

from dpf_gym.physics import World

__all__ = ["future_bodies"]


def future_bodies(
    world: World, horizon_steps: int | None, env_id: str | None, control_dt_s: float
) -> dict[str, Any]:
    """``info["future_bodies"]`` of ``world`` now, over ``horizon_steps`` control periods
    (None: the registered ``env_id``'s ``max_episode_steps``).

    Raises:
        ValueError: no horizon is given and none can be read from the registry.
    """
    horizon = horizon_steps
    if horizon is None and env_id is not None:
        # Gymnasium strips max_episode_steps from the unwrapped env's spec: read the
        # registered id's TimeLimit instead
        from gymnasium.envs.registration import registry

        registered = registry.get(env_id)
        horizon = registered.max_episode_steps if registered is not None else None
    if horizon is None:
        raise ValueError(
            "privileged_info=True needs the episode's horizon, and this env has no "
            "max_episode_steps in its spec: pass privileged_horizon_steps=N as well"
        )
    bodies = world.bodies
    return {
        "position_cm": world.future_positions(int(horizon)),
        "shape": ["circle" if c else "box" for c in bodies.is_circle.tolist()],
        "is_circle": bodies.is_circle.copy(),
        "half_extent_cm": bodies.half_extent_cm.copy(),
        "radius_cm": bodies.bounding_radius_cm.copy(),
        "control_dt_s": float(control_dt_s),
        "horizon_steps": int(horizon),
    }
