"""Imitation of a planner by DAgger (``dpf-gym imitate``): a map-general policy taught by
``dpf_plus``, saved as an SB3 PPO model that the ``rl`` agent plays like any other.

Why: six million PPO steps over four worlds on 2 cores left the general policy at 21% on
Dynamic300x150 and 64% on Dynamic600x600 (README, issue 16): it never learnt to yield to a
crossing body from a reward that pays progress far more than it charges one collision at the
end of an episode. A planner that yields already exists; CrowdNav trains its RL policies the
same way (imitation first, from ORCA demonstrations). Plain behaviour cloning of ``dpf_plus``
reached 12% on Dynamic600x600 (tune seeds): the student drifts into states the expert never
visits. DAgger (Ross, Gordon and Bagnell, AISTATS 2011) fixes that by letting the student
drive and asking the expert what it would have done there.

## The algorithm

Round 0: the expert drives ``expert_episodes`` episodes per world; every step records the
student's encoded observation (:class:`~dpf_gym.rl.wrappers.ObservationEncoder`, the same
encoder the ``rl`` agent applies) and the expert's action. Rounds 1..R: the student (the
deterministic policy mean, clipped like SB3's ``predict``) drives ``round_episodes`` episodes
per world while the expert, fed the same observations, labels every step; the data are
aggregated. After every round the actor (MLP ``net_arch`` with tanh, then the action layer)
is fitted to all the data by mean squared error on the policy mean, ``epochs`` passes of Adam
with minibatches of ``batch_size``, continuing from the previous round's weights, and played
on the selection seeds; the round with the best mean success over the worlds (ties: the later
round) is the selected model. The value head is left untrained: the model is a PPO model so
that it loads, plays and can be fine-tuned with the same tools, but nothing here optimises a
reward.

With ``student_safety_filter`` (``--student-safety-filter``) the student drives its rounds
and its selection episodes through the shared velocity safety filter, as
``rl:safety_filter=true`` plays it: the data then hold the states a shielded policy reaches
(a stop in front of a body, a stall beside a block) with the expert's label, and the
selection scores the shielded policy. The round-0 demonstrations and the report (the policy
alone) are unchanged.

The expert is any non-privileged agent (``make_agent`` name or spec). It sees exactly what
it sees in ``compare`` (the observation and ``map_prior``/``robot`` at reset): a privileged
expert (the oracle) is refused, since its labels would depend on the bodies' future, which no
observation carries.

## Seeds

* Demonstrations: episode ``j`` of the run (counted over rounds, worlds interleaved: episode
  ``j`` plays world ``j mod n``) resets with ``(seed + j) mod TRAIN_SEED_END``; train split.
* Selection after each round: seed ``EVAL_SEED_START + i`` on world ``i mod n``; tune split.
* Report of the selected model: seed ``REPORT_SEED_START + i`` on world ``i mod n``; test
  split, played by the saved zip through :func:`~dpf_gym.rl.policy.load_policy`, exactly as
  the ``rl`` agent plays it.

Episodes run in a process pool (``workers``); the results are gathered in episode order and
the student is a numpy copy of the actor, so the data, and with the same ``torch_threads``
the fitted weights, are the same for every worker count.

## Writes (``--out DIR``)

``model.zip`` (the selected round), ``rounds/round_R.zip``, ``config.json`` (configuration,
expert, seeds, per-round results, wall time, report), ``hyperparameters.json``
(``"algo": "dagger"``), ``learning_curve.json`` (+ ``.png``: x is the number of labelled
steps), and ``data/round_R.npz``: each round's labelled steps (about 1.6 kB a step, some GB
for a long run; ``--no-save-data`` keeps them in memory only) with the fitting RNG's state.

## Resuming

An interrupted run keeps every finished round (its zip, its data, its entry in
``config.json``). ``dpf-gym imitate --resume --out DIR`` continues it after the last finished
round with the data, weights and RNG state as they were, so it ends with the weights an
uninterrupted run would have (tested); ``--resume --rounds N`` extends a finished run to
``N`` rounds, then selects and reports again over all of them. Only ``--rounds`` and
``--workers`` may change; any other flag that differs from the record is refused by name.
"""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
import shlex
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dpf_gym.rl.wrappers import (
    ENCODER_VERSIONS,
    EVAL_SEED_START,
    REPORT_SEED_START,
    TRAIN_SEED_END,
    EncoderConfig,
    ObservationEncoder,
    observation_signature,
)

__all__ = [
    "ImitationConfig",
    "ImitationConfigError",
    "NumpyActor",
    "RoundData",
    "imitate",
    "refit_ensemble",
]

#: the ``hyperparameters.json`` format written here (``"algo": "dagger"``)
HYPERPARAMETER_FILE_FORMAT = 1


class ImitationConfigError(ValueError):
    """An invalid imitation configuration (reported before any work starts)."""


