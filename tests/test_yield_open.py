"""No wait before a crossing in open space (``yielding.open_clearance_cm``): what a user relies on.

``yielding.horizon_cm`` stops the robot before a body crossing its route, for at most
``yielding.max_s``. With ``yielding.open_clearance_cm`` it does not wait where the map
prior's clearance at the first conflict is at least that many cm, and waits as before nearer
the blocks (``dpf_plus`` sets 50 cm, docs/tuning_dpf_plus.md). Checked on a straight
route in an open world (clearance 75 cm on the route's middle) and in a 40 cm corridor
(clearance 20 cm), with the same synthetic bodies crossing ahead.
"""

from __future__ import annotations

import numpy as np
import pytest
from scenario_world import open_scenario

import dpf_gym  # noqa: F401
from dpf_gym.agents import make_agent
from dpf_gym.evaluation.runner import agent_reset_info

WORLD = """\
name: {name}
map: {{size_cm: [300, 150], blocks: {blocks}}}
robot: {{radius_cm: 10, max_speed_cm_s: 8}}
start_cm: [40, 75]
goal_cm: [280, 75]
jitter_cm: 0
moving: []
max_episode_steps: 600
"""
OPEN = WORLD.format(name="open", blocks="[]")
# a corridor 40 cm wide around the route (y 55-95) from x = 40 to 200 cm
CORRIDOR = WORLD.format(name="corridor", blocks="[[40, 0, 200, 55], [40, 95, 200, 150]]")
# bodies (dx, dy) from the robot driving north across the route, at two speeds
CASES = [
    (dx, dy, speed)
    for dx in (25.0, 35.0, 45.0)
    for dy in (-30.0, -25.0, -20.0, -15.0, -10.0)
    for speed in (7.8, 15.0)
]


@pytest.fixture(scope="module")
def open_world(tmp_path_factory):
    with open_scenario(tmp_path_factory, OPEN, "yield_open") as world:
        yield world


@pytest.fixture(scope="module")
def corridor(tmp_path_factory):
    with open_scenario(tmp_path_factory, CORRIDOR, "yield_open") as world:
        yield world


def _agent(world, spec: str):
    env, observation, info = world
    agent = make_agent(spec, env.observation_space, env.action_space)
    agent.reset(observation, agent_reset_info(info, agent))
    route = agent._route.samples.samples_cm
    assert np.allclose(route[:, 1], observation["position"][1])  # straight east
    return agent


def _yields(agent, world, dx: float, dy: float, speed: float) -> bool:
    _, observation, _ = world
    obs = {key: value.copy() for key, value in observation.items()}
    obs["obstacles_rel_pos"][0] = (dx, dy)
    obs["obstacles_vel"][0] = (0.0, speed)
    obs["obstacles_radius"][0] = 8.0
    obs["obstacles_mask"][0] = 1.0
    px, py = (float(v) for v in obs["position"])
    agent._yield_steps = 0
    return agent._yield_to_crossing(obs, px, py)


def test_the_prior_clearance_on_the_route(open_world, corridor):
    agent = _agent(open_world, "dpf_plus")
    assert agent._prior_clearance_cm(np.array([150.0, 75.0])) == pytest.approx(75.0, abs=1.0)
    agent = _agent(corridor, "dpf_plus")
    assert agent._prior_clearance_cm(np.array([100.0, 75.0])) == pytest.approx(20.0, abs=1.0)


def test_in_the_open_the_robot_does_not_wait(open_world):
    plain = _agent(open_world, "dpf_plus:yielding.open_clearance_cm=none")
    default = _agent(open_world, "dpf_plus")
    waited = [case for case in CASES if _yields(plain, open_world, *case)]
    assert len(waited) >= 5  # the plain yield waits for these crossings ...
    for case in waited:
        assert not _yields(default, open_world, *case), case  # ... dpf_plus does not
    # a threshold above the clearance there leaves every wait as it was
    high = _agent(open_world, "dpf_plus:yielding.open_clearance_cm=80")
    for case in CASES:
        assert _yields(high, open_world, *case) == _yields(plain, open_world, *case), case


def test_near_the_blocks_the_robot_waits_as_before(corridor):
    plain = _agent(corridor, "dpf_plus:yielding.open_clearance_cm=none")
    default = _agent(corridor, "dpf_plus")
    waits = 0
    for case in CASES:
        expected = _yields(plain, corridor, *case)
        assert _yields(default, corridor, *case) == expected, case
        waits += expected
    assert waits >= 5


@pytest.mark.parametrize("value", [-1.0, "open", True, float("nan")])
def test_bad_values_are_refused_by_name(open_world, value):
    env, _, _ = open_world
    key = "yielding.open_clearance_cm"
    with pytest.raises(ValueError, match="yielding: YieldParams.open_clearance_cm"):
        make_agent("dpf_plus", env.observation_space, env.action_space, **{key: value})
