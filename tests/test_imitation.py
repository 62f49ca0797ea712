"""DAgger from a planner (``dpf-gym imitate``, :mod:`dpf_gym.rl.imitation`)."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import dpf_gym  # noqa: F401  (registers the ids)
from dpf_gym.agents.reset_info import agent_reset_info
from dpf_gym.cli import main
from dpf_gym.rl.encoder import ObservationEncoder
from dpf_gym.rl.encoder_config import EncoderConfig
from dpf_gym.rl.wrappers import EVAL_SEED_START, REPORT_SEED_START

STATIC = "dpf_gym/Static300x150-v0"
DYNAMIC = "dpf_gym/Dynamic300x150-v0"
#: two worlds, a few short episodes, one DAgger round: every stage, nothing learnt
TINY = [
    "--env", STATIC, "--env", DYNAMIC, "--rounds", "1", "--expert-episodes", "2",
    "--round-episodes", "1", "--epochs", "2", "--selection-episodes", "1",
    "--report-episodes", "1", "--torch-threads", "1", "--quiet",
    "--env-kwargs", json.dumps({"max_episode_steps": 150}),
]  # fmt: skip


def _run(out: Path, workers: int) -> Path:
    assert main(["imitate", *TINY, "--workers", str(workers), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    pytest.importorskip("stable_baselines3")
    return _run(tmp_path_factory.mktemp("dagger") / "one_worker", workers=1)


def test_run_writes_a_general_model_its_record_and_curve(tiny_run: Path) -> None:
    config = json.loads((tiny_run / "config.json").read_text())
    assert config["status"] == "done" and config["trainer"] == "dagger"
    assert config["general"] is True and config["expert"] == "dpf_plus"
    assert config["env_ids"] == [STATIC, DYNAMIC]
    assert [r["driver"] for r in config["rounds"]] == ["expert", "student"]
    # round 1 aggregates: more labelled steps than round 0
    assert config["rounds"][1]["labelled_steps"] > config["rounds"][0]["labelled_steps"] > 0
    assert config["seeds"]["selection"]["first"] == EVAL_SEED_START
    per_env = config["results"]["final_eval_per_env"]
    assert [v["first_seed"] for v in per_env.values()] == [REPORT_SEED_START, REPORT_SEED_START + 1]
    assert (tiny_run / "model.zip").is_file() and (tiny_run / "rounds" / "round_1.zip").is_file()
    hyper = json.loads((tiny_run / "hyperparameters.json").read_text())
    assert hyper["algo"] == "dagger" and hyper["hyperparameters"]["rounds"] == 1
    curve = json.loads((tiny_run / "learning_curve.json").read_text())["evaluations"]
    assert [p["round"] for p in curve] == [0, 1] and (tiny_run / "learning_curve.png").is_file()
    assert config["command"].startswith("dpf-gym imitate --env")


def test_imitated_model_plays_as_the_rl_agent_and_compare_names_it(
    tiny_run: Path, tmp_path
) -> None:
    from dpf_gym.evaluation.runner import run_episode

    spec = f"rl:model_path={tiny_run / 'model.zip'}"
    record = run_episode("dpf_gym/Random-v0", spec, EVAL_SEED_START)  # a world it never saw
    assert record.steps > 0
    out = tmp_path / "results"
    argv = ["compare", "--env", "Dynamic300x150-v0", "--agents", f"astar,{spec}"]
    argv += ["--episodes", "1"]
    assert main([*argv, "--out", str(out), "--no-figures", "--quiet"]) == 0
    assert "DAgger from dpf_plus" in (out / "report.md").read_text()


def test_same_seed_gives_the_same_weights_and_data_for_any_worker_count(
    tiny_run: Path, tmp_path
) -> None:
    torch = pytest.importorskip("torch")
    from stable_baselines3 import PPO

    other = _run(tmp_path / "two_workers", workers=2)
    one = PPO.load(tiny_run / "model.zip", device="cpu").policy.state_dict()
    two = PPO.load(other / "model.zip", device="cpu").policy.state_dict()
    assert one.keys() == two.keys()
    for key in one:
        assert torch.equal(one[key], two[key]), key

    def rounds(run: Path) -> list[dict]:
        return [
            {k: v for k, v in r.items() if k != "wall_time_s"}
            for r in json.loads((run / "config.json").read_text())["rounds"]
        ]

    assert rounds(tiny_run) == rounds(other)


def test_the_student_drives_and_the_expert_labels() -> None:
    from dpf_gym.rl.actor import NumpyActor
    from dpf_gym.rl.imitation_data import EpisodeJob, play_episode

    env = gym.make(STATIC)
    _, info = env.reset(seed=EVAL_SEED_START)
    encoder = EncoderConfig.from_space(env.observation_space, 8.0, version=4, robot=info["robot"])
    width = ObservationEncoder(encoder).size
    standing = NumpyActor([(np.zeros((2, width)), np.zeros(2))])
    job = EpisodeJob(
        STATIC, EVAL_SEED_START, "dpf_plus", standing, encoder, {"max_episode_steps": 40}
    )
    outcome, _, features, labels = play_episode(job)
    assert outcome != "success" and len(features) == len(labels) == 40
    # the robot stood still (the student drove), so its encoded velocity (version 4: after
    # goal direction, goal distance, route direction and route distance) stays zero ...
    assert np.abs(features[:, 6:8]).max() == 0.0
    # ... while the expert, asked at every step, says go at full speed
    assert np.linalg.norm(labels, axis=1).min() > 0.9


def _version4_encoder() -> ObservationEncoder:
    env = gym.make(STATIC)
    _, info = env.reset(seed=0)
    return ObservationEncoder(
        EncoderConfig.from_space(env.observation_space, 8.0, version=4, robot=info["robot"])
    )


def _small_model(encoder: ObservationEncoder):
    """A small untrained SB3 PPO model (32 x 16, tanh) on the encoder's vector."""
    torch = pytest.importorskip("torch")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from dpf_gym.rl.wrappers import FlatObservation

    holder = DummyVecEnv([lambda: FlatObservation(gym.make(STATIC), encoder)])
    kwargs = {"net_arch": [32, 16], "activation_fn": torch.nn.Tanh}
    return PPO("MlpPolicy", holder, seed=3, policy_kwargs=kwargs, device="cpu")


