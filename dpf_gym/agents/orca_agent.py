"""ORCA agent: global A* plan, ORCA velocities against perceived bodies and static blocks.

J. van den Berg, S. J. Guy, M. Lin and D. Manocha, "Reciprocal n-Body Collision Avoidance",
Robotics Research (ISRR 2009), Springer STAR 70, 2011, pp. 3-19.

Planning is the A* agent's (:func:`~dpf_gym.agents.astar_agent.plan_on_grid` on the static
map inflated by the robot radius plus ``margin_cm``, shortcut). Each control step the shared
:class:`~dpf_gym.agents.tracking.PathTracker` gives the preferred velocity (toward its
look-ahead point, ramping down at the goal), and ORCA turns it into the velocity nearest to
it that keeps the robot off

* every perceived body for ``time_horizon_s`` (constant velocity: the tracker's estimate);
* the static blocks for ``static_time_horizon_s``: the outline of the occupancy grid of the
  map prior (:func:`dpf_gym.planning.rectangles.outline_segments`, the map's edge
  included), as RVO2 line obstacles; only segments within ``neighbor_range_cm``.

The implementation is not ours: navground's ``ORCABehavior`` (``pip install
dpf_gym[baselines]``, i.e. ``navground``), which wraps the authors' RVO2 library and is
usable on its own, one call per step with the neighbours and segments as plain data. It was
chosen over ``pyrvo`` (RVO2 bindings) because it needs no simulator to be stepped (pyrvo's
simulator moves every agent and its ``clear_agents()`` leaves stale agents in the k-d tree,
so it needs a pool of parked agents), and it depends only on numpy and PyYAML where pyrvo
pulls in the ``ir-sim`` simulator with shapely, imageio and loguru.

Departures from the paper, all forced by the benchmark:

* **The bodies do not reciprocate.** They are kinematic and ignore the robot, so the robot
  takes all of the avoidance (the paper's responsibility 1 instead of 1/2). RVO2 hard-codes
  1/2: the ORCA half-plane of a neighbour passes through ``v_A + u / 2``. Reporting the body's
  velocity as ``2 v_B - v_A`` with half the time horizon and half the step gives exactly the
  half-plane through ``v_A + u`` for the true velocities and the full horizon (the velocity
  obstacle scales: ``2 w`` lies in ``VO_tau`` iff ``w`` lies in ``VO_2tau``, and
  ``u(2 w; VO_tau) = 2 u(w; VO_2tau)``; the same holds for the overlap case with the step).
  So the library's horizon is ``time_horizon_s / 2`` and its step ``control_dt / 2``.
* The robot's disc is inflated by ``margin_cm`` and each body's by ``body_margin_cm``:
  ORCA is collision-free only in continuous time with exact velocities, and the tracker's
  velocity estimates and the 10 Hz control period are neither.
* **Symmetry breaking.** Against a body coming head-on along the path, ORCA's nearest
  permitted velocity is to back away in front of it (the half-plane's normal points back
  along the path), so the robot retreats until the stuck rule ends the episode. RVO2's own
  examples perturb the preferred velocity at random for this; here, deterministically,
  when ORCA's velocity points backwards from the preferred one, ORCA is also asked with the
  preferred velocity turned by ``sidestep_deg`` to either side, and the answer that makes
  the most progress along the preferred direction is sent (``sidestep_deg=0``: pure ORCA).
  Close to the body the half-plane faces straight back along the path, and the retreat and
  a sidestep's retreat-and-slide then make exactly the same progress, so the retreat is
  kept. (A tie tolerance between the answers was measured and not adopted:
  docs/notes/orca_sidestep_tolerance.md.)
  ``sidestep_keep_side`` (on, ``inf``, by default) keeps the side of
  the previous step's answer while ORCA keeps backing away: choosing afresh, the robot
  swapped sides every two or three steps while a body crossed in front of it. On 1200 tune
  seeds per map it gained this agent 11 episodes of 2400 (300x150 1144 against 1137, 600x600
  1178 against 1174; smoothness 3.93 against 4.48 rad/m on 300x150) and ``dpf_plus`` 2
  (docs/tuning_dpf_plus.md).
* **Infeasible programs.** When no velocity keeps every perceived body off for the horizon
  (ORCA's linear program has no solution; seen as an answer that violates one of its own
  half-planes), RVO2 answers the velocity of least penetration, which does not depend on
  the preferred one (logged on 300x150 tune seed 1,000,135: squeezed between two bodies and
  a pillar, the preferred velocity and both sidesteps got the same answer). Bodies here do
  not reciprocate and mostly pass, so the program is solved again over
  ``fallback_horizon_fraction`` of the horizon, where it has room and the preferred
  velocity counts again (``1``: RVO2's answer). The static blocks keep their own horizon.
  On the tune split it turned collisions into successes for both agents
  (docs/tuning_dpf_plus.md); it does not stop a robot backing away in front of a body once the program is
  feasible again (that seed drives as long with it as without).
* A global A* path supplies the preferred velocity (the paper's agents head straight for
  their goals). With ``replan="on_block"`` (the A* agent's shared replanning,
  :class:`~dpf_gym.agents.astar_agent.SearchAgent`) a perceived body that blocks the path
  ahead is stamped into the grid and A* searches again, so a body that fills a corridor
  does not stall the robot; ``replan="never"`` (the default: on the tune split replanning
  led the robot into gaps between a body and a wall, 80% success against 100%) is ORCA on
  the first plan alone.
"""

