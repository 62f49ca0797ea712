"""RL training-only risk shaping (:class:`RiskShaping`): the term and its training flags."""

from __future__ import annotations

import argparse
import shlex

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import dpf_gym  # noqa: F401  (registers the ids)
from dpf_gym.cli import main
from dpf_gym.commands.train import add_arguments, config_from_args
from dpf_gym.planning.obstacles import constant_velocity_cpa
from dpf_gym.rl.encoder import ObservationEncoder
from dpf_gym.rl.encoder_config import EncoderConfig
from dpf_gym.rl.train_config import TrainConfig, TrainConfigError
from dpf_gym.rl.train_validation import validate_config
from dpf_gym.rl.wrappers import EnvFactory, RiskShaping

STATIC = "dpf_gym/Static300x150-v0"
D300 = "dpf_gym/Dynamic300x150-v0"
ROBOT_RADIUS = 10.0


def _observation(bodies=(), velocity=(8.0, 0.0), k: int = 3) -> dict[str, np.ndarray]:
    """Robot at (100, 100) with ``velocity``; ``bodies`` = ((rel_x, rel_y), (vx, vy), radius)
    rows, padded to ``k`` with zero rows."""
    obs = {
        "position": np.array([100.0, 100.0], np.float32),
        "velocity": np.array(velocity, np.float32),
        "goal": np.array([400.0, 100.0], np.float32),
        "lidar": np.full(4, 150.0, np.float32),
        "obstacles_rel_pos": np.zeros((k, 2), np.float32),
        "obstacles_vel": np.zeros((k, 2), np.float32),
        "obstacles_radius": np.zeros(k, np.float32),
        "obstacles_mask": np.zeros(k, np.float32),
    }
    for i, (rel, vel, radius) in enumerate(bodies):
        obs["obstacles_rel_pos"][i] = rel
        obs["obstacles_vel"][i] = vel
        obs["obstacles_radius"][i] = radius
        obs["obstacles_mask"][i] = 1.0
    return obs


class _Scripted(gym.Env):
    """Plays back hand-made observations (reward 0) with a reset info like dpf_gym's."""

    def __init__(self, observations: list[dict[str, np.ndarray]]) -> None:
        self.observations = observations
        first = observations[0]
        self.observation_space = spaces.Dict(
            {key: spaces.Box(-1e4, 1e4, value.shape, np.float32) for key, value in first.items()}
        )
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._step = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._step = 0
        return self.observations[0], {"map_prior": {"robot_radius_cm": ROBOT_RADIUS}}

    def step(self, action):
        self._step += 1
        observation = self.observations[min(self._step, len(self.observations) - 1)]
        return observation, 0.0, False, False, {"reward_terms": {"progress": 0.0}}


def _term(observation, penalty=1.0, horizon_s=3.0, margin_cm=10.0) -> tuple[float, dict]:
    env = RiskShaping(_Scripted([observation]), penalty, horizon_s, margin_cm)
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.zeros(2, np.float32))
    assert reward == pytest.approx(sum(info["reward_terms"].values()))
    assert info["reward_terms"]["progress"] == 0.0  # the env's own terms are kept
    return info["reward_terms"]["risk"], info


def test_risk_is_zero_without_a_tracked_body() -> None:
    assert _term(_observation())[0] == 0.0
    # padding rows never count, whatever they hold
    padded = _observation()
    padded["obstacles_rel_pos"][:] = 1.0
    padded["obstacles_vel"][:] = -8.0
    assert _term(padded)[0] == 0.0


def test_risk_is_negative_on_a_collision_course_and_larger_when_sooner() -> None:
    # head-on: body 40 cm ahead at -8 cm/s, robot at +8 cm/s: centres meet after 2.5 s
    late, _ = _term(_observation([((40.0, 0.0), (-8.0, 0.0), 5.0)]))
    assert late == pytest.approx(-(1.0 - 2.5 / 3.0))
    soon, _ = _term(_observation([((24.0, 0.0), (-8.0, 0.0), 5.0)]), penalty=2.0)
    assert soon == pytest.approx(-2.0 * (1.0 - 1.5 / 3.0))
    # beyond the horizon: nothing yet
    assert _term(_observation([((80.0, 0.0), (-8.0, 0.0), 5.0)]))[0] == 0.0
    # the worst body decides, not the nearest row
    worst, _ = _term(
        _observation([((40.0, 0.0), (-8.0, 0.0), 5.0), ((24.0, 0.0), (-8.0, 0.0), 5.0)])
    )
    assert worst == pytest.approx(-0.5)


def test_risk_is_zero_for_a_body_moving_away() -> None:
    # 30 cm ahead (15 cm surface gap) and faster than the robot, away from it: closest now
    assert _term(_observation([((30.0, 0.0), (12.0, 0.0), 5.0)]))[0] == 0.0
    # behind the robot, left behind
    assert _term(_observation([((-30.0, 0.0), (-4.0, 0.0), 5.0)]))[0] == 0.0
    # moving away but still inside the margin: a close approach now, the full penalty
    assert _term(_observation([((20.0, 0.0), (12.0, 0.0), 5.0)]))[0] == pytest.approx(-1.0)


def test_risk_uses_the_robot_velocity_so_yielding_removes_it() -> None:
    # a body crossing the robot's path from below: at full speed the robot meets it, standing
    # still it passes 20 cm ahead (5 cm surface gap, outside a 4 cm margin)
    body = ((20.0, -20.0), (0.0, 10.0), 5.0)
    moving, _ = _term(_observation([body], velocity=(8.0, 0.0)), margin_cm=4.0)
    t, _ = constant_velocity_cpa(
        np.array([body[0]]), np.array([body[1]]), np.array([[8.0, 0.0]]), 3.0
    )
    assert moving == pytest.approx(-(1.0 - float(t[0, 0]) / 3.0)) and moving < 0.0
    assert _term(_observation([body], velocity=(0.0, 0.0)), margin_cm=4.0)[0] == 0.0


