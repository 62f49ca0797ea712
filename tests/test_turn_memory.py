"""Learnt turn points (``dpf_plus:turn_memory=true``): what a user relies on.

* :class:`TurnMemory` finds where a body it follows from the observations alone turned back,
  to within a fraction of a step, and keeps it for a body of that radius seen again later;
* the conflict and wait tests predict a body with a known turn point turning there (checked
  against positions worked out by hand), and without one exactly as before;
* the option is off for ``dpf`` and ``dpf_plus``, and bad values are refused.
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import dpf_gym  # noqa: F401
from dpf_gym.agents import make_agent
from dpf_gym.agents.dpf_agent import DPFParams, DPFPlusParams
from dpf_gym.agents.turn_memory import TurnMemory
from dpf_gym.planning.obstacles import perceived_conflict_ahead, perceived_wait

DT = 0.1


def _observation(robot_xy, bodies, k=8):
    """An observation with ``bodies`` = [(x, y, vx, vy, radius), ...] in the first rows."""
    obs = {
        "position": np.asarray(robot_xy, dtype=np.float32),
        "obstacles_rel_pos": np.zeros((k, 2), dtype=np.float32),
        "obstacles_vel": np.zeros((k, 2), dtype=np.float32),
        "obstacles_radius": np.zeros(k, dtype=np.float32),
        "obstacles_mask": np.zeros(k, dtype=np.float32),
    }
    for row, (x, y, vx, vy, r) in enumerate(bodies):
        obs["obstacles_rel_pos"][row] = (x - robot_xy[0], y - robot_xy[1])
        obs["obstacles_vel"][row] = (vx, vy)
        obs["obstacles_radius"][row] = r
        obs["obstacles_mask"][row] = 1.0
    return obs


def _patrol(memory, x0, end_x, speed, steps, start=None, robot=(0.0, 0.0), radius=8.0, y=50.0):
    """Feed ``steps`` observations of a body shuttling on y = ``y`` between ``x0`` and
    ``end_x`` at ``speed``, from ``start`` = (x, vx) (default: x0, heading for end_x).
    Returns where it ends, its velocity and the last turn distances."""
    x, v = (x0, speed) if start is None else start
    distances = None
    for _ in range(steps):
        x += v * DT
        if x > end_x:  # turn within the step, as the env's patrol does
            x, v = 2 * end_x - x, -v
        elif x < x0:
            x, v = 2 * x0 - x, -v
        distances = memory.observe(_observation(robot, [(x, y, v, 0.0, radius)]))
    return x, v, distances


def test_a_turn_point_is_found_from_the_observations_and_its_distance_given():
    memory = TurnMemory(DT)
    # 6 cm/s from x = 20 to 80: turns at 80 after 10 s; 12 s in it is on its way back
    x, v, distances = _patrol(memory, 20.0, 80.0, 6.0, 120)
    points = memory.turns[np.isfinite(memory.turns[:, :, 0])]
    assert memory.turns_seen == 1 and len(points) == 1
    assert np.allclose(points[0], (80.0, 50.0), atol=0.05)  # where it turned, not a step off
    assert v < 0  # heading back: the known turn point is behind it, none ahead
    assert np.isinf(distances[0, 0]) and np.all(np.isinf(distances[1:]))
    # on, past the other end as well (at 20 s) and 3 s beyond: both ends known
    x, v, distances = _patrol(memory, 20.0, 80.0, 6.0, 110, start=(x, v))
    points = memory.turns[np.isfinite(memory.turns[:, :, 0])]
    assert sorted(np.round(points[:, 0], 1).tolist()) == [20.0, 80.0]
    ahead, behind = distances[0]
    end_ahead, end_behind = (80.0, 20.0) if v > 0 else (20.0, 80.0)
    assert ahead == pytest.approx(abs(end_ahead - x), abs=0.05)
    assert behind == pytest.approx(abs(x - end_behind), abs=0.05)


def test_a_body_of_another_radius_or_off_the_line_gets_no_turn_point():
    memory = TurnMemory(DT)
    _patrol(memory, 20.0, 80.0, 6.0, 150)  # learns (80, 50) for a radius-8 body
    memory.time_s += 10.0  # its track goes stale
    same = memory.observe(_observation((0.0, 0.0), [(60.0, 50.0, 6.0, 0.0, 8.0)]))
    other_radius = memory.observe(_observation((0.0, 0.0), [(60.0, 50.0, 6.0, 0.0, 11.0)]))
    off_line = memory.observe(_observation((0.0, 0.0), [(60.0, 60.0, 6.0, 0.0, 8.0)]))
    assert same[0, 0] == pytest.approx(20.0, abs=0.05)  # a new track keeps the old one's point
    assert np.isinf(other_radius[0, 0]) and np.isinf(off_line[0, 0])


def _line(x0, x1, step=2.0, y=0.0):
    xs = np.arange(x0, x1 + 1e-9, step)
    samples = np.stack([xs, np.full_like(xs, y)], axis=1)
    return samples, np.hypot(*(samples - samples[0]).T)


def test_a_known_turn_point_turns_the_prediction_there():
    # the robot at the origin, its path straight up the x axis; a body at x = 60 on the path
    # moving away at 10 cm/s, known to turn back 20 cm further on (x = 80)
    obs = _observation((0.0, 0.0), [(60.0, 0.0, 10.0, 0.0, 5.0)])
    samples, arcs = _line(0.0, 100.0)
    # at constant velocity it leaves before the robot (8 cm/s) gets there
    args = (samples, arcs, 0.0, 100.0, 0.0, 0.0, obs, 10.0, 0.0, 8.0, 20.0)
    assert perceived_conflict_ahead(*args)[0] == -1
    turning = {**obs, "obstacles_turn_cm": np.full((8, 2), np.inf)}
    turning["obstacles_turn_cm"][0, 0] = 20.0
    index, body, _, _ = perceived_conflict_ahead(*args[:6], turning, *args[7:])
    # by hand: it is back at x = 80 - 10 (t - 2) and the robot at 8 t; they meet (15 cm
    # apart) first at 8 t = 100 - 10 t - 15, t = 4.72 s, x = 37.8: the first sample there
    assert body == 0 and samples[index, 0] == pytest.approx(38.0)
    # the wait for it is longer too: without the turn there is nothing to wait for
    wait_args = (samples, arcs, (0.0, 0.0))
    assert perceived_wait(*wait_args, obs, 10.0, 0.0, 8.0, 15.0, 0.5) == 0.0
    assert perceived_wait(*wait_args, turning, 10.0, 0.0, 8.0, 15.0, 0.5) > 0.0


def test_a_shuttling_prediction_stays_between_its_two_turn_points():
    # a body at x = 60 moving +x at 10 cm/s between x = 50 and 80 never reaches x = 20
    obs = _observation((0.0, 0.0), [(60.0, 0.0, 10.0, 0.0, 2.0)])
    obs["obstacles_turn_cm"] = np.full((8, 2), np.inf)
    obs["obstacles_turn_cm"][0] = (20.0, 10.0)
    near, _ = _line(20.0, 30.0)
    far, _ = _line(52.0, 78.0)

    # the robot stands still (arcs 0) and every sample is looked at up to 15 s ahead
    def waits(samples):
        return perceived_wait(samples, np.zeros(len(samples)), (0.0, 0.0), obs, 1.0, 0.0, 8.0,
                              15.0, 0.5)  # fmt: skip

    assert waits(near) == 0.0  # beyond its lower turn point: never reached
    assert waits(far) == 15.0  # inside its segment: always met within the horizon


def test_the_option_is_off_for_dpf_and_dpf_plus_and_on_when_asked():
    assert DPFParams().turn_memory is False and DPFPlusParams().turn_memory is False
    env = gym.make("dpf_gym/Static300x150-v0")
    agent = make_agent("dpf_plus:turn_memory=true", env.observation_space, env.action_space)
    assert agent.params.turn_memory is True
    assert dataclasses.replace(agent.params, turn_memory=False) == DPFPlusParams()
    with pytest.raises((ValueError, TypeError), match="turn_memory"):
        make_agent("dpf_plus:turn_memory=often", env.observation_space, env.action_space)


def test_dpf_plus_with_the_memory_learns_the_patrolling_box_of_300x150():
    pytest.importorskip("navground.core", reason="dpf_plus needs the baselines extra")
    from dpf_gym.evaluation.runner import agent_reset_info

    env = gym.make("dpf_gym/Dynamic300x150-v0")
    agent = make_agent("dpf_plus:turn_memory=true", env.observation_space, env.action_space)
    obs, info = env.reset(seed=1_000_088)  # a tune seed
    agent.reset(obs, agent_reset_info(info, agent))
    for _ in range(600):
        action, _ = agent.predict(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    points = agent._turn_memory.turns[np.isfinite(agent._turn_memory.turns[:, :, 0])]
    # where the bodies really turn: the ends of the box's and the crossing body's segments
    # (the env's config, which the agent never reads)
    ends = np.array(
        [w for body in env.unwrapped.config.world.moving_bodies for w in body.waypoints_cm],
        dtype=np.float64,
    )
    assert len(points) >= 2  # it saw them turn
    gaps = np.linalg.norm(points[:, None, :] - ends[None, :, :], axis=2).min(axis=1)
    assert gaps.max() < 0.5  # and every point it learnt is a true end, within a few mm
