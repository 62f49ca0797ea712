"""``dpf-gym compare``: every agent on the paper's experiments, ours beside the paper's tables.

With no options it runs Table I (``dpf_gym/Static300x150-v0``, 100 episodes) and Table II
(``dpf_gym/Dynamic600x600-v0``, 50 episodes) on the first seeds of the ``test`` split with
every registered agent and, on the dynamic map, D-PF's ablations, prints the tables
with the paper's figures beside ours and writes ``records.csv``, ``config.json``,
``summary.json``, ``report.md``, the figures and a GIF into ``--out`` (default
``results/``). Started again with the same ``--out``, an interrupted run resumes.

``--env`` takes env ids or env specs ``ID:KEY=VALUE[:KEY=VALUE...]`` (``gym.make`` options,
e.g. ``Random-v0:movingai_map=den312d:cell_cm=10``; see
:mod:`dpf_gym.evaluation.env_specs`), checked before any episode runs.

Exit status: 0 done, 1 an episode failed, 2 bad options or a foreign ``--out`` folder,
130 interrupted (finished episodes are kept).
"""

from __future__ import annotations

import argparse

from dpf_gym.commands.options import (
    DEFAULT_WORKERS,
    output_path,
    positive_int,
    run_resumable,
    seed_offset,
)
from dpf_gym.evaluation.compare import (
    make_plan,
    run_compare,
)
from dpf_gym.seeds import SPLITS

HELP = "compare agents on the paper's experiments (Tables I and II) and write a report"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--env",
        dest="env_ids",
        action="append",
        metavar="SPEC",
        help="env id, or env spec ID:KEY=VALUE[:KEY=VALUE...] with gym.make options (e.g. "
        "Random-v0:movingai_map=den312d:cell_cm=10, or a YAML world as "
        "Scenario-v0:scenario=FILE.yaml; values typed as in agent specs, lists "
        "as [4,12]; checked before any episode runs); repeatable; 'dpf_gym/' may be left "
        "out. Records name it by its canonical spec (dpf_gym/ID, options sorted by key). "
        "Default: the paper's Static300x150-v0 and Dynamic600x600-v0",
    )
    parser.add_argument(
        "--agents",
        metavar="LIST",
        help="comma-separated agent specs NAME or NAME:KEY=VALUE[:KEY=VALUE...] (e.g. "
        "dpf,astar:replan=on_block,dpf:switching=false); default: every registered agent, "
        "plus D-PF's ablations on envs with moving bodies",
    )
    parser.add_argument(
        "--episodes",
        type=positive_int,
        metavar="N",
        help="episodes per env (default: the paper's 100 on the static map, 50 on the "
        "dynamic one, 50 elsewhere, env specs with options included)",
    )
    parser.add_argument(
        "--split",
        choices=list(SPLITS),
        default="test",
        help="seed split to run on (default test, where every reported number comes from; "
        "train and tune print a warning)",
    )
    parser.add_argument(
        "--seed",
        type=seed_offset,
        default=0,
        metavar="S",
        help="offset of the first seed within the split (default 0: the split's first seed)",
    )
    parser.add_argument(
        "--no-ablations",
        action="store_true",
        help="do not add D-PF's ablation variants to the default agents",
    )
    parser.add_argument(
        "--workers",
        type=positive_int,
        default=DEFAULT_WORKERS,
        metavar="N",
        help=f"episodes run in parallel processes (default: the CPU count, here "
        f"{DEFAULT_WORKERS}, at most 8); records do not depend on it",
    )
    parser.add_argument(
        "--out",
        type=output_path(),
        default="results",
        metavar="DIR",
        help="results folder (default results/)",
    )
    parser.add_argument(
        "--no-figures", action="store_true", help="skip the figures and the GIF (faster)"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument(
        "--explain",
        action="store_true",
        help="then replay every failed episode and write a picture and a cause for each into "
        "OUT/explain (as dpf-gym explain OUT does)",
    )
    parser.add_argument(
        "--docs",
        metavar="DIR",
        help="then write the results pages of the docs from this run into DIR/results/ "
        "(tables, figures, the command, split, seeds and commit) and rewrite the headline "
        "table of the README.md beside DIR, when there is one",
    )


def run(args: argparse.Namespace) -> int:
    agents = args.agents.split(",") if args.agents is not None else None
    commit = None
    if args.docs is not None:
        from dpf_gym.evaluation.docs_pages import repository_commit

        commit = repository_commit()  # the code that runs, before the run can change it

    def work() -> None:
        plan = make_plan(
            args.env_ids,
            agents,
            args.episodes,
            args.seed,
            split=args.split,
            ablations=False if args.no_ablations else None,
        )
        run_compare(
            plan,
            args.out,
            workers=args.workers,
            progress=not args.quiet,
            figures=not args.no_figures,
        )

    status = run_resumable("compare", args.out, work)
    if status != 0:
        return status
    if args.explain:
        from pathlib import Path

        from dpf_gym.commands.explain import main_from_results
        from dpf_gym.evaluation.explain import append_summary_to_report

        status = main_from_results(args.out)
        if status == 0:  # the causes per agent join the report
            append_summary_to_report(Path(args.out) / "report.md", Path(args.out) / "explain")
        if status != 0:
            return status
    if args.docs is not None:
        write_docs(args.out, args.docs, commit)
    return 0


def write_docs(out: str, docs: str, commit: str | None) -> None:
    """The results pages of the docs folder ``docs`` from the compare folder ``out``, and
    the headline of the README.md beside ``docs`` when there is one."""
    from pathlib import Path

    from dpf_gym.evaluation.docs_pages import write_results_pages

    readme = Path(docs).resolve().parent / "README.md"
    written = write_results_pages(
        out, docs, readme=readme if readme.is_file() else None, commit=commit
    )
    print(f"docs: wrote {len(written)} files under {docs} ({', '.join(p.name for p in written)})")
