"""Episode fingerprints: a sha256 over everything an episode shows a user.

Used by ``scripts/record_preset_fingerprints.py`` (run once, on the code *before* the presets
became YAML files, to write ``tests/fixtures/preset_fingerprints.json``) and by
``tests/test_scenario_files.py``, which checks that the YAML-defined ids still give
bit-identical episodes. Only Gymnasium and numpy are used here, so that a change elsewhere
(agents, heuristics) cannot change a fingerprint.
"""

from __future__ import annotations

import hashlib

import gymnasium as gym
import numpy as np

#: the ids whose episodes are fingerprinted (the paper presets)
PRESET_IDS = (
    "dpf_gym/Static300x150-v0",
    "dpf_gym/Dynamic300x150-v0",
    "dpf_gym/Dynamic600x600-v0",
)
SEEDS = tuple(range(20))
#: the metric keys the fixture was recorded with; metrics added since (``shortest_length_cm``)
#: are new information, not a change of the episode, and are left out of the hash
RECORDED_METRICS = frozenset(
    (
        "collisions",
        "mean_clearance_cm",
        "min_clearance_cm",
        "outcome",
        "path_length_cm",
        "smoothness",
        "steps",
        "travel_time_s",
    )
)
N_STEPS = 150


def fixed_actions(seed: int, n_steps: int = N_STEPS) -> np.ndarray:
    """A drift toward the upper right (where every preset's goal is) plus noise: the robot
    crosses part of the map, meets blocks and bodies, so the episode exercises physics."""
    noise = np.random.default_rng(10_000 + seed).uniform(-0.4, 0.4, (n_steps, 2))
    return np.clip(np.array([0.8, 0.5]) + noise, -1.0, 1.0).astype(np.float32)


def _update(digest, value) -> None:
    array = np.ascontiguousarray(np.asarray(value))
    digest.update(str(array.dtype).encode())
    digest.update(str(array.shape).encode())
    digest.update(array.tobytes())


def fingerprint(env_id: str, seed: int, n_steps: int = N_STEPS) -> dict[str, object]:
    """Reset ``env_id`` with ``seed``, drive it with :func:`fixed_actions`; return hashes of
    the reset info and of the whole step sequence (observations, rewards, flags, metrics,
    the bodies' true positions) plus a few plain values for readable failures."""
    env = gym.make(env_id, on_collision="continue")
    obs, info = env.reset(seed=seed)
    reset_digest = hashlib.sha256()
    prior = info["map_prior"]
    for key in sorted(prior):
        reset_digest.update(key.encode())
        _update(reset_digest, prior[key])
    start_cm = [float(v) for v in info["start_cm"]]
    _update(reset_digest, info["start_cm"])
    _update(reset_digest, info["goal_cm"])
    for key in sorted(obs):
        _update(reset_digest, obs[key])
    world = env.unwrapped._world
    _update(reset_digest, world.bodies.position_cm)
    _update(reset_digest, world.bodies.speed_cm_s)
    _update(reset_digest, world.bodies.heading_rad)
    step_digest = hashlib.sha256()
    steps = 0
    for action in fixed_actions(seed, n_steps):
        obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        for key in sorted(obs):
            _update(step_digest, obs[key])
        _update(step_digest, np.float64(reward))
        _update(step_digest, np.array([terminated, truncated]))
        metrics = {k: v for k, v in info["metrics"].items() if k in RECORDED_METRICS}
        step_digest.update(repr(sorted(metrics.items())).encode())
        step_digest.update(repr(sorted(info["reward_terms"].items())).encode())
        _update(step_digest, world.bodies.position_cm)
        if terminated or truncated:
            break
    env.close()
    return {
        "reset": reset_digest.hexdigest(),
        "steps": step_digest.hexdigest(),
        "n_steps": steps,
        "start_cm": start_cm,
        "final_position": [float(v) for v in obs["position"]],
    }
