"""What an evaluation runs: plans of jobs (agents x env ids x seeds, or x factor cells).

Every name and number is checked here, before any episode runs: env ids and env specs
(:mod:`dpf_gym.evaluation.env_specs`), agent specs, seed split and offset, episode counts,
factors. A plan lists its jobs in the canonical order of
``records.csv`` and the configuration a results folder stores (``config.json``).

* :class:`ComparePlan` / :func:`make_plan`: ``dpf-gym compare``, every agent on every env id
  over the same seeds (the default adds D-PF's :data:`ABLATIONS` on envs with moving bodies).
* :class:`SweepPlan` / :func:`make_sweep_plan`: ``dpf-gym sweep``, every agent on one env id
  in every cell of the factors' product, each cell over the same seeds.
* :data:`AGENT_ORDER` and :func:`order_agents`: the order agents appear in tables and figures.

Fairness: every agent of an env (and of a cell) meets the same seeds (by default the first
ones of the ``test`` split, :mod:`dpf_gym.seeds`), so the same start/goal jitter and the same
moving-body draws.
"""

from __future__ import annotations

import dataclasses
import itertools
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from dpf_gym.evaluation.errors import CompareError, EvaluationError
from dpf_gym.evaluation.factors import Cell, check_cell, resolve_factors
from dpf_gym.evaluation.records import format_value

__all__ = [
    "ABLATIONS",
    "AGENT_ORDER",
    "DEFAULT_EPISODES",
    "DEFAULT_SPLIT",
    "DEFAULT_SWEEP_EPISODES",
    "FORMAT_VERSION",
    "PAPER_EPISODES",
    "ComparePlan",
    "Job",
    "SweepPlan",
    "agent_label",
    "agent_params_for",
    "cannot_run",
    "has_moving_bodies",
    "make_plan",
    "make_sweep_plan",
    "order_agents",
    "registered_agents",
    "resolve_agents",
    "resolve_env_id",
    "resolve_env_spec",
    "valid_env_ids",
]

#: the paper's two experiments: env id -> number of runs (Table I, Table II)
PAPER_EPISODES: dict[str, int] = {
    "dpf_gym/Static300x150-v0": 100,
    "dpf_gym/Dynamic600x600-v0": 50,
}
#: episodes per env id when neither ``--episodes`` nor the paper fixes the number
DEFAULT_EPISODES = 50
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
#: variants the default comparison adds on envs with moving bodies: what each part of D-PF
#: is worth, and A* given the same replanning and local layer
ABLATIONS: tuple[str, ...] = (
    "dpf:switching=false",
    "dpf:safety_filter=false",
    "dpf:replan=false",
    "astar:replan=on_block:safety_filter=true",
)
#: the split compare reports on by default
DEFAULT_SPLIT = "test"

#: version of the layout of config.json and records.csv
FORMAT_VERSION = 2


@dataclass(frozen=True)
class Job:
    """One episode: an agent spec on an env with a seed, in a cell of factor values
    (``()`` in a comparison; see :mod:`dpf_gym.evaluation.factors`).

    ``env_id`` is an env id or the canonical name of an env spec (``ID:KEY=VALUE...``, see
    :mod:`dpf_gym.evaluation.env_specs`): the job carries the env's ``gym.make`` options in
    it (:attr:`env_kwargs`), and every process that runs it rebuilds them from it."""

    env_id: str
    agent: str
    seed: int
    cell: tuple[tuple[str, Any], ...] = ()

    @property
    def key(self) -> tuple[str, str, int]:
        """``(env_id, agent, seed)``, as :attr:`EpisodeRecord.key`."""
        return (self.env_id, self.agent, self.seed)

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """The ``gym.make`` options of :attr:`env_id` (empty for a plain id)."""
        from dpf_gym.evaluation.env_specs import env_kwargs

        return env_kwargs(self.env_id)

    @property
    def extra(self) -> tuple[str, ...]:
        """The cell's values as the factor columns of records.csv hold them."""
        return tuple(format_value(value) for _, value in self.cell)

    @property
    def row_key(self) -> tuple[tuple[str, ...], str, str, int]:
        """What identifies the episode's row in records.csv: factor columns, env, agent, seed."""
        return (self.extra, self.env_id, self.agent, self.seed)


