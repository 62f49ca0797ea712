"""The one interface every dpf_gym agent implements.

Modelled on SB3's ``PolicyPredictor`` so an SB3 model and a planner are interchangeable:

* ``agent.reset(observation, info)`` at the start of each episode: ``info["map_prior"]``
  carries the static map (the only a-priori knowledge allowed);
* ``agent.predict(observation, state=None, episode_start=None, deterministic=True)
  -> (action, state)``;
* ``agent.stats() -> dict``: cumulative diagnostics of the episode (see :data:`STAT_KEYS`)
  and the agent's current plan as plain arrays for a renderer.

Agents are built from the spaces and their own parameters only: never from the env, its
physics world or its RNG (the fairness boundary of DESIGN.md).

Each agent class declares its parameters as a frozen dataclass ``Params`` with units in the
field names; :func:`make_agent` refuses unknown names with the list of valid ones.
"""

from __future__ import annotations

import abc
import dataclasses
import time
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces

__all__ = ["Agent", "AgentParams", "STAT_KEYS"]

#: keys every ``stats()`` dict has (scalars, cumulative over the episode)
STAT_KEYS = ("plan_time_s", "nodes_expanded", "switches", "replans", "stuck")


@dataclasses.dataclass(frozen=True)
class AgentParams:
    """Base of every agent's parameter dataclass (no fields)."""


class Agent(abc.ABC):
    """Base class: timing and bookkeeping around ``_reset`` and ``_predict``."""

    #: registry name (``AGENTS`` key)
    name: ClassVar[str] = ""
    #: parameter dataclass of the agent
    Params: ClassVar[type[AgentParams]] = AgentParams

    def __init__(
        self, observation_space: spaces.Space, action_space: spaces.Space, **params: Any
    ) -> None:
        if not isinstance(action_space, spaces.Box) or action_space.shape != (2,):
            raise ValueError(
                f"{type(self).__name__} needs the dpf_gym action space Box(-1, 1, (2,)), "
                f"got {action_space}"
            )
        valid = [f.name for f in dataclasses.fields(self.Params)]
        unknown = sorted(set(params) - set(valid))
        if unknown:
            raise TypeError(
                f"unknown parameter(s) {unknown} for agent {self.name!r}; valid parameters: {valid}"
            )
        self.params = self.Params(**params)
        self.observation_space = observation_space
        self.action_space = action_space
        self._stats: dict[str, Any] = {}
        self._clear_stats()

    def _clear_stats(self) -> None:
        self._stats = {
            "plan_time_s": 0.0,
            "nodes_expanded": 0,
            "switches": 0,
            "replans": 0,
            "stuck": False,
        }

    # -- public API (timed) ------------------------------------------------------------
    def reset(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        """Start an episode; ``info`` is the env's reset info (with ``map_prior``)."""
        self._clear_stats()
        started = time.perf_counter()
        self._reset(observation, info)
        self._stats["plan_time_s"] += time.perf_counter() - started

    def predict(
        self,
        observation: dict[str, np.ndarray],
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """The action for an observation, SB3-style: returns ``(action, state)``."""
        started = time.perf_counter()
        action = self._predict(observation, deterministic)
        self._stats["plan_time_s"] += time.perf_counter() - started
        action = np.clip(np.asarray(action, dtype=np.float32).reshape(2), -1.0, 1.0)
        return action, state

    def stats(self) -> dict[str, Any]:
        """Cumulative episode diagnostics plus the current plan (arrays in cm)."""
        return dict(self._stats)

    # -- to implement --------------------------------------------------------------------
    @abc.abstractmethod
    def _reset(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> None: ...

    @abc.abstractmethod
    def _predict(self, observation: dict[str, np.ndarray], deterministic: bool) -> np.ndarray: ...