from __future__ import annotations

import hashlib
import importlib
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numba import njit

from dpf_gym.agents.astar_agent import (
    SearchAgent,
    SearchParams,
    _check_non_negative,
    _check_positive,
)
from dpf_gym.agents.base import AgentParams
from dpf_gym.planning.rectangles import outline_segments

__all__ = ["ORCAAgent", "ORCAParams", "ORCALayerParams", "ORCALocalLayer", "BASELINES_HINT"]

#: how to install what the agent needs
BASELINES_HINT = "pip install dpf_gym[baselines]  (or: pip install navground)"


def navground_core() -> Any:
    """``navground.core``, or ImportError naming the extra."""
    try:
        return importlib.import_module("navground.core")
    except ImportError as error:
        raise ImportError(
            f"the 'orca' agent needs navground's ORCA behaviour, which is not installed "
            f"({error}); install the baselines extra: {BASELINES_HINT}"
        ) from error


#: the fields of the ORCA local layer, shared by :class:`ORCALayerParams` and :class:`ORCAParams`
LAYER_FIELDS: tuple[str, ...] = (
    "margin_cm",
    "time_horizon_s",
    "static_time_horizon_s",
    "static_time_horizon_clear_s",
    "clear_distance_cm",
    "body_margin_cm",
    "neighbor_range_cm",
    "sidestep_deg",
    "fallback_horizon_fraction",
    "sidestep_keep_side",
)


@dataclass(frozen=True)
class ORCALayerParams:
    """Parameters of the ORCA local layer (:class:`ORCALocalLayer`), the ``orca`` agent's
    defaults (tuned on the tune split, see :class:`ORCAParams`). ``dpf_plus`` nests one as
    ``orca`` (``dpf_plus:orca.time_horizon_s=4``).

    Attributes:
        margin_cm: inflation of the robot's disc for ORCA (cm).
        time_horizon_s: ORCA's horizon against the perceived bodies (s).
        static_time_horizon_s: ORCA's horizon against the static blocks (s).
        static_time_horizon_clear_s: ORCA's horizon against the static blocks on steps
            on which no perceived body's surface is within ``clear_distance_cm`` of the
            robot's centre (s; 0: off, ``static_time_horizon_s`` on every step).
        clear_distance_cm: see ``static_time_horizon_clear_s`` (cm).
        body_margin_cm: clearance added to each perceived body's radius (cm).
        neighbor_range_cm: static segments and bodies farther than this are ignored (cm).
        sidestep_deg: when ORCA's velocity points backwards from the preferred one, also
            try the preferred velocity turned by this angle to either side (0: off).
        fallback_horizon_fraction: when no velocity keeps every perceived body off for
            ``time_horizon_s`` (ORCA's linear program is infeasible: its answer violates
            one of its own half-planes), solve again with the bodies' horizon times this
            fraction (1: off, RVO2's least-penetration answer is kept).
        sidestep_keep_side: over consecutive steps on which ORCA backs away, keep the side
            (left or right of the preferred velocity) of the previous step's answer while
            an answer on that side makes at least the best progress less this fraction of
            the preferred speed (0: off, every step chooses afresh; ``inf``: always keep
            it while an answer moves to that side). The side is forgotten on the first
            step on which ORCA does not back away.
    """

    margin_cm: float = 2.0
    time_horizon_s: float = 8.0
    static_time_horizon_s: float = 1.0
    static_time_horizon_clear_s: float = 0.0
    clear_distance_cm: float = 40.0
    body_margin_cm: float = 2.0
    neighbor_range_cm: float = 150.0
    sidestep_deg: float = 60.0
    fallback_horizon_fraction: float = 0.015625
    sidestep_keep_side: float = math.inf

    def __post_init__(self) -> None:
        check_layer_params(type(self).__name__, self)