@dataclass(frozen=True)
class ComparePlan:
    """What a sweep runs: env ids, agents per env, episodes per env, seeds.

    ``skipped[env_id][agent]`` says why a requested agent does not run on an env (for
    example an RL agent without a shipped policy for that id).
    """

    env_ids: tuple[str, ...]
    agents: tuple[str, ...]
    episodes: dict[str, int]
    seed: int
    agents_by_env: dict[str, tuple[str, ...]]
    skipped: dict[str, dict[str, str]] = field(default_factory=dict)
    split: str = DEFAULT_SPLIT
    #: ``policies[env_id][agent]``: which trained policy a learned agent plays on an env
    #: (:func:`policy_ran`): a resume must find the same ones, and the report names them
    policies: dict[str, dict[str, str]] = field(default_factory=dict)
    #: ``world_files[env_id]``: the sha256 of the YAML scenario file an env spec plays
    #: (``Scenario-v0:scenario=PATH``): a resume must find the file unchanged
    world_files: dict[str, str] = field(default_factory=dict)

    def seeds(self, env_id: str) -> list[int]:
        """The seeds every agent meets on ``env_id``: ``episodes`` seeds of the split from
        offset ``seed``."""
        from dpf_gym.seeds import split_seeds

        return split_seeds(self.split, self.episodes[env_id], self.seed)

    @property
    def first_seed(self) -> int:
        """The absolute first seed (the one figures replay)."""
        from dpf_gym.seeds import SPLITS

        return SPLITS[self.split].start + self.seed

    def jobs(self) -> list[Job]:
        """Every episode, in the canonical order of ``records.csv`` (env, agent, seed)."""
        return [
            Job(env_id, agent, seed)
            for env_id in self.env_ids
            for agent in self.agents_by_env[env_id]
            for seed in self.seeds(env_id)
        ]

    #: a comparison's records.csv has no factor columns
    extra_fields: tuple[str, ...] = ()

    def config_labels(self) -> dict[str, str]:
        """What each key of :meth:`to_json` is called in a refusal message."""
        return {
            "format": "file format",
            "env_ids": "env ids",
            "agents": "agents",
            "episodes": "episodes per env",
            "split": "seed split",
            "seed": "seed",
            "agents_by_env": "agents that run on each env",
            "policies": "trained policies the learned agents play",
            "world_files": "the scenario files' contents (sha256)",
        }

    def to_json(self) -> dict[str, Any]:
        """The run configuration stored in ``DIR/config.json`` (what a resume must match)."""
        return {
            "format": FORMAT_VERSION,
            "env_ids": list(self.env_ids),
            "agents": list(self.agents),
            "episodes": {env_id: self.episodes[env_id] for env_id in self.env_ids},
            "split": self.split,
            "seed": self.seed,
            "agents_by_env": {env_id: list(self.agents_by_env[env_id]) for env_id in self.env_ids},
            # only when a learned agent runs, so other runs' configurations stay as they were
            **({"policies": self.policies} if self.policies else {}),
            **({"world_files": self.world_files} if self.world_files else {}),
        }


def scenario_file_digest(env_id: str) -> str | None:
    """``"sha256:..."`` of the YAML file an env spec ``Scenario-v0:scenario=...`` plays (a
    path, or a bundled scenario's name); None for any other env."""
    import hashlib
    from pathlib import Path

    from dpf_gym.envs.ids import SCENARIO_ENV_ID
    from dpf_gym.evaluation.env_specs import split_env_spec

    spec = split_env_spec(env_id)
    if spec.env_id != SCENARIO_ENV_ID:
        return None
    from dpf_gym.envs.scenario_env import resolve_scenario

    path = resolve_scenario(spec.kwargs["scenario"]).path
    assert path is not None  # loaded from a file
    return "sha256:" + hashlib.sha256(Path(path).read_bytes()).hexdigest()


