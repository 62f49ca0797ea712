"""The picture of a failure: the whole map and a close-up around the robot at its last step."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dpf_gym.evaluation.explain_causes import Cause, FailureState, body_gaps, heading_cm_s

__all__ = ["PICTURE_NEAR_CM", "PREDICTION_S", "plot_failure"]

#: seconds of constant-velocity prediction drawn for each body near the robot
PREDICTION_S = 2.5
#: bodies whose surface is within this of the robot's get a prediction in the picture (cm)
PICTURE_NEAR_CM = 150.0

_ROBOT_BLUE = "#1f5fbf"
_OBSTACLE_BLUE = "#4f8fe0"
_CULPRIT = "magenta"


def _body_patch(state: FailureState, k: int, centre: np.ndarray, **style):
    from matplotlib.patches import Circle, Rectangle

    hx, hy = state.body_half_extent_cm[k]
    if state.body_is_circle[k]:
        return Circle(tuple(centre), hx, **style)
    return Rectangle((centre[0] - hx, centre[1] - hy), 2 * hx, 2 * hy, **style)


def _draw_robot(ax, state: FailureState) -> None:
    """The robot, its heading arrow and where it will be in :data:`PREDICTION_S` seconds."""
    from matplotlib.patches import Circle

    robot = state.robot_cm
    ax.add_patch(
        Circle(
            tuple(robot), state.robot_radius_cm, fc=_ROBOT_BLUE, ec="black", lw=1.0, alpha=0.9,
            zorder=6, label="robot",
        )
    )  # fmt: skip
    heading = heading_cm_s(state)
    ax.quiver(
        [robot[0]], [robot[1]], [heading[0]], [heading[1]], color="black", angles="xy",
        scale_units="xy", scale=0.25, width=0.005, zorder=8,
    )  # fmt: skip
    ahead = robot + PREDICTION_S * heading
    ax.plot([robot[0], ahead[0]], [robot[1], ahead[1]], "--", color="black", lw=1.0, zorder=6)
    ax.add_patch(
        Circle(tuple(ahead), state.robot_radius_cm, fill=False, ec="black", ls="--", lw=1.0)
    )


def _draw_bodies(ax, state: FailureState, cause: Cause, zoom: bool) -> None:
    """Every moving body with its velocity arrow; those near the robot with their predicted
    motion; the body the cause names outlined."""
    gaps = body_gaps(state) if state.body_half_extent_cm.shape[0] else np.zeros(0)
    times = np.linspace(0.0, PREDICTION_S, 11)
    predicted = False
    for k in range(len(gaps)):
        centre = state.body_positions_cm[-1, k]
        velocity = state.body_velocities_cm_s[-1, k]
        culprit = cause.body == k
        near = gaps[k] <= PICTURE_NEAR_CM
        ax.add_patch(
            _body_patch(
                state, k, centre, fc=_OBSTACLE_BLUE, alpha=0.75 if near else 0.35,
                ec=_CULPRIT if culprit else "none", lw=2.0, zorder=5,
                label="moving body" if k == 0 else None,
            )
        )  # fmt: skip
        ax.quiver(
            [centre[0]], [centre[1]], [velocity[0]], [velocity[1]], color=_ROBOT_BLUE,
            angles="xy", scale_units="xy", scale=0.25, width=0.006, zorder=7,
        )  # fmt: skip
        if near:
            track = centre + times[:, None] * velocity
            ax.plot(
                track[:, 0], track[:, 1], "--", color=_ROBOT_BLUE, lw=1.2, zorder=5,
                label=f"next {PREDICTION_S:g} s at constant velocity" if not predicted else None,
            )  # fmt: skip
            predicted = True
            ax.add_patch(
                _body_patch(
                    state, k, track[-1], fill=False, ec=_OBSTACLE_BLUE, ls="--", lw=1.0, zorder=5
                )
            )
        if zoom or near:
            ax.annotate(
                str(k), tuple(centre), xytext=(4, 4), textcoords="offset points", fontsize=8,
                color=_CULPRIT if culprit else _ROBOT_BLUE, zorder=9,
            )  # fmt: skip


def _frame(ax, state: FailureState, zoom: bool) -> None:
    """The panel's limits, title and labels: the whole map, or 160 cm around the robot."""
    robot = state.robot_cm
    if zoom:
        half = 80.0
        width, height = float(state.map_prior["width_cm"]), float(state.map_prior["height_cm"])
        x0 = min(max(robot[0] - half, 0.0), max(width - 2 * half, 0.0))
        y0 = min(max(robot[1] - half, 0.0), max(height - 2 * half, 0.0))
        ax.set_xlim(x0, min(x0 + 2 * half, width))
        ax.set_ylim(y0, min(y0 + 2 * half, height))
        ax.set_title(
            f"close-up; dashed: robot and bodies in {PREDICTION_S:g} s at constant velocity\n"
            "magenta outline: the body the cause names",
            fontsize=8,
        )
    else:
        ax.set_title("map", fontsize=9)
    ax.set_xlabel("x (cm)", fontsize=8)
    ax.tick_params(labelsize=7)


def _draw_panel(ax, state: FailureState, cause: Cause, zoom: bool) -> None:
    from dpf_gym.evaluation.plots import draw_endpoints, draw_map, draw_polyline, draw_polylines

    draw_map(ax, state.map_prior)
    draw_polylines(
        ax, state.plan.get("candidate_paths_cm"), color="0.45", ls=":", lw=1.0, label="candidates"
    )
    draw_polyline(ax, state.plan.get("planned_path_cm"), color="red", lw=1.5, label="planned path")
    draw_polyline(ax, state.positions_cm, color="black", ls=":", lw=1.8, label="executed")
    draw_endpoints(ax, state.start_cm, state.goal_cm)
    _draw_robot(ax, state)
    _draw_bodies(ax, state, cause, zoom)
    _frame(ax, state, zoom)


def plot_failure(state: FailureState, cause: Cause, path: str | Path) -> Path:
    """Draw the moment of failure: the whole map and a close-up around the robot."""
    from dpf_gym.evaluation.plots import new_figure, save_figure

    prior = state.map_prior
    aspect = float(prior["height_cm"]) / float(prior["width_cm"])
    figure = new_figure(11.0, max(5.0 * min(aspect, 1.4), 3.0) + 1.4)
    full, zoom = figure.subplots(1, 2, gridspec_kw={"width_ratios": [1.0, 0.75]})
    _draw_panel(full, state, cause, zoom=False)
    _draw_panel(zoom, state, cause, zoom=True)
    handles, labels = full.get_legend_handles_labels()
    figure.legend(handles, labels, loc="lower center", ncol=min(len(labels), 5), fontsize=8)
    r = state.record
    figure.suptitle(
        f"{r.agent} on {r.env_id}, seed {r.seed}: {r.outcome} at t = {r.travel_time_s:.1f} s\n"
        f"{cause.line}",
        fontsize=10,
    )
    return save_figure(figure, Path(path))
