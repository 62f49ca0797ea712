"""A traffic prior file that no learner could have written is refused by name, before it can
change a plan: non-finite, negative or absurd values, grids of different shapes, or a grid
that does not fit the map it claims."""

from __future__ import annotations

import dataclasses
import re

import gymnasium as gym
import numpy as np
import pytest

import dpf_gym  # noqa: F401 - registers the ids
from dpf_gym.agents.traffic import TRAFFIC_DIR, TrafficPrior

SHIPPED = sorted(TRAFFIC_DIR.glob("*.npz"))


def _tampered(tmp_path, **grids) -> str:
    prior = TrafficPrior.load(SHIPPED[0])
    path = tmp_path / "prior.npz"
    dataclasses.replace(prior, **grids).save(path)
    return str(path)


@pytest.mark.parametrize(
    ("grid", "value", "message"),
    [
        ("time_s", np.nan, "time_s holds nan"),
        ("travel_cm", -1.0, "travel_cm holds -1.0"),
        ("time_s", 1e300, "time_s holds 1e+300"),
        ("bodies", -5, "bodies holds -5"),
    ],
)
def test_values_no_learner_writes_are_refused_naming_the_file(tmp_path, grid, value, message):
    prior = TrafficPrior.load(SHIPPED[0])
    values = getattr(prior, grid).copy()
    values.flat[3] = value
    path = _tampered(tmp_path, **{grid: values})
    with pytest.raises(ValueError, match=rf"prior\.npz: {re.escape(message)}"):
        TrafficPrior.load(path)


def test_grids_of_different_shapes_are_refused_naming_the_file(tmp_path):
    prior = TrafficPrior.load(SHIPPED[0])
    path = _tampered(tmp_path, travel_cm=prior.travel_cm[:-1])
    with pytest.raises(ValueError, match=r"prior\.npz: its grids differ in shape"):
        TrafficPrior.load(path)


def test_a_grid_that_does_not_fit_the_map_is_refused_when_used(tmp_path):
    shipped = TrafficPrior.load(SHIPPED[0])
    small = {name: np.zeros((5, 5), dtype=getattr(shipped, name).dtype)
             for name in ("seen", "bodies", "time_s", "travel_cm")}  # fmt: skip
    prior = TrafficPrior.load(_tampered(tmp_path, **small))
    env_id = f"dpf_gym/{SHIPPED[0].stem}"  # each shipped prior is named for its env id
    _, info = gym.make(env_id).reset(seed=0)
    with pytest.raises(ValueError, match=r"prior\.npz: a 5x5 grid .* does not fit this map"):
        prior.delay_grid(info["map_prior"], 8.0)
    assert np.isfinite(shipped.delay_grid(info["map_prior"], 8.0)).all()