@dataclasses.dataclass(frozen=True)
class ImitationConfig:
    """Everything one ``dpf-gym imitate`` run depends on (saved in ``config.json``).

    Attributes:
        env_ids: the worlds, played in turn, episode by episode: registered ids or env specs
            (``Random-v0:movingai_map=arena:cell_cm=10``, as ``compare --env`` takes them;
            :mod:`dpf_gym.evaluation.env_specs`), recorded by their canonical names.
        expert: the teacher, a non-privileged agent name or spec (``dpf_plus``).
        rounds: DAgger rounds after round 0 (0: behaviour cloning only).
        expert_episodes: round 0's episodes per world, driven by the expert.
        round_episodes: each later round's episodes per world, driven by the student.
        epochs: passes over all the aggregated data after each round.
        learning_rate: Adam's step size at the start of each round's fit.
        final_learning_rate: the step size at the end of each round's fit, reached by cosine
            annealing over its minibatches (``torch.optim.lr_scheduler.CosineAnnealingLR``);
            None (the default): ``learning_rate``, a constant step.
        batch_size: minibatch size.
        net_arch: hidden layer widths of the actor (and of the untrained critic).
        selection_episodes: tune episodes per world after each round.
        report_episodes: test episodes per world for the selected model.
        seed: base of the demonstration seeds (train split) and of torch's initialisation.
        encoder_version: the observation layout (3, 4 or 5: map-general; 5 is version 4 whose
            policy outputs a correction to the route direction, and the labels it is fitted to
            are those corrections).
        env_kwargs: ``gym.make`` overrides, the same for every world.
        workers: processes that play episodes (results do not depend on it).
        torch_threads: torch's threads while fitting (the weights depend on it).
        save_data: keep each round's labelled steps (``data/round_R.npz``, about 1.6 kB a
            step: some GB for a long run) so that the run can be resumed or extended
            (``--resume``); False keeps them in memory only.
        student_safety_filter: the student drives through the shared velocity safety filter
            (:class:`~dpf_gym.agents.safety.VelocitySafetyFilter`, as ``rl:safety_filter=true``
            plays it), in its rounds and in the selection episodes: DAgger then visits the
            states the filtered policy reaches (a stop in front of a body, a stall in a
            corridor) and the expert labels them. The expert and the report are unchanged
            (the report plays the policy alone). A resumed run may switch it on for its later
            rounds; each round's record names its driver.
        route_line_of_sight: encoder versions 4 and 5: the route direction is clipped to
            line of sight (:attr:`~dpf_gym.rl.wrappers.EncoderConfig.route_line_of_sight`).
    """

    env_ids: tuple[str, ...]
    expert: str = "dpf_plus"
    rounds: int = 8
    expert_episodes: int = 250
    round_episodes: int = 100
    epochs: int = 8
    learning_rate: float = 1e-3
    final_learning_rate: float | None = None
    batch_size: int = 512
    net_arch: tuple[int, ...] = (256, 256)
    selection_episodes: int = 25
    report_episodes: int = 25
    seed: int = 0
    encoder_version: int = 4
    env_kwargs: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    workers: int = 2
    torch_threads: int = 2
    save_data: bool = True
    student_safety_filter: bool = False
    route_line_of_sight: bool = False

    def hyperparameters(self) -> dict[str, Any]:
        """The fitting and data settings, as written to ``hyperparameters.json``."""
        return {
            "expert": self.expert,
            "rounds": self.rounds,
            "expert_episodes": self.expert_episodes,
            "round_episodes": self.round_episodes,
            "epochs": self.epochs,
            "learning_rate": self.learning_rate,
            "final_learning_rate": self.final_learning_rate,
            "learning_rate_schedule": "cosine annealing over each round's fit",
            "batch_size": self.batch_size,
            "net_arch": list(self.net_arch),
            "activation_fn": "tanh",
            "loss": "mean squared error of the policy mean",
        }

    def command_line(self) -> str:
        """The ``dpf-gym imitate`` command that reproduces this run (without ``--out``)."""
        parts = ["dpf-gym", "imitate"]
        for env_id in self.env_ids:
            parts += ["--env", env_id]
        defaults = ImitationConfig(env_ids=self.env_ids)
        for field in dataclasses.fields(self):
            if field.name in ("env_ids", "workers"):
                continue
            value = getattr(self, field.name)
            if value == getattr(defaults, field.name):
                continue
            flag = "--" + field.name.replace("_", "-")
            if field.name == "save_data":
                parts.append("--no-save-data")
                continue
            if field.name in ("student_safety_filter", "route_line_of_sight"):
                parts.append(flag)
                continue
            if field.name == "net_arch":
                value = ",".join(str(v) for v in value)
            elif field.name == "env_kwargs":
                value = json.dumps(dict(value), sort_keys=True)
            parts += [flag, str(value)]
        return shlex.join(parts)


def _count(name: str, value: Any, minimum: int = 1) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ImitationConfigError(f"{name} must be an integer >= {minimum}, got {value!r}")


def canonical_env_ids(env_ids: Sequence[str]) -> tuple[str, ...]:
    """Each world's canonical env-spec name (:mod:`dpf_gym.evaluation.env_specs`), read
    without building the env; :class:`ImitationConfigError` names a spec that cannot be read."""
    from dpf_gym.evaluation.env_specs import EnvSpecError, split_env_spec

    try:
        return tuple(split_env_spec(env_id).name for env_id in env_ids)
    except EnvSpecError as error:
        raise ImitationConfigError(str(error)) from None


