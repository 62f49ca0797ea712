"""Comparison sweeps: every agent on every env id over the same seeds, resumable, parallel.

A sweep is planned (:func:`make_plan`: names checked, episodes per env, the agents that can
run on each env), then run (:func:`sweep`) into ``records.csv``, one flushed line per
finished episode. :func:`run_compare` does the whole ``dpf-gym compare``: plan, resume or
start ``DIR``, sweep, statistics, figures, report.

Fairness: every agent of an env meets the same seeds (by default the first ones of the
``test`` split, :mod:`dpf_gym.seeds`), so the same start/goal jitter and the same
moving-body draws. Agents are named by specs (``dpf``, ``dpf:switching=false``); on an env
with moving bodies the default agent list adds the ablations of :data:`ABLATIONS`. Records are identical whatever the number
of worker processes (timing columns aside), because an episode depends only on its env id,
agent and seed.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dpf_gym.evaluation.records import (
    EpisodeRecord,
    RecordsFileError,
    RecordWriter,
    read_records,
    write_records,
)
from dpf_gym.evaluation.runner import run_episode

__all__ = [
    "AGENT_ORDER",
    "CONFIG_NAME",
    "CompareError",
    "ComparePlan",
    "CompareResult",
    "DEFAULT_EPISODES",
    "Job",
    "PAPER_EPISODES",
    "RECORDS_NAME",
    "SweepInterrupted",
    "agent_params_for",
    "env_facts",
    "make_figures",
    "make_plan",
    "prepare_out_dir",
    "run_compare",
    "run_job",
    "sweep",
]

#: the paper's two experiments: env id -> number of runs (Table I, Table II)
PAPER_EPISODES: dict[str, int] = {
    "dpf_gym/Static300x150-v0": 100,
    "dpf_gym/Dynamic600x600-v0": 50,
}
#: episodes per env id when neither ``--episodes`` nor the paper fixes the number
DEFAULT_EPISODES = 50
#: the order agents appear in tables and figures (agents not listed follow, in registry order)
AGENT_ORDER: tuple[str, ...] = ("dpf", "orca", "dwa", "dstar_lite", "astar", "dijkstra", "pf", "rl")
#: variants the default comparison adds on envs with moving bodies: what each part of D-PF
#: is worth, and A* given the same replanning and local layer
ABLATIONS: tuple[str, ...] = (
    "dpf:switching=false",
    "dpf:safety_filter=false",
    "dpf:replan=false",
    "astar:replan=on_block:safety_filter=true",
)
#: the split compare reports on by default
DEFAULT_SPLIT = "test"

RECORDS_NAME = "records.csv"
CONFIG_NAME = "config.json"
#: version of the layout of config.json and records.csv
FORMAT_VERSION = 2


class CompareError(ValueError):
    """A comparison that cannot start: bad names, bad numbers, a foreign results folder."""


class SweepInterrupted(RuntimeError):
    """The sweep was stopped (Ctrl-C) after ``done`` of ``total`` episodes were saved."""

    def __init__(self, done: int, total: int, records_path: Path) -> None:
        super().__init__(
            f"interrupted: {done} of {total} episodes are saved in {records_path}; run the "
            "same command again to resume"
        )
        self.done = done
        self.total = total
        self.records_path = records_path


@dataclass(frozen=True)
class Job:
    """One episode of a sweep."""

    env_id: str
    agent: str
    seed: int

    @property
    def key(self) -> tuple[str, str, int]:
        return (self.env_id, self.agent, self.seed)


@dataclass(frozen=True)
class ComparePlan:
    """What a sweep runs: env ids, agents per env, episodes per env, seeds.

    ``skipped[env_id][agent]`` says why a requested agent does not run on an env (for
    example an RL agent without a shipped policy for that id).
    """

    env_ids: tuple[str, ...]
    agents: tuple[str, ...]
    episodes: dict[str, int]
    seed: int
    agents_by_env: dict[str, tuple[str, ...]]
    skipped: dict[str, dict[str, str]] = field(default_factory=dict)
    split: str = DEFAULT_SPLIT

    def seeds(self, env_id: str) -> list[int]:
        """The seeds every agent meets on ``env_id``: ``episodes`` seeds of the split from
        offset ``seed``."""
        from dpf_gym.seeds import split_seeds

        return split_seeds(self.split, self.episodes[env_id], self.seed)

    @property
    def first_seed(self) -> int:
        """The absolute first seed (the one figures replay)."""
        from dpf_gym.seeds import SPLITS

        return SPLITS[self.split].start + self.seed

    def jobs(self) -> list[Job]:
        """Every episode, in the canonical order of ``records.csv`` (env, agent, seed)."""
        return [
            Job(env_id, agent, seed)
            for env_id in self.env_ids
            for agent in self.agents_by_env[env_id]
            for seed in self.seeds(env_id)
        ]

    def to_json(self) -> dict[str, Any]:
        """The run configuration stored in ``DIR/config.json`` (what a resume must match)."""
        return {
            "format": FORMAT_VERSION,
            "env_ids": list(self.env_ids),
            "agents": list(self.agents),
            "episodes": {env_id: self.episodes[env_id] for env_id in self.env_ids},
            "split": self.split,
            "seed": self.seed,
            "agents_by_env": {env_id: list(self.agents_by_env[env_id]) for env_id in self.env_ids},
        }


# -- names ---------------------------------------------------------------------------------
def valid_env_ids() -> list[str]:
    """The env ids a comparison accepts: dpf_gym's registered ids."""
    from dpf_gym import ENV_IDS

    return list(ENV_IDS)


