"""A yield that stands (``yield_stand_margin_cm``, ``yield_stand_max_s``): what a user relies on.

``yield_horizon_cm`` stops the robot before a body crossing its route, and gives up once the
first conflict is less than a robot radius ahead (the robot counts as already in the body's
way). With ``yield_stand_margin_cm`` the robot yields on there exactly when standing still
is safe: the body's constant-velocity track passes at least the robot's radius, the body's
and the margin from the robot's centre, and so does every other perceived body's. Checked
here on a straight route in an open world, with the closest approach worked out by hand (a
body driving north along a lane ``dx`` east of the robot passes it at ``dx``), and the
wait's bound; both options are off by default, and bad values or a bound without the
standing yield are refused.
"""

from __future__ import annotations

import numpy as np
import pytest
from scenario_world import open_scenario, scenario_text

import dpf_gym  # noqa: F401
from dpf_gym.agents import make_agent
from dpf_gym.agents.dpf_agent import DPFParams, DPFPlusParams
from dpf_gym.evaluation.runner import agent_reset_info

ROBOT_RADIUS_CM = 10.0
BODY_RADIUS_CM = 8.0
LANE_SPEED_CM_S = 7.8
OPEN_WORLD = scenario_text("open", "[]", (40, 75), (280, 75))


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    with open_scenario(tmp_path_factory, OPEN_WORLD, "yield_stand") as opened:
        yield opened


def _agent(world, spec: str):
    env, observation, info = world
    # the open world's route has the clearance in which dpf_plus does not wait at all
    # (yield_open_clearance_cm, tests/test_yield_open.py); these tests are about the wait
    spec += ":yield_open_clearance_cm=none"
    agent = make_agent(spec, env.observation_space, env.action_space)
    agent.reset(observation, agent_reset_info(info, agent))
    # the route runs straight east from the robot, which stands at its start
    route = agent._route.samples.samples_cm
    assert np.allclose(route[:, 1], observation["position"][1])
    assert agent._tracker.progress_cm == 0.0
    return agent


def _lane_body(world, dx: float, dy: float) -> dict[str, np.ndarray]:
    """The start observation with one body ``(dx, dy)`` from the robot, driving north."""
    _, observation, _ = world
    obs = {key: value.copy() for key, value in observation.items()}
    obs["obstacles_rel_pos"][0] = (dx, dy)
    obs["obstacles_vel"][0] = (0.0, LANE_SPEED_CM_S)
    obs["obstacles_radius"][0] = BODY_RADIUS_CM
    obs["obstacles_mask"][0] = 1.0
    return obs


def _yields(agent, obs) -> bool:
    px, py = (float(v) for v in obs["position"])
    agent._yield_steps = 0
    return agent._yield_to_crossing(obs, px, py)


@pytest.mark.parametrize("margin", [0.0, 2.0, 4.0])
def test_the_robot_stands_exactly_when_the_lane_passes_clear_of_it(world, margin):
    default = _agent(world, "dpf_plus")
    standing = _agent(world, f"dpf_plus:yield_stand_margin_cm={margin}")
    reach = ROBOT_RADIUS_CM + BODY_RADIUS_CM + margin
    for dx in (reach - 1.0, reach - 0.1, reach + 0.1, reach + 1.0):
        # the body is 6-12 cm south of the route: its first conflict is within a robot
        # radius ahead, so the plain yield has given up
        for dy in (-6.0, -9.0, -12.0):
            obs = _lane_body(world, dx, dy)
            assert not _yields(default, obs), (dx, dy)
            assert _yields(standing, obs) == (dx >= reach), (margin, dx, dy)


@pytest.mark.parametrize(
    ("second", "stands"), [((-15.0, -20.0, 0.0, 7.8), False), ((-40.0, -40.0, 0.0, 7.8), True)]
)
def test_any_perceived_body_that_would_reach_the_standing_robot_ends_the_wait(
    world, second, stands
):
    # the lane body passes clear (21 cm >= 10 + 8 + 2); a second body, 15 cm west and
    # driving north too, comes within 16 cm of the robot's centre in predict_s (< 20), one
    # 40 cm west passes clear
    agent = _agent(world, "dpf_plus:yield_stand_margin_cm=2")
    obs = _lane_body(world, 21.0, -9.0)
    assert _yields(agent, obs)
    dx, dy, vx, vy = second
    obs["obstacles_rel_pos"][1] = (dx, dy)
    obs["obstacles_vel"][1] = (vx, vy)
    obs["obstacles_radius"][1] = BODY_RADIUS_CM
    obs["obstacles_mask"][1] = 1.0
    assert _yields(agent, obs) == stands


def test_a_crossing_further_ahead_is_yielded_to_either_way(world):
    obs = _lane_body(world, 40.0, -30.0)
    assert _yields(_agent(world, "dpf_plus"), obs)
    assert _yields(_agent(world, "dpf_plus:yield_stand_margin_cm=2"), obs)


@pytest.mark.parametrize(("spec", "seconds"), [("", 2.0), (":yield_stand_max_s=1", 1.0)])
def test_a_standing_wait_is_bounded(world, spec, seconds):
    agent = _agent(world, f"dpf_plus:yield_stand_margin_cm=2{spec}")
    assert agent.params.yield_max_s == 2.0  # the bound when yield_stand_max_s is none
    obs = _lane_body(world, 21.0, -9.0)
    px, py = (float(v) for v in obs["position"])
    agent._yield_steps = 0
    waits = 0
    while agent._yield_to_crossing(obs, px, py):
        waits += 1
        assert waits < 1000
    assert waits == round(seconds / agent.robot.control_dt_s)


def test_off_by_default_for_dpf_and_dpf_plus():
    for params in (DPFParams(), DPFPlusParams()):
        assert params.yield_stand_margin_cm is None and params.yield_stand_max_s is None


@pytest.mark.parametrize("field", ["yield_stand_margin_cm", "yield_stand_max_s"])
@pytest.mark.parametrize("value", [-1.0, "near", True, float("nan")])
def test_bad_values_are_refused_by_name(field, value):
    with pytest.raises(ValueError, match=field):
        # with a valid margin beside a bad bound, so that the bound's own check is reached
        DPFPlusParams(**({"yield_stand_margin_cm": 2.0} | {field: value}))


def test_a_bound_without_the_standing_yield_is_refused(world):
    with pytest.raises(ValueError, match="yield_stand_max_s=5.*set yield_stand_margin_cm"):
        DPFPlusParams(yield_stand_max_s=5.0)
    env, _, _ = world
    with pytest.raises(ValueError, match="yield_stand_margin_cm"):
        make_agent("dpf_plus:yield_stand_max_s=5", env.observation_space, env.action_space)
