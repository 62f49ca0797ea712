"""The one interface every dpf_gym agent implements.

Modelled on SB3's ``PolicyPredictor`` so an SB3 model and a planner are interchangeable:

* ``agent.reset(observation, info)`` at the start of each episode: ``info["map_prior"]``
  carries the static map (the only a-priori knowledge allowed) and ``info["robot"]`` the
  robot's own facts (``max_speed_cm_s``, ``control_dt_s``, ``radius_cm``), which no agent
  parameter duplicates (they reach the agent as :attr:`Agent.robot`);
* ``agent.predict(observation, state=None, episode_start=None, deterministic=True)
  -> (action, state)``;
* ``agent.stats() -> dict``: cumulative diagnostics of the episode (see :data:`STAT_KEYS`)
  and the agent's current plan as plain arrays for a renderer.

Agents are built from the spaces and their own parameters only: never from the env, its
physics world or its RNG (the fairness boundary of docs/design.md). The runner hands ``reset``
an info holding only ``map_prior`` and ``robot``.

Planning time is split (docs/protocol.md, "Metrics"): work done inside ``with self.offline():``
(per-map preprocessing such as distance transforms and potentials, cached per map) is
``plan_time_offline_s``; everything else in ``reset`` and ``predict`` is
``plan_time_online_s``; ``plan_cpu_s`` is the process CPU time of both (all threads).

Each agent class declares its parameters as a frozen dataclass ``Params`` with units in the
field names; :func:`make_agent` refuses unknown names with the list of valid ones. A field
may be a group of fields (a nested frozen dataclass, such as ``dpf_plus``'s ``orca``), set
as a whole or field by field with a dotted key (``orca.time_horizon_s``): see
:func:`build_params`.
"""

from __future__ import annotations

import abc
import contextlib
import dataclasses
import math
import time
from collections.abc import Iterator, Mapping
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces

__all__ = ["Agent", "AgentParams", "RobotFacts", "STAT_KEYS", "build_params", "param_names"]

#: keys every ``stats()`` dict has (scalars, cumulative over the episode)
STAT_KEYS = (
    "plan_time_s",
    "plan_time_offline_s",
    "plan_time_online_s",
    "plan_cpu_s",
    "nodes_expanded",
    "switches",
    "switches_link",
    "replans",
    "stuck",
)


@dataclasses.dataclass(frozen=True)
class RobotFacts:
    """The robot's own facts, from ``info["robot"]`` at reset."""

    max_speed_cm_s: float
    control_dt_s: float
    radius_cm: float

    @classmethod
    def from_info(cls, info: Mapping[str, Any], agent: str = "agent") -> RobotFacts:
        """Read ``info["robot"]``; ValueError naming what is missing or wrong."""
        robot = info.get("robot") if isinstance(info, Mapping) else None
        if not isinstance(robot, Mapping):
            raise ValueError(
                f"{agent}: reset info has no 'robot' entry; agents read the robot's "
                "max_speed_cm_s, control_dt_s and radius_cm from info['robot'] (a dpf_gym "
                "env's reset info has it; pass it along when you call agent.reset yourself)"
            )
        values = {}
        for name in ("max_speed_cm_s", "control_dt_s", "radius_cm"):
            value = robot.get(name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
                raise ValueError(f"{agent}: info['robot'][{name!r}]={value!r} must be a number")
            value = float(value)
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"{agent}: info['robot'][{name!r}]={value!r} must be > 0")
            values[name] = value
        return cls(**values)


@dataclasses.dataclass(frozen=True)
class AgentParams:
    """Base of every agent's parameter dataclass (no fields)."""


def _groups(cls: type) -> dict[str, Any]:
    """The nested groups of a parameter dataclass: field name -> its default instance."""
    groups = {}
    for f in dataclasses.fields(cls):
        default = f.default
        if default is dataclasses.MISSING and f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        if dataclasses.is_dataclass(default) and not isinstance(default, type):
            groups[f.name] = default
    return groups


def param_names(cls: type) -> list[str]:
    """Every key a parameter dataclass takes: its fields, and ``GROUP.FIELD`` for each field
    of a nested group (``orca.time_horizon_s``)."""
    names = [f.name for f in dataclasses.fields(cls)]
    for group, default in _groups(cls).items():
        names += [f"{group}.{f.name}" for f in dataclasses.fields(default)]
    return names


