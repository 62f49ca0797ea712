"""A traffic prior: where moving bodies are usually seen on a fixed map, learnt beforehand
from an agent's own observations on ``train`` seeds (a "map of dynamics", Kucner et al.
2017; planning over one: Palmieri et al. 2017, "Kinodynamic motion planning on vector
fields using RRT*").

A robot that has worked in the same building before knows where people usually walk. The
constant-velocity prediction of the perceived bodies says nothing about bodies not yet in
view, nor about a patrolling box that will keep coming back to a corridor. A
:class:`TrafficPrior` carries that knowledge: for each 10 cm cell of a fixed map, how often
a body's centre was seen in it while the cell was in view.

**What it is learnt from.** Nothing but what an agent may see (docs/design.md, the fairness
boundary): ``map_prior`` and the observations of the agent's own episodes on ``train``
seeds. In view means what the env's tracker reports: within the tracking range and in line
of sight over the map prior's blocks. A cell's count of bodies is divided by the steps it
was in view, so the cells the learning agent passes often are not favoured over those it
seldom sees (``prior_steps`` shrinks a rarely seen cell's rate towards the map's mean).

**What it is keyed on.** The map prior's occupancy, resolution and origin: a prior applies
only to episodes on the very map it was learnt on. On any other map (random worlds,
MovingAI maps, a changed scenario) there is none and the agents that use one plan as
without it.

**What it gives.** :meth:`TrafficPrior.delay_grid`: per cell of the map prior, the time
the robot lost per cm it drove there (what ``dpf_plus`` and ``orca`` plan with). (The
density of bodies within contact reach, :meth:`TrafficPrior.rate` spread over a contact
disc, was measured as a route cost and not adopted: docs/notes/traffic_contact_field.md.)

Learning is offline and per step vectorised: the in-view cells of a robot cell are one
boolean row (compiled line-of-sight marching, computed the first time the robot stands in
that cell), and a step adds its cell's row to the view counts. Files are ``.npz`` under ``dpf_gym/data/traffic/`` (see
``scripts/learn_traffic.py``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from dpf_gym.agents.tracking import map_key

__all__ = [
    "TRAFFIC_DIR",
    "route_traffic",
    "traffic_cost_grid",
    "TrafficCounter",
    "TrafficPrior",
    "find_traffic_prior",
    "map_key",
]

#: where the shipped priors live
TRAFFIC_DIR = Path(__file__).resolve().parent.parent / "data" / "traffic"
#: the prior's cell (cm)
CELL_CM = 10.0
_UM_PER_CM = 10_000
_FORMAT = 1


@njit(cache=True)
def _view_row(occupancy, resolution, origin_x, origin_y, cell_cm, n_cols, range_cm, a, out):
    """``out[b]``: the centre of coarse cell ``b`` is within ``range_cm`` of, and in line of
    sight (over ``occupancy``) from, the centre of coarse cell ``a``. Each pair is marched
    from its lower cell index to its higher, so that the answer is the same from either
    end."""
    occ_rows, occ_cols = occupancy.shape
    step = 0.5 * resolution
    for b in range(out.shape[0]):
        lo, hi = min(a, b), max(a, b)
        ax = origin_x + (lo % n_cols + 0.5) * cell_cm
        ay = origin_y + (lo // n_cols + 0.5) * cell_cm
        bx = origin_x + (hi % n_cols + 0.5) * cell_cm
        by = origin_y + (hi // n_cols + 0.5) * cell_cm
        distance = math.hypot(bx - ax, by - ay)
        if distance > range_cm:
            out[b] = False
            continue
        marches = int(distance / step) + 1
        clear = True
        for k in range(1, marches):
            t = k / marches
            col = int(math.floor((ax + t * (bx - ax) - origin_x) / resolution))
            row = int(math.floor((ay + t * (by - ay) - origin_y) / resolution))
            if 0 <= row < occ_rows and 0 <= col < occ_cols and occupancy[row, col]:
                clear = False
                break
        out[b] = clear


def _coarse_shape(map_prior: Mapping[str, Any]) -> tuple[int, int]:
    rows, cols = np.asarray(map_prior["occupancy"]).shape
    resolution = float(map_prior["resolution_cm"])
    return (
        max(1, int(math.ceil(rows * resolution / CELL_CM))),
        max(1, int(math.ceil(cols * resolution / CELL_CM))),
    )


@dataclass
class TrafficCounter:
    """Counts, over episodes on one fixed map, the steps each coarse cell was in view and the
    bodies seen in it. Feed it every observation with :meth:`observe` (the first of an
    episode included), then :meth:`prior`.

    Args:
        map_prior: ``info["map_prior"]`` of the map.
        tracking_range_cm: how far the env's tracker sees (its ``tracking_range_cm``).
    """

    map_prior: Mapping[str, Any]
    tracking_range_cm: float = 150.0
    control_dt_s: float = 0.1
    steps: int = 0
    episodes: int = 0
    radius_sum: float = 0.0
    sightings: int = 0
    _seen: np.ndarray = field(init=False, repr=False)
    _bodies: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._occupancy = np.ascontiguousarray(self.map_prior["occupancy"], dtype=np.bool_)
        self.key = map_key(self.map_prior)
        self.shape = _coarse_shape(self.map_prior)
        self.origin = np.asarray(self.map_prior["origin_cm"], dtype=np.float64)
        # the view from each coarse cell the robot has stood in, computed the first time
        # (a whole table would be cells^2 booleans: 1.6 GB for a 20 m square map)
        self._views: dict[int, np.ndarray] = {}
        n = self.shape[0] * self.shape[1]
        self._seen = np.zeros(n, dtype=np.int64)
        self._bodies = np.zeros(n, dtype=np.int64)
        # integers, so that sums do not depend on the order episodes are added in
        self._time = np.zeros(n, dtype=np.int64)  # steps the robot spent in each cell
        self._travel = np.zeros(n, dtype=np.int64)  # what it drove there meanwhile, in um
        self._last: np.ndarray | None = None

    def _cells(self, xy: np.ndarray) -> np.ndarray:
        rows, cols = self.shape
        c = np.clip(np.floor((xy[:, 0] - self.origin[0]) / CELL_CM).astype(np.int64), 0, cols - 1)
        r = np.clip(np.floor((xy[:, 1] - self.origin[1]) / CELL_CM).astype(np.int64), 0, rows - 1)
        return r * cols + c

    def _view(self, cell: int) -> np.ndarray:
        view = self._views.get(cell)
        if view is None:
            view = np.empty(self.shape[0] * self.shape[1], dtype=np.bool_)
            _view_row(
                self._occupancy,
                float(self.map_prior["resolution_cm"]),
                float(self.origin[0]),
                float(self.origin[1]),
                CELL_CM,
                self.shape[1],
                float(self.tracking_range_cm),
                cell,
                view,
            )
            self._views[cell] = view
        return view

    def start_episode(self) -> None:
        self.episodes += 1
        self._last = None

    def observe(self, observation: Mapping[str, np.ndarray]) -> None:
        """One step's observation: its view and the bodies it tracks."""
        position = np.asarray(observation["position"], dtype=np.float64)[None, :]
        here = int(self._cells(position)[0])
        view = self._view(here)
        self._seen += view
        self.steps += 1
        if self._last is not None:  # the step just driven, charged to where it began
            came_from = int(self._cells(self._last[None, :])[0])
            self._time[came_from] += 1
            step_cm = float(np.hypot(*(position[0] - self._last)))
            self._travel[came_from] += int(round(step_cm * _UM_PER_CM))
        self._last = position[0].copy()
        mask = np.asarray(observation["obstacles_mask"]) > 0.5
        if not mask.any():
            return
        centres = position + np.asarray(observation["obstacles_rel_pos"], dtype=np.float64)[mask]
        cells = self._cells(centres)
        cells = cells[view[cells]]  # consistent with the view counts
        np.add.at(self._bodies, cells, 1)
        self.radius_sum += float(np.asarray(observation["obstacles_radius"])[mask].sum())
        self.sightings += int(mask.sum())

    def prior(self, **meta: Any) -> TrafficPrior:
        rows, cols = self.shape
        mean_radius = self.radius_sum / self.sightings if self.sightings else 0.0
        return TrafficPrior(
            key=self.key,
            seen=self._seen.reshape(rows, cols).copy(),
            bodies=self._bodies.reshape(rows, cols).copy(),
            body_radius_cm=mean_radius,
            meta={"steps": self.steps, "episodes": self.episodes, **meta},
            time_s=self._time.reshape(rows, cols) * self.control_dt_s,
            travel_cm=self._travel.reshape(rows, cols) / _UM_PER_CM,
        )

    def merge(self, other: TrafficCounter) -> None:
        """Add another counter's counts (same map), e.g. from another worker."""
        if other.key != self.key:
            raise ValueError("TrafficCounter.merge: the counters are of different maps")
        self._seen += other._seen
        self._bodies += other._bodies
        self._time += other._time
        self._travel += other._travel
        self.steps += other.steps
        self.episodes += other.episodes
        self.radius_sum += other.radius_sum
        self.sightings += other.sightings


