"""The pymunk world of one episode: :class:`World` builds a fresh ``pymunk.Space`` from a
:class:`~dpf_gym.physics.layout.WorldLayout` and steps it under velocity commands, counting
contact events and skipping pymunk in contact-free periods (see :mod:`dpf_gym.physics`).
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pymunk

from dpf_gym.geometry import surface_distance
from dpf_gym.physics.layout import MOTION_CODES, WorldLayout
from dpf_gym.physics.motion import future_kernel
from dpf_gym.physics.period import period_kernel

__all__ = ["World"]

#: the descriptor's setter, called directly: pymunk 7 routes ``body.velocity = v`` through
#: a slow generic ``__setattr__`` hook, and this runs several times per control step
_set_velocity = pymunk.Body.velocity.fset

_ROBOT = 1
_STATIC = 2
_MOVING = 3
#: pymunk spatial hash: cell size and bucket count (timed on the preset maps)
_HASH_CELL_CM = 100.0
_HASH_BUCKETS = 32


class World:
    """One episode's physics: build from a layout, then :meth:`step` with velocity commands."""

    def __init__(
        self, layout: WorldLayout, rng: np.random.Generator, skip_contact_free: bool = True
    ) -> None:
        self.layout = layout
        self.rng = rng
        self.skip_contact_free = skip_contact_free
        self.bodies = layout.bodies.copy()
        self.time_s = 0.0
        self.collision_events = 0
        #: periods in which pymunk was skipped (contact-free); the rest ran ``Space.step``
        self.skipped_periods = 0
        self._touching: set[int] = set()
        self._restored_touching: set[int] = set()
        self._velocity = (0.0, 0.0)
        self._prepare()
        self._build_space(layout.robot_start_cm, np.zeros(2))

    def _prepare(self) -> None:
        """Derived arrays that are not pickled."""
        self._blocking_rects = np.ascontiguousarray(
            np.concatenate([self.layout.static_rects_cm.reshape(-1, 4), self.layout.wall_rects_cm]),
            dtype=np.float64,
        )
        self._next_positions = np.zeros_like(self.bodies.position_cm)
        self._body_velocities = np.zeros_like(self.bodies.position_cm)
        self._changed = np.zeros(self.bodies.count, dtype=np.bool_)
        self._no_noise = np.zeros((1, self.bodies.count))
        self._noise = np.zeros((0, self.bodies.count))
        self._noise_index = 0
        self._has_random_walk = bool(np.any(self.bodies.motion == MOTION_CODES["random_walk"]))
        #: pymunk lags the reference state (skipped periods): sync before using the space
        self._stale = False
        self._command = (0.0, 0.0)

    # -- construction -----------------------------------------------------------------
    def _build_space(
        self,
        robot_position: np.ndarray,
        robot_velocity: np.ndarray,
        body_positions: np.ndarray | None = None,
    ) -> None:
        if body_positions is None:
            body_positions = self.bodies.position_cm
        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        # A spatial hash, not the default BB tree: its broad phase depends only on where the
        # shapes are now, while the tree's shape depends on its update history, which skipped
        # periods would change (and with it the solver's contact order, in the last bits).
        space.use_spatial_hash(_HASH_CELL_CM, _HASH_BUCKETS)
        for key, (xmin, ymin, xmax, ymax) in enumerate(self._blocking_rects):
            shape = pymunk.Poly(
                space.static_body, [(xmin, ymin), (xmax, ymin), (xmax, ymax), (xmin, ymax)]
            )
            shape.collision_type = _STATIC
            shape.obstacle_key = key
            shape.elasticity = 0.0
            shape.friction = 0.0
            space.add(shape)
        self._moving_bodies: list[pymunk.Body] = []
        n_static = len(self._blocking_rects)
        for k in range(self.bodies.count):
            body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            body.position = tuple(body_positions[k])
            body.velocity = (float(self._body_velocities[k, 0]), float(self._body_velocities[k, 1]))
            hx, hy = self.bodies.half_extent_cm[k]
            if self.bodies.is_circle[k]:
                shape = pymunk.Circle(body, float(hx))
            else:
                shape = pymunk.Poly.create_box(body, (2 * float(hx), 2 * float(hy)))
            shape.collision_type = _MOVING
            shape.obstacle_key = n_static + k
            shape.elasticity = 0.0
            shape.friction = 0.0
            space.add(body, shape)
            self._moving_bodies.append(body)
        robot = pymunk.Body(mass=1.0, moment=math.inf)
        robot.position = tuple(robot_position)
        robot.velocity = tuple(robot_velocity)
        robot_shape = pymunk.Circle(robot, self.layout.robot_radius_cm)
        robot_shape.collision_type = _ROBOT
        robot_shape.elasticity = 0.0
        robot_shape.friction = 0.0
        space.add(robot, robot_shape)
        for other in (_STATIC, _MOVING):
            space.on_collision(_ROBOT, other, begin=self._on_begin, separate=self._on_separate)
        self._space = space
        self._robot = robot
        self._stale = False
        self._shadow = np.array(body_positions, dtype=np.float64).reshape(-1, 2)
        self._shadow_start = self._shadow.copy()
        # Chipmunk keeps a separated contact cached for `collision_persistence` steps and
        # warm-starts a renewed contact from it; skipping must wait until it is gone, or the
        # first impulse after a skip would differ from never skipping.
        self._period = 0
        self._separated_period = -(10**9)
        substeps = self.layout.physics_substeps
        self._persistence_periods = 1 + -(-space.collision_persistence // substeps)
        #: robot centre after the last step, as a plain tuple (cheap to read)
        self.robot_xy = (float(robot_position[0]), float(robot_position[1]))
        self._bind_kernel_arrays()

    def _bind_kernel_arrays(self) -> None:
        """The period kernel's per-episode arguments, gathered once (see :func:`~dpf_gym.physics.period.period_kernel`)."""
        b = self.bodies
        layout = self.layout
        self._kernel_arrays = (
            b.half_extent_cm,
            b.is_circle,
            b.motion,
            b.speed_cm_s,
            b.heading_rad,
            b.waypoints_cm,
            b.waypoint_arc_cm,
            b.n_waypoints,
            b.arc_cm,
            self._blocking_rects,
            layout.control_dt_s,
            self._body_velocities,
            self._changed,
            layout.robot_radius_cm,
            layout.physics_substeps,
            self._shadow,
            self._shadow_start,
        )

    @staticmethod
    def _obstacle_key(arbiter: pymunk.Arbiter) -> int:
        first, second = arbiter.shapes
        return (second if first.collision_type == _ROBOT else first).obstacle_key

    def _on_begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        key = self._obstacle_key(arbiter)
        if key in self._restored_touching:
            self._restored_touching.discard(key)  # contact that existed before unpickling
        elif key not in self._touching:
            self.collision_events += 1
        self._touching.add(key)

    def _on_separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        self._touching.discard(self._obstacle_key(arbiter))
        self._separated_period = self._period

    # -- stepping ---------------------------------------------------------------------
    def _next_noise_row(self) -> int:
        """Row of ``self._noise`` holding this period's heading changes: a block drawn from
        the world's RNG at once (one generator call per 256 periods instead of one per
        period)."""
        if self._noise_index >= self._noise.shape[0]:
            self._noise = (
                self.rng.normal(0.0, 1.0, (256, self.bodies.count)) * self.bodies.heading_noise_rad
            )
            self._noise_index = 0
        row = self._noise_index
        self._noise_index += 1
        return row

    def step(self, velocity_cmd_cm_s: np.ndarray) -> int:
        """Advance one control period under a velocity command (clipped to max speed).

        Returns:
            The number of new collision events during this period.
        """
        layout = self.layout
        vx, vy = float(velocity_cmd_cm_s[0]), float(velocity_cmd_cm_s[1])
        speed = math.hypot(vx, vy)
        max_speed = layout.max_speed_cm_s
        if speed > max_speed:
            vx, vy = vx * max_speed / speed, vy * max_speed / speed
        dt = layout.control_dt_s
        bodies = self.bodies
        if self._has_random_walk:
            noise_row = self._next_noise_row()  # may draw a new block: before reading it
            noise_block = self._noise
        else:
            noise_block, noise_row = self._no_noise, 0
        start_x, start_y = self.robot_xy
        allow_free = (
            self.skip_contact_free
            and not self._touching
            and self._period - self._separated_period > self._persistence_periods
        )
        n_changed, free, end_x, end_y = period_kernel(
            bodies.position_cm,
            self._next_positions,
            noise_block,
            noise_row,
            start_x,
            start_y,
            vx,
            vy,
            allow_free,
            *self._kernel_arrays,
        )
        self._period += 1
        command = (vx, vy)
        self.skipped_periods += free
        events_before = self.collision_events
        if free:
            self._stale = True
        else:
            if self._stale:
                self._sync_space(self._shadow_start)  # this period's start and velocity
            elif n_changed:
                # pymunk's attribute setters are slow: only touch bodies whose velocity changed
                velocities = self._body_velocities
                for k in np.flatnonzero(self._changed).tolist():
                    _set_velocity(
                        self._moving_bodies[k], (float(velocities[k, 0]), float(velocities[k, 1]))
                    )
            substep = dt / layout.physics_substeps
            robot = self._robot
            space = self._space
            for _ in range(layout.physics_substeps):
                _set_velocity(robot, command)  # contacts change it: drive it every substep
                space.step(substep)
            end = robot.position
            end_x, end_y = end.x, end.y
        self._command = command
        # Kinematic bodies integrate the same velocity exactly (up to rounding), so the arrays
        # stay the reference and pymunk positions are not reset every step.
        bodies.position_cm, self._next_positions = self._next_positions, bodies.position_cm
        self.robot_xy = (end_x, end_y)
        self._velocity = ((end_x - start_x) / dt, (end_y - start_y) / dt)
        if self._restored_touching:
            self._restored_touching.clear()
        self.time_s += dt
        return self.collision_events - events_before

    def _sync_space(self, positions: np.ndarray | None = None) -> None:
        """Bring pymunk up to the reference state after skipped periods."""
        if not self._stale:
            return
        if positions is None:
            positions = self._shadow
        for k, body in enumerate(self._moving_bodies):
            body.position = (float(positions[k, 0]), float(positions[k, 1]))
            _set_velocity(
                body, (float(self._body_velocities[k, 0]), float(self._body_velocities[k, 1]))
            )
        self._robot.position = self.robot_xy
        _set_velocity(self._robot, self._command)
        self._stale = False

    @property
    def space(self) -> pymunk.Space:
        """The pymunk space, up to date with the reference state."""
        self._sync_space()
        return self._space

    @property
    def robot(self) -> pymunk.Body:
        """The robot's pymunk body, up to date with the reference state."""
        self._sync_space()
        return self._robot

    # -- the privileged channel --------------------------------------------------------
    def future_positions(self, n_steps: int) -> np.ndarray:
        """Where every moving body will be after each of the next ``n_steps`` control
        periods, ``(n_steps + 1, K, 2)`` (row 0: now), whatever the robot does.

        Bodies are kinematic and ignore the robot, so their future depends only on their
        state and on the world's RNG (the heading noise of random-walk bodies). Both are
        copied: the episode's own state and RNG are untouched, and the rows are bit-identical
        to :attr:`bodies` ``.position_cm`` after each :meth:`step`. The noise is drawn in the
        same blocks of 256 periods as :meth:`_next_noise_row` draws them.
        """
        if not isinstance(n_steps, (int, np.integer)) or n_steps < 0:
            raise ValueError(f"n_steps={n_steps!r} must be a whole number >= 0")
        b = self.bodies
        k = b.count
        track = np.zeros((int(n_steps) + 1, k, 2))
        if k == 0:
            return track
        if self._has_random_walk:
            rng = copy.deepcopy(self.rng)
            rows = [self._noise[self._noise_index :]]
            have = rows[0].shape[0]
            while have < n_steps:
                block = rng.normal(0.0, 1.0, (256, k)) * b.heading_noise_rad
                rows.append(block)
                have += 256
            noise = np.ascontiguousarray(np.concatenate(rows)[: max(n_steps, 1)])
        else:
            noise = np.zeros((max(n_steps, 1), k))
        future_kernel(
            b.position_cm.copy(), b.half_extent_cm, b.is_circle, b.motion, b.speed_cm_s,
            b.heading_rad.copy(), noise, b.waypoints_cm, b.waypoint_arc_cm, b.n_waypoints,
            b.arc_cm.copy(), self._blocking_rects, self.layout.control_dt_s, track,
        )  # fmt: skip
        return track

    # -- queries ----------------------------------------------------------------------
    @property
    def robot_position_cm(self) -> np.ndarray:
        return np.array(self.robot_xy)

    @property
    def robot_velocity_cm_s(self) -> tuple[float, float]:
        """Average velocity over the last control period."""
        return self._velocity

    @property
    def touching(self) -> bool:
        """Whether the robot is in contact with any obstacle now."""
        return bool(self._touching)

    @property
    def blocking_rects_cm(self) -> np.ndarray:
        """Static blocks and the map edge as ``(M, 4)`` boxes."""
        return self._blocking_rects

    @property
    def moving_velocities_cm_s(self) -> np.ndarray:
        """Velocity of each moving body over the last control period, ``(K, 2)``."""
        return self._body_velocities

    def clearance_cm(self) -> float:
        """Distance from the robot's surface to the nearest obstacle surface (<= 0 touching)."""
        x, y = self.robot_xy
        b = self.bodies
        surface = surface_distance(
            x, y, self._blocking_rects, b.position_cm, b.half_extent_cm, b.is_circle
        )
        return float(surface) - self.layout.robot_radius_cm

    # -- pickling ---------------------------------------------------------------------
    def __getstate__(self) -> dict:
        self._sync_space()
        return {
            "layout": self.layout,
            "rng": self.rng,
            "bodies": self.bodies,
            "time_s": self.time_s,
            "collision_events": self.collision_events,
            "skipped_periods": self.skipped_periods,
            "touching": set(self._touching),
            "robot_position": self.robot_position_cm,
            "skip_contact_free": self.skip_contact_free,
            "command": self._command,
            "robot_velocity_raw": np.array(tuple(self._robot.velocity)),
            "velocity": self._velocity,
            "noise": self._noise.copy(),
            "noise_index": self._noise_index,
            "body_velocities": self._body_velocities.copy(),
            "pymunk_body_positions": np.array([tuple(b.position) for b in self._moving_bodies]),
        }

    def __setstate__(self, state: dict) -> None:
        self.layout = state["layout"]
        self.rng = state["rng"]
        self.skip_contact_free = state.get("skip_contact_free", True)
        self.bodies = state["bodies"]
        self.time_s = state["time_s"]
        self.collision_events = state["collision_events"]
        self.skipped_periods = state.get("skipped_periods", 0)
        self._touching = set(state["touching"])
        self._restored_touching = set(state["touching"])
        self._velocity = state["velocity"]
        self._prepare()
        self._body_velocities = state["body_velocities"]
        self._noise = state["noise"]
        self._noise_index = state["noise_index"]
        self._command = state.get("command", (0.0, 0.0))
        self._build_space(
            state["robot_position"], state["robot_velocity_raw"], state["pymunk_body_positions"]
        )
