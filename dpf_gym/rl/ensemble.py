"""Ensembles of imitated actors (``dpf-gym ensemble``): refit a finished run's data."""

from __future__ import annotations

import json
import shlex
import time
from pathlib import Path

from dpf_gym.rl.encoder_config import EncoderConfig
from dpf_gym.rl.imitation_config import ImitationConfigError, check_count, recorded_config
from dpf_gym.rl.imitation_data import RoundData, load_round_data, round_data_path
from dpf_gym.rl.imitation_fit import fit_actor, new_student

__all__ = ["refit_ensemble"]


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
    check_count("members", members, minimum=2)
    check_count("seed", seed, minimum=0)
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
    data = _labelled_steps(run_dir, len(record["rounds"]))
    out = run_dir / "ensemble"
    out.mkdir(exist_ok=True)
    torch.set_num_threads(config.torch_threads)
    started = time.perf_counter()
    names, losses = [], []
    for k in range(members):
        model = new_student(config, encoder_config, seed + k)
        loss = fit_actor(model.policy, data, config, torch.Generator().manual_seed(seed + k))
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


def _labelled_steps(run_dir: Path, rounds: int) -> RoundData:
    """Every round's labelled steps of the run in ``run_dir``.

    Raises:
        ImitationConfigError: a round's data is missing (a run with ``--no-save-data``).
    """
    missing = [
        str(round_data_path(run_dir, r))
        for r in range(rounds)
        if not round_data_path(run_dir, r).is_file()
    ]
    if missing:
        raise ImitationConfigError(
            f"{run_dir} lacks its labelled steps ({missing[0]} and "
            f"{len(missing) - 1} more): the run kept no data (--no-save-data); refitting "
            "needs every round's data"
        )
    data = RoundData()
    for round_index in range(rounds):
        x_round, y_round, _ = load_round_data(run_dir, round_index)
        data.append(x_round, y_round)
    return data
