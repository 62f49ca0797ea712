"""Gymnasium environments of dpf_gym.

:class:`~dpf_gym.envs.dynamic_grid_env.DynamicGridEnv` is the env; its parts live beside it:
``episode`` (the world drawn at reset) with ``bodies`` (the moving bodies) and ``checks``
(a fixed world's geometry, checked at construction), ``observation`` (space, the compiled
observation call, metrics), ``reward`` (reward terms, stuck rule), ``privileged`` (the
oracles' channel), ``display`` (rendering glue). ``scenario_env`` makes envs from YAML
files, ``guard`` refuses steps after an episode ended, ``heuristic`` and ``rendering_io``
play and record episodes; ``specs`` reads env specs and ``ids`` lists the registered ids.

:class:`~dpf_gym.envs.dynamic_grid_env.DynamicGridEnv` is imported when first asked for, so
that reading the env ids (:mod:`dpf_gym.envs.ids`, which ``import dpf_gym`` does to register
them) does not load the physics and the sensors.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from dpf_gym.envs.dynamic_grid_env import DynamicGridEnv

__all__ = ["DynamicGridEnv"]


def __getattr__(name: str) -> Any:
    if name == "DynamicGridEnv":
        from dpf_gym.envs.dynamic_grid_env import DynamicGridEnv

        return DynamicGridEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