def test_numpy_actor_acts_as_sb3_predict() -> None:
    pytest.importorskip("torch")
    from dpf_gym.rl.actor import NumpyActor

    encoder = _version4_encoder()
    model = _small_model(encoder)
    actor = NumpyActor.from_policy(model.policy)
    x = np.random.default_rng(0).normal(0.0, 2.0, (64, encoder.size)).astype(np.float32)
    expected, _ = model.predict(x, deterministic=True)
    np.testing.assert_allclose(actor(x), expected, atol=1e-5)


def test_the_fit_gathers_from_the_rounds_exactly_what_one_array_would_give() -> None:
    torch = pytest.importorskip("torch")
    from dpf_gym.rl.imitation_config import ImitationConfig
    from dpf_gym.rl.imitation_data import RoundData
    from dpf_gym.rl.imitation_fit import fit_actor

    encoder = _version4_encoder()
    rng = np.random.default_rng(1)
    sizes = (300, 7, 513)  # rounds of unequal length; a minibatch spans several
    rounds = [
        (
            rng.normal(0.0, 1.0, (k, encoder.size)).astype(np.float32),
            rng.uniform(-1.0, 1.0, (k, 2)).astype(np.float32),
        )
        for k in sizes
    ]
    split, whole = RoundData(), RoundData()
    for x, y in rounds:
        split.append(x, y)
    whole.append(np.concatenate([x for x, _ in rounds]), np.concatenate([y for _, y in rounds]))
    assert len(split) == len(whole) == sum(sizes)
    index = rng.permutation(sum(sizes))[:200]
    x_all, y_all = whole.features[0], whole.labels[0]
    for got, want in zip(split.rows(index), (x_all[index], y_all[index])):
        np.testing.assert_array_equal(got, want)  # the same rows, in the same order

    def fitted(data: RoundData) -> tuple[float, list]:
        model = _small_model(encoder)
        config = ImitationConfig(env_ids=(STATIC,), epochs=2, batch_size=64)
        loss = fit_actor(model.policy, data, config, torch.Generator().manual_seed(5))
        return loss, [p.detach().clone() for p in model.policy.parameters()]

    loss_split, weights_split = fitted(split)
    loss_whole, weights_whole = fitted(whole)
    assert loss_split == loss_whole
    for a, b in zip(weights_split, weights_whole):
        assert torch.equal(a, b)
    with pytest.raises(ValueError, match="feature rows against"):
        split.append(np.zeros((3, encoder.size), np.float32), np.zeros((2, 2), np.float32))


