"""Training callbacks: seeded evaluation with model selection and the learning curve.

Imports stable-baselines3 at module level: import this module only when training.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from dpf_gym.rl.encoder import ObservationEncoder
from dpf_gym.rl.evaluation import EvalResult, evaluate_over_envs

__all__ = ["SeededEvalCallback"]


class SeededEvalCallback(BaseCallback):
    """Evaluate every ``eval_freq`` timesteps on fixed held-out seeds; keep the best model.

    The evaluation plays the raw env (not the training wrappers), encoding observations with
    the training encoder and acting deterministically: the same path the RL agent takes.
    After each evaluation the learning curve (``curve_path``) is rewritten, the metrics go to
    the SB3 logger (TensorBoard when enabled) and, if the success rate (ties: mean return)
    beats the best so far, the model is saved to ``best_model_path``.

    Args:
        env_id: env to evaluate on, or a sequence of ids (seed ``i`` plays on id ``i % n``).
        env_kwargs: its ``gym.make`` overrides (the training ones).
        encoder: the training observation encoder.
        seeds: evaluation seeds (from the evaluation range, disjoint from training).
        eval_freq: timesteps between evaluations (counted over all vec-env workers).
        best_model_path: where the best model is saved.
        curve_path: learning-curve JSON.
        verbose: 1 prints one line per evaluation.
        previous_curve: evaluations of the run this one continues (``init_from``), kept at
            the head of the curve (marked ``"run": "init"``); never selected from.
    """

    def __init__(
        self,
        env_id: str | Sequence[str],
        env_kwargs: Mapping[str, Any],
        encoder: ObservationEncoder,
        seeds: Sequence[int],
        eval_freq: int,
        best_model_path: Path,
        curve_path: Path,
        verbose: int = 0,
        previous_curve: Sequence[Mapping[str, Any]] = (),
    ) -> None:
        super().__init__(verbose)
        self.env_ids = (env_id,) if isinstance(env_id, str) else tuple(env_id)
        self.env_kwargs = dict(env_kwargs)
        self.encoder = encoder
        self.seeds = tuple(seeds)
        self.eval_freq = int(eval_freq)
        self.best_model_path = Path(best_model_path)
        self.curve_path = Path(curve_path)
        self.curve: list[dict[str, Any]] = [
            {**point, "run": point.get("run", "init")} for point in previous_curve
        ]
        self._first = len(self.curve)
        self.best: dict[str, Any] | None = None
        self._next_eval = 0
        self._started = 0.0
        self._envs: dict[str, Any] | None = None

    def _act(self, observation):
        action, _ = self.model.predict(self.encoder.encode(observation), deterministic=True)
        return action

    def evaluate_now(self) -> EvalResult:
        """Run one evaluation at the current timestep and record it."""
        import gymnasium as gym

        if self._envs is None:
            self._envs = {env_id: gym.make(env_id, **self.env_kwargs) for env_id in self.env_ids}
        result, _ = evaluate_over_envs(
            self._act, self.env_ids, self.seeds, envs=self._envs, on_reset=self.encoder.reset
        )
        record = {
            "timesteps": int(self.num_timesteps),
            "wall_time_s": round(time.perf_counter() - self._started, 2),
            **result.summary(),
        }
        self.curve.append(record)
        self.curve_path.write_text(json.dumps({"evaluations": self.curve}, indent=1) + "\n")
        key = (result.success_rate, result.mean_return)
        if self.best is None or key > (self.best["success_rate"], self.best["mean_return"]):
            self.best = record
            self.model.save(self.best_model_path)
        self.logger.record("eval/success_rate", result.success_rate)
        self.logger.record("eval/mean_return", result.mean_return)
        self.logger.record("eval/mean_steps", result.mean_steps)
        if self.verbose:
            train = ""
            if self.model.ep_success_buffer:
                train = (
                    f"  | train: success {np.mean(self.model.ep_success_buffer):6.1%} "
                    f"return {np.mean([e['r'] for e in self.model.ep_info_buffer]):8.2f} "
                    f"steps {np.mean([e['l'] for e in self.model.ep_info_buffer]):7.1f}"
                )
            print(
                f"[eval] t={self.num_timesteps:>9d}  success {result.success_rate:6.1%}  "
                f"return {result.mean_return:8.2f}  steps {result.mean_steps:7.1f}  "
                f"{result.outcomes}{train}",
                flush=True,
            )
        return result

    def _on_training_start(self) -> None:
        self._started = time.perf_counter()
        self.evaluate_now()
        self._next_eval = self.num_timesteps + self.eval_freq

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next_eval:
            self.evaluate_now()
            self._next_eval = self.num_timesteps + self.eval_freq
        return True

    def _on_training_end(self) -> None:
        if len(self.curve) == self._first or self.curve[-1]["timesteps"] != self.num_timesteps:
            self.evaluate_now()
        if self._envs is not None:
            for env in self._envs.values():
                env.close()
            self._envs = None