def resolve_env_id(name: str) -> str:
    """``name`` as a full env id (``dpf_gym/`` may be left out); CompareError if unknown."""
    valid = valid_env_ids()
    for candidate in (name, f"dpf_gym/{name}"):
        if candidate in valid:
            return candidate
    raise CompareError(f"unknown env id {name!r}; valid env ids: {', '.join(valid)}")


def registered_agents() -> list[str]:
    """The agent names of :data:`dpf_gym.agents.AGENTS`, in :data:`AGENT_ORDER`."""
    from dpf_gym.agents import AGENTS

    known = [name for name in AGENT_ORDER if name in AGENTS]
    return known + [name for name in AGENTS if name not in known]


def resolve_agents(names: Iterable[str] | None) -> tuple[str, ...]:
    """The requested agent specs (all registered agents for None); CompareError if one is
    unknown or malformed (see :func:`dpf_gym.agents.parse_agent_spec`)."""
    from dpf_gym.agents import AgentSpecError, parse_agent_spec

    valid = registered_agents()
    if names is None:
        if not valid:
            raise CompareError("no agents are registered in dpf_gym.agents.AGENTS")
        return tuple(valid)
    requested: list[str] = []
    for name in names:
        name = ":".join(part.strip() for part in name.strip().split(":"))
        if not name:
            continue
        base = name.split(":", 1)[0]
        if base not in valid:
            raise CompareError(
                f"unknown agent {base!r}; valid agents: {', '.join(valid) or '(none registered)'}"
            )
        try:
            parse_agent_spec(name)
        except AgentSpecError as error:
            raise CompareError(str(error)) from None
        if name not in requested:
            requested.append(name)
    if not requested:
        raise CompareError(f"no agents given; valid agents: {', '.join(valid)}")
    return tuple(requested)


def agent_params_for(agent: str, env_id: str) -> dict[str, Any]:
    """Parameters an agent spec needs for an env: ``env_id`` for an agent whose ``Params``
    has that field (a learned policy is trained per env id) and that its spec does not set,
    none otherwise."""
    from dpf_gym.agents import AGENTS, agent_base_name

    if ":" in agent and "env_id=" in agent:
        return {}
    agent = agent_base_name(agent)
    params_cls = getattr(AGENTS[agent], "Params", None)
    if params_cls is not None and dataclasses.is_dataclass(params_cls):
        if "env_id" in {f.name for f in dataclasses.fields(params_cls)}:
            return {"env_id": env_id}
    elif agent == "rl":
        return {"env_id": env_id}
    return {}


