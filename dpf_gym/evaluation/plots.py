"""Figures of a comparison, after the paper's: Fig. 4, 5, 7, 8 and metric box plots.

All figures use matplotlib's object API on an Agg canvas (no pyplot state, no display) and
follow the paper's legend: start orange, goal green, static blocks black, moving obstacles
blue with velocity arrows, planned path red, executed path black dotted, path-net grey
dotted, switches magenta crosses.

The potential field (:func:`potential_field`) is built with the D-PF agent's field code,
:mod:`dpf_gym.planning.fields` (its distance field and Khatib repulsion, with the D-PF
agent's parameters where it defines them), when that module exists; otherwise it is the
standard Khatib field computed here from the map prior (:func:`khatib_field`): a quadratic
attraction to the goal plus ``0.5 * k_rep * (1/d - 1/d0)^2`` for ``d < d0`` from every static
block (distance from :func:`dpf_gym.grid.clearance_grid`) and every perceived moving
obstacle. Figures show ``log(1 + U)``, since the repulsion dwarfs the attraction slope.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from dpf_gym.evaluation.records import OUTCOMES, EpisodeRecord
from dpf_gym.evaluation.trace import EpisodeTrace, Frame
from dpf_gym.grid import clearance_grid

__all__ = [
    "khatib_field",
    "potential_field",
    "plot_metric_boxes",
    "plot_potential_heatmap",
    "plot_potential_surface",
    "plot_snapshots",
    "plot_static_paths",
    "plot_success_heatmap",
    "plot_success_vs_factor",
]

_BLUE = "#1f5fbf"
_OBSTACLE_BLUE = "#4f8fe0"
_OUTCOME_COLOURS = {
    "success": "#2ca02c",
    "collision": "#d62728",
    "timeout": "#ff7f0e",
    "stuck": "#7f7f7f",
}


def new_figure(width_in: float, height_in: float, dpi: int = 100):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width_in, height_in), dpi=dpi)
    FigureCanvasAgg(figure)
    return figure


def save_figure(figure, path: Path) -> Path:
    figure.savefig(path, bbox_inches="tight")
    return path


# -- potential field --------------------------------------------------------------------------
def _grid_centres_cm(map_prior: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    rows, cols = np.shape(map_prior["occupancy"])
    resolution = float(map_prior["resolution_cm"])
    origin = np.asarray(map_prior["origin_cm"], dtype=float)
    x = origin[0] + (np.arange(cols) + 0.5) * resolution
    y = origin[1] + (np.arange(rows) + 0.5) * resolution
    return np.meshgrid(x, y)


def _khatib_repulsion(distance_m: np.ndarray, influence_m: float, k_rep: float) -> np.ndarray:
    with np.errstate(divide="ignore"):
        inverse = 1.0 / np.maximum(distance_m, 0.0)
    repulsion = 0.5 * k_rep * (inverse - 1.0 / influence_m) ** 2
    return np.where(distance_m < influence_m, repulsion, 0.0)


def khatib_field(
    map_prior: Mapping[str, Any],
    goal_cm: Sequence[float],
    obstacles: tuple[np.ndarray, np.ndarray] | None = None,
    influence_cm: float = 40.0,
    k_att: float = 1.0,
    k_rep: float = 0.05,
) -> np.ndarray:
    """The standard (Khatib) potential on the map prior's grid, distances in metres.

    ``U = 0.5 k_att |x - goal|^2 + sum over obstacles of 0.5 k_rep (1/d - 1/d0)^2 [d < d0]``,
    ``d`` the distance to the obstacle's surface, ``d0 = influence_cm``. Static blocks (and
    the map edge) are one obstacle, ``d`` from an exact Euclidean distance transform; each
    perceived moving obstacle ``(centres (k,2) cm, radii (k,) cm)`` is a disc. Inside an
    obstacle the potential is infinite.
    """
    occupancy = np.asarray(map_prior["occupancy"], dtype=bool)
    resolution = float(map_prior["resolution_cm"])
    xs, ys = _grid_centres_cm(map_prior)
    goal = np.asarray(goal_cm, dtype=float)
    attraction = 0.5 * k_att * ((np.hypot(xs - goal[0], ys - goal[1])) / 100.0) ** 2
    static_cm = clearance_grid(occupancy, resolution)  # the map edge repels too
    field = attraction + _khatib_repulsion(static_cm / 100.0, influence_cm / 100.0, k_rep)
    if obstacles is not None:
        centres, radii = obstacles
        for (cx, cy), radius in zip(np.reshape(centres, (-1, 2)), np.ravel(radii), strict=True):
            surface_cm = np.hypot(xs - cx, ys - cy) - radius
            field = field + _khatib_repulsion(surface_cm / 100.0, influence_cm / 100.0, k_rep)
    return field


def _dpf_field_params() -> dict[str, float]:
    """``k_rep_cm2``, ``d0_cm`` and ``rho_min_cm`` of the D-PF agent's defaults, if it has them."""
    try:
        from dpf_gym.agents import AGENTS

        params = AGENTS["dpf"].Params()
    except Exception:  # noqa: BLE001 - no D-PF agent (yet): the figure's defaults are used
        return {}
    names = ("k_rep_cm2", "d0_cm", "static_d0_cm", "rho_min_cm")
    return {name: float(getattr(params, name)) for name in names if hasattr(params, name)}


