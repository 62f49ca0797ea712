"""Reward terms of a step and the env-side stuck rule (see :class:`~dpf_gym.config.
RewardConfig` and :class:`~dpf_gym.config.EpisodeConfig`)."""

from __future__ import annotations

from dpf_gym.config import RewardConfig

__all__ = ["StuckRule", "reward_terms"]


def reward_terms(
    reward: RewardConfig,
    last_cost_cm: float,
    cost_to_go_cm: float,
    reached: bool,
    new_events: int,
    time_term: float,
) -> dict[str, float]:
    """``info["reward_terms"]`` of a step: progress along the static cost-to-go, the goal
    bonus, the collision penalty per new contact event, and the time term."""
    progress = float((last_cost_cm - cost_to_go_cm) * reward.progress_per_cm)
    return {
        "progress": progress,
        "goal": reward.goal_bonus if reached else 0.0,
        "collision": -reward.collision_penalty * new_events,
        "time": time_term,
    }


class StuckRule:
    """Stuck when the best static cost-to-go reached so far has not fallen by
    ``progress_cm`` over the last ``window_steps`` steps (``window_steps=0``: never).

    The best value, not the current one, is compared, so a detour that first climbs the
    cost-to-go counts as not progressing only for as long as it stays above the best point.
    """

    def __init__(self, window_steps: int, progress_cm: float, start_cost_cm: float) -> None:
        self.window_steps = window_steps
        self.progress_cm = progress_cm
        #: the best cost-to-go after each step (index = step; 0: at reset)
        self.best_costs = [start_cost_cm]

    def update(self, cost_to_go_cm: float) -> bool:
        """Record one step's cost-to-go; whether the robot is stuck after it."""
        best_costs = self.best_costs
        best = best_costs[-1]
        best_costs.append(cost_to_go_cm if cost_to_go_cm < best else best)
        steps = len(best_costs) - 1
        window = self.window_steps
        if window and steps >= window:
            return best_costs[steps - window] - best_costs[-1] < self.progress_cm
        return False