def has_moving_bodies(env_id: str) -> bool:
    """Whether an env id has moving bodies (where the ablations mean something)."""
    import gymnasium as gym

    env = gym.make(env_id)
    try:
        world = env.unwrapped.config.world
        return bool(world.moving_bodies) or (world.random is not None and world.random.n_moving > 0)
    finally:
        env.close()


def make_plan(
    env_ids: Sequence[str] | None = None,
    agents: Sequence[str] | None = None,
    episodes: int | None = None,
    seed: int = 0,
    note: Callable[[str], None] | None = None,
    split: str = DEFAULT_SPLIT,
    ablations: bool | None = None,
) -> ComparePlan:
    """Check every name and number and decide what runs, before any episode runs.

    Args:
        env_ids: env ids (``dpf_gym/`` may be left out); None for the paper's two.
        agents: agent names; None for every registered agent.
        episodes: episodes per env id; None for the paper's numbers (100 on the static map,
            50 on the dynamic one, :data:`DEFAULT_EPISODES` elsewhere).
        seed: offset of the first seed within the split; env ``e`` runs the split's seeds
            ``start + seed .. start + seed + episodes(e) - 1``.
        note: called with a line for each agent skipped on an env, and with the warning
            when the split is not ``test`` (default: print to stderr).
        split: the seed split (:data:`dpf_gym.seeds.SPLITS`), ``test`` by default.
        ablations: add :data:`ABLATIONS` on envs with moving bodies; None (default) adds
            them when ``agents`` is None (the default run).

    Raises:
        CompareError: an unknown env id or agent (the message lists the valid names), or an
            episode count below 1, or a seed below 0.
    """
    if episodes is not None and (
        isinstance(episodes, bool) or int(episodes) != episodes or episodes < 1
    ):
        raise CompareError(f"--episodes must be a whole number >= 1, got {episodes!r}")
    if int(seed) != seed or seed < 0:
        raise CompareError(f"--seed must be a whole number >= 0, got {seed!r}")
    from dpf_gym.seeds import SPLITS, SplitError, split_seeds

    if split not in SPLITS:
        raise CompareError(f"unknown --split {split!r}; valid splits: {', '.join(SPLITS)}")
    resolved_envs: list[str] = []
    for name in env_ids if env_ids else list(PAPER_EPISODES):
        env_id = resolve_env_id(name)
        if env_id not in resolved_envs:
            resolved_envs.append(env_id)
    with_ablations = agents is None if ablations is None else bool(ablations)
    resolved_agents = resolve_agents(agents)
    counts = {
        env_id: int(episodes)
        if episodes is not None
        else PAPER_EPISODES.get(env_id, DEFAULT_EPISODES)
        for env_id in resolved_envs
    }
    if note is None:

        def note(line: str) -> None:
            print(line, file=sys.stderr)

    for env_id, count in counts.items():
        try:
            split_seeds(split, count, int(seed))
        except SplitError as error:
            raise CompareError(f"{env_id}: {error}; lower --episodes or --seed") from None
    if split != DEFAULT_SPLIT:
        note(
            f"warning: seeds of the {split!r} split ({SPLITS[split].purpose}); report "
            f"numbers on the {DEFAULT_SPLIT!r} split"
        )
    agents_by_env: dict[str, tuple[str, ...]] = {}
    skipped: dict[str, dict[str, str]] = {}
    all_agents = list(resolved_agents)
    for env_id in resolved_envs:
        runnable = []
        wanted = list(resolved_agents)
        if with_ablations and has_moving_bodies(env_id):
            wanted += [
                a for a in ABLATIONS if a not in wanted and a.split(":")[0] in resolved_agents
            ]
        for agent in wanted:
            if agent not in all_agents:
                all_agents.append(agent)
            reason = _cannot_run(agent, env_id)
            if reason is None:
                runnable.append(agent)
            else:
                skipped.setdefault(env_id, {})[agent] = reason
                note(f"note: skipping agent {agent!r} on {env_id}: {reason}")
        agents_by_env[env_id] = tuple(runnable)
    if not any(agents_by_env.values()):
        raise CompareError("none of the requested agents can run on the requested envs")
    return ComparePlan(
        env_ids=tuple(resolved_envs),
        agents=tuple(all_agents),
        episodes=counts,
        seed=int(seed),
        agents_by_env=agents_by_env,
        skipped=skipped,
        split=split,
    )


