"""Learning-curve figure of a training run (matplotlib, no display needed)."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path
from typing import Any

__all__ = ["plot_learning_curve"]


def plot_learning_curve(
    curve_path: str | Path, out_path: str | Path, config_path: str | Path | None = None
) -> Path:
    """Plot evaluation success rate and mean return against timesteps.

    Args:
        curve_path: a ``learning_curve.json`` written by ``dpf-gym train``.
        out_path: the PNG to write.
        config_path: the run's ``config.json``; when given, the title names the env and
            algorithm, the selected model is marked and the held-out result is printed.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    evaluations = json.loads(Path(curve_path).read_text())["evaluations"]
    steps = [point["timesteps"] for point in evaluations]
    success = [100.0 * point["success_rate"] for point in evaluations]
    returns = [point["mean_return"] for point in evaluations]
    config = json.loads(Path(config_path).read_text()) if config_path else {}

    figure, left = plt.subplots(figsize=(7.0, 3.6), dpi=120)
    right = left.twinx()
    left.plot(steps, success, "o-", color="tab:green", label="success rate (selection seeds)")
    right.plot(steps, returns, "s--", color="tab:blue", alpha=0.6, label="mean return")
    left.set_xlabel("training timesteps")
    left.set_ylabel("success rate (%)")
    right.set_ylabel("mean episode return")
    left.set_ylim(-3, 103)
    left.grid(alpha=0.3)
    resumed = [p["timesteps"] for p in evaluations if p.get("run") != "init"]
    if resumed and len(resumed) < len(evaluations):
        left.axvline(
            resumed[0], color="tab:orange", linestyle="--", label="continued (--init-from)"
        )
    results = config.get("results", {})
    _mark_tune_checkpoints(left, results)
    title = _title(config, left)
    if results:
        selected = results["selected_timesteps"]
        left.axvline(selected, color="grey", linestyle=":", label=f"selected model (t={selected})")
    if results.get("final_eval"):
        final = results["final_eval"]
        title += (
            f"\ntest: {100 * final['success_rate']:.0f}% success over {final['episodes']} seeds"
        )
    left.set_title(title, fontsize=9)
    handles = left.get_legend_handles_labels()[0] + right.get_legend_handles_labels()[0]
    labels = left.get_legend_handles_labels()[1] + right.get_legend_handles_labels()[1]
    left.legend(handles, labels, loc="lower right", fontsize=7)
    figure.tight_layout()
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out_path)
    plt.close(figure)
    return out_path


def _mark_tune_checkpoints(left: Any, results: dict[str, Any]) -> None:
    """The checkpoints ``scripts/select_policy.py`` scored on tune seeds, where recorded."""
    tune = results.get("tune_selection", {}).get("candidates", {})
    picked = [
        (int(v.get("timesteps", k)), 100.0 * v["mean_success_rate"])
        for k, v in tune.items()
        if k.isdigit() or "timesteps" in v
    ]
    if picked:  # scripts/select_policy.py: every checkpoint on the same tune seeds
        picked.sort()
        per_env = results["tune_selection"].get("episodes_per_env")
        left.plot(
            [t for t, _ in picked],
            [r for _, r in picked],
            "D",
            color="tab:purple",
            label=f"checkpoints on tune seeds ({per_env} per world)",
        )


def _title(config: dict[str, Any], left: Any) -> str:
    """The figure's title: the worlds and the method (a DAgger run relabels the x axis)."""
    title = "learning curve"
    if config:
        ids = config.get("env_ids") or [config["env_id"]]
        # wrapped: eight env specs on one line run off the figure
        worlds = "\n".join(textwrap.wrap(", ".join(str(i).split("/")[-1] for i in ids), 80))
        method = config["algo"].upper()
        if config.get("trainer") == "dagger":  # dpf-gym imitate: x counts labelled steps
            method = f"DAgger from {config.get('expert')}"
            left.set_xlabel("labelled steps (aggregated over rounds)")
        title = f"{worlds}  {method}"
        if config.get("general"):
            title = f"general policy over {worlds}\n{method}"
    return title