def test_the_encoder_rows_read_a_collision_course_and_a_clear_pass() -> None:
    # a body 80 cm ahead and 40 cm to the right, crossing at 4 cm/s: at the robot's 8 cm/s
    # (and at full speed to the goal, the same here) the centres meet at t = 10 s, a surface
    # gap of -10 cm; standing still the body passes 80 cm ahead at t = 10 s (70 cm gap)
    observation = _observation([((80.0, -40.0), (0.0, 4.0), 10.0)], k=2)
    config = EncoderConfig(600.0, 600.0, 150.0, 150.0, 8.0, n_beams=4, max_tracked=2, version=2)
    rows = ObservationEncoder(config).closest_approach(observation).reshape(2, 3, 2)
    tau, meet, clear = 10.0 / 20.0, -10.0 / 150.0, 70.0 / 150.0
    np.testing.assert_allclose(rows[0], [[tau, meet], [tau, meet], [tau, clear]], atol=1e-6)
    np.testing.assert_array_equal(rows[1], np.ones((3, 2)))  # a padding row: no threat


def test_risk_shaping_plays_in_a_training_env() -> None:
    # the training env stack (EnvFactory) adds the term on a dynamic map, none on a static one
    for env_id, expect_bodies in ((D300, True), (STATIC, False)):
        probe = gym.make(env_id)
        space = probe.observation_space
        probe.close()
        factory = EnvFactory(
            env_id=env_id,
            env_kwargs={},
            encoder=EncoderConfig.from_space(space, version=4),
            risk_penalty=1.0,
            monitor=False,
        )
        env = factory()
        env.reset(seed=1)  # on D300, driving +x meets a moving body
        terms = []
        for _ in range(150):
            _, reward, terminated, truncated, info = env.step(np.array([1.0, 0.0], np.float32))
            terms.append(info["reward_terms"]["risk"])
            assert reward == pytest.approx(sum(info["reward_terms"].values()))
            if terminated or truncated:
                break
        env.close()
        assert all(-1.0 <= term <= 0.0 for term in terms)
        if expect_bodies:
            assert min(terms) < 0.0
        else:
            assert all(term == 0.0 for term in terms)


def test_bad_risk_values_are_refused_with_what_is_allowed() -> None:
    env = _Scripted([_observation()])
    with pytest.raises(ValueError, match="finite penalty >= 0"):
        RiskShaping(env, -1.0)
    with pytest.raises(ValueError, match="finite horizon_s > 0"):
        RiskShaping(env, 1.0, horizon_s=0.0)
    with pytest.raises(ValueError, match="finite margin_cm >= 0"):
        RiskShaping(env, 1.0, margin_cm=float("nan"))
    for field, value, message in (
        ("risk_penalty", -0.5, r"risk_penalty \(--risk-penalty\) must be a finite number >= 0"),
        ("risk_penalty", float("inf"), r"risk_penalty \(--risk-penalty\) must be a finite"),
        ("risk_horizon_s", 0.0, r"risk_horizon_s \(--risk-horizon-s\) must be a finite number > 0"),
        (
            "risk_margin_cm",
            -1.0,
            r"risk_margin_cm \(--risk-margin-cm\) must be a finite number >= 0",
        ),
        ("risk_margin_cm", "10", r"risk_margin_cm .* got '10'"),
    ):
        with pytest.raises(TrainConfigError, match=message):
            validate_config(TrainConfig(env_id=STATIC, **{field: value}))


def test_cli_bad_risk_flag_fails_before_work_starts(tmp_path, capsys) -> None:
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "never"
    assert main(["train", "--env", STATIC, "--risk-horizon-s", "-1", "--out", str(out)]) == 2
    assert "risk_horizon_s (--risk-horizon-s) must be a finite number > 0" in (
        capsys.readouterr().err
    )
    assert not out.exists()


def _parse(command: str) -> TrainConfig:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    words = shlex.split(command)
    assert words[:2] == ["dpf-gym", "train"]
    return config_from_args(parser.parse_args(words[2:]))


def test_train_command_round_trips_the_shaping_flags() -> None:
    config = TrainConfig(
        env_id="dpf_gym/Dynamic600x600-v0",
        env_ids=("dpf_gym/Dynamic600x600-v0", D300, STATIC, "dpf_gym/Random-v0"),
        total_timesteps=1_500_000,
        n_envs=4,
        seed=4,
        vec_env="dummy",
        env_kwargs={"collision_penalty": 100, "goal_bonus": 20},
        algo_kwargs={"learning_rate": 5e-05, "n_steps": 2048},
        clearance_penalty=0.5,
        clearance_margin_cm=8.0,
        risk_penalty=1.0,
        risk_horizon_s=3.0,
        risk_margin_cm=10.0,
        encoder_version=4,
        eval_freq=500_000,
        final_eval_episodes=20,
        checkpoint_freq=250_000,
        init_from="/runs/stage3",
    )
    command = config.command_line()
    assert "--risk-penalty 1.0 --risk-horizon-s 3.0 --risk-margin-cm 10.0" in command
    assert _parse(command) == config
    odd = TrainConfig(env_id=STATIC, risk_penalty=0.25, risk_horizon_s=1.5, risk_margin_cm=0.0)
    assert _parse(odd.command_line()) == odd
    # risk shaping off: no risk flag written, and the defaults parse back
    plain = TrainConfig(env_id=STATIC)
    assert "--risk" not in plain.command_line()
    assert _parse(plain.command_line()) == plain