def _cannot_run(agent: str, env_id: str) -> str | None:
    """None if ``agent`` can be built for ``env_id``; else why not.

    Only an agent that takes the env id (a learned policy) may be unavailable for an env,
    when no policy is shipped for it: it is skipped with a note. Any other agent that fails
    to build is a bug, and the error propagates.
    """
    import gymnasium as gym

    from dpf_gym.agents import make_agent

    env = gym.make(env_id)
    try:
        params = agent_params_for(agent, env_id)
        try:
            make_agent(agent, env.observation_space, env.action_space, **params)
        except Exception as error:  # noqa: BLE001 - a missing policy may raise anything
            if "env_id" not in params:
                raise
            return f"{type(error).__name__}: {error}"
    finally:
        env.close()
    return None


# -- running ---------------------------------------------------------------------------------
# per process: env id -> env, made once and reset with each episode's seed
_ENVS: dict[str, Any] = {}
# per process: (env id, agent) pairs whose code paths have run once (see _warm_up)
_WARM: set[tuple[str, str]] = set()


def _warm_up(env: Any, env_id: str, agent: str) -> None:
    """One untimed reset and step of a fresh agent, the first time a process runs it.

    The first call of a numba kernel in a process loads (or compiles) its machine code;
    without this the first episode of each worker would carry that time in plan_time_s.
    The env is reset again with the episode's seed afterwards, so records do not change.
    """
    from dpf_gym.agents import make_agent
    from dpf_gym.agents.tracking import StaticMap
    from dpf_gym.evaluation.runner import agent_reset_info

    if (env_id, agent) in _WARM:
        return
    _WARM.add((env_id, agent))
    instance = make_agent(
        agent, env.observation_space, env.action_space, **agent_params_for(agent, env_id)
    )
    observation, info = env.reset(seed=0)
    instance.reset(observation, agent_reset_info(info, instance))
    instance.predict(observation, deterministic=True)
    # the per-map preprocessing is charged to the first real episode (plan_time_offline_s)
    StaticMap.clear_cache()


def run_job(job: Job) -> EpisodeRecord:
    """Run one episode of a sweep (top-level, so worker processes can run it)."""
    import gymnasium as gym

    from dpf_gym.evaluation.runner import episode_env_kwargs

    kwargs = episode_env_kwargs(job.agent)  # the privileged channel for the oracle only
    key = (job.env_id, bool(kwargs))
    env = _ENVS.get(key)
    if env is None:
        env = _ENVS[key] = gym.make(job.env_id, **kwargs)
    try:
        _warm_up(env, job.env_id, job.agent)
        return run_episode(
            job.env_id,
            job.agent,
            job.seed,
            agent_params=agent_params_for(job.agent, job.env_id),
            env=env,
        )
    except Exception as error:
        raise RuntimeError(
            f"agent {job.agent!r} on {job.env_id} with seed {job.seed} failed: "
            f"{type(error).__name__}: {error}"
        ) from error


def _worker_init() -> None:
    # one math-library thread per worker process: N workers on N cores, not N x threads
    # (set before any agent imports torch or a BLAS; a user's own setting wins)
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(name, "1")
    import dpf_gym  # noqa: F401 - registers the env ids in a spawned process


def _progress_bar(total: int, initial: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=initial,
        desc="episodes",
        unit="ep",
        disable=not enabled,
        dynamic_ncols=True,
        # a log file gets a line per update: fewer of them when stderr is not a terminal
        mininterval=0.1 if sys.stderr.isatty() else 5.0,
        file=sys.stderr,
    )


