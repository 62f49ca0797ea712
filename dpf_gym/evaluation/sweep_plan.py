"""What ``dpf-gym sweep`` runs: every agent on one env id in every cell of the factors'
product, each cell over the same seeds (:class:`SweepPlan`, :func:`make_sweep_plan`)."""

from __future__ import annotations

import itertools
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from dpf_gym.evaluation.errors import EvaluationError
from dpf_gym.evaluation.factors import Cell, check_cell, resolve_factors
from dpf_gym.evaluation.jobs import DEFAULT_SPLIT, FORMAT_VERSION, Job
from dpf_gym.evaluation.naming import cannot_run, resolve_agents, resolve_env_id

__all__ = ["DEFAULT_SWEEP_EPISODES", "SweepPlan", "make_sweep_plan"]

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
    if agents is not None:
        for agent, reason in skipped.items():
            raise EvaluationError(
                f"agent {agent!r} cannot run on {env_id}: {reason}; fix the agent spec, or "
                "leave the agent out of --agents"
            )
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


def _note_to_stderr(line: str) -> None:
    print(line, file=sys.stderr)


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