def build_params(cls: type, params: Mapping[str, Any], owner: str | None = None) -> Any:
    """``cls(**params)``, where a dotted key ``GROUP.FIELD`` sets one field of a nested group
    (the group's default with that field replaced).

    Args:
        cls: the parameter dataclass.
        params: field names (or dotted keys) to values.
        owner: who takes them, for the messages (default: the class name).

    Raises:
        TypeError: an unknown key (the message lists the valid ones), or a group set both as
            a whole and by a dotted key.
        ValueError: a value the dataclass refuses (the message names the field).
    """
    owner = owner or cls.__name__
    valid = param_names(cls)
    unknown = sorted(set(params) - set(valid))
    if unknown:
        raise TypeError(f"unknown parameter(s) {unknown} for {owner}; valid parameters: {valid}")
    flat = {key: value for key, value in params.items() if "." not in key}
    nested: dict[str, dict[str, Any]] = {}
    for key, value in params.items():
        if "." in key:
            group, _, name = key.partition(".")
            nested.setdefault(group, {})[name] = value
    groups = _groups(cls)
    for group, values in nested.items():
        if group in flat:
            raise TypeError(
                f"{owner}: {group!r} is set as a whole and by {sorted(values)} too; set one"
            )
        try:
            flat[group] = dataclasses.replace(groups[group], **values)
        except ValueError as error:
            raise ValueError(f"{cls.__name__}.{group}: {error}") from None
    return cls(**flat)


class Agent(abc.ABC):
    """Base class: timing and bookkeeping around ``_reset`` and ``_predict``."""

    #: registry name (``AGENTS`` key)
    name: ClassVar[str] = ""
    #: parameter dataclass of the agent
    Params: ClassVar[type[AgentParams]] = AgentParams
    #: True for an agent that needs the env's privileged channel (``info["future_bodies"]``,
    #: the bodies' true future; docs/design.md, the fairness boundary): only such an agent gets
    #: it from the runner, and every table marks its rows
    privileged: ClassVar[bool] = False

    def __init__(
        self, observation_space: spaces.Space, action_space: spaces.Space, **params: Any
    ) -> None:
        if not isinstance(action_space, spaces.Box) or action_space.shape != (2,):
            raise ValueError(
                f"{type(self).__name__} needs the dpf_gym action space Box(-1, 1, (2,)), "
                f"got {action_space}"
            )
        self.params = build_params(self.Params, params, owner=f"agent {self.name!r}")
        self.observation_space = observation_space
        self.action_space = action_space
        self._stats: dict[str, Any] = {}
        self._clear_stats()

    def _clear_stats(self) -> None:
        self._stats = {
            "plan_time_s": 0.0,
            "plan_time_offline_s": 0.0,
            "plan_time_online_s": 0.0,
            "plan_cpu_s": 0.0,
            "nodes_expanded": 0,
            "switches": 0,
            "switches_link": 0,
            "replans": 0,
            "stuck": False,
        }

    # -- public API (timed) ------------------------------------------------------------
    #: the robot's facts of the current episode (set by :meth:`reset`)
    robot: RobotFacts

    def reset(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        """Start an episode; ``info`` is the env's reset info (``map_prior`` and ``robot``)."""
        self._clear_stats()
        self.robot = RobotFacts.from_info(info, type(self).__name__)
        started = time.perf_counter()
        cpu_started = time.process_time()
        self._reset(observation, info)
        self._charge(started, cpu_started)

    @contextlib.contextmanager
    def offline(self) -> Iterator[None]:
        """Time the enclosed per-map preprocessing as offline planning time."""
        started = time.perf_counter()
        try:
            yield
        finally:
            self._stats["plan_time_offline_s"] += time.perf_counter() - started

    def _charge(self, started: float, cpu_started: float) -> None:
        stats = self._stats
        stats["plan_time_s"] += time.perf_counter() - started
        stats["plan_cpu_s"] += time.process_time() - cpu_started
        stats["plan_time_online_s"] = stats["plan_time_s"] - stats["plan_time_offline_s"]

    def predict(
        self,
        observation: dict[str, np.ndarray],
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """The action for an observation, SB3-style: returns ``(action, state)``."""
        started = time.perf_counter()
        cpu_started = time.process_time()
        action = self._predict(observation, deterministic)
        self._charge(started, cpu_started)
        # np.clip's semantics (NaN kept for the env to reject: Python's max and min return
        # their first argument when a comparison with NaN fails) on two Python floats,
        # which cost a fraction of numpy's calls on a 2-vector (float32 -> float -> float32
        # is exact)
        x, y = np.asarray(action, dtype=np.float32).reshape(2).tolist()
        action = np.array([min(max(x, -1.0), 1.0), min(max(y, -1.0), 1.0)], dtype=np.float32)
        return action, state

    def stats(self) -> dict[str, Any]:
        """Cumulative episode diagnostics plus the current plan (arrays in cm)."""
        return dict(self._stats)

    # -- to implement --------------------------------------------------------------------
    @abc.abstractmethod
    def _reset(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> None: ...

    @abc.abstractmethod
    def _predict(self, observation: dict[str, np.ndarray], deterministic: bool) -> np.ndarray: ...
