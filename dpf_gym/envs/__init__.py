"""Gymnasium environments of dpf_gym.

:class:`~dpf_gym.envs.dynamic_grid_env.DynamicGridEnv` is the env; its parts live beside it:
``episode`` (the world drawn at reset) with ``bodies`` (the moving bodies) and ``checks``
(a fixed world's geometry, checked at construction), ``observation`` (space, the compiled
observation call, metrics), ``reward`` (reward terms, stuck rule), ``privileged`` (the
oracles' channel), ``display`` (rendering glue). ``scenario_env`` makes envs from YAML
files, ``guard`` refuses steps after an episode ended, ``heuristic`` and ``rendering_io``
play and record episodes.
"""

from dpf_gym.envs.dynamic_grid_env import DynamicGridEnv

__all__ = ["DynamicGridEnv"]