def potential_field(
    map_prior: Mapping[str, Any],
    goal_cm: Sequence[float],
    obstacles: tuple[np.ndarray, np.ndarray] | None = None,
    attraction_per_cm: float = 0.003,
) -> tuple[np.ndarray, str]:
    """The potential shown in the figures and where it comes from: ``(field, source)``.

    With :mod:`dpf_gym.planning.fields` (the D-PF agent's field code): its static distance
    field and Khatib ``repulsive_potential`` of the robot's surface clearance, with the D-PF
    agent's ``k_rep_cm2`` / ``d0_cm`` where it defines them, plus the same potential around
    each perceived moving obstacle and a conic attraction ``attraction_per_cm * |x - goal|``
    (D-PF attracts to a look-ahead point on its path, not to the goal; the cone shows the
    overall slope). Without that module: :func:`khatib_field`.
    """
    try:
        from dpf_gym.planning.fields import repulsive_potential, static_field
    except ImportError:
        return khatib_field(map_prior, goal_cm, obstacles), "Khatib field (evaluation.plots)"
    params = {"k_rep_cm2": 400.0, "d0_cm": 30.0, "rho_min_cm": 0.5}
    agent_params = _dpf_field_params()
    params.update(agent_params)
    # static blocks may have their own influence distance (D-PF's static_d0_cm)
    static_d0 = params.get("static_d0_cm", params["d0_cm"])
    robot_radius = float(map_prior.get("robot_radius_cm", 0.0))
    layer = static_field(
        np.asarray(map_prior["occupancy"], dtype=bool),
        float(map_prior["resolution_cm"]),
        np.asarray(map_prior["origin_cm"], dtype=float),
    )
    field = repulsive_potential(
        layer.clearance_cm - robot_radius,
        params["k_rep_cm2"],
        static_d0,
        params["rho_min_cm"],
    )
    xs, ys = _grid_centres_cm(map_prior)
    if obstacles is not None:
        centres, radii = obstacles
        for (cx, cy), radius in zip(np.reshape(centres, (-1, 2)), np.ravel(radii), strict=True):
            surface_cm = np.hypot(xs - cx, ys - cy) - radius - robot_radius
            field = field + repulsive_potential(
                surface_cm, params["k_rep_cm2"], params["d0_cm"], params["rho_min_cm"]
            )
    goal = np.asarray(goal_cm, dtype=float)
    field = field + attraction_per_cm * np.hypot(xs - goal[0], ys - goal[1])
    origin = "D-PF parameters" if agent_params else "default parameters"
    return field, (
        f"dpf_gym.planning.fields, {origin}: k_rep={params['k_rep_cm2']:g} cm², "
        f"d0={static_d0:g} cm (static), {params['d0_cm']:g} cm (moving)"
    )


def _display_field(field: np.ndarray) -> np.ndarray:
    """``log(1 + U)``: the repulsion near blocks is orders of magnitude above the attraction
    slope, and a log scale shows both (infinite values are set to the largest finite one)."""
    finite = field[np.isfinite(field)]
    top = float(finite.max()) if finite.size else 0.0
    return np.log1p(np.maximum(np.where(np.isfinite(field), field, top), 0.0))


