"""``dpf-gym ensemble``: a finished imitate run refitted as an ensemble that follows the
route where its members disagree.

What a user relies on: where the members agree the robot takes their mean correction,
where they do not it follows the route exactly; the same seed refits the same members; the
gate is the user's to choose (unset, the agent says so); bad input is named.
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from test_imitation import DYNAMIC, STATIC, TINY  # the same tiny run: every stage, fast

import dpf_gym  # noqa: F401  (registers the ids)
from dpf_gym.agents import make_agent
from dpf_gym.agents.reset_info import agent_reset_info
from dpf_gym.cli import main
from dpf_gym.rl.wrappers import EVAL_SEED_START


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    pytest.importorskip("stable_baselines3")
    root = tmp_path_factory.mktemp("ensemble")
    residual, plain = root / "v5", root / "v4"
    assert main(["imitate", *TINY, "--encoder-version", "5", "--out", str(residual)]) == 0
    assert main(["imitate", *TINY, "--out", str(plain)]) == 0
    assert main(["ensemble", str(residual), "--members", "3", "--seed", "4", "--quiet"]) == 0
    return {"v5": residual, "v4": plain}


def _agent(model: Path, gate: float | None, env: gym.Env, layer: str = ":safety_filter=false"):
    """The policy alone by default (these tests look at its own actions), or ``layer``."""
    spec = f"rl:model_path={model}" + ("" if gate is None else f":ensemble_gate_std={gate}")
    return make_agent(spec + layer, env.observation_space, env.action_space)


def _members_mean(folder: Path, features: np.ndarray) -> np.ndarray:
    from stable_baselines3 import PPO

    names = json.loads((folder / "config.json").read_text())["ensemble"]["members"]
    outputs = [
        PPO.load(folder / name, device="cpu").predict(features, deterministic=True)[0]
        for name in names
    ]
    return np.mean(outputs, axis=0)


def test_the_gate_chooses_between_the_mean_correction_and_the_route(runs) -> None:
    folder = runs["v5"] / "ensemble"
    record = json.loads((folder / "config.json").read_text())
    assert record["ensemble"]["members"] == ["model.zip", "member_1.zip", "member_2.zip"]
    assert record["ensemble"]["gate_std"] is None
    env = gym.make(DYNAMIC)
    closed, opened = _agent(folder / "model.zip", 0.0, env), _agent(folder / "model.zip", 1e9, env)
    observation, info = env.reset(seed=EVAL_SEED_START)
    for agent in (closed, opened):
        agent.reset(observation, agent_reset_info(info))
    for _ in range(30):
        shut = closed.predict(observation)[0]
        route = closed.policy.encoder.route_direction
        np.testing.assert_allclose(shut, route, atol=1e-6)  # no agreement: the route alone
        action = opened.predict(observation)[0]
        features = opened.policy.encoder.encode(observation)
        want = opened.policy.encoder.decode_action(_members_mean(folder, features))
        np.testing.assert_allclose(action, want, atol=1e-5)  # agreement: the mean correction
        observation, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    assert closed.policy.gate_open == 0 and opened.policy.gate_open == opened.policy.steps > 0
    assert not np.allclose(action, opened.policy.encoder.route_direction)  # it corrects


def test_the_same_seed_refits_the_same_members(runs, tmp_path) -> None:
    import shutil

    from stable_baselines3 import PPO

    copy = tmp_path / "again"
    shutil.copytree(runs["v5"], copy, ignore=shutil.ignore_patterns("ensemble"))
    assert main(["ensemble", str(copy), "--members", "3", "--seed", "4", "--quiet"]) == 0
    for name in ("model.zip", "member_1.zip", "member_2.zip"):
        a = PPO.load(runs["v5"] / "ensemble" / name, device="cpu").policy.state_dict()
        b = PPO.load(copy / "ensemble" / name, device="cpu").policy.state_dict()
        assert all(np.array_equal(a[k].numpy(), b[k].numpy()) for k in a), name
    first = PPO.load(copy / "ensemble" / "model.zip", device="cpu").policy.state_dict()
    other = PPO.load(copy / "ensemble" / "member_1.zip", device="cpu").policy.state_dict()
    assert not all(np.array_equal(first[k].numpy(), other[k].numpy()) for k in first)


def test_an_unset_gate_is_named_when_the_agent_acts(runs) -> None:
    env = gym.make(STATIC)
    agent = _agent(runs["v5"] / "ensemble" / "model.zip", None, env)
    observation, info = env.reset(seed=EVAL_SEED_START)
    agent.reset(observation, agent_reset_info(info))
    with pytest.raises(ValueError, match="ensemble_gate_std"):
        agent.predict(observation)


def test_a_gate_for_a_single_policy_is_refused(runs) -> None:
    env = gym.make(STATIC)
    with pytest.raises(ValueError, match="single policy"):
        _agent(runs["v5"] / "model.zip", 0.1, env)
    with pytest.raises(ValueError, match="finite number >= 0"):
        _agent(runs["v5"] / "ensemble" / "model.zip", -1.0, env)


@pytest.mark.parametrize(
    ("which", "extra", "message"),
    [
        ("v4", [], "needs version 5"),
        ("v5", ["--members", "1"], "members must be an integer >= 2"),
        ("none", [], "does not exist"),
    ],
)
def test_bad_input_is_named(runs, tmp_path, capsys, which, extra, message) -> None:
    run_dir = runs[which] if which in runs else tmp_path / "no_run"
    assert main(["ensemble", str(run_dir), *extra, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.startswith("dpf-gym ensemble: error:")


def test_the_shipped_ensemble_corrects_where_it_trained_and_follows_the_route_elsewhere() -> None:
    pytest.importorskip("stable_baselines3")
    from dpf_gym.evaluation.env_specs import make_env
    from dpf_gym.rl.policy import describe_policy, shipped_general_policy, shipped_policy_by_stem
    from dpf_gym.seeds import split_seeds

    model_path = shipped_policy_by_stem("general_ensemble")
    assert shipped_general_policy() == model_path  # rl's default general policy
    assert "ensemble of 3 DAgger actors" in describe_policy(model_path)  # report.md says so
    record = json.loads(model_path.with_suffix(".config.json").read_text())
    gate = record["ensemble"]["gate_selection"]
    assert gate["seeds"]["split"] == "tune"
    means = gate["mean_success_rate"]
    assert record["ensemble"]["gate_std"] == gate["selected"] == float(max(means, key=means.get))
    trained = record["env_ids"]
    opened = {}
    for spec in ("dpf_gym/Dynamic300x150-v0", "Random-v0:movingai_map=room-32-32-4:cell_cm=25"):
        assert (spec in trained) == spec.startswith("dpf_gym/")  # room is held out
        env = make_env(spec)
        agent = make_agent(
            "rl:policy=general_ensemble:safety_filter=true",
            env.observation_space,
            env.action_space,
        )
        observation, info = env.reset(seed=int(split_seeds("tune", 1)[0]))
        agent.reset(observation, agent_reset_info(info))
        for _ in range(200):
            action, _ = agent.predict(observation)
            observation, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
        opened[spec] = agent.policy.gate_open / agent.policy.steps
    # where it trained the members agree on most steps; in a held-out world on few
    assert opened["dpf_gym/Dynamic300x150-v0"] > 0.5, opened
    assert opened["Random-v0:movingai_map=room-32-32-4:cell_cm=25"] < 0.2, opened


def test_a_missing_or_corrupt_member_is_named_when_loaded(runs, tmp_path) -> None:
    import shutil

    from dpf_gym.rl.policy import PolicyFileError, PolicyNotFoundError, load_policy

    folder = tmp_path / "ensemble"
    shutil.copytree(runs["v5"] / "ensemble", folder)
    space = gym.make(STATIC).observation_space
    (folder / "member_2.zip").write_bytes(b"not a zip")
    with pytest.raises(PolicyFileError, match="member_2.zip is not a zip archive"):
        load_policy(folder / "model.zip", space)
    (folder / "member_2.zip").unlink()
    with pytest.raises(PolicyNotFoundError, match="member_2.zip"):
        load_policy(folder / "model.zip", space)


def test_a_run_without_its_data_is_refused_by_name(runs, tmp_path, capsys) -> None:
    import shutil

    copy = tmp_path / "no_data"
    shutil.copytree(runs["v5"], copy, ignore=shutil.ignore_patterns("ensemble", "data"))
    assert main(["ensemble", str(copy), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "lacks its labelled steps" in err and "--no-save-data" in err
    assert not (copy / "ensemble").exists()  # nothing half-written


def test_an_ensemble_plays_through_the_safety_filter_unless_told_otherwise(runs) -> None:
    # its fallback, the route, ignores the bodies, so the refit records the filter as its layer
    folder = runs["v5"] / "ensemble"
    assert json.loads((folder / "config.json").read_text())["local_layer"] == "safety_filter"
    assert "local_layer" not in json.loads((runs["v5"] / "config.json").read_text())
    env = gym.make(DYNAMIC)
    model = folder / "model.zip"
    assert _agent(model, 0.03, env, layer="").safety_filter is True  # unset: as recorded
    assert _agent(model, 0.03, env).safety_filter is False  # rl:...:safety_filter=false
    assert _agent(runs["v5"] / "model.zip", None, env, layer="").safety_filter is False
    with pytest.raises(ValueError, match="must be true or false, or unset"):
        _agent(model, 0.03, env, layer=":safety_filter=maybe")


def test_a_corrupt_local_layer_entry_is_named(runs, tmp_path) -> None:
    import shutil

    from dpf_gym.rl.policy import PolicyFileError, load_policy

    folder = tmp_path / "ensemble"
    shutil.copytree(runs["v5"] / "ensemble", folder)
    record = json.loads((folder / "config.json").read_text())
    (folder / "config.json").write_text(json.dumps({**record, "local_layer": "bumper"}))
    with pytest.raises(PolicyFileError, match="local_layer='bumper'.*safety_filter"):
        load_policy(folder / "model.zip", gym.make(STATIC).observation_space)


def test_rl_plays_the_shipped_ensemble_through_the_filter_by_default() -> None:
    # what `rl` with no options does on an id without a specialised policy is the shielded
    # ensemble, episode for episode; alone (safety_filter=false) it drives otherwise
    pytest.importorskip("stable_baselines3")
    from dpf_gym.evaluation.plan import policy_ran
    from dpf_gym.evaluation.runner import run_episode
    from dpf_gym.seeds import split_seeds

    assert policy_ran("rl", DYNAMIC).endswith("through the shared safety filter")
    assert "through" not in policy_ran("rl:safety_filter=false", DYNAMIC)
    assert "through" not in policy_ran("rl", STATIC)  # the specialised policy plays alone
    differs = 0
    for seed in split_seeds("tune", 2):
        default, shielded, alone = (
            run_episode(DYNAMIC, "rl", int(seed), agent_params={"env_id": DYNAMIC, **p})
            for p in (
                {},
                {"policy": "general_ensemble", "safety_filter": True},
                {"safety_filter": False},
            )
        )
        same = ("outcome", "path_length_cm", "steps", "collisions", "min_clearance_cm")
        assert all(getattr(default, f) == getattr(shielded, f) for f in same), seed
        differs += (alone.path_length_cm, alone.steps) != (default.path_length_cm, default.steps)
    assert differs > 0
