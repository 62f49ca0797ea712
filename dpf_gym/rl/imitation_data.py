"""Imitation's labelled steps: the episodes that collect them and the rounds that hold them.

:func:`play_episode` plays one :class:`EpisodeJob` (the expert or the student driving, the
expert labelling every step); :func:`play_episodes` plays a list in a process pool, in order;
:class:`RoundData` holds every round's steps; :func:`save_round_data` and
:func:`load_round_data` keep them in ``data/round_R.npz`` for ``--resume``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dpf_gym.rl.actor import NumpyActor
from dpf_gym.rl.encoder import ObservationEncoder
from dpf_gym.rl.encoder_config import EncoderConfig
from dpf_gym.rl.imitation_config import ImitationConfigError

__all__ = [
    "EpisodeJob",
    "RoundData",
    "load_round_data",
    "play_episode",
    "play_episodes",
    "round_data_path",
    "save_round_data",
    "success_summary",
]


@dataclasses.dataclass(frozen=True)
class EpisodeJob:
    env_id: str
    seed: int
    expert: str | None  # None: no labels (a selection episode)
    actor: NumpyActor | None  # None: the expert drives
    encoder: EncoderConfig
    env_kwargs: Mapping[str, Any]
    safety_filter: bool = False  # the student drives through the shared safety filter


def play_episode(job: EpisodeJob) -> tuple[str, float, np.ndarray, np.ndarray]:
    """One episode: (outcome, return, encoded observations, expert actions)."""
    from dpf_gym.agents import make_agent
    from dpf_gym.agents.base import RobotFacts
    from dpf_gym.agents.reset_info import agent_reset_info
    from dpf_gym.agents.safety import policy_safety_filter
    from dpf_gym.envs.specs import make_env

    env = make_env(job.env_id, **dict(job.env_kwargs))
    try:
        encoder = ObservationEncoder(job.encoder)
        expert = (
            None
            if job.expert is None
            else make_agent(job.expert, env.observation_space, env.action_space)
        )
        observation, info = env.reset(seed=int(job.seed))
        encoder.reset(agent_reset_info(info))
        if expert is not None:
            expert.reset(observation, agent_reset_info(info, expert))
        safety = (  # as rl:safety_filter=true builds it at reset
            policy_safety_filter(info["map_prior"], RobotFacts.from_info(info))
            if job.safety_filter and job.actor is not None
            else None
        )
        features, labels, total = [], [], 0.0
        while True:
            x = encoder.encode(observation)
            if expert is not None:
                label, _ = expert.predict(observation, deterministic=True)
                label = np.asarray(label, np.float32).reshape(2)
                features.append(x)
                labels.append(encoder.encode_label(label))  # version 5: the correction
            action = label if job.actor is None else encoder.decode_action(job.actor(x))
            if safety is not None:
                action = safety.filter_command(observation, action)
            observation, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            if terminated or truncated:
                outcome = info["metrics"]["outcome"] if terminated else "timeout"
                break
    finally:
        env.close()
    return (
        outcome,
        total,
        np.asarray(features, np.float32).reshape(-1, encoder.size),
        np.asarray(labels, np.float32).reshape(-1, 2),
    )


def play_episodes(
    pool: Any, jobs: list[EpisodeJob]
) -> list[tuple[str, float, np.ndarray, np.ndarray]]:
    if pool is None:
        return [play_episode(job) for job in jobs]
    return pool.map(play_episode, jobs, chunksize=1)


def success_summary(results: Sequence[tuple], env_ids: Sequence[str]) -> dict[str, Any]:
    """Per-world and mean success of results whose job ``i`` played ``env_ids[i % n]``."""
    n = len(env_ids)
    per_env = {}
    for k, env_id in enumerate(env_ids):
        outcomes: dict[str, int] = {}
        for result in results[k::n]:
            outcomes[result[0]] = outcomes.get(result[0], 0) + 1
        count = max(sum(outcomes.values()), 1)
        per_env[env_id] = {
            "episodes": sum(outcomes.values()),
            "success_rate": outcomes.get("success", 0) / count,
            "outcomes": dict(sorted(outcomes.items())),
        }
    return {
        "success_rate": float(np.mean([v["success_rate"] for v in per_env.values()])),
        "mean_return": float(np.mean([r[1] for r in results])) if results else 0.0,
        "per_env": per_env,
    }


class RoundData:
    """Every round's labelled steps, held as the rounds' own arrays, never concatenated.

    DAgger fits on all the data after each round. Concatenating it into one array kept a
    second copy of every step for the whole fit (1.6 kB a step: about 15 GB in all at 4.8M
    steps, the likely end of a run on a 24 GB machine), so the fit gathers each minibatch
    from the rounds instead (about 0.4 ms more per minibatch of 512 from 17 rounds). A
    minibatch holds the same rows in the same order as the concatenated array's, so the
    fitted weights are exactly those of the concatenation.
    """

    def __init__(self) -> None:
        self.features: list[np.ndarray] = []
        self.labels: list[np.ndarray] = []
        self._ends = np.zeros(0, dtype=np.int64)  # each round's end in the concatenation
        self._starts = np.zeros(0, dtype=np.int64)

    def append(self, features: np.ndarray, labels: np.ndarray) -> None:
        if len(features) != len(labels):
            raise ValueError(f"{len(features)} feature rows against {len(labels)} label rows")
        self.features.append(np.ascontiguousarray(features, dtype=np.float32))
        self.labels.append(np.ascontiguousarray(labels, dtype=np.float32))
        self._ends = np.cumsum([len(f) for f in self.features], dtype=np.int64)
        self._starts = self._ends - np.array([len(f) for f in self.features], dtype=np.int64)

    def __len__(self) -> int:
        return int(self._ends[-1]) if len(self._ends) else 0

    def rows(self, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(features, labels) of the steps at these positions of the concatenation, in
        this order."""
        index = np.asarray(index, dtype=np.int64)
        rounds = np.searchsorted(self._ends, index, side="right")
        x = np.empty((len(index), self.features[0].shape[1]), dtype=np.float32)
        y = np.empty((len(index), self.labels[0].shape[1]), dtype=np.float32)
        for r in np.unique(rounds):
            rows = rounds == r
            local = index[rows] - self._starts[r]
            x[rows] = self.features[r][local]
            y[rows] = self.labels[r][local]
        return x, y


def round_data_path(out_dir: Path, round_index: int) -> Path:
    return out_dir / "data" / f"round_{round_index}.npz"


def save_round_data(
    out_dir: Path, round_index: int, x: np.ndarray, y: np.ndarray, rng_state: np.ndarray
) -> None:
    """One round's labelled steps and the fitting RNG's state after its fit; written to a
    temporary name first, so an interrupted write never leaves a truncated file in place."""
    path = round_data_path(out_dir, round_index)
    path.parent.mkdir(exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    with partial.open("wb") as handle:
        np.savez(handle, features=x, labels=y, rng_state=rng_state)
    partial.replace(path)


def load_round_data(out_dir: Path, round_index: int) -> tuple[np.ndarray, np.ndarray, Any]:
    path = round_data_path(out_dir, round_index)
    try:
        with np.load(path) as data:
            return data["features"], data["labels"], data["rng_state"]
    except FileNotFoundError:
        raise ImitationConfigError(
            f"--resume: {path} is missing: the run did not save its data (save_data false, "
            "or a run from before --resume); it cannot be continued, start a new one"
        ) from None
    except (OSError, ValueError, KeyError) as error:
        raise ImitationConfigError(
            f"--resume: {path} is corrupt ({error}); the run cannot be continued from round "
            f"{round_index}, start a new one"
        ) from None