def sweep(
    jobs: Sequence[Job],
    records_path: str | os.PathLike,
    workers: int = 1,
    progress: bool = True,
) -> list[EpisodeRecord]:
    """Run every job not yet in ``records_path``, appending one flushed line per episode.

    Finished episodes already in the file are kept and not rerun (resume), a torn last
    line is dropped first. At the end the file is rewritten in job order, so its content
    does not depend on ``workers``. Returns the records in job order.

    With ``workers > 1`` the episodes run in spawned processes, so a script that calls
    this must guard its entry point with ``if __name__ == "__main__":``.

    Args:
        jobs: the episodes, e.g. :meth:`ComparePlan.jobs`.
        records_path: the ``records.csv`` to resume from and append to.
        workers: worker processes; 1 runs in this process.
        progress: show a progress bar on stderr.

    Raises:
        SweepInterrupted: on Ctrl-C; the finished episodes stay in the file.
        RuntimeError: an episode failed (names the agent, env and seed); the finished
            episodes stay in the file.
    """
    if workers < 1:
        raise CompareError(f"--workers must be >= 1, got {workers}")
    records_path = Path(records_path)
    wanted = {job.key: job for job in jobs}
    done: dict[tuple[str, str, int], EpisodeRecord] = {}
    for record in read_records(records_path, repair=True):
        if record.key not in wanted:
            raise CompareError(
                f"{records_path} holds an episode that is not part of this comparison "
                f"({record.agent} on {record.env_id}, seed {record.seed}); use another --out "
                "folder or delete that file"
            )
        done.setdefault(record.key, record)
    todo = [job for job in jobs if job.key not in done]
    bar = _progress_bar(len(wanted), len(done), progress)
    writer = RecordWriter(records_path)
    try:

        def finish(record: EpisodeRecord) -> None:
            writer.write(record)
            done[record.key] = record
            bar.set_postfix_str(f"{record.agent} {record.env_id.split('/')[-1]}", refresh=False)
            bar.update(1)

        try:
            if workers == 1 or len(todo) <= 1:
                for job in todo:
                    finish(run_job(job))
            else:
                _run_parallel(todo, workers, finish)
        except KeyboardInterrupt:
            raise SweepInterrupted(len(done), len(wanted), records_path) from None
    finally:
        writer.close()
        bar.close()
    records = [done[job.key] for job in jobs]
    write_records(records_path, records)
    return records


def _run_parallel(
    todo: Sequence[Job], workers: int, finish: Callable[[EpisodeRecord], None]
) -> None:
    import multiprocessing

    # spawn, not fork: no inherited locks or threads from the parent (tqdm, numba, BLAS)
    context = multiprocessing.get_context("spawn")
    executor = ProcessPoolExecutor(
        max_workers=min(workers, len(todo)), mp_context=context, initializer=_worker_init
    )
    pending: set[Future] = set()
    queue = list(reversed(todo))
    try:
        # keep a few jobs per worker in flight, so that an interrupt loses little work
        while queue or pending:
            while queue and len(pending) < 2 * workers:
                pending.add(executor.submit(run_job, queue.pop()))
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                finish(future.result())
    except BaseException:
        for future in pending:
            future.cancel()
        executor.shutdown(wait=False, cancel_futures=True)
        raise
    executor.shutdown(wait=True)


# -- the results folder -------------------------------------------------------------------------
def prepare_out_dir(out_dir: str | os.PathLike, plan: ComparePlan) -> int:
    """Create ``out_dir`` or check that it holds this plan's run; returns episodes done.

    Writes ``config.json`` for a new folder. A folder whose ``config.json`` (or whose
    ``records.csv`` without a ``config.json``) belongs to another configuration is refused,
    so that a resume never mixes two comparisons.

    Raises:
        CompareError: the folder holds another comparison (the message says what differs).
    """
    from dpf_gym.outputs import OutputPathError, prepare_folder

    out_dir = Path(out_dir)
    try:
        prepare_folder(out_dir, "--out")
    except OutputPathError as error:
        raise CompareError(str(error)) from None
    config_path = out_dir / CONFIG_NAME
    records_path = out_dir / RECORDS_NAME
    wanted = plan.to_json()
    if config_path.exists():
        try:
            stored = json.loads(config_path.read_text())
        except (OSError, json.JSONDecodeError) as error:
            raise CompareError(
                f"{config_path} is unreadable ({error}); delete it or use another --out"
            ) from None
        differences = _config_differences(stored, wanted)
        if differences:
            raise CompareError(
                f"{out_dir} holds results of another configuration ({'; '.join(differences)}); "
                "rerun with the same options to resume it, or use another --out folder"
            )
    elif records_path.exists() and records_path.stat().st_size > 0:
        raise CompareError(
            f"{records_path} exists but {config_path} does not, so its configuration is "
            "unknown; use another --out folder or delete that file"
        )
    else:
        config_path.write_text(json.dumps(wanted, indent=2) + "\n")
    try:
        return len({r.key for r in read_records(records_path)})
    except RecordsFileError as error:
        raise CompareError(f"cannot resume: {error}") from None


