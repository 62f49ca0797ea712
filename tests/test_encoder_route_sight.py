"""``EncoderConfig.route_line_of_sight``: the route direction clipped to what the robot sees.

What a user relies on: following the clipped route drives through doors barely wider than
the robot without touching their frames, where the chord to the descent's end cuts a
corner; the option is off unless asked for, so configurations written before it (the
shipped policy's) encode exactly as they did; a wrong value is refused by name.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import dpf_gym  # noqa: F401  (registers the ids)
from dpf_gym.agents.reset_info import agent_reset_info
from dpf_gym.evaluation.env_specs import make_env
from dpf_gym.planning.smoothing import farthest_visible, segment_is_free
from dpf_gym.rl.encoder import ObservationEncoder
from dpf_gym.rl.encoder_config import EncoderConfig
from dpf_gym.rl.policy import companion_path, shipped_policy_by_stem

# room-32-32-4 at 25 cm cells: 25 cm doors for a 20 cm robot; no moving bodies, so every
# collision is with a door frame or a wall
ROOMS = "Random-v0:movingai_map=room-32-32-4:cell_cm=25:n_moving=0"


def _shipped_encoder_fields() -> dict:
    """The encoder of the single DAgger policy (version 4; it predates the option)."""
    model = shipped_policy_by_stem("general_dagger")
    return json.loads(companion_path(model, "config").read_text())["encoder"]


def _follow_route(seed: int, line_of_sight: bool) -> tuple[str, float]:
    """Drive at full speed along the route direction alone: (outcome, least clearance)."""
    env = make_env(ROOMS)
    config = EncoderConfig.from_dict(
        {**_shipped_encoder_fields(), "route_line_of_sight": line_of_sight}
    )
    encoder = ObservationEncoder(config)
    observation, info = env.reset(seed=seed)
    encoder.reset(agent_reset_info(info))
    try:
        while True:
            encoder.encode(observation)
            action = encoder.route_direction.astype(np.float32)
            observation, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                metrics = info["metrics"]
                outcome = metrics["outcome"] if terminated else "timeout"
                return outcome, float(metrics["min_clearance_cm"])
    finally:
        env.close()


def test_the_clipped_route_threads_doors_the_plain_route_clips() -> None:
    seeds = range(8)
    plain = [_follow_route(seed, False)[0] for seed in seeds]
    sighted = [_follow_route(seed, True) for seed in seeds]
    # the world is demanding: the plain route's chord cuts a door frame somewhere
    assert "collision" in plain, plain
    for seed, (outcome, clearance) in zip(seeds, sighted):
        assert outcome == "success", (seed, outcome)
        assert clearance > 0.0, (seed, clearance)


def test_farthest_visible_stops_before_a_blocked_cell() -> None:
    free = np.ones((5, 12), dtype=bool)
    cells = np.array([[2, c] for c in range(10)], dtype=np.int64)  # along row 2
    assert farthest_visible(free, 0.5, 2.5, cells, 10) == 9
    free[2, 6] = False  # a block on the way: the last centre seen is before it
    seen = farthest_visible(free, 0.5, 2.5, cells, 10)
    assert seen == 5
    prior = {"resolution_cm": 1.0, "origin_cm": (0.0, 0.0)}  # cell coordinates = cm
    target = (cells[seen, 1] + 0.5, cells[seen, 0] + 0.5)
    assert segment_is_free(free, np.array([0.5, 2.5]), np.array(target), prior)
    beyond = (cells[seen + 1, 1] + 0.5, cells[seen + 1, 0] + 0.5)
    assert not segment_is_free(free, np.array([0.5, 2.5]), np.array(beyond), prior)
    # standing on a blocked cell: nothing later is seen
    free[2, 0] = False
    assert farthest_visible(free, 0.5, 2.5, cells, 10) == 0


def test_a_record_without_the_option_loads_and_writes_back_the_same_record() -> None:
    fields = _shipped_encoder_fields()
    assert "route_line_of_sight" not in fields  # the shipped policy predates it
    assert EncoderConfig.from_dict(fields).to_dict() == fields  # the very same record
    on = EncoderConfig.from_dict({**fields, "route_line_of_sight": True})
    assert on.to_dict()["route_line_of_sight"] is True
    assert EncoderConfig.from_dict(on.to_dict()) == on


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"route_line_of_sight": "yes"}, "must be true or false"),
        ({"route_line_of_sight": True, "version": 3}, "needs encoder version 4 or 5"),
    ],
)
def test_a_wrong_value_is_refused_by_name(fields: dict, message: str) -> None:
    base = _shipped_encoder_fields()
    with pytest.raises(ValueError, match="route_line_of_sight") as error:
        EncoderConfig.from_dict({**base, **fields})
    assert message in str(error.value)
