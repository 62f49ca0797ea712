"""Tune the ORCA, DWA and D* Lite baselines on the TUNE split (never on test seeds).

Sweeps a few key parameters of each agent on the first N seeds of ``split_seeds("tune")``
of each dynamic map and prints one Markdown table per agent: per map, successes with a
Wilson 95% interval, collisions and mean travel time over the successes; then, over every
episode of both maps, the successes against the agent's current defaults on the same seeds
(the seeds only this row solved / only the defaults solved, exact McNemar p), the mean SPL
and the decision time per step. The rule is the one ``dpf_plus``'s departures were chosen by
(docs/tuning_dpf_plus.md): a row replaces the defaults if it solves more seeds at McNemar
p < 0.05, or if it solves at least as many as they do and is faster (the maps' mean travel
times added up). Of the rows that qualify, the one with the most successes wins, then the
fewest collisions, then the shortest travel time; with none, the defaults stay. So a lead
of one or two episodes in 800 does not move a default on its own (it is noise), and a
deficit of one or two keeps a faster row out. Each grid holds its agent's defaults and
values beyond them on each side where one makes sense.

    python scripts/tune_baselines.py --episodes 400 --agents orca --workers 2
    python scripts/tune_baselines.py --episodes 200 --agents dwa,dstar_lite --workers 2 \
        --confirm 1200

With ``--confirm N`` a winner other than the defaults is run again beside them on the first
N tune seeds per map (records in ``OUT/<agent>_confirm.csv``) and replaces them only if it
still qualifies there: the check every ``dpf_plus`` departure passed on 1200 seeds per map.

Episodes run on the local process pool of ``dpf-gym compare`` (``--workers``) and are
appended to ``OUT/<agent>.csv`` as they finish; an interrupted run resumes from there
(``--out``, default ``tune_baselines/``). The records, and so the tables, are the same for
any worker count (except the decision-time column, wall-clock on this machine).
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

import dpf_gym  # noqa: E402, F401
from dpf_gym.agents import AGENTS  # noqa: E402
from dpf_gym.evaluation.backends import make_backend, run_jobs  # noqa: E402
from dpf_gym.evaluation.plan import Job  # noqa: E402
from dpf_gym.evaluation.stats import mcnemar_exact, wilson_interval  # noqa: E402
from dpf_gym.seeds import split_seeds  # noqa: E402

#: the maps a setting is chosen on (both dynamic maps of the paper)
ENVS = ("dpf_gym/Dynamic300x150-v0", "dpf_gym/Dynamic600x600-v0")

#: agent -> grids of {parameter: values}; every combination of each grid runs. ORCA's
#: replanning on a block lost most 300x150 episodes at every horizon and margin of a
#: 3-seed trial (and 20-25% of 600x600's in the earlier 20-seed sweep), so it gets two
#: settings, not the whole grid.
GRIDS: dict[str, list[dict[str, tuple]]] = {
    "orca": [
        {
            "replan": ("never",),
            "time_horizon_s": (3.0, 4.0, 5.0, 8.0, 12.0),
            "body_margin_cm": (1.0, 2.0, 3.0, 4.0),
        },
        {"replan": ("on_block",), "time_horizon_s": (5.0, 8.0), "body_margin_cm": (2.0,)},
    ],
    "dwa": [
        {
            "horizon_s": (2.0, 3.0, 4.0),
            "body_margin_cm": (2.0, 4.0, 6.0),
            "w_clearance": (0.5, 1.0),
        }
    ],
    "dstar_lite": [
        {
            "safety_filter": (True, False),
            "switch_gain_cm": (0.0, 20.0, float("inf")),
        }
    ],
}


def _spec(agent: str, values: dict) -> str:
    parts = [f"{k}={str(v).lower() if isinstance(v, bool) else v}" for k, v in values.items()]
    return ":".join([agent, *parts])


def _short(env_id: str) -> str:
    return env_id.split("/")[-1].removesuffix("-v0").removeprefix("Dynamic")


def grid_specs(agent: str) -> list[str]:
    """Every parameter combination of ``GRIDS[agent]``, as agent specs."""
    return [
        _spec(agent, dict(zip(grid, combo)))
        for grid in GRIDS[agent]
        for combo in itertools.product(*grid.values())
    ]


def tune(
    agent: str,
    envs: tuple[str, ...],
    episodes: int,
    workers: int,
    out: Path,
    specs: list[str] | None = None,
    records_name: str | None = None,
) -> list[dict]:
    """One row per spec (default: every combination of ``GRIDS[agent]``), over ``envs``,
    the records in ``OUT/<records_name or agent>.csv``."""
    seeds = [int(s) for s in split_seeds("tune", episodes)]
    specs = grid_specs(agent) if specs is None else specs
    default = _default_spec(agent)  # before any episode: a grid without it fails at once
    jobs = [Job(env, spec, seed) for spec in specs for env in envs for seed in seeds]
    out.mkdir(parents=True, exist_ok=True)
    records = run_jobs(
        jobs,
        out / f"{records_name or agent}.csv",
        make_backend("local", workers),
        what="tuning",
    )
    won = {(r.env_id, r.seed) for r in records if r.agent == default and r.outcome == "success"}
    by_key = {(r.env_id, r.agent): [] for r in records}
    for r in records:
        by_key[(r.env_id, r.agent)].append(r)
    rows = []
    for spec in specs:
        row = {"spec": spec, "maps": {}}
        every = []
        for env in envs:
            rs = by_key[(env, spec)]
            every += rs
            wins = sum(r.outcome == "success" for r in rs)
            times = [r.travel_time_s for r in rs if r.outcome == "success"]
            row["maps"][env] = {
                "success": wins,
                "n": len(rs),
                "ci": wilson_interval(wins, len(rs)),
                "collision": sum(r.outcome == "collision" for r in rs),
                "other": sum(r.outcome in ("stuck", "timeout") for r in rs),
                "time_s": float(np.mean(times)) if times else float("nan"),
            }
        steps = sum(r.steps for r in every)
        row["success"] = sum(m["success"] for m in row["maps"].values())
        row["collision"] = sum(m["collision"] for m in row["maps"].values())
        row["time_s"] = sum(m["time_s"] for m in row["maps"].values())
        mine = {(r.env_id, r.seed) for r in every if r.outcome == "success"}
        row["only"], row["only_default"] = len(mine - won), len(won - mine)
        row["p"] = mcnemar_exact(row["only"], row["only_default"])
        row["default"] = spec == default
        row["spl"] = float(np.mean([r.spl for r in every]))
        row["decide_ms"] = 1e3 * sum(r.plan_time_online_s for r in every) / max(steps, 1)
        rows.append(row)
    return rows


def _default_spec(agent: str) -> str:
    """The grid's spec with the agent's current ``Params`` defaults (every grid holds it)."""
    defaults = AGENTS[agent].Params()
    for grid in GRIDS[agent]:
        values = {name: getattr(defaults, name) for name in grid}
        if all(values[name] in grid[name] for name in grid):
            return _spec(agent, values)
    raise SystemExit(f"no grid of {agent} holds its defaults; add them to GRIDS")


#: a success lead over the defaults on the same seeds counts on its own only beyond noise:
#: exact McNemar p below this (a lead of 1-3 of 800 is not)
SIGNIFICANT_P = 0.05


def _time(row: dict) -> float:
    return row["time_s"] if row["time_s"] == row["time_s"] else 1e9  # NaN: nothing solved


def _best(rows: list[dict]) -> dict:
    """The defaults' row, unless a row qualifies: more successes than the defaults at
    p < SIGNIFICANT_P, or at least as many and a shorter travel time (the rule of
    ``dpf_plus``'s departures). Among those, the most successes, then the fewest collisions,
    then the shortest travel time."""
    default = next(r for r in rows if r["default"])
    better = [
        r
        for r in rows
        if not r["default"]
        and (
            (r["only"] > r["only_default"] and r["p"] < SIGNIFICANT_P)
            or (r["success"] >= default["success"] and _time(r) < _time(default))
        )
    ]
    if not better:
        return default
    return min(
        better,
        key=lambda r: (-r["success"], r["collision"], _time(r)),
    )


def _print_table(rows: list[dict], envs: tuple[str, ...], best: dict) -> None:
    names = [_short(env) for env in envs]
    print(
        "| spec | "
        + " | ".join(f"{n} ok [95% CI] | {n} coll / stuck, timeout | {n} T (s)" for n in names)
        + " | all ok | vs defaults (only / only defaults, p) | SPL | decision (ms/step) |"
    )
    print("|---|" + "---|---|---|" * len(envs) + "---|---|---|---|")
    for row in rows:
        mark = (" (defaults)" if row["default"] else "") + (" **(chosen)**" if row is best else "")
        cells = []
        for env in envs:
            m = row["maps"][env]
            lo, hi = m["ci"]
            cells.append(
                f"{m['success']}/{m['n']} [{lo:.2f}, {hi:.2f}] | {m['collision']} / {m['other']} | "
                f"{m['time_s']:.1f}"
            )
        print(
            f"| `{row['spec']}`{mark} | "
            + " | ".join(cells)
            + f" | {row['success']} | {row['only']} / {row['only_default']}, "
            f"p {row['p']:.2f} | {row['spl']:.3f} | {row['decide_ms']:.2f} |"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", action="append", help=f"a map (repeatable; default {ENVS})")
    parser.add_argument("--episodes", type=int, default=200, help="tune seeds per map")
    parser.add_argument("--agents", default=",".join(GRIDS))
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--out", type=Path, default=Path("tune_baselines"))
    parser.add_argument(
        "--confirm",
        type=int,
        default=0,
        metavar="N",
        help="run a winner other than the defaults again beside them on the first N tune "
        "seeds per map (N above --episodes); it replaces them only if it still qualifies "
        "there, as dpf_plus's departures were confirmed on 1200 (default 0: no check)",
    )
    args = parser.parse_args(argv)
    envs = tuple(args.env or ENVS)
    unknown = [a for a in args.agents.split(",") if a not in GRIDS]
    if unknown:
        parser.error(f"no grid for {unknown}; agents with a grid: {', '.join(GRIDS)}")
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1 (tune seeds per map), got {args.episodes}")
    if args.workers < 1:
        parser.error(f"--workers must be >= 1, got {args.workers}")
    if args.confirm and args.confirm <= args.episodes:
        parser.error(
            f"--confirm must exceed --episodes ({args.episodes}) to add seeds, got {args.confirm}"
        )
    env_flags = "".join(f" --env {env}" for env in envs) if args.env else ""
    print(
        f"`python scripts/tune_baselines.py --episodes {args.episodes} --agents {args.agents}"
        f"{env_flags}`: the first {args.episodes} seeds of the tune split on each of "
        f"{', '.join(f'`{e}`' for e in envs)}. Chosen: the defaults, unless a row solves more "
        "seeds than they do at McNemar p < 0.05, or at least as many in less travel time (the "
        "maps' mean times added up); then, of those, the most successes over the maps, fewest "
        "collisions, shortest travel time. Decision time is wall-clock per step on this "
        "machine.\n"
    )
    for agent in args.agents.split(","):
        started = time.perf_counter()
        rows = tune(agent, envs, args.episodes, args.workers, args.out)
        best = _best(rows)
        print(f"## {agent}\n")
        _print_table(rows, envs, best)
        print(
            f"\n({len(rows)} settings x {len(envs)} maps x {args.episodes} episodes in "
            f"{time.perf_counter() - started:.0f} s on {args.workers} worker(s))\n",
            flush=True,
        )
        if args.confirm and not best["default"]:
            started = time.perf_counter()
            specs = [_default_spec(agent), best["spec"]]
            again = tune(
                agent, envs, args.confirm, args.workers, args.out, specs, f"{agent}_confirm"
            )
            final = _best(again)
            verdict = "confirmed" if not final["default"] else "not confirmed: the defaults stay"
            print(f"### {agent}: the winner on {args.confirm} seeds per map ({verdict})\n")
            _print_table(again, envs, final)
            print(
                f"\n({args.confirm} episodes per map in {time.perf_counter() - started:.0f} s)\n",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