def validate(config: ImitationConfig) -> tuple[Any, Any]:
    """Check ``config`` (makes each env once; plays nothing). Returns the first world's
    observation and action spaces.

    Raises:
        ImitationConfigError: naming the bad field and what is allowed.
    """
    from dpf_gym.agents import AGENTS, agent_base_name, make_agent
    from dpf_gym.evaluation.env_specs import make_env

    if not config.env_ids:
        raise ImitationConfigError("env_ids is empty: give at least one --env")
    names = canonical_env_ids(config.env_ids)
    if len(set(names)) != len(names):
        raise ImitationConfigError(f"env ids repeat: {list(config.env_ids)}; give each once")
    for name in ("expert_episodes", "epochs", "batch_size", "selection_episodes"):
        _count(name, getattr(config, name))
    for name in ("report_episodes", "rounds", "round_episodes"):
        _count(name, getattr(config, name), minimum=0)
    if config.rounds > 0:
        _count("round_episodes (needed when rounds > 0)", config.round_episodes)
    _count("workers", config.workers)
    _count("torch_threads", config.torch_threads)
    if isinstance(config.seed, bool) or not isinstance(config.seed, numbers.Integral):
        raise ImitationConfigError(f"seed must be an integer, got {config.seed!r}")
    if not 0 <= config.seed < TRAIN_SEED_END:
        raise ImitationConfigError(
            f"seed {config.seed} is outside the training seed range [0, {TRAIN_SEED_END})"
        )
    for name in ("learning_rate", "final_learning_rate"):
        rate = getattr(config, name)
        if rate is None and name == "final_learning_rate":
            continue
        if (
            isinstance(rate, bool)
            or not isinstance(rate, numbers.Real)
            or not (math.isfinite(rate) and rate > 0)
        ):
            raise ImitationConfigError(f"{name} must be a finite number > 0, got {rate!r}")
    if config.final_learning_rate is not None and config.final_learning_rate > config.learning_rate:
        raise ImitationConfigError(
            f"final_learning_rate {config.final_learning_rate} exceeds learning_rate "
            f"{config.learning_rate}; the step size anneals down, not up"
        )
    if not config.net_arch or any(
        isinstance(w, bool) or not isinstance(w, numbers.Integral) or w < 1 for w in config.net_arch
    ):
        raise ImitationConfigError(
            f"net_arch must be one or more positive layer widths, got {config.net_arch!r}"
        )
    if config.encoder_version not in ENCODER_VERSIONS or config.encoder_version < 3:
        raise ImitationConfigError(
            f"encoder_version {config.encoder_version!r}: imitation over worlds needs a "
            "map-general encoder, 3, 4 or 5"
        )
    if config.route_line_of_sight and config.encoder_version < 4:
        raise ImitationConfigError(
            f"route_line_of_sight needs encoder version 4 or 5 (the route features); got "
            f"encoder_version {config.encoder_version}"
        )
    if agent_base_name(config.expert) not in AGENTS:
        raise ImitationConfigError(
            f"unknown expert {config.expert!r}; valid agents: {sorted(AGENTS)}"
        )
    spaces = None
    for env_id in config.env_ids:
        try:
            env = make_env(env_id, **dict(config.env_kwargs))
        except (TypeError, ValueError, OSError) as error:
            raise ImitationConfigError(f"env_kwargs for {env_id}: {error}") from error
        try:
            if spaces is None:
                spaces = (env.observation_space, env.action_space)
            elif observation_signature(env.observation_space) != observation_signature(spaces[0]):
                raise ImitationConfigError(
                    f"{env_id}'s observation shapes differ from {config.env_ids[0]}'s; one "
                    "policy needs one observation layout"
                )
            try:
                expert = make_agent(config.expert, env.observation_space, env.action_space)
            except (TypeError, ValueError) as error:
                raise ImitationConfigError(f"expert {config.expert!r}: {error}") from error
            if getattr(expert, "privileged", False):
                raise ImitationConfigError(
                    f"expert {config.expert!r} is privileged (it reads the bodies' future); "
                    "its labels would depend on what no observation carries. Use a "
                    "non-privileged agent such as dpf_plus or orca"
                )
        finally:
            env.close()
    return spaces


class NumpyActor:
    """The deterministic action of an SB3 ``MlpPolicy`` (tanh layers, then the action layer,
    clipped to [-1, 1] as ``predict`` clips it), in numpy: what the pool's workers drive with,
    without torch in every worker."""

    def __init__(self, layers: Sequence[tuple[np.ndarray, np.ndarray]]) -> None:
        self.layers = [(np.asarray(w, np.float32), np.asarray(b, np.float32)) for w, b in layers]

    @classmethod
    def from_policy(cls, policy: Any) -> NumpyActor:
        """Copy the actor of an SB3 ``ActorCriticPolicy`` with an ``MlpExtractor``."""
        linear = [m for m in policy.mlp_extractor.policy_net if hasattr(m, "weight")]
        linear.append(policy.action_net)
        return cls(
            [(m.weight.detach().cpu().numpy(), m.bias.detach().cpu().numpy()) for m in linear]
        )

    def __call__(self, x: np.ndarray) -> np.ndarray:
        h = np.asarray(x, np.float32)
        for w, b in self.layers[:-1]:
            h = np.tanh(h @ w.T + b)
        w, b = self.layers[-1]
        return np.clip(h @ w.T + b, -1.0, 1.0).astype(np.float32)


@dataclasses.dataclass(frozen=True)
class _Job:
    env_id: str
    seed: int
    expert: str | None  # None: no labels (a selection episode)
    actor: NumpyActor | None  # None: the expert drives
    encoder: EncoderConfig
    env_kwargs: Mapping[str, Any]
    safety_filter: bool = False  # the student drives through the shared safety filter


