"""A trained actor in numpy: what imitation's workers and an ensemble's members act with."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["NumpyActor"]


class NumpyActor:
    """The deterministic action of an SB3 ``MlpPolicy`` (tanh layers, then the action layer,
    clipped to [-1, 1] as ``predict`` clips it), in numpy: what the pool's workers drive with,
    without torch in every worker."""

    def __init__(self, layers: Sequence[tuple[np.ndarray, np.ndarray]]) -> None:
        self.layers = [(np.asarray(w, np.float32), np.asarray(b, np.float32)) for w, b in layers]

    @classmethod
    def from_policy(cls, policy: Any) -> NumpyActor:
        """Copy the actor of an SB3 ``ActorCriticPolicy`` with an ``MlpExtractor``."""
        linear = [m for m in policy.mlp_extractor.policy_net if hasattr(m, "weight")]
        linear.append(policy.action_net)
        return cls(
            [(m.weight.detach().cpu().numpy(), m.bias.detach().cpu().numpy()) for m in linear]
        )

    def __call__(self, x: np.ndarray) -> np.ndarray:
        h = np.asarray(x, np.float32)
        for w, b in self.layers[:-1]:
            h = np.tanh(h @ w.T + b)
        w, b = self.layers[-1]
        return np.clip(h @ w.T + b, -1.0, 1.0).astype(np.float32)
