"""The env contract, parametrised over every registered id (Minigrid's pattern)."""

from __future__ import annotations

import json
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dpf_gym
from dpf_gym.config import MovingBodyConfig, StaticBlock
from dpf_gym.envs.dynamic_grid_env import display_available

ENV_IDS = list(dpf_gym.ENV_IDS)

#: SB3's checker recommends flattening 2-D Box entries; the tracked-obstacle arrays are
#: (max_tracked, 2) on purpose (planners index bodies by row). RL wrappers flatten them.
SB3_ALLOWED_WARNINGS = ("unconventional shape",)


def _actions(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (n, 2)).astype(np.float32)


def _rollout(env: gym.Env, seed: int, actions: np.ndarray) -> list:
    obs, info = env.reset(seed=seed)
    trace = [({k: v.copy() for k, v in obs.items()}, 0.0, info["metrics"])]
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        trace.append(({k: v.copy() for k, v in obs.items()}, reward, info["metrics"]))
        if terminated or truncated:
            obs, info = env.reset()
    return trace


def _assert_same(trace_a: list, trace_b: list) -> None:
    assert len(trace_a) == len(trace_b)
    for (obs_a, rew_a, met_a), (obs_b, rew_b, met_b) in zip(trace_a, trace_b):
        for key in obs_a:
            np.testing.assert_array_equal(obs_a[key], obs_b[key], err_msg=key)
        assert rew_a == rew_b
        assert met_a == met_b


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_check_env_has_no_warnings(env_id: str) -> None:
    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=False)
    messages = [str(w.message) for w in caught]
    if not display_available():  # check_env makes a human-mode env: it says, once, why no window
        messages = [m for m in messages if 'render_mode="human" needs a display' not in m]
    assert messages == []


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_check_env_only_allowed_warnings(env_id: str) -> None:
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_checker.check_env(gym.make(env_id), warn=True)
    unexpected = [
        str(w.message)
        for w in caught
        if not any(allowed in str(w.message) for allowed in SB3_ALLOWED_WARNINGS)
    ]
    assert unexpected == []


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_rollout_different_seed_different(env_id: str) -> None:
    actions = _actions(200)
    first = _rollout(gym.make(env_id, on_collision="continue"), 7, actions)
    second = _rollout(gym.make(env_id, on_collision="continue"), 7, actions)
    _assert_same(first, second)
    other = _rollout(gym.make(env_id, on_collision="continue"), 8, actions)
    assert not np.array_equal(first[0][0]["position"], other[0][0]["position"])


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickle_round_trip_keeps_stepping_identically(env_id: str) -> None:
    env = gym.make(env_id, on_collision="continue")
    env.reset(seed=3)
    for action in _actions(30, seed=1):
        env.step(action)
    clone = pickle.loads(pickle.dumps(env))
    for action in _actions(100, seed=2):
        out_a = env.step(action)
        out_b = clone.step(action)
        for key in out_a[0]:
            np.testing.assert_array_equal(out_a[0][key], out_b[0][key], err_msg=key)
        assert out_a[1:4] == out_b[1:4]
        assert out_a[4]["metrics"] == out_b[4]["metrics"]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_spec_to_json_round_trip(env_id: str) -> None:
    env = gym.make(env_id)
    text = env.spec.to_json()
    assert json.loads(text)["id"] == env_id
    remade = gym.make(gym.envs.registration.EnvSpec.from_json(text))
    obs_a, _ = env.reset(seed=0)
    obs_b, _ = remade.reset(seed=0)
    np.testing.assert_array_equal(obs_a["position"], obs_b["position"])


@pytest.mark.parametrize("mode", ["sync", "async"])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vector_envs_by_id(env_id: str, mode: str) -> None:
    envs = gym.make_vec(env_id, num_envs=2, vectorization_mode=mode)
    try:
        obs, _ = envs.reset(seed=[0, 1])
        assert obs["lidar"].shape == (2, envs.single_observation_space["lidar"].shape[0])
        assert not np.array_equal(obs["position"][0], obs["position"][1])
        for _ in range(5):
            obs, rewards, terminated, truncated, _ = envs.step(envs.action_space.sample())
        assert rewards.shape == (2,)
        assert envs.single_observation_space.contains({k: v[0] for k, v in obs.items()})
    finally:
        envs.close()


