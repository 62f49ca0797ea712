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
* A global A* path supplies the preferred velocity (the paper's agents head straight for
  their goals); no replanning: a body that stands on the path stalls the robot, which the
  env's stuck rule then judges.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from dpf_gym.agents.astar_agent import _check_non_negative, _check_positive, plan_on_grid
from dpf_gym.agents.base import Agent, AgentParams
from dpf_gym.agents.tracking import PathTracker, StaticMap
from dpf_gym.planning.rectangles import outline_segments

__all__ = ["ORCAAgent", "ORCAParams", "BASELINES_HINT"]

#: how to install what the agent needs
BASELINES_HINT = "pip install dpf_gym[baselines]  (or: pip install navground)"


def _navground_core() -> Any:
    """``navground.core``, or ImportError naming the extra."""
    try:
        return importlib.import_module("navground.core")
    except ImportError as error:
        raise ImportError(
            f"the 'orca' agent needs navground's ORCA behaviour, which is not installed "
            f"({error}); install the baselines extra: {BASELINES_HINT}"
        ) from error


@dataclass(frozen=True)
class ORCAParams(AgentParams):
    """Parameters of the ORCA agent.

    Attributes:
        margin_cm: extra inflation of the static map for the A* plan, and of the robot's
            disc for ORCA, beyond the robot radius (cm).
        lookahead_cm: tracker look-ahead (cm).
        slowdown_radius_cm: arc length before the goal over which the speed ramps down (cm).
        speed_fraction: cruising speed as a fraction of the env's maximum speed.
        time_horizon_s: ORCA's horizon against the perceived bodies (s).
        static_time_horizon_s: ORCA's horizon against the static blocks (s).
        body_margin_cm: clearance added to each perceived body's radius (cm).
        neighbor_range_cm: static segments and bodies farther than this are ignored (cm).

    Defaults tuned on the tune split (``scripts/tune_baselines.py``, docs/tuning_baselines.md).
    """

    margin_cm: float = 2.0
    lookahead_cm: float = 12.0
    slowdown_radius_cm: float = 15.0
    speed_fraction: float = 1.0
    time_horizon_s: float = 4.0
    static_time_horizon_s: float = 1.0
    body_margin_cm: float = 3.0
    neighbor_range_cm: float = 150.0

    def __post_init__(self) -> None:
        owner = type(self).__name__
        _check_positive(
            owner,
            lookahead_cm=self.lookahead_cm,
            time_horizon_s=self.time_horizon_s,
            static_time_horizon_s=self.static_time_horizon_s,
            neighbor_range_cm=self.neighbor_range_cm,
        )
        _check_non_negative(
            owner,
            margin_cm=self.margin_cm,
            slowdown_radius_cm=self.slowdown_radius_cm,
            body_margin_cm=self.body_margin_cm,
        )
        if not 0 < self.speed_fraction <= 1:
            raise ValueError(f"{owner}.speed_fraction={self.speed_fraction!r} must be in (0, 1]")


def _segment_distances(segments: np.ndarray, point: np.ndarray) -> np.ndarray:
    a = segments[:, :2]
    ab = segments[:, 2:] - a
    t = np.clip(np.einsum("ij,ij->i", point - a, ab) / np.maximum((ab * ab).sum(1), 1e-12), 0, 1)
    return np.hypot(*(a + t[:, None] * ab - point).T)


