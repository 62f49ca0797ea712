"""Seeded evaluation of a policy on the raw env, exactly as an agent plays it.

Every episode runs on ``gym.make(env_id, **env_kwargs)`` without the training wrappers:
the policy receives the raw Dict observation and encodes it itself, as
:class:`dpf_gym.agents.rl_agent.RLAgent` does. No stable-baselines3 import here.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["EvalResult", "evaluate_on_seeds"]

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
) -> EvalResult:
    """Play one episode per seed and count outcomes.

    Args:
        act: maps a raw observation to an action.
        env_id: registered id.
        seeds: reset seeds, one episode each.
        env_kwargs: ``gym.make`` overrides.
        env: an already made env of ``env_id`` to reuse (not closed here).
    """
    import dpf_gym  # noqa: F401  (registers the ids)

    own = env is None
    if env is None:
        env = gym.make(env_id, **dict(env_kwargs or {}))
    outcomes: Counter[str] = Counter()
    returns: list[float] = []
    steps: list[int] = []
    try:
        for seed in seeds:
            observation, _info = env.reset(seed=int(seed))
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
