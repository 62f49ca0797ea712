"""``dpf-gym explain``: a picture and a one-line cause for every failed episode.

Two ways to name the episodes:

* ``dpf-gym explain RESULTS``: the failed rows of a compare folder's ``records.csv``
  (``RESULTS`` is the folder or the file), each replayed and checked against its record;
  ``--env`` and ``--agents`` keep only those envs and agents;
* ``dpf-gym explain --env ID --agents LIST [--split S] [--episodes N] [--seed S]``: runs the
  episodes (as ``dpf-gym compare`` would) and explains those that fail; their records go to
  ``OUT/records.csv``.

Writes one PNG per failure (``AGENT_ENV_SEED.png``), ``explain.md`` and ``explain.json`` into
``--out`` (default ``RESULTS/explain``, or ``explain/`` when running episodes). The causes and
their rules: :mod:`dpf_gym.evaluation.explain`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dpf_gym.commands.options import output_path, positive_int, seed_offset
from dpf_gym.seeds import SPLITS

HELP = "replay each failed episode, draw its moment of failure and name its cause"

#: episodes per env when running episodes without --episodes
DEFAULT_EPISODES = 20


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "results",
        nargs="?",
        metavar="RESULTS",
        help="a compare results folder (or its records.csv) whose failures to explain; "
        "leave out to run episodes given by --env/--agents",
    )
    parser.add_argument(
        "--env",
        dest="env_ids",
        action="append",
        metavar="SPEC",
        help="env id or env spec ID:KEY=VALUE[:KEY=VALUE...] as for compare (repeatable; "
        "'dpf_gym/' may be left out): the envs to run, or with RESULTS the envs to keep",
    )
    parser.add_argument(
        "--agents",
        metavar="LIST",
        help="comma-separated agent specs (e.g. dpf,astar,dpf:switching=false): the agents to "
        "run (default dpf), or with RESULTS the agents to keep",
    )
    parser.add_argument(
        "--episodes",
        type=positive_int,
        metavar="N",
        help=f"episodes per env to run (default {DEFAULT_EPISODES}; not with RESULTS)",
    )
    parser.add_argument(
        "--split",
        choices=list(SPLITS),
        help="seed split to run on (default test; not with RESULTS)",
    )
    parser.add_argument(
        "--seed",
        type=seed_offset,
        metavar="S",
        help="offset of the first seed within the split (default 0; not with RESULTS)",
    )
    parser.add_argument(
        "--max-per-agent",
        type=positive_int,
        metavar="N",
        help="explain at most N failures per agent (default: all)",
    )
    parser.add_argument(
        "--out",
        type=output_path(),
        metavar="DIR",
        help="output folder (default RESULTS/explain, or explain/ when running episodes)",
    )


def _records_path(results: str) -> Path:
    path = Path(results)
    if path.is_dir():
        path = path / "records.csv"
    if not path.is_file():
        raise SystemExit(
            f"{results}: no records.csv there; give a dpf-gym compare results folder (or its "
            "records.csv), or leave RESULTS out and run episodes with --env/--agents"
        )
    if _is_sweep(path.parent / "config.json"):
        raise SystemExit(
            f"{results} is a dpf-gym sweep folder (records per factor cell), and explain "
            "reads a dpf-gym compare folder; run dpf-gym compare on the world you want to "
            "look into, then dpf-gym explain that folder"
        )
    return path


def _is_sweep(config_path: Path) -> bool:
    import json

    try:
        config = json.loads(config_path.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(config, dict) and config.get("kind") == "sweep"


def _agent_list(text: str | None) -> list[str] | None:
    if text is None:
        return None
    return [a.strip() for a in text.split(",") if a.strip()]


def _from_results(args: argparse.Namespace):
    from dpf_gym.evaluation.plan import resolve_env_spec
    from dpf_gym.evaluation.records import read_records

    given = [
        name
        for name, value in (
            ("--episodes", args.episodes),
            ("--split", args.split),
            ("--seed", args.seed),
        )
        if value is not None
    ]
    if given:
        raise SystemExit(
            f"{', '.join(given)} choose episodes to run; with RESULTS the episodes are its "
            "records (filter them with --env/--agents)"
        )
    path = _records_path(args.results)
    records = read_records(path)
    if not records:
        raise SystemExit(f"{path} holds no episodes")
    if args.env_ids:
        wanted = {resolve_env_spec(name) for name in args.env_ids}
        records = [r for r in records if r.env_id in wanted]
    agents = _agent_list(args.agents)
    if agents:
        present = list(dict.fromkeys(r.agent for r in records))
        missing = [a for a in agents if a not in present]
        if missing:
            raise SystemExit(
                f"no episodes of {', '.join(missing)} in {path}; its agents: {', '.join(present)}"
            )
        records = [r for r in records if r.agent in agents]
    if not records:
        raise SystemExit(f"no episodes of the given --env in {path}")
    out = Path(args.out) if args.out else path.parent / "explain"
    return records, out


def _run_episodes(args: argparse.Namespace, out: Path):
    """Run the episodes; the failures' states are kept so they are not replayed twice."""
    from dpf_gym.evaluation.compare import make_plan
    from dpf_gym.evaluation.explain import replay
    from dpf_gym.evaluation.records import write_records

    if not args.env_ids:
        raise SystemExit("give RESULTS (a compare results folder) or --env ID to run episodes")
    plan = make_plan(
        args.env_ids,
        _agent_list(args.agents) or ["dpf"],
        args.episodes or DEFAULT_EPISODES,
        args.seed or 0,
        split=args.split or "test",
        ablations=False,
    )
    states = {}
    records = []
    for job in plan.jobs():
        state = replay(job.env_id, job.agent, job.seed)
        records.append(state.record)
        if state.record.outcome != "success":
            states[state.record.key] = state
    write_records(out / "records.csv", records)
    return records, states


def main_from_results(results: str) -> int:
    """``dpf-gym explain RESULTS``, for ``dpf-gym compare --explain``."""
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return run(parser.parse_args([str(results)]))


def run(args: argparse.Namespace) -> int:
    from dpf_gym.evaluation import explain
    from dpf_gym.outputs import prepare_folder

    if args.results is not None:
        records, out = _from_results(args)
        prepare_folder(out)
        explanations = explain.explain_failures(records, out, max_per_agent=args.max_per_agent)
    else:
        out = prepare_folder(args.out or "explain")
        records, states = _run_episodes(args, out)
        explanations = explain.explain_states(
            records, states, out, max_per_agent=args.max_per_agent
        )
    counts = explain.cause_counts(explanations)
    episodes: dict[str, int] = {}
    for r in records:
        episodes[r.agent] = episodes.get(r.agent, 0) + 1
    for agent, total in episodes.items():
        by_cause = counts.get(agent, {})
        failed = sum(by_cause.values())
        causes = ", ".join(f"{code} {n}" for code, n in by_cause.items()) or "none"
        print(f"{agent}: {failed} of {total} episodes explained: {causes}")
    print(f"wrote {out / 'explain.md'}, {out / 'explain.json'} and {len(explanations)} pictures")
    sys.stdout.flush()
    return 0
