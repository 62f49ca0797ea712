"""How a plan's jobs run: in this process, on a local process pool, or on a Ray cluster.

:func:`run_jobs` is the one engine under ``compare`` and ``sweep``: it resumes a
``records.csv`` (finished episodes kept, a torn last line dropped, a foreign row refused),
hands the missing jobs to a backend, appends one flushed line per finished episode, and at
the end rewrites the file in job order, so its content does not depend on the backend or
the number of workers. An episode depends only on its env id (or env spec: the job's
``env_id`` holds its options, and each process makes the env with them), cell, agent and
seed, so the
records are the same row for row on every backend (timing columns aside).

Backends (:func:`make_backend`):

* ``local`` (default): ``workers`` spawned processes (:class:`LocalBackend`); one worker runs
  in this process (:class:`InProcessBackend`).
* ``ray``: tasks on a Ray cluster (:class:`RayBackend`), each a *chunk* of consecutive
  episodes so that the per-task cost of Ray stays small beside the episodes. ``address``
  ``"auto"`` or ``"HOST:PORT"`` joins a running cluster (every node must have dpf_gym
  installed); None starts a local Ray with ``workers`` CPUs for the run and stops it after.
  Ray is the optional extra ``dpf_gym[ray]``.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any, Protocol

from dpf_gym.evaluation.env_specs import env_short_name
from dpf_gym.evaluation.errors import EvaluationError, SweepInterrupted
from dpf_gym.evaluation.folder_lock import hold_folder, release_folder
from dpf_gym.evaluation.plan import Job, agent_params_for, scenario_file_digest
from dpf_gym.evaluation.records import (
    EpisodeRecord,
    RecordWriter,
    read_rows,
    write_rows,
)
from dpf_gym.evaluation.runner import run_episode

__all__ = [
    "BACKENDS",
    "Backend",
    "InProcessBackend",
    "LocalBackend",
    "RayBackend",
    "chunk_size",
    "local_workers",
    "make_backend",
    "run_chunk",
    "run_job",
    "run_jobs",
    "worker_init",
]

#: the backend names ``--backend`` accepts
BACKENDS: tuple[str, ...] = ("local", "ray")

#: called with each finished job and its record, in the order they finish
Finish = Callable[[Job, EpisodeRecord], None]


# -- one episode, in whatever process runs it ----------------------------------------------------
# per process: (env id, cell, privileged) -> env, made once and reset with each episode's seed
_ENVS: dict[tuple[str, tuple, bool], Any] = {}
#: envs kept per process (a sweep visits its cells in order, so a few suffice)
_MAX_ENVS = 4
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


def _env_for(job: Job) -> Any:
    from dpf_gym.evaluation.env_specs import make_env
    from dpf_gym.evaluation.factors import cell_env_kwargs
    from dpf_gym.evaluation.runner import episode_env_kwargs

    # an env spec's options come from job.env_id (make_env); a sweep's cell adds its own
    kwargs = cell_env_kwargs(job.env_id, job.cell) if job.cell else {}
    # the privileged channel for the oracle only
    privileged = episode_env_kwargs(job.agent)
    key = (job.env_id, job.cell, bool(privileged))
    env = _ENVS.get(key)
    if env is None:
        _check_world_file(job)
        while len(_ENVS) >= _MAX_ENVS:
            _ENVS.pop(next(iter(_ENVS))).close()
        env = _ENVS[key] = make_env(job.env_id, **kwargs, **privileged)
    return env


def _check_world_file(job: Job) -> None:
    """Refuse to build a scenario env from a file that changed since the run was planned:
    the records would mix two worlds under one configuration."""
    if job.world_digest is None:
        return
    now = scenario_file_digest(job.env_id)
    if now != job.world_digest:
        raise EvaluationError(
            f"the scenario file of {job.env_id} changed since this run started "
            f"({job.world_digest[:19]}... then, {str(now)[:19]}... now); restore it to finish "
            "this run, or start the edited world in another --out folder"
        )


def run_job(job: Job) -> EpisodeRecord:
    """Run one episode (top-level, so worker processes can run it).

    Raises:
        RuntimeError: the episode failed; the message names the agent, env, cell and seed.
    """
    try:
        env = _env_for(job)
        _warm_up(env, job.env_id, job.agent)
        return run_episode(
            job.env_id,
            job.agent,
            job.seed,
            agent_params=agent_params_for(job.agent, job.env_id),
            env=env,
        )
    except Exception as error:
        where = f" in cell {dict(job.cell)}" if job.cell else ""
        raise RuntimeError(
            f"agent {job.agent!r} on {job.env_id}{where} with seed {job.seed} failed: "
            f"{type(error).__name__}: {error}"
        ) from error


def run_chunk(jobs: Sequence[Job]) -> list[EpisodeRecord]:
    """Run consecutive jobs in one task (what a Ray task runs)."""
    worker_init()
    return [run_job(job) for job in jobs]


def worker_init() -> None:
    """Set up a worker process: one math-library thread, env ids registered."""
    # one math-library thread per worker process: N workers on N cores, not N x threads
    # (set before any agent imports torch or a BLAS; a user's own setting wins)
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(name, "1")
    import dpf_gym  # noqa: F401 - registers the env ids in a spawned process

    _exit_with_parent()


#: whether this process already watches its parent (a Ray worker runs many chunks)
_WATCHING_PARENT = False


def _exit_with_parent(period_s: float = 0.5) -> None:
    """End this worker when the process that started it is gone (SIGKILL of ``compare``
    leaves no signal handler to end the pool, and orphans would play on forever). One
    watcher per process, however often it is set up."""
    global _WATCHING_PARENT
    if _WATCHING_PARENT:
        return
    _WATCHING_PARENT = True
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(period_s)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


# -- backends -------------------------------------------------------------------------------------
class Backend(Protocol):
    """Runs jobs somewhere and reports each finished one."""

    name: str
    workers: int

    def run(self, todo: Sequence[Job], finish: Finish) -> None: ...


class InProcessBackend:
    """Every job in this process, one after the other (``--workers 1``)."""

    name = "local"
    workers = 1

    def __init__(self, runner: Callable[[Job], EpisodeRecord] | None = None) -> None:
        self.runner = runner or run_job

    def run(self, todo: Sequence[Job], finish: Finish) -> None:
        for job in todo:
            finish(job, self.runner(job))


class LocalBackend:
    """A pool of ``workers`` spawned processes, one episode per task.

    A local task costs well under a millisecond, so episodes go one at a time: an
    interrupt loses at most the ``2 x workers`` in flight.
    """

    name = "local"

    def __init__(self, workers: int) -> None:
        self.workers = workers

    def run(self, todo: Sequence[Job], finish: Finish) -> None:
        import multiprocessing

        if self.workers == 1 or len(todo) <= 1:
            InProcessBackend().run(todo, finish)
            return
        # spawn, not fork: no inherited locks or threads from the parent (tqdm, numba, BLAS)
        context = multiprocessing.get_context("spawn")
        executor = ProcessPoolExecutor(
            max_workers=min(self.workers, len(todo)), mp_context=context, initializer=worker_init
        )
        pending: dict[Future, Job] = {}
        queue = list(reversed(todo))
        try:
            # keep a few jobs per worker in flight, so that an interrupt loses little work
            while queue or pending:
                while queue and len(pending) < 2 * self.workers:
                    job = queue.pop()
                    pending[executor.submit(run_job, job)] = job
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in finished:
                    finish(pending.pop(future), future.result())
        except BaseException:
            # an interrupted run must not leave workers playing their episodes on: end them
            # (ProcessPoolExecutor has no public way to, hence its _processes). No future is
            # cancelled first: the broken pool then fails each pending one itself, where a
            # cancelled one made its manager thread print an InvalidStateError traceback.
            for process in list(getattr(executor, "_processes", {}).values()):
                process.terminate()
            executor.shutdown(wait=False)
            raise
        executor.shutdown(wait=True)


_ADDRESS = re.compile(r"^(ray://)?[A-Za-z0-9_.\-]+:\d{1,5}$|^(ray://)?\[[0-9a-fA-F:]+\]:\d{1,5}$")


def _check_address(address: str) -> str:
    address = address.strip()
    if address == "auto" or _ADDRESS.match(address):
        port = int(address.rsplit(":", 1)[1]) if address != "auto" else 1
        if 0 < port < 65536:
            return address
    raise EvaluationError(
        f"--address {address!r} is not a Ray address; give auto (the cluster this machine "
        "belongs to) or HOST:PORT of the cluster's head (e.g. 10.0.0.5:6379), or leave it "
        "out to start a local Ray"
    )


def _probe(address: str, timeout_s: float = 5.0) -> None:
    """Fail at once when nothing listens at ``HOST:PORT`` (Ray itself retries for minutes)."""
    import socket

    host, port = address.removeprefix("ray://").rsplit(":", 1)
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            pass
    except OSError as error:
        raise EvaluationError(
            f"--address {address}: no Ray cluster answers there ({error}); start one with "
            "'ray start --head' and give the address it prints, use --address auto on a "
            "cluster node, or leave --address out to start a local Ray"
        ) from None


def chunk_size(episodes: int, workers: int, most: int = 8) -> int:
    """Episodes per Ray task: about four tasks per worker, at most ``most`` episodes each,
    so a slow chunk does not leave a worker idle at the end and a task's overhead (a few
    milliseconds) stays small beside its episodes (tenths of seconds each)."""
    return max(1, min(most, math.ceil(episodes / (4 * max(1, workers)))))


class RayBackend:
    """Chunks of episodes as Ray tasks, on a cluster (``address``) or a local Ray.

    Raises (at construction, before any work):
        EvaluationError: Ray is not installed (names the extra) or the address is malformed.
    """

    name = "ray"

    def __init__(self, workers: int, address: str | None = None, chunk: int | None = None):
        try:
            import ray  # noqa: F401
        except ImportError:
            raise EvaluationError(
                "--backend ray needs Ray, which is not installed: pip install "
                "'dpf_gym[ray]' (or 'ray[default]'), or use --backend local"
            ) from None
        self.workers = workers
        self.address = _check_address(address) if address is not None else None
        self.chunk = chunk
        if self.address not in (None, "auto"):
            _probe(self.address)

    def _start(self) -> bool:
        """Connect or start Ray; True if this call started it (and must stop it)."""
        import ray

        if ray.is_initialized():
            return False
        common = {"include_dashboard": False, "logging_level": "ERROR", "log_to_driver": True}
        try:
            if self.address is not None:
                ray.init(address=self.address, **common)
            else:
                # workers import this dpf_gym (a source checkout or an installed one) and
                # use one math thread each: Ray's processes inherit this environment (a
                # runtime_env would do the same through Ray's agent, seconds slower)
                package_root = str(Path(__file__).resolve().parents[2])
                wanted = {
                    "PYTHONPATH": os.pathsep.join(
                        p for p in (package_root, os.environ.get("PYTHONPATH")) if p
                    )
                }
                for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
                    wanted[name] = os.environ.get(name, "1")
                saved = {name: os.environ.get(name) for name in wanted}
                os.environ.update(wanted)
                try:
                    ray.init(num_cpus=self.workers, **common)
                finally:
                    for name, value in saved.items():
                        if value is None:
                            os.environ.pop(name, None)
                        else:
                            os.environ[name] = value
        except Exception as error:  # noqa: BLE001 - Ray raises bare Exception on a failed start
            if self.address:
                where = f"join the Ray cluster at --address {self.address}"
                what = "check the address (ray status on the head node prints it) or leave --address out"
            else:
                where = "start a local Ray"
                what = (
                    "Ray's processes need several GB of memory and address space: free memory "
                    "or lift a memory limit (ulimit -v), lower --workers, or use --backend local"
                )
            first = str(error).strip().splitlines()[0] if str(error).strip() else ""
            raise EvaluationError(
                f"cannot {where}: {type(error).__name__}: {first}; {what}"
            ) from None
        return True

    def run(self, todo: Sequence[Job], finish: Finish) -> None:
        import ray

        if not todo:
            return
        started = self._start()
        try:
            cpus = int(ray.cluster_resources().get("CPU", self.workers)) or 1
            size = self.chunk or chunk_size(len(todo), cpus)
            chunks = [list(todo[i : i + size]) for i in range(0, len(todo), size)]
            task = ray.remote(num_cpus=1, max_retries=0)(run_chunk)
            pending: dict[Any, list[Job]] = {}
            queue = list(reversed(chunks))
            try:
                while queue or pending:
                    # two chunks per CPU in flight: no CPU waits, an interrupt loses little
                    while queue and len(pending) < 2 * cpus:
                        chunk = queue.pop()
                        pending[task.remote(chunk)] = chunk
                    ready, _ = ray.wait(list(pending), num_returns=1)
                    for ref in ready:
                        chunk = pending.pop(ref)
                        try:
                            records = ray.get(ref)
                        except ray.exceptions.RayTaskError as error:
                            cause = error.cause if isinstance(error.cause, Exception) else error
                            raise RuntimeError(str(cause)) from None
                        for job, record in zip(chunk, records, strict=True):
                            finish(job, record)
            except BaseException:
                for ref in pending:
                    ray.cancel(ref, force=True)
                raise
        finally:
            if started:
                ray.shutdown()


def local_workers(workers: int) -> int:
    """The processes a local run uses for ``workers``: at most one per CPU (more only makes
    every episode slower; records are the same), with a warning when that caps it."""
    cpus = os.cpu_count() or 1
    if workers > cpus:
        print(
            f"warning: --workers {workers} is more than the {cpus} CPUs here; using {cpus}",
            file=sys.stderr,
        )
        return cpus
    return int(workers)


def make_backend(
    name: str = "local",
    workers: int = 1,
    address: str | None = None,
    runner: Callable[[Job], EpisodeRecord] | None = None,
) -> Backend:
    """The backend called ``name`` (:data:`BACKENDS`), checked before any work.

    Args:
        name: ``local`` or ``ray``.
        workers: worker processes (local) or CPUs of the local Ray started when ``address``
            is None; ignored when joining a cluster (its CPUs are used).
        address: Ray only: ``auto`` or ``HOST:PORT``.
        runner: the function that runs a job in this process (``workers == 1`` on
            ``local``); :func:`run_job` by default.

    Raises:
        EvaluationError: an unknown backend, ``workers < 1``, ``address`` without
            ``ray``, Ray not installed, a malformed address.
    """
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise EvaluationError(f"--workers must be >= 1, got {workers}")
    if name == "local":
        workers = local_workers(workers)
    if name not in BACKENDS:
        raise EvaluationError(f"unknown --backend {name!r}; valid backends: {', '.join(BACKENDS)}")
    if name == "local":
        if address is not None:
            raise EvaluationError("--address joins a Ray cluster: use it with --backend ray")
        return InProcessBackend(runner) if workers == 1 else LocalBackend(int(workers))
    return RayBackend(int(workers), address)


# -- the engine -------------------------------------------------------------------------------------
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


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised as an interrupt so that it ends a run the way Ctrl-C does."""


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """``kill -TERM`` during a run behaves like Ctrl-C: the workers are ended and the
    finished episodes stay in ``records.csv`` (resumable). Only in the main thread, where
    Python allows signal handlers; the previous handler is restored after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):  # noqa: ARG001 - the signal handler's signature
        raise _Terminated

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def run_jobs(
    jobs: Sequence[Job],
    records_path: str | os.PathLike,
    backend: Backend | None = None,
    progress: bool = True,
    extra_fields: tuple[str, ...] = (),
    what: str = "comparison",
) -> list[EpisodeRecord]:
    """Run every job not yet in ``records_path``, appending one flushed line per episode.

    Finished episodes already in the file are kept and not rerun (resume), a torn last
    line is dropped first. At the end the file is rewritten in job order, so its content
    does not depend on the backend. Returns the records in job order.

    With a process pool the episodes run in spawned processes, so a script that calls
    this must guard its entry point with ``if __name__ == "__main__":``.

    Args:
        jobs: the episodes, e.g. :meth:`~dpf_gym.evaluation.plan.ComparePlan.jobs`.
        records_path: the ``records.csv`` to resume from and append to.
        backend: where the jobs run (:func:`make_backend`); None runs them in this process.
        progress: show a progress bar on stderr.
        extra_fields: the factor columns that lead each row (the jobs' cells).
        what: the run's kind in messages (``comparison``, ``sweep``).

    Raises:
        EvaluationError: the file holds an episode that is not one of ``jobs``.
        SweepInterrupted: on Ctrl-C; the finished episodes stay in the file.
        RuntimeError: an episode failed (names the agent, env and seed); the finished
            episodes stay in the file.
    """
    backend = backend or InProcessBackend()
    records_path = Path(records_path)
    hold_folder(records_path.parent)
    try:
        return _run_todo(jobs, records_path, backend, progress, tuple(extra_fields), what)
    finally:
        release_folder(records_path.parent)


def _run_todo(
    jobs: Sequence[Job],
    records_path: Path,
    backend: Backend,
    progress: bool,
    extra_fields: tuple[str, ...],
    what: str,
) -> list[EpisodeRecord]:
    wanted = {job.row_key: job for job in jobs}
    done: dict[tuple, EpisodeRecord] = {}
    for extra, record in read_rows(records_path, repair=True, extra_fields=extra_fields):
        key = (extra, record.env_id, record.agent, record.seed)
        if key not in wanted:
            cell = "".join(f", {n}={v}" for n, v in zip(extra_fields, extra, strict=True))
            raise EvaluationError(
                f"{records_path} holds an episode that is not part of this {what} "
                f"({record.agent} on {record.env_id}, seed {record.seed}{cell}); use another "
                "--out folder or delete that file"
            )
        done.setdefault(key, record)
    todo = [job for job in jobs if job.row_key not in done]
    bar = _progress_bar(len(wanted), len(done), progress)
    writer = RecordWriter(records_path, extra_fields)
    try:

        def finish(job: Job, record: EpisodeRecord) -> None:
            writer.write(record, job.extra)
            done[job.row_key] = record
            where = " ".join(f"{n}={v}" for n, v in job.cell)
            bar.set_postfix_str(
                f"{record.agent} {env_short_name(record.env_id)} {where}".rstrip(),
                refresh=False,
            )
            bar.update(1)

        try:
            with _sigterm_as_interrupt():
                backend.run(todo, finish)
        except KeyboardInterrupt as stop:
            signal_number = signal.SIGTERM if isinstance(stop, _Terminated) else signal.SIGINT
            raise SweepInterrupted(
                len(done), len(wanted), records_path, int(signal_number)
            ) from None
    finally:
        writer.close()
        bar.close()
    records = [done[job.row_key] for job in jobs]
    write_rows(
        records_path,
        ((job.extra, record) for job, record in zip(jobs, records, strict=True)),
        extra_fields,
    )
    return records