# -- names ---------------------------------------------------------------------------------
def valid_env_ids() -> list[str]:
    """dpf_gym's preset and random ids: what a sweep takes (a comparison takes env specs of
    these and of ``Scenario-v0``, :mod:`dpf_gym.evaluation.env_specs`)."""
    from dpf_gym.envs.ids import ENV_IDS

    return list(ENV_IDS)


def resolve_env_id(name: str) -> str:
    """``name`` as a full env id (``dpf_gym/`` may be left out); CompareError if unknown."""
    valid = valid_env_ids()
    for candidate in (name, f"dpf_gym/{name}"):
        if candidate in valid:
            return candidate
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


def make_plan(
    env_ids: Sequence[str] | None = None,
    agents: Sequence[str] | None = None,
    episodes: int | None = None,
    seed: int = 0,
    note: Callable[[str], None] | None = None,
    split: str = DEFAULT_SPLIT,
    ablations: bool | None = None,
) -> ComparePlan:
    """Check every name and number and decide what runs, before any episode runs.

    Args:
        env_ids: env ids or env specs ``ID:KEY=VALUE...`` (``dpf_gym/`` may be left out;
            see :mod:`dpf_gym.evaluation.env_specs`); None for the paper's two. Each is
            named by its canonical name in the plan (and so in the records).
        agents: agent names; None for every registered agent.
        episodes: episodes per env id; None for the paper's numbers (100 on the static map,
            50 on the dynamic one, :data:`DEFAULT_EPISODES` elsewhere, a spec with options
            included).
        seed: offset of the first seed within the split; env ``e`` runs the split's seeds
            ``start + seed .. start + seed + episodes(e) - 1``.
        note: called with a line for each agent skipped on an env, and with the warning
            when the split is not ``test`` (default: print to stderr).
        split: the seed split (:data:`dpf_gym.seeds.SPLITS`), ``test`` by default.
        ablations: add :data:`ABLATIONS` on envs with moving bodies; None (default) adds
            them when ``agents`` is None (the default run).

    Raises:
        CompareError: an unknown env id or agent (the message lists the valid names), an
            env spec the env refuses (:class:`~dpf_gym.evaluation.env_specs.EnvSpecError`),
            an episode count below 1, or a seed below 0.
    """
    if episodes is not None and (
        isinstance(episodes, bool) or int(episodes) != episodes or episodes < 1
    ):
        raise CompareError(f"--episodes must be a whole number >= 1, got {episodes!r}")
    if int(seed) != seed or seed < 0:
        raise CompareError(f"--seed must be a whole number >= 0, got {seed!r}")
    from dpf_gym.seeds import SPLITS, SplitError, split_seeds

    if split not in SPLITS:
        raise CompareError(f"unknown --split {split!r}; valid splits: {', '.join(SPLITS)}")
    resolved_envs: list[str] = []
    for name in env_ids if env_ids else list(PAPER_EPISODES):
        env_id = resolve_env_spec(name)
        if env_id not in resolved_envs:
            resolved_envs.append(env_id)
    with_ablations = agents is None if ablations is None else bool(ablations)
    resolved_agents = resolve_agents(agents)
    counts = {
        env_id: int(episodes)
        if episodes is not None
        else PAPER_EPISODES.get(env_id, DEFAULT_EPISODES)
        for env_id in resolved_envs
    }
    if note is None:

        def note(line: str) -> None:
            print(line, file=sys.stderr)

    for env_id, count in counts.items():
        try:
            split_seeds(split, count, int(seed))
        except SplitError as error:
            raise CompareError(f"{env_id}: {error}; lower --episodes or --seed") from None
    if split != DEFAULT_SPLIT:
        note(
            f"warning: seeds of the {split!r} split ({SPLITS[split].purpose}); report "
            f"numbers on the {DEFAULT_SPLIT!r} split"
        )
    agents_by_env: dict[str, tuple[str, ...]] = {}
    skipped: dict[str, dict[str, str]] = {}
    policies: dict[str, dict[str, str]] = {}
    all_agents = list(resolved_agents)
    for env_id in resolved_envs:
        runnable = []
        wanted = list(resolved_agents)
        if with_ablations and has_moving_bodies(env_id):
            wanted += [
                a for a in ABLATIONS if a not in wanted and a.split(":")[0] in resolved_agents
            ]
        for agent in wanted:
            if agent not in all_agents:
                all_agents.append(agent)
            reason = cannot_run(agent, env_id)
            if reason is None:
                runnable.append(agent)
                policy = policy_ran(agent, env_id)
                if policy is not None:
                    policies.setdefault(env_id, {})[agent] = policy
            else:
                skipped.setdefault(env_id, {})[agent] = reason
                note(f"note: skipping agent {agent!r} on {env_id}: {reason}")
        agents_by_env[env_id] = tuple(runnable)
    world_files = {
        env_id: digest
        for env_id in resolved_envs
        if (digest := scenario_file_digest(env_id)) is not None
    }
    if not any(agents_by_env.values()):
        raise CompareError("none of the requested agents can run on the requested envs")
    return ComparePlan(
        env_ids=tuple(resolved_envs),
        agents=tuple(all_agents),
        episodes=counts,
        seed=int(seed),
        agents_by_env=agents_by_env,
        skipped=skipped,
        split=split,
        policies=policies,
        world_files=world_files,
    )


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
                from dpf_gym.evaluation.runner import agent_reset_info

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


