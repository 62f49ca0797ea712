"""Imitation of a planner by DAgger (``dpf-gym imitate``): a map-general policy taught by
``dpf_plus``, saved as an SB3 PPO model that the ``rl`` agent plays like any other.

Why: six million PPO steps over four worlds on 2 cores left the general policy at 21% on
Dynamic300x150 and 64% on Dynamic600x600 (docs/rl.md): it never learnt to yield to a
crossing body from a reward that pays progress far more than it charges one collision at the
end of an episode. A planner that yields already exists; CrowdNav trains its RL policies the
same way (imitation first, from ORCA demonstrations). Plain behaviour cloning of ``dpf_plus``
reached 12% on Dynamic600x600 (tune seeds): the student drifts into states the expert never
visits. DAgger (Ross, Gordon and Bagnell, AISTATS 2011) fixes that by letting the student
drive and asking the expert what it would have done there.

## The algorithm

Round 0: the expert drives ``expert_episodes`` episodes per world; every step records the
student's encoded observation (:class:`~dpf_gym.rl.encoder.ObservationEncoder`, the same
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
import time
from pathlib import Path
from typing import Any

import numpy as np

from dpf_gym.rl.actor import NumpyActor
from dpf_gym.rl.imitation_config import (
    HYPERPARAMETER_FILE_FORMAT,
    RESUMABLE_FIELDS,
    ImitationConfig,
    ImitationConfigError,
    canonical_env_ids,
    recorded_config,
    validate,
)
from dpf_gym.rl.imitation_data import (
    EpisodeJob,
    RoundData,
    load_round_data,
    play_episodes,
    round_data_path,
    save_round_data,
    success_summary,
)
from dpf_gym.rl.imitation_fit import fit_actor, new_student
from dpf_gym.rl.wrappers import (
    EVAL_SEED_START,
    REPORT_SEED_START,
    TRAIN_SEED_END,
    EncoderConfig,
    observation_signature,
)

__all__ = ["imitate"]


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
    from dpf_gym.outputs import prepare_folder
    from dpf_gym.rl.policy import require_sb3

    # env specs by their canonical names, as compare names them
    config = dataclasses.replace(config, env_ids=canonical_env_ids(config.env_ids))
    observation_space, _ = validate(config)
    require_sb3()
    out_dir = Path(out_dir)
    previous = _check_resume(config, out_dir) if resume else None
    if not resume and (out_dir / "config.json").exists() and not overwrite:
        raise ImitationConfigError(
            f"--out {out_dir} holds an earlier run (config.json); pass --overwrite to replace "
            "it, --resume to continue it, or choose another --out"
        )
    prepare_folder(out_dir, "--out")
    import torch

    encoder_config = _encoder_config(config, observation_space)
    torch.set_num_threads(config.torch_threads)
    model = new_student(config, encoder_config, config.seed)
    rng = torch.Generator().manual_seed(config.seed)
    record = _new_record(config, encoder_config, observation_space, previous)
    _write_hyperparameters(out_dir, config)
    (out_dir / "rounds").mkdir(exist_ok=True)
    progress = _Progress()
    done = 0
    if previous is not None:
        done = len(previous["rounds"])
        if done > 0:  # else nothing finished: start afresh
            _restore(progress, config, out_dir, previous, model, rng)
    started = time.perf_counter() - progress.elapsed
    _run_rounds(
        progress,
        range(done, config.rounds + 1),
        config,
        encoder_config,
        out_dir,
        model,
        rng,
        record,
        started,
        verbose,
    )
    wall_time = time.perf_counter() - started
    _select(record, config, out_dir, progress, wall_time)
    if config.report_episodes > 0:
        _report(record, config, out_dir, observation_space, wall_time, verbose)
    from dpf_gym.rl.plots import plot_learning_curve

    plot_learning_curve(
        out_dir / "learning_curve.json", out_dir / "learning_curve.png", out_dir / "config.json"
    )
    return record


def _check_resume(config: ImitationConfig, out_dir: Path) -> dict[str, Any]:
    """The record of the run ``--resume`` continues in ``out_dir``, checked: the same
    configuration but for :data:`RESUMABLE_FIELDS`, its data and round zips all there, and
    rounds left to run.

    Raises:
        ImitationConfigError: what cannot be resumed as asked, and what to give instead.
    """
    recorded = recorded_config(out_dir)
    changed = [
        f"{f.name} {getattr(config, f.name)!r} (recorded {getattr(recorded, f.name)!r})"
        for f in dataclasses.fields(ImitationConfig)
        if f.name not in RESUMABLE_FIELDS and getattr(config, f.name) != getattr(recorded, f.name)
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
        if not round_data_path(out_dir, round_index).is_file():
            load_round_data(out_dir, round_index)
        if not (out_dir / "rounds" / f"round_{round_index}.zip").is_file():
            raise ImitationConfigError(
                f"--resume: {out_dir / 'rounds' / f'round_{round_index}.zip'} is missing; "
                "the run cannot be continued, start a new one"
            )
    return previous


def _encoder_config(config: ImitationConfig, observation_space: Any) -> EncoderConfig:
    """The student's encoder, scaled by the first world's robot (read at a reset)."""
    from dpf_gym.envs.specs import make_env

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
    return encoder_config


def _new_record(
    config: ImitationConfig,
    encoder_config: EncoderConfig,
    observation_space: Any,
    previous: dict[str, Any] | None,
) -> dict[str, Any]:
    """The run's ``config.json`` before its rounds; a resumed run keeps its finished rounds
    and where it started, and adds this start to ``"resumed"``."""
    from dpf_gym.rl.provenance import provenance
    from dpf_gym.rl.train_envs import world_of_env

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
    if previous is not None:  # resume: the finished rounds stay as they were recorded
        done = len(previous["rounds"])
        for key in ("versions", "machine"):  # where it started; each resume adds its own
            record[key] = previous.get(key, record[key])
        record["rounds"] = previous["rounds"]
        record["resumed"] = [
            *previous.get("resumed", []),
            {"after_round": done - 1, **provenance()},
        ]
    return record


def _write_hyperparameters(out_dir: Path, config: ImitationConfig) -> None:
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


def _demonstration_jobs(
    config: ImitationConfig,
    encoder_config: EncoderConfig,
    first_episode: int,
    per_env: int,
    actor: NumpyActor | None,
) -> list[EpisodeJob]:
    """``per_env`` labelled episodes per world from episode ``first_episode`` of the run
    (train seeds; ``actor`` None: the expert drives)."""
    n = len(config.env_ids)
    return [
        EpisodeJob(
            config.env_ids[j % n],
            (config.seed + first_episode + j) % TRAIN_SEED_END,
            config.expert,
            actor,
            encoder_config,
            dict(config.env_kwargs),
            config.student_safety_filter,
        )
        for j in range(per_env * n)
    ]


def _selection_jobs(
    config: ImitationConfig, encoder_config: EncoderConfig, actor: NumpyActor
) -> list[EpisodeJob]:
    """The selection episodes of ``actor``, unlabelled, on tune seeds."""
    n = len(config.env_ids)
    return [
        EpisodeJob(
            config.env_ids[i % n],
            EVAL_SEED_START + i,
            None,
            actor,
            encoder_config,
            dict(config.env_kwargs),
            config.student_safety_filter,
        )
        for i in range(config.selection_episodes * n)
    ]


@dataclasses.dataclass
class _Progress:
    """What the rounds carry from one to the next."""

    data: RoundData = dataclasses.field(default_factory=RoundData)
    curve: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    best: tuple[float, int] | None = None  # (selection success, round): the best so far
    episode: int = 0  # labelled episodes played, over rounds
    actor: NumpyActor | None = None  # the student that drives the next round
    elapsed: float = 0.0  # wall time of the rounds already finished


def _restore(
    progress: _Progress,
    config: ImitationConfig,
    out_dir: Path,
    previous: dict[str, Any],
    model: Any,
    rng: Any,
) -> None:
    """Continue after the finished rounds of ``previous``: their data, the last round's
    weights and fitting RNG, the learning curve, the best round selected as ``config``
    selects."""
    import torch

    done = len(previous["rounds"])
    for round_index in range(done):
        x_round, y_round, rng_state = load_round_data(out_dir, round_index)
        progress.data.append(x_round, y_round)
    rng.set_state(torch.from_numpy(np.asarray(rng_state, np.uint8)))
    model.set_parameters(str(out_dir / "rounds" / f"round_{done - 1}.zip"), device="cpu")
    progress.actor = NumpyActor.from_policy(model.policy)
    curve_path = out_dir / "learning_curve.json"
    if curve_path.is_file():
        progress.curve = json.loads(curve_path.read_text())["evaluations"][:done]
    progress.elapsed = float(progress.curve[-1]["wall_time_s"]) if progress.curve else 0.0
    for entry in previous["rounds"]:
        if entry.get("selection_safety_filter", False) != config.student_safety_filter:
            continue  # selected another way (with or without the filter): not comparable
        score = (entry["selection"]["success_rate"], entry["round"])
        progress.best = score if progress.best is None or score >= progress.best else progress.best
    n = len(config.env_ids)
    progress.episode = n * (config.expert_episodes + config.round_episodes * (done - 1))


def _run_rounds(
    progress: _Progress,
    rounds: range,
    config: ImitationConfig,
    encoder_config: EncoderConfig,
    out_dir: Path,
    model: Any,
    rng: Any,
    record: dict[str, Any],
    started: float,
    verbose: int,
) -> None:
    """Play, fit, select and record each round of ``rounds`` (episodes in a process pool
    of ``config.workers``)."""
    import multiprocessing

    pool = multiprocessing.Pool(config.workers) if config.workers > 1 else None
    try:
        for round_index in rounds:
            entry, loss = _run_round(
                progress, round_index, pool, config, encoder_config, out_dir, model, rng
            )
            record["rounds"].append(entry)
            progress.curve.append(
                {
                    "timesteps": len(progress.data),
                    "round": round_index,
                    "wall_time_s": round(time.perf_counter() - started, 1),
                    "episodes": config.selection_episodes * len(config.env_ids),
                    "first_seed": EVAL_SEED_START,
                    "success_rate": entry["selection"]["success_rate"],
                    "mean_return": entry["selection"]["mean_return"],
                }
            )
            (out_dir / "learning_curve.json").write_text(
                json.dumps({"evaluations": progress.curve}, indent=2) + "\n"
            )
            (out_dir / "config.json").write_text(json.dumps(record, indent=2) + "\n")
            if verbose:
                _print_round(entry, len(progress.data), loss)
    finally:
        if pool is not None:
            pool.close()
            pool.join()


def _run_round(
    progress: _Progress,
    round_index: int,
    pool: Any,
    config: ImitationConfig,
    encoder_config: EncoderConfig,
    out_dir: Path,
    model: Any,
    rng: Any,
) -> tuple[dict[str, Any], float]:
    """One round: its labelled episodes, the fit on all the data, the selection episodes,
    the round's zip (and data); returns the round's entry of ``config.json`` and the fit's
    loss."""
    t0 = time.perf_counter()
    n = len(config.env_ids)
    per_env = config.expert_episodes if round_index == 0 else config.round_episodes
    jobs = _demonstration_jobs(config, encoder_config, progress.episode, per_env, progress.actor)
    results = play_episodes(pool, jobs)
    progress.episode += per_env * n
    driver = success_summary(results, config.env_ids)
    data = progress.data
    data.append(np.concatenate([r[2] for r in results]), np.concatenate([r[3] for r in results]))
    loss = fit_actor(model.policy, data, config, rng)
    if config.save_data:
        save_round_data(
            out_dir, round_index, data.features[-1], data.labels[-1], rng.get_state().numpy()
        )
    progress.actor = NumpyActor.from_policy(model.policy)
    selection = success_summary(
        play_episodes(pool, _selection_jobs(config, encoder_config, progress.actor)),
        config.env_ids,
    )
    model.save(out_dir / "rounds" / f"round_{round_index}.zip")
    score = (selection["success_rate"], round_index)
    if progress.best is None or score >= progress.best:
        progress.best = score
    entry = {
        "round": round_index,
        "driver": "expert"
        if round_index == 0
        else "student" + (" through the safety filter" if config.student_safety_filter else ""),
        "selection_safety_filter": config.student_safety_filter,
        "driver_success": driver["per_env"],
        "labelled_steps": len(data),
        "loss": round(loss, 6),
        "selection": selection,
        "wall_time_s": round(time.perf_counter() - t0, 1),
    }
    return entry, loss


def _print_round(entry: dict[str, Any], labelled_steps: int, loss: float) -> None:
    selection = entry["selection"]
    rates = " ".join(
        f"{k.split('/')[-1]} {100 * v['success_rate']:.0f}%"
        for k, v in selection["per_env"].items()
    )
    print(
        f"round {entry['round']}: {labelled_steps} labelled steps, loss {loss:.4f}, "
        f"selection {100 * selection['success_rate']:.1f}% ({rates}), "
        f"{entry['wall_time_s']:.0f} s",
        flush=True,
    )


def _select(
    record: dict[str, Any],
    config: ImitationConfig,
    out_dir: Path,
    progress: _Progress,
    wall_time: float,
) -> None:
    """Copy the best round's zip to ``model.zip`` and record the run as done."""
    import shutil

    assert progress.best is not None
    selected = progress.best[1]
    shutil.copyfile(out_dir / "rounds" / f"round_{selected}.zip", out_dir / "model.zip")
    record["status"] = "done"
    record["results"] = {
        "training_wall_time_s": round(wall_time, 1),
        "timesteps_trained": len(progress.data),
        "selected_model": "best selection success (ties: the later round), among the rounds "
        "selected as this configuration selects"
        + (" (through the safety filter)" if config.student_safety_filter else ""),
        "selected_round": selected,
        "selected_timesteps": int(record["rounds"][selected]["labelled_steps"]),
        "selection_eval": record["rounds"][selected]["selection"],
    }
    (out_dir / "config.json").write_text(json.dumps(record, indent=2) + "\n")