class ORCAAgent(Agent):
    """Global A* plus navground's ORCA against perceived bodies and the static outline."""

    name: ClassVar[str] = "orca"
    Params: ClassVar[type[AgentParams]] = ORCAParams

    def __init__(self, observation_space: Any, action_space: Any, **params: Any) -> None:
        self._core = _navground_core()
        super().__init__(observation_space, action_space, **params)

    def _reset(self, observation: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        params: ORCAParams = self.params  # type: ignore[assignment]
        core = self._core
        with self.offline():
            self._map = StaticMap(info["map_prior"], params.margin_cm)
            occupancy = np.asarray(info["map_prior"]["occupancy"], dtype=bool)
            self._segments = outline_segments(
                occupancy, self._map.resolution_cm, self._map.origin_cm
            )
        self._goal = np.asarray(observation["goal"], dtype=np.float64)
        self._tracker = PathTracker(
            lookahead_cm=params.lookahead_cm,
            slowdown_radius_cm=params.slowdown_radius_cm,
            speed_fraction=params.speed_fraction,
        )
        self._tracker.set_safety_grid(self._map.safe_free, self._map.prior)
        start = np.asarray(observation["position"], dtype=np.float64)
        path, cost, expanded = plan_on_grid(
            self._map, self._map.plan_free, start, self._goal, "astar"
        )
        if path is None:
            path, cost, expanded2 = plan_on_grid(
                self._map, self._map.prior_free, start, self._goal, "astar"
            )
            expanded += expanded2
        self._stats["nodes_expanded"] += expanded
        self._stats["plan_cost_cm"] = cost
        if path is None:
            self._stats["stuck"] = True
            path = start[None, :].copy()
        self._tracker.set_path(path)
        self._stats["planned_path_cm"] = np.asarray(path, dtype=np.float64).copy()
        self._stats["candidate_paths_cm"] = []
        self._stats["path_net_cm"] = []
        self._stats["switch_points_cm"] = np.zeros((0, 2))
        speed = self.robot.max_speed_cm_s
        kinematics = core.kinematics.OmnidirectionalKinematics(speed, 2.0 * np.pi)
        behavior = core.behaviors.ORCABehavior(kinematics, self.robot.radius_cm + params.margin_cm)
        behavior.optimal_speed = speed
        behavior.horizon = params.neighbor_range_cm
        behavior.max_number_of_neighbors = len(observation["obstacles_mask"]) + 1
        # half horizon: the non-reciprocating transform of the module docstring
        behavior.time_horizon = params.time_horizon_s / 2.0
        behavior.static_time_horizon = params.static_time_horizon_s
        behavior.orientation = 0.0
        self._behavior = behavior
        self._segments_near: tuple[int, ...] = ()

    def _static_obstacles(self, position: np.ndarray) -> None:
        near = np.flatnonzero(
            _segment_distances(self._segments, position) < self.params.neighbor_range_cm
        )
        key = tuple(near.tolist())
        if key != self._segments_near:  # rebuild the list only when it changes
            core = self._core
            self._behavior.environment_state.line_obstacles = [
                core.LineSegment(self._segments[i, :2], self._segments[i, 2:]) for i in near
            ]
            self._segments_near = key

    def _predict(self, observation: dict[str, np.ndarray], deterministic: bool) -> np.ndarray:
        params: ORCAParams = self.params  # type: ignore[assignment]
        core = self._core
        position = np.asarray(observation["position"], dtype=np.float64)
        velocity = np.asarray(observation["velocity"], dtype=np.float64)
        speed = self.robot.max_speed_cm_s
        preferred = self._tracker.command(position).astype(np.float64) * speed
        self._static_obstacles(position)
        behavior = self._behavior
        behavior.position = position
        behavior.velocity = velocity
        behavior.orientation = 0.0
        mask = observation["obstacles_mask"] > 0.5
        neighbors = []
        for k in np.flatnonzero(mask):
            body_velocity = np.asarray(observation["obstacles_vel"][k], dtype=np.float64)
            neighbors.append(
                core.Neighbor(
                    position + observation["obstacles_rel_pos"][k],
                    float(observation["obstacles_radius"][k]) + params.body_margin_cm,
                    2.0 * body_velocity - velocity,
                    int(k) + 1,
                )
            )
        behavior.environment_state.neighbors = neighbors
        behavior.target = core.Target.Velocity(preferred)
        twist = behavior.compute_cmd(self.robot.control_dt_s / 2.0)
        command = np.asarray(twist.velocity, dtype=np.float64) / speed
        return command.astype(np.float32)
