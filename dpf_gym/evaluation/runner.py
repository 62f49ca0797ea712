"""Run one agent through one episode and score it."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym

from dpf_gym.agents.reset_info import AGENT_INFO_KEYS, PRIVILEGED_INFO_KEYS, agent_reset_info
from dpf_gym.evaluation.records import EpisodeRecord

__all__ = [
    "AGENT_INFO_KEYS",
    "PRIVILEGED_INFO_KEYS",
    "agent_reset_info",
    "episode_env_kwargs",
    "is_privileged",
    "run_episode",
]

#: called after every step with (env, agent, observation, info); e.g. to render frames
StepCallback = Callable[[gym.Env, Any, dict, dict], None]


def is_privileged(agent_name: str) -> bool:
    """Whether an agent name or spec names a privileged agent (``privileged = True``)."""
    from dpf_gym.agents import AGENTS, agent_base_name

    cls = AGENTS.get(agent_base_name(agent_name))
    return bool(getattr(cls, "privileged", False))


def episode_env_kwargs(agent_name: str, env_kwargs: dict[str, Any] | None = None) -> dict:
    """``gym.make`` overrides for an episode of ``agent_name``: the privileged channel is
    turned on for privileged agents only."""
    kwargs = dict(env_kwargs or {})
    if is_privileged(agent_name):
        kwargs["privileged_info"] = True
    return kwargs


def run_episode(
    env_id: str,
    agent_name: str,
    seed: int,
    env_kwargs: dict[str, Any] | None = None,
    agent_params: dict[str, Any] | None = None,
    on_step: StepCallback | None = None,
    env: gym.Env | None = None,
) -> EpisodeRecord:
    """Play one episode of ``agent_name`` on ``env_id`` with ``seed`` and score it.

    The agent is built from the env's spaces alone and sees the observations and, at reset,
    only ``map_prior`` and ``robot`` of the reset info. Planning time is the wall-clock time
    spent inside the agent's ``reset`` and ``predict``, measured here, apart from the env's
    time. The episode ends when the env says so: termination (success or collision) or
    truncation (``stuck`` when the env's stuck rule fired, else ``timeout``); agents never
    end episodes.

    Args:
        env_id: a registered id, e.g. ``"dpf_gym/Static300x150-v0"``, or an env spec
            (``"dpf_gym/Random-v0:n_moving=6"``, :mod:`dpf_gym.evaluation.env_specs`): the
            env is made with the spec's options, and the record's ``env_id`` holds it as
            given.
        agent_name: a key of :data:`dpf_gym.agents.AGENTS` or an agent spec
            (``"dpf:switching=false"``); the record's ``agent`` column holds it as given.
        seed: the env's reset seed.
        env_kwargs: overrides for ``gym.make`` (added to, and overriding, the spec's).
        agent_params: parameters for :func:`dpf_gym.agents.make_agent` (added to the spec's).
        on_step: optional callback after each step (rendering, tracing).
        env: an already made env to reuse (made from ``env_id``, with its options). For a privileged
            agent (``privileged = True``, the oracle) it must have the privileged channel on
            (``privileged_info=True``); if it has not, a privileged env is made instead.

    A privileged agent's episode runs on an env made with ``privileged_info=True`` and its
    reset gets ``future_bodies`` too; no other agent's does.
    """
    from dpf_gym.agents import make_agent

    privileged = is_privileged(agent_name)
    if privileged and env is not None and not env.unwrapped.config.episode.privileged_info:
        env = None
    own_env = env is None
    if env is None:
        from dpf_gym.evaluation.env_specs import make_env

        env = make_env(env_id, **episode_env_kwargs(agent_name, env_kwargs))
    try:
        agent = make_agent(
            agent_name, env.observation_space, env.action_space, **(agent_params or {})
        )
        terminated, info, shortest, plan_time = _play(env, agent, seed, on_step)
        return _record(
            agent_name, env_id, seed, agent.stats(), terminated, info, shortest, plan_time
        )
    finally:
        if own_env:
            env.close()


def _play(
    env: gym.Env, agent: Any, seed: int, on_step: StepCallback | None
) -> tuple[bool, dict[str, Any], float, float]:
    """Reset and step until the env ends the episode, timing the agent's ``reset`` and
    ``predict``: (terminated, the last info, the static shortest path at reset in cm, the
    planning wall time in s)."""
    observation, info = env.reset(seed=seed)
    plan_time = 0.0
    started = time.perf_counter()
    agent.reset(observation, agent_reset_info(info, agent))
    plan_time += time.perf_counter() - started
    shortest = float(info["metrics"]["shortest_length_cm"])
    if on_step is not None:
        on_step(env, agent, observation, info)
    while True:
        started = time.perf_counter()
        action, _ = agent.predict(observation, deterministic=True)
        plan_time += time.perf_counter() - started
        observation, _reward, terminated, truncated, info = env.step(action)
        if on_step is not None:
            on_step(env, agent, observation, info)
        if terminated or truncated:
            break
    return terminated, info, shortest, plan_time


def _record(
    agent_name: str,
    env_id: str,
    seed: int,
    stats: dict[str, Any],
    terminated: bool,
    info: dict[str, Any],
    shortest: float,
    plan_time: float,
) -> EpisodeRecord:
    """The episode's record from the env's last info and the agent's stats."""
    metrics = info["metrics"]
    outcome = metrics["outcome"]
    if not terminated and outcome != "stuck":
        outcome = "timeout"
    return EpisodeRecord(
        agent=agent_name,
        env_id=env_id,
        seed=int(seed),
        outcome=outcome,
        path_length_cm=float(metrics["path_length_cm"]),
        shortest_length_cm=shortest,
        travel_time_s=float(metrics["travel_time_s"]),
        plan_time_s=float(plan_time),
        plan_time_offline_s=float(stats.get("plan_time_offline_s", 0.0)),
        plan_time_online_s=float(plan_time - stats.get("plan_time_offline_s", 0.0)),
        plan_cpu_s=float(stats.get("plan_cpu_s", 0.0)),
        nodes_expanded=int(stats.get("nodes_expanded", 0)),
        switches=int(stats.get("switches", 0)),
        switches_link=int(stats.get("switches_link", 0)),
        replans=int(stats.get("replans", 0)),
        collisions=int(metrics["collisions"]),
        min_clearance_cm=float(metrics["min_clearance_cm"]),
        mean_clearance_cm=float(metrics["mean_clearance_cm"]),
        smoothness=float(metrics["smoothness"]),
        steps=int(metrics["steps"]),
        **_oracle_fields(stats, outcome, float(metrics["travel_time_s"])),
    )


def _oracle_fields(stats: dict[str, Any], outcome: str, travel_time_s: float) -> dict[str, Any]:
    """The oracle's own record carries its solvability and (on success) travel time; other
    agents get theirs joined later (:mod:`dpf_gym.evaluation.oracle_join`)."""
    if "oracle_solvable" not in stats:
        return {}
    return {
        "oracle_solvable": bool(stats["oracle_solvable"]),
        "oracle_travel_time_s": travel_time_s if outcome == "success" else None,
    }