# -- drawing helpers -----------------------------------------------------------------------------
def draw_map(ax, map_prior: Mapping[str, Any], inflated: bool = True) -> None:
    from matplotlib.colors import ListedColormap

    occupancy = np.asarray(map_prior["occupancy"], dtype=bool)
    width, height = float(map_prior["width_cm"]), float(map_prior["height_cm"])
    layer = occupancy.astype(np.uint8) * 2
    if inflated:
        layer = np.where(np.asarray(map_prior["inflated"]) & ~occupancy, 1, layer)
    cmap = ListedColormap(["white", "#e4e4e4", "black"])
    ax.imshow(
        layer,
        origin="lower",
        extent=(0, width, 0, height),
        cmap=cmap,
        vmin=0,
        vmax=2,
        interpolation="nearest",
    )
    ax.set_xlim(0, width)
    ax.set_ylim(0, height)
    ax.set_aspect("equal")


def draw_endpoints(ax, start_cm, goal_cm) -> None:
    ax.scatter([start_cm[0]], [start_cm[1]], s=70, color="orange", zorder=6, label="start")
    ax.scatter([goal_cm[0]], [goal_cm[1]], s=70, color="green", zorder=6, label="goal")


def draw_polyline(ax, path, **style) -> None:
    if path is None or len(path) == 0:
        return
    points = np.asarray(path, dtype=float).reshape(-1, 2)
    ax.plot(points[:, 0], points[:, 1], **style)


def draw_polylines(ax, paths, **style) -> None:
    if not paths:
        return
    label = style.pop("label", None)
    for index, path in enumerate(paths):
        draw_polyline(ax, path, label=label if index == 0 else None, **style)


# -- Fig. 7 -------------------------------------------------------------------------------------
def plot_static_paths(traces: Mapping[str, EpisodeTrace], path: Path, env_id: str = "") -> Path:
    """Fig. 7: (a) the static map, then each agent's planned (red) and executed (black
    dotted) path of the same seed."""
    first = next(iter(traces.values()))
    prior = first.map_prior
    aspect = float(prior["height_cm"]) / float(prior["width_cm"])
    panels = len(traces) + 1
    columns = 2 if panels > 1 else 1
    rows = (panels + columns - 1) // columns
    panel_width = 5.2
    figure = new_figure(panel_width * columns, rows * (panel_width * aspect + 0.7))
    axes = figure.subplots(rows, columns, squeeze=False).ravel()
    letters = "abcdefghijklmnop"
    draw_map(axes[0], prior)
    draw_endpoints(axes[0], first.start_cm, first.goal_cm)
    axes[0].set_title(f"({letters[0]}) static map, seed {first.record.seed}")
    for index, (agent, trace) in enumerate(traces.items(), start=1):
        ax = axes[index]
        draw_map(ax, prior)
        draw_polyline(
            ax, trace.first_plan.get("planned_path_cm"), color="red", lw=1.4, label="planned"
        )
        draw_polyline(ax, trace.positions_cm, color="black", ls=":", lw=1.8, label="executed")
        draw_endpoints(ax, trace.start_cm, trace.goal_cm)
        record = trace.record
        ax.set_title(
            f"({letters[index % len(letters)]}) {agent}: {record.outcome}, "
            f"{record.path_length_cm:.0f} cm, {record.nodes_expanded} nodes"
        )
    for ax in axes[panels:]:
        ax.set_visible(False)
    handles, labels = axes[min(1, panels - 1)].get_legend_handles_labels()
    figure.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8)
    figure.suptitle(f"Executed paths on {env_id}" if env_id else "Executed paths")
    return save_figure(figure, path)


# -- Fig. 5 -------------------------------------------------------------------------------------
def _busiest_step(trace: EpisodeTrace) -> int:
    counts = [len(radii) for _, _, radii in trace.obstacles]
    return int(np.argmax(counts)) if counts else 0


