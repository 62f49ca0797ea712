"""Encoder version 5: the policy's output is a correction to the static route direction.

What a user relies on: a zero correction follows the route round the blocks to the goal;
every expert action in the box is reachable and its label decodes back to it exactly; the
student drives with the decoded action while the labels are the corrections. (PPO training
refuses the version by name: tests/test_rl.py.)
"""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import dpf_gym  # noqa: F401  (registers the ids)
from dpf_gym.agents.reset_info import agent_reset_info
from dpf_gym.cli import main
from dpf_gym.rl.encoder import ObservationEncoder
from dpf_gym.rl.encoder_config import RESIDUAL_SCALE, EncoderConfig
from dpf_gym.rl.wrappers import EVAL_SEED_START

STATIC = "dpf_gym/Static300x150-v0"


def _encoder(version: int) -> tuple[gym.Env, ObservationEncoder]:
    env = gym.make(STATIC)
    _, info = env.reset(seed=EVAL_SEED_START)
    config = EncoderConfig.from_space(
        env.observation_space, 8.0, version=version, robot=info["robot"]
    )
    return env, ObservationEncoder(config)


def test_labels_decode_back_to_every_expert_action_in_the_box() -> None:
    env, encoder = _encoder(5)
    observation, info = env.reset(seed=EVAL_SEED_START)
    encoder.reset(agent_reset_info(info))
    encoder.encode(observation)
    route = encoder.route_direction
    assert route is not None and abs(np.linalg.norm(route) - 1.0) < 1e-6
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, (200, 2)).astype(np.float32)
    actions[:4] = [[1, 1], [-1, -1], [1, -1], [-1, 1]]  # the box's corners too
    for action in actions:
        label = encoder.encode_label(action)
        assert np.all(np.abs(label) <= 1.0 + 1e-6), (action, label)  # SB3 clips to the box
        np.testing.assert_allclose(encoder.decode_action(label), action, atol=1e-6)
    # a zero correction is the route direction itself
    np.testing.assert_allclose(encoder.decode_action(np.zeros(2)), route, atol=1e-6)


def test_version_4_decodes_its_output_unchanged() -> None:
    env, encoder = _encoder(4)
    observation, info = env.reset(seed=EVAL_SEED_START)
    encoder.reset(agent_reset_info(info))
    encoder.encode(observation)
    output = np.array([0.25, -0.5], np.float32)
    np.testing.assert_array_equal(encoder.decode_action(output), output)
    np.testing.assert_array_equal(encoder.encode_label(output), output)


def test_decoding_before_any_observation_is_refused_with_what_to_do() -> None:
    env, encoder = _encoder(5)
    _, info = env.reset(seed=EVAL_SEED_START)
    encoder.reset(agent_reset_info(info))
    with pytest.raises(RuntimeError, match="call encode"):
        encoder.decode_action(np.zeros(2))


def _zero_policy(tmp_path, version: int):
    """A model of this version whose output is always zero, saved as `dpf-gym imitate`
    saves one (a one-episode run, then its action layer zeroed)."""
    torch = pytest.importorskip("torch")
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    out = tmp_path / f"v{version}"
    argv = ["imitate", "--env", STATIC, "--rounds", "0", "--expert-episodes", "1"]
    argv += ["--epochs", "1", "--selection-episodes", "1", "--report-episodes", "0"]
    argv += ["--encoder-version", str(version), "--torch-threads", "1", "--quiet"]
    argv += ["--env-kwargs", json.dumps({"max_episode_steps": 60}), "--out", str(out)]
    assert main(argv) == 0
    model = PPO.load(out / "model.zip", device="cpu")
    with torch.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.zero_()
    model.save(out / "model.zip")
    return out / "model.zip"


def _play(model_path, seed: int) -> dict:
    from dpf_gym.agents import make_agent

    env = gym.make(STATIC)
    agent = make_agent("rl", env.observation_space, env.action_space, model_path=str(model_path))
    observation, info = env.reset(seed=seed)
    agent.reset(observation, agent_reset_info(info, agent))
    while True:
        action, _ = agent.predict(observation, deterministic=True)
        observation, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return {"outcome": info["metrics"]["outcome"] if terminated else "timeout", **info}


def test_a_zero_correction_follows_the_route_round_the_blocks_to_the_goal(tmp_path) -> None:
    residual = _zero_policy(tmp_path, 5)
    for seed in (EVAL_SEED_START, EVAL_SEED_START + 1):
        result = _play(residual, seed)
        assert result["outcome"] == "success", result["metrics"]
        assert result["metrics"]["collisions"] == 0
    # the same zero output as a version-4 policy means "stand still": it never arrives
    assert _play(_zero_policy(tmp_path, 4), EVAL_SEED_START)["outcome"] == "timeout"


def test_the_student_drives_decoded_actions_and_is_labelled_with_corrections() -> None:
    from dpf_gym.rl.actor import NumpyActor
    from dpf_gym.rl.imitation_data import EpisodeJob
    from dpf_gym.rl.imitation_data import play_episode as play_job

    env, encoder = _encoder(5)
    width = encoder.size
    zero = NumpyActor([(np.zeros((2, width)), np.zeros(2))])
    config = encoder.config
    job = EpisodeJob(STATIC, EVAL_SEED_START, "dpf_plus", zero, config, {"max_episode_steps": 40})
    outcome, _, features, labels = play_job(job)
    assert len(features) == len(labels) == 40
    # the zero student followed the route (version 4's zero stands still): it moved, so its
    # encoded velocity is not zero after the first steps
    assert np.abs(features[5:, 6:8]).max() > 0.5
    # and the labels are the corrections (expert - route) / RESIDUAL_SCALE: added back to
    # the route direction each step encoded (version 4's slice 3:5) they give the expert's
    # full-speed command, which the labels themselves are not
    assert np.all(np.abs(labels) <= 1.0 + 1e-6)
    expert = features[:, 3:5] + RESIDUAL_SCALE * labels
    np.testing.assert_allclose(np.linalg.norm(expert, axis=1), 1.0, atol=1e-3)
    assert np.linalg.norm(labels, axis=1).max() < 0.9