def _config_differences(stored: dict[str, Any], wanted: dict[str, Any]) -> list[str]:
    labels = {
        "format": "file format",
        "env_ids": "env ids",
        "agents": "agents",
        "episodes": "episodes per env",
        "split": "seed split",
        "seed": "seed",
        "agents_by_env": "agents that run on each env",
    }
    return [
        f"{labels[key]}: stored {stored.get(key)!r}, now {wanted[key]!r}"
        for key in wanted
        if stored.get(key) != wanted[key]
    ]


# -- the whole comparison ---------------------------------------------------------------------
@dataclass
class CompareResult:
    """What :func:`run_compare` produced."""

    plan: ComparePlan
    records: list[EpisodeRecord]
    summary: dict[str, Any]
    notes: dict[str, list[str]]
    files: dict[str, Path]
    timings_s: dict[str, float]
    paired: dict[str, Any] = field(default_factory=dict)


def _jsonable(value: Any) -> Any:
    """JSON-safe copy: NaN and infinities become null, numpy scalars plain numbers."""
    import math

    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def env_facts(env_id: str, seed: int) -> dict[str, Any]:
    """Facts the report quotes about an env: speed, grid, shortest path at ``seed``."""
    import gymnasium as gym
    import numpy as np

    from dpf_gym.grid import cm_to_cell
    from dpf_gym.planning import shortest_path

    env = gym.make(env_id)
    try:
        _, info = env.reset(seed=seed)
        prior = info["map_prior"]
        free = ~np.asarray(prior["inflated"], dtype=bool)
        start = tuple(int(v) for v in cm_to_cell(info["start_cm"], prior))
        goal = tuple(int(v) for v in cm_to_cell(info["goal_cm"], prior))
        result = shortest_path(free, start, goal, "astar")
        config = env.unwrapped.config
        return {
            "max_speed_cm_s": float(config.robot.max_speed_cm_s),
            "control_dt_s": float(config.episode.control_dt_s),
            "resolution_cm": float(prior["resolution_cm"]),
            "free_cells": int(free.sum()),
            "shortest_cm": float(result.cost * prior["resolution_cm"]) if result.found else None,
            "n_moving_bodies": len(config.world.moving_bodies),
        }
    finally:
        env.close()


def _figure_targets(plan: ComparePlan) -> tuple[str, str, str | None]:
    """(static env, dynamic env, showcase agent on the dynamic env) for the figures."""
    from dpf_gym.evaluation.report import DYNAMIC_ENV, STATIC_ENV

    static_env = STATIC_ENV if STATIC_ENV in plan.env_ids else plan.env_ids[0]
    dynamic_env = DYNAMIC_ENV if DYNAMIC_ENV in plan.env_ids else plan.env_ids[-1]
    agents = plan.agents_by_env[dynamic_env]
    showcase = "dpf" if "dpf" in agents else (agents[0] if agents else None)
    return static_env, dynamic_env, showcase


