"""The entry points of the preset ids (``dpf_gym/Static300x150-v0`` and the others).

Each id plays one preset: its entry point passes that preset to
:class:`~dpf_gym.envs.dynamic_grid_env.DynamicGridEnv` and refuses a ``preset=`` option, which
would build another id's world under this id's name and step limit (make that id instead).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from dpf_gym.envs.ids import ENV_IDS, ENV_METADATA

__all__ = ["entry_point_of", "make_preset_env"]


def make_preset_env(env_id: str, render_mode: str | None = None, **overrides: Any) -> Any:
    """A :class:`DynamicGridEnv` of ``env_id``'s preset with ``overrides``.

    Raises:
        TypeError: ``preset`` among the overrides.
    """
    from dpf_gym.envs.dynamic_grid_env import DynamicGridEnv

    preset = ENV_IDS[env_id]
    if "preset" in overrides:
        wanted = overrides["preset"]
        other = [i for i, p in ENV_IDS.items() if p == wanted]
        hint = f"make {other[0]} instead" if other else "choose the id whose world you want"
        raise TypeError(
            f"{env_id} plays the preset {preset!r}; it takes no preset= option ({hint}; "
            "dpf-gym envs lists the ids)"
        )
    return DynamicGridEnv(preset=preset, render_mode=render_mode, **overrides)


def _entry(env_id: str) -> Callable[..., Any]:
    def make(render_mode: str | None = None, **overrides: Any) -> Any:
        return make_preset_env(env_id, render_mode=render_mode, **overrides)

    make.__doc__ = f"The entry point of ``{env_id}``: :func:`make_preset_env` of it."
    make.metadata = ENV_METADATA  # type: ignore[attr-defined] - what gym.make reads of a creator
    return make


#: entry-point function name -> the id it makes (``gym.make`` imports them by name)
_NAMES = {env_id.split("/", 1)[1].replace("-", "_").lower(): env_id for env_id in ENV_IDS}
globals().update({name: _entry(env_id) for name, env_id in _NAMES.items()})


def entry_point_of(env_id: str) -> str:
    """The registration entry point (``module:function``) of a preset id."""
    name = next(name for name, known in _NAMES.items() if known == env_id)
    return f"{__name__}:{name}"