def _play(job: _Job) -> tuple[str, float, np.ndarray, np.ndarray]:
    """One episode: (outcome, return, encoded observations, expert actions)."""
    import dpf_gym  # noqa: F401  (registers the ids in a worker)
    from dpf_gym.agents import make_agent
    from dpf_gym.agents.base import RobotFacts
    from dpf_gym.agents.safety import policy_safety_filter
    from dpf_gym.evaluation.env_specs import make_env
    from dpf_gym.evaluation.runner import agent_reset_info

    env = make_env(job.env_id, **dict(job.env_kwargs))
    try:
        encoder = ObservationEncoder(job.encoder)
        expert = (
            None
            if job.expert is None
            else make_agent(job.expert, env.observation_space, env.action_space)
        )
        observation, info = env.reset(seed=int(job.seed))
        encoder.reset(agent_reset_info(info))
        if expert is not None:
            expert.reset(observation, agent_reset_info(info, expert))
        safety = (  # as rl:safety_filter=true builds it at reset
            policy_safety_filter(info["map_prior"], RobotFacts.from_info(info))
            if job.safety_filter and job.actor is not None
            else None
        )
        features, labels, total = [], [], 0.0
        while True:
            x = encoder.encode(observation)
            if expert is not None:
                label, _ = expert.predict(observation, deterministic=True)
                label = np.asarray(label, np.float32).reshape(2)
                features.append(x)
                labels.append(encoder.encode_label(label))  # version 5: the correction
            action = label if job.actor is None else encoder.decode_action(job.actor(x))
            if safety is not None:
                action = safety.filter_command(observation, action)
            observation, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            if terminated or truncated:
                outcome = info["metrics"]["outcome"] if terminated else "timeout"
                break
    finally:
        env.close()
    return (
        outcome,
        total,
        np.asarray(features, np.float32).reshape(-1, encoder.size),
        np.asarray(labels, np.float32).reshape(-1, 2),
    )


def _episodes(pool: Any, jobs: list[_Job]) -> list[tuple[str, float, np.ndarray, np.ndarray]]:
    if pool is None:
        return [_play(job) for job in jobs]
    return pool.map(_play, jobs, chunksize=1)


def _success(results: Sequence[tuple], env_ids: Sequence[str]) -> dict[str, Any]:
    """Per-world and mean success of results whose job ``i`` played ``env_ids[i % n]``."""
    n = len(env_ids)
    per_env = {}
    for k, env_id in enumerate(env_ids):
        outcomes: dict[str, int] = {}
        for result in results[k::n]:
            outcomes[result[0]] = outcomes.get(result[0], 0) + 1
        count = max(sum(outcomes.values()), 1)
        per_env[env_id] = {
            "episodes": sum(outcomes.values()),
            "success_rate": outcomes.get("success", 0) / count,
            "outcomes": dict(sorted(outcomes.items())),
        }
    return {
        "success_rate": float(np.mean([v["success_rate"] for v in per_env.values()])),
        "mean_return": float(np.mean([r[1] for r in results])) if results else 0.0,
        "per_env": per_env,
    }


