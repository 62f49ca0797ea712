"""matplotlib rendering of a world: one figure, built once per layout and updated per frame.

Colours follow the paper's legend: start orange, goal green, static blocks black, moving
obstacles blue with velocity arrows, robot blue, shortest global (planned) path red,
executed path black dotted, path-net / candidate paths grey dotted.

Overlays arrive as data (arrays in cm), never as agent objects, see
:meth:`dpf_gym.envs.DynamicGridEnv.set_render_overlay`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["WorldRenderer", "OVERLAY_KEYS"]

#: the overlay keys a renderer understands (all optional, arrays in cm)
OVERLAY_KEYS = ("planned_path_cm", "candidate_paths_cm", "path_net_cm", "markers_cm")

_BLUE = "#1f5fbf"


class WorldRenderer:
    """Draws static layer once; moves robot, bodies, trajectory and overlays per frame.

    Off screen (``rgb_array``) it blits: the static layer (blocks, axes, labels) is rendered
    once into a cached background, and each frame restores it and draws only the moving
    artists, several times faster than redrawing the whole figure.
    """

    def __init__(
        self,
        width_cm: float,
        height_cm: float,
        static_rects_cm: np.ndarray,
        robot_radius_cm: float,
        figure_width_in: float = 8.0,
        dpi: int = 80,
        interactive: bool = False,
    ) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import Rectangle

        aspect = height_cm / width_cm
        size = (figure_width_in, max(figure_width_in * aspect, 2.0) + 0.4)
        if interactive:
            import matplotlib.pyplot as plt

            self.figure = plt.figure(figsize=size, dpi=dpi)
        else:
            self.figure = Figure(figsize=size, dpi=dpi)
            FigureCanvasAgg(self.figure)
        self.interactive = interactive
        ax = self.figure.add_axes((0.08, 0.09, 0.9, 0.85))
        self.ax = ax
        ax.set_xlim(0, width_cm)
        ax.set_ylim(0, height_cm)
        ax.set_aspect("equal")
        ax.set_xlabel("x (cm)")
        ax.set_ylabel("y (cm)")
        for xmin, ymin, xmax, ymax in np.asarray(static_rects_cm).reshape(-1, 4):
            ax.add_patch(Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, color="black", lw=0))
        self._Rectangle = Rectangle
        self.robot_radius_cm = robot_radius_cm
        (self._net_line,) = ax.plot([], [], ls=":", color="0.6", lw=1.0, label="path-net")
        (self._candidates_line,) = ax.plot([], [], ls=":", color="0.45", lw=1.2)
        (self._planned_line,) = ax.plot([], [], "-", color="red", lw=1.6, label="planned path")
        (self._trajectory_line,) = ax.plot([], [], ":", color="black", lw=1.8, label="executed")
        (self._markers,) = ax.plot([], [], "x", color="magenta", ms=8, mew=2, label="switch")
        self._start = ax.scatter([], [], s=90, color="orange", zorder=7, label="start")
        self._goal = ax.scatter([], [], s=90, color="green", zorder=7, label="goal")
        self._robot = None
        self._body_patches: list = []
        self._arrows = None
        self._title = ax.set_title("")
        self._background = None
        self._blit = not interactive

    def draw(
        self,
        robot_cm: np.ndarray,
        start_cm: np.ndarray,
        goal_cm: np.ndarray,
        body_positions_cm: np.ndarray,
        body_half_extents_cm: np.ndarray,
        body_is_circle: np.ndarray,
        body_velocities_cm_s: np.ndarray,
        trajectory_cm: np.ndarray,
        overlay: dict | None = None,
        title: str = "",
    ) -> None:
        """Update every moving artist for one frame."""
        from matplotlib.patches import Circle

        ax = self.ax
        overlay = overlay or {}
        self._start.set_offsets(np.asarray(start_cm).reshape(1, 2))
        self._goal.set_offsets(np.asarray(goal_cm).reshape(1, 2))
        if self._robot is None:
            self._robot = Circle(
                tuple(robot_cm), self.robot_radius_cm, color=_BLUE, alpha=0.85, zorder=6
            )
            ax.add_patch(self._robot)
        self._robot.center = (float(robot_cm[0]), float(robot_cm[1]))
        n_bodies = len(body_positions_cm)
        if len(self._body_patches) != n_bodies:
            for patch in self._body_patches:
                patch.remove()
            self._body_patches = []
            for k in range(n_bodies):
                hx, hy = body_half_extents_cm[k]
                if body_is_circle[k]:
                    patch = Circle((0, 0), hx, color="#4f8fe0", alpha=0.7, zorder=4)
                else:
                    patch = self._Rectangle(
                        (0, 0), 2 * hx, 2 * hy, color="#4f8fe0", alpha=0.7, zorder=4
                    )
                ax.add_patch(patch)
                self._body_patches.append(patch)
        for k, patch in enumerate(self._body_patches):
            x, y = body_positions_cm[k]
            if body_is_circle[k]:
                patch.center = (float(x), float(y))
            else:
                hx, hy = body_half_extents_cm[k]
                patch.set_xy((float(x - hx), float(y - hy)))
        if self._arrows is not None:
            self._arrows.remove()
            self._arrows = None
        if n_bodies:
            v = np.asarray(body_velocities_cm_s)
            self._arrows = ax.quiver(
                body_positions_cm[:, 0],
                body_positions_cm[:, 1],
                v[:, 0],
                v[:, 1],
                color=_BLUE,
                angles="xy",
                scale_units="xy",
                scale=0.25,
                width=0.006,
                zorder=5,
            )
        trajectory = np.asarray(trajectory_cm).reshape(-1, 2)
        self._trajectory_line.set_data(trajectory[:, 0], trajectory[:, 1])
        _set_path(self._planned_line, overlay.get("planned_path_cm"))
        _set_paths(self._candidates_line, overlay.get("candidate_paths_cm"))
        _set_paths(self._net_line, overlay.get("path_net_cm"))
        markers = overlay.get("markers_cm")
        _set_path(self._markers, markers)
        self._title.set_text(title)

    def pixel_of(self, xy_cm: np.ndarray) -> tuple[int, int]:
        """Image ``(row, col)`` of a world point in frames from :meth:`to_rgb_array`."""
        x_px, y_px = self.ax.transData.transform(np.asarray(xy_cm, dtype=float))
        height_px = int(round(self.figure.bbox.height))
        return height_px - 1 - int(round(y_px)), int(round(x_px))

    def _moving_artists(self) -> list:
        """The artists that change between frames (drawn over the cached background)."""
        artists = [
            self._net_line,
            self._candidates_line,
            self._planned_line,
            self._trajectory_line,
            self._markers,
            self._start,
            self._goal,
            self._title,
        ]
        if self._robot is not None:
            artists.append(self._robot)
        artists.extend(self._body_patches)
        if self._arrows is not None:
            artists.append(self._arrows)
        return artists

    def to_rgb_array(self) -> np.ndarray:
        """The current frame as ``uint8 (H, W, 3)``."""
        canvas = self.figure.canvas
        if not self._blit:
            canvas.draw()
            return np.asarray(canvas.buffer_rgba())[..., :3].copy()
        moving = sorted(self._moving_artists(), key=lambda a: a.get_zorder())
        for artist in moving:
            artist.set_animated(True)  # left out of a full draw: drawn over the background
        if self._background is None:
            canvas.draw()  # the static layer only
            self._background = canvas.copy_from_bbox(self.figure.bbox)
        canvas.restore_region(self._background)
        for artist in moving:
            self.ax.draw_artist(artist)
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()

    def show(self, fps: float) -> None:
        import matplotlib.pyplot as plt

        self.figure.canvas.draw_idle()
        plt.pause(1.0 / fps)

    def close(self) -> None:
        if self.interactive:
            import matplotlib.pyplot as plt

            plt.close(self.figure)


def _set_path(line, path) -> None:
    if path is None or len(path) == 0:
        line.set_data([], [])
        return
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    line.set_data(p[:, 0], p[:, 1])


def _set_paths(line, paths: Sequence[np.ndarray] | None) -> None:
    """Many polylines in one artist, separated by NaN (one draw call)."""
    if not paths:
        line.set_data([], [])
        return
    pieces = []
    for path in paths:
        p = np.asarray(path, dtype=float).reshape(-1, 2)
        pieces.append(p)
        pieces.append(np.full((1, 2), np.nan))
    joined = np.concatenate(pieces)
    line.set_data(joined[:, 0], joined[:, 1])
