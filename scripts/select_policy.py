"""Choose a training run's model on the ``tune`` split, the way the shipped policies were chosen.

A run's own evaluations during training (``--eval-episodes``, 20 by default) are too noisy to
pick a checkpoint by (docs/protocol.md, "Seeds"; the 600x600 policy's log in its config shows a
20-episode pick 12 points off its 200-episode rate). This script plays every candidate of a
run — its checkpoints (``DIR/checkpoints/ppo_N_steps.zip``), or the rounds of a ``dpf-gym
imitate`` run (``DIR/rounds/round_N.zip``), and the trainer's own pick (``DIR/model.zip``) — on the same seeds of the ``tune`` split, ``--episodes-per-env`` per
training env id (seed ``i`` plays on id ``i % n``, as in training's evaluations), prints the
success rate of each per id, and with ``--write`` makes the best (highest mean success over
the ids; ties: fewer timesteps) the run's ``model.zip``, keeping the trainer's pick as
``trainer_model.zip`` and recording the whole table in ``config.json``
(``results.tune_selection``). No test seed is played.

    python scripts/select_policy.py runs/general --episodes-per-env 50 --last 6 --write

Then ``dpf-gym compare`` reports the chosen model on the test split.
"""

from __future__ import annotations

import argparse
import filecmp
import json
import re
import shutil
import sys
import time
from pathlib import Path

import dpf_gym  # noqa: F401  (registers the ids)
from dpf_gym.evaluation.env_specs import make_env
from dpf_gym.rl.evaluation import evaluate_over_envs
from dpf_gym.rl.policy import load_policy
from dpf_gym.seeds import split_seeds

_STEPS = re.compile(r"_(\d+)_steps\.zip$")
_ROUND = re.compile(r"^round_(\d+)\.zip$")


def candidates(run_dir: Path, last: int | None) -> list[tuple[str, Path]]:
    """(label, model zip) of every checkpoint by timesteps, or every imitation round (label
    ``round N``), the ``last`` ones only, plus the trainer's pick."""
    found = []
    for path in (run_dir / "checkpoints").glob("*_steps.zip"):
        match = _STEPS.search(path.name)
        if match and "vecnormalize" not in path.name:
            found.append((int(match.group(1)), str(match.group(1)), path))
    for path in (run_dir / "rounds").glob("round_*.zip"):
        match = _ROUND.search(path.name)
        if match:
            found.append((int(match.group(1)), f"round {match.group(1)}", path))
    found.sort()
    if last is not None:
        found = found[-last:]
    out = [(label, path) for _, label, path in found]
    pick = run_dir / "trainer_model.zip"
    if not pick.exists():
        pick = run_dir / "model.zip"
    if pick.exists() and not any(filecmp.cmp(pick, path, shallow=False) for _, path in out):
        out.append(("trainer's pick", pick))  # unless it is one of the candidates
    return out


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--episodes-per-env", type=int, default=50)
    parser.add_argument("--last", type=int, default=None, help="only the last N checkpoints")
    parser.add_argument("--write", action="store_true", help="make the best the run's model")
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    run_dir: Path = args.run_dir
    config_path = run_dir / "config.json"
    config = json.loads(config_path.read_text())
    env_ids = list(config.get("env_ids") or [config["env_id"]])
    env_kwargs = dict(config.get("env_kwargs") or {})
    seeds = split_seeds("tune", args.episodes_per_env * len(env_ids))
    envs = {env_id: make_env(env_id, **env_kwargs) for env_id in env_ids}
    table = score_candidates(run_dir, args.last, config, seeds, envs)
    if not table:
        raise SystemExit(f"{run_dir}: no checkpoints and no model.zip to choose from")
    best_label, best = sorted(table.items(), key=_rank)[0]
    print(f"best on the tune split: {best_label} ({best['mean_success_rate']:.1%})")
    if args.write:
        model = run_dir / "model.zip"
        _record_selection(args, argv, config, table, best_label, seeds)
        _report_chosen(config, model, envs, env_kwargs)
        config_path.write_text(json.dumps(config, indent=1) + "\n")
        from dpf_gym.rl.plots import plot_learning_curve

        curve = run_dir / "learning_curve.json"
        if curve.exists():
            plot_learning_curve(curve, run_dir / "learning_curve.png", config_path)
        print(f"wrote {model}, {config_path} and the learning curve")
    return 0