def _note_to_stderr(line: str) -> None:
    print(line, file=sys.stderr)


# -- sweeps ------------------------------------------------------------------------------------
#: episodes per cell of a sweep when none is given
DEFAULT_SWEEP_EPISODES = 20


@dataclass(frozen=True)
class SweepPlan:
    """What a sweep runs: one env id, the factors and their values, agents, seeds.

    Every cell (one value per factor, the product of the factors in their given order)
    runs every agent of :attr:`agents` on the same :meth:`seeds`. ``skipped[agent]`` says
    why a requested agent does not run on the env.
    """

    env_id: str
    factors: tuple[tuple[str, tuple[Any, ...]], ...]
    agents: tuple[str, ...]
    episodes: int
    seed: int = 0
    split: str = DEFAULT_SPLIT
    requested_agents: tuple[str, ...] = ()
    skipped: dict[str, str] = field(default_factory=dict)

    @property
    def factor_names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.factors)

    @property
    def extra_fields(self) -> tuple[str, ...]:
        """The factor columns that lead each row of records.csv."""
        return self.factor_names

    def cells(self) -> list[Cell]:
        """Every cell, the last factor varying fastest."""
        names = self.factor_names
        return [
            tuple(zip(names, values, strict=True))
            for values in itertools.product(*(values for _, values in self.factors))
        ]

    def seeds(self) -> list[int]:
        """The seeds of every cell: ``episodes`` seeds of the split from offset ``seed``."""
        from dpf_gym.seeds import split_seeds

        return split_seeds(self.split, self.episodes, self.seed)

    def jobs(self) -> list[Job]:
        """Every episode in the canonical order of records.csv (cell, agent, seed)."""
        seeds = self.seeds()
        return [
            Job(self.env_id, agent, seed, cell)
            for cell in self.cells()
            for agent in self.agents
            for seed in seeds
        ]

    def config_labels(self) -> dict[str, str]:
        return {
            "format": "file format",
            "kind": "kind of run",
            "env_id": "env id",
            "factors": "factors",
            "agents": "agents",
            "episodes": "episodes per cell",
            "split": "seed split",
            "seed": "seed",
        }

    def to_json(self) -> dict[str, Any]:
        """The run configuration stored in ``DIR/config.json`` (what a resume must match)."""
        return {
            "format": FORMAT_VERSION,
            "kind": "sweep",
            "env_id": self.env_id,
            "factors": {name: [_plain(v) for v in values] for name, values in self.factors},
            "agents": list(self.agents),
            "episodes": self.episodes,
            "split": self.split,
            "seed": self.seed,
        }