def test_registration_is_idempotent() -> None:
    before = {k: v for k, v in gym.registry.items() if k.startswith("dpf_gym/")}
    dpf_gym._register_envs()
    after = {k: v for k, v in gym.registry.items() if k.startswith("dpf_gym/")}
    assert before == after
    assert set(after) == set(ENV_IDS) | {dpf_gym.SCENARIO_ENV_ID}


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_render_frame_shape_and_content(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array")
    _, info = env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    renderer = env.unwrapped._renderer
    prior = info["map_prior"]
    blocked = np.argwhere(prior["occupancy"])
    if len(blocked):
        # the centre of the largest run of blocked cells is drawn black
        row, col = blocked[len(blocked) // 2]
        res = prior["resolution_cm"]
        while not prior["occupancy"][row, col]:
            row += 1
        pixel = renderer.pixel_of(((col + 0.5) * res, (row + 0.5) * res))
        assert frame[pixel].max() < 60, frame[pixel]
    start = info["start_cm"]
    r, c = renderer.pixel_of(start)
    patch = frame[r - 2 : r + 3, c - 2 : c + 3].reshape(-1, 3).astype(int)
    # orange start marker: strong red, medium green, little blue
    assert np.any((patch[:, 0] > 200) & (patch[:, 2] < 80)), patch
    # an overlay path is drawn in red
    env.unwrapped.set_render_overlay(planned_path_cm=np.array([start, info["goal_cm"]]))
    with_overlay = env.render()
    assert (with_overlay != frame).any()
    env.close()


def test_render_without_mode_warns_and_returns_none() -> None:
    env = gym.make("dpf_gym/Static300x150-v0")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.unwrapped.render() is None


def test_bad_overlay_key_is_refused() -> None:
    env = gym.make("dpf_gym/Static300x150-v0", render_mode="rgb_array")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="planned_path_cm"):
        env.unwrapped.set_render_overlay(plan=np.zeros((2, 2)))


def test_driving_into_a_block_is_exactly_one_collision_event() -> None:
    # bar-sw spans x 95..120, y 0..25: start at its left, drive right into it
    env = gym.make(
        "dpf_gym/Static300x150-v0",
        on_collision="continue",
        start_cm=(70.0, 12.0),
        start_goal_jitter_cm=0.0,
    )
    env.reset(seed=0)
    events = 0
    for _ in range(150):  # 15 s at 8 cm/s: reaches the block after ~2 s, then pushes
        _, _, terminated, _, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        events += info["collision_events"]
        assert not terminated
    assert events == 1
    assert info["metrics"]["collisions"] == 1
    assert info["metrics"]["min_clearance_cm"] <= 0.5
    # back off, then hit it again: a second rising edge
    for _ in range(20):
        env.step(np.array([-1.0, 0.0], dtype=np.float32))
    for _ in range(40):
        _, _, _, _, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
    assert info["metrics"]["collisions"] == 2


def test_collision_terminates_by_default_with_outcome() -> None:
    env = gym.make("dpf_gym/Static300x150-v0", start_cm=(70.0, 12.0), start_goal_jitter_cm=0.0)
    env.reset(seed=0)
    for _ in range(100):
        _, reward, terminated, _, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        if terminated:
            break
    assert terminated
    assert info["metrics"]["outcome"] == "collision"
    assert info["reward_terms"]["collision"] < 0
    assert reward == pytest.approx(sum(info["reward_terms"].values()))


@pytest.mark.parametrize(
    "env_id", ["dpf_gym/Dynamic300x150-v0", "dpf_gym/Dynamic600x600-v0", "dpf_gym/Random-v0"]
)
def test_moving_bodies_stay_out_of_blocks_and_inside_the_map(env_id: str) -> None:
    from dpf_gym.geometry import box_hits_rects, circle_hits_rects

    env = gym.make(env_id, on_collision="continue", max_episode_steps=20_000, stuck_window_s=0)
    env.reset(seed=11)
    world = env.unwrapped._world
    rects = world.blocking_rects_cm  # static blocks + the map edge
    still = np.zeros(2, dtype=np.float32)
    moved = np.zeros(world.bodies.count)
    first = world.bodies.position_cm.copy()
    for _ in range(10_000):
        env.step(still)
        bodies = world.bodies
        for k in range(bodies.count):
            x, y = bodies.position_cm[k]
            hx, hy = bodies.half_extent_cm[k]
            if bodies.is_circle[k]:
                assert not circle_hits_rects(x, y, hx - 1e-6, rects), (k, x, y)
            else:
                assert not box_hits_rects(x, y, hx - 1e-6, hy - 1e-6, rects), (k, x, y)
        moved = np.maximum(moved, np.hypot(*(world.bodies.position_cm - first).T))
    assert np.all(moved > 20.0), moved  # every body really moves


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_skipping_contact_free_physics_changes_no_observation_reward_or_metric(env_id: str):
    # Skipping pymunk in contact-free periods is an optimisation only: bit for bit the same
    # episodes as stepping pymunk every period, contacts included.
    actions = _actions(500, seed=11)
    for start in range(0, 500, 100):  # long straight drives: into blocks, walls and bodies
        actions[start : start + 40] = actions[start] / np.abs(actions[start]).max()
    envs = [
        # stuck_window_s=0: the env-side stuck rule would reset these aimless drives early
        gym.make(env_id, on_collision="continue", skip_contact_free_physics=skip, stuck_window_s=0)
        for skip in (True, False)
    ]
    traces = [_rollout(env, 4, actions) for env in envs]
    _assert_same(*traces)
    skipping, stepping = (env.unwrapped._world for env in envs)
    assert stepping.skipped_periods == 0
    assert 0 < skipping.skipped_periods < len(actions)  # both kinds of period happened
    assert traces[0][-1][2]["collisions"] > 0


@pytest.mark.parametrize(
    "rates",
    [
        # the fastest robot the physics bound accepts at one substep is 22.9 cm/s (issue 15)
        {"physics_substeps": 1, "max_speed_cm_s": 22.0},
        {"physics_substeps": 3, "control_dt_s": 0.5},
    ],
)
def test_skipping_contact_free_physics_is_exact_at_other_rates(rates: dict) -> None:
    actions = _actions(400, seed=5)
    for start in range(0, 400, 100):
        actions[start : start + 50] = actions[start] / np.abs(actions[start]).max()
    envs = [
        gym.make(
            "dpf_gym/Dynamic300x150-v0",
            on_collision="continue",
            skip_contact_free_physics=skip,
            stuck_window_s=0,
            **rates,
        )
        for skip in (True, False)
    ]
    traces = [_rollout(env, 3, actions) for env in envs]
    _assert_same(*traces)
    assert envs[0].unwrapped._world.skipped_periods > 0
    assert traces[0][-1][2]["collisions"] > 0


def test_lidar_agrees_with_pymunk_segment_queries() -> None:
    import pymunk

    env = gym.make("dpf_gym/Dynamic600x600-v0", on_collision="continue")
    env.reset(seed=5)
    unwrapped = env.unwrapped
    rng = np.random.default_rng(0)
    robot_filter = pymunk.ShapeFilter(group=1)
    for shape in unwrapped._world.robot.shapes:
        shape.filter = robot_filter
    checked = 0
    for _ in range(30):
        obs, *_ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        origin = unwrapped._world.robot_xy
        space = unwrapped._world.space
        for angle, measured in zip(unwrapped._beam_angles, obs["lidar"]):
            end = (origin[0] + 150.0 * np.cos(angle), origin[1] + 150.0 * np.sin(angle))
            hit = space.segment_query_first(origin, end, 0.0, robot_filter)
            expected = 150.0 if hit is None else hit.alpha * 150.0
            assert abs(float(measured) - expected) <= 0.5, (angle, measured, expected)
            checked += 1
    assert checked == 30 * 32


def test_tracker_reports_bodies_in_range_nearest_first() -> None:
    env = gym.make("dpf_gym/Dynamic600x600-v0", on_collision="continue")
    env.reset(seed=2)
    seen_any = False
    for _ in range(600):
        obs, *_ = env.step(np.array([0.7, 0.7], dtype=np.float32))
        mask = obs["obstacles_mask"].astype(bool)
        distance = np.hypot(*obs["obstacles_rel_pos"][mask].T) - obs["obstacles_radius"][mask]
        assert np.all(distance <= 150.0 + 1e-3)
        assert np.all(np.diff(distance) >= -1e-4)
        assert np.all(obs["obstacles_rel_pos"][~mask] == 0)
        # mask is a prefix: valid rows first
        assert np.all(np.diff(obs["obstacles_mask"]) <= 0)
        seen_any |= bool(mask.any())
    assert seen_any


def test_map_prior_is_plain_and_static() -> None:
    env = gym.make("dpf_gym/Dynamic600x600-v0")
    _, info_a = env.reset(seed=0)
    _, info_b = env.reset(seed=1)
    prior = info_a["map_prior"]
    assert set(prior) >= {"occupancy", "inflated", "resolution_cm", "origin_cm", "robot_radius_cm"}
    for value in prior.values():
        assert isinstance(value, (np.ndarray, float, int))
    # moving bodies are never in the prior: the same static map every episode
    np.testing.assert_array_equal(prior["inflated"], info_b["map_prior"]["inflated"])
    assert prior["inflated"].sum() > prior["occupancy"].sum()


def test_resets_jitter_start_and_goal_reproducibly() -> None:
    env = gym.make("dpf_gym/Static300x150-v0")
    starts = {tuple(env.reset(seed=s)[1]["start_cm"].round(6)) for s in range(100)}
    assert len(starts) == 100
    again = [tuple(env.reset(seed=s)[1]["start_cm"].round(6)) for s in range(5)]
    assert again == [tuple(env.reset(seed=s)[1]["start_cm"].round(6)) for s in range(5)]
    for start in starts:
        assert np.hypot(start[0] - 20.0, start[1] - 20.0) <= 4.0 * np.sqrt(2) + 1e-9


def test_reward_never_pays_for_pushing_into_a_wall() -> None:
    env = gym.make(
        "dpf_gym/Static300x150-v0",
        on_collision="continue",
        start_cm=(70.0, 12.0),
        start_goal_jitter_cm=0.0,
    )
    env.reset(seed=0)
    progress = 0.0
    for step in range(200):
        _, _, _, _, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        if step > 60:  # pressed against the block by now
            progress += info["reward_terms"]["progress"]
    assert progress <= 1e-9


def test_progress_reward_is_positive_along_the_shortest_path() -> None:
    from dpf_gym.envs.heuristic import GoalSeeker

    env = gym.make("dpf_gym/Static300x150-v0")
    obs, info = env.reset(seed=0)
    seeker = GoalSeeker()
    seeker.reset(obs, info)
    total = 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(seeker.act(obs))
        total += info["reward_terms"]["progress"]
        if terminated or truncated:
            break
    assert info["metrics"]["outcome"] == "success"
    assert info["reward_terms"]["goal"] > 0
    assert total > 0.1 * 250  # progress_per_cm * (most of the ~300 cm cost-to-go)


# -- bad input ------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("overrides", "error", "words"),
    [
        ({"robot_radius_cm": -1.0}, ValueError, "robot_radius_cm"),
        ({"max_speed_cm_s": float("nan")}, ValueError, "max_speed_cm_s"),
        ({"n_beams": 0}, ValueError, "n_beams"),
        ({"on_collision": "explode"}, ValueError, "on_collision"),
        ({"control_dt_s": 0.0}, ValueError, "control_dt_s"),
        ({"skip_contact_free_physics": "yes"}, ValueError, "skip_contact_free_physics"),
        ({"max_speed": 3.0}, TypeError, "unknown env option"),
        ({"static_density": 0.2}, TypeError, "random scenario"),
        ({"start_cm": (-5.0, 20.0)}, ValueError, "outside"),
        ({"goal_cm": (194.0, 80.0)}, ValueError, "inflated block"),
        ({"start_cm": (3.0, 20.0)}, ValueError, "start"),
        (
            {
                "blocks": (StaticBlock(rects_cm=((0.0, 60.0, 300.0, 70.0),)),),
                "start_goal_jitter_cm": 0.0,
            },
            ValueError,
            "disconnected",
        ),
        (
            {
                "moving_bodies": (
                    MovingBodyConfig(motion="patrol", waypoints_cm=((20.0, 60.0), (200.0, 60.0))),
                )
            },
            ValueError,
            "moving body 0",
        ),
    ],
)
def test_bad_config_raises_a_clear_error(overrides: dict, error: type, words: str) -> None:
    with pytest.raises(error, match=words):
        gym.make("dpf_gym/Static300x150-v0", **overrides)


