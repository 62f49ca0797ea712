"""One control period's compiled part: move the bodies, then decide whether the period is
contact-free, so that pymunk may be skipped (see :mod:`dpf_gym.physics`), and integrate the
robot as pymunk would when it is.
"""

from __future__ import annotations

import math

import numba

from dpf_gym.geometry import surface_distance
from dpf_gym.physics.motion import advance_bodies

__all__ = ["period_kernel"]

#: extra gap (cm) a period must keep to skip pymunk (see the module docstring)
_FREE_MARGIN_CM = 1.0


@numba.njit(cache=True)
def period_kernel(
    pos, out, noise_block, noise_row, robot_x, robot_y, cmd_x, cmd_y, allow_free,
    half, is_circle, motion, speed, heading, wp, wp_arc, n_wp, arc, rects, dt, vel, changed,
    robot_radius, substeps, shadow, shadow_start,
):  # fmt: skip
    """One control period's compiled part: move the bodies (:func:`~dpf_gym.physics.motion.advance_bodies`), then
    decide whether the period is contact-free and, if so, integrate the robot as pymunk would.

    The arguments from ``half`` on are the same objects all episode long (updated in place):
    :meth:`World._bind_kernel_arrays` gathers them once into a tuple passed with ``*``.

    ``shadow`` holds where pymunk has (or, skipped, would have) each kinematic body: pymunk
    integrates ``p += v * h`` per substep, which drifts from the kernel's positions in the
    last bits; the pymunk space is synced to the shadow (``shadow_start``, this period's
    start), so skipping changes no bit of any later contact.

    ``noise_block[noise_row]`` holds this period's heading changes.

    Returns ``(n_changed, free, x, y)``: bodies whose velocity changed, whether pymunk may be
    skipped, and the robot's end position when it is (its start position otherwise).
    """
    noise = noise_block[noise_row]
    n_changed = advance_bodies(
        pos, half, is_circle, motion, speed, heading, noise, wp, wp_arc, n_wp, arc, rects, dt,
        out, vel, changed,
    )  # fmt: skip
    h = dt / substeps
    for k in range(pos.shape[0]):
        shadow_start[k, 0] = shadow[k, 0]
        shadow_start[k, 1] = shadow[k, 1]
        for _ in range(substeps):
            shadow[k, 0] = shadow[k, 0] + vel[k, 0] * h
            shadow[k, 1] = shadow[k, 1] + vel[k, 1] * h
    if not allow_free:
        return n_changed, False, robot_x, robot_y
    body_step = 0.0
    for k in range(pos.shape[0]):
        body_step = max(body_step, math.hypot(out[k, 0] - pos[k, 0], out[k, 1] - pos[k, 1]))
    robot_step = math.hypot(cmd_x, cmd_y) * dt
    gap = surface_distance(robot_x, robot_y, rects, pos, half, is_circle) - robot_radius
    if gap - robot_step - body_step <= _FREE_MARGIN_CM:
        return n_changed, False, robot_x, robot_y
    # what cpBodyUpdatePosition does per substep with no contact: p = p + v * h
    x = robot_x
    y = robot_y
    for _ in range(substeps):
        x = x + cmd_x * h
        y = y + cmd_y * h
    return n_changed, True, x, y