def _plain(value: Any) -> Any:
    return [_plain(v) for v in value] if isinstance(value, tuple) else value


def make_sweep_plan(
    env_id: str,
    factors: Mapping[str, Sequence[Any]] | Iterable[tuple[str, Sequence[Any]]],
    agents: Sequence[str] | None = None,
    episodes: int = DEFAULT_SWEEP_EPISODES,
    seed: int = 0,
    split: str = DEFAULT_SPLIT,
    note: Callable[[str], None] | None = None,
) -> SweepPlan:
    """Check the env id, factors, agents and numbers of a sweep before any episode runs.

    Args:
        env_id: the env id (``dpf_gym/`` may be left out).
        factors: ``{name: values}`` or ``[(name, values)]``; values as Python values or as
            text (see :mod:`dpf_gym.evaluation.factors`).
        agents: agent specs; None for every registered agent (no ablations).
        episodes: episodes per cell and agent (the same seeds in every cell).
        seed: offset of the first seed within the split.
        split: the seed split, ``test`` by default.
        note: called with a line per skipped agent and with the non-test warning.

    Raises:
        EvaluationError: an unknown env id, factor or agent (the message lists the valid
            names), a bad value (the message names the factor), a cell the env refuses,
            bad numbers, or no agent that can run.
    """
    note = note or _note_to_stderr
    if ":" in env_id:
        raise EvaluationError(
            f"dpf-gym sweep takes a plain env id, not the env spec {env_id!r}: give the "
            "options as factors with one value each (e.g. --factor n_moving=6)"
        )
    env_id = resolve_env_id(env_id)
    _check_numbers(episodes, seed, split, what="cell")
    from dpf_gym.seeds import SPLITS, SplitError, split_seeds

    try:
        split_seeds(split, int(episodes), int(seed))
    except SplitError as error:
        raise EvaluationError(f"{error}; lower --episodes or --seed") from None
    resolved = resolve_factors(env_id, factors)
    names = [name for name, _ in resolved]
    for values in itertools.product(*(values for _, values in resolved)):
        check_cell(env_id, tuple(zip(names, values, strict=True)))
    requested = resolve_agents(agents)
    if split != DEFAULT_SPLIT:
        note(
            f"warning: seeds of the {split!r} split ({SPLITS[split].purpose}); report "
            f"numbers on the {DEFAULT_SPLIT!r} split"
        )
    runnable: list[str] = []
    skipped: dict[str, str] = {}
    for agent in requested:
        reason = cannot_run(agent, env_id)
        if reason is None:
            runnable.append(agent)
        else:
            skipped[agent] = reason
            note(f"note: skipping agent {agent!r} on {env_id}: {reason}")
    if not runnable:
        raise EvaluationError(f"none of the requested agents can run on {env_id}")
    return SweepPlan(
        env_id=env_id,
        factors=resolved,
        agents=tuple(runnable),
        episodes=int(episodes),
        seed=int(seed),
        split=split,
        requested_agents=requested,
        skipped=skipped,
    )


def _check_numbers(episodes: Any, seed: Any, split: str, what: str) -> None:
    def whole(value: Any, low: int) -> bool:
        return isinstance(value, int) and not isinstance(value, bool) and value >= low

    if not whole(episodes, 1):
        raise EvaluationError(
            f"--episodes must be a whole number >= 1 (per {what}), got {episodes!r}"
        )
    if not whole(seed, 0):
        raise EvaluationError(f"--seed must be a whole number >= 0, got {seed!r}")
    from dpf_gym.seeds import SPLITS

    if split not in SPLITS:
        raise EvaluationError(f"unknown --split {split!r}; valid splits: {', '.join(SPLITS)}")
