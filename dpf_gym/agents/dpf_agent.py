"""Dynamic D-PF (Dynamic Dijkstra-Potential Field), the paper's method, as this project implements it.

**1. Path generation** (reset). On the static map re-inflated by the robot radius plus
``margin_cm``, two Dijkstra fields (from the start and from the goal) give the shortest path
and up to ``n_alternatives`` diverse alternatives by the via-node method
(:func:`dpf_gym.planning.alternatives.candidate_paths`: stretch <= ``max_stretch``, overlap
<= ``max_overlap``, local optimality), all smoothed by line-of-sight shortcutting. The
*path-net* adds straight, collision-free connection links between nearby points of
different candidates (:func:`dpf_gym.planning.alternatives.build_path_net`).

**2. Path selection** (paper eq. 6). Each candidate costs ``cost(p) = l(p) + f_obs(p)``
where ``f_obs(p) = integral U_rep ds`` is Khatib's repulsive potential summed along the path:
from the static blocks (a potential grid precomputed from the distance transform,
``k_rep_cm2``, ``static_d0_cm``) and from the perceived moving bodies (current position and
velocity, placed where constant velocity takes them by the time the robot gets there, the
prediction capped at ``predict_s``; ``k_rep_cm2``, ``d0_cm``). The potential is floored at
``rho_min_cm`` (static) and ``moving_rho_min_cm`` (moving) of clearance, which keeps it
finite; a body that blocks a stretch of path costs that stretch about 100 cm per cm, so
any unblocked alternative within the stretch bound is cheaper. The minimum-cost candidate
is selected.

**3. Execution.** The selected path is followed by a potential-field local controller: the
shared tracker's look-ahead point on the path attracts (``k_attr_per_cm``), nearby blocks
(inside ``local_static_d0_cm``) and perceived bodies (inside ``d0_cm``, at their predicted
closest approach) repel, and the robot moves along the normalised total force. Because the
attraction point slides along a global path, the local field cannot settle in a local
minimum (the plain potential field's failure). A velocity safety filter then checks the
command against the perceived bodies under constant velocity for ``safety_horizon_cm``
of travel at full speed
and against the static blocks; when it would lead to contact it picks the closest safe
direction and speed from a fixed fan (or the one that postpones contact longest). The filter
is the shared local layer of every planner (:mod:`dpf_gym.agents.safety`), on by default
here and off by default for the paper's A*/Dijkstra baselines; ``safety_filter=False``
ablates it.

**Switching.** Every step the path ahead (``block_horizon_cm``) is checked against the
perceived bodies in space and time (:func:`dpf_gym.planning.obstacles.first_conflict`).
When one blocks it, the costs are re-evaluated (at most every ``reevaluate_s``): eq. 6 on
the rest of the current route, and on every other candidate joined over its nearest
connection, that is the cheapest in length plus static ``f_obs`` of the path-net links that
leave the current candidate ahead of the robot (within ``block_horizon_cm``) and of the
direct collision-free segments from the robot to the candidate (within ``max_link_cm``).
If an unblocked alternative is cheaper by ``switch_hysteresis_cm`` the robot takes it: one
switch, its point (the link's start, or the robot for a direct segment) recorded. If no
alternative is better the robot stays, slowing or waiting under the safety filter; if its
path is still blocked after ``replan_after_s`` it replans with the perceived bodies stamped
into the grid as temporary obstacles (A* from where it stands): one replan. Switches over a
path-net link are counted apart from direct joins (``switches_link``). ``switching=False``
and ``replan=False`` ablate the two mechanisms. ``switch_cost="time"`` (``dpf_plus``; not the
paper's) compares the routes by length plus the predicted wait for the bodies instead of
eq. 6, and then takes a blocked alternative too when its wait is short enough.

``nodes_expanded`` counts the cells closed by the two Dijkstra fields and by the replans.

Defaults (see :class:`DPFParams`) were tuned on ``train``-split seeds (DESIGN.md, "Seeds"):
with them D-PF reached the goal without collision on train seeds 0-29 of
``dpf_gym/Dynamic600x600-v0`` (mean 879 cm, 111 s, 2.8 switches, 3.6 replans per episode),
train seeds 0-9 of ``dpf_gym/Dynamic300x150-v0`` and 0-11 of ``dpf_gym/Random-v0``, and drove
within 1% of A*'s length on the static map. Reported figures are on the ``test`` split.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
from numba import njit

from dpf_gym.agents.astar_agent import _check_non_negative, _check_positive, plan_on_grid
from dpf_gym.agents.base import Agent, AgentParams
from dpf_gym.agents.safety import (
    SafetyParams,
    check_safety_params,
    make_safety_filter,
    safe_velocity,
)
from dpf_gym.agents.tracking import PathTracker, RouteSamples, StaticMap
from dpf_gym.agents.traffic import check_traffic_field, route_traffic
from dpf_gym.agents.turn_memory import TurnMemory
from dpf_gym.planning.alternatives import (
    CandidateSet,
    PathNet,
    build_path_net,
    candidate_paths,
)
from dpf_gym.planning.fields import (
    moving_path_potential,
    moving_repulsion,
    sample_grid,
    static_repulsion,
)
from dpf_gym.planning.obstacles import (
    constant_velocity_cpa,
    perceived_conflict_ahead,
    perceived_wait,
    stamp_perceived,
)
from dpf_gym.planning.smoothing import segments_free, taut_path

__all__ = ["DynamicDPFAgent", "DPFParams", "safe_velocity"]  # safe_velocity: re-exported

_SAMPLE_SPACING_CM = 4.0
_WAIT_STEP_S = 0.5  # resolution of the predicted wait of switch_cost="time"
_STANDING = np.zeros((1, 2))  # the robot velocity of yield_stand_margin_cm's test


#: the ORCA layer's fields that DPFParams passes through as ``orca_<name>`` (None = the
#: ``orca`` agent's default); ``orca_time_horizon_s`` (0 = default) is handled on its own
_ORCA_LAYER_FIELDS: tuple[str, ...] = (
    "static_time_horizon_s",
    "static_time_horizon_clear_s",
    "clear_distance_cm",
    "body_margin_cm",
    "fallback_horizon_fraction",
    "sidestep_tolerance",
    "sidestep_deg",
    "sidestep_keep_side",
)


@dataclass(frozen=True)
class DPFParams(SafetyParams):
    """Parameters of Dynamic D-PF (defaults tuned on train-split seeds; units in the names).

    Attributes:
        margin_cm: extra inflation of the static map beyond the robot radius.
        n_alternatives: alternatives generated besides the shortest path (K).
        max_stretch: bound on an alternative's length over the shortest's.
        max_overlap: bound on the overlap of any two candidates (fraction of length).
        tube_cm: distance within which two paths count as overlapping.
        via_spacing_cm: spacing of the via-node lattice.
        link_spacing_cm: spacing of path-net link start points along each path.
        max_link_cm: longest path-net link (and longest direct join when switching, unless
            ``join_range_cm`` is set).
        join_range_cm: longest direct join from the robot to another candidate when
            switching (0 = ``max_link_cm``).
        k_rep_cm2: repulsion gain (cm^2) of the potential in eq. 6 and of the local field.
        d0_cm: influence distance of moving bodies (surface clearance).
        static_d0_cm: influence distance of static blocks in eq. 6's ``f_obs``.
        rho_min_cm: clearance floor of the static potential.
        moving_rho_min_cm: clearance floor of the moving bodies' potential (caps the cost
            of a stretch a body blocks).
        k_attr_per_cm: attraction gain toward the look-ahead point (1/cm).
        local_static_d0_cm: influence distance of static blocks in the local controller.
        lookahead_cm: tracker look-ahead along the path.
        slowdown_radius_cm: arc length before the goal over which the speed ramps down (0,
            the default: full speed into the goal, as the paper's normalised force; see
            :mod:`dpf_gym.agents.tracking`).
        speed_fraction: cruising speed as a fraction of the env's maximum speed.
        block_horizon_cm: path length ahead checked for blocking bodies.
        block_margin_cm: clearance to a body's predicted disc that still counts as blocking.
        predict_s: cap of the constant-velocity prediction of perceived bodies (s).
        block_predict_s: the cap in the blocking test alone, the test that starts a
            re-evaluation of the routes (``block_horizon_cm`` ahead; see "Switching" above);
            None: ``predict_s``. A shorter cap counts a body as blocking only once it is
            about to reach the route, not where a longer straight-line extrapolation
            puts it.
        switch_hysteresis_cm: how much cheaper an alternative must be to switch.
        switch_after_s: with ``switching``: re-evaluate the alternatives only while the robot
            is stalled: over the last ``switch_after_s`` seconds (none of them after a
            switch) its remaining route shrank by less than half of what its cruising
            speed covers in that time (0 = whenever blocked, the paper's rule).
        switch_cost: what a switch compares, the rest of the current route against every
            alternative joined from where the robot stands: ``"eq6"`` (the paper's eq. 6:
            length + static ``f_obs`` + the moving bodies' ``f_obs``, and an alternative a
            body blocks is not taken) or ``"time"`` (length + the predicted wait times the
            cruising speed, :func:`~dpf_gym.planning.obstacles.wait_to_clear` over
            ``block_horizon_cm`` ahead: the cost of waiting for a body against the cost of
            a detour, in cm of travel; the connections are chosen by length alone). The
            selection at reset is eq. 6 under both.
        wait_horizon_s: with ``switch_cost="time"``: how far ahead in time the bodies'
            constant-velocity prediction is looked at; it bounds the predicted wait (see
            :func:`~dpf_gym.planning.obstacles.wait_to_clear`).
        turn_memory: learn, over the episode and from the observations alone, where each
            perceived body turned back (:class:`~dpf_gym.agents.turn_memory.TurnMemory`),
            and predict it turning there again in the blocking, yield and wait tests
            (instead of constant velocity throughout). Off in ``dpf`` and ``dpf_plus``:
            on 400 tune seeds per map it changed nothing beyond noise (300x150 399/400 both,
            1.084x against 1.085x the oracle's time, 1.90 against 1.92 rad/m; 600x600
            396 against 397/400; docs/tuning_dpf_plus.md, 12o).
        reevaluate_s: least time between two cost re-evaluations while blocked (s).
        replan_after_s: blocked this long without a better alternative: replan (s).
        switching: switch to another candidate when a body blocks the path (the paper's
            mechanism; False for its ablation).
        replan: replan around the perceived bodies when every alternative stays blocked
            (False for its ablation).
        safety_filter: the shared velocity safety filter (on here; see
            :class:`~dpf_gym.agents.safety.SafetyParams` for its horizon and margin).
        local_controller: ``"potential_field"`` (the paper's execution: attraction to the
            look-ahead point plus repulsion), ``"tracker"`` (the shared pure-pursuit
            tracker that A* uses, without forces) or ``"orca"`` (the tracker's command as the
            preferred velocity of the ``orca`` agent's ORCA layer, with that agent's tuned
            defaults, instead of the safety filter; needs ``dpf_gym[baselines]``).
        command_smoothing: weight of the previous command in a first-order filter of the
            local controller's output (0 = off). Near a block's corner the repulsion's
            direction turns within a cell or two and the raw command zig-zags; the filter
            (a time constant of about ``dt * b / (1 - b)``, 0.1 s at the default) damps it.
            It is off while a moving body is tracked: there, a lagging command costs
            collisions (measured: 54/60 successes at 0.5 against 58/60 unfiltered on
            Dynamic600x600 train seeds 0-59), so evasive moves are never delayed.
        taut_passes: passes of :func:`~dpf_gym.planning.smoothing.taut_path` (resample
            every cell, shortcut again on the plan grid) applied to every candidate after
            :func:`~dpf_gym.planning.candidate_paths` and before the path-net, the routes
            and eq. 6 are built on them (0 = off, the paper's candidates as generated).
        yield_horizon_cm: with ``local_controller`` ``"tracker"`` or ``"orca"``: when a
            perceived body that crosses the route (its course more than 45 deg off the
            route's direction there) would be in conflict with the robot within this much
            path ahead at full speed (:func:`~dpf_gym.planning.obstacles.first_conflict`,
            ``block_margin_cm``) at least a robot radius ahead, the preferred velocity is
            zero: the robot waits before the crossing (0 = off). With ``"orca"`` the waiting
            robot does not dodge: navground's ORCA bounds its answer by the preferred speed
            and returns zero for a zero preferred velocity; ``yield_max_s``
            bounds the wait.
        yield_max_s: longest uninterrupted wait before a crossing; then the robot goes on.
        yield_speed_fraction: while yielding, the preferred speed as a fraction of the
            tracker's (0 = stop, the behaviour of ``yield_horizon_cm`` before this field).
        yield_stand_margin_cm: the yield of ``yield_horizon_cm`` ends once the first
            conflict is less than a robot radius ahead (the robot counts as already in the
            body's way). With this set, the robot yields on there as long as standing still
            is safe: every perceived body's constant-velocity track over ``predict_s``
            passes no nearer to the robot's centre than the robot's radius, the body's and
            this margin (cm; none = off). A robot that sees a body coming down a lane
            only once it is beside the lane then stands while the body passes, instead of
            pressing on into ORCA's retreat. navground's ORCA returns zero for a zero
            preferred velocity, so the standing robot does not dodge: the test is what
            keeps it safe. docs/tuning_dpf_plus.md, 12p-12q: with the 2 s bound, over
            2000 tune seeds per map, paired on the same seeds, it turns 0.105 rad/m less on
            300x150 and 0.018 less on 600x600 at the same time within noise, but solves
            one episode fewer (3939 against 3940 of 4000); longer bounds turn up to
            0.32 rad/m less and cost time. By the rule every agent's defaults are chosen
            by (more successes beyond noise, or at least as many and faster), ``dpf_plus``
            leaves it off.
        yield_stand_max_s: the longest uninterrupted wait of a yield that stands
            (``yield_stand_margin_cm``, which it needs; none = ``yield_max_s``).
        yield_open_clearance_cm: the robot does not wait before a crossing (the yield of
            ``yield_horizon_cm``) where the map prior's clearance at the first conflict is
            at least this (cm; none = off): there the local layer has room to go round the
            body. Nearer the blocks it waits as before. ``dpf_plus`` sets 50 cm (its
            departure 13); ``dpf`` leaves it off.
        traffic_weight: weight of the traffic prior in the route costs (eq. 6 and
            ``switch_cost="time"``; 0 = off), by the prior learnt on ``train`` seeds of this
            very map (:mod:`dpf_gym.agents.traffic`, ``scripts/learn_traffic.py``; on a map
            without one the agent plans as with 0). With ``traffic_field="delay"`` each cm of
            route adds this many times the time the robot was seen to lose per cm there, in
            cm at full speed; with ``"contact"``, this many times the expected number of
            bodies within contact reach. ``dpf_plus`` sets 0.5 (its departure 14); ``dpf``
            leaves it off.
        traffic_shrink: how strongly a rarely observed cell of the traffic prior is pulled
            towards the map's mean: pseudo-cm driven at the mean pace (``"delay"``) or
            pseudo-steps in view at the mean rate (``"contact"``).
        traffic_field: what of the traffic prior the route costs add: ``"delay"`` (time lost
            per cm driven there) or ``"contact"`` (bodies within contact reach).
        orca_smoothing: with ``local_controller="orca"``: weight of the previous command in
            a first-order filter of the ORCA layer's output, ``(1 - b) * new + b * previous``
            (0 = off; ``command_smoothing`` is the potential-field controller's and does not
            apply to ORCA's output).
        orca_time_horizon_s: with ``local_controller="orca"``: ORCA's horizon against the
            perceived bodies (0 = the ``orca`` agent's default,
            :attr:`~dpf_gym.agents.orca_agent.ORCAParams.time_horizon_s`).
        orca_static_time_horizon_s: with ``local_controller="orca"``: ORCA's horizon
            against the static outline (``None`` = the ``orca`` agent's default,
            :attr:`~dpf_gym.agents.orca_agent.ORCAParams.static_time_horizon_s`).
        orca_static_time_horizon_clear_s: with ``local_controller="orca"``: ORCA's wall
            horizon while no perceived body is within ``orca_clear_distance_cm`` (``None`` =
            the ``orca`` agent's default, off:
            :attr:`~dpf_gym.agents.orca_agent.ORCAParams.static_time_horizon_clear_s`).
        orca_clear_distance_cm: with ``local_controller="orca"``: see
            :attr:`~dpf_gym.agents.orca_agent.ORCAParams.clear_distance_cm` (``None`` = its
            default).
        orca_body_margin_cm: with ``local_controller="orca"``: the clearance ORCA adds to
            each perceived body's radius (``None`` = the ``orca`` agent's default,
            :attr:`~dpf_gym.agents.orca_agent.ORCAParams.body_margin_cm`).
        orca_fallback_horizon_fraction: with ``local_controller="orca"``: the fraction of
            ORCA's horizon used when its program is infeasible (``None`` = the ``orca``
            agent's default, :attr:`~dpf_gym.agents.orca_agent.ORCAParams.fallback_horizon_fraction`;
            1 = off).
        orca_sidestep_tolerance: with ``local_controller="orca"``: how ORCA's sidestep is
            chosen (``None`` = the ``orca`` agent's default,
            :attr:`~dpf_gym.agents.orca_agent.ORCAParams.sidestep_tolerance`).
        orca_sidestep_deg: with ``local_controller="orca"``: the angle of ORCA's sidestep
            when it backs away (``None`` = the ``orca`` agent's default,
            :attr:`~dpf_gym.agents.orca_agent.ORCAParams.sidestep_deg`; 0 = off).
        orca_sidestep_keep_side: with ``local_controller="orca"``: whether and how firmly
            ORCA's sidestep keeps its side while the robot keeps backing away (``None`` =
            the ``orca`` agent's default,
            :attr:`~dpf_gym.agents.orca_agent.ORCAParams.sidestep_keep_side`; 0 = off).

    The robot's speed and control period come from ``info["robot"]``, not from here.
    """

    margin_cm: float = 2.0
    n_alternatives: int = 5
    max_stretch: float = 1.3
    max_overlap: float = 0.5
    tube_cm: float = 10.0
    via_spacing_cm: float = 15.0
    link_spacing_cm: float = 20.0
    max_link_cm: float = 60.0
    join_range_cm: float = 0.0
    k_rep_cm2: float = 50.0
    d0_cm: float = 30.0
    static_d0_cm: float = 10.0
    rho_min_cm: float = 3.0
    moving_rho_min_cm: float = 0.5
    k_attr_per_cm: float = 0.1
    local_static_d0_cm: float = 4.0
    lookahead_cm: float = 12.0
    slowdown_radius_cm: float = 0.0
    speed_fraction: float = 1.0
    block_horizon_cm: float = 120.0
    block_margin_cm: float = 4.0
    predict_s: float = 2.0
    block_predict_s: float | None = None
    switch_hysteresis_cm: float = 20.0
    switch_after_s: float = 0.0
    reevaluate_s: float = 0.5
    replan_after_s: float = 4.0
    command_smoothing: float = 0.5
    taut_passes: int = 0
    yield_horizon_cm: float = 0.0
    yield_max_s: float = 5.0
    yield_speed_fraction: float = 0.0
    yield_stand_margin_cm: float | None = None
    yield_stand_max_s: float | None = None
    yield_open_clearance_cm: float | None = None
    traffic_weight: float = 0.0
    traffic_shrink: float = 100.0
    traffic_field: Literal["delay", "contact"] = "delay"
    orca_smoothing: float = 0.0
    orca_time_horizon_s: float = 0.0
    orca_static_time_horizon_s: float | None = None
    orca_static_time_horizon_clear_s: float | None = None
    orca_clear_distance_cm: float | None = None
    orca_body_margin_cm: float | None = None
    orca_fallback_horizon_fraction: float | None = None
    orca_sidestep_tolerance: float | None = None
    orca_sidestep_deg: float | None = None
    orca_sidestep_keep_side: float | None = None
    switching: bool = True
    replan: bool = True
    safety_filter: bool = True
    local_controller: Literal["potential_field", "tracker", "orca"] = "potential_field"
    switch_cost: Literal["eq6", "time"] = "eq6"
    wait_horizon_s: float = 15.0
    turn_memory: bool = False

    def candidate_kwargs(self) -> dict[str, float]:
        """The :func:`~dpf_gym.planning.candidate_paths` options these parameters set."""
        return {
            "n_alternatives": self.n_alternatives,
            "max_stretch": self.max_stretch,
            "max_overlap": self.max_overlap,
            "tube_cm": self.tube_cm,
            "via_spacing_cm": self.via_spacing_cm,
        }

    def path_net_kwargs(self) -> dict[str, float]:
        """The :func:`~dpf_gym.planning.build_path_net` options these parameters set."""
        return {
            "link_spacing_cm": self.link_spacing_cm,
            "max_link_cm": self.max_link_cm,
            "min_link_cm": self.tube_cm / 2.0,
        }

    def __post_init__(self) -> None:
        owner = type(self).__name__
        check_safety_params(self)
        if self.switch_cost not in ("eq6", "time"):
            raise ValueError(
                f"{owner}.switch_cost={self.switch_cost!r} must be 'eq6' (the paper's cost) "
                "or 'time' (remaining length plus the predicted wait at cruising speed)"
            )
        check_traffic_field(owner, self.traffic_field)
        if self.local_controller not in ("potential_field", "tracker", "orca"):
            raise ValueError(
                f"{owner}.local_controller={self.local_controller!r} must be "
                "'potential_field' (the paper's), 'tracker' (the shared pure pursuit) or "
                "'orca' (the tracker's command through the orca agent's ORCA layer)"
            )
        for name in ("switching", "replan", "turn_memory"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{owner}.{name}={getattr(self, name)!r} must be true or false")
        if not isinstance(self.taut_passes, int) or self.taut_passes < 0:
            raise ValueError(f"{owner}.taut_passes={self.taut_passes!r} must be an int >= 0")
        if not isinstance(self.n_alternatives, int) or self.n_alternatives < 0:
            raise ValueError(f"{owner}.n_alternatives={self.n_alternatives!r} must be an int >= 0")
        if not (isinstance(self.max_stretch, (int, float)) and self.max_stretch >= 1.0):
            raise ValueError(f"{owner}.max_stretch={self.max_stretch!r} must be >= 1")
        if not (isinstance(self.max_overlap, (int, float)) and 0.0 <= self.max_overlap <= 1.0):
            raise ValueError(f"{owner}.max_overlap={self.max_overlap!r} must be in [0, 1]")
        if not 0 < self.speed_fraction <= 1:
            raise ValueError(f"{owner}.speed_fraction={self.speed_fraction!r} must be in (0, 1]")
        if not 0 <= self.command_smoothing < 1:
            raise ValueError(
                f"{owner}.command_smoothing={self.command_smoothing!r} must be in [0, 1)"
            )
        # the ORCA layer's fields: None means the orca agent's default
        for name, valid, bounds in (
            ("orca_static_time_horizon_s", lambda v: v > 0, "> 0"),
            ("orca_static_time_horizon_clear_s", lambda v: v >= 0, ">= 0 (0 = off)"),
            ("orca_clear_distance_cm", lambda v: v >= 0, ">= 0"),
            ("orca_body_margin_cm", lambda v: v >= 0, ">= 0"),
            ("orca_fallback_horizon_fraction", lambda v: 0 < v <= 1, "in (0, 1] (1 = off)"),
            ("orca_sidestep_tolerance", lambda v: 0 <= v <= 1, "in [0, 1]"),
            ("orca_sidestep_deg", lambda v: 0 <= v < 180, "in [0, 180) (0 = off)"),
            ("orca_sidestep_keep_side", lambda v: v >= 0, ">= 0 (0 = off, inf = always)"),
        ):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, (int, float)) and valid(value)):
                raise ValueError(
                    f"{owner}.{name}={value!r} must be {bounds} (or none: the orca agent's default)"
                )
        keep = self.orca_sidestep_keep_side
        if keep is None:  # the orca agent's default
            from dpf_gym.agents.orca_agent import ORCAParams

            keep = ORCAParams.sidestep_keep_side
        if (self.orca_sidestep_tolerance or 0) > 0 and keep > 0:
            raise ValueError(
                f"{owner}.orca_sidestep_tolerance={self.orca_sidestep_tolerance!r} and "
                f"orca_sidestep_keep_side={keep!r} are two ways of "
                "choosing ORCA's sidestep side: set orca_sidestep_keep_side=0 to use the tolerance"
            )
        cap = self.block_predict_s
        if cap is not None and not (isinstance(cap, (int, float)) and cap >= 0):
            raise ValueError(
                f"{owner}.block_predict_s={cap!r} must be >= 0 (s), or none for predict_s"
            )
        for name, value, floor in (
            ("yield_stand_margin_cm", self.yield_stand_margin_cm, 0.0),
            ("yield_stand_max_s", self.yield_stand_max_s, 0.0),
            ("yield_open_clearance_cm", self.yield_open_clearance_cm, 0.0),
        ):
            if value is not None and not (
                isinstance(value, (int, float)) and not isinstance(value, bool) and value >= floor
            ):
                raise ValueError(f"{owner}.{name}={value!r} must be >= {floor:g}, or none (off)")
        if self.yield_stand_max_s is not None and self.yield_stand_margin_cm is None:
            raise ValueError(
                f"{owner}.yield_stand_max_s={self.yield_stand_max_s!r} bounds the yield that "
                "stands, which is off: set yield_stand_margin_cm too (e.g. 2)"
            )
        for name in ("orca_smoothing", "yield_speed_fraction"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0 <= value < 1):
                raise ValueError(f"{owner}.{name}={value!r} must be in [0, 1)")
        _check_positive(
            owner,
            tube_cm=self.tube_cm,
            via_spacing_cm=self.via_spacing_cm,
            link_spacing_cm=self.link_spacing_cm,
            max_link_cm=self.max_link_cm,
            d0_cm=self.d0_cm,
            static_d0_cm=self.static_d0_cm,
            rho_min_cm=self.rho_min_cm,
            moving_rho_min_cm=self.moving_rho_min_cm,
            k_attr_per_cm=self.k_attr_per_cm,
            local_static_d0_cm=self.local_static_d0_cm,
            lookahead_cm=self.lookahead_cm,
            block_horizon_cm=self.block_horizon_cm,
            wait_horizon_s=self.wait_horizon_s,
        )
        _check_non_negative(
            owner,
            join_range_cm=self.join_range_cm,
            margin_cm=self.margin_cm,
            k_rep_cm2=self.k_rep_cm2,
            slowdown_radius_cm=self.slowdown_radius_cm,
            block_margin_cm=self.block_margin_cm,
            yield_horizon_cm=self.yield_horizon_cm,
            yield_max_s=self.yield_max_s,
            orca_time_horizon_s=self.orca_time_horizon_s,
            predict_s=self.predict_s,
            switch_hysteresis_cm=self.switch_hysteresis_cm,
            switch_after_s=self.switch_after_s,
            reevaluate_s=self.reevaluate_s,
            replan_after_s=self.replan_after_s,
            traffic_weight=self.traffic_weight,
            traffic_shrink=self.traffic_shrink,
        )


# --------------------------------------------------------------------------- local control


def _blend(
    new: tuple[float, float], previous: tuple[float, float], b: float
) -> tuple[float, float]:
    """First-order filter step: ``(1 - b) * new + b * previous`` (``orca_smoothing``)."""
    return (1.0 - b) * new[0] + b * previous[0], (1.0 - b) * new[1] + b * previous[1]


@njit(cache=True, nogil=True)
def _local_force(
    px: float,
    py: float,
    carrot_x: float,
    carrot_y: float,
    k_attr: float,
    clearance: np.ndarray,
    away: np.ndarray,
    origin_x: float,
    origin_y: float,
    res: float,
    robot_radius: float,
    k_rep: float,
    static_d0: float,
    moving_d0: float,
    rho_min: float,
    rel_pos: np.ndarray,
    vel: np.ndarray,
    radius: np.ndarray,
    mask: np.ndarray,
    predict_s: float,
    robot_vx: float,
    robot_vy: float,
):
    """Attraction to the look-ahead point plus Khatib repulsion (static and moving)."""
    fx = k_attr * (carrot_x - px)
    fy = k_attr * (carrot_y - py)
    sx, sy = static_repulsion(
        px, py, clearance, away, origin_x, origin_y, res, robot_radius, k_rep, static_d0, 0.5
    )
    mx, my = moving_repulsion(
        px,
        py,
        rel_pos,
        vel,
        radius,
        mask,
        robot_radius,
        k_rep,
        moving_d0,
        rho_min,
        predict_s,
        robot_vx,
        robot_vy,
    )
    return fx + sx + mx, fy + sy + my


# --------------------------------------------------------------------------- routes


class _Route:
    """A polyline being followed, with samples and the static ``f_obs`` per sample.

    ``base`` is the candidate the route ends on (-1 after a replan) and ``base_shift`` maps
    an arc on the route to an arc on that candidate (``arc + base_shift``), valid past
    ``join_arc``.
    """

    def __init__(
        self,
        path_cm: np.ndarray,
        static_potential: np.ndarray,
        static_map: StaticMap,
        base: int,
        base_shift: float = 0.0,
        join_arc: float = 0.0,
        traffic: np.ndarray | None = None,
    ) -> None:
        self.path_cm = np.ascontiguousarray(path_cm, dtype=np.float64)
        self.samples = RouteSamples(self.path_cm, _SAMPLE_SPACING_CM)
        cells = static_map.cells(self.samples.samples_cm)
        # static f_obs still ahead of each sample
        self.static_ahead = self._ahead(static_potential, cells)
        # the traffic prior's cost (cm) still ahead of each sample
        self.traffic_ahead = None if traffic is None else self._ahead(traffic, cells)
        self.base = base
        self.base_shift = base_shift
        self.join_arc = join_arc

    @property
    def length_cm(self) -> float:
        return self.samples.length_cm

    def _ahead(self, per_cm: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """A per-cell cost (per cm) summed over the samples ahead of each sample: reverse
        cumulative sum."""
        u = per_cm[cells[:, 0], cells[:, 1]] * self.samples.spacing_cm
        return np.concatenate([np.cumsum(u[::-1])[::-1][1:], [0.0]])

    def _at(self, ahead: np.ndarray, arc_cm: float) -> float:
        index = min(int(arc_cm / max(self.samples.spacing_cm, 1e-9)), len(ahead) - 1)
        return float(ahead[max(index, 0)])

    def static_cost_from(self, arc_cm: float) -> float:
        return self._at(self.static_ahead, arc_cm)

    def traffic_cost_from(self, arc_cm: float) -> float:
        """The traffic prior's cost of the route past ``arc_cm`` (0 without a prior)."""
        return 0.0 if self.traffic_ahead is None else self._at(self.traffic_ahead, arc_cm)

    def static_costs_from(self, arcs_cm: np.ndarray) -> np.ndarray:
        """:meth:`static_cost_from` at many arcs (>= 0) at once."""
        index = (np.asarray(arcs_cm, dtype=np.float64) / max(self.samples.spacing_cm, 1e-9)).astype(
            np.int64
        )
        return self.static_ahead[np.clip(index, 0, len(self.static_ahead) - 1)]


def _slice_polyline(path: np.ndarray, arc_from: float, arc_to: float = math.inf) -> np.ndarray:
    """The part of a polyline between two arc lengths, as a polyline."""
    seg = np.hypot(*np.diff(path, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    arc_to = min(arc_to, float(cum[-1]))
    arc_from = min(max(arc_from, 0.0), arc_to)
    inner = path[(cum > arc_from) & (cum < arc_to)]
    first = np.array([np.interp(arc_from, cum, path[:, 0]), np.interp(arc_from, cum, path[:, 1])])
    last = np.array([np.interp(arc_to, cum, path[:, 0]), np.interp(arc_to, cum, path[:, 1])])
    return np.vstack([first, inner, last])


# --------------------------------------------------------------------------- the agent


class DynamicDPFAgent(Agent):
    """Dynamic D-PF: candidate paths, path-net, eq. 6 selection, switching; see the module."""

    name: ClassVar[str] = "dpf"
    Params: ClassVar[type[AgentParams]] = DPFParams

    def __init__(self, observation_space: Any, action_space: Any, **params: Any) -> None:
        super().__init__(observation_space, action_space, **params)
        if self.params.local_controller == "orca":  # fail now, naming the extra
            from dpf_gym.agents.orca_agent import navground_core

            navground_core()

    # -- reset: path generation, path-net, selection ---------------------------------------
    def _reset(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        params: DPFParams = self.params  # type: ignore[assignment]
        with self.offline():
            self._map = static_map = StaticMap(info["map_prior"], params.margin_cm)
            self._potential = static_map.static_potential(
                params.k_rep_cm2, params.static_d0_cm, params.rho_min_cm
            )
        self._safety = make_safety_filter(static_map, self.robot, params)
        with self.offline():
            self._traffic = route_traffic(static_map, params, self.robot.max_speed_cm_s)
        self._orca = None
        if params.local_controller == "orca":
            from dpf_gym.agents.orca_agent import ORCALocalLayer, ORCAParams

            overrides: dict[str, float] = {}
            if params.orca_time_horizon_s > 0.0:
                overrides["time_horizon_s"] = params.orca_time_horizon_s
            # every other orca_* field is ORCAParams' field of the same name, None = its default
            for name in _ORCA_LAYER_FIELDS:
                value = getattr(params, f"orca_{name}")
                if value is not None:
                    overrides[name] = value
            orca_params = ORCAParams(**overrides)
            with self.offline():
                self._orca = ORCALocalLayer(
                    info["map_prior"], self.robot, orca_params, len(observation["obstacles_mask"])
                )
        self._goal = np.asarray(observation["goal"], dtype=np.float64)
        start = np.asarray(observation["position"], dtype=np.float64)
        self._tracker = PathTracker(
            lookahead_cm=params.lookahead_cm,
            slowdown_radius_cm=params.slowdown_radius_cm,
            speed_fraction=params.speed_fraction,
        )
        self._tracker.set_safety_grid(static_map.safe_free, static_map.prior)
        self._speed_cm_s = self.robot.max_speed_cm_s * params.speed_fraction
        self._step = 0
        self._last_command: tuple[float, float] | None = None
        self._blocked_steps = 0
        self._yield_steps = 0
        self._turn_memory = TurnMemory(self.robot.control_dt_s) if params.turn_memory else None
        window = int(round(params.switch_after_s / self.robot.control_dt_s)) + 1
        self._remaining_log: deque[float] = deque(maxlen=window)
        self._last_eval_step = -(10**9)
        self._switch_points: list[np.ndarray] = []
        self._stats["switch_points_cm"] = np.zeros((0, 2))

        self._plan_free = static_map.plan_free
        candidates = None
        for free in (static_map.plan_free, static_map.prior_free):
            grid = static_map.endpoint_grid(free, start, self._goal)
            s_cell, g_cell = static_map.cell(start), static_map.cell(self._goal)
            if not (grid[s_cell] and grid[g_cell]):
                continue
            try:
                candidates = candidate_paths(
                    grid,
                    s_cell,
                    g_cell,
                    static_map.prior,
                    start_cm=start,
                    goal_cm=self._goal,
                    **params.candidate_kwargs(),
                )
            except ValueError:
                continue  # unreachable on this grid: try the env's own inflation
            self._plan_free = grid
            break
        if candidates is None:
            self._stats["stuck"] = True
            self._candidates: list[np.ndarray] = []
            self._net = build_path_net([], self._plan_free, static_map.prior)
            self._set_route(
                _Route(start[None, :], self._potential, static_map, -1, traffic=self._traffic)
            )
            self._publish_plan()
            return
        self._candidate_set: CandidateSet = candidates
        self._stats["nodes_expanded"] += candidates.nodes_expanded
        self._candidates = list(candidates.paths_cm)
        if params.taut_passes > 0:
            self._candidates = [
                taut_path(path, self._plan_free, static_map.prior, max_passes=params.taut_passes)
                for path in self._candidates
            ]
        self._net: PathNet = build_path_net(
            self._candidates,
            self._plan_free,
            static_map.prior,
            **params.path_net_kwargs(),
        )
        self._routes = [
            _Route(path, self._potential, static_map, index, traffic=self._traffic)
            for index, path in enumerate(self._candidates)
        ]
        # eq. 6 over the candidates, with the bodies perceived now
        costs = [self._route_cost(route, 0.0, observation) for route in self._routes]
        self._stats["candidate_costs_cm"] = np.array(costs)
        self._set_route(self._routes[int(np.argmin(costs))])
        self._publish_plan()

    def _publish_plan(self) -> None:
        self._stats["candidate_paths_cm"] = [p.copy() for p in self._candidates]
        self._stats["path_net_cm"] = self._net.polylines()

    def _set_route(self, route: _Route, progress_cm: float = 0.0) -> None:
        self._route = route
        self._remaining_log.clear()
        self._tracker.set_path(route.path_cm, progress_cm)
        self._stats["planned_path_cm"] = route.path_cm.copy()
        self._stats["selected_path"] = route.base

    # -- costs ---------------------------------------------------------------------------
    def _moving_cost(
        self, samples: np.ndarray, arcs: np.ndarray, observation: dict[str, np.ndarray]
    ) -> float:
        params: DPFParams = self.params  # type: ignore[assignment]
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
                self._map.robot_radius_cm,
                params.k_rep_cm2,
                params.d0_cm,
                params.moving_rho_min_cm,
                self._speed_cm_s,
                params.predict_s,
                _SAMPLE_SPACING_CM,
                out,
            )
        )

    def _route_cost(
        self, route: _Route, progress_cm: float, observation: dict[str, np.ndarray]
    ) -> float:
        """Eq. 6 on the rest of a route: length + static f_obs + moving f_obs (the moving
        part over ``block_horizon_cm`` ahead, where the constant-velocity prediction holds)."""
        params: DPFParams = self.params  # type: ignore[assignment]
        samples, arcs = route.samples.ahead(progress_cm, params.block_horizon_cm)
        moving = self._moving_cost(samples, arcs, observation)
        static = route.static_cost_from(progress_cm) + route.traffic_cost_from(progress_cm)
        return (route.length_cm - progress_cm) + static + moving

    def _time_cost(
        self, route: _Route, progress_cm: float, observation: dict[str, np.ndarray]
    ) -> float:
        """``switch_cost="time"``: the rest of a route in cm of travel at cruising speed: its
        length plus the predicted wait (:func:`~dpf_gym.planning.obstacles.wait_to_clear`:
        the shortest wait after which the perceived bodies, at constant velocity, leave the
        next ``block_horizon_cm`` of it clear, looked at over ``wait_horizon_s``) times the
        speed."""
        params: DPFParams = self.params  # type: ignore[assignment]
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
            self._map.robot_radius_cm,
            params.block_margin_cm,
            self._speed_cm_s,
            params.wait_horizon_s,
            _WAIT_STEP_S,
        )
        return length + wait * self._speed_cm_s

    # -- per step ------------------------------------------------------------------------
    def _predict(self, observation: dict[str, np.ndarray], deterministic: bool) -> np.ndarray:
        params: DPFParams = self.params  # type: ignore[assignment]
        self._step += 1
        position = observation["position"]
        px, py = float(position[0]), float(position[1])
        tracker = self._tracker
        tracker.update(position)
        route = self._route
        self._remaining_log.append(route.length_cm - tracker.progress_cm)
        mask = observation["obstacles_mask"]
        seen = any(mask.tolist())  # mask.any() at a fraction of its call cost on 8 rows
        if self._turn_memory is not None:  # every step, so that its clock runs
            turns = self._turn_memory.observe(observation)
            if seen:
                observation = {**observation, "obstacles_turn_cm": turns}
        if seen and self._candidates:
            if self._blocked(observation, route, tracker.progress_cm):
                self._blocked_steps += 1
                self._on_block(observation)
            else:
                self._blocked_steps = 0
        if params.local_controller != "potential_field":
            # a switch or a replan just replaced the route: project onto the new one
            # (otherwise the projection and carrot of this step stand)
            if self._route is not route:
                tracker.update(position)
            return self._tracker_command(observation, px, py, seen)
        cx, cy = tracker.carrot_cm
        field = self._map.field
        velocity = observation["velocity"]
        fx, fy = _local_force(
            px,
            py,
            cx,
            cy,
            params.k_attr_per_cm,
            field.clearance_cm,
            field.away,
            field.origin_cm[0],
            field.origin_cm[1],
            field.resolution_cm,
            self._map.robot_radius_cm,
            params.k_rep_cm2,
            params.local_static_d0_cm,
            params.d0_cm,
            params.moving_rho_min_cm,
            observation["obstacles_rel_pos"],
            observation["obstacles_vel"],
            observation["obstacles_radius"],
            mask,
            params.predict_s,
            float(velocity[0]),
            float(velocity[1]),
        )
        norm = math.hypot(fx, fy)
        if norm < 1e-12:
            return np.zeros(2, dtype=np.float32)
        max_speed = self.robot.max_speed_cm_s
        speed = tracker.speed() * max_speed
        want_x, want_y = fx / norm * speed, fy / norm * speed
        smoothing = params.command_smoothing
        if smoothing > 0.0 and self._last_command is not None and not mask.any():
            last_x, last_y = self._last_command
            want_x = (1.0 - smoothing) * want_x + smoothing * last_x
            want_y = (1.0 - smoothing) * want_y + smoothing * last_y
            blended = math.hypot(want_x, want_y)
            if blended > 1e-12:  # keep the tracker's speed, take the filtered direction
                want_x, want_y = want_x / blended * speed, want_y / blended * speed
        if self._safety is not None and mask.any():
            want_x, want_y = self._safety.filter(observation, want_x, want_y)
        self._last_command = (want_x, want_y)
        scale = 1.0 / max_speed
        return np.array([want_x * scale, want_y * scale], dtype=np.float32)

    def _tracker_command(
        self, observation: dict[str, np.ndarray], px: float, py: float, seen: bool
    ) -> np.ndarray:
        """``local_controller="tracker"``: the shared pure-pursuit tracker on the selected
        route (its carrot for this step), then the safety filter or the ORCA layer; no
        potential-field forces, so no zig-zag near block corners. ``seen``: whether the
        observation holds a perceived body."""
        tracker = self._tracker
        cx, cy = tracker.carrot_cm
        dx, dy = cx - px, cy - py
        norm = math.hypot(dx, dy)
        if norm < 1e-9:
            return np.zeros(2, dtype=np.float32)
        max_speed = self.robot.max_speed_cm_s
        speed = tracker.speed() * max_speed
        if seen and self._yield_to_crossing(observation, px, py):
            speed *= self.params.yield_speed_fraction  # type: ignore[attr-defined]
        want_x, want_y = dx / norm * speed, dy / norm * speed
        if self._orca is not None:
            out = self._orca.command(observation, np.array([want_x, want_y]))
            want_x, want_y = float(out[0]), float(out[1])
            b = self.params.orca_smoothing  # type: ignore[attr-defined]
            if b > 0.0 and self._last_command is not None:
                want_x, want_y = _blend((want_x, want_y), self._last_command, b)
            self._last_command = (want_x, want_y)
        elif self._safety is not None and seen:
            want_x, want_y = self._safety.filter(observation, want_x, want_y)
        return np.array([want_x / max_speed, want_y / max_speed], dtype=np.float32)

    def _yield_to_crossing(self, observation: dict[str, np.ndarray], px: float, py: float) -> bool:
        """``yield_horizon_cm``: whether to wait for a body about to cross the route ahead
        (called only when the observation holds a perceived body)."""
        params: DPFParams = self.params  # type: ignore[assignment]
        if params.yield_horizon_cm <= 0.0:
            self._yield_steps = 0
            return False
        route = self._route.samples
        progress = self._tracker.progress_cm
        index, body, lo, hi = perceived_conflict_ahead(
            route.samples_cm,
            route.arc_cm,
            progress,
            params.yield_horizon_cm,
            px,
            py,
            observation,
            self._map.robot_radius_cm,
            params.block_margin_cm,
            self._speed_cm_s,
            params.predict_s,
        )
        if hi - lo < 2:
            self._yield_steps = 0
            return False
        crossing = False
        samples = route.samples_cm
        # not yet in its way, or (yield_stand_margin_cm) safe to stand where it is
        ahead = index >= 0 and route.arc_cm[index] - progress >= self._map.robot_radius_cm
        standing = (
            index >= 0
            and not ahead
            and params.yield_stand_margin_cm is not None
            and self._safe_to_stand(observation, params.yield_stand_margin_cm)
        )
        if ahead or standing:
            a = samples[max(index - 1, lo)]
            b = samples[min(index + 1, hi - 1)]
            tx, ty = float(b[0] - a[0]), float(b[1] - a[1])
            vx, vy = (float(v) for v in observation["obstacles_vel"][body])
            norms = math.hypot(tx, ty) * math.hypot(vx, vy)
            crossing = norms > 1e-9 and abs(tx * vx + ty * vy) < math.sqrt(0.5) * norms
        cap = params.yield_max_s
        if standing and params.yield_stand_max_s is not None:
            cap = params.yield_stand_max_s
        if (
            crossing
            and params.yield_open_clearance_cm is not None
            and self._prior_clearance_cm(samples[index]) >= params.yield_open_clearance_cm
        ):
            self._yield_steps = 0
            return False  # in the open: ORCA goes round the body
        if crossing and self._yield_steps * self.robot.control_dt_s < cap:
            self._yield_steps += 1
            return True
        if not crossing:
            self._yield_steps = 0
        return False

    def _safe_to_stand(self, observation: dict[str, np.ndarray], margin: float) -> bool:
        """Whether every perceived body, at its constant velocity over ``predict_s``, stays
        at least the robot's radius, its own and ``margin`` (cm) from the standing robot's
        centre (``yield_stand_margin_cm``)."""
        seen = observation["obstacles_mask"] > 0.5
        _, distance = constant_velocity_cpa(
            observation["obstacles_rel_pos"][seen],
            observation["obstacles_vel"][seen],
            _STANDING,
            self.params.predict_s,
        )
        reach = (
            self._map.robot_radius_cm
            + observation["obstacles_radius"][seen].astype(np.float64)
            + margin
        )
        return bool(np.all(distance[:, 0] >= reach))

    def _prior_clearance_cm(self, point_cm: np.ndarray) -> float:
        """The map prior's clearance (cm, from the static field) at the cell of ``point_cm``."""
        field = self._map.field
        return float(
            sample_grid(
                field.clearance_cm,
                float(point_cm[0]),
                float(point_cm[1]),
                field.origin_cm[0],
                field.origin_cm[1],
                field.resolution_cm,
            )
        )

    def _stalled(self, window_s: float) -> bool:
        """``switch_after_s``: the remaining route shrank by less than half the cruising
        distance over the last ``window_s`` seconds (never within that time of a switch)."""
        log = self._remaining_log
        if len(log) < log.maxlen:
            return False
        return log[0] - log[-1] < 0.5 * self._speed_cm_s * window_s

    def _blocked(
        self, observation: dict[str, np.ndarray], route: _Route, progress_cm: float
    ) -> bool:
        params: DPFParams = self.params  # type: ignore[assignment]
        position = observation["position"]
        samples = route.samples
        index, _, _, _ = perceived_conflict_ahead(
            samples.samples_cm,
            samples.arc_cm,
            float(progress_cm),
            params.block_horizon_cm,
            float(position[0]),
            float(position[1]),
            observation,
            self._map.robot_radius_cm,
            params.block_margin_cm,
            self._speed_cm_s,
            params.predict_s if params.block_predict_s is None else params.block_predict_s,
        )
        return index >= 0

    # -- switching -----------------------------------------------------------------------
    def _on_block(self, observation: dict[str, np.ndarray]) -> None:
        params: DPFParams = self.params  # type: ignore[assignment]
        interval = params.reevaluate_s / self.robot.control_dt_s
        if self._step - self._last_eval_step < interval:
            return
        if params.switch_after_s > 0.0 and not self._stalled(params.switch_after_s):
            return
        self._last_eval_step = self._step
        progress = self._tracker.progress_cm
        timed = params.switch_cost == "time"
        cost_of = self._time_cost if timed else self._route_cost
        stay = cost_of(self._route, progress, observation)
        best_cost, best_route, best_point, best_kind = math.inf, None, None, None
        options = self._switch_options(observation) if params.switching else ()
        for option, point, kind in options:
            if not timed and self._blocked(observation, option, 0.0):
                continue  # "time" counts the option's own wait instead
            cost = cost_of(option, 0.0, observation)
            if cost < best_cost:
                best_cost, best_route, best_point, best_kind = cost, option, point, kind
        if best_route is not None and best_cost < stay - params.switch_hysteresis_cm:
            self._set_route(best_route)
            self._stats["switches"] += 1
            self._stats["switches_link"] += int(best_kind == "link")
            self._switch_points.append(np.asarray(best_point, dtype=np.float64))
            self._stats["switch_points_cm"] = np.array(self._switch_points)
            self._blocked_steps = 0
            return
        if params.replan and self._blocked_steps * self.robot.control_dt_s >= params.replan_after_s:
            self._replan(observation)

    def _switch_options(self, observation: dict[str, np.ndarray]):
        """Routes onto every other candidate over its nearest connection.

        Yields ``(route, switch_point, kind)`` with ``kind`` ``"link"`` (over a path-net
        link) or ``"direct"`` (a direct join); each route starts at the robot. For each candidate ``j`` the connection
        is the cheapest (in length plus static ``f_obs``) of: the path-net links from the
        current candidate that start ahead of the robot (driving on to the link, then
        along it), and direct free segments from the robot to points of ``j``.
        """
        params: DPFParams = self.params  # type: ignore[assignment]
        position = np.asarray(observation["position"], dtype=np.float64)
        route = self._route
        progress = self._tracker.progress_cm
        timed = params.switch_cost == "time"  # connections by length alone
        base = route.base
        base_arc = progress + route.base_shift if progress >= route.join_arc else None
        for j, target in enumerate(self._routes):
            if j == base:
                continue
            best = (math.inf, None, None)
            # path-net links ahead on the current candidate
            if base >= 0 and base_arc is not None and self._net.count:
                net = self._net
                ahead = net.from_arc_cm - base_arc
                pick = np.flatnonzero(
                    (net.from_path == base)
                    & (net.to_path == j)
                    & (ahead >= 0.0)
                    & (ahead <= params.block_horizon_cm)
                )
                if len(pick):
                    to_arc = net.to_arc_cm[pick]
                    costs = (ahead[pick] + net.length_cm[pick]) + (target.length_cm - to_arc)
                    if not timed:
                        costs = costs + target.static_costs_from(to_arc)
                    first = int(np.argmin(costs))  # the first of equal costs, as a scan
                    k = int(pick[first])
                    best = (float(costs[first]), ("link", k), net.from_cm[k])
            # direct joins from where the robot stands
            samples = target.samples.samples_cm
            arcs = target.samples.arc_cm
            distance = np.hypot(samples[:, 0] - position[0], samples[:, 1] - position[1])
            near = np.flatnonzero(distance <= (params.join_range_cm or params.max_link_cm))
            if len(near):
                free_mask = segments_free(
                    self._map.safe_free,
                    np.repeat(position[None, :], len(near), axis=0),
                    samples[near],
                    self._map.prior,
                )
                joins = near[free_mask]
                if len(joins):
                    costs = distance[joins] + (target.length_cm - arcs[joins])
                    if not timed:
                        costs = costs + target.static_costs_from(arcs[joins])
                    first = int(np.argmin(costs))
                    if costs[first] < best[0]:  # a link keeps a tie: it was scanned first
                        best = (float(costs[first]), ("direct", int(joins[first])), position)
            if best[1] is None:
                continue
            kind, k = best[1]
            if kind == "link":
                net = self._net
                head = _slice_polyline(self._candidates[base], base_arc, float(net.from_arc_cm[k]))
                head = np.vstack([position, head[1:], net.to_cm[k]])
                join_arc_j = float(net.to_arc_cm[k])
            else:
                head = np.vstack([position, target.samples.samples_cm[k]])
                join_arc_j = float(target.samples.arc_cm[k])
            tail = _slice_polyline(self._candidates[j], join_arc_j)
            path = np.vstack([head, tail[1:]])
            head_length = float(np.sum(np.hypot(*np.diff(head, axis=0).T)))
            option = _Route(
                path,
                self._potential,
                self._map,
                j,
                base_shift=join_arc_j - head_length,
                join_arc=head_length,
                traffic=self._traffic,
            )
            yield option, best[2], kind

    def _replan(self, observation: dict[str, np.ndarray]) -> None:
        """Every alternative blocked too long: search around the perceived bodies."""
        params: DPFParams = self.params  # type: ignore[assignment]
        position = np.asarray(observation["position"], dtype=np.float64)
        free = stamp_perceived(
            self._plan_free,
            position,
            observation,
            (self._map.robot_radius_cm, params.margin_cm, params.block_margin_cm),
            self._map.origin_cm,
            self._map.resolution_cm,
            1.0,
        )
        path, _cost, expanded = plan_on_grid(self._map, free, position, self._goal, "astar")
        self._stats["nodes_expanded"] += expanded
        self._stats["replans"] += 1
        self._blocked_steps = 0
        if path is not None:
            self._set_route(_Route(path, self._potential, self._map, -1, traffic=self._traffic))


@dataclass(frozen=True)
class DPFPlusParams(DPFParams):
    """:class:`DPFParams` with the improved variant's defaults (see :class:`DynamicDPFPlusAgent`)."""

    local_controller: Literal["potential_field", "tracker", "orca"] = "orca"
    replan: bool = False
    switching: bool = True
    switch_cost: Literal["eq6", "time"] = "time"
    taut_passes: int = 4
    yield_horizon_cm: float = 25.0
    yield_max_s: float = 2.0
    orca_time_horizon_s: float = 5.0
    join_range_cm: float = 150.0
    block_predict_s: float | None = 1.0
    orca_static_time_horizon_clear_s: float | None = 0.75
    yield_open_clearance_cm: float | None = 50.0
    traffic_weight: float = 0.5


class DynamicDPFPlusAgent(DynamicDPFAgent):
    """``dpf_plus``: Dynamic D-PF with the changes that measured better on the tune split.

    Every departure from ``dpf`` (the paper's method) is a parameter of :class:`DPFParams`,
    so ``dpf_plus`` is ``dpf`` with other defaults and each change has its ablation
    (``dpf_plus:local_controller=potential_field:replan=true:switch_cost=eq6:taut_passes=0:``
    ``yield_horizon_cm=0:yield_max_s=5:orca_time_horizon_s=0:join_range_cm=0:block_predict_s=none:``
    ``orca_static_time_horizon_clear_s=none:yield_open_clearance_cm=none:traffic_weight=0`` is
    ``dpf``). Departures, each
    measured with ``scripts/tune_dpf_plus.py`` on the first 200 ``tune`` seeds (docs/tuning_dpf_plus.md;
    successes out of 200, mean travel time T over the successes):

    1. ``local_controller="orca"``: the selected route is executed by the shared
       pure-pursuit tracker, whose command goes through the ``orca`` agent's ORCA layer
       (navground, with that agent's tune-split defaults, ``ORCAParams()``) instead of the
       paper's potential-field controller and the safety filter. Needs
       ``dpf_gym[baselines]``.
    2. ``replan=false``: no replanning around the perceived bodies; with ORCA as the local
       layer, replanned detours cost collisions (600x600, 50 seeds: 38/50 with, 47/50
       without).
    3. ``taut_passes=4``: every candidate is pulled taut (:func:`~dpf_gym.planning.taut_path`:
       resampled every cell and shortcut again on the plan grid) before the path-net, the
       routes and eq. 6 are built. The candidates were already shortcut, but greedy
       shortcutting keeps a subset of the grid path's own points, and D-PF's Dijkstra-descent
       shortest path bent on the 600x600 map at a corner right in a body's lane, where A*'s
       grid path (same octile cost) shortcut to a straight leg; the robot met the body
       side-on there and ORCA dragged it along the lane. 600x600 without switching: length
       854 -> 772 cm, T 113.1 -> 98.3 s, 188 -> 190/200; 300x150: 319.5 cm, no change in
       success.
    4. (superseded by 7.) ``switching`` only while stalled (``switch_after_s=5``): with taut
       candidates, switching whenever a body blocks the route cost collisions on the 600x600 map
       (182/200 with, 190/200 without; 810 against 772 cm), where ORCA already passes the
       body locally; so until the stop below it was off. On the 300x150 map the slow
       episodes are the ones where eq. 6 picks the shortest candidate at reset, over the
       pillar and diagonally through the lane of the body patrolling at x = 110 cm, and the
       robot then follows that body for 20-30 s (tune seeds 1,000,045, 1,000,118, 1,000,162:
       72-76 s against the oracle's 39 s, which always takes the other candidate, under
       the bar at y = 37 cm). Re-evaluating the alternatives only when the robot has been
       stalled for ``switch_after_s`` (its remaining route shrank by less than half its
       cruising distance) lets it leave that lane and leaves the 600x600 map as it was.
       With 6., 200 tune seeds: 300x150 193 -> 194/200, T 46.7 -> 46.2 s, smoothness
       2.51 -> 2.23; 600x600 194 -> 194/200, T 103.6 -> 104.1 s, 793 -> 799 cm.
       (``switch_after_s=3``: 192/200, T 45.4, sm 2.15 and 194/200; 2 s: 191 and 193.
       Counting blocked time instead of stalled time, 3 s: 300x150 193/200, T 44.0,
       sm 1.98, but 600x600 186/200, 834 cm.)
    5. ``yield_horizon_cm=25``: the robot waits (preferred velocity zero, so ORCA too holds it)
       while a body whose course crosses the route would be in conflict within 25 cm of
       path ahead; 9 of the 10 failures of 4. on the 600x600 map were side impacts while
       crossing a body's lane next to a block (``dpf-gym explain``). 600x600: 190 -> 194/200
       (20 cm: 194 as well; 40 cm: 183), T 98.3 -> 104.3 s; 300x150: 190 -> 189/200.

    6. ``orca_time_horizon_s=5`` (the ``orca`` agent keeps its 8 s) and ``yield_max_s=2``
       (was 5): a shorter ORCA horizon against the bodies reacts later and less to bodies
       still far off, so the narrow 300x150 map sees fewer detours and less command jitter;
       a shorter longest wait cuts the time spent yielding. 300x150: 189 -> 193/200, T 48.3
       -> 46.7 s, smoothness 2.61 -> 2.51; 600x600: 194 -> 194/200, T 104.3 -> 103.6 s,
       smoothness 1.02 -> 1.02. (4 s gave 300x150 192/200, T 46.0, sm 2.32, but 600x600
       193/200; 3 s: 191 and 193; 6 s: 194 and 193; ``yield_max_s=2`` alone: 192 and 195,
       sm 2.69 on 300x150.)

    7. ``switch_cost="time"`` (with ``switch_after_s=0``, instead of 4.'s stall rule): a
       switch compares the rest of the route and every alternative by length plus the
       predicted wait for the perceived bodies (:func:`~dpf_gym.planning.obstacles.wait_to_clear`,
       constant velocity over ``wait_horizon_s=15``) at cruising speed, whenever a body
       blocks the route (every ``reevaluate_s``). Under eq. 6 a blocking body costs its
       stretch about 100 cm per cm whatever its speed, so every switch rule built on it
       either left too early (a body that would pass in a second) or, with 4., too late:
       on 300x150 the robot saw the patrolling box heading for its crossing 5-7 s before it
       stalled. The static ``f_obs`` is left out of the comparison: ORCA keeps the
       clearance, and counted in cm it made the narrow route under the bar about 130 cm
       dearer than the open one (first 100 tune seeds on 300x150, with the static term
       kept and eq. 6's moving term replaced by the wait: 95/100, T 48.9 s, smoothness 3.16;
       without it: 97/100, 44.3 s, 1.96). 200 tune seeds: 300x150 194 -> 194/200, T 46.2 -> 44.8 s,
       smoothness 2.23 -> 2.16, 327 -> 319 cm; 600x600 194 -> 194/200, T 104.1 -> 103.6 s.
       (``wait_horizon_s`` 10 and 25: 196 and 194/200, T 45.9 and 44.9; hysteresis 10 and
       40 cm: 195/200 both, T 45.2; ``block_horizon_cm`` 80: 194, T 47.0; the neighbours
       retuned with 7.: ``orca_time_horizon_s`` 4 and 6: 193 and 194/200, T 44.0 and 45.1;
       ``yield_horizon_cm`` 15 and 35: 193 and 195, sm 2.35 and 2.11. None is better on
       both maps, so the defaults stay.)

    8. The shared ORCA layer's ``fallback_horizon_fraction=1/64`` and ``body_margin_cm=2``
       (the ``orca`` agent's defaults, which ``dpf_plus`` inherits; chosen for both agents
       on the same seeds, 400 tune seeds per map): when no velocity keeps every body off
       for the horizon, RVO2 answers the least-penetration velocity whatever the preferred
       one, and the robot fled along a body's track for seconds; the program is then
       solved again over 1/64 of the horizon. 300x150 391 -> 396/400, T 44.9 -> 45.4 s,
       smoothness 2.31 -> 2.43; 600x600 386 -> 396/400, T 103.2 -> 103.8 s (the ``orca``
       agent: 369 -> 377 and 380 -> 395). Ablation:
       ``dpf_plus:orca_body_margin_cm=1:orca_fallback_horizon_fraction=1``.

    9. ``join_range_cm=150`` (was ``max_link_cm``'s 60): when a body blocks the route, a
       switch may also join another candidate by a straight free segment of up to 150 cm
       from where the robot stands (path-net links keep their 60 cm, so the reset is
       unchanged). On 300x150, once the robot was past the path-net's links the other
       candidate was out of reach, and it followed a slow body along the top corridor for
       half a minute. 1200 tune seeds per map: 300x150 1176 -> 1186/1200 (stuck 8 -> 1), T 45.4 -> 45.4 s,
       smoothness 2.41 -> 2.37; 600x600 1185 -> 1184/1200, T 104.2 -> 104.1 s (120 cm:
       1185 and 1184; 200 cm: 1187 and 1184, one more episode in 2400, not taken for the
       wider search on every re-evaluation; ``max_link_cm=150``, longer links too: the same
       1186 on 300x150). Static300x150, Random-v0 and the dense-block family, 200 tune
       seeds each: the same successes. Ablation: ``dpf_plus:join_range_cm=0``.

    10. ``block_predict_s=1`` (``dpf``: ``predict_s``, 2 s): the blocking test that starts
        a re-evaluation of the routes extrapolates the bodies' constant velocity for at
        most 1 s instead of 2, so a body counts as blocking only once it is about to
        reach the route, and the robot weighs a switch less often for a body that would
        turn or pass first (not traced episode by episode). 1200 tune seeds per map
        (with the goal ramp gone, below): 300x150 1186 -> 1188/1200, time 1.110 -> 1.087 x the oracle's, smoothness 2.37 ->
        2.10 rad/m; 600x600 1184 -> 1183/1200, T 103.3 -> 103.4 s (0.5 s: 1188 and
        1182, 1.089 and 2.12 on 300x150; 1.5 s on 400 seeds: 398/400, 1.103, 2.29).
        Random-v0 and the dense-block family, 200 tune seeds: 180 -> 179 and 161 -> 163.
        The cap of the yield test and of eq. 6 at reset stays 2 s (the yield test's at 1 s:
        300x150 395/400 against 397; ``predict_s=1``, every cap at 1 s: 600x600 385/400
        against 396).
        Ablation: ``dpf_plus:block_predict_s=none``.

    11. The shared ORCA layer's ``sidestep_keep_side=inf`` (the ``orca`` agent's default,
        which ``dpf_plus`` inherits, as 8.; chosen for both agents on the same seeds): while
        ORCA keeps backing the robot away from a body in its way, its sidestep keeps the
        side (left or right of the preferred velocity) it took on the previous step whenever
        an answer moves to that side. Choosing afresh each step, the robot swapped sides
        every two or three steps while a body crossed in front of it near a wall, each swap
        a turn of about 2.7 rad (300x150 tune seed 1,000,067: 27 of its 44 rad of turning
        in 3 s; 13.9 -> 7.9 rad/m with the side kept). 1200 tune seeds per map: 300x150
        1188 -> 1186/1200, time 1.087 -> 1.085 x the oracle's, smoothness 2.10 -> 2.02
        rad/m; 600x600 1183 -> 1187/1200, T 103.4 -> 104.1 s, smoothness 1.11 -> 1.05
        (2371 -> 2373 of 2400; the ``orca`` agent 2311 -> 2322). A finite margin (keep the
        side only while its answer makes at least the best progress less 0.25 or 0.5 of the
        preferred speed) was no better on 400 seeds per map: 398 and 397 against 399 on
        300x150, 396 each against 397 on 600x600.
        Ablation: ``dpf_plus:orca_sidestep_keep_side=0``.

    12. ``orca_static_time_horizon_clear_s=0.75`` (the ``orca`` agent keeps it off): ORCA's
        horizon against the static outline is 0.75 s instead of the layer's 1 s on the steps
        where no perceived body's surface is within ``orca_clear_distance_cm`` (40 cm) of the
        robot's centre; near a body the 1 s horizon stays. The shorter wall horizon lets the
        robot cut corners and hold its line along the walls of the narrow 300x150 map, but
        used on every step (``orca_static_time_horizon_s=0.75``) it doubled the collisions
        on 600x600 (1177 against 1187/1200, 22 against 11). 1200 tune seeds per map:
        300x150 1187 -> 1189/1200, time 1.086 -> 1.081 x the oracle's, smoothness 1.92 ->
        1.93 rad/m; 600x600 1187 -> 1187/1200 (400 seeds: the same actions, bit for bit, on
        397/400). For the ``orca`` agent it changes nothing (300x150, 400 seeds: 381 both),
        so its default stays off. Ablation: ``dpf_plus:orca_static_time_horizon_clear_s=0``.

    13. ``yield_open_clearance_cm=50`` (``dpf``: off): the robot does not wait before a
        crossing (5.) where the map prior's clearance at the first conflict is 50 cm or
        more; nearer the blocks it waits as before. 5. was taken for side impacts while
        crossing a body's lane next to a block; in the open ORCA has room to go round the
        body, and the waits cost 600x600 about 5 s an episode (12q: dropping every wait
        that would run out before the body crossed, which is nearly all of them, was 5%
        faster, but lost 16 of 4000 episodes). 2000 tune seeds of 600x600, paired
        (``scripts/paired_tune.py``): 1967 -> 1969/2000, time -0.0238 [-0.0258, -0.0219]
        of the default's (-2.5 s), -9.8 cm, smoothness -0.251 [-0.268, -0.235] rad/m
        (screened on 800 of those seeds with a first draft that still waited for a body
        that would cross within the wait: 40 cm 775 against 780, 50 cm 782, 60 cm 782 and
        slower than 50). 300x150 is unchanged, action for action: its clearance is at most 48
        cm. Random-v0, den312d, room-32-32-4 and the dense-block family, 200 tune seeds
        each: 181, 162, 141, 159 against 179, 163, 141, 159.
        Ablation: ``dpf_plus:yield_open_clearance_cm=none``.

    14. ``traffic_weight=0.5`` (``dpf``: 0): the route costs of switching (and eq. 6 at
        reset) add half the time the robot was seen to lose per cm of each route, by a
        traffic prior (:mod:`dpf_gym.agents.traffic`) learnt from ``dpf_plus``'s own
        observations on 600 ``train`` seeds of each preset dynamic map
        (``scripts/learn_traffic.py``, three rounds, the later two planning with the prior
        so far so that the robot also drives the corridors it would not pick). On 300x150
        the slow routes are those through the lane of the box patrolling x = 110 cm, where
        a constant-velocity prediction sees the box leave and not come back. The prior only
        applies on the map it was learnt on; elsewhere the agent plans as with 0.
        Screened on the first 1200 tune seeds of each map (0.25-4; the bodies' contact
        density instead of the lost time: level or better on 300x150, two to five episodes
        behind on 600x600, where it sent the robot down the south-east corridor), confirmed
        on the next 2000 per map, paired (``scripts/paired_tune.py``): 300x150 1959 ->
        1962/2000, time -0.0198 [-0.0242, -0.0157] of the default's (-0.87 s),
        smoothness -0.144 [-0.184, -0.105] rad/m; 600x600 1969 -> 1970/2000, time
        -0.0001 [-0.0004, +0.0001], smoothness -0.008 rad/m. It acts through switching:
        in the initial choice alone it changed no episode of 1200 (eq. 6's static term
        outweighs it). Ablation: ``dpf_plus:traffic_weight=0``.

    Since issue 12i every tracker agent, ``dpf`` included, drives into the goal at full
    speed (``slowdown_radius_cm=0``; see :mod:`dpf_gym.agents.tracking`): the same successes
    on 200-400 tune seeds per map and about 0.8 s less per episode for every agent alike
    (``dpf_plus`` on 300x150, 400 tune seeds: 1.131 -> 1.112 x the oracle's time). The
    times quoted above were measured with the old 15 cm ramp.

    The result, against the 200-seed tune baselines (before 8.): 600x600 194/200 (orca 189, oracle
    200), T 103.6 s (oracle 97.3), 793 cm, smoothness 1.01 rad/m; 300x150 194/200 (orca
    180, oracle 200), T 44.8 s (oracle 40.3; 1.11x), smoothness 2.16 rad/m (median 1.39;
    the oracle's mean is 1.44): the 300x150 goals (T <= 1.10x, smoothness <= 2) are still
    missed on tune, by the tail of episodes where a body reverses inside the robot's lane
    (constant velocity cannot foresee it) and ORCA backs the robot away, zig-zagging; 8.
    adds successes on both maps and moves time and smoothness slightly further off.

    Tried and not taken: a larger plan margin (600x600 with switching: 3 cm 182/200, 4 cm
    178/200 against 190), ``switch_hysteresis_cm=60`` (no change), one taut pass instead of
    four (identical), the tracker without ORCA and ORCA with replanning (50 seeds);
    ``orca_smoothing`` (a first-order filter on ORCA's output; 300x150, 200 seeds, with 6.:
    0.3 gave sm 2.41 against 2.32 and the same successes; 60 seeds: 0.8 lost 3 of 56),
    ``yield_speed_fraction=0.5`` (creep instead of stopping: sm 2.59 against 2.32),
    ``yield_horizon_cm=0`` with a 4 s horizon (191/200, sm 2.43), ``lookahead_cm=20``
    (190/200, sm 2.21). ``orca_smoothing`` and ``yield_speed_fraction`` stay at 0 (off).
    ``command_smoothing`` is the potential-field controller's filter and does not act with
    ``local_controller="orca"``.
    """

    name: ClassVar[str] = "dpf_plus"
    Params: ClassVar[type[AgentParams]] = DPFPlusParams