def plot_potential_heatmap(trace: EpisodeTrace, path: Path, step: int | None = None) -> Path:
    """Fig. 5: the potential field with the moving obstacles the robot perceives at ``step``
    (default: the step where it perceives the most), as a heat map."""
    step = _busiest_step(trace) if step is None else step
    centres, velocities, radii = trace.obstacles[step]
    field, source = potential_field(trace.map_prior, trace.goal_cm, (centres, radii))
    prior = trace.map_prior
    width, height = float(prior["width_cm"]), float(prior["height_cm"])
    figure = new_figure(7.0, 7.0 * height / width + 0.8)
    ax = figure.add_subplot()
    image = ax.imshow(
        _display_field(field),
        origin="lower",
        extent=(0, width, 0, height),
        cmap="inferno",
        interpolation="bilinear",
    )
    figure.colorbar(image, ax=ax, shrink=0.8, label="log(1 + potential)")
    from matplotlib.patches import Circle

    for (cx, cy), radius in zip(centres, radii, strict=True):
        ax.add_patch(Circle((cx, cy), radius, fill=False, ec=_OBSTACLE_BLUE, lw=1.5))
    if len(centres):
        ax.quiver(
            centres[:, 0],
            centres[:, 1],
            velocities[:, 0],
            velocities[:, 1],
            color="#7fb2ff",
            angles="xy",
            scale_units="xy",
            scale=0.25,
            width=0.006,
        )
    draw_polyline(ax, trace.first_plan.get("planned_path_cm"), color="red", lw=1.2, label="planned")
    draw_polyline(
        ax, trace.positions_cm[: step + 1], color="white", ls=":", lw=1.6, label="executed"
    )
    robot = trace.positions_cm[step]
    ax.scatter([robot[0]], [robot[1]], s=50, color=_BLUE, ec="white", zorder=6, label="robot")
    draw_endpoints(ax, trace.start_cm, trace.goal_cm)
    ax.set_xlim(0, width)
    ax.set_ylim(0, height)
    ax.set_title(
        f"Potential field with {len(radii)} perceived moving obstacles, "
        f"t = {step * trace.control_dt_s:.1f} s",
        fontsize=10,
    )
    ax.legend(loc="lower right", fontsize=7)
    ax.set_xlabel(source, fontsize=7)
    return save_figure(figure, path)


# -- Fig. 4 -------------------------------------------------------------------------------------
def plot_potential_surface(
    map_prior: Mapping[str, Any], goal_cm: Sequence[float], path: Path, max_cells: int = 120
) -> Path:
    """Fig. 4: the static potential field, (b) as a 2-D map and (c) as a 3-D surface."""
    field, source = potential_field(map_prior, goal_cm)
    shown = _display_field(field)
    width, height = float(map_prior["width_cm"]), float(map_prior["height_cm"])
    figure = new_figure(12.0, 5.0)
    ax2d = figure.add_subplot(1, 2, 1)
    image = ax2d.imshow(
        shown,
        origin="lower",
        extent=(0, width, 0, height),
        cmap="viridis",
        interpolation="bilinear",
    )
    ax2d.scatter([goal_cm[0]], [goal_cm[1]], s=60, color="green", ec="white", zorder=5)
    ax2d.set_title("(b) 2-D field, log(1 + U)")
    figure.colorbar(image, ax=ax2d, shrink=0.7)
    ax3d = figure.add_subplot(1, 2, 2, projection="3d")
    stride = max(1, int(np.ceil(max(shown.shape) / max_cells)))
    xs, ys = _grid_centres_cm(map_prior)
    ax3d.plot_surface(
        xs[::stride, ::stride],
        ys[::stride, ::stride],
        shown[::stride, ::stride],
        cmap="viridis",
        linewidth=0,
        antialiased=False,
        rcount=shown[::stride].shape[0],
        ccount=shown[:, ::stride].shape[1],
    )
    ax3d.set_xlabel("x (cm)")
    ax3d.set_ylabel("y (cm)")
    ax3d.set_title("(c) 3-D field")
    ax3d.view_init(elev=45, azim=-120)
    figure.suptitle("Potential field of the static map", fontsize=11)
    figure.text(0.5, 0.01, source, ha="center", fontsize=8)
    return save_figure(figure, path)


# -- Fig. 8 -------------------------------------------------------------------------------------
def choose_snapshots(frames: Sequence[Frame], count: int = 4) -> list[Frame]:
    """The first frame, up to ``count - 2`` frames where a switch happened, and the last;
    evenly spaced frames fill any gap."""
    if len(frames) <= count:
        return list(frames)
    chosen = {0, len(frames) - 1}
    switched = [i for i in range(1, len(frames)) if frames[i].switches > frames[i - 1].switches]
    for index in switched[: count - 2]:
        chosen.add(index)
    for index in np.linspace(0, len(frames) - 1, count + 2).round().astype(int)[1:-1]:
        if len(chosen) >= count:
            break
        chosen.add(int(index))
    return [frames[i] for i in sorted(chosen)]


