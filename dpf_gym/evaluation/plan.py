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

import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from dpf_gym.evaluation.errors import CompareError
from dpf_gym.evaluation.jobs import DEFAULT_SPLIT, FORMAT_VERSION, Job
from dpf_gym.evaluation.naming import (
    AGENT_ORDER,
    agent_label,
    agent_params_for,
    cannot_run,
    has_moving_bodies,
    order_agents,
    policy_ran,
    registered_agents,
    resolve_agents,
    resolve_env_id,
    resolve_env_spec,
    valid_env_ids,
)
from dpf_gym.evaluation.sweep_plan import DEFAULT_SWEEP_EPISODES, SweepPlan, make_sweep_plan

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
    "check_runnable",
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
#: variants the default comparison adds on envs with moving bodies: what each part of D-PF
#: is worth, and A* given the same replanning and local layer
ABLATIONS: tuple[str, ...] = (
    "dpf:switching=false",
    "dpf:safety_filter=false",
    "dpf:replan=false",
    "astar:replan=on_block:safety_filter=true",
)


@dataclass(frozen=True)
class ComparePlan:
    """What a comparison runs: env ids, agents per env, episodes per env, seeds.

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
            Job(env_id, agent, seed, world_digest=self.world_files.get(env_id))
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
    _check_numbers(episodes, seed, split)
    from dpf_gym.seeds import SPLITS, SplitError, split_seeds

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
    note = note or _note_to_stderr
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
    skip_notes: list[str] = []  # said once the plan is known to run, not before a refusal
    all_agents, agents_by_env, skipped, policies = _agents_by_env(
        resolved_envs, resolved_agents, with_ablations, skip_notes.append
    )
    check_runnable(agents is not None, resolved_agents, agents_by_env, skipped)
    for line in skip_notes:
        note(line)
    return ComparePlan(
        env_ids=tuple(resolved_envs),
        agents=tuple(all_agents),
        episodes=counts,
        seed=int(seed),
        agents_by_env=agents_by_env,
        skipped=skipped,
        split=split,
        policies=policies,
        world_files=_world_files(resolved_envs),
    )


def _world_files(env_ids: Sequence[str]) -> dict[str, str]:
    """``env_id -> "sha256:..."`` of the scenario file each env spec plays (none for others)."""
    return {
        env_id: digest for env_id in env_ids if (digest := scenario_file_digest(env_id)) is not None
    }


def _note_to_stderr(line: str) -> None:
    print(line, file=sys.stderr)


def _check_numbers(episodes: int | None, seed: int, split: str) -> None:
    """CompareError for an episode count below 1, a seed below 0 or an unknown split."""
    if episodes is not None and (
        isinstance(episodes, bool) or int(episodes) != episodes or episodes < 1
    ):
        raise CompareError(f"--episodes must be a whole number >= 1, got {episodes!r}")
    if int(seed) != seed or seed < 0:
        raise CompareError(f"--seed must be a whole number >= 0, got {seed!r}")
    from dpf_gym.seeds import SPLITS

    if split not in SPLITS:
        raise CompareError(f"unknown --split {split!r}; valid splits: {', '.join(SPLITS)}")


def check_runnable(
    named: bool,
    requested: Sequence[str],
    agents_by_env: Mapping[str, Sequence[str]],
    skipped: Mapping[str, Mapping[str, str]],
) -> None:
    """Refuse a plan in which nothing runs, or (``named``: the user listed the agents) in
    which an agent the user named does not run: one that runs on no env, or one whose own
    parameters fail (``rl:policy=nosuch``). The default agent set skips with a note instead.

    Raises:
        CompareError: what cannot run where, and why.
    """
    if not any(agents_by_env.values()):
        raise CompareError("none of the requested agents can run on the requested envs")
    if not named:
        return
    for agent in requested:
        reasons = {env: why[agent] for env, why in skipped.items() if agent in why}
        never = not any(agent in runnable for runnable in agents_by_env.values())
        if reasons and (never or ":" in agent):
            env_id, reason = next(iter(reasons.items()))
            raise CompareError(
                f"agent {agent!r} cannot run on {env_id}: {reason}; fix the agent spec, or "
                "leave the agent out of --agents"
            )


def _agents_by_env(
    env_ids: Sequence[str],
    agents: Sequence[str],
    with_ablations: bool,
    note: Callable[[str], None],
) -> tuple[
    list[str], dict[str, tuple[str, ...]], dict[str, dict[str, str]], dict[str, dict[str, str]]
]:
    """Which agents run on each env (the ablations added on envs with moving bodies), in
    the order they were asked for: every agent met (the requested ones first), the runnable
    ones per env, why the others are skipped (each noted), and the policies learned agents
    play."""
    agents_by_env: dict[str, tuple[str, ...]] = {}
    skipped: dict[str, dict[str, str]] = {}
    policies: dict[str, dict[str, str]] = {}
    all_agents = list(agents)
    for env_id in env_ids:
        runnable = []
        wanted = list(agents)
        if with_ablations and has_moving_bodies(env_id):
            wanted += [a for a in ABLATIONS if a not in wanted and a.split(":")[0] in agents]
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
    return all_agents, agents_by_env, skipped, policies
