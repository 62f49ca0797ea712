"""Agents behind one interface (:class:`~dpf_gym.agents.base.Agent`), by name in :data:`AGENTS`.

``make_agent(name, observation_space, action_space, **params)`` builds one from the spaces
and its parameters only (never the env). Registered names:

* ``"astar"``, ``"dijkstra"``: plan once on the static map, then track (paper baselines);
* ``"pf"``: plain potential field (Khatib), stalls in local minima and reports ``stuck``;
* ``"dpf"``: Dynamic D-PF, the paper's method (candidate paths, path-net, eq. 6 selection,
  switching on perceived moving bodies);
* ``"rl"``: a trained stable-baselines3 policy, when :mod:`dpf_gym.agents.rl_agent` exists.
"""

from __future__ import annotations

from typing import Any

from gymnasium import spaces

from dpf_gym.agents.astar_agent import AStarAgent, DijkstraAgent
from dpf_gym.agents.base import STAT_KEYS, Agent, AgentParams

__all__ = ["AGENTS", "Agent", "AgentParams", "STAT_KEYS", "make_agent"]

#: agent name -> class
AGENTS: dict[str, type[Agent]] = {
    "astar": AStarAgent,
    "dijkstra": DijkstraAgent,
}

try:
    from dpf_gym.agents.pf_agent import PotentialFieldAgent

    AGENTS["pf"] = PotentialFieldAgent
except ModuleNotFoundError as e:
    if e.name != "dpf_gym.agents.pf_agent":
        raise

try:
    from dpf_gym.agents.dpf_agent import DynamicDPFAgent

    AGENTS["dpf"] = DynamicDPFAgent
except ModuleNotFoundError as e:
    if e.name != "dpf_gym.agents.dpf_agent":
        raise

try:
    from dpf_gym.agents.rl_agent import RLAgent

    AGENTS["rl"] = RLAgent
except ModuleNotFoundError as e:
    if e.name != "dpf_gym.agents.rl_agent":
        raise


def make_agent(
    name: str, observation_space: spaces.Space, action_space: spaces.Space, **params: Any
) -> Agent:
    """Build the agent ``name`` from the env's spaces and its parameters.

    Raises:
        ValueError: ``name`` is not registered (the message lists the valid names).
        TypeError: a parameter name is unknown to the agent (the message lists the valid ones).
    """
    try:
        cls = AGENTS[name]
    except KeyError:
        raise ValueError(f"unknown agent {name!r}; valid agents: {sorted(AGENTS)}") from None
    return cls(observation_space, action_space, **params)