def plot_snapshots(trace: EpisodeTrace, path: Path, count: int = 4) -> Path:
    """Fig. 8: snapshots of one dynamic episode with the path-net, the candidate paths, the
    selected path and the switches marked (rendered by the env)."""
    snapshots = choose_snapshots(trace.frames, count)
    columns = 2
    rows = (len(snapshots) + 1) // 2
    height_px, width_px = snapshots[0].image.shape[:2]
    figure = new_figure(12.0, rows * 6.0 * height_px / width_px + 0.6)
    axes = figure.subplots(rows, columns, squeeze=False).ravel()
    for ax, frame in zip(axes, snapshots, strict=False):
        ax.imshow(frame.image)
        ax.set_axis_off()
        ax.set_title(f"t = {frame.time_s:.1f} s, switches so far: {frame.switches}", fontsize=9)
    for ax in axes[len(snapshots) :]:
        ax.set_visible(False)
    record = trace.record
    figure.suptitle(
        f"{record.agent} on {record.env_id}, seed {record.seed}: {record.outcome}, "
        f"{record.switches} switches (magenta x), path-net grey dotted, selected path red",
        fontsize=10,
    )
    return save_figure(figure, path)


# -- box plots ----------------------------------------------------------------------------------
_BOX_METRICS = (
    ("travel_time_s", "travel time (s)", True),
    ("plan_time_s", "plan time (s)", False),
    ("nodes_expanded", "nodes expanded", False),
    ("path_length_cm", "path length (cm)", True),
    ("min_clearance_cm", "min clearance (cm)", False),
    ("smoothness", "smoothness (rad/m)", True),
)


