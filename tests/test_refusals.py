"""What the user named is honoured or refused with one line that says why (exit 2 on the
CLI): a named agent that cannot run, a world id without its file, a policy from another world,
a goal tolerance that ends every episode at once, bodies too fast for the physics."""

from __future__ import annotations

import json
import os
import warnings

import gymnasium as gym
import pytest

import dpf_gym  # noqa: F401 - registers the ids
from dpf_gym.cli import main

DYNAMIC = "Dynamic600x600-v0"
QUICK = ["--episodes", "1", "--quiet", "--no-figures"]


def test_a_named_agent_that_cannot_run_fails_the_run(tmp_path, capsys):
    out = tmp_path / "compare"
    args = ["compare", "--env", DYNAMIC, "--agents", "astar,rl:policy=nosuch", *QUICK]
    assert main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "agent 'rl:policy=nosuch' cannot run" in err and "no such shipped policy" in err
    assert not (out / "records.csv").exists()
    sweep = ["sweep", "--env", DYNAMIC, "--factor", "n_moving=1", "--agents"]
    sweep += ["astar,rl:policy=nosuch", *QUICK, "--out", str(tmp_path / "sweep")]
    assert main(sweep) == 2
    assert "agent 'rl:policy=nosuch' cannot run" in capsys.readouterr().err


def test_the_summary_records_the_workers_that_ran(tmp_path):
    out = tmp_path / "compare"
    args = ["compare", "--env", DYNAMIC, "--agents", "astar", *QUICK, "--workers", "1000"]
    assert main([*args, "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["workers"] == min(1000, os.cpu_count() or 1)


def test_scenario_v0_without_its_file_says_how_to_give_it(tmp_path, capsys):
    args = ["compare", "--env", "Scenario-v0", "--agents", "astar", *QUICK]
    assert main([*args, "--out", str(tmp_path / "x")]) == 2
    assert "Scenario-v0:scenario=FILE.yaml" in capsys.readouterr().err


def test_explain_on_a_sweep_folder_says_what_it_reads(tmp_path, capsys):
    out = tmp_path / "sweep"
    sweep = ["sweep", "--env", DYNAMIC, "--factor", "n_moving=1", "--agents", "astar"]
    assert main([*sweep, *QUICK, "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["explain", str(out)]) == 2
    assert "is a dpf-gym sweep folder" in capsys.readouterr().err


def test_a_specialised_policy_refuses_another_world_at_reset():
    pytest.importorskip("stable_baselines3")
    import dpf_gym.rl  # noqa: F401 - registers "rl"
    from dpf_gym.agents import make_agent
    from dpf_gym.agents.reset_info import agent_reset_info
    from dpf_gym.rl.policy import PolicyEnvMismatchError

    for env_id, refused in (
        ("dpf_gym/Dynamic600x600-v0", True),
        ("dpf_gym/Static300x150-v0", False),
    ):
        env = gym.make(env_id)
        agent = make_agent("rl:policy=static300x150_ppo", env.observation_space, env.action_space)
        observation, info = env.reset(seed=0)
        if refused:
            with pytest.raises(PolicyEnvMismatchError, match="300x150 cm"):
                agent.reset(observation, agent_reset_info(info, agent))
        else:
            agent.reset(observation, agent_reset_info(info, agent))
            agent.predict(observation)
        env.close()


@pytest.mark.parametrize("env_id", ["dpf_gym/Static300x150-v0", "dpf_gym/Random-v0"])
def test_a_goal_tolerance_that_reaches_the_start_is_refused(env_id):
    with pytest.raises(
        ValueError, match="goal_tolerance_cm=1000000000.0 is invalid: must be below"
    ):
        gym.make(env_id, goal_tolerance_cm=1e9)


def test_bodies_too_fast_for_the_physics_are_named_in_a_warning():
    with pytest.warns(UserWarning, match=r"moving_speed_cm_s_range reaches 1e\+09 cm/s"):
        gym.make("dpf_gym/Random-v0", moving_speed_cm_s_range=(4, 1e9))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym.make("dpf_gym/Random-v0", moving_speed_cm_s_range=(4, 20))


def test_a_jitter_the_world_cannot_hold_is_refused_and_an_unreachable_distance_named():
    with pytest.raises(ValueError, match=r"start_goal_jitter_cm=1000000.0 is invalid: .*75 cm"):
        gym.make("dpf_gym/Static300x150-v0", start_goal_jitter_cm=1e6)
    with pytest.warns(UserWarning, match=r"min_start_goal_distance_cm=1e\+06 is beyond"):
        gym.make("dpf_gym/Random-v0", min_start_goal_distance_cm=1e6)
    # a MovingAI map sets the world's size: its diagonal is the bound
    arena = {"movingai_map": "arena", "cell_cm": 5}
    with pytest.warns(UserWarning, match=r"this world's diagonal \(346.48"):
        gym.make("dpf_gym/Random-v0", **arena, min_start_goal_distance_cm=400)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym.make("dpf_gym/Random-v0", **arena, min_start_goal_distance_cm=300)


def test_a_map_too_small_for_the_robot_says_what_sets_its_size():
    with pytest.raises(
        ValueError, match=r"set by the MovingAI map den312d at cell_cm=0.1\), too small"
    ):
        gym.make("dpf_gym/Random-v0", movingai_map="den312d", cell_cm=0.1)


def test_a_goal_tolerance_beyond_a_small_random_worlds_diagonal_is_refused():
    with warnings.catch_warnings():  # the default start-goal distance exceeds the diagonal
        warnings.simplefilter("ignore", UserWarning)
        with pytest.raises(ValueError, match=r"must be below the map's diagonal \(141.42"):
            gym.make("dpf_gym/Random-v0", width_cm=100, height_cm=100, goal_tolerance_cm=145)
