"""Rendering glue of the env: whether a window can open here, and the frame of a world
drawn by :class:`dpf_gym.rendering.WorldRenderer` (imported only when a frame is drawn)."""

from __future__ import annotations

import os
import sys
from typing import Any

import numpy as np

from dpf_gym.physics import World

__all__ = ["NO_DISPLAY_WARNING", "display_available", "draw_world", "new_renderer"]

#: matplotlib backends that never open a window
_NON_INTERACTIVE_BACKENDS = frozenset({"agg", "pdf", "pgf", "ps", "svg", "cairo", "template"})

NO_DISPLAY_WARNING = (
    'render_mode="human" needs a display, and none is available here (no DISPLAY '
    "or WAYLAND_DISPLAY, one that matplotlib cannot open, or a file-only MPLBACKEND): "
    "nothing will be shown. Use "
    'render_mode="rgb_array" and save the frames env.render() returns.'
)


def display_available() -> bool:
    """Whether ``render_mode="human"`` can open a window here.

    False on Linux/BSD without ``DISPLAY`` or ``WAYLAND_DISPLAY``, wherever ``MPLBACKEND``
    names a backend that draws into files only (``agg``, ``pdf``, ...), and where
    matplotlib's own choice of backend falls back to one of those (a ``DISPLAY`` that names
    no reachable server, or no GUI toolkit installed).
    """
    backend = os.environ.get("MPLBACKEND", "").strip().lower()
    if backend in _NON_INTERACTIVE_BACKENDS or backend.startswith("module://"):
        return False
    if sys.platform.startswith(("linux", "freebsd", "openbsd", "netbsd")) and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        return False
    import matplotlib

    # resolves the automatic choice: a toolkit that cannot open the display gives agg
    return matplotlib.get_backend().lower() not in _NON_INTERACTIVE_BACKENDS


def new_renderer(
    world: World, static_rects: np.ndarray, robot_radius_cm: float, interactive: bool
) -> Any:
    """A :class:`~dpf_gym.rendering.WorldRenderer` for ``world``'s map."""
    from dpf_gym.rendering import WorldRenderer

    return WorldRenderer(
        world.layout.width_cm,
        world.layout.height_cm,
        static_rects,
        robot_radius_cm,
        interactive=interactive,
    )


def draw_world(
    renderer: Any,
    world: World,
    start: np.ndarray,
    goal: np.ndarray,
    trajectory: list[tuple[float, float]],
    overlay: dict[str, Any],
    title: str,
) -> None:
    """Draw the world now: the robot, start and goal, the bodies with their velocities,
    the path driven so far and the overlay."""
    renderer.draw(
        robot_cm=world.robot_position_cm,
        start_cm=start,
        goal_cm=goal,
        body_positions_cm=world.bodies.position_cm,
        body_half_extents_cm=world.bodies.half_extent_cm,
        body_is_circle=world.bodies.is_circle,
        body_velocities_cm_s=world.moving_velocities_cm_s,
        trajectory_cm=np.array(trajectory),
        overlay=overlay,
        title=title,
    )