def check_layer_params(owner: str, params: Any) -> None:
    """Refuse, by name, an ORCA layer field out of its range (``params``: an
    :class:`ORCALayerParams` or an :class:`ORCAParams`)."""
    _check_positive(
        owner,
        time_horizon_s=params.time_horizon_s,
        static_time_horizon_s=params.static_time_horizon_s,
        neighbor_range_cm=params.neighbor_range_cm,
    )
    _check_non_negative(
        owner,
        margin_cm=params.margin_cm,
        body_margin_cm=params.body_margin_cm,
        static_time_horizon_clear_s=params.static_time_horizon_clear_s,
        clear_distance_cm=params.clear_distance_cm,
    )
    if not (isinstance(params.sidestep_deg, (int, float)) and 0 <= params.sidestep_deg < 180):
        raise ValueError(f"{owner}.sidestep_deg={params.sidestep_deg!r} must be in [0, 180)")
    fraction = params.fallback_horizon_fraction
    if not (isinstance(fraction, (int, float)) and 0 < fraction <= 1):
        raise ValueError(
            f"{owner}.fallback_horizon_fraction={fraction!r} must be in (0, 1] "
            "(1 turns the fallback off)"
        )
    keep = params.sidestep_keep_side
    if not (isinstance(keep, (int, float)) and keep >= 0 and not math.isnan(keep)):
        raise ValueError(
            f"{owner}.sidestep_keep_side={keep!r} must be >= 0 (a fraction of the "
            "preferred speed; 0: off, inf: always keep the side)"
        )


@dataclass(frozen=True)
class ORCAParams(SearchParams):
    """Parameters of the ORCA agent: the A* agent's (:class:`SearchParams`: plan margin,
    tracker, ``replan`` around perceived bodies, the traffic prior's weight in the A* plan)
    plus the ORCA layer's (:class:`ORCALayerParams`, whose attributes these fields are;
    ``margin_cm`` inflates both the plan and the robot's disc for ORCA). ``traffic_weight``
    is 4 here (the A* agent's is 0): the traffic prior that ``dpf_plus`` uses, offered to
    ``orca`` and chosen by the rule every default is chosen by (docs/tuning_baselines.md).
    On 2000 tune seeds of Dynamic300x150 it solves 1962 against 1915, 13% faster; the prior
    exists only for the maps it was learnt on, so elsewhere the plan is A*'s.

    ORCA is the local layer, so the shared safety filter stays off (``safety_filter`` must
    be false).

    Defaults tuned on the tune split (``scripts/tune_baselines.py``, docs/tuning_baselines.md:
    ``replan``, ``time_horizon_s`` and ``body_margin_cm`` re-swept on 400 tune seeds per
    dynamic map after every layer change; ``body_margin_cm`` and
    ``fallback_horizon_fraction`` on 400 tune seeds per map for this agent and
    ``dpf_plus``'s layer alike; ``sidestep_keep_side`` on 1200 tune seeds per map for both;
    docs/tuning_dpf_plus.md).
    """

    # the layer's fields, flat (orca:time_horizon_s=...), with the layer's own defaults
    time_horizon_s: float = ORCALayerParams.time_horizon_s
    static_time_horizon_s: float = ORCALayerParams.static_time_horizon_s
    static_time_horizon_clear_s: float = ORCALayerParams.static_time_horizon_clear_s
    clear_distance_cm: float = ORCALayerParams.clear_distance_cm
    body_margin_cm: float = ORCALayerParams.body_margin_cm
    neighbor_range_cm: float = ORCALayerParams.neighbor_range_cm
    sidestep_deg: float = ORCALayerParams.sidestep_deg
    fallback_horizon_fraction: float = ORCALayerParams.fallback_horizon_fraction
    sidestep_keep_side: float = ORCALayerParams.sidestep_keep_side
    traffic_weight: float = 4.0

    def __post_init__(self) -> None:
        super().__post_init__()
        owner = type(self).__name__
        if self.safety_filter:
            raise ValueError(
                f"{owner}.safety_filter=True is not allowed: ORCA is the agent's local layer "
                "(use astar:safety_filter=true for A* with the shared filter)"
            )
        check_layer_params(owner, self)

    def layer(self) -> ORCALayerParams:
        """The ORCA layer's fields of these parameters."""
        return ORCALayerParams(**{name: getattr(self, name) for name in LAYER_FIELDS})


