"""The names an evaluation takes and shows: env ids and env specs, agent specs, which agent
can run on which env, the order agents appear in tables and figures, and their labels.

Every name is checked here before any episode runs; an unknown one raises
:class:`~dpf_gym.evaluation.errors.CompareError` with the list of valid names.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence
from typing import Any

from dpf_gym.evaluation.errors import CompareError

__all__ = [
    "AGENT_ORDER",
    "agent_label",
    "agent_params_for",
    "cannot_run",
    "has_moving_bodies",
    "order_agents",
    "policy_ran",
    "registered_agents",
    "resolve_agents",
    "resolve_env_id",
    "resolve_env_spec",
    "valid_env_ids",
]

#: the order agents appear in tables and figures (agents not listed follow, in registry order)
AGENT_ORDER: tuple[str, ...] = (
    "dpf",
    "dpf_plus",
    "orca",
    "dwa",
    "dstar_lite",
    "astar",
    "dijkstra",
    "pf",
    "rl",
    "oracle",
)


def valid_env_ids() -> list[str]:
    """dpf_gym's preset and random ids: what a sweep takes (a comparison takes env specs of
    these and of ``Scenario-v0``, :mod:`dpf_gym.evaluation.env_specs`)."""
    from dpf_gym.envs.ids import ENV_IDS

    return list(ENV_IDS)


def resolve_env_id(name: str) -> str:
    """``name`` as a full env id (``dpf_gym/`` may be left out); CompareError if unknown."""
    from dpf_gym.envs.ids import SCENARIO_ENV_ID

    valid = valid_env_ids()
    for candidate in (name, f"dpf_gym/{name}"):
        if candidate in valid:
            return candidate
    if SCENARIO_ENV_ID in (name, f"dpf_gym/{name}"):
        raise CompareError(
            f"{name} needs its world file: dpf-gym compare takes it as "
            f"{name}:scenario=FILE.yaml (a YAML scenario file, or a bundled scenario's name such "
            "as dynamic_600x600); dpf-gym sweep runs the preset and Random-v0 ids"
        )
    raise CompareError(f"unknown env id {name!r}; valid env ids: {', '.join(valid)}")


def resolve_env_spec(name: str) -> str:
    """An env id or env spec (``ID:KEY=VALUE...``) as its canonical name, checked by building
    the env with its options (:func:`dpf_gym.evaluation.env_specs.parse_env_spec`); a plain
    id gives its full id, as :func:`resolve_env_id`.

    Raises:
        CompareError: an unknown id; :class:`~dpf_gym.evaluation.env_specs.EnvSpecError`
            (a CompareError) for a malformed spec or an option the env refuses.
    """
    if ":" not in name:
        return resolve_env_id(name.strip())
    from dpf_gym.evaluation.env_specs import canonical_env_spec

    return canonical_env_spec(name)


def registered_agents() -> list[str]:
    """The agent names of :data:`dpf_gym.agents.AGENTS`, in :data:`AGENT_ORDER`."""
    from dpf_gym.agents import AGENTS

    known = [name for name in AGENT_ORDER if name in AGENTS]
    return known + [name for name in AGENTS if name not in known]


def resolve_agents(names: Iterable[str] | None) -> tuple[str, ...]:
    """The requested agent specs (all registered agents for None); CompareError if one is
    unknown or malformed (see :func:`dpf_gym.agents.parse_agent_spec`)."""
    from dpf_gym.agents import AgentSpecError, parse_agent_spec

    valid = registered_agents()
    if names is None:
        if not valid:
            raise CompareError("no agents are registered in dpf_gym.agents.AGENTS")
        return tuple(valid)
    requested: list[str] = []
    for name in names:
        name = ":".join(part.strip() for part in name.strip().split(":"))
        if not name:
            continue
        base = name.split(":", 1)[0]
        if base not in valid:
            raise CompareError(
                f"unknown agent {base!r}; valid agents: {', '.join(valid) or '(none registered)'}"
            )
        try:
            parse_agent_spec(name)
        except AgentSpecError as error:
            raise CompareError(str(error)) from None
        if name not in requested:
            requested.append(name)
    if not requested:
        raise CompareError(f"no agents given; valid agents: {', '.join(valid)}")
    return tuple(requested)


def agent_params_for(agent: str, env_id: str) -> dict[str, Any]:
    """Parameters an agent spec needs for an env: ``env_id`` for an agent whose ``Params``
    has that field (a learned policy is trained per env id) and that its spec does not set,
    none otherwise. An env spec with options is passed whole: no specialised policy is
    shipped for it (its world is not the id's own), so ``rl`` plays the general policy
    (:func:`dpf_gym.rl.policy.shipped_policy_path`)."""
    from dpf_gym.agents import AGENTS, agent_base_name

    if ":" in agent and "env_id=" in agent:
        return {}
    agent = agent_base_name(agent)
    params_cls = getattr(AGENTS[agent], "Params", None)
    if params_cls is not None and dataclasses.is_dataclass(params_cls):
        if "env_id" in {f.name for f in dataclasses.fields(params_cls)}:
            return {"env_id": env_id}
    elif agent == "rl":
        return {"env_id": env_id}
    return {}


def policy_ran(agent: str, env_id: str) -> str | None:
    """For a learned agent (``rl``), the policy it plays on ``env_id`` as one line
    (:func:`dpf_gym.rl.policy.describe_policy`: the specialised policy of that id, else the
    general one, or its spec's ``model_path``), and the local layer it plays through (the
    shared safety filter, given or recorded by the policy, or the ORCA layer); None for any
    other agent."""
    from dpf_gym.agents import agent_base_name, parse_agent_spec

    if agent_base_name(agent) != "rl":
        return None
    from dpf_gym.rl.agent import RLParams
    from dpf_gym.rl.policy import describe_policy, recorded_local_layer

    _, params = parse_agent_spec(agent)
    rl_params = RLParams(**{"env_id": env_id, **params})
    model_path = rl_params.model_file()
    description = describe_policy(model_path)
    if rl_params.uses_safety_filter(recorded_local_layer(model_path)):
        return f"{description}, through the shared safety filter"
    if rl_params.orca_layer:
        return f"{description}, through the ORCA layer"
    return description


def has_moving_bodies(env_id: str) -> bool:
    """Whether an env id or spec has moving bodies (where the ablations mean something)."""
    from dpf_gym.evaluation.env_specs import make_env

    env = make_env(env_id)
    try:
        world = env.unwrapped.config.world
        return bool(world.moving_bodies) or (world.random is not None and world.random.n_moving > 0)
    finally:
        env.close()


def cannot_run(agent: str, env_id: str) -> str | None:
    """None if ``agent`` can be built for ``env_id``; else why not.

    An agent whose optional library is missing (an ImportError naming its extra, e.g.
    ``orca`` without ``dpf_gym[baselines]``) is skipped with that note, and so is an agent
    that takes the env id (a learned policy) when no policy is shipped for the env or, on an
    env spec, when its policy refuses the spec's world at reset. Any
    other agent that fails to build is a bug, and the error propagates.
    """
    from dpf_gym.agents import make_agent
    from dpf_gym.evaluation.env_specs import make_env

    env = make_env(env_id)
    try:
        params = agent_params_for(agent, env_id)
        try:
            instance = make_agent(agent, env.observation_space, env.action_space, **params)
            if "env_id" in params and ":" in env_id:
                # a policy of the spec's id may refuse the spec's world, at reset: say so now
                from dpf_gym.agents.reset_info import agent_reset_info

                observation, info = env.reset(seed=0)
                instance.reset(observation, agent_reset_info(info, instance))
        except ImportError as error:  # an optional extra is not installed
            return str(error)
        except Exception as error:  # noqa: BLE001 - a missing policy may raise anything
            if "env_id" not in params:
                raise
            return f"{type(error).__name__}: {error}"
    finally:
        env.close()
    return None


def order_agents(agents: Sequence[str]) -> list[str]:
    """Agent specs in :data:`AGENT_ORDER` of their base name, each base's plain name before
    its variants, otherwise in the given order."""

    def key(item: tuple[int, str]) -> tuple[int, bool, int]:
        index, agent = item
        base = agent.split(":", 1)[0]
        rank = AGENT_ORDER.index(base) if base in AGENT_ORDER else len(AGENT_ORDER)
        return (rank, ":" in agent, index)

    return [agent for _, agent in sorted(enumerate(agents), key=key)]


def agent_label(agent: str) -> str:
    """An agent spec as tables show it: privileged agents marked ``"(privileged)"``."""
    from dpf_gym.evaluation.runner import is_privileged

    try:
        privileged = is_privileged(agent)
    except Exception:  # noqa: BLE001 - an unregistered name in an old records file
        privileged = False
    return f"{agent} (privileged)" if privileged else agent
