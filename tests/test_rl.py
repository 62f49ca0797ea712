"""RL baselines: the training CLI end to end, the RL agent, shipped policies, clear errors."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import dpf_gym  # noqa: F401  (registers the ids)
from dpf_gym.cli import main
from dpf_gym.rl.encoder import ObservationEncoder
from dpf_gym.rl.encoder_config import EncoderConfig
from dpf_gym.rl.policy import PolicyFileError, PolicyNotFoundError, shipped_policies
from dpf_gym.rl.route_features import coarse_occupancy
from dpf_gym.rl.wrappers import (
    EVAL_SEED_START,
    REPORT_SEED_START,
    TRAIN_SEED_END,
    ClearanceShaping,
    FlatObservation,
    TrainingSeeds,
    WorldCycle,
)

STATIC = "dpf_gym/Static300x150-v0"
DYNAMIC = "dpf_gym/Dynamic600x600-v0"
SHIPPED_IDS = (STATIC, DYNAMIC)
#: gym.make argument: short episodes keep the tiny runs' evaluations fast
SHORT_EPISODES = {"max_episode_steps": 200}
#: a few hundred steps of PPO: enough to exercise every stage, not to learn
TINY = [
    "--algo-kwargs",
    json.dumps({"n_steps": 128, "batch_size": 64, "n_epochs": 1}),
    "--timesteps",
    "256",
    "--eval-episodes",
    "1",
    "--final-eval-episodes",
    "1",
    "--no-progress-bar",
    "--quiet",
]


def make_rl_agent(env: gym.Env, **params):
    """The RL agent through the registry when it exists (another engineer's module)."""
    try:
        from dpf_gym.agents import make_agent
    except ImportError:
        from dpf_gym.rl.agent import RLAgent

        return RLAgent(env.observation_space, env.action_space, **params)
    return make_agent("rl", env.observation_space, env.action_space, **params)


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory) -> Path:
    """A tiny training run through the CLI (single DummyVecEnv worker)."""
    pytest.importorskip("stable_baselines3")
    out = tmp_path_factory.mktemp("run") / "static"
    argv = ["train", "--env", STATIC, "--n-envs", "1", "--out", str(out)]
    argv += ["--env-kwargs", json.dumps(SHORT_EPISODES), *TINY]
    assert main(argv) == 0
    return out


@pytest.fixture(scope="module")
def sixteen_beam_run(tmp_path_factory) -> Path:
    """A tiny run on n_beams=16 through two SubprocVecEnv workers (ids made in subprocesses)."""
    pytest.importorskip("stable_baselines3")
    out = tmp_path_factory.mktemp("run") / "beams16"
    argv = ["train", "--env", STATIC, "--n-envs", "2", "--vec-env", "subproc", "--out", str(out)]
    argv += ["--env-kwargs", json.dumps({"n_beams": 16, **SHORT_EPISODES}), *TINY]
    assert main(argv) == 0
    return out


# -- training through the CLI --------------------------------------------------------------
def test_cli_training_writes_model_config_statistics_and_curve(trained_run: Path) -> None:
    for name in ("model.zip", "config.json", "vecnormalize.pkl", "learning_curve.json"):
        assert (trained_run / name).is_file(), name
    config = json.loads((trained_run / "config.json").read_text())
    assert config["env_id"] == STATIC and config["algo"] == "ppo"
    assert not any(key.startswith("risk_") for key in config)  # no risk shaping, no fields
    assert config["status"] == "done"
    assert config["resolved"]["hyperparameters"]["n_steps"] == 128
    final = config["results"]["final_eval"]
    assert final["episodes"] == 1 and final["first_seed"] == REPORT_SEED_START
    curve = json.loads((trained_run / "learning_curve.json").read_text())["evaluations"]
    assert curve[0]["timesteps"] == 0 and curve[-1]["timesteps"] >= 256
    assert all(0.0 <= point["success_rate"] <= 1.0 for point in curve)
    assert any((trained_run / "checkpoints").glob("*.zip"))


def test_cli_trained_model_loads_as_agent_and_acts(trained_run: Path) -> None:
    env = gym.make(STATIC)
    agent = make_rl_agent(env, model_path=str(trained_run / "model.zip"))
    assert agent.name == "rl"
    observation, info = env.reset(seed=EVAL_SEED_START)
    agent.reset(observation, info)
    for _ in range(20):
        action, _ = agent.predict(observation)
        assert env.action_space.contains(action)
        observation, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    stats = agent.stats()
    assert stats["nodes_expanded"] == 0 and stats["plan_time_s"] > 0.0


def test_cli_subprocess_workers_train_with_env_overrides(sixteen_beam_run: Path) -> None:
    config = json.loads((sixteen_beam_run / "config.json").read_text())
    assert config["resolved"]["vec_env"] == "subproc"
    assert config["env_kwargs"] == {"n_beams": 16, **SHORT_EPISODES}
    assert config["observation_signature"]["lidar"] == [16]
    env = gym.make(STATIC, n_beams=16)
    agent = make_rl_agent(env, model_path=str(sixteen_beam_run / "model.zip"))
    observation, info = env.reset(seed=0)
    agent.reset(observation, info)
    assert env.action_space.contains(agent.predict(observation)[0])


def test_cli_continues_a_run_with_init_from(trained_run: Path, tmp_path) -> None:
    out = tmp_path / "continued"
    argv = ["train", "--env", STATIC, "--n-envs", "1", "--out", str(out), "--seed", "7"]
    argv += ["--init-from", str(trained_run), "--env-kwargs", json.dumps(SHORT_EPISODES), *TINY]
    assert main(argv) == 0
    config = json.loads((out / "config.json").read_text())
    before = json.loads((trained_run / "config.json").read_text())["results"]
    assert config["init_from"]["timesteps"] == before["timesteps_trained"]
    assert config["results"]["timesteps_trained"] >= before["timesteps_trained"] + 256
    curve = json.loads((out / "learning_curve.json").read_text())["evaluations"]
    assert curve[0]["run"] == "init" and curve[0]["timesteps"] == 0  # earlier history first
    assert curve[-1]["timesteps"] == config["results"]["timesteps_trained"]