@dataclass
class TrafficPrior:
    """A learnt traffic prior of one map (see the module). ``seen``, ``bodies``, ``time_s``
    and ``travel_cm`` are per ``CELL_CM`` cell, row 0 at the map's origin."""

    key: str
    seen: np.ndarray
    bodies: np.ndarray
    body_radius_cm: float
    meta: dict[str, Any]
    time_s: np.ndarray
    travel_cm: np.ndarray
    #: the file it was read from ("" when learnt in this process), for messages
    source: str = ""

    def rate(self, prior_steps: float = 100.0) -> np.ndarray:
        """Bodies seen per step in view, per coarse cell. A cell seen for few steps is
        shrunk towards the map's mean rate (over the cells ever in view) by ``prior_steps``
        pseudo-steps at that rate: a cell never seen is assumed as busy as the average,
        neither free nor busy (the Gamma-Poisson posterior mean)."""
        seen = self.seen > 0
        mean = self.bodies.sum() / self.seen.sum() if seen.any() else 0.0
        k = float(prior_steps)
        return (
            (self.bodies + k * mean) / (self.seen + k)
            if k > 0
            else np.where(seen, self.bodies / np.maximum(self.seen, 1), 0.0)
        )

    def delay_grid(
        self, map_prior: Mapping[str, Any], max_speed_cm_s: float, prior_cm: float = 200.0
    ) -> np.ndarray:
        """Per cell of ``map_prior``: the time the robot lost per cm it drove there, in cm at
        ``max_speed_cm_s`` (``max_speed * time / distance - 1``, at least 0). A cell driven
        through for few cm is shrunk towards the map's mean by ``prior_cm`` pseudo-cm at
        the mean pace (with 0, a cell never driven through loses nothing)."""
        self._check_map(map_prior)
        total = self.travel_cm.sum()
        pace = self.time_s.sum() / total if total > 0 else 1.0 / max_speed_cm_s
        k = float(prior_cm)
        driven = self.travel_cm + k
        ratio = np.divide(
            self.time_s + k * pace, driven, out=np.zeros_like(driven), where=driven > 0
        )
        lost = np.where(driven > 0, max_speed_cm_s * ratio - 1.0, 0.0)  # never driven: none
        return self._to_map(np.maximum(lost, 0.0), map_prior)

    def _check_map(self, map_prior: Mapping[str, Any]) -> None:
        where = self.source or "TrafficPrior"
        if map_key(map_prior) != self.key:
            raise ValueError(
                f"{where}: the prior was learnt on another map "
                f"(key {self.key[:12]}..., this map's {map_key(map_prior)[:12]}...)"
            )
        expected = _coarse_shape(map_prior)
        if self.seen.shape != expected:
            raise ValueError(
                f"{where}: a {self.seen.shape[0]}x{self.seen.shape[1]} grid of {CELL_CM:g} cm "
                f"cells does not fit this map ({expected[0]}x{expected[1]} cells); relearn it "
                "with scripts/learn_traffic.py"
            )

    @staticmethod
    def _to_map(coarse: np.ndarray, map_prior: Mapping[str, Any]) -> np.ndarray:
        rows, cols = np.asarray(map_prior["occupancy"]).shape
        resolution = float(map_prior["resolution_cm"])
        r = np.minimum((np.arange(rows) + 0.5) * resolution // CELL_CM, coarse.shape[0] - 1)
        c = np.minimum((np.arange(cols) + 0.5) * resolution // CELL_CM, coarse.shape[1] - 1)
        return np.ascontiguousarray(coarse[np.ix_(r.astype(np.int64), c.astype(np.int64))])

    def save(self, path: str | Path) -> None:
        np.savez_compressed(
            path,
            format=np.array(_FORMAT),
            key=np.array(self.key),
            seen=self.seen,
            bodies=self.bodies,
            body_radius_cm=np.array(self.body_radius_cm),
            meta=np.array(json.dumps(self.meta, sort_keys=True)),
            time_s=self.time_s,
            travel_cm=self.travel_cm,
        )

    @classmethod
    def load(cls, path: str | Path) -> TrafficPrior:
        """Read a prior written by :meth:`save`; a missing, corrupt or foreign file is
        refused by name."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                if int(data["format"]) != _FORMAT:
                    raise ValueError(f"format {int(data['format'])}, expected {_FORMAT}")
                prior = cls(
                    key=str(data["key"]),
                    seen=np.asarray(data["seen"], dtype=np.int64),
                    bodies=np.asarray(data["bodies"], dtype=np.int64),
                    body_radius_cm=float(data["body_radius_cm"]),
                    meta=json.loads(str(data["meta"])),
                    time_s=np.asarray(data["time_s"], dtype=np.float64),
                    travel_cm=np.asarray(data["travel_cm"], dtype=np.float64),
                    source=str(path),
                )
        except FileNotFoundError:
            raise FileNotFoundError(
                f"no traffic prior at {path}: learn one with scripts/learn_traffic.py"
            ) from None
        except Exception as exc:  # zip, key or value errors of a damaged file
            raise ValueError(
                f"{path} is not a readable traffic prior ({exc}); relearn it with "
                "scripts/learn_traffic.py"
            ) from exc
        _check_arrays(prior, path)
        return prior


#: no count or sum of a real prior comes near this (2**53: where float64 stops counting)
_MOST = 2.0**53


def _check_arrays(prior: TrafficPrior, path: Path) -> None:
    """Refuse a prior whose grids disagree in shape or hold values no learner writes."""
    grids = {
        "seen": prior.seen,
        "bodies": prior.bodies,
        "time_s": prior.time_s,
        "travel_cm": prior.travel_cm,
    }
    shapes = {name: grid.shape for name, grid in grids.items()}
    if len(set(shapes.values())) != 1 or prior.seen.ndim != 2:
        raise ValueError(f"{path}: its grids differ in shape or are not 2-D ({shapes}); relearn it")
    for name, grid in grids.items():
        bad = ~np.isfinite(grid) | (grid < 0) | (grid > _MOST)
        if bad.any():
            row, col = np.argwhere(bad)[0]
            raise ValueError(
                f"{path}: {name} holds {grid[row, col].item()!r} at cell ({row}, {col}) (every count "
                "and sum is finite, >= 0 and below 2**53); relearn it with scripts/learn_traffic.py"
            )
    if not (math.isfinite(prior.body_radius_cm) and prior.body_radius_cm >= 0):
        raise ValueError(f"{path}: body_radius_cm is {prior.body_radius_cm!r}; relearn it")


_found: dict[str, TrafficPrior | None] = {}


def find_traffic_prior(map_prior: Mapping[str, Any], directory: Path | None = None):
    """The shipped prior (under ``directory``, default :data:`TRAFFIC_DIR`) learnt on this
    very map, or ``None`` (cached per map)."""
    directory = TRAFFIC_DIR if directory is None else directory
    key = map_key(map_prior)
    cache_key = f"{directory}:{key}"
    if cache_key not in _found:
        found = None
        for path in sorted(Path(directory).glob("*.npz")):
            prior = TrafficPrior.load(path)
            if prior.key == key:
                found = prior
                break
        _found[cache_key] = found
    return _found[cache_key]


_grids: dict[tuple, np.ndarray | None] = {}


def traffic_cost_grid(
    static_map: Any, weight: float, shrink: float, max_speed_cm_s: float
) -> np.ndarray | None:
    """``weight`` times the shipped prior's delay grid of ``static_map``'s map (a
    :class:`~dpf_gym.agents.tracking.StaticMap`; the time lost per cm in cm at
    ``max_speed_cm_s``, :meth:`TrafficPrior.delay_grid` with ``shrink`` pseudo-cm), or
    ``None`` where no prior was learnt on that map. Cached per map and parameters."""
    key = (static_map.map_key, float(weight), float(shrink), float(max_speed_cm_s))
    if key not in _grids:
        learnt = find_traffic_prior(static_map.prior)
        grid = None
        if learnt is not None:
            grid = float(weight) * learnt.delay_grid(static_map.prior, max_speed_cm_s, shrink)
        if len(_grids) >= 8:
            _grids.pop(next(iter(_grids)))
        _grids[key] = grid
    return _grids[key]


def route_traffic(
    static_map: Any, weight: float, shrink: float, max_speed_cm_s: float
) -> np.ndarray | None:
    """:func:`traffic_cost_grid`, or ``None`` when ``weight`` is 0 (off)."""
    if weight <= 0.0:
        return None
    return traffic_cost_grid(static_map, weight, shrink, max_speed_cm_s)