def _segment_distances(segments: np.ndarray, point: Any) -> np.ndarray:
    """Distances (cm) from ``point`` to each segment ``(x0, y0, x1, y1)`` of ``segments``."""
    index = np.arange(len(segments))
    return _distances_kernel(segments, index, float(point[0]), float(point[1]))


@njit(cache=True, nogil=True)
def _distances_kernel(segments: np.ndarray, index: np.ndarray, x: float, y: float) -> np.ndarray:
    out = np.empty(index.shape[0])
    for n in range(index.shape[0]):
        i = index[n]
        ax = segments[i, 0]
        ay = segments[i, 1]
        abx = segments[i, 2] - ax
        aby = segments[i, 3] - ay
        t = ((x - ax) * abx + (y - ay) * aby) / max(abx * abx + aby * aby, 1e-12)
        t = min(max(t, 0.0), 1.0)
        out[n] = math.hypot(ax + t * abx - x, ay + t * aby - y)
    return out


@njit(cache=True, nogil=True)
def _near_kernel(segments: np.ndarray, candidates: np.ndarray, x: float, y: float, reach: float):
    """The candidates within ``reach`` of ``(x, y)`` and how far the point can move before
    one of the candidates crosses ``reach`` (the smallest ``|distance - reach|``)."""
    distances = _distances_kernel(segments, candidates, x, y)
    near = candidates[distances < reach]
    slack = np.inf
    for d in distances:
        slack = min(slack, abs(d - reach))
    return near, slack


#: per process: occupancy digest and geometry -> outline segments (a fixed map's outline is
#: the same every episode; it costs tens of ms on a 600 x 600 grid). A few maps are kept.
_OUTLINES: dict[tuple, np.ndarray] = {}
_OUTLINES_SIZE = 4


def _map_outline(map_prior: dict[str, Any]) -> np.ndarray:
    """:func:`outline_segments` of the prior's occupancy, cached per map (read-only array)."""
    occupancy = np.asarray(map_prior["occupancy"], dtype=bool)
    resolution = float(map_prior["resolution_cm"])
    origin = np.asarray(map_prior["origin_cm"], dtype=np.float64)
    key = (
        hashlib.blake2b(np.packbits(occupancy).tobytes(), digest_size=16).digest(),
        occupancy.shape,
        resolution,
        tuple(origin.tolist()),
    )
    segments = _OUTLINES.get(key)
    if segments is None:
        segments = outline_segments(occupancy, resolution, origin)
        segments.setflags(write=False)
        if len(_OUTLINES) >= _OUTLINES_SIZE:
            _OUTLINES.pop(next(iter(_OUTLINES)))
        _OUTLINES[key] = segments
    return segments


