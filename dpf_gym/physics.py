"""The pymunk world: static blocks, moving bodies, the robot, contacts and clearance.

Knows nothing of Gymnasium. The env builds a :class:`WorldLayout` at each reset (all the
episode's random draws already made) and a fresh :class:`World` (a fresh ``pymunk.Space``)
from it.

Units are cm and s; origin bottom-left, x right, y up.

* Static blocks are axis-aligned boxes on the space's static body; the map edge is four
  thick boxes just outside the map, so the robot and the lidar meet it like any block.
* Moving bodies are circles or axis-aligned boxes on kinematic bodies. Their motion models
  (see :class:`dpf_gym.config.MovingBodyConfig`) run in one compiled kernel per control step,
  which checks each move against the static boxes and the map edge, all along the move and
  not only where it ends (so no speed steps a body over a thin block): a body never enters a
  block or leaves the map (it reflects, or waits a step when boxed in). Moving bodies pass
  through each other.
* The robot is a dynamic disc with infinite moment, driven holonomically: its velocity is
  set to the (speed-clipped) command at every physics substep, and contacts push it back.
* Collisions are pymunk contacts, counted by a ``begin`` collision handler as events on the
  rising edge, per obstacle: touching a block for many steps is one event.
* Contact-free periods skip pymunk (``skip_contact_free=True``, the default). At the start of
  each period one compiled kernel moves the bodies and measures the gap between the robot's
  surface and the nearest obstacle surface. If the gap exceeds the most the robot (its
  command) and the fastest body can close in the period, plus a 1 cm margin, no shape can
  touch the robot before the period ends: pymunk would only integrate ``p += v * dt / n`` per
  substep, and the kernel does exactly that (the same float operations, so the same bits on
  x86-64). Otherwise the pymunk space, brought up to date first, is stepped as usual. In
  open space a period then costs one kernel call instead of two ``Space.step`` calls and a
  velocity update per changed body; contacts, impulses and collision events are pymunk's
  alone. :attr:`World.space` and :attr:`World.robot` always return the up-to-date space.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numba
import numpy as np
import pymunk

from dpf_gym.geometry import box_hits_rects, circle_hits_rects, surface_distance

__all__ = [
    "BodyArrays",
    "WorldLayout",
    "World",
    "MOTION_CODES",
    "wall_rects",
    "body_is_free",
    "body_path_is_free",
]

#: motion model name -> code used by the compiled kernel
MOTION_CODES = {"linear": 0, "patrol": 1, "crossing": 2, "random_walk": 3}

#: the descriptor's setter, called directly: pymunk 7 routes ``body.velocity = v`` through
#: a slow generic ``__setattr__`` hook, and this runs several times per control step
_set_velocity = pymunk.Body.velocity.fset

_ROBOT = 1
_STATIC = 2
_MOVING = 3
_WALL_THICKNESS_CM = 50.0
#: pymunk spatial hash: cell size and bucket count (timed on the preset maps)
_HASH_CELL_CM = 100.0
_HASH_BUCKETS = 32


@dataclass
class BodyArrays:
    """The moving bodies of one episode, one row each (all draws already made)."""

    position_cm: np.ndarray  # (K, 2)
    half_extent_cm: np.ndarray  # (K, 2): box half sizes; (r, r) for circles
    is_circle: np.ndarray  # (K,) bool
    motion: np.ndarray  # (K,) int: MOTION_CODES
    speed_cm_s: np.ndarray  # (K,)
    heading_rad: np.ndarray  # (K,)
    heading_noise_rad: np.ndarray  # (K,): std of the heading change per control step
    waypoints_cm: np.ndarray  # (K, P, 2), padded
    waypoint_arc_cm: np.ndarray  # (K, P): cumulative arc length at each waypoint
    n_waypoints: np.ndarray  # (K,) int
    arc_cm: np.ndarray  # (K,): position on the back-and-forth cycle, in [0, 2L)

    @property
    def count(self) -> int:
        return int(self.position_cm.shape[0])

    @property
    def bounding_radius_cm(self) -> np.ndarray:
        """Radius of the circle around each body (what a tracker reports)."""
        return np.where(self.is_circle, self.half_extent_cm[:, 0], np.hypot(*self.half_extent_cm.T))

    def copy(self) -> BodyArrays:
        return BodyArrays(**{k: np.array(v, copy=True) for k, v in self.__dict__.items()})

    @staticmethod
    def empty() -> BodyArrays:
        return BodyArrays(
            position_cm=np.zeros((0, 2)),
            half_extent_cm=np.zeros((0, 2)),
            is_circle=np.zeros(0, dtype=bool),
            motion=np.zeros(0, dtype=np.int64),
            speed_cm_s=np.zeros(0),
            heading_rad=np.zeros(0),
            heading_noise_rad=np.zeros(0),
            waypoints_cm=np.zeros((0, 2, 2)),
            waypoint_arc_cm=np.zeros((0, 2)),
            n_waypoints=np.zeros(0, dtype=np.int64),
            arc_cm=np.zeros(0),
        )


@dataclass
class WorldLayout:
    """Everything needed to build the world of one episode."""

    width_cm: float
    height_cm: float
    static_rects_cm: np.ndarray  # (M, 4) xmin, ymin, xmax, ymax
    robot_start_cm: np.ndarray  # (2,)
    robot_radius_cm: float
    max_speed_cm_s: float
    control_dt_s: float
    physics_substeps: int
    bodies: BodyArrays = field(default_factory=BodyArrays.empty)

    @property
    def wall_rects_cm(self) -> np.ndarray:
        return wall_rects(self.width_cm, self.height_cm)


def wall_rects(width_cm: float, height_cm: float) -> np.ndarray:
    """The four boxes just outside a map that form its edge, ``(4, 4)``."""
    w, h, t = width_cm, height_cm, _WALL_THICKNESS_CM
    return np.array(
        [[-t, -t, w + t, 0.0], [-t, h, w + t, h + t], [-t, 0.0, 0.0, h], [w, 0.0, w + t, h]],
        dtype=np.float64,
    )


@numba.njit(cache=True)
def body_is_free(x, y, hx, hy, circle, rects):
    if circle:
        return not circle_hits_rects(x, y, hx, rects)
    return not box_hits_rects(x, y, hx, hy, rects)


@numba.njit(cache=True)
def body_path_is_free(x0, y0, x1, y1, hx, hy, circle, rects):
    """Whether a body moving in a straight line from ``(x0, y0)`` to ``(x1, y1)`` stays out
    of every box all the way (not only at the ends): the swept test that keeps a fast body
    from stepping over a thin block, or cutting a block's corner, between two checks.

    A box body overlaps a box exactly when its centre is strictly inside the box grown by
    its half extents (a slab test on the segment); a disc when the segment passes closer
    than its radius to the box (the distance between a segment and a box that it does not
    cross is reached at an end of the segment or at a corner of the box).
    """
    if not body_is_free(x1, y1, hx, hy, circle, rects):
        return False
    dx = x1 - x0
    dy = y1 - y0
    for j in range(rects.shape[0]):
        if circle:
            gx = 0.0
            gy = 0.0
        else:
            gx = hx
            gy = hy
        # slab test against the box grown by (gx, gy), open interval (strict overlap)
        t_in = 0.0
        t_out = 1.0
        crosses = True
        for axis in range(2):
            o = x0 if axis == 0 else y0
            d = dx if axis == 0 else dy
            lo = rects[j, 0] - gx if axis == 0 else rects[j, 1] - gy
            hi = rects[j, 2] + gx if axis == 0 else rects[j, 3] + gy
            if d == 0.0:
                if not (lo < o < hi):
                    crosses = False
                    break
            else:
                ta = (lo - o) / d
                tb = (hi - o) / d
                if ta > tb:
                    ta, tb = tb, ta
                t_in = max(t_in, ta)
                t_out = min(t_out, tb)
                if t_in >= t_out:
                    crosses = False
                    break
        if crosses:
            return False
        if circle:
            r2 = hx * hx
            if not body_is_free(x0, y0, hx, hx, True, rects[j : j + 1]):
                return False
            length2 = dx * dx + dy * dy
            for corner in range(4):
                cx = rects[j, 0] if corner % 2 == 0 else rects[j, 2]
                cy = rects[j, 1] if corner < 2 else rects[j, 3]
                t = 0.0 if length2 == 0.0 else ((cx - x0) * dx + (cy - y0) * dy) / length2
                t = min(max(t, 0.0), 1.0)
                ex = x0 + t * dx - cx
                ey = y0 + t * dy - cy
                if ex * ex + ey * ey < r2:
                    return False
    return True


@numba.njit(cache=True)
def _advance_bodies(
    pos,
    half,
    is_circle,
    motion,
    speed,
    heading,
    noise,
    wp,
    wp_arc,
    n_wp,
    arc,
    rects,
    dt,
    out,
    vel,
    changed,
):
    """Move every body by one control period; write new positions to ``out``.

    Also writes each body's velocity for the period to ``vel`` and flags in ``changed`` the
    bodies whose velocity differs from the previous period (the only ones whose pymunk
    body needs updating).

    Free bodies (linear, random walk) try their move, then the move with x reflected, with y
    reflected, with both; the first that keeps the body out of every box all along the move
    (:func:`body_path_is_free`, so no speed steps it over a thin block or through a corner)
    wins and sets the new heading. Boxed in, the body waits. Path bodies (patrol, crossing) advance their arc
    position on a back-and-forth cycle of length 2L along their polyline.
    """
    for k in range(pos.shape[0]):
        m = motion[k]
        if m == 0 or m == 3:
            if m == 3:
                heading[k] += noise[k]
            vx = speed[k] * math.cos(heading[k])
            vy = speed[k] * math.sin(heading[k])
            out[k, 0] = pos[k, 0]
            out[k, 1] = pos[k, 1]
            for attempt in range(4):
                sx = -1.0 if attempt == 1 or attempt == 3 else 1.0
                sy = -1.0 if attempt >= 2 else 1.0
                nx = pos[k, 0] + sx * vx * dt
                ny = pos[k, 1] + sy * vy * dt
                if body_path_is_free(
                    pos[k, 0], pos[k, 1], nx, ny, half[k, 0], half[k, 1], is_circle[k], rects
                ):
                    out[k, 0] = nx
                    out[k, 1] = ny
                    if attempt > 0:
                        heading[k] = math.atan2(sy * vy, sx * vx)
                    break
            else:
                heading[k] += math.pi
        else:
            n = n_wp[k]
            total = wp_arc[k, n - 1]
            if total <= 0.0:
                out[k, 0] = pos[k, 0]
                out[k, 1] = pos[k, 1]
                continue
            arc[k] = (arc[k] + speed[k] * dt) % (2.0 * total)
            u = arc[k] if arc[k] <= total else 2.0 * total - arc[k]
            i = 0
            while i < n - 2 and wp_arc[k, i + 1] < u:
                i += 1
            seg = wp_arc[k, i + 1] - wp_arc[k, i]
            f = 0.0 if seg <= 0.0 else (u - wp_arc[k, i]) / seg
            out[k, 0] = wp[k, i, 0] + f * (wp[k, i + 1, 0] - wp[k, i, 0])
            out[k, 1] = wp[k, i, 1] + f * (wp[k, i + 1, 1] - wp[k, i, 1])
    n_changed = 0
    for k in range(pos.shape[0]):
        vx = (out[k, 0] - pos[k, 0]) / dt
        vy = (out[k, 1] - pos[k, 1]) / dt
        # rounding makes a constant velocity wobble in the last bits: ignore that
        changed[k] = abs(vx - vel[k, 0]) > 1e-9 or abs(vy - vel[k, 1]) > 1e-9
        if changed[k]:
            vel[k, 0] = vx
            vel[k, 1] = vy
            n_changed += 1
    return n_changed


#: extra gap (cm) a period must keep to skip pymunk (see the module docstring)
_FREE_MARGIN_CM = 1.0


@numba.njit(cache=True)
def _period_kernel(
    pos, out, noise_block, noise_row, robot_x, robot_y, cmd_x, cmd_y, allow_free,
    half, is_circle, motion, speed, heading, wp, wp_arc, n_wp, arc, rects, dt, vel, changed,
    robot_radius, substeps, shadow, shadow_start,
):  # fmt: skip
    """One control period's compiled part: move the bodies (:func:`_advance_bodies`), then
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
    n_changed = _advance_bodies(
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


@numba.njit(cache=True)
def _future_kernel(
    pos, half, is_circle, motion, speed, heading, noise, wp, wp_arc, n_wp, arc, rects, dt, track
):  # fmt: skip
    """Run :func:`_advance_bodies` ``track.shape[0] - 1`` times on (copies of) the bodies'
    arrays, writing the positions after each period to ``track[1:]`` (``track[0]`` is the
    start). ``noise[t]`` holds period ``t``'s heading changes (see :meth:`World.future_positions`).
    The same kernel and the same float operations as :meth:`World.step`, so the same bits."""
    n = pos.shape[0]
    out = np.empty_like(pos)
    vel = np.zeros_like(pos)
    changed = np.zeros(n, dtype=np.bool_)
    track[0] = pos
    for t in range(track.shape[0] - 1):
        _advance_bodies(
            pos, half, is_circle, motion, speed, heading, noise[t], wp, wp_arc, n_wp, arc,
            rects, dt, out, vel, changed,
        )  # fmt: skip
        pos, out = out, pos
        track[t + 1] = pos


def path_position(waypoints: np.ndarray, arc_cm: float) -> np.ndarray:
    """Point at arc length ``arc_cm`` (folded back and forth) along a polyline."""
    seg = np.diff(waypoints, axis=0)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
    total = cum[-1]
    if total <= 0:
        return waypoints[0].copy()
    arc = arc_cm % (2 * total)
    u = arc if arc <= total else 2 * total - arc
    i = int(min(np.searchsorted(cum, u, side="right") - 1, len(cum) - 2))
    f = (u - cum[i]) / max(cum[i + 1] - cum[i], 1e-12)
    return waypoints[i] + f * (waypoints[i + 1] - waypoints[i])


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
        """The period kernel's per-episode arguments, gathered once (see :func:`_period_kernel`)."""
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
        n_changed, free, end_x, end_y = _period_kernel(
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
        _future_kernel(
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