def test_cloning_the_planner_drives_the_static_map(tmp_path) -> None:
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "static"
    argv = ["imitate", "--env", STATIC, "--rounds", "0", "--expert-episodes", "12"]
    argv += ["--epochs", "30", "--selection-episodes", "4", "--report-episodes", "0"]
    assert main([*argv, "--torch-threads", "1", "--out", str(out), "--quiet"]) == 0
    selection = json.loads((out / "config.json").read_text())["results"]["selection_eval"]
    assert selection["per_env"][STATIC]["outcomes"].get("success", 0) >= 3, selection


def test_a_world_given_as_an_env_spec_is_learnt_in_and_recorded_by_its_canonical_name(
    tmp_path,
) -> None:
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "spec"
    argv = ["imitate", "--env", "Random-v0:width_cm=400:n_moving=1", "--rounds", "0"]
    argv += ["--expert-episodes", "1", "--epochs", "1", "--selection-episodes", "1"]
    argv += ["--report-episodes", "0", "--torch-threads", "1", "--env-kwargs"]
    argv += [json.dumps({"max_episode_steps": 100}), "--out", str(out), "--quiet"]
    assert main(argv) == 0
    record = json.loads((out / "config.json").read_text())
    name = "dpf_gym/Random-v0:n_moving=1:width_cm=400"
    assert record["env_ids"] == [name]
    assert record["worlds"][name]["width_cm"] == 400.0
    assert list(record["results"]["selection_eval"]["per_env"]) == [name]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--expert", "no_such_agent"], "unknown expert 'no_such_agent'"),
        (["--expert", "oracle"], "privileged"),
        (["--expert", "dpf_plus:no_such_field=1"], "no_such_field"),
        (["--env", STATIC], "env ids repeat"),
        (["--env", "dpf_gym/Nope-v0"], "unknown env id 'dpf_gym/Nope-v0'"),
        (["--env", "Random-v0:no_such_option=1"], "no_such_option"),
        (["--env", "Random-v0:n_moving"], "is not KEY=VALUE"),
        (["--net-arch", "64,0"], "net_arch"),
        (["--encoder-version", "2"], "map-general encoder"),
        (["--encoder-version", "3", "--route-line-of-sight"], "needs encoder version 4 or 5"),
        (["--epochs", "0"], "epochs must be an integer >= 1"),
        (["--learning-rate", "nan"], "learning_rate"),
        (["--final-learning-rate", "0.01"], "anneals down"),
        (["--seed", "1000000"], "training seed range"),
    ],
)
def test_bad_input_is_named_before_any_episode(tmp_path, capsys, argv, message) -> None:
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "run"
    assert main(["imitate", "--env", STATIC, *argv, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not (out / "config.json").exists()


def test_a_run_with_the_route_clipped_to_line_of_sight_records_and_plays_it(tmp_path) -> None:
    pytest.importorskip("stable_baselines3")
    from dpf_gym.rl.policy import load_policy

    out = tmp_path / "sight"
    argv = ["imitate", "--env", STATIC, "--rounds", "0", "--expert-episodes", "1"]
    argv += ["--epochs", "1", "--selection-episodes", "1", "--report-episodes", "0"]
    argv += ["--torch-threads", "1", "--route-line-of-sight", "--quiet"]
    argv += ["--env-kwargs", json.dumps({"max_episode_steps": 100}), "--out", str(out)]
    assert main(argv) == 0
    record = json.loads((out / "config.json").read_text())
    assert record["encoder"]["route_line_of_sight"] is True
    assert "--route-line-of-sight" in record["command"]
    env = gym.make(STATIC)
    policy = load_policy(out / "model.zip", env.observation_space)
    assert policy.encoder.config.route_line_of_sight is True  # the agent encodes as trained
    observation, info = env.reset(seed=EVAL_SEED_START)
    policy.reset(agent_reset_info(info))
    assert np.all(np.isfinite(policy.act(observation)))


def test_a_folder_holding_a_run_is_not_overwritten(tiny_run: Path, capsys) -> None:
    before = (tiny_run / "config.json").read_text()
    assert main(["imitate", *TINY, "--out", str(tiny_run)]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert (tiny_run / "config.json").read_text() == before


def test_rl_policy_parameter_plays_a_shipped_policy_by_name() -> None:
    pytest.importorskip("stable_baselines3")
    from dpf_gym.agents import make_agent
    from dpf_gym.rl.policy import PolicyNotFoundError, shipped_policies

    env = gym.make(STATIC)
    spaces = (env.observation_space, env.action_space)
    stem = shipped_policies()[STATIC].name[: -len(".zip")]
    # on another id than its own, by name: the specialised static policy on a dynamic map
    agent = make_agent(f"rl:policy={stem}", *spaces, env_id=DYNAMIC, allow_other_env=True)
    assert agent.model_path == str(shipped_policies()[STATIC])
    with pytest.raises(PolicyNotFoundError, match=r"no such shipped policy; shipped: \[.*"):
        make_agent("rl:policy=no_such_policy", *spaces, env_id=STATIC)
    with pytest.raises(ValueError, match="give one of them"):
        make_agent(f"rl:policy={stem}:general=true", *spaces, env_id=STATIC)


def _weights(run: Path) -> dict:
    from stable_baselines3 import PPO

    return PPO.load(run / "model.zip", device="cpu").policy.state_dict()


def _rounds(run: Path) -> list[dict]:
    return [
        {k: v for k, v in r.items() if k != "wall_time_s"}
        for r in json.loads((run / "config.json").read_text())["rounds"]
    ]


def test_an_extended_or_interrupted_run_resumes_to_the_uninterrupted_result(
    tiny_run: Path, tmp_path
) -> None:
    torch = pytest.importorskip("torch")
    import shutil

    # the whole run, two rounds after round 0
    whole = tmp_path / "whole"
    argv = ["imitate", *TINY, "--workers", "1"]
    assert main([*argv, "--rounds", "2", "--out", str(whole)]) == 0
    # the one-round run extended to two
    extended = tmp_path / "extended"
    shutil.copytree(tiny_run, extended)
    assert main(["imitate", "--resume", "--rounds", "2", "--out", str(extended), "--quiet"]) == 0
    # an interruption after round 1 of the two-round run: its last round was never recorded
    interrupted = tmp_path / "interrupted"
    shutil.copytree(whole, interrupted)
    record = json.loads((interrupted / "config.json").read_text())
    record["rounds"], record["status"] = record["rounds"][:2], "training"
    del record["results"]
    (interrupted / "config.json").write_text(json.dumps(record))
    (interrupted / "model.zip").unlink()
    (interrupted / "data" / "round_2.npz").unlink()
    assert main(["imitate", "--resume", "--out", str(interrupted), "--quiet"]) == 0
    want = _weights(whole)
    for run in (extended, interrupted):
        assert _rounds(run) == _rounds(whole)
        got = _weights(run)
        for key in want:
            assert torch.equal(want[key], got[key]), (run.name, key)
        assert json.loads((run / "config.json").read_text())["resumed"]


def test_resume_refuses_what_it_cannot_continue_and_names_it(
    tiny_run: Path, tmp_path, capsys
) -> None:
    pytest.importorskip("stable_baselines3")
    import shutil

    def refused(out: Path, *extra: str) -> str:
        assert main(["imitate", "--resume", "--out", str(out), *extra]) == 2
        return capsys.readouterr().err

    assert "finished all its 1 rounds" in refused(tiny_run)
    assert "--epochs 3 differs from its 2" in refused(tiny_run, "--rounds", "2", "--epochs", "3")
    assert "leave out --env" in refused(tiny_run, "--env", STATIC)
    assert "does not exist" in refused(tmp_path / "nothing_here")
    before = (tiny_run / "config.json").read_text()
    broken = tmp_path / "broken"
    shutil.copytree(tiny_run, broken)
    (broken / "data" / "round_1.npz").write_bytes(b"not an npz")
    assert "round_1.npz is corrupt" in refused(broken, "--rounds", "2")
    (broken / "data" / "round_1.npz").unlink()
    assert "round_1.npz is missing" in refused(broken, "--rounds", "2")
    assert (tiny_run / "config.json").read_text() == before


def _route_follower(encoder: EncoderConfig) -> object:
    """A student that drives the route direction of version 4 (features 3:5) at full speed:
    blind to the bodies, so it meets Dynamic300x150's crossing body."""
    from dpf_gym.rl.actor import NumpyActor

    weights = np.zeros((2, ObservationEncoder(encoder).size))
    weights[0, 3] = weights[1, 4] = 1.0
    return NumpyActor([(weights, np.zeros(2))])


def test_a_student_through_the_safety_filter_meets_the_body_without_contact() -> None:
    from dpf_gym.rl.imitation_data import EpisodeJob, play_episode

    env = gym.make(DYNAMIC)
    _, info = env.reset(seed=EVAL_SEED_START)
    encoder = EncoderConfig.from_space(env.observation_space, 8.0, version=4, robot=info["robot"])
    student = _route_follower(encoder)
    for seed in (EVAL_SEED_START, EVAL_SEED_START + 1):
        alone = play_episode(EpisodeJob(DYNAMIC, seed, "dpf_plus", student, encoder, {}, False))
        shielded = play_episode(EpisodeJob(DYNAMIC, seed, "dpf_plus", student, encoder, {}, True))
        assert alone[0] == "collision"
        assert shielded[0] == "success"
        # the expert labelled every step the filtered student drove, the stops included
        assert len(shielded[2]) == len(shielded[3]) > len(alone[2])


def test_a_resumed_run_may_drive_its_later_rounds_through_the_safety_filter(tmp_path) -> None:
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "run"
    assert main(["imitate", *TINY, "--workers", "1", "--out", str(out)]) == 0
    # round 0 selected unfiltered at a perfect score, which no filtered round can beat
    path = out / "config.json"
    record = json.loads(path.read_text())
    record["rounds"][0]["selection"]["success_rate"] = 1.0
    path.write_text(json.dumps(record))
    argv = ["imitate", "--resume", "--rounds", "2", "--student-safety-filter"]
    assert main([*argv, "--out", str(out), "--quiet"]) == 0
    record = json.loads((out / "config.json").read_text())
    drivers = [entry["driver"] for entry in record["rounds"]]
    assert drivers == ["expert", "student", "student through the safety filter"]
    # only the round selected through the filter competes with the filtered selection
    assert record["results"]["selected_round"] == 2, record["rounds"][2]["selection"]
    assert record["imitation"]["student_safety_filter"] is True
    assert "--student-safety-filter" in record["command"]