def plot_metric_boxes(records: Sequence[EpisodeRecord], env_id: str, path: Path) -> Path:
    """Box plots of the metrics per agent on one env, plus the outcome shares as bars.

    Travel time, length and smoothness use the successful episodes only (as the tables do).
    """
    from dpf_gym.evaluation.plan import order_agents

    mine = [r for r in records if r.env_id == env_id]
    agents = order_agents(list(dict.fromkeys(r.agent for r in mine)))
    # a variant's spec on one line per part, so long specs do not run into each other
    labels = [agent.replace(":", "\n") for agent in agents]
    figure = new_figure(max(14.0, 1.1 * len(agents) * 2), 8.5)
    axes = figure.subplots(2, 4).ravel()
    for ax, (name, label, success_only) in zip(axes, _BOX_METRICS, strict=False):
        data = []
        for agent in agents:
            values = np.array(
                [
                    getattr(r, name)
                    for r in mine
                    if r.agent == agent and (not success_only or r.outcome == "success")
                ],
                dtype=float,
            )
            data.append(values[np.isfinite(values)])
        ax.boxplot(data, showmeans=True)
        ax.set_xticks(range(1, len(agents) + 1), labels, rotation=90, fontsize=7)
        ax.set_title(label + (" [success]" if success_only else ""), fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    ax = axes[len(_BOX_METRICS)]
    bottom = np.zeros(len(agents))
    for outcome in OUTCOMES:
        shares = np.array(
            [np.mean([r.outcome == outcome for r in mine if r.agent == agent]) for agent in agents]
        )
        ax.bar(labels, shares, bottom=bottom, color=_OUTCOME_COLOURS[outcome], label=outcome)
        bottom += shares
    ax.set_ylim(0, 1)
    ax.set_title("outcomes", fontsize=10)
    ax.tick_params(axis="x", rotation=90, labelsize=7)
    ax.legend(fontsize=7, loc="lower right")
    for ax in axes[len(_BOX_METRICS) + 1 :]:
        ax.set_visible(False)
    figure.suptitle(f"Metrics per agent on {env_id}")
    figure.tight_layout()
    return save_figure(figure, path)


# -- sweeps -------------------------------------------------------------------------------------
def _pooled_success(
    cells: Sequence[Mapping[str, Any]], agent: str, fixed: Mapping[str, Any]
) -> tuple[int, int]:
    """(successes, episodes) of ``agent`` over the cells whose factors match ``fixed``."""
    successes = total = 0
    for cell in cells:
        if all(cell["factors"].get(name) == value for name, value in fixed.items()):
            entry = cell["agents"].get(agent)
            if entry:
                successes += int(entry["counts"]["success"])
                total += int(entry["episodes"])
    return successes, total


def _factor_axis(values: Sequence[Any]) -> tuple[np.ndarray, list[str] | None]:
    """x positions: the values themselves when all are numbers, else 0, 1, ... with labels."""
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return np.asarray(values, dtype=float), None
    return np.arange(len(values), dtype=float), [str(v) for v in values]


def _values_of(cells: Sequence[Mapping[str, Any]], name: str) -> list[Any]:
    return list(dict.fromkeys(cell["factors"][name] for cell in cells))


def plot_success_vs_factor(
    cells: Sequence[Mapping[str, Any]],
    agents: Sequence[str],
    factor: str,
    series: str | None,
    path: Path,
) -> Path:
    """Success rate versus ``factor``, a panel per agent, a line per value of ``series``
    (other factors pooled), each with its Wilson 95% band."""
    import matplotlib

    from dpf_gym.evaluation.stats import wilson_interval

    values = _values_of(cells, factor)
    x, labels = _factor_axis(values)
    lines = _values_of(cells, series) if series else [None]
    colours = matplotlib.colormaps["viridis"](np.linspace(0.0, 0.85, max(1, len(lines))))
    columns = min(len(agents), 3)
    rows = -(-len(agents) // columns)
    figure = new_figure(4.2 * columns, 3.4 * rows)
    axes = np.atleast_1d(figure.subplots(rows, columns, squeeze=False)).ravel()
    for ax, agent in zip(axes, agents, strict=False):
        for colour, line in zip(colours, lines, strict=True):
            rates, lows, highs = [], [], []
            for value in values:
                fixed = {factor: value} if series is None else {factor: value, series: line}
                successes, total = _pooled_success(cells, agent, fixed)
                low, high = wilson_interval(successes, total)
                rates.append(successes / total if total else np.nan)
                lows.append(low)
                highs.append(high)
            label = f"{series}={line}" if series else "success"
            ax.plot(x, rates, marker="o", color=colour, label=label)
            ax.fill_between(x, lows, highs, color=colour, alpha=0.18, linewidth=0)
        if labels is not None:
            ax.set_xticks(x, labels)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel(factor)
        ax.set_ylabel("success rate")
        ax.set_title(agent, fontsize=10)
        ax.grid(alpha=0.3)
        if series:
            ax.legend(fontsize=7, loc="best")
    for ax in axes[len(agents) :]:
        ax.set_visible(False)
    figure.suptitle(f"Success versus {factor} (Wilson 95% bands)")
    figure.tight_layout()
    return save_figure(figure, path)


def plot_success_heatmap(
    cells: Sequence[Mapping[str, Any]],
    agents: Sequence[str],
    rows_factor: str,
    columns_factor: str,
    path: Path,
) -> Path:
    """A success-rate heat map per agent over two factors (others pooled), each cell
    annotated with its rate in percent."""
    row_values = _values_of(cells, rows_factor)
    column_values = _values_of(cells, columns_factor)
    columns = min(len(agents), 3)
    rows = -(-len(agents) // columns)
    figure = new_figure(3.8 * columns + 0.8, 3.2 * rows)
    axes = np.atleast_1d(figure.subplots(rows, columns, squeeze=False)).ravel()
    image = None
    for ax, agent in zip(axes, agents, strict=False):
        grid = np.full((len(row_values), len(column_values)), np.nan)
        for i, row_value in enumerate(row_values):
            for j, column_value in enumerate(column_values):
                successes, total = _pooled_success(
                    cells, agent, {rows_factor: row_value, columns_factor: column_value}
                )
                if total:
                    grid[i, j] = successes / total
        image = ax.imshow(grid, origin="lower", vmin=0.0, vmax=1.0, cmap="RdYlGn", aspect="auto")
        for i in range(grid.shape[0]):
            for j in range(grid.shape[1]):
                if np.isfinite(grid[i, j]):
                    ax.text(j, i, f"{100 * grid[i, j]:.0f}", ha="center", va="center", fontsize=8)
        ax.set_xticks(range(len(column_values)), [str(v) for v in column_values])
        ax.set_yticks(range(len(row_values)), [str(v) for v in row_values])
        ax.set_xlabel(columns_factor)
        ax.set_ylabel(rows_factor)
        ax.set_title(agent, fontsize=10)
    for ax in axes[len(agents) :]:
        ax.set_visible(False)
    if image is not None:
        figure.colorbar(image, ax=list(axes[: len(agents)]), label="success rate", shrink=0.9)
    figure.suptitle(f"Success rate (%) over {rows_factor} x {columns_factor}", y=1.03)
    return save_figure(figure, path)
