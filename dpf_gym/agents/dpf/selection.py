"""Path selection (step 2 of Dynamic D-PF, paper eq. 6) and the time cost of ``dpf_plus``.

Each candidate costs ``cost(p) = l(p) + f_obs(p)`` where ``f_obs(p) = integral U_rep ds`` is
Khatib's repulsive potential summed along the path: from the static blocks (a potential
grid precomputed from the distance transform, ``k_rep_cm2``, ``static_d0_cm``) and from the
perceived moving bodies (current position and velocity, placed where constant velocity
takes them by the time the robot gets there, the prediction capped at ``predict_s``;
``k_rep_cm2``, ``d0_cm``). The potential is floored at ``rho_min_cm`` (static) and
``moving_rho_min_cm`` (moving) of clearance, which keeps it finite; a body that blocks a
stretch of path costs that stretch about 100 cm per cm, so any unblocked alternative within
the stretch bound is cheaper. The minimum-cost candidate is selected.
"""

from __future__ import annotations

import numpy as np

from dpf_gym.agents.dpf.params import DPFParams
from dpf_gym.agents.dpf.paths import SAMPLE_SPACING_CM, Route
from dpf_gym.planning.fields import moving_path_potential
from dpf_gym.planning.obstacles import perceived_wait

__all__ = ["WAIT_STEP_S", "eq6_cost", "moving_cost", "time_cost"]

#: resolution of the predicted wait of ``switch_cost="time"`` (s)
WAIT_STEP_S = 0.5


def moving_cost(
    samples: np.ndarray,
    arcs: np.ndarray,
    observation: dict[str, np.ndarray],
    params: DPFParams,
    robot_radius_cm: float,
    speed_cm_s: float,
) -> float:
    """The moving bodies' ``f_obs`` over route samples (cm) at arcs ahead of the robot."""
    if len(samples) == 0 or not observation["obstacles_mask"].any():
        return 0.0
    position = observation["position"]
    out = np.empty(len(samples))
    return float(
        moving_path_potential(
            samples,
            arcs,
            float(position[0]),
            float(position[1]),
            observation["obstacles_rel_pos"],
            observation["obstacles_vel"],
            observation["obstacles_radius"],
            observation["obstacles_mask"],
            robot_radius_cm,
            params.k_rep_cm2,
            params.d0_cm,
            params.moving_rho_min_cm,
            speed_cm_s,
            params.predict_s,
            SAMPLE_SPACING_CM,
            out,
        )
    )


def eq6_cost(
    route: Route,
    progress_cm: float,
    observation: dict[str, np.ndarray],
    params: DPFParams,
    robot_radius_cm: float,
    speed_cm_s: float,
) -> float:
    """Eq. 6 on the rest of a route: length + static f_obs + moving f_obs (the moving part
    over ``block_horizon_cm`` ahead, where the constant-velocity prediction holds); the
    traffic prior's cost is added to the static part where the route carries one."""
    samples, arcs = route.samples.ahead(progress_cm, params.block_horizon_cm)
    moving = moving_cost(samples, arcs, observation, params, robot_radius_cm, speed_cm_s)
    static = route.static_cost_from(progress_cm) + route.traffic_cost_from(progress_cm)
    return (route.length_cm - progress_cm) + static + moving


def time_cost(
    route: Route,
    progress_cm: float,
    observation: dict[str, np.ndarray],
    params: DPFParams,
    robot_radius_cm: float,
    speed_cm_s: float,
    wait_horizon_s: float,
) -> float:
    """``switch_cost="time"``: the rest of a route in cm of travel at cruising speed: its
    length plus the predicted wait (:func:`~dpf_gym.planning.obstacles.wait_to_clear`: the
    shortest wait after which the perceived bodies, at constant velocity, leave the next
    ``block_horizon_cm`` of it clear, looked at over ``wait_horizon_s``) times the speed."""
    length = route.length_cm - progress_cm + route.traffic_cost_from(progress_cm)
    if not observation["obstacles_mask"].any():
        return length
    samples, arcs = route.samples.ahead(progress_cm, params.block_horizon_cm)
    if len(samples) == 0:
        return length
    wait = perceived_wait(
        samples,
        arcs,
        observation["position"],
        observation,
        robot_radius_cm,
        params.block_margin_cm,
        speed_cm_s,
        wait_horizon_s,
        WAIT_STEP_S,
    )
    return length + wait * speed_cm_s
