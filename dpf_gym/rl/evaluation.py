"""Seeded evaluation of a policy on the raw env, exactly as an agent plays it.

Every episode runs on ``gym.make(env_id, **env_kwargs)`` without the training wrappers:
the policy receives the raw Dict observation and encodes it itself, as
:class:`dpf_gym.rl.agent.RLAgent` does. No stable-baselines3 import here.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["EvalResult", "evaluate_on_seeds", "evaluate_over_envs", "merge_results"]

#: one raw observation -> one action
ActFn = Callable[[Mapping[str, np.ndarray]], np.ndarray]


@dataclasses.dataclass(frozen=True)
class EvalResult:
    """Outcome of a seeded evaluation.

    Attributes:
        seeds: the reset seeds, one episode each.
        success_rate: fraction of episodes with outcome ``success``.
        mean_return: mean undiscounted env reward per episode.
        mean_steps: mean episode length in steps.
        outcomes: outcome -> episode count (``success``, ``collision``, ``timeout``).
        returns: per-episode returns.
    """

    seeds: tuple[int, ...]
    success_rate: float
    mean_return: float
    mean_steps: float
    outcomes: dict[str, int]
    returns: tuple[float, ...]

    def summary(self) -> dict[str, Any]:
        """JSON-friendly summary (no per-episode lists except outcomes)."""
        return {
            "episodes": len(self.seeds),
            "first_seed": self.seeds[0] if self.seeds else None,
            "success_rate": self.success_rate,
            "mean_return": self.mean_return,
            "mean_steps": self.mean_steps,
            "outcomes": dict(self.outcomes),
        }


def evaluate_on_seeds(
    act: ActFn,
    env_id: str,
    seeds: Sequence[int],
    env_kwargs: Mapping[str, Any] | None = None,
    env: gym.Env | None = None,
    on_reset: Callable[[Mapping[str, Any]], None] | None = None,
) -> EvalResult:
    """Play one episode per seed and count outcomes.

    Args:
        act: maps a raw observation to an action.
        env_id: registered id or env spec (:mod:`dpf_gym.envs.specs`).
        seeds: reset seeds, one episode each.
        env_kwargs: ``gym.make`` overrides.
        env: an already made env of ``env_id`` to reuse (not closed here).
        on_reset: called with each episode's reset info before the first action (a version-3
            encoder reads its map prior there).
    """
    from dpf_gym.envs.specs import make_env

    own = env is None
    if env is None:
        env = make_env(env_id, **dict(env_kwargs or {}))
    outcomes: Counter[str] = Counter()
    returns: list[float] = []
    steps: list[int] = []
    try:
        for seed in seeds:
            observation, reset_info = env.reset(seed=int(seed))
            if on_reset is not None:
                on_reset(reset_info)
            total = 0.0
            n = 0
            while True:
                observation, reward, terminated, truncated, info = env.step(act(observation))
                total += float(reward)
                n += 1
                if terminated or truncated:
                    outcome = info["metrics"]["outcome"] if terminated else "timeout"
                    break
            outcomes[outcome] += 1
            returns.append(total)
            steps.append(n)
    finally:
        if own:
            env.close()
    count = max(len(returns), 1)
    return EvalResult(
        seeds=tuple(int(s) for s in seeds),
        success_rate=outcomes["success"] / count,
        mean_return=float(np.mean(returns)) if returns else 0.0,
        mean_steps=float(np.mean(steps)) if steps else 0.0,
        outcomes=dict(sorted(outcomes.items())),
        returns=tuple(returns),
    )


def merge_results(results: Sequence[EvalResult]) -> EvalResult:
    """One result over the episodes of several (seeds in the order given)."""
    seeds = tuple(seed for result in results for seed in result.seeds)
    returns = tuple(value for result in results for value in result.returns)
    outcomes: Counter[str] = Counter()
    steps = 0.0
    for result in results:
        outcomes.update(result.outcomes)
        steps += result.mean_steps * len(result.seeds)
    count = max(len(seeds), 1)
    return EvalResult(
        seeds=seeds,
        success_rate=outcomes["success"] / count,
        mean_return=float(np.mean(returns)) if returns else 0.0,
        mean_steps=steps / count,
        outcomes=dict(sorted(outcomes.items())),
        returns=returns,
    )


def evaluate_over_envs(
    act: ActFn,
    env_ids: Sequence[str],
    seeds: Sequence[int],
    env_kwargs: Mapping[str, Any] | None = None,
    envs: Mapping[str, gym.Env] | None = None,
    on_reset: Callable[[Mapping[str, Any]], None] | None = None,
) -> tuple[EvalResult, dict[str, EvalResult]]:
    """Seed ``i`` plays on ``env_ids[i % n]``: the merged result and the result per id."""
    per_env: dict[str, EvalResult] = {}
    for index, env_id in enumerate(env_ids):
        own_seeds = list(seeds)[index :: len(env_ids)]
        if own_seeds:
            per_env[env_id] = evaluate_on_seeds(
                act,
                env_id,
                own_seeds,
                env_kwargs=env_kwargs,
                env=None if envs is None else envs.get(env_id),
                on_reset=on_reset,
            )
    return merge_results(list(per_env.values())), per_env