class RoundData:
    """Every round's labelled steps, held as the rounds' own arrays, never concatenated.

    DAgger fits on all the data after each round. Concatenating it into one array kept a
    second copy of every step for the whole fit (1.6 kB a step: about 15 GB in all at 4.8M
    steps, the likely end of a run on a 24 GB machine), so the fit gathers each minibatch
    from the rounds instead (about 0.4 ms more per minibatch of 512 from 17 rounds). A
    minibatch holds the same rows in the same order as the concatenated array's, so the
    fitted weights are exactly those of the concatenation.
    """

    def __init__(self) -> None:
        self.features: list[np.ndarray] = []
        self.labels: list[np.ndarray] = []
        self._ends = np.zeros(0, dtype=np.int64)  # each round's end in the concatenation
        self._starts = np.zeros(0, dtype=np.int64)

    def append(self, features: np.ndarray, labels: np.ndarray) -> None:
        if len(features) != len(labels):
            raise ValueError(f"{len(features)} feature rows against {len(labels)} label rows")
        self.features.append(np.ascontiguousarray(features, dtype=np.float32))
        self.labels.append(np.ascontiguousarray(labels, dtype=np.float32))
        self._ends = np.cumsum([len(f) for f in self.features], dtype=np.int64)
        self._starts = self._ends - np.array([len(f) for f in self.features], dtype=np.int64)

    def __len__(self) -> int:
        return int(self._ends[-1]) if len(self._ends) else 0

    def rows(self, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(features, labels) of the steps at these positions of the concatenation, in
        this order."""
        index = np.asarray(index, dtype=np.int64)
        rounds = np.searchsorted(self._ends, index, side="right")
        x = np.empty((len(index), self.features[0].shape[1]), dtype=np.float32)
        y = np.empty((len(index), self.labels[0].shape[1]), dtype=np.float32)
        for r in np.unique(rounds):
            rows = rounds == r
            local = index[rows] - self._starts[r]
            x[rows] = self.features[r][local]
            y[rows] = self.labels[r][local]
        return x, y


def _fit(policy: Any, data: RoundData, config: ImitationConfig, rng: Any) -> float:
    """``epochs`` passes of Adam on the policy mean's squared error, the step size annealed
    from ``learning_rate`` to ``final_learning_rate``; the last pass's loss."""
    import torch

    parameters = list(policy.mlp_extractor.policy_net.parameters()) + list(
        policy.action_net.parameters()
    )
    optimiser = torch.optim.Adam(parameters, lr=float(config.learning_rate))
    n = len(data)
    batches = config.epochs * math.ceil(n / config.batch_size)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(
        optimiser,
        T_max=max(batches, 1),
        eta_min=float(
            config.learning_rate
            if config.final_learning_rate is None
            else config.final_learning_rate
        ),
    )
    loss_sum = 0.0
    for _ in range(config.epochs):
        order = torch.randperm(n, generator=rng)
        loss_sum = 0.0
        for start in range(0, n, config.batch_size):
            index = order[start : start + config.batch_size]
            x, y = data.rows(index.numpy())
            latent = policy.mlp_extractor.policy_net(torch.from_numpy(x))
            loss = ((policy.action_net(latent) - torch.from_numpy(y)) ** 2).sum(dim=1).mean()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            schedule.step()
            loss_sum += loss.item() * len(index)
    return loss_sum / max(n, 1)


def _new_student(config: ImitationConfig, encoder_config: EncoderConfig, seed: int) -> Any:
    """A freshly initialised SB3 PPO model of the run's actor (``torch.manual_seed(seed)``
    first, so the weights depend on ``seed`` alone)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from dpf_gym.evaluation.env_specs import make_env
    from dpf_gym.rl.wrappers import FlatObservation

    torch.manual_seed(seed)
    encoder = ObservationEncoder(encoder_config)
    # the PPO constructor needs an env for its spaces; it never steps it
    holder = DummyVecEnv(
        [lambda: FlatObservation(make_env(config.env_ids[0], **dict(config.env_kwargs)), encoder)]
    )
    model = PPO(
        "MlpPolicy",
        holder,
        seed=seed,
        device="cpu",
        verbose=0,
        policy_kwargs={
            "net_arch": list(config.net_arch),
            "activation_fn": torch.nn.Tanh,
            "log_std_init": -1.0,
        },
    )
    holder.close()
    return model


def refit_ensemble(
    run_dir: str | Path, members: int = 3, seed: int = 1, verbose: bool = True
) -> Path:
    """Fit ``members`` fresh actors to all of a finished run's labelled steps (its saved
    data, its fitting settings; member ``k`` initialised and shuffled with ``seed + k``) and
    write them as an ensemble policy in ``run_dir/ensemble/``: ``model.zip`` (member 0),
    ``member_K.zip`` and a ``config.json`` that is the run's plus an ``"ensemble"`` entry.

    The ensemble acts with its members' mean correction where they agree and with the
    route alone where they do not (:class:`~dpf_gym.rl.policy.LoadedPolicy`): deep ensembles'
    disagreement as an out-of-distribution signal (Lakshminarayanan et al. 2017), used as
    EnsembleDAgger (Menda et al. 2019) uses it to hand control to a safe fallback. The gate
    (``gate_std``) is left unset here: it is chosen on tune seeds of the training worlds and
    given to the agent (``rl:ensemble_gate_std=X``) or recorded afterwards. The configuration
    records ``"local_layer": "safety_filter"``: the route the ensemble falls back to ignores
    the moving bodies, so the ``rl`` agent plays it through the shared safety filter unless
    told ``rl:safety_filter=false``.

    Raises:
        ImitationConfigError: not a finished run of an encoder-version-5 policy with its data,
            or fewer than two members.
    """
    import torch

    run_dir = Path(run_dir)
    config = recorded_config(run_dir, "the run to refit")
    _count("members", members, minimum=2)
    _count("seed", seed, minimum=0)
    record = json.loads((run_dir / "config.json").read_text())
    if record.get("status") != "done":
        raise ImitationConfigError(
            f"{run_dir} is a run with status {record.get('status')!r}; finish it first "
            "(dpf-gym imitate --resume --out DIR)"
        )
    if config.encoder_version < 5:
        raise ImitationConfigError(
            f"{run_dir} trained encoder version {config.encoder_version}; an ensemble falls "
            "back to the route where its members disagree, which needs version 5's residual "
            "action (dpf-gym imitate --encoder-version 5)"
        )
    encoder_config = EncoderConfig.from_dict(record["encoder"])
    missing = [
        str(_data_path(run_dir, r))
        for r in range(len(record["rounds"]))
        if not _data_path(run_dir, r).is_file()
    ]
    if missing:
        raise ImitationConfigError(
            f"{run_dir} lacks its labelled steps ({missing[0]} and "
            f"{len(missing) - 1} more): the run kept no data (--no-save-data); refitting "
            "needs every round's data"
        )
    data = RoundData()
    for round_index in range(len(record["rounds"])):
        x_round, y_round, _ = _load_round_data(run_dir, round_index)
        data.append(x_round, y_round)
    out = run_dir / "ensemble"
    out.mkdir(exist_ok=True)
    torch.set_num_threads(config.torch_threads)
    started = time.perf_counter()
    names, losses = [], []
    for k in range(members):
        model = _new_student(config, encoder_config, seed + k)
        loss = _fit(model.policy, data, config, torch.Generator().manual_seed(seed + k))
        name = "model.zip" if k == 0 else f"member_{k}.zip"
        model.save(out / name)
        names.append(name)
        losses.append(round(loss, 6))
        if verbose:
            print(f"member {k}: loss {loss:.4f} on {len(data)} labelled steps", flush=True)
    record["ensemble"] = {
        "members": names,
        "seed": seed,
        "gate_std": None,
        "labelled_steps": len(data),
        "losses": losses,
        "wall_time_s": round(time.perf_counter() - started, 1),
        "command": shlex.join(
            ["dpf-gym", "ensemble", str(run_dir), "--members", str(members), "--seed", str(seed)]
        ),
    }
    # its fallback, the route, ignores the bodies: the ensemble is built to play through the
    # shared safety filter, so rl plays it so unless told rl:safety_filter=false
    record["local_layer"] = "safety_filter"
    (out / "config.json").write_text(json.dumps(record, indent=2) + "\n")
    return out


def recorded_config(out_dir: str | Path, purpose: str = "--resume") -> ImitationConfig:
    """The configuration of the run in ``out_dir`` (its ``config.json``), as ``--resume``
    continues it.

    Raises:
        ImitationConfigError: no run there, or not one written by ``dpf-gym imitate``.
    """
    path = Path(out_dir) / "config.json"
    try:
        record = json.loads(path.read_text())
    except FileNotFoundError:
        raise ImitationConfigError(
            f"{purpose}: {path} does not exist; give the --out folder of a dpf-gym imitate run"
        ) from None
    except (OSError, json.JSONDecodeError) as error:
        raise ImitationConfigError(f"{purpose}: {path} cannot be read ({error})") from None
    if record.get("trainer") != "dagger" or "imitation" not in record:
        raise ImitationConfigError(
            f"{purpose}: {path} is not a dpf-gym imitate run (trainer "
            f"{record.get('trainer')!r}); give the --out folder of one"
        )
    fields = {f.name for f in dataclasses.fields(ImitationConfig)}
    values = {k: v for k, v in record["imitation"].items() if k in fields}
    values["env_ids"] = tuple(record["env_ids"])
    values["net_arch"] = tuple(values["net_arch"])
    values.setdefault("save_data", False)  # runs from before save_data kept none
    return ImitationConfig(**values)


#: what ``--resume`` may change in a recorded configuration: more rounds, another pool size,
#: the student's safety filter for the rounds still to run
RESUMABLE_FIELDS: tuple[str, ...] = ("rounds", "workers", "student_safety_filter")


def _data_path(out_dir: Path, round_index: int) -> Path:
    return out_dir / "data" / f"round_{round_index}.npz"


def _save_round_data(
    out_dir: Path, round_index: int, x: np.ndarray, y: np.ndarray, rng_state: np.ndarray
) -> None:
    """One round's labelled steps and the fitting RNG's state after its fit; written to a
    temporary name first, so an interrupted write never leaves a truncated file in place."""
    path = _data_path(out_dir, round_index)
    path.parent.mkdir(exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    with partial.open("wb") as handle:
        np.savez(handle, features=x, labels=y, rng_state=rng_state)
    partial.replace(path)


def _load_round_data(out_dir: Path, round_index: int) -> tuple[np.ndarray, np.ndarray, Any]:
    path = _data_path(out_dir, round_index)
    try:
        with np.load(path) as data:
            return data["features"], data["labels"], data["rng_state"]
    except FileNotFoundError:
        raise ImitationConfigError(
            f"--resume: {path} is missing: the run did not save its data (save_data false, "
            "or a run from before --resume); it cannot be continued, start a new one"
        ) from None
    except (OSError, ValueError, KeyError) as error:
        raise ImitationConfigError(
            f"--resume: {path} is corrupt ({error}); the run cannot be continued from round "
            f"{round_index}, start a new one"
        ) from None


def imitate(
    config: ImitationConfig,
    out_dir: str | Path,
    verbose: int = 1,
    overwrite: bool = False,
    resume: bool = False,
) -> dict[str, Any]:
    """Run DAgger (module docstring) and write the run to ``out_dir``; returns the record
    written to ``config.json``.

    With ``resume``, continue the run in ``out_dir`` after its last finished round, with its
    data, weights and fitting RNG as they were (so the result equals an uninterrupted run's),
    up to ``config.rounds``; ``config`` must equal the recorded one
    (:func:`recorded_config`) but for :data:`RESUMABLE_FIELDS`. The selection and the
    report are made again over every round.

    Raises:
        ImitationConfigError: invalid configuration, ``out_dir`` holds a run (without
            ``overwrite`` or ``resume``), or a run that cannot be resumed as asked (before
            any work starts).
        ImportError: stable-baselines3 or torch is not installed (``dpf_gym[rl]``).
    """
    from dpf_gym.evaluation.env_specs import make_env
    from dpf_gym.rl.policy import require_sb3

    # env specs by their canonical names, as compare names them
    config = dataclasses.replace(config, env_ids=canonical_env_ids(config.env_ids))
    observation_space, _ = validate(config)
    require_sb3()
    out_dir = Path(out_dir)
    previous: dict[str, Any] | None = None
    if resume:
        recorded = recorded_config(out_dir)
        changed = [
            f"{f.name} {getattr(config, f.name)!r} (recorded {getattr(recorded, f.name)!r})"
            for f in dataclasses.fields(ImitationConfig)
            if f.name not in RESUMABLE_FIELDS
            and getattr(config, f.name) != getattr(recorded, f.name)
        ]
        if changed:
            raise ImitationConfigError(
                f"--resume continues the run in {out_dir} as recorded; these differ: "
                f"{'; '.join(changed)}. Only {', '.join(RESUMABLE_FIELDS)} may change"
            )
        if not recorded.save_data:
            raise ImitationConfigError(
                f"--resume: the run in {out_dir} did not save its data (save_data false); it "
                "cannot be continued, start a new one"
            )
        previous = json.loads((out_dir / "config.json").read_text())
        done = len(previous["rounds"])
        if done > config.rounds + 1:
            raise ImitationConfigError(
                f"--resume: the run in {out_dir} has finished {done - 1} rounds after round 0; "
                f"--rounds {config.rounds} would end before them: give --rounds {done - 1} or more"
            )
        if done == config.rounds + 1 and previous.get("status") == "done":
            raise ImitationConfigError(
                f"--resume: the run in {out_dir} has finished all its {config.rounds} rounds; "
                f"give --rounds {config.rounds + 1} or more to extend it"
            )
        for round_index in range(done):  # fail now, not after hours, on a missing file
            if not _data_path(out_dir, round_index).is_file():
                _load_round_data(out_dir, round_index)
            if not (out_dir / "rounds" / f"round_{round_index}.zip").is_file():
                raise ImitationConfigError(
                    f"--resume: {out_dir / 'rounds' / f'round_{round_index}.zip'} is missing; "
                    "the run cannot be continued, start a new one"
                )
    elif (out_dir / "config.json").exists() and not overwrite:
        raise ImitationConfigError(
            f"--out {out_dir} holds an earlier run (config.json); pass --overwrite to replace "
            "it, --resume to continue it, or choose another --out"
        )
    from dpf_gym.outputs import prepare_folder

    prepare_folder(out_dir, "--out")
    import multiprocessing

    import torch

    from dpf_gym.rl.evaluation import evaluate_over_envs
    from dpf_gym.rl.policy import load_policy
    from dpf_gym.rl.training import provenance, world_of_env

    env = make_env(config.env_ids[0], **dict(config.env_kwargs))
    _, info = env.reset(seed=EVAL_SEED_START)
    encoder_config = EncoderConfig.from_space(
        observation_space,
        velocity_scale_cm_s=float(info["robot"]["max_speed_cm_s"]),
        version=config.encoder_version,
        robot=info["robot"],
    )
    if config.route_line_of_sight:
        encoder_config = dataclasses.replace(encoder_config, route_line_of_sight=True)
    env.close()
    torch.set_num_threads(config.torch_threads)
    model = _new_student(config, encoder_config, config.seed)
    rng = torch.Generator().manual_seed(config.seed)
    n = len(config.env_ids)
    kwargs = dict(config.env_kwargs)
    record: dict[str, Any] = {
        "format": 1,
        "env_id": config.env_ids[0],
        "env_ids": list(config.env_ids),
        "algo": "ppo",
        "trainer": "dagger",
        "general": True,
        "expert": config.expert,
        "imitation": {
            **{k: v for k, v in dataclasses.asdict(config).items() if k != "env_ids"},
            "net_arch": list(config.net_arch),
            "env_kwargs": kwargs,
        },
        "env_kwargs": kwargs,
        "command": config.command_line(),
        "encoder": encoder_config.to_dict(),
        "observation_signature": observation_signature(observation_space),
        "world": None,
        "worlds": {env_id: world_of_env(env_id, kwargs) for env_id in config.env_ids},
        "seeds": {
            "training": (
                f"demonstration episode j (over rounds, world j mod {n}) resets with "
                f"(seed + j) mod {TRAIN_SEED_END}"
            ),
            "selection": {"first": EVAL_SEED_START, "episodes": config.selection_episodes * n},
            "report": {"first": REPORT_SEED_START, "episodes": config.report_episodes * n},
        },
        **provenance(),
        "status": "training",
        "rounds": [],
    }
    done = 0
    if previous is not None:  # resume: the finished rounds stay as they were recorded
        done = len(previous["rounds"])
        for key in ("versions", "machine"):  # where it started; each resume adds its own
            record[key] = previous.get(key, record[key])
        record["rounds"] = previous["rounds"]
        record["resumed"] = [
            *previous.get("resumed", []),
            {"after_round": done - 1, **provenance()},
        ]
    config_path = out_dir / "config.json"
    curve_path = out_dir / "learning_curve.json"
    (out_dir / "hyperparameters.json").write_text(
        json.dumps(
            {
                "format": HYPERPARAMETER_FILE_FORMAT,
                "algo": "dagger",
                "hyperparameters": config.hyperparameters(),
            },
            indent=2,
        )
        + "\n"
    )
    (out_dir / "rounds").mkdir(exist_ok=True)

    def jobs(first_episode: int, per_env: int, actor: NumpyActor | None) -> list[_Job]:
        return [
            _Job(
                config.env_ids[j % n],
                (config.seed + first_episode + j) % TRAIN_SEED_END,
                config.expert,
                actor,
                encoder_config,
                kwargs,
                config.student_safety_filter,
            )
            for j in range(per_env * n)
        ]

    def seeded(first_seed: int, per_env: int, actor: NumpyActor) -> list[_Job]:
        return [
            _Job(
                config.env_ids[i % n],
                first_seed + i,
                None,
                actor,
                encoder_config,
                kwargs,
                config.student_safety_filter,
            )
            for i in range(per_env * n)
        ]

    data = RoundData()
    curve: list[dict[str, Any]] = []
    best: tuple[float, int] | None = None
    episode = 0
    actor: NumpyActor | None = None
    elapsed = 0.0
    if previous is not None and done > 0:  # else nothing finished: start afresh
        for round_index in range(done):
            x_round, y_round, rng_state = _load_round_data(out_dir, round_index)
            data.append(x_round, y_round)
        rng.set_state(torch.from_numpy(np.asarray(rng_state, np.uint8)))
        model.set_parameters(str(out_dir / "rounds" / f"round_{done - 1}.zip"), device="cpu")
        actor = NumpyActor.from_policy(model.policy)
        if curve_path.is_file():
            curve = json.loads(curve_path.read_text())["evaluations"][:done]
        elapsed = float(curve[-1]["wall_time_s"]) if curve else 0.0
        for entry in previous["rounds"]:
            if entry.get("selection_safety_filter", False) != config.student_safety_filter:
                continue  # selected another way (with or without the filter): not comparable
            score = (entry["selection"]["success_rate"], entry["round"])
            best = score if best is None or score >= best else best
        episode = n * (config.expert_episodes + config.round_episodes * (done - 1))
    started = time.perf_counter() - elapsed
    pool = multiprocessing.Pool(config.workers) if config.workers > 1 else None
    try:
        for round_index in range(done, config.rounds + 1):
            t0 = time.perf_counter()
            per_env = config.expert_episodes if round_index == 0 else config.round_episodes
            results = _episodes(pool, jobs(episode, per_env, actor))
            episode += per_env * n
            driver = _success(results, config.env_ids)
            data.append(
                np.concatenate([r[2] for r in results]), np.concatenate([r[3] for r in results])
            )
            loss = _fit(model.policy, data, config, rng)
            if config.save_data:
                _save_round_data(
                    out_dir,
                    round_index,
                    data.features[-1],
                    data.labels[-1],
                    rng.get_state().numpy(),
                )
            actor = NumpyActor.from_policy(model.policy)
            selection = _success(
                _episodes(pool, seeded(EVAL_SEED_START, config.selection_episodes, actor)),
                config.env_ids,
            )
            model.save(out_dir / "rounds" / f"round_{round_index}.zip")
            score = (selection["success_rate"], round_index)
            if best is None or score >= best:
                best = score
            entry = {
                "round": round_index,
                "driver": "expert"
                if round_index == 0
                else "student"
                + (" through the safety filter" if config.student_safety_filter else ""),
                "selection_safety_filter": config.student_safety_filter,
                "driver_success": driver["per_env"],
                "labelled_steps": len(data),
                "loss": round(loss, 6),
                "selection": selection,
                "wall_time_s": round(time.perf_counter() - t0, 1),
            }
            record["rounds"].append(entry)
            curve.append(
                {
                    "timesteps": len(data),
                    "round": round_index,
                    "wall_time_s": round(time.perf_counter() - started, 1),
                    "episodes": config.selection_episodes * n,
                    "first_seed": EVAL_SEED_START,
                    "success_rate": selection["success_rate"],
                    "mean_return": selection["mean_return"],
                }
            )
            curve_path.write_text(json.dumps({"evaluations": curve}, indent=2) + "\n")
            config_path.write_text(json.dumps(record, indent=2) + "\n")
            if verbose:
                rates = " ".join(
                    f"{k.split('/')[-1]} {100 * v['success_rate']:.0f}%"
                    for k, v in selection["per_env"].items()
                )
                print(
                    f"round {round_index}: {len(data)} labelled steps, loss {loss:.4f}, "
                    f"selection {100 * selection['success_rate']:.1f}% ({rates}), "
                    f"{entry['wall_time_s']:.0f} s",
                    flush=True,
                )
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    wall_time = time.perf_counter() - started
    assert best is not None
    selected = best[1]
    import shutil

    shutil.copyfile(out_dir / "rounds" / f"round_{selected}.zip", out_dir / "model.zip")
    record["status"] = "done"
    record["results"] = {
        "training_wall_time_s": round(wall_time, 1),
        "timesteps_trained": len(data),
        "selected_model": "best selection success (ties: the later round), among the rounds "
        "selected as this configuration selects"
        + (" (through the safety filter)" if config.student_safety_filter else ""),
        "selected_round": selected,
        "selected_timesteps": int(record["rounds"][selected]["labelled_steps"]),
        "selection_eval": record["rounds"][selected]["selection"],
    }
    config_path.write_text(json.dumps(record, indent=2) + "\n")
    if config.report_episodes > 0:
        policy = load_policy(out_dir / "model.zip", observation_space)
        seeds = [REPORT_SEED_START + i for i in range(config.report_episodes * n)]
        final, per_env = evaluate_over_envs(
            policy.act, config.env_ids, seeds, env_kwargs=kwargs, on_reset=policy.reset
        )
        record["results"]["final_eval"] = final.summary()
        record["results"]["final_eval_per_env"] = {k: v.summary() for k, v in per_env.items()}
        config_path.write_text(json.dumps(record, indent=2) + "\n")
        if verbose:
            print(
                f"selected round {selected}; on {len(seeds)} test seeds "
                f"({REPORT_SEED_START}..{seeds[-1]}): success {final.success_rate:.1%} "
                f"{final.outcomes}; {wall_time:.0f} s",
                flush=True,
            )
    from dpf_gym.rl.plots import plot_learning_curve

    plot_learning_curve(curve_path, out_dir / "learning_curve.png", config_path)
    return record