def make_figures(
    plan: ComparePlan,
    records: Sequence[EpisodeRecord],
    out_dir: Path,
    gif_frames: int = 75,
) -> tuple[list[tuple[str, str]], list[str]]:
    """Write every figure into ``out_dir``; returns ``[(file name, caption)]`` and warnings.

    Traced episodes use the plan's first seed, so they replay episodes of ``records.csv``;
    a replay that differs from its record is reported as a warning (non-determinism).
    """
    import math

    from dpf_gym.evaluation import plots
    from dpf_gym.evaluation.animation import save_gif
    from dpf_gym.evaluation.trace import trace_episode

    by_key = {r.key: r for r in records}
    figures: list[tuple[str, str]] = []
    warnings: list[str] = []
    seed = plan.first_seed

    def check(trace) -> None:
        stored = by_key.get(trace.record.key)
        if stored is not None and stored.without_timing() != trace.record.without_timing():
            warnings.append(
                f"replaying {trace.record.agent} on {trace.record.env_id} seed {seed} for a "
                "figure gave another episode than records.csv: the agent or env is not "
                "deterministic"
            )

    static_env, dynamic_env, showcase = _figure_targets(plan)
    static_slug = static_env.split("/")[-1]
    dynamic_slug = dynamic_env.split("/")[-1]
    traces = {}
    for agent in plan.agents_by_env[static_env]:
        traces[agent] = trace_episode(
            static_env, agent, seed, agent_params=agent_params_for(agent, static_env)
        )
        check(traces[agent])
    if traces:
        name = f"fig7_paths_{static_slug}.png"
        plots.plot_static_paths(traces, out_dir / name, static_env)
        figures.append(
            (name, f"Fig. 7: planned and executed paths of every agent, {static_env}, seed {seed}")
        )
        first = next(iter(traces.values()))
        name = f"fig4_potential_{static_slug}.png"
        plots.plot_potential_surface(first.map_prior, first.goal_cm, out_dir / name)
        figures.append(
            (name, f"Fig. 4: potential field of the static map of {static_env} (2-D and 3-D)")
        )
    if showcase is not None:
        stored = by_key.get((dynamic_env, showcase, seed))
        steps = stored.steps if stored is not None else 1000
        every = max(1, math.ceil(steps / gif_frames))
        trace = trace_episode(
            dynamic_env,
            showcase,
            seed,
            agent_params=agent_params_for(showcase, dynamic_env),
            frame_every=every,
        )
        check(trace)
        name = f"fig5_heatmap_{dynamic_slug}.png"
        plots.plot_potential_heatmap(trace, out_dir / name)
        figures.append(
            (name, f"Fig. 5: potential heat map with the perceived moving obstacles, {dynamic_env}")
        )
        name = f"fig8_snapshots_{showcase}_{dynamic_slug}.png"
        plots.plot_snapshots(trace, out_dir / name)
        figures.append((name, f"Fig. 8: snapshots of {showcase} on {dynamic_env}, seed {seed}"))
        name = f"episode_{showcase}_{dynamic_slug}.gif"
        save_gif(trace.frames, out_dir / name, max_frames=gif_frames)
        figures.append((name, f"One {showcase} episode on {dynamic_env}, seed {seed} (animated)"))
    for env_id in plan.env_ids:
        if not plan.agents_by_env[env_id]:
            continue
        name = f"metrics_{env_id.split('/')[-1]}.png"
        plots.plot_metric_boxes(records, env_id, out_dir / name)
        figures.append((name, f"Metrics per agent on {env_id}"))
    return figures, warnings


