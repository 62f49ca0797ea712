"""Trace one episode for figures: positions, plans, switches, perceived obstacles, frames.

A traced episode is an ordinary :func:`~dpf_gym.evaluation.runner.run_episode` (same env id,
agent and seed give the same episode as in ``records.csv``) with a step callback that keeps
what the figures need. Frames come from the env's own ``rgb_array`` render, with the agent's
plan (``agent.stats()``) passed in through ``set_render_overlay``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dpf_gym.evaluation.records import EpisodeRecord
from dpf_gym.evaluation.runner import run_episode

__all__ = ["EpisodeTrace", "Frame", "overlay_from_stats", "trace_episode"]


@dataclass(frozen=True)
class Frame:
    """One rendered frame: control step, simulated time, RGB image."""

    step: int
    time_s: float
    image: np.ndarray
    switches: int = 0


@dataclass
class EpisodeTrace:
    """Everything a figure of one episode needs."""

    record: EpisodeRecord
    map_prior: dict[str, Any]
    start_cm: np.ndarray
    goal_cm: np.ndarray
    positions_cm: np.ndarray
    first_plan: dict[str, Any]
    last_stats: dict[str, Any]
    switch_steps: list[int]
    #: per step: perceived moving obstacles (absolute position (k,2), velocity (k,2), radius (k,))
    obstacles: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
    frames: list[Frame] = field(default_factory=list)
    control_dt_s: float = 0.1


_PLAN_KEYS = ("planned_path_cm", "candidate_paths_cm", "path_net_cm", "switch_points_cm")


def _copy_plan(stats: dict[str, Any]) -> dict[str, Any]:
    plan = {}
    for key in _PLAN_KEYS:
        value = stats.get(key)
        if value is None:
            continue
        if isinstance(value, np.ndarray):
            plan[key] = value.copy()
        else:
            plan[key] = [np.array(p, dtype=float) for p in value]
    return plan


def overlay_from_stats(stats: dict[str, Any]) -> dict[str, Any]:
    """The env's render overlay for an agent's current plan (keys it lacks are left out)."""
    overlay = {
        "planned_path_cm": stats.get("planned_path_cm"),
        "candidate_paths_cm": stats.get("candidate_paths_cm"),
        "path_net_cm": stats.get("path_net_cm"),
        "markers_cm": stats.get("switch_points_cm"),
    }
    return {k: v for k, v in overlay.items() if v is not None and len(v) > 0}


def _perceived(
    observation: dict[str, Any], position: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The perceived moving obstacles of an observation: absolute positions, velocities,
    radii."""
    mask = np.asarray(observation["obstacles_mask"]) > 0.5
    return (
        position + np.asarray(observation["obstacles_rel_pos"], dtype=np.float64)[mask],
        np.asarray(observation["obstacles_vel"], dtype=np.float64)[mask],
        np.asarray(observation["obstacles_radius"], dtype=np.float64)[mask],
    )


def _final_stats(agent: Any) -> dict[str, Any]:
    """The agent's stats at the episode's end, its plan copied."""
    final = agent.stats()
    last_stats = {k: v for k, v in final.items() if k not in _PLAN_KEYS}
    last_stats.update(_copy_plan(final))
    return last_stats


def trace_episode(
    env_id: str,
    agent: str,
    seed: int,
    agent_params: dict[str, Any] | None = None,
    frame_every: int | None = None,
    frame_at_switch: bool = True,
) -> EpisodeTrace:
    """Run and trace one episode.

    Args:
        env_id, agent, seed: as in ``records.csv`` (``env_id`` may be an env spec).
        agent_params: the agent's parameters (see :func:`~dpf_gym.evaluation.compare.agent_params_for`).
        frame_every: render a frame every this many control steps (plus the first and last
            and, with ``frame_at_switch``, each step where the agent switched paths); None
            renders nothing.
    """
    from dpf_gym.evaluation.env_specs import make_env
    from dpf_gym.evaluation.runner import episode_env_kwargs

    env = make_env(  # an env spec's options too
        env_id,
        render_mode="rgb_array" if frame_every else None,
        **episode_env_kwargs(agent),  # the privileged channel for a privileged agent only
    )
    control_dt_s = float(env.unwrapped.config.episode.control_dt_s)
    positions: list[np.ndarray] = []
    obstacles: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    switch_steps: list[int] = []
    frames: list[Frame] = []
    state: dict[str, Any] = {"step": -1, "switches": 0, "first_plan": None, "reset_info": None}

    def render(step: int, stats: dict[str, Any]) -> None:
        env.unwrapped.set_render_overlay(**overlay_from_stats(stats))
        image = env.render()
        frames.append(Frame(step, step * control_dt_s, image, int(stats.get("switches", 0))))

    def on_step(env_: Any, agent_: Any, observation: dict, info: dict) -> None:
        state["step"] += 1
        step = state["step"]
        if step == 0:
            state["reset_info"] = info
        state["agent"] = agent_
        stats = agent_.stats()
        if state["first_plan"] is None:
            state["first_plan"] = _copy_plan(stats)
        position = np.asarray(observation["position"], dtype=np.float64)
        positions.append(position)
        obstacles.append(_perceived(observation, position))
        switched = int(stats.get("switches", 0)) > state["switches"]
        if switched:
            switch_steps.append(step)
            state["switches"] = int(stats.get("switches", 0))
        if frame_every and (step % frame_every == 0 or (frame_at_switch and switched)):
            render(step, stats)

    try:
        record = run_episode(
            env_id, agent, seed, agent_params=agent_params, on_step=on_step, env=env
        )
        last_stats = _final_stats(state["agent"]) if "agent" in state else {}
        # the last frame (the episode's end) unless it was just rendered
        if frame_every and (not frames or frames[-1].step != state["step"]):
            render(state["step"], last_stats)
    finally:
        env.close()
    info = state["reset_info"] or {}
    return EpisodeTrace(
        record=record,
        map_prior=info.get("map_prior", {}),
        start_cm=np.asarray(info.get("start_cm", positions[0])),
        goal_cm=np.asarray(info.get("goal_cm", positions[-1])),
        positions_cm=np.array(positions),
        first_plan=state["first_plan"] or {},
        last_stats=last_stats,
        switch_steps=switch_steps,
        obstacles=obstacles,
        frames=frames,
        control_dt_s=control_dt_s,
    )
