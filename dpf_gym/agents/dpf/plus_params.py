"""Parameters of ``dpf_plus`` (:class:`DPFPlusParams`): :class:`~dpf_gym.agents.dpf.params.DPFParams`
plus its departures, the larger ones as nested groups (``orca``, ``yielding``, ``traffic``).

Each departure and its measured effect is an entry of docs/tuning_dpf_plus.md; a spec turns
one off by its key (``dpf_plus:traffic.weight=0``, ``dpf_plus:yielding.horizon_cm=0``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from dpf_gym.agents.astar_agent import _check_non_negative, _check_positive
from dpf_gym.agents.dpf.params import DPFParams, check_group
from dpf_gym.agents.orca_agent import ORCALayerParams

__all__ = ["DPFPlusParams", "TrafficParams", "YieldParams"]


@dataclass(frozen=True)
class YieldParams:
    """Waiting before a crossing, with ``local_controller`` ``"tracker"`` or ``"orca"``.

    Attributes:
        horizon_cm: when a perceived body that crosses the route (its course more than
            45 deg off the route's direction there) would be in conflict with the robot
            within this much path ahead at full speed
            (:func:`~dpf_gym.planning.obstacles.first_conflict`, ``block_margin_cm``) at
            least a robot radius ahead, the preferred velocity is zero: the robot waits
            before the crossing (0 = off). With ``"orca"`` the waiting robot does not
            dodge: navground's ORCA bounds its answer by the preferred speed and returns
            zero for a zero preferred velocity; ``max_s`` bounds the wait.
        max_s: longest uninterrupted wait before a crossing; then the robot goes on (s).
        open_clearance_cm: the robot does not wait where the map prior's clearance at the
            first conflict is at least this (cm; none = off): there the local layer has
            room to go round the body. Nearer the blocks it waits as before.
    """

    horizon_cm: float = 25.0
    max_s: float = 2.0
    open_clearance_cm: float | None = 50.0

    def __post_init__(self) -> None:
        owner = type(self).__name__
        _check_non_negative(owner, horizon_cm=self.horizon_cm, max_s=self.max_s)
        value = self.open_clearance_cm
        if value is not None and not (
            isinstance(value, (int, float)) and not isinstance(value, bool) and value >= 0.0
        ):
            raise ValueError(f"{owner}.open_clearance_cm={value!r} must be >= 0, or none (off)")


@dataclass(frozen=True)
class TrafficParams:
    """The traffic prior in the route costs (:mod:`dpf_gym.agents.traffic`).

    Attributes:
        weight: each cm of route adds this many times the time the robot was seen to lose
            per cm there, in cm at full speed, by the prior learnt on ``train`` seeds of
            this very map (``scripts/learn_traffic.py``; on a map without one the agent
            plans as with 0). 0 = off.
        shrink: how strongly a rarely observed cell of the prior is pulled towards the
            map's mean: pseudo-cm driven at the mean pace.
    """

    weight: float = 0.5
    shrink: float = 100.0

    def __post_init__(self) -> None:
        _check_non_negative(type(self).__name__, weight=self.weight, shrink=self.shrink)


@dataclass(frozen=True)
class DPFPlusParams(DPFParams):
    """:class:`DPFParams` with ``dpf_plus``'s departures (docs/tuning_dpf_plus.md).

    Attributes:
        replan: as in :class:`DPFParams`; off here (departure: no replanning).
        local_controller: ``"orca"`` (the shared tracker's command as the preferred
            velocity of the ORCA layer, :class:`~dpf_gym.agents.orca_agent.ORCALocalLayer`,
            instead of the safety filter; needs ``dpf_gym[baselines]``), ``"tracker"`` (the
            shared pure-pursuit tracker and the safety filter, without forces) or
            ``"potential_field"`` (the paper's controller).
        orca: the ORCA layer (:class:`~dpf_gym.agents.orca_agent.ORCALayerParams`; here a
            5 s horizon against the bodies, 0.75 s against the walls while no body is near).
        taut_passes: passes of :func:`~dpf_gym.planning.smoothing.taut_path` applied to every
            candidate before the path-net, the routes and eq. 6 are built on them (0 = off).
        switch_cost: what a switch compares, the rest of the current route against every
            alternative joined from where the robot stands: ``"time"`` (length plus the
            predicted wait, :func:`~dpf_gym.planning.obstacles.wait_to_clear` over
            ``block_horizon_cm`` ahead, times the cruising speed; the connections by length
            alone) or ``"eq6"`` (the paper's). The selection at reset is eq. 6 under both.
        wait_horizon_s: with ``switch_cost="time"``: how far ahead in time the bodies'
            constant-velocity prediction is looked at; it bounds the predicted wait.
        join_range_cm: longest direct join from the robot to another candidate when
            switching (0 = ``paths.max_link_cm``).
        block_predict_s: the prediction cap of the blocking test alone, the test that starts
            a re-evaluation of the routes (none: ``predict_s``).
        yielding: waiting before a crossing (:class:`YieldParams`).
        traffic: the traffic prior in the route costs (:class:`TrafficParams`).
    """

    replan: bool = False
    local_controller: Literal["potential_field", "tracker", "orca"] = "orca"
    orca: ORCALayerParams = ORCALayerParams(time_horizon_s=5.0, static_time_horizon_clear_s=0.75)
    taut_passes: int = 4
    switch_cost: Literal["eq6", "time"] = "time"
    wait_horizon_s: float = 15.0
    join_range_cm: float = 150.0
    block_predict_s: float | None = 1.0
    yielding: YieldParams = YieldParams()
    traffic: TrafficParams = TrafficParams()

    def __post_init__(self) -> None:
        super().__post_init__()
        owner = type(self).__name__
        check_group(owner, "orca", self.orca, ORCALayerParams)
        check_group(owner, "yielding", self.yielding, YieldParams)
        check_group(owner, "traffic", self.traffic, TrafficParams)
        if self.local_controller not in ("potential_field", "tracker", "orca"):
            raise ValueError(
                f"{owner}.local_controller={self.local_controller!r} must be "
                "'potential_field' (the paper's), 'tracker' (the shared pure pursuit) or "
                "'orca' (the tracker's command through the ORCA layer)"
            )
        if self.switch_cost not in ("eq6", "time"):
            raise ValueError(
                f"{owner}.switch_cost={self.switch_cost!r} must be 'eq6' (the paper's cost) "
                "or 'time' (remaining length plus the predicted wait at cruising speed)"
            )
        if not isinstance(self.taut_passes, int) or self.taut_passes < 0:
            raise ValueError(f"{owner}.taut_passes={self.taut_passes!r} must be an int >= 0")
        cap = self.block_predict_s
        if cap is not None and not (isinstance(cap, (int, float)) and cap >= 0):
            raise ValueError(
                f"{owner}.block_predict_s={cap!r} must be >= 0 (s), or none for predict_s"
            )
        _check_positive(owner, wait_horizon_s=self.wait_horizon_s)
        _check_non_negative(owner, join_range_cm=self.join_range_cm)