def _report(
    record: dict[str, Any],
    config: ImitationConfig,
    out_dir: Path,
    observation_space: Any,
    wall_time: float,
    verbose: int,
) -> None:
    """Play the saved ``model.zip`` on the test seeds, as the ``rl`` agent plays it."""
    from dpf_gym.rl.evaluation import evaluate_over_envs
    from dpf_gym.rl.policy import load_policy

    n = len(config.env_ids)
    policy = load_policy(out_dir / "model.zip", observation_space)
    seeds = [REPORT_SEED_START + i for i in range(config.report_episodes * n)]
    final, per_env = evaluate_over_envs(
        policy.act,
        config.env_ids,
        seeds,
        env_kwargs=dict(config.env_kwargs),
        on_reset=policy.reset,
    )
    record["results"]["final_eval"] = final.summary()
    record["results"]["final_eval_per_env"] = {k: v.summary() for k, v in per_env.items()}
    (out_dir / "config.json").write_text(json.dumps(record, indent=2) + "\n")
    if verbose:
        print(
            f"selected round {record['results']['selected_round']}; on {len(seeds)} test "
            f"seeds ({REPORT_SEED_START}..{seeds[-1]}): success {final.success_rate:.1%} "
            f"{final.outcomes}; {wall_time:.0f} s",
            flush=True,
        )
