"""``EpisodeGuard``: refuse ``step()`` after an episode ended, until ``reset()``.

Gymnasium's ``TimeLimit`` lets a caller step past truncation, and the env cannot see the
wrapper's count; this wrapper sits outside it (every registered id gets it through
``additional_wrappers``), so stepping a finished episode raises instead of silently
continuing (paying rewards again, flipping ``terminated`` back to False).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

__all__ = ["EpisodeGuard"]


class EpisodeGuard(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Raise ``RuntimeError`` on ``step()`` after ``terminated`` or ``truncated``."""

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)
        self._ended: str | None = None

    def reset(self, **kwargs: Any):
        self._ended = None
        return self.env.reset(**kwargs)

    def step(self, action):
        if self._ended is not None:
            raise RuntimeError(
                f"the episode is over ({self._ended}); call reset() before step() again"
            )
        observation, reward, terminated, truncated, info = self.env.step(action)
        if terminated or truncated:
            self._ended = "terminated" if terminated else "truncated by the time limit"
        return observation, reward, terminated, truncated, info