def run_compare(
    plan: ComparePlan,
    out_dir: str | os.PathLike = "results",
    workers: int = 1,
    progress: bool = True,
    figures: bool = True,
    console: Any = None,
) -> CompareResult:
    """Run a planned comparison into ``out_dir`` and report it.

    Resumes ``out_dir`` if it holds an interrupted run of the same plan, writes
    ``records.csv``, ``config.json``, ``summary.json``, ``report.md`` and the figures, and
    prints the tables (paper beside ours) to ``console`` (a rich Console; None for stdout).

    Raises:
        CompareError: ``out_dir`` holds another comparison, or ``workers < 1``.
        SweepInterrupted, RuntimeError: see :func:`sweep`.
    """
    import time

    from rich.console import Console

    from dpf_gym.evaluation import oracle_join, report
    from dpf_gym.evaluation.stats import paired_comparisons, summarize

    if workers < 1:
        raise CompareError(f"--workers must be >= 1, got {workers}")
    console = console or Console()
    out_dir = Path(out_dir)
    started = time.perf_counter()
    done_before = prepare_out_dir(out_dir, plan)
    total = len(plan.jobs())
    if done_before:
        console.print(f"resuming {out_dir}: {done_before} of {total} episodes already done")
    records = sweep(plan.jobs(), out_dir / RECORDS_NAME, workers=workers, progress=progress)
    records = oracle_join.join_oracle(records)  # oracle_solvable, oracle_travel_time_s
    write_records(out_dir / RECORDS_NAME, records)
    timings = {"sweep": time.perf_counter() - started}
    if done_before:
        console.print(
            f"{total - done_before} episodes run now, {done_before} resumed: the sweep time "
            "covers only the episodes run now"
        )
    summary = summarize(records, seed=plan.seed)
    paired = paired_comparisons(records, reference="dpf", seed=plan.seed)
    facts = {env_id: env_facts(env_id, plan.first_seed) for env_id in plan.env_ids}
    notes = report.difference_notes(summary, facts)
    figure_list: list[tuple[str, str]] = []
    warnings: list[str] = []
    if figures:
        figures_started = time.perf_counter()
        figure_list, warnings = make_figures(plan, records, out_dir)
        timings["figures"] = time.perf_counter() - figures_started
    timings["total"] = time.perf_counter() - started
    files = {
        "records": out_dir / RECORDS_NAME,
        "config": out_dir / CONFIG_NAME,
        "summary": out_dir / "summary.json",
        "report": out_dir / "report.md",
    }
    files.update({name: out_dir / name for name, _ in figure_list})
    payload = {
        "config": plan.to_json(),
        "skipped": plan.skipped,
        "workers": workers,
        "episodes_resumed": done_before,
        "wall_time_s": timings,
        "env_facts": facts,
        "paper": {"table_i": report.PAPER_TABLE_I, "table_ii": report.PAPER_TABLE_II},
        "notes": notes,
        "warnings": warnings,
        "figures": [name for name, _ in figure_list],
        "stats": summary,
        "paired": paired,
        "oracle": {env_id: oracle_join.yardstick(records, env_id) for env_id in plan.env_ids},
    }
    files["summary"].write_text(json.dumps(_jsonable(payload), indent=2) + "\n")
    markdown = report.render_markdown(
        plan.to_json(), summary, notes, figure_list, timings, plan.skipped, paired
    )
    markdown += oracle_join.yardstick_markdown(records, plan.env_ids)
    if warnings:
        markdown += "\n## Warnings\n\n" + "\n".join(f"- {w}" for w in warnings) + "\n"
    files["report"].write_text(markdown)
    result = CompareResult(plan, records, summary, notes, files, timings, paired)
    print_report(result, console, workers)
    for warning in warnings:
        console.print(f"[yellow]warning:[/] {warning}")
    return result


def print_report(result: CompareResult, console: Any, workers: int) -> None:
    """The tables, the notes on differences and the timings, on a rich console."""
    from dpf_gym.evaluation import oracle_join, report

    summary = result.summary
    first = report.table_i(summary)
    if first is not None:
        console.print(first.to_rich())
        for note in result.notes.get("table_i", []):
            console.print(f"  • {note}", highlight=False)
    second = report.table_ii(summary)
    if second is not None:
        console.print(second.to_rich())
        for note in result.notes.get("table_ii", []):
            console.print(f"  • {note}", highlight=False)
    for env_id in result.plan.env_ids:
        table = report.metrics_table(summary, env_id)
        if table is not None:
            console.print(table.to_rich())
        table = report.ablation_table(summary, env_id)
        if table is not None:
            console.print(table.to_rich())
            for line in report.ablation_readings(summary, env_id):
                console.print(f"  • {line}", highlight=False)
        table = report.paired_table(result.paired, env_id)
        if table is not None:
            console.print(table.to_rich())
        table = oracle_join.yardstick_table(result.records, env_id)
        if table is not None:
            console.print(table.to_rich())
    timings = ", ".join(f"{k} {v:.1f} s" for k, v in result.timings_s.items())
    console.print(
        f"{len(result.records)} episodes, --workers {workers}: {timings}. "
        f"Results in {result.files['report'].parent}/ (report.md, records.csv, summary.json)",
        highlight=False,
    )
