"""Parameters of Dynamic D-PF, the paper's method (:class:`DPFParams`), in two nested groups.

A spec reaches a nested field by a dotted key: ``dpf:paths.n_alternatives=3``,
``dpf:local.lookahead_cm=20`` (:func:`dpf_gym.agents.base.build_params`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from dpf_gym.agents.astar_agent import _check_non_negative, _check_positive
from dpf_gym.agents.safety import SafetyParams, check_safety_params

__all__ = ["CandidateParams", "DPFParams", "LocalParams", "check_group"]


def check_group(owner: str, name: str, value: object, cls: type) -> None:
    """Refuse, by name, a nested group that is not a ``cls`` (say, a number given for it)."""
    if not isinstance(value, cls):
        fields = ", ".join(f"{name}.{f.name}" for f in dataclasses.fields(cls))
        raise ValueError(
            f"{owner}.{name}={value!r} must be a {cls.__name__}; set its fields by dotted "
            f"keys ({fields})"
        )


@dataclass(frozen=True)
class CandidateParams:
    """Path generation (step 1 of the module docstring of :mod:`dpf_gym.agents.dpf`).

    Attributes:
        n_alternatives: alternatives generated besides the shortest path (K).
        max_stretch: bound on an alternative's length over the shortest's.
        max_overlap: bound on the overlap of any two candidates (fraction of length).
        tube_cm: distance within which two paths count as overlapping.
        via_spacing_cm: spacing of the via-node lattice.
        link_spacing_cm: spacing of path-net link start points along each path.
        max_link_cm: longest path-net link (and longest direct join when switching, unless
            ``dpf_plus``'s ``join_range_cm`` is set).
    """

    n_alternatives: int = 5
    max_stretch: float = 1.3
    max_overlap: float = 0.5
    tube_cm: float = 10.0
    via_spacing_cm: float = 15.0
    link_spacing_cm: float = 20.0
    max_link_cm: float = 60.0

    def __post_init__(self) -> None:
        owner = type(self).__name__
        if not isinstance(self.n_alternatives, int) or self.n_alternatives < 0:
            raise ValueError(f"{owner}.n_alternatives={self.n_alternatives!r} must be an int >= 0")
        if not (isinstance(self.max_stretch, (int, float)) and self.max_stretch >= 1.0):
            raise ValueError(f"{owner}.max_stretch={self.max_stretch!r} must be >= 1")
        if not (isinstance(self.max_overlap, (int, float)) and 0.0 <= self.max_overlap <= 1.0):
            raise ValueError(f"{owner}.max_overlap={self.max_overlap!r} must be in [0, 1]")
        _check_positive(
            owner,
            tube_cm=self.tube_cm,
            via_spacing_cm=self.via_spacing_cm,
            link_spacing_cm=self.link_spacing_cm,
            max_link_cm=self.max_link_cm,
        )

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


@dataclass(frozen=True)
class LocalParams:
    """The local controller: the shared tracker's look-ahead and speed, and the potential
    field's own gains (step 3 of :mod:`dpf_gym.agents.dpf`).

    Attributes:
        lookahead_cm: tracker look-ahead along the path.
        speed_fraction: cruising speed as a fraction of the env's maximum speed.
        k_attr_per_cm: attraction gain toward the look-ahead point (1/cm).
        static_d0_cm: influence distance of static blocks in the local controller.
        command_smoothing: weight of the previous command in a first-order filter of the
            potential field's output (0 = off). Near a block's corner the repulsion's
            direction turns within a cell or two and the raw command zig-zags; the filter
            (a time constant of about ``dt * b / (1 - b)``, 0.1 s at the default) damps it.
            It is off while a moving body is tracked: there, a lagging command costs
            collisions (measured: 54/60 successes at 0.5 against 58/60 unfiltered on
            Dynamic600x600 train seeds 0-59), so evasive moves are never delayed.
    """

    lookahead_cm: float = 12.0
    speed_fraction: float = 1.0
    k_attr_per_cm: float = 0.1
    static_d0_cm: float = 4.0
    command_smoothing: float = 0.5

    def __post_init__(self) -> None:
        owner = type(self).__name__
        if not 0 < self.speed_fraction <= 1:
            raise ValueError(f"{owner}.speed_fraction={self.speed_fraction!r} must be in (0, 1]")
        if not 0 <= self.command_smoothing < 1:
            raise ValueError(
                f"{owner}.command_smoothing={self.command_smoothing!r} must be in [0, 1)"
            )
        _check_positive(
            owner,
            lookahead_cm=self.lookahead_cm,
            k_attr_per_cm=self.k_attr_per_cm,
            static_d0_cm=self.static_d0_cm,
        )


@dataclass(frozen=True)
class DPFParams(SafetyParams):
    """Parameters of Dynamic D-PF (defaults tuned on train-split seeds; units in the names).

    Attributes:
        margin_cm: extra inflation of the static map beyond the robot radius.
        paths: path generation and the path-net (:class:`CandidateParams`).
        k_rep_cm2: repulsion gain (cm^2) of the potential in eq. 6 and of the local field.
        d0_cm: influence distance of moving bodies (surface clearance).
        static_d0_cm: influence distance of static blocks in eq. 6's ``f_obs``.
        rho_min_cm: clearance floor of the static potential.
        moving_rho_min_cm: clearance floor of the moving bodies' potential (caps the cost
            of a stretch a body blocks).
        predict_s: cap of the constant-velocity prediction of perceived bodies (s).
        local: the local controller (:class:`LocalParams`).
        block_horizon_cm: path length ahead checked for blocking bodies.
        block_margin_cm: clearance to a body's predicted disc that still counts as blocking.
        switch_hysteresis_cm: how much cheaper an alternative must be to switch.
        reevaluate_s: least time between two cost re-evaluations while blocked (s).
        replan_after_s: blocked this long without a better alternative: replan (s).
        switching: switch to another candidate when a body blocks the path (the paper's
            mechanism; False for its ablation).
        replan: replan around the perceived bodies when every alternative stays blocked
            (False for its ablation).
        safety_filter: the shared velocity safety filter (on here; see
            :class:`~dpf_gym.agents.safety.SafetyParams` for its horizon and margin).

    The robot's speed and control period come from ``info["robot"]``, not from here.
    """

    margin_cm: float = 2.0
    paths: CandidateParams = CandidateParams()
    k_rep_cm2: float = 50.0
    d0_cm: float = 30.0
    static_d0_cm: float = 10.0
    rho_min_cm: float = 3.0
    moving_rho_min_cm: float = 0.5
    predict_s: float = 2.0
    local: LocalParams = LocalParams()
    block_horizon_cm: float = 120.0
    block_margin_cm: float = 4.0
    switch_hysteresis_cm: float = 20.0
    reevaluate_s: float = 0.5
    replan_after_s: float = 4.0
    switching: bool = True
    replan: bool = True
    safety_filter: bool = True

    def __post_init__(self) -> None:
        owner = type(self).__name__
        check_safety_params(self)
        check_group(owner, "paths", self.paths, CandidateParams)
        check_group(owner, "local", self.local, LocalParams)
        for name in ("switching", "replan"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{owner}.{name}={getattr(self, name)!r} must be true or false")
        _check_positive(
            owner,
            d0_cm=self.d0_cm,
            static_d0_cm=self.static_d0_cm,
            rho_min_cm=self.rho_min_cm,
            moving_rho_min_cm=self.moving_rho_min_cm,
            block_horizon_cm=self.block_horizon_cm,
        )
        _check_non_negative(
            owner,
            margin_cm=self.margin_cm,
            k_rep_cm2=self.k_rep_cm2,
            block_margin_cm=self.block_margin_cm,
            predict_s=self.predict_s,
            switch_hysteresis_cm=self.switch_hysteresis_cm,
            reevaluate_s=self.reevaluate_s,
            replan_after_s=self.replan_after_s,
        )