def score_candidates(
    run_dir: Path, last: int | None, config: dict, seeds: list[int], envs: dict
) -> dict[str, dict]:
    """Every candidate's success per env id on the tune ``seeds`` (printed as it goes)."""
    env_ids = list(envs)
    env_kwargs = dict(config.get("env_kwargs") or {})
    space = envs[env_ids[0]].observation_space
    rounds = {f"round {r['round']}": r for r in config.get("rounds", [])}
    table = {}
    for label, path in candidates(run_dir, last):
        started = time.perf_counter()
        # a checkpoint has no configuration beside it: load a copy next to the run's one
        staged = run_dir / "_candidate.zip"
        shutil.copyfile(path, staged)
        try:
            policy = load_policy(staged, space)
        finally:
            staged.unlink()
        merged, per_env = evaluate_over_envs(
            policy.act, env_ids, seeds, env_kwargs=env_kwargs, envs=envs, on_reset=policy.reset
        )
        rates = {env_id: per_env[env_id].success_rate for env_id in env_ids}
        mean = sum(rates.values()) / len(rates)
        table[label] = {
            "model": str(path.relative_to(run_dir)),
            "mean_success_rate": mean,
            "success_rate_by_env": rates,
            "outcomes_by_env": {env_id: dict(per_env[env_id].outcomes) for env_id in env_ids},
            **(
                {"timesteps": rounds[label]["labelled_steps"], "round": rounds[label]["round"]}
                if label in rounds
                else {}
            ),
        }
        shown = "  ".join(f"{e.split('/')[-1]} {r:5.0%}" for e, r in rates.items())
        print(f"{label:>16s}  mean {mean:5.1%}  {shown}  ({time.perf_counter() - started:.0f} s)")
        sys.stdout.flush()
    return table


def _rank(item: tuple[str, dict]) -> tuple[float, int]:
    """Highest mean success first; ties: fewer timesteps (or the earlier round)."""
    label, entry = item
    steps = int(label) if label.isdigit() else entry.get("round", 10**12)
    return (-entry["mean_success_rate"], steps)


def _record_selection(
    args: argparse.Namespace,
    argv: list[str],
    config: dict,
    table: dict[str, dict],
    best_label: str,
    seeds: list[int],
) -> None:
    """Make the best candidate the run's ``model.zip`` (the trainer's pick kept as
    ``trainer_model.zip``) and record the table in ``config["results"]``."""
    run_dir: Path = args.run_dir
    best = table[best_label]
    model = run_dir / "model.zip"
    if not (run_dir / "trainer_model.zip").exists() and model.exists():
        shutil.copyfile(model, run_dir / "trainer_model.zip")
    if (run_dir / best["model"]).resolve() != model.resolve():  # else: the pick stays
        shutil.copyfile(run_dir / best["model"], model)
    results = config.setdefault("results", {})
    results["tune_selection"] = {
        "procedure": (
            "every candidate played the same tune-split seeds after training (seed i on "
            "env id i % n); the highest mean success over the ids was kept (ties: fewer "
            "timesteps) as model.zip; the trainer's own pick is trainer_model.zip"
        ),
        "command": "python scripts/select_policy.py " + " ".join(argv),
        "seeds": {"split": "tune", "first": seeds[0], "count": len(seeds)},
        "episodes_per_env": args.episodes_per_env,
        "candidates": table,
        "selected": best_label,
    }
    results["selected_model"] = f"tune selection: {best_label}"
    if best_label.isdigit():
        results["selected_timesteps"] = int(best_label)
    elif "round" in best:
        results["selected_round"] = best["round"]
        results["selected_timesteps"] = best["timesteps"]


def _report_chosen(config: dict, model: Path, envs: dict, env_kwargs: dict) -> None:
    """Play the chosen ``model`` once on the run's report seeds (test split) and record it."""
    env_ids = list(envs)
    space = envs[env_ids[0]].observation_space
    results = config["results"]
    # the chosen model, played once on the run's report seeds (test split), as the
    # trainer does for its own pick: what results.final_eval records from now on
    report_count = config.get("final_eval_episodes") or config.get("seeds", {}).get(
        "report", {}
    ).get("episodes", 20)
    report_seeds = split_seeds("test", int(report_count))
    policy = load_policy(model, space)
    final, final_per_env = evaluate_over_envs(
        policy.act,
        env_ids,
        report_seeds,
        env_kwargs=env_kwargs,
        envs=envs,
        on_reset=policy.reset,
    )
    if "final_eval" in results and "trainer_final_eval" not in results:
        results["trainer_final_eval"] = {
            "final_eval": results["final_eval"],
            **(
                {"final_eval_per_env": results["final_eval_per_env"]}
                if "final_eval_per_env" in results
                else {}
            ),
            "note": "the trainer's own pick, before the tune selection",
        }
    results["final_eval"] = final.summary()
    if len(env_ids) > 1:
        results["final_eval_per_env"] = {k: v.summary() for k, v in final_per_env.items()}
    print(f"chosen model on {len(report_seeds)} report seeds: {final.success_rate:.1%}")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
