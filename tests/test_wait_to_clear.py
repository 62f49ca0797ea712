"""``wait_to_clear``: the predicted wait that ``dpf_plus`` (``switch_cost="time"``) weighs
against a detour.

What a user relies on: after the returned wait the path ahead is clear of every perceived
body under constant velocity, one wait step less is not (the wait is the shortest on its
grid), no body means no wait, and a parked body is waited for until the robot would meet
it after the horizon. The
clearance is checked here by a plain Python loop over the same definition, independently
of the compiled kernel.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dpf_gym.planning import wait_to_clear

ROBOT_R, MARGIN, SPEED, HORIZON, STEP = 10.0, 4.0, 8.0, 15.0, 0.5


def _path(length_cm: float = 120.0, spacing_cm: float = 4.0):
    arcs = np.arange(0.0, length_cm + 1e-9, spacing_cm)
    return np.stack([arcs, np.zeros_like(arcs)], axis=1), arcs


def _bodies(positions, velocities, radii):
    n = len(positions)
    return (
        np.asarray(positions, dtype=np.float64).reshape(n, 2),
        np.asarray(velocities, dtype=np.float64).reshape(n, 2),
        np.asarray(radii, dtype=np.float64).reshape(n),
        np.ones(n, dtype=np.float32),
    )


def _clear_after(wait_s, samples, arcs, rel, vel, radius) -> bool:
    for (x, y), a in zip(samples, arcs):
        t = wait_s + a / SPEED
        if t > HORIZON:
            break
        for k in range(len(radius)):
            bx, by = rel[k, 0] + vel[k, 0] * t, rel[k, 1] + vel[k, 1] * t
            if math.hypot(x - bx, y - by) < radius[k] + ROBOT_R + MARGIN:
                return False
    return True


def _wait(samples, arcs, rel, vel, radius, mask):
    return wait_to_clear(
        samples, arcs, 0.0, 0.0, rel, vel, radius, mask, ROBOT_R, MARGIN, SPEED, HORIZON, STEP
    )


@pytest.mark.parametrize(
    "position, velocity",
    [
        ((60.0, -40.0), (0.0, 4.0)),  # a slow body about to cross the path
        ((60.0, -30.0), (0.0, 6.0)),
        ((100.0, 40.0), (-3.0, -3.0)),  # diagonally, towards the robot's side
        ((150.0, 0.0), (-5.0, 0.0)),  # head-on along the path
    ],
)
def test_the_wait_is_the_shortest_that_clears_the_path(position, velocity):
    samples, arcs = _path()
    rel, vel, radius, mask = _bodies([position], [velocity], [8.0])
    wait = _wait(samples, arcs, rel, vel, radius, mask)
    assert 0.0 < wait < HORIZON  # each case blocks the path at first and clears later
    assert _clear_after(wait, samples, arcs, rel, vel, radius)
    assert not _clear_after(wait - STEP, samples, arcs, rel, vel, radius)


def test_no_body_or_a_body_out_of_the_way_means_no_wait():
    samples, arcs = _path()
    rel, vel, radius, mask = _bodies([(60.0, 80.0)], [(0.0, 3.0)], [8.0])  # moving away
    assert _wait(samples, arcs, rel, vel, radius, mask) == 0.0
    mask[:] = 0.0  # the same body, not perceived
    rel[0] = (60.0, 0.0)
    assert _wait(samples, arcs, rel, vel, radius, mask) == 0.0


def test_a_parked_body_is_waited_for_until_it_is_past_the_horizon():
    # the prediction is trusted for HORIZON seconds from now: a body that never moves is
    # waited for until the robot would reach it after that (the longest wait there is)
    samples, arcs = _path()
    rel, vel, radius, mask = _bodies([(40.0, 0.0)], [(0.0, 0.0)], [8.0])
    first = arcs[np.abs(arcs - 40.0) < 8.0 + ROBOT_R + MARGIN][0]  # first sample it blocks
    expected = math.floor((HORIZON - first / SPEED) / STEP + 1) * STEP
    assert _wait(samples, arcs, rel, vel, radius, mask) == pytest.approx(expected)
    rel[0] = (0.0, 0.0)  # parked on the robot: no wait moves the conflict past the horizon
    assert _wait(samples, arcs, rel, vel, radius, mask) == HORIZON


@pytest.mark.parametrize("step_s, speed", [(0.0, SPEED), (-0.5, SPEED), (STEP, 0.0)])
def test_a_zero_step_or_speed_is_refused_not_looped_on(step_s, speed):
    samples, arcs = _path()
    rel, vel, radius, mask = _bodies([(40.0, 0.0)], [(0.0, 0.0)], [8.0])
    with pytest.raises(ValueError, match="step_s and speed_cm_s must be > 0"):
        wait_to_clear(
            samples, arcs, 0.0, 0.0, rel, vel, radius, mask, ROBOT_R, MARGIN, speed, HORIZON, step_s
        )
