"""One episode of an evaluation (:class:`Job`) and what every plan shares: the seed split
reported on by default and the version of the results folder's layout."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from dpf_gym.evaluation.records import format_value

__all__ = ["DEFAULT_SPLIT", "FORMAT_VERSION", "Job"]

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
    #: ``"sha256:..."`` of the scenario file an env spec plays, as the plan read it (None for
    #: other envs): a process that builds the env checks the file still holds it
    world_digest: str | None = None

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
