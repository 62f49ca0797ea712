"""Play an episode with the goal-seeking heuristic and write it as a GIF or a PNG frame."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from dpf_gym.envs.heuristic import GoalSeeker

__all__ = ["render_episode", "save_gif"]


def save_gif(frames: list[np.ndarray], path: Path, fps: int = 15) -> None:
    """Write ``uint8 (H, W, 3)`` frames as a looping GIF (Pillow)."""
    from PIL import Image

    images = [Image.fromarray(frame) for frame in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)


def render_episode(
    env_id: str,
    seed: int,
    out: Path,
    every: int = 0,
    fps: int = 15,
    scenario: str | Path | None = None,
) -> str:
    """Play one seeded episode and save it; returns a one-line summary.

    With ``scenario`` (a YAML scenario file), the world comes from that file
    (``dpf_gym/Scenario-v0``) and ``env_id`` is ignored; a ``.png`` then shows the world at
    reset (a preview: blocks, start, goal, the bodies where they start), a ``.gif`` the episode.
    """
    if scenario is not None:
        from dpf_gym.envs.ids import SCENARIO_ENV_ID

        env = gym.make(SCENARIO_ENV_ID, scenario=str(scenario), render_mode="rgb_array")
        env_id = str(scenario)
    else:
        env = gym.make(env_id, render_mode="rgb_array")
    controller = GoalSeeker()
    observation, info = env.reset(seed=seed)
    if scenario is not None and out.suffix.lower() == ".png":
        frame = env.render()
        world = env.unwrapped.config.world
        env.close()
        out.parent.mkdir(parents=True, exist_ok=True)
        from PIL import Image

        Image.fromarray(frame).save(out)
        return (
            f"{env_id} seed {seed}: {world.name}, {world.width_cm:g}x{world.height_cm:g} cm, "
            f"{len(world.static_rects_cm)} static box(es), {len(world.moving_bodies)} moving "
            f"bod{'y' if len(world.moving_bodies) == 1 else 'ies'} -> {out}"
        )
    controller.reset(observation, info)
    limit = env.spec.max_episode_steps if env.spec and env.spec.max_episode_steps else 2000
    stride = every if every > 0 else max(1, limit // 150)
    frames = [env.render()]
    step = 0
    while True:
        observation, _, terminated, truncated, info = env.step(controller.act(observation))
        step += 1
        if out.suffix.lower() == ".gif" and step % stride == 0:
            frames.append(env.render())
        if terminated or truncated:
            break
    frames.append(env.render())
    env.close()
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".png":
        from PIL import Image

        Image.fromarray(frames[-1]).save(out)
    else:
        save_gif(frames, out, fps=fps)
    metrics = info["metrics"]
    return (
        f"{env_id} seed {seed}: {metrics['outcome']} after {metrics['steps']} steps, "
        f"{metrics['path_length_cm']:.1f} cm, {metrics['collisions']} collision(s) -> {out}"
    )