def test_bad_moving_body_config_names_the_field() -> None:
    with pytest.raises(ValueError, match="position_cm"):
        MovingBodyConfig(motion="linear")
    with pytest.raises(ValueError, match="exactly 2"):
        MovingBodyConfig(motion="crossing", waypoints_cm=((0, 0), (1, 1), (2, 2)))
    with pytest.raises(ValueError, match="motion"):
        MovingBodyConfig(motion="teleport", position_cm=(1.0, 1.0))  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "action",
    [[np.nan, 0.0], [0.0, np.inf], [-np.inf, 1.0]],
)
def test_non_finite_action_raises(action: list) -> None:
    env = gym.make("dpf_gym/Static300x150-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN or infinity"):
        env.unwrapped.step(np.array(action, dtype=np.float32))


def test_wrong_action_shape_and_render_mode_raise() -> None:
    env = gym.make("dpf_gym/Static300x150-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.unwrapped.step(np.zeros(3, dtype=np.float32))
    with pytest.raises(ValueError, match="render_mode"), pytest.warns(UserWarning):
        gym.make("dpf_gym/Static300x150-v0", render_mode="ascii")


def test_step_before_reset_raises() -> None:
    env = gym.make("dpf_gym/Static300x150-v0", disable_env_checker=True)
    with pytest.raises((RuntimeError, gym.error.ResetNeeded)):
        env.step(np.zeros(2, dtype=np.float32))


def test_actions_are_clipped_to_max_speed() -> None:
    env = gym.make("dpf_gym/Static300x150-v0", start_cm=(30.0, 75.0), start_goal_jitter_cm=0.0)
    env.reset(seed=0)
    obs, *_ = env.step(np.array([1.0, 1.0], dtype=np.float32))
    assert np.hypot(*obs["velocity"]) == pytest.approx(8.0, rel=1e-4)
    obs, *_ = env.step(np.array([5.0, 0.0], dtype=np.float32))
    assert np.hypot(*obs["velocity"]) == pytest.approx(8.0, rel=1e-4)


_ROLLOUT_DIGEST = """
import hashlib, sys
import gymnasium as gym
import numpy as np
import dpf_gym  # noqa: F401


def rollout_digest(env_id, seed):
    env = gym.make(env_id, on_collision="continue")
    env.reset(seed=seed)
    actions = np.random.default_rng(0).uniform(-1, 1, (150, 2)).astype(np.float32)
    digest = hashlib.sha256()
    for action in actions:
        obs, reward, *_ = env.step(action)
        for key in sorted(obs):
            digest.update(obs[key].tobytes())
        digest.update(np.float64(reward).tobytes())
    return digest.hexdigest()


if __name__ == "__main__":
    print(rollout_digest(sys.argv[1], int(sys.argv[2])))
"""


@pytest.mark.parametrize("env_id", ["dpf_gym/Dynamic600x600-v0", "dpf_gym/Random-v0"])
def test_same_seed_same_episode_in_other_processes(env_id: str) -> None:
    import os
    import subprocess
    import sys

    def in_subprocess(hash_seed: str) -> str:
        env = dict(os.environ, PYTHONHASHSEED=hash_seed)
        command = [sys.executable, "-c", _ROLLOUT_DIGEST, env_id, "4"]
        return subprocess.run(
            command, capture_output=True, text=True, check=True, env=env
        ).stdout.strip()

    namespace: dict = {"__name__": "rollout"}
    exec(_ROLLOUT_DIGEST, namespace)
    here = namespace["rollout_digest"](env_id, 4)
    assert in_subprocess("1") == here
    assert in_subprocess("2") == here
    assert namespace["rollout_digest"](env_id, 5) != here
