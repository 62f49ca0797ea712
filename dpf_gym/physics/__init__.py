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

from dpf_gym.physics.layout import MOTION_CODES, BodyArrays, WorldLayout, wall_rects
from dpf_gym.physics.motion import body_is_free, body_path_is_free, path_position
from dpf_gym.physics.world import World

__all__ = [
    "BodyArrays",
    "WorldLayout",
    "World",
    "MOTION_CODES",
    "wall_rects",
    "body_is_free",
    "body_path_is_free",
    "path_position",
]
