"""Agents behind one interface (:class:`~dpf_gym.agents.base.Agent`), by name in :data:`AGENTS`.

``make_agent(name, observation_space, action_space, **params)`` builds one from the spaces
and its parameters only (never the env). Registered names:

* ``"astar"``, ``"dijkstra"``: plan once on the static map, then track (paper baselines);
* ``"pf"``: plain potential field (Khatib), stalls in local minima and reports ``stuck``;
* ``"dpf"``: Dynamic D-PF, the paper's method (candidate paths, path-net, eq. 6 selection,
  switching on perceived moving bodies);
* ``"dstar_lite"``: D* Lite (Koenig & Likhachev 2002), perceived bodies stamped into the
  grid and repaired incrementally;
* ``"orca"``: global A* plus ORCA (van den Berg et al. 2011) against the perceived bodies
  and the static blocks (needs the ``baselines`` extra: ``pip install dpf_gym[baselines]``);
* ``"dwa"``: the Dynamic Window Approach (Fox, Burgard & Thrun 1997) on the A* cost-to-go;
* ``"dpf_plus"``: the improved variant (every departure a named parameter, measured on the
  tune split);
* ``"oracle"``: SIPP on the bodies' true future (privileged: the yardstick, not a competitor);
* ``"rl"``: a trained stable-baselines3 policy, registered by :mod:`dpf_gym.rl` (which
  sits above the agents: importing it adds the name; the evaluation layer and the CLI do).

A *spec* names an agent with parameters, ``NAME`` or ``NAME:KEY=VALUE[:KEY=VALUE...]``
(``"dpf:switching=false"``, ``"astar:replan=on_block:safety_filter=true"``,
``"dpf_plus:orca.time_horizon_s=4"`` for a field of a nested group):
:func:`parse_agent_spec` reads one, :func:`make_agent` accepts one in place of a name.
Values are read as booleans (``true``/``false``), ``none``, integers, floats, or else strings.
"""

from __future__ import annotations

from typing import Any

from gymnasium import spaces

from dpf_gym.agents.astar_agent import AStarAgent, DijkstraAgent
from dpf_gym.agents.base import STAT_KEYS, Agent, AgentParams, build_params
from dpf_gym.agents.dpf import DynamicDPFAgent, DynamicDPFPlusAgent
from dpf_gym.agents.dstar_lite_agent import DStarLiteAgent
from dpf_gym.agents.dwa_agent import DWAAgent
from dpf_gym.agents.oracle_agent import OracleAgent
from dpf_gym.agents.orca_agent import ORCAAgent
from dpf_gym.agents.pf_agent import PotentialFieldAgent
from dpf_gym.envs.specs import spec_scalar

__all__ = [
    "AGENTS",
    "Agent",
    "AgentParams",
    "AgentSpecError",
    "STAT_KEYS",
    "agent_base_name",
    "spec_scalar",
    "make_agent",
    "parse_agent_spec",
    "register_agent",
]

#: agent name -> class (every agent module ships with the package; an optional library, such
#: as navground for ``orca`` or torch for ``rl``, is imported only when an agent is built);
#: layers above add theirs with :func:`register_agent`
AGENTS: dict[str, type[Agent]] = {
    "astar": AStarAgent,
    "dijkstra": DijkstraAgent,
    "pf": PotentialFieldAgent,
    "dpf": DynamicDPFAgent,
    "dpf_plus": DynamicDPFPlusAgent,
    "dstar_lite": DStarLiteAgent,
    "orca": ORCAAgent,
    "dwa": DWAAgent,
    "oracle": OracleAgent,
}


class AgentSpecError(ValueError):
    """An agent spec that cannot be read: unknown agent, malformed ``KEY=VALUE``, a parameter
    the agent does not have, or a value its ``Params`` refuses."""


#: agents registered by a package above this one: name -> the module whose import adds it
_REGISTERED_BY: dict[str, str] = {"rl": "dpf_gym.rl"}


def register_agent(name: str, cls: type[Agent]) -> None:
    """Add ``cls`` to :data:`AGENTS` under ``name`` (idempotent for the same class).

    Raises:
        ValueError: ``name`` is empty or holds ``:`` (a spec separator), ``cls`` is not an
            :class:`~dpf_gym.agents.base.Agent` subclass, or another class holds ``name``.
    """
    if not isinstance(name, str) or not name or ":" in name:
        raise ValueError(f"an agent name must be a non-empty string without ':', got {name!r}")
    if not (isinstance(cls, type) and issubclass(cls, Agent)):
        raise ValueError(f"register_agent({name!r}, {cls!r}): not an Agent subclass")
    if AGENTS.get(name, cls) is not cls:
        raise ValueError(
            f"agent name {name!r} is taken by {AGENTS[name].__qualname__}; choose another name"
        )
    AGENTS[name] = cls


def _unknown_agent(name: str, where: str = "") -> AgentSpecError:
    """The error for a name not in :data:`AGENTS` (``where``: the spec it was read from),
    saying which import registers it where one does."""
    module = _REGISTERED_BY.get(name)
    hint = f" (`import {module}` registers it)" if module else ""
    return AgentSpecError(f"unknown agent {name!r}{where}{hint}; valid agents: {sorted(AGENTS)}")


def parse_agent_spec(spec: str) -> tuple[str, dict[str, Any]]:
    """``"NAME:KEY=VALUE:..."`` -> ``(NAME, {KEY: VALUE, ...})``, checked against the agent.

    The agent must be registered and every key a field of its ``Params``, or ``GROUP.FIELD``
    for a field of a nested group (``"dpf_plus:orca.time_horizon_s=4"``); the parameters are
    validated by building its ``Params`` (so a bad value fails here, not mid-run).

    Raises:
        AgentSpecError: what is wrong, with the valid names.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise AgentSpecError(f"an agent spec must be a non-empty string, got {spec!r}")
    name, *pairs = [part.strip() for part in spec.strip().split(":")]
    if name not in AGENTS:
        raise _unknown_agent(name, f" in {spec!r}")
    params: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        key = key.strip()
        if not sep or not key:
            raise AgentSpecError(
                f"agent spec {spec!r}: {pair!r} is not KEY=VALUE (write NAME:KEY=VALUE:KEY=VALUE)"
            )
        if key in params:
            raise AgentSpecError(f"agent spec {spec!r} sets {key!r} twice")
        params[key] = spec_scalar(value)
    try:
        build_params(AGENTS[name].Params, params, owner=f"agent {name!r}")
    except (TypeError, ValueError) as error:
        raise AgentSpecError(f"agent spec {spec!r}: {error}") from None
    return name, params


def agent_base_name(spec: str) -> str:
    """The registered name a spec starts with (``"dpf:switching=false"`` -> ``"dpf"``)."""
    return spec.split(":", 1)[0].strip()


def make_agent(
    name: str, observation_space: spaces.Space, action_space: spaces.Space, **params: Any
) -> Agent:
    """Build the agent ``name`` (a registered name or a spec) from the env's spaces and its
    parameters; ``params`` are added to (and override) those of the spec.

    Raises:
        ValueError: ``name`` is not registered (the message lists the valid names), or the
            spec is malformed (:class:`AgentSpecError`).
        TypeError: a parameter name is unknown to the agent (the message lists the valid ones).
    """
    if ":" in name:
        name, spec_params = parse_agent_spec(name)
        params = {**spec_params, **params}
    try:
        cls = AGENTS[name]
    except KeyError:
        raise _unknown_agent(name) from None
    return cls(observation_space, action_space, **params)