class ORCALocalLayer:
    """navground's ORCA as a local layer: a preferred velocity in, a collision-avoiding one
    out, against the perceived bodies (non-reciprocating, see the module docstring) and the
    outline of the prior's blocks. The ``orca`` agent uses it on A*'s plan; D-PF uses it with
    ``local_controller="orca"`` (``dpf_plus``).

    Args:
        map_prior: ``info["map_prior"]`` (its occupancy gives the static line obstacles).
        robot: ``info["robot"]`` as :class:`~dpf_gym.agents.base.RobotFacts`.
        params: the layer's :class:`ORCALayerParams` (``margin_cm`` inflates the robot).
        n_tracked: rows of the observation's tracked-body arrays.
    """

    def __init__(
        self, map_prior: dict[str, Any], robot: Any, params: ORCALayerParams, n_tracked: int
    ) -> None:
        core = self._core = navground_core()
        self._segments = _map_outline(map_prior)
        self.params = params
        self.robot = robot
        speed = robot.max_speed_cm_s
        kinematics = core.kinematics.OmnidirectionalKinematics(speed, 2.0 * np.pi)
        behavior = core.behaviors.ORCABehavior(kinematics, robot.radius_cm + params.margin_cm)
        behavior.optimal_speed = speed
        behavior.horizon = params.neighbor_range_cm
        behavior.max_number_of_neighbors = n_tracked + 1
        # half horizon: the non-reciprocating transform of the module docstring
        behavior.time_horizon = params.time_horizon_s / 2.0
        behavior.static_time_horizon = params.static_time_horizon_s
        behavior.orientation = 0.0
        self._behavior = behavior
        # each navground property access costs several microseconds: the environment state
        # (the same object for the behaviour's lifetime) is fetched once
        self._state = behavior.environment_state
        self._dt = robot.control_dt_s / 2.0
        #: the wall horizon navground holds now (``static_time_horizon_clear_s``)
        self._static_horizon = params.static_time_horizon_s
        self._segments_near: tuple[int, ...] = ()
        self._anchor: tuple[float, float] | None = None
        self._near_at: tuple[float, float] | None = None
        self._near_slack = 0.0
        self._candidates = np.arange(len(self._segments))
        #: steps on which ORCA backed away and a sidestep was tried
        self.sidesteps = 0
        #: steps on which ORCA's program was infeasible and the shorter horizon was used
        self.fallbacks = 0
        #: the side (+1 left of the preferred velocity, -1 right, 0 none) kept under
        #: ``sidestep_keep_side`` while ORCA keeps backing away
        self._kept_side = 0.0

    #: slack (cm) of the candidate segments around their anchor point (see _static_obstacles)
    _CANDIDATE_SLACK_CM = 20.0

    def _static_obstacles(self, position: np.ndarray) -> None:
        # exact distances only to the candidates: the segments within range + slack of an
        # anchor point, renewed once the robot is more than the slack away from it. By the
        # triangle inequality no other segment can be within range, so the set is the one a
        # test of every segment gives (tested), at a fraction of the cost on a large map.
        reach = self.params.neighbor_range_cm
        anchor = self._anchor
        x, y = float(position[0]), float(position[1])
        if anchor is None or math.hypot(x - anchor[0], y - anchor[1]) > self._CANDIDATE_SLACK_CM:
            self._anchor = (x, y)
            self._candidates = np.flatnonzero(
                _segment_distances(self._segments, self._anchor) < reach + self._CANDIDATE_SLACK_CM
            ).astype(np.int64)
            self._near_at = None  # a new candidate set: compute the near set afresh
        # the near set changes only when some segment crosses the range: each distance
        # moves by at most the robot's displacement, so while the robot is closer to where
        # the set was last computed than every candidate's distance is to the range, the
        # set is the same (exactly; tested) and nothing needs computing
        near_at = self._near_at
        if near_at is not None and math.hypot(x - near_at[0], y - near_at[1]) < self._near_slack:
            return
        near, slack = _near_kernel(self._segments, self._candidates, x, y, reach)
        self._near_at = (x, y)
        self._near_slack = slack
        key = tuple(near.tolist())
        if key != self._segments_near:  # rebuild the list only when it changes
            core = self._core
            self._state.line_obstacles = [
                core.LineSegment(self._segments[i, :2], self._segments[i, 2:]) for i in near
            ]
            self._segments_near = key

    def command(self, observation: dict[str, np.ndarray], preferred: np.ndarray) -> np.ndarray:
        """The ORCA velocity (cm/s) for a preferred velocity (cm/s)."""
        params = self.params
        core = self._core
        # the observation's float32 arrays as they are: navground computes in float32, and
        # float32 -> Python float (below) is exact, so a float64 copy would change nothing
        position = observation["position"]
        velocity = observation["velocity"]
        self._static_obstacles(position)
        behavior = self._behavior
        behavior.position = position
        behavior.velocity = velocity
        # the orientation stays the 0 set at construction (an omnidirectional robot: nothing
        # turns it, and ORCA's velocity computation does not read it), so it is not set
        # again: each navground property write costs several microseconds
        # plain Python floats over the few tracked rows: a handful of numpy operations on
        # 8-row arrays cost more than the arithmetic (the same float64 arithmetic: the
        # float32 observation values convert exactly)
        px, py = position.tolist()
        vx, vy = velocity.tolist()
        margin = params.body_margin_cm
        relative_positions = observation["obstacles_rel_pos"].tolist()
        velocities = observation["obstacles_vel"].tolist()
        radii = observation["obstacles_radius"].tolist()
        mask = observation["obstacles_mask"].tolist()
        seen_rows = [k for k, seen in enumerate(mask) if seen > 0.5]
        neighbors = []
        for k in seen_rows:
            rx, ry = relative_positions[k]
            bx, by = velocities[k]
            neighbors.append(
                core.Neighbor(
                    (px + rx, py + ry), radii[k] + margin, (2.0 * bx - vx, 2.0 * by - vy), k + 1
                )
            )
        self._state.neighbors = neighbors
        if params.static_time_horizon_clear_s > 0.0:
            # a perceived body surface within the distance of the robot's centre; tested only
            # with the option on, so the default step pays nothing for it
            near = any(
                math.hypot(*relative_positions[k]) - radii[k] < params.clear_distance_cm
                for k in seen_rows
            )
            wanted = params.static_time_horizon_s if near else params.static_time_horizon_clear_s
            if wanted != self._static_horizon:  # one navground write, only on a change
                behavior.static_time_horizon = wanted
                self._static_horizon = wanted
        if not neighbors:
            self._kept_side = 0.0
            return self._orca(preferred)
        chosen = self._orca(preferred)
        fraction = params.fallback_horizon_fraction
        # an answer equal to the preferred velocity satisfies every half-plane (RVO2 keeps
        # the preferred velocity exactly when it is permitted): skip the test on those steps.
        # navground computes in float32, so a kept preferred velocity comes back rounded to
        # float32 (compared in float64, the two were equal on 1% of the steps, rounded on 68%)
        x32, y32 = preferred.astype(np.float32).tolist()
        unchanged = chosen[0] == x32 and chosen[1] == y32
        if fraction < 1.0 and not unchanged and self._infeasible(chosen):
            # no velocity keeps every body off for the horizon: RVO2 then answers the
            # least-penetration velocity, whatever the preferred one (squeezed between two
            # bodies and a wall, it flees along a body's track). Over a shorter horizon
            # the program has room again, and the preferred velocity counts.
            self.fallbacks += 1
            horizon = behavior.time_horizon
            behavior.time_horizon = horizon * fraction
            try:
                return self._sidestep(self._orca(preferred), preferred)
            finally:
                behavior.time_horizon = horizon
        return self._sidestep(chosen, preferred)

    def _sidestep(self, chosen: np.ndarray, preferred: np.ndarray) -> np.ndarray:
        """The symmetry breaking of the module docstring (``sidestep_deg``,
        ``sidestep_keep_side``)."""
        params = self.params
        cx, cy = chosen.tolist()
        if params.sidestep_deg > 0 and cx * float(preferred[0]) + cy * float(preferred[1]) < 0.0:
            # ORCA backs away from a body in its way: try the preferred velocity turned to
            # either side and keep the result that makes the most progress along the plan
            answers = [chosen]
            for sign in (-1.0, 1.0):
                angle = np.radians(sign * params.sidestep_deg)
                rotation = np.array(
                    [[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]
                )
                answers.append(self._orca(rotation @ preferred))
            self.sidesteps += 1
            progress = [float(answer @ preferred) for answer in answers]
            best = 0
            for k in (1, 2):
                if progress[k] > progress[best] + 1e-9:
                    best = k
            if params.sidestep_keep_side > 0.0:
                best = self._keep_side(answers, progress, best, preferred)
            return answers[best]
        self._kept_side = 0.0
        return chosen

    def _keep_side(
        self, answers: list[np.ndarray], progress: list[float], best: int, preferred: np.ndarray
    ) -> int:
        """``sidestep_keep_side``: the answer to send, given the most progressing one
        (``best``). While the robot keeps backing away, the side of the previous step's
        answer is kept if an answer on that side makes nearly as much progress: choosing
        afresh, the robot swapped sides every two or three steps while a body crossed in
        front of it, because each answer changes the robot's velocity and so the next
        step's half-plane (300x150 tune seed 1,000,067: 27 of its 44 rad of turning)."""
        lateral = [float(preferred[0] * a[1] - preferred[1] * a[0]) for a in answers]
        kept = self._kept_side
        if kept != 0.0:
            same = [
                k
                for k in range(len(answers))
                if lateral[k] * kept > 1e-6 and math.hypot(*answers[k]) > 1e-6
            ]
            if same:
                candidate = max(same, key=lambda k: progress[k])
                slack = self.params.sidestep_keep_side * float(preferred @ preferred)
                if progress[candidate] >= progress[best] - slack:
                    best = candidate
        if abs(lateral[best]) > 1e-6:
            self._kept_side = 1.0 if lateral[best] > 0 else -1.0
        return best

    def _infeasible(self, velocity: np.ndarray) -> bool:
        """Whether ``velocity`` (ORCA's last answer) violates one of ORCA's half-planes by
        more than 1e-3 cm/s, i.e. the last linear program had no solution (RVO2 keeps the
        permitted side of each line on the left of its direction)."""
        vx, vy = float(velocity[0]), float(velocity[1])
        for line in self._behavior.lines:
            dx, dy = line.direction.tolist()
            px, py = line.point.tolist()
            if dx * (py - vy) - dy * (px - vx) > 1e-3:
                return True
        return False

    def _orca(self, preferred: np.ndarray) -> np.ndarray:
        """navground's ORCA velocity (cm/s) for a preferred velocity (cm/s).

        ``desired_velocity_towards_velocity`` is the ORCA computation that ``compute_cmd``
        reaches for a velocity target, called directly: one binding call instead of four
        (the target's construction and assignment, the command, its velocity). It skips the
        target's split into direction and speed and the kinematics' speed clamp, which
        differ from it only by float32 rounding (navground computes in float32; ORCA's
        answer already lies within the maximum speed), and costs about half the time."""
        return np.asarray(
            self._behavior.desired_velocity_towards_velocity(preferred, self._dt),
            dtype=np.float64,
        )


class ORCAAgent(SearchAgent):
    """Global A* plus navground's ORCA against perceived bodies and the static outline."""

    name: ClassVar[str] = "orca"
    method: ClassVar[str] = "astar"
    Params: ClassVar[type[AgentParams]] = ORCAParams

    def __init__(self, observation_space: Any, action_space: Any, **params: Any) -> None:
        navground_core()  # fail at construction, naming the extra
        super().__init__(observation_space, action_space, **params)

    def _reset(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        super()._reset(observation, info)  # the A* plan, the tracker, the replanning state
        with self.offline():
            self._layer = ORCALocalLayer(
                info["map_prior"],
                self.robot,
                self.params.layer(),
                len(observation["obstacles_mask"]),
            )

    def _predict(self, observation: dict[str, np.ndarray], deterministic: bool) -> np.ndarray:
        position = np.asarray(observation["position"], dtype=np.float64)
        speed = self.robot.max_speed_cm_s
        if self._route is not None:  # replan="on_block": the A* agent's replanning
            self._steps_since_replan += 1
            if self._blocked(observation):
                self._replan(observation)
        preferred = self._tracker.command(position).astype(np.float64) * speed
        return (self._layer.command(observation, preferred) / speed).astype(np.float32)