def test_cli_init_from_refuses_other_env_settings(trained_run: Path, tmp_path, capsys) -> None:
    pytest.importorskip("stable_baselines3")
    argv = ["train", "--env", STATIC, "--init-from", str(trained_run), "--out", str(tmp_path)]
    assert main([*argv, "--env-kwargs", '{"max_episode_steps": 300}']) == 2
    assert "env_kwargs" in capsys.readouterr().err


def test_init_from_accepts_other_reward_terms_only(trained_run: Path) -> None:
    # a reward curriculum: a later stage may weigh collisions more, nothing else may change
    from dpf_gym.rl.train_config import TrainConfig, TrainConfigError
    from dpf_gym.rl.train_validation import check_init_from

    same = dict(SHORT_EPISODES)
    harsher = {**same, "collision_penalty": 60.0, "goal_bonus": 5.0}
    stage = TrainConfig(env_id=STATIC, init_from=str(trained_run), env_kwargs=harsher)
    assert check_init_from(stage)["env_kwargs"] == same
    # so may the training-only shaping terms (they are reward terms too)
    shaped = dataclasses.replace(
        stage, clearance_penalty=0.5, clearance_margin_cm=8.0, risk_penalty=1.0, risk_margin_cm=4.0
    )
    assert check_init_from(shaped)["env_kwargs"] == same
    other_world = {**harsher, "n_beams": 16}
    with pytest.raises(TrainConfigError, match="only the reward terms"):
        check_init_from(
            TrainConfig(env_id=STATIC, init_from=str(trained_run), env_kwargs=other_world)
        )


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--env", STATIC, "--algo", "dqn"], "unknown algorithm 'dqn'"),
        (["--env", "dpf_gym/Nowhere-v0"], "unknown env id 'dpf_gym/Nowhere-v0'"),
        (["--env", STATIC, "--timesteps", "0"], "must be a positive integer"),
        (["--env", STATIC, "--timesteps", "-5"], "must be a positive integer"),
        (["--env", STATIC, "--env-kwargs", '{"n_beamz": 3}'], "n_beamz"),
        (["--env", STATIC, "--seed", str(EVAL_SEED_START)], "reserved for evaluation"),
        (["--env", STATIC, "--env", DYNAMIC], "pass --encoder-version 3 or 4 (got 1)"),
        (["--env", STATIC, "--env", DYNAMIC, "--encoder-version", "2"], "(got 2)"),
        (["--env", STATIC, "--env", STATIC, "--encoder-version", "3"], "env ids repeat"),
        # a plain id as compare takes it is the registered one: the repeat is caught
        (["--env", STATIC, "--env", "Static300x150-v0", "--encoder-version", "3"], "repeat"),
        (["--env", "Random-v0:n_moving=2"], "give the options with --env-kwargs"),
        (["--env", STATIC, "--encoder-version", "5"], "dpf-gym imitate --encoder-version 5"),
        (
            ["--env", STATIC, "--env", DYNAMIC, "--encoder-version", "3"]
            + ["--env-kwargs", '{"n_beams": 16}', "--env", "dpf_gym/Nowhere-v0"],
            "unknown env id 'dpf_gym/Nowhere-v0'",
        ),
    ],
)
def test_cli_bad_input_fails_before_work_starts(tmp_path, capsys, argv, message) -> None:
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "never"
    assert main(["train", *argv, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


# -- shipped policies ----------------------------------------------------------------------
#: the specialised policies shipped, by stem (the 600x600 one is superseded by the general
#: policy, which does better there on tune, and plays by name)
SPECIALISED = {STATIC: "static300x150_ppo", DYNAMIC: "dynamic600x600_ppo"}


def test_policies_are_shipped_for_both_paper_maps() -> None:
    from dpf_gym.rl.policy import shipped_general_policy, shipped_policy_by_stem

    assert set(shipped_policies()) == {STATIC}
    for env_id, stem in SPECIALISED.items():
        config = json.loads(shipped_policy_by_stem(stem).with_suffix(".config.json").read_text())
        assert config["env_id"] == env_id and not config.get("general")
    superseded = json.loads(
        shipped_policy_by_stem(SPECIALISED[DYNAMIC]).with_suffix(".config.json").read_text()
    )
    assert superseded["superseded_by"].startswith("general_ensemble")
    # so the rl agent plays the general policy on the 600x600 map, the specialised one by name
    env = gym.make(DYNAMIC)
    assert make_rl_agent(env, env_id=DYNAMIC).model_path == str(shipped_general_policy())
    by_name = make_rl_agent(env, env_id=DYNAMIC, policy=SPECIALISED[DYNAMIC])
    assert by_name.model_path == str(shipped_policy_by_stem(SPECIALISED[DYNAMIC]))


@pytest.mark.parametrize("env_id", SHIPPED_IDS)
def test_shipped_policy_loads_by_env_id_and_acts_deterministically(env_id: str) -> None:
    pytest.importorskip("stable_baselines3")
    env = gym.make(env_id)
    agent = make_rl_agent(env, env_id=env_id)
    observation, info = env.reset(seed=REPORT_SEED_START)
    agent.reset(observation, info)
    for _ in range(30):
        action, _ = agent.predict(observation)
        assert env.action_space.contains(action)
        again, _ = agent.predict(observation)
        np.testing.assert_array_equal(action, again)
        observation, _, terminated, truncated, _ = env.step(action)
        assert not (terminated or truncated)


@pytest.mark.parametrize("env_id", SHIPPED_IDS)
def test_shipped_policy_reproduces_its_recorded_held_out_evaluation(env_id: str) -> None:
    # the success rate the policy file claims (100 held-out test seeds) must lie within the
    # Wilson 95% interval of what the shipped policy does on the first 20 of those seeds
    pytest.importorskip("stable_baselines3")
    from dpf_gym.evaluation.runner import run_episode
    from dpf_gym.evaluation.stats import wilson_interval
    from dpf_gym.rl.policy import shipped_policy_by_stem

    stem = SPECIALISED[env_id]
    config_path = shipped_policy_by_stem(stem).with_suffix(".config.json")
    config = json.loads(config_path.read_text())
    final = config["results"]["final_eval"]
    assert final["episodes"] == 100 and final["first_seed"] == REPORT_SEED_START
    env = gym.make(env_id)
    seeds = range(REPORT_SEED_START, REPORT_SEED_START + 20)
    params = {"env_id": env_id, "policy": stem}
    outcomes = [run_episode(env_id, "rl", s, agent_params=params, env=env).outcome for s in seeds]
    low, high = wilson_interval(outcomes.count("success"), len(outcomes))
    assert low <= final["success_rate"] <= high, (outcomes, final["success_rate"])
    curve_path = config_path.with_name(config_path.name.replace(".config.", ".learning_curve."))
    assert json.loads(curve_path.read_text())["evaluations"]


@pytest.mark.parametrize("stem", ["general_dagger", "general_ppo"])
def test_shipped_general_policy_replays_its_recorded_report_and_plays_unshipped_ids(
    stem: str,
) -> None:
    pytest.importorskip("stable_baselines3")
    from dpf_gym.rl.evaluation import evaluate_over_envs
    from dpf_gym.rl.policy import load_policy, shipped_general_policy, shipped_policy_by_stem

    model_path = shipped_policy_by_stem(stem)
    config = json.loads(model_path.with_suffix(".config.json").read_text())
    assert config["general"] is True and config["encoder"]["version"] == 4
    assert config["results"]["tune_selection"]["seeds"]["split"] == "tune"
    assert shipped_general_policy() != model_path  # plays by name (rl:policy=STEM) only
    # its recorded report (seed i on id i mod n) replays exactly
    env_ids = config["env_ids"]
    recorded = config["results"]["final_eval_per_env"]
    count = config.get("final_eval_episodes") or config["seeds"]["report"]["episodes"]
    seeds = range(REPORT_SEED_START, REPORT_SEED_START + count)
    policy = load_policy(model_path, gym.make(env_ids[0]).observation_space)
    _, per_env = evaluate_over_envs(
        policy.act, env_ids, seeds, env_kwargs=config["env_kwargs"], on_reset=policy.reset
    )
    for env_id in env_ids:
        assert dict(per_env[env_id].outcomes) == recorded[env_id]["outcomes"], env_id


def test_rl_plays_the_shipped_ensemble_where_no_specialised_policy_is() -> None:
    from dpf_gym.rl.policy import shipped_general_policy, shipped_policy_by_stem

    ensemble = shipped_policy_by_stem("general_ensemble")
    config = json.loads(ensemble.with_suffix(".config.json").read_text())
    assert shipped_general_policy() == ensemble and config["expert"] == "dpf_plus"
    assert config["general"] is True and config["encoder"]["version"] == 5
    assert config["local_layer"] == "safety_filter"
    for env_id in (DYNAMIC, "dpf_gym/Dynamic300x150-v0", "dpf_gym/Random-v0"):
        agent = make_rl_agent(gym.make(env_id), env_id=env_id)
        assert agent.model_path == str(ensemble) and agent.safety_filter
    static = make_rl_agent(gym.make(STATIC), env_id=STATIC)
    assert static.model_path == str(shipped_policy_by_stem(SPECIALISED[STATIC]))
    assert not static.safety_filter  # a policy that records no layer plays alone


def test_shipped_static_policy_reaches_the_goal() -> None:
    pytest.importorskip("stable_baselines3")
    from dpf_gym.rl.evaluation import evaluate_on_seeds

    env = gym.make(STATIC)
    agent = make_rl_agent(env, env_id=STATIC)
    seeds = [REPORT_SEED_START + i for i in range(10)]
    result = evaluate_on_seeds(lambda obs: agent.predict(obs)[0], STATIC, seeds, env=env)
    assert result.success_rate >= 0.8, result.outcomes


def test_unshipped_env_id_without_a_general_policy_names_the_ids_that_have_one(
    trained_run: Path, tmp_path
) -> None:
    from dpf_gym.rl.policy import shipped_policy_path
    from dpf_gym.rl.provenance import export_policy

    export_policy(trained_run, tmp_path, "static_tiny")  # one specialised policy, no general
    assert shipped_policy_path(STATIC, tmp_path) == tmp_path / "static_tiny.zip"
    with pytest.raises(PolicyNotFoundError, match="Static300x150-v0") as error:
        shipped_policy_path("dpf_gym/Random-v0", tmp_path)
    assert "dpf_gym/Random-v0" in str(error.value) and "general" in str(error.value)


def test_rl_agent_runs_torch_on_one_thread_unless_told_otherwise(trained_run: Path) -> None:
    torch = pytest.importorskip("torch")
    env = gym.make(STATIC)
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        make_rl_agent(env, model_path=str(trained_run / "model.zip"))
        assert torch.get_num_threads() == 1  # what training used; the fastest for small MLPs
        torch.set_num_threads(2)
        make_rl_agent(env, model_path=str(trained_run / "model.zip"), torch_threads=0)
        assert torch.get_num_threads() == 2  # 0: left alone
        with pytest.raises(ValueError, match="torch_threads"):
            make_rl_agent(env, model_path=str(trained_run / "model.zip"), torch_threads=-1)
    finally:
        torch.set_num_threads(before)


def test_general_flag_and_a_model_path_together_are_refused(trained_run: Path) -> None:
    env = gym.make(STATIC)
    with pytest.raises(ValueError, match="general=True.*model_path"):
        make_rl_agent(env, general=True, model_path=str(trained_run / "model.zip"))


def test_agent_without_env_id_or_model_path_says_what_it_needs() -> None:
    env = gym.make(STATIC)
    with pytest.raises(ValueError, match="env_id"):
        make_rl_agent(env)


# -- bad model files -----------------------------------------------------------------------
def test_missing_model_file_is_named(tmp_path) -> None:
    env = gym.make(STATIC)
    missing = tmp_path / "nothing.zip"
    with pytest.raises(FileNotFoundError, match="nothing.zip"):
        make_rl_agent(env, model_path=str(missing))


def test_corrupt_zip_is_named(trained_run: Path, tmp_path) -> None:
    shutil.copyfile(trained_run / "config.json", tmp_path / "config.json")
    corrupt = tmp_path / "model.zip"
    data = (trained_run / "model.zip").read_bytes()
    corrupt.write_bytes(data[: len(data) // 2])  # truncated download
    env = gym.make(STATIC)
    with pytest.raises(PolicyFileError, match="not a zip") as error:
        make_rl_agent(env, model_path=str(corrupt))
    assert str(corrupt) in str(error.value)


def test_zip_that_is_not_a_model_is_named(trained_run: Path, tmp_path) -> None:
    shutil.copyfile(trained_run / "config.json", tmp_path / "config.json")
    bogus = tmp_path / "model.zip"
    with zipfile.ZipFile(bogus, "w") as archive:
        archive.writestr("readme.txt", "not a policy")
    env = gym.make(STATIC)
    with pytest.raises(PolicyFileError, match="not a readable stable-baselines3 PPO") as error:
        make_rl_agent(env, model_path=str(bogus))
    assert str(bogus) in str(error.value)


def test_model_without_its_configuration_is_refused(trained_run: Path, tmp_path) -> None:
    alone = tmp_path / "alone.zip"
    shutil.copyfile(trained_run / "model.zip", alone)
    env = gym.make(STATIC)
    with pytest.raises(PolicyFileError, match="no configuration JSON"):
        make_rl_agent(env, model_path=str(alone))


def test_model_trained_on_other_observations_names_the_mismatch(sixteen_beam_run: Path) -> None:
    env = gym.make(STATIC)  # 32 beams
    with pytest.raises(PolicyFileError, match=r"lidar: trained on shape \(16,\)") as error:
        make_rl_agent(env, model_path=str(sixteen_beam_run / "model.zip"))
    assert "(32,)" in str(error.value) and "model.zip" in str(error.value)


def test_missing_stable_baselines3_says_how_to_install(trained_run: Path, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # import now fails
    env = gym.make(STATIC)
    with pytest.raises(ImportError, match=r"pip install dpf_gym\[rl\]"):
        make_rl_agent(env, model_path=str(trained_run / "model.zip"))


def test_without_sb3_or_torch_the_package_imports_and_rl_says_how_to_install() -> None:
    code = (
        "import sys; sys.modules['stable_baselines3'] = None; sys.modules['torch'] = None\n"
        "import gymnasium as gym\n"
        "import dpf_gym.evaluation, dpf_gym.commands.train\n"
        "from dpf_gym.agents import make_agent\n"
        f"env = gym.make({STATIC!r})\n"
        "try:\n"
        f"    make_agent('rl', env.observation_space, env.action_space, env_id={STATIC!r})\n"
        "except ImportError as error:\n"
        "    assert 'pip install dpf_gym[rl]' in str(error), error\n"
        "else:\n"
        "    raise AssertionError('the rl agent was built without stable-baselines3')\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_rl_by_name_without_its_package_says_which_import_registers_it() -> None:
    code = (
        "import gymnasium as gym\n"
        "from dpf_gym.agents import AgentSpecError, make_agent\n"
        f"env = gym.make({STATIC!r})\n"
        "for name in ('rl', 'rl:deterministic=true'):\n"
        "    try:\n"
        "        make_agent(name, env.observation_space, env.action_space)\n"
        "    except AgentSpecError as error:\n"
        "        assert '`import dpf_gym.rl` registers it' in str(error), error\n"
        "    else:\n"
        "        raise AssertionError(f'{name} was built without dpf_gym.rl imported')\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_registering_an_agent_name_twice_is_refused_by_name() -> None:
    from dpf_gym.agents import AGENTS, register_agent
    from dpf_gym.rl.agent import RLAgent

    register_agent("rl", RLAgent)  # the same class again: nothing changes
    assert AGENTS["rl"] is RLAgent
    with pytest.raises(ValueError, match="'astar' is taken by AStarAgent"):
        register_agent("astar", RLAgent)
    with pytest.raises(ValueError, match="without ':'"):
        register_agent("rl:x", RLAgent)
    with pytest.raises(ValueError, match="not an Agent subclass"):
        register_agent("mine", object)


# -- observation encoding and seeds --------------------------------------------------------
@pytest.mark.parametrize("env_id", SHIPPED_IDS)
def test_encoder_scales_observations_to_unit_range(env_id: str) -> None:
    env = gym.make(env_id)
    encoder = ObservationEncoder(EncoderConfig.from_space(env.observation_space))
    wrapped = FlatObservation(gym.make(env_id), encoder)
    observation, _ = env.reset(seed=3)
    flat, _ = wrapped.reset(seed=3)
    np.testing.assert_array_equal(flat, encoder.encode(observation))  # agent == training
    assert wrapped.observation_space.contains(flat)
    for _ in range(50):
        flat, *_ = wrapped.step(np.array([0.5, 0.5], np.float32))
        assert np.all(np.abs(flat) <= 1.5)


def test_encoder_refuses_other_sensor_shapes() -> None:
    encoder = ObservationEncoder(EncoderConfig.from_space(gym.make(STATIC).observation_space))
    with pytest.raises(ValueError, match=r"lidar \(16,\)"):
        FlatObservation(gym.make(STATIC, n_beams=16), encoder)


class _RecordSeeds(gym.Wrapper):
    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.seeds: list[int | None] = []

    def reset(self, *, seed=None, options=None):
        self.seeds.append(seed)
        return self.env.reset(seed=seed, options=options)


def test_training_seeds_are_explicit_and_stay_below_the_evaluation_range() -> None:
    recorder = _RecordSeeds(gym.make(STATIC))
    env = TrainingSeeds(recorder, base_seed=TRAIN_SEED_END - 3, rank=1, n_envs=2)
    for _ in range(4):
        env.reset()
    # worker 1 of 2: base + 1, then every second seed, wrapping inside the training range
    assert recorder.seeds == [TRAIN_SEED_END - 2, 0, 2, 4]
    env.reset(seed=10)  # SB3 seeds each worker once
    env.reset()
    assert recorder.seeds[-2:] == [10, 12]
    with pytest.raises(ValueError, match="outside the training range"):
        env.reset(seed=EVAL_SEED_START)


def test_clearance_shaping_penalises_only_near_obstacles() -> None:
    env = ClearanceShaping(gym.make(STATIC), penalty=1.0, margin_cm=5.0)
    env.reset(seed=0)  # start near (20, 20): 10 cm from the walls
    terms = []
    for _ in range(30):
        _, reward, terminated, _, info = env.step(np.array([-1.0, 0.0], np.float32))
        terms.append(info["reward_terms"]["clearance"])
        assert reward == pytest.approx(sum(info["reward_terms"].values()))
        if terminated:
            break
    assert terms[0] == 0.0  # ~9 cm from the wall: outside the margin
    assert min(terms) < -0.5  # driving into the wall costs up to the full penalty
    assert all(-1.0 <= term <= 0.0 for term in terms)


# -- encoder version 2: closest-approach features ------------------------------------------
def _hand_made_observation() -> dict[str, np.ndarray]:
    """Robot at (100, 100) driving +x at full speed towards a goal at (400, 100); one body
    80 cm ahead and 40 cm below, moving +y at 4 cm/s; one padding row."""
    return {
        "position": np.array([100.0, 100.0], np.float32),
        "velocity": np.array([8.0, 0.0], np.float32),
        "goal": np.array([400.0, 100.0], np.float32),
        "lidar": np.full(4, 150.0, np.float32),
        "obstacles_rel_pos": np.array([[80.0, -40.0], [0.0, 0.0]], np.float32),
        "obstacles_vel": np.array([[0.0, 4.0], [0.0, 0.0]], np.float32),
        "obstacles_radius": np.array([10.0, 0.0], np.float32),
        "obstacles_mask": np.array([1.0, 0.0], np.float32),
    }


def test_encoder_v2_closest_approach_features_on_a_hand_made_observation() -> None:
    base = EncoderConfig(600.0, 600.0, 150.0, 150.0, 8.0, n_beams=4, max_tracked=2)
    v2 = dataclasses.replace(base, version=2, cpa_horizon_s=20.0)
    observation = _hand_made_observation()
    old, new = (
        ObservationEncoder(base).encode(observation),
        ObservationEncoder(v2).encode(observation),
    )
    assert new.shape == (old.size + 6 * 2,) == ObservationEncoder(v2).observation_space.shape
    np.testing.assert_array_equal(new[: old.size], old)  # version 2 only appends
    features = new[old.size :].reshape(2, 3, 2)  # (body, robot velocity, (tau, gap))
    # moving on (and towards the goal, the same velocity here): relative velocity (-8, 4),
    # relative position (80, -40) = -10 x that: centres meet after 10 s -> gap -radius
    np.testing.assert_allclose(features[0, 0], [10.0 / 20.0, -10.0 / 150.0], atol=1e-6)
    np.testing.assert_allclose(features[0, 1], [10.0 / 20.0, -10.0 / 150.0], atol=1e-6)
    # standing still: the body passes (80, 0) after 10 s, 80 cm from the robot's centre
    np.testing.assert_allclose(features[0, 2], [10.0 / 20.0, 70.0 / 150.0], atol=1e-6)
    np.testing.assert_array_equal(features[1], np.ones((3, 2)))  # padding: no threat
    # a receding body: closest approach is now (tau 0), at the current distance
    receding = {**observation, "obstacles_vel": np.array([[16.0, 0.0], [0.0, 0.0]], np.float32)}
    features = ObservationEncoder(v2).encode(receding)[old.size :].reshape(2, 3, 2)
    np.testing.assert_allclose(
        features[0, 0], [0.0, (np.hypot(80.0, 40.0) - 10.0) / 150.0], atol=1e-6
    )


def test_encoder_without_version_encodes_as_before(trained_run: Path) -> None:
    # a default (version-1) run records the encoder exactly as runs did before versions
    config = json.loads((trained_run / "config.json").read_text())
    assert "encoder_version" not in config and "version" not in config["encoder"]
    assert not {"env_ids", "general", "worlds", "hyperparams_file"} & set(config)
    assert "patch_cells" not in config["encoder"] and config["world"]["static_layout_sha256"]
    assert "--encoder-version" not in config["command"]
    for env_id, model_path in shipped_policies().items():
        stem = model_path.name[: -len(".zip")]
        recorded = json.loads(model_path.with_name(f"{stem}.config.json").read_text())["encoder"]
        if "version" in recorded:
            continue  # a version-2 policy: covered by the hand-made test
        encoder_config = EncoderConfig.from_dict(recorded)
        assert encoder_config.version == 1
        assert encoder_config.to_dict() == recorded  # written back unchanged
        env = gym.make(env_id)
        assert encoder_config == EncoderConfig.from_space(env.observation_space)
        encoder = ObservationEncoder(encoder_config)
        observation, _ = env.reset(seed=5)
        assert encoder.size == 9 + encoder_config.n_beams + 6 * encoder_config.max_tracked
        assert encoder.encode(observation).shape == (encoder.size,)
    with pytest.raises(ValueError, match="version"):
        EncoderConfig(600.0, 600.0, 150.0, 150.0, 8.0, 4, 2, version=6)


def test_cli_encoder_version_2_is_recorded_and_loads(tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "v2"
    argv = ["train", "--env", DYNAMIC, "--n-envs", "1", "--out", str(out), "--encoder-version"]
    argv += ["2", "--env-kwargs", json.dumps(SHORT_EPISODES), *TINY]
    assert main(argv) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["encoder"]["version"] == 2 and config["encoder_version"] == 2
    assert "--encoder-version 2" in config["command"]
    env = gym.make(DYNAMIC)
    agent = make_rl_agent(env, model_path=str(out / "model.zip"))
    assert agent.policy.encoder.size == 9 + 32 + 12 * 8
    observation, info = env.reset(seed=EVAL_SEED_START)
    agent.reset(observation, info)
    action, _ = agent.predict(observation)
    assert env.action_space.contains(action)


# -- encoder version 3: map-general, robot-centred, local map patch ------------------------
def _hand_made_prior() -> dict:
    """A 300 x 150 cm map at 1 cm cells with one block x in [120, 140), y in [96, 112)."""
    occupancy = np.zeros((150, 300), dtype=bool)
    occupancy[96:112, 120:140] = True
    return {
        "occupancy": occupancy,
        "inflated": occupancy.copy(),
        "resolution_cm": 1.0,
        "origin_cm": np.zeros(2),
        "width_cm": 300.0,
        "height_cm": 150.0,
        "robot_radius_cm": 10.0,
    }


V3 = EncoderConfig(300.0, 150.0, 150.0, 150.0, 8.0, n_beams=4, max_tracked=2, version=3)


def test_encoder_v3_on_a_hand_made_observation_and_map_prior() -> None:
    encoder = ObservationEncoder(V3)
    observation = _hand_made_observation()  # robot (100, 100), goal (400, 100), v = (8, 0)
    with pytest.raises(RuntimeError, match=r"call encoder.reset\(info\)"):
        encoder.encode(observation)
    with pytest.raises(ValueError, match=r"lacks \['robot'\]"):
        encoder.reset({"map_prior": _hand_made_prior()})
    # a robot twice as fast as the reference, same radius and period
    robot = {"max_speed_cm_s": 16.0, "control_dt_s": 0.1, "radius_cm": 10.0}
    encoder.reset({"map_prior": _hand_made_prior(), "robot": robot})
    vector = encoder.encode(observation)
    assert vector.shape == (8 + 4 + 6 * 2 + 32 * 32,) == encoder.observation_space.shape
    np.testing.assert_allclose(vector[0:2], [1.0, 0.0])  # goal straight along +x
    np.testing.assert_allclose(vector[2], 300.0 / 200.0)  # goal distance / distance scale
    np.testing.assert_allclose(vector[3:5], [0.5, 0.0])  # 8 cm/s of a 16 cm/s robot
    np.testing.assert_allclose(vector[5:8], [2.0, 1.0, 1.0])  # robot facts / reference robot
    np.testing.assert_allclose(vector[8:12], 1.0)  # lidar 150 of 150 cm
    np.testing.assert_allclose(vector[12:16], [80 / 150, -40 / 150, 0.0, 0.0], rtol=1e-6)
    # body velocity (0, 4) relative to the robot's (8, 0), in robot speeds
    np.testing.assert_allclose(vector[16:20], [-8 / 16, 4 / 16, 0.0, 0.0])
    np.testing.assert_allclose(vector[20:24], [10 / 150, 0.0, 1.0, 0.0], rtol=1e-6)
    patch = vector[24:].reshape(32, 32)  # rows along +y, columns along +x
    # the robot is in coarse cell (row 25, col 25) = patch (16, 16); 4 cm cells
    assert patch[16, 16] == 0.0
    # the block covers coarse cols 30..34 (x 120..140), rows 24..27 (y 96..112)
    expected = np.zeros((32, 32), np.float32)
    expected[15:19, 21:26] = 1.0
    # beyond the map's top edge (coarse rows 38.., y >= 152) reads blocked
    expected[29:, :] = 1.0
    np.testing.assert_array_equal(patch, expected)
    # the goal moves with the robot: the same scene shifted by (-60, +20) encodes the same
    # goal/body features and sees the block 15 coarse cells further right, 5 further up
    shifted = {
        **observation,
        "position": np.array([40.0, 120.0], np.float32),
        "goal": np.array([340.0, 120.0], np.float32),
    }
    moved = encoder.encode(shifted)
    np.testing.assert_allclose(moved[:24], vector[:24], rtol=1e-6)
    moved_patch = moved[24:].reshape(32, 32)
    # robot coarse cell (30, 10): block rows 24..27 -> patch 10..13, cols 30..34 -> 36.. (out)
    np.testing.assert_array_equal(moved_patch[:, :6], 1.0)  # x < 0: left of the map
    assert moved_patch[10:14, 6:].sum() == 0.0  # the block is beyond the patch's right edge


def _walled_prior() -> dict:
    """300 x 150 cm at 1 cm cells, a wall x in [140, 160) from the floor to y = 110: the way
    from the left half to the right half is over the wall's top, through y >= 120."""
    occupancy = np.zeros((150, 300), dtype=bool)
    occupancy[:110, 140:160] = True
    from dpf_gym.grid import inflate

    return {
        "occupancy": occupancy,
        "inflated": inflate(occupancy, 10.0, 1.0),
        "resolution_cm": 1.0,
        "origin_cm": np.zeros(2),
        "width_cm": 300.0,
        "height_cm": 150.0,
        "robot_radius_cm": 10.0,
    }


V4 = dataclasses.replace(V3, version=4, patch_cells=16, patch_resolution_cm=8.0)


def test_encoder_v4_route_leads_over_the_wall_not_into_it() -> None:
    encoder = ObservationEncoder(V4)
    robot = {"max_speed_cm_s": 8.0, "control_dt_s": 0.1, "radius_cm": 10.0}
    encoder.reset({"map_prior": _walled_prior(), "robot": robot})
    observation = {
        **_hand_made_observation(),
        "position": np.array([60.0, 30.0], np.float32),
        "goal": np.array([240.0, 30.0], np.float32),
    }
    vector = encoder.encode(observation)
    assert vector.shape == (8 + 3 + 4 + 6 * 2 + 6 * 2 + 16 * 16,) == encoder.observation_space.shape
    np.testing.assert_allclose(vector[0:2], [1.0, 0.0])  # the goal lies straight along +x
    route = vector[3:5]
    np.testing.assert_allclose(np.hypot(*route), 1.0, rtol=1e-6)
    assert route[1] > 0.5  # ... but the way there climbs towards the wall's top
    # the route's cost-to-go is at least the shortest way through (150, 120), at most 30% more
    # (its clearance cost and the grid's 8 directions)
    shortest = 2 * np.hypot(90.0, 90.0)
    assert shortest <= vector[5] * 200.0 <= 1.3 * shortest
    # the closest-approach rows assume full speed along the route, and sit before the patch
    cpa = encoder.closest_approach(observation, route.astype(np.float64))
    np.testing.assert_allclose(vector[-256 - 12 : -256], cpa, rtol=1e-6, atol=1e-6)
    # past the wall, the route heads down to the goal
    beyond = {**observation, "position": np.array([200.0, 125.0], np.float32)}
    assert encoder.encode(beyond)[4] < -0.5


def test_encoder_v4_route_alone_drives_the_static_map_without_a_collision() -> None:
    # the route direction is a safe guide: a robot that only follows it reaches the goal
    from dpf_gym.seeds import split_seeds

    env = gym.make(STATIC)
    config = EncoderConfig.from_space(env.observation_space, 8.0, version=4)
    assert (config.patch_cells, config.patch_resolution_cm) == (16, 8.0)
    encoder = ObservationEncoder(config)
    for seed in split_seeds("tune", 3):
        observation, info = env.reset(seed=seed)
        encoder.reset(info)
        done = False
        while not done:
            route = encoder.encode(observation)[3:5]
            observation, _, terminated, truncated, info = env.step(route)
            done = terminated or truncated
        assert info["metrics"]["outcome"] == "success", (seed, info["metrics"])


def test_planning_the_route_at_reset_changes_no_encoding() -> None:
    # the rl agent plans the route when the episode starts (not at its first action); the
    # vectors must be those of an encoder that plans it lazily at the first encode
    env = gym.make(DYNAMIC)
    config = EncoderConfig.from_space(env.observation_space, 8.0, version=4)
    early, lazy = ObservationEncoder(config), ObservationEncoder(config)
    with pytest.raises(RuntimeError, match="reset"):
        early.plan_route(env.reset(seed=0)[0])
    observation, info = env.reset(seed=0)
    early.reset(info)
    early.plan_route(observation)
    lazy.reset(info)
    for _ in range(20):
        np.testing.assert_array_equal(early.encode(observation), lazy.encode(observation))
        observation, *_ = env.step(np.asarray(early.route_direction, np.float32))


def test_encoder_v4_fields_round_trip_and_v3_writes_none_of_them() -> None:
    assert "route_lookahead_cm" in V4.to_dict()
    assert EncoderConfig.from_dict(V4.to_dict()) == V4
    assert "route_lookahead_cm" not in V3.to_dict()
    from dpf_gym.rl.train_config import TrainConfig
    from dpf_gym.rl.train_validation import validate_config

    validate_config(TrainConfig(env_id=DYNAMIC, env_ids=(DYNAMIC, STATIC), encoder_version=4))


def test_coarse_occupancy_pools_fine_maps_and_samples_coarse_ones() -> None:
    fine = np.zeros((8, 8), bool)
    fine[5, 2] = True  # y 5, x 2 (1 cm cells) -> 4 cm cell (row 1, col 0)
    np.testing.assert_array_equal(
        coarse_occupancy(fine, 1.0, 4.0, pad=0), np.array([[0, 0], [1, 0]], np.float32)
    )
    coarse = np.zeros((2, 2), bool)
    coarse[0, 1] = True  # a 10 cm map: x 10..20, y 0..10 -> 4 cm cols 2..4 (starts 8, 12, 16)
    pooled = coarse_occupancy(coarse, 10.0, 4.0, pad=1)
    assert pooled.shape == (5 + 2, 5 + 2)
    np.testing.assert_array_equal(pooled[1, 1:-1], [0, 0, 1, 1, 1])  # nearest map cell
    assert pooled[0].all() and pooled[:, 0].all()  # the padding reads blocked


def test_flat_observation_v3_reads_the_map_prior_from_the_reset_info() -> None:
    env = gym.make(STATIC)
    config = EncoderConfig.from_space(env.observation_space, 8.0, version=3)
    wrapped = FlatObservation(gym.make(STATIC), ObservationEncoder(config))
    encoded, info = wrapped.reset(seed=7)
    observation, raw_info = env.reset(seed=7)
    # the patch equals a per-cell reference computed from the reset info's occupancy
    occupancy = raw_info["map_prior"]["occupancy"]
    x, y = (int(v) // 4 for v in observation["position"])
    reference = np.ones((32, 32), np.float32)
    for i in range(32):
        for j in range(32):
            row, col = y + i - 16, x + j - 16
            if 0 <= row < 38 and 0 <= col < 75:
                reference[i, j] = occupancy[4 * row : 4 * row + 4, 4 * col : 4 * col + 4].any()
    np.testing.assert_array_equal(encoded[-32 * 32 :].reshape(32, 32), reference)
    assert 0 < reference.sum() < 32 * 32  # the patch sees both walls and free space
    step_encoded = wrapped.step(np.zeros(2, np.float32))[0]
    assert step_encoded.shape == encoded.shape


def test_world_cycle_plays_the_ids_in_turn() -> None:
    envs = [gym.make(STATIC), gym.make(DYNAMIC)]
    cycle = WorldCycle(envs, offset=1)
    widths = [cycle.reset(seed=s)[1]["map_prior"]["width_cm"] for s in range(4)]
    assert widths == [600.0, 300.0, 600.0, 300.0]
    with pytest.raises(ValueError, match="observation shapes"):
        WorldCycle([gym.make(STATIC), gym.make(STATIC, n_beams=16)])


@pytest.fixture(scope="module")
def general_run(tmp_path_factory) -> Path:
    """2k steps of PPO over two env ids with the map-general encoder."""
    pytest.importorskip("stable_baselines3")
    out = tmp_path_factory.mktemp("run") / "general"
    argv = ["train", "--env", DYNAMIC, "--env", "dpf_gym/Dynamic300x150-v0", "--n-envs", "2"]
    argv += ["--encoder-version", "3", "--out", str(out), "--timesteps", "2048"]
    argv += ["--env-kwargs", json.dumps(SHORT_EPISODES), "--eval-freq", "1024"]
    argv += ["--algo-kwargs", json.dumps({"n_steps": 512, "batch_size": 128, "n_epochs": 1})]
    argv += ["--eval-episodes", "2", "--final-eval-episodes", "2", "--no-progress-bar", "--quiet"]
    argv += ["--risk-penalty", "1.0"]  # training-only shaping: the policy files ignore it
    assert main(argv) == 0
    return out


def test_cli_trains_one_general_policy_over_two_env_ids(general_run: Path) -> None:
    config = json.loads((general_run / "config.json").read_text())
    assert config["env_ids"] == [DYNAMIC, "dpf_gym/Dynamic300x150-v0"]
    assert config["general"] is True and config["world"] is None
    assert set(config["worlds"]) == set(config["env_ids"])
    assert config["encoder"]["version"] == 3 and config["encoder"]["patch_cells"] == 32
    assert config["command"].count("--env ") == 2
    assert "--risk-penalty 1.0 --risk-horizon-s 3.0 --risk-margin-cm 10.0" in config["command"]
    assert (config["risk_penalty"], config["risk_horizon_s"], config["risk_margin_cm"]) == (
        1.0,
        3.0,
        10.0,
    )
    assert config["results"]["timesteps_trained"] >= 2048
    per_env = config["results"]["final_eval_per_env"]
    assert [v["first_seed"] for v in per_env.values()] == [REPORT_SEED_START, REPORT_SEED_START + 1]
    curve = json.loads((general_run / "learning_curve.json").read_text())["evaluations"]
    assert curve[0]["first_seed"] == EVAL_SEED_START and curve[-1]["timesteps"] >= 2048


@pytest.mark.parametrize("env_id", [DYNAMIC, STATIC, "dpf_gym/Random-v0"])
def test_general_policy_loads_and_acts_on_any_env_id(general_run: Path, env_id: str) -> None:
    # a trained id, and two ids it never saw: no env id or world refusal
    env = gym.make(env_id)
    agent = make_rl_agent(env, env_id=env_id, model_path=str(general_run / "model.zip"))
    assert agent.policy.general
    observation, info = env.reset(seed=EVAL_SEED_START)
    agent.reset(observation, info)
    for _ in range(5):
        action, _ = agent.predict(observation)
        assert env.action_space.contains(action)
        observation, *_ = env.step(action)


def test_ids_without_a_specialised_policy_get_the_general_one(
    trained_run: Path, general_run: Path, tmp_path
) -> None:
    from dpf_gym.rl.policy import (
        describe_policy,
        shipped_general_policy,
        shipped_policies,
        shipped_policy_path,
    )
    from dpf_gym.rl.provenance import export_policy

    export_policy(trained_run, tmp_path, "static_tiny")
    export_policy(general_run, tmp_path, "general_tiny")
    # the general policy's first id is DYNAMIC, yet it is not listed as DYNAMIC's own policy
    assert shipped_policies(tmp_path) == {STATIC: tmp_path / "static_tiny.zip"}
    assert shipped_general_policy(tmp_path) == tmp_path / "general_tiny.zip"
    assert shipped_policy_path(STATIC, tmp_path) == tmp_path / "static_tiny.zip"
    for env_id in (DYNAMIC, "dpf_gym/Random-v0", "dpf_gym/Random-v0:n_moving=8"):
        assert shipped_policy_path(env_id, tmp_path) == tmp_path / "general_tiny.zip"
    assert describe_policy(tmp_path / "general_tiny.zip") == (
        "general_tiny (general: trained on Dynamic600x600-v0, Dynamic300x150-v0)"
    )
    assert describe_policy(tmp_path / "static_tiny.zip") == (
        "static_tiny (specialised: trained on Static300x150-v0 only)"
    )


def test_compare_names_the_policy_rl_played_on_each_env(general_run: Path, tmp_path) -> None:
    spec = f"rl:model_path={general_run / 'model.zip'}"
    out = tmp_path / "results"
    argv = ["compare", "--env", "Dynamic300x150-v0", "--agents", f"astar,{spec}"]
    assert main([*argv, "--episodes", "1", "--out", str(out), "--no-figures", "--quiet"]) == 0
    config = json.loads((out / "config.json").read_text())
    played = "general/model (general: trained on Dynamic600x600-v0, Dynamic300x150-v0)"
    assert config["policies"] == {"dpf_gym/Dynamic300x150-v0": {spec: played}}
    assert f"- {spec} played {played}" in (out / "report.md").read_text()


def test_map_bound_policy_still_refuses_another_env_id(trained_run: Path) -> None:
    from dpf_gym.rl.policy import PolicyEnvMismatchError

    env = gym.make(DYNAMIC)
    with pytest.raises(PolicyEnvMismatchError, match="trained on"):
        make_rl_agent(env, env_id=DYNAMIC, model_path=str(trained_run / "model.zip"))


def test_hyperparameter_file_is_written_and_read_back(general_run: Path, tmp_path, capsys) -> None:
    written = json.loads((general_run / "hyperparameters.json").read_text())
    assert written["format"] == 1 and written["algo"] == "ppo"
    assert written["hyperparameters"]["n_steps"] == 512  # the run's --algo-kwargs, resolved
    from dpf_gym.rl.train_config import TrainConfig
    from dpf_gym.rl.train_validation import validate_config

    config = TrainConfig(
        env_id=STATIC,
        hyperparams_file=str(general_run / "hyperparameters.json"),
        algo_kwargs={"n_epochs": 3},
    )
    hyper = validate_config(config).hyperparameters
    assert hyper["n_steps"] == 512 and hyper["batch_size"] == 128 and hyper["n_epochs"] == 3
    assert "--hyperparams" in config.command_line()
    bad = tmp_path / "bad.json"
    for content, message in (
        ("{", "not a readable JSON file"),
        ('{"format": 2, "algo": "ppo", "hyperparameters": {}}', "format 2"),
        ('{"format": 1, "algo": "sac", "hyperparameters": {}}', "holds 'sac' hyperparameters"),
        ('{"n_steps": 4}', "expected"),
    ):
        bad.write_text(content)
        assert (
            main(
                ["train", "--env", STATIC, "--hyperparams", str(bad), "--out", str(tmp_path / "x")]
            )
            == 2
        )
        assert message in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
