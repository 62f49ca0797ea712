"""The tune-split measurements behind ``dpf_plus``'s defaults (see DynamicDPFPlusAgent).

Runs agent specs on the first N seeds of the ``tune`` split of one env id and prints, per
spec, successes, collisions, stuck episodes and, over the successes, the mean travel time
(T, s), length (L, cm), smoothness (sm, rad/m), plus SPL over all. With ``oracle`` among the
specs (it runs first), each other spec also gets ``T/or``: its travel time over the oracle's
on the same seed, mean over its successes (the ratio ``dpf-gym compare`` reports). No test
seed is used.

    python scripts/tune_dpf_plus.py dpf_gym/Dynamic600x600-v0 50 dpf dpf_plus \
        dpf_plus:replan=false dpf_plus:switching=false:replan=false

ENV may be an env spec with options, as for ``dpf-gym compare --env``
(``"dpf_gym/Random-v0:n_moving=6"``).
"""

from __future__ import annotations

import sys

import gymnasium as gym
import numpy as np

import dpf_gym  # noqa: F401
from dpf_gym.evaluation.env_specs import parse_env_spec
from dpf_gym.evaluation.oracle_join import ORACLE_AGENT, join_oracle, yardstick
from dpf_gym.evaluation.runner import run_episode
from dpf_gym.seeds import split_seeds


def _count(records, outcome: str) -> int:
    return sum(r.outcome == outcome for r in records)


def _mean(records, name: str) -> float:
    return float(np.mean([getattr(r, name) for r in records])) if records else float("nan")


def main(argv: list[str]) -> None:
    if len(argv) < 3:
        raise SystemExit(__doc__)
    env_spec, n, specs = parse_env_spec(argv[0]), int(argv[1]), argv[2:]
    env_id = env_spec.name
    env = gym.make(env_spec.env_id, **env_spec.kwargs)
    print(f"# {env_id}, the first {n} tune seeds", flush=True)
    if ORACLE_AGENT in specs:
        specs = [ORACLE_AGENT] + [spec for spec in specs if spec != ORACLE_AGENT]
    oracle_records = []
    for spec in specs:
        records = [run_episode(env_id, spec, s, env=env) for s in split_seeds("tune", n)]
        ok = [r for r in records if r.outcome == "success"]
        ratio = ""
        if spec == ORACLE_AGENT:
            oracle_records = records
        elif oracle_records:
            ratios = yardstick(join_oracle(oracle_records + records), env_id)[spec]
            ratio = f" T/or {ratios['time_ratio_mean']:.3f}"
        print(
            f"{spec:55s} ok {len(ok)}/{n} coll {_count(records, 'collision')} "
            f"stuck {_count(records, 'stuck')} T {_mean(ok, 'travel_time_s'):.1f} "
            f"L {_mean(ok, 'path_length_cm'):.1f} sm {_mean(ok, 'smoothness'):.2f} "
            f"spl {np.mean([r.spl for r in records]):.3f}{ratio}",
            flush=True,
        )


if __name__ == "__main__":
    main(sys.argv[1:])
