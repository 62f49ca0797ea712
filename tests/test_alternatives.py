"""Candidate paths, the path-net, smoothing and potential fields of :mod:`dpf_gym.planning`.

Bounds are checked with independent references: overlap with a KD-tree over densely
resampled polylines, collision-freedom by sampling segments every 0.05 cell, the shortest
cost against A*.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from scipy.spatial import cKDTree

import dpf_gym  # noqa: F401
from dpf_gym.grid import inflate, make_map_prior
from dpf_gym.planning import (
    distance_field,
    first_conflict,
    polyline_length,
    repulsive_potential,
    resample_polyline,
    segment_is_free,
    shortcut_path,
    shortest_path,
    stamp_discs,
    static_field,
)
from dpf_gym.planning.alternatives import build_path_net, candidate_paths, path_overlap

MARGIN_CM = 2.0


def _prior(env_id: str, seed: int = 0):
    env = gym.make(env_id)
    obs, info = env.reset(seed=seed)
    env.close()
    prior = info["map_prior"]
    free = ~inflate(prior["occupancy"], prior["robot_radius_cm"] + MARGIN_CM, 1.0)
    return prior, free, obs["position"].astype(float), obs["goal"].astype(float)


def _cell(prior, xy):
    return int(xy[1] // prior["resolution_cm"]), int(xy[0] // prior["resolution_cm"])


@pytest.fixture(scope="module", params=["dpf_gym/Static300x150-v0", "dpf_gym/Dynamic600x600-v0"])
def scenario(request):
    prior, free, start, goal = _prior(request.param)
    candidates = candidate_paths(
        free, _cell(prior, start), _cell(prior, goal), prior, start_cm=start, goal_cm=goal
    )
    return request.param, prior, free, start, goal, candidates


def _dense(polyline: np.ndarray, spacing: float) -> np.ndarray:
    pieces = []
    for a, b in zip(polyline[:-1], polyline[1:]):
        n = max(int(math.ceil(np.hypot(*(b - a)) / spacing)), 1)
        pieces.append(a + np.linspace(0, 1, n, endpoint=False)[:, None] * (b - a))
    pieces.append(polyline[-1:])
    return np.concatenate(pieces)


def _reference_shared(a: np.ndarray, b: np.ndarray, tube: float) -> float:
    """Fraction of a's length within tube of b: KD-tree over b sampled every 0.05 cm."""
    points = _dense(a, 0.1)
    tree = cKDTree(_dense(b, 0.05))
    distance, _ = tree.query(points)
    steps = np.hypot(*np.diff(points, axis=0).T)
    inside = distance <= tube
    shared = np.sum(steps * 0.5 * (inside[:-1].astype(float) + inside[1:]))
    return shared / np.sum(steps)


def _segment_samples_free(free: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
    points = _dense(np.stack([a, b]), 0.05)
    rows = np.floor(points[:, 1]).astype(int)
    cols = np.floor(points[:, 0]).astype(int)
    inside = (rows >= 0) & (rows < free.shape[0]) & (cols >= 0) & (cols < free.shape[1])
    return bool(inside.all() and free[rows, cols].all())


# --------------------------------------------------------------------------- candidates


def test_candidates_diverse_alternatives_exist(scenario):
    env_id, *_rest, candidates = scenario
    expected = 2 if "300x150" in env_id else 5
    assert len(candidates.paths_cm) >= expected  # the 600x600 map has many corridors
    assert len(candidates.paths_cm) <= 6  # shortest + K=5


def test_candidates_start_at_start_and_end_at_goal(scenario):
    _env, _prior, _free, start, goal, candidates = scenario
    for path in candidates.paths_cm:
        np.testing.assert_allclose(path[0], start)
        np.testing.assert_allclose(path[-1], goal)


def test_shortest_candidate_is_optimal(scenario):
    _env, prior, free, start, goal, candidates = scenario
    astar = shortest_path(free, _cell(prior, start), _cell(prior, goal), method="astar")
    assert candidates.grid_costs_cm[0] == pytest.approx(astar.cost)
    assert np.all(candidates.grid_costs_cm[1:] >= astar.cost - 1e-9)
    # the smoothed shortest is no longer than the octile grid path
    assert candidates.lengths_cm[0] <= astar.cost + 1e-9


def test_candidates_within_stretch_bound(scenario):
    *_rest, candidates = scenario
    lengths = np.array([np.sum(np.hypot(*np.diff(p, axis=0).T)) for p in candidates.paths_cm])
    np.testing.assert_allclose(lengths, candidates.lengths_cm)
    assert np.all(lengths <= 1.3 * lengths[0] + 1e-9)
    assert np.all(candidates.grid_costs_cm <= 1.3 * candidates.grid_costs_cm[0] + 1e-9)


def test_candidates_distinct_and_overlap_bounded(scenario):
    *_rest, candidates = scenario
    paths = candidates.paths_cm
    for i in range(len(paths)):
        for j in range(i + 1, len(paths)):
            overlap = max(
                _reference_shared(paths[i], paths[j], 10.0),
                _reference_shared(paths[j], paths[i], 10.0),
            )
            assert overlap <= 0.5 + 0.01, (i, j, overlap)
            assert path_overlap(paths[i], paths[j], 10.0) == pytest.approx(overlap, abs=0.01)


def test_candidates_collision_free_on_inflated_grid(scenario):
    _env, prior, free, _start, _goal, candidates = scenario
    for path in candidates.paths_cm:
        for a, b in zip(path[:-1], path[1:]):
            assert _segment_samples_free(free, a, b)


def test_path_net_links_free_and_on_their_paths(scenario):
    _env, prior, free, _start, _goal, candidates = scenario
    net = build_path_net(candidates.paths_cm, free, prior)
    assert net.count > 0
    for k in range(net.count):
        assert _segment_samples_free(free, net.from_cm[k], net.to_cm[k])
        for end, path_index, arc in (
            (net.from_cm[k], net.from_path[k], net.from_arc_cm[k]),
            (net.to_cm[k], net.to_path[k], net.to_arc_cm[k]),
        ):
            path = candidates.paths_cm[path_index]
            cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
            at_arc = np.array([np.interp(arc, cum, path[:, 0]), np.interp(arc, cum, path[:, 1])])
            np.testing.assert_allclose(at_arc, end, atol=1e-6)
        assert net.length_cm[k] == pytest.approx(np.hypot(*(net.to_cm[k] - net.from_cm[k])))


def test_path_net_links_are_the_nearest_points_within_bounds(scenario):
    """Each link runs from its sample to the nearest point of the other path (checked against
    a KD-tree over that path resampled every 0.05 cm), within the length bounds, and no
    free link of that length is left out."""
    _env, prior, free, _start, _goal, candidates = scenario
    net = build_path_net(candidates.paths_cm, free, prior, max_link_cm=60.0, min_link_cm=5.0)
    dense = [resample_polyline(p, 0.05) for p in candidates.paths_cm]
    trees = [cKDTree(d) for d in dense]
    assert np.all((net.length_cm >= 5.0) & (net.length_cm <= 60.0))
    for k in range(net.count):
        nearest, _ = trees[net.to_path[k]].query(net.from_cm[k])
        assert net.length_cm[k] == pytest.approx(nearest, abs=0.05)
    # every sample 20 cm apart along path 0 whose nearest point on path 1 is 5-60 cm off and
    # whose straight link is free has its link
    samples = resample_polyline(candidates.paths_cm[0], 20.0)
    from_0_to_1 = net.from_cm[(net.from_path == 0) & (net.to_path == 1)]
    for point in samples:
        d, i = trees[1].query(point)
        if 5.5 <= d <= 59.5 and segment_is_free(free, point, dense[1][i], prior):
            assert np.min(np.hypot(*(from_0_to_1 - point).T)) < 1e-9


def test_resample_polyline_spacing_vertices_and_count():
    rng = np.random.default_rng(3)
    for _ in range(50):
        points = np.cumsum(rng.normal(0.0, 10.0, (int(rng.integers(2, 12)), 2)), axis=0)
        spacing = float(rng.choice([0.5, 1.0, 7.3]))
        out = resample_polyline(points, spacing)
        gaps = np.hypot(*np.diff(out, axis=0).T)
        assert gaps.max() <= spacing + 1e-9
        segments = np.hypot(*np.diff(points, axis=0).T)
        expected = 1 + sum(max(math.ceil(s / spacing), 1) for s in segments)
        assert len(out) == expected  # the fewest points that keep the spacing per segment
        # every vertex kept, in order, and the rest on the segments between them
        where = [int(np.flatnonzero(np.all(out == v, axis=1))[0]) for v in points]
        assert where == sorted(where) and where[0] == 0 and where[-1] == len(out) - 1
        assert polyline_length(out) == pytest.approx(polyline_length(points), rel=1e-12)


@pytest.mark.parametrize("spacing", [0.0, -1.0, float("nan"), float("inf")])
def test_resample_polyline_refuses_a_bad_spacing_naming_it(spacing):
    with pytest.raises(ValueError, match="spacing_cm"):
        resample_polyline(np.array([[0.0, 0.0], [10.0, 0.0]]), spacing)


def test_resample_polyline_refuses_a_nan_point():
    with pytest.raises(ValueError, match="NaN"):
        resample_polyline(np.array([[0.0, 0.0], [np.nan, 0.0], [5.0, 5.0]]), 1.0)


def test_path_net_connects_candidates_mid_route(scenario):
    """Paths + links form a connected graph even without the shared start and goal."""
    _env, prior, free, start, goal, candidates = scenario
    net = build_path_net(candidates.paths_cm, free, prior)
    away = (
        (np.hypot(*(net.from_cm - start).T) > 30)
        & (np.hypot(*(net.from_cm - goal).T) > 30)
        & (np.hypot(*(net.to_cm - start).T) > 30)
        & (np.hypot(*(net.to_cm - goal).T) > 30)
    )
    parent = list(range(len(candidates.paths_cm)))

    def find(i):
        while parent[i] != i:
            i = parent[i]
        return i

    for a, b in zip(net.from_path[away], net.to_path[away]):
        parent[find(a)] = find(b)
    assert len({find(i) for i in range(len(parent))}) == 1
    assert net.connected(len(candidates.paths_cm))


def test_two_routes_around_one_block():
    """A square block in the middle of a room: the shortest goes round one side, the one
    alternative round the other, both the same length by symmetry."""
    prior = make_map_prior([(40.0, 30.0, 60.0, 50.0)], 100.0, 80.0, 1.0, 5.0)
    free = ~prior["inflated"]
    start, goal = (40, 10), (40, 89)
    candidates = candidate_paths(free, start, goal, prior)
    assert len(candidates.paths_cm) == 2
    sides = sorted(np.sign(p[len(p) // 2, 1] - 40.5) for p in candidates.paths_cm)
    assert sides == [-1.0, 1.0]
    assert candidates.lengths_cm[1] == pytest.approx(candidates.lengths_cm[0], rel=0.02)
    assert len(candidate_paths(free, start, goal, prior, n_alternatives=0).paths_cm) == 1


def test_open_room_has_no_alternative():
    """No block: every via path is a removable detour (local optimality) or overlaps."""
    prior = make_map_prior([], 100.0, 60.0, 1.0, 5.0)
    candidates = candidate_paths(~prior["inflated"], (30, 10), (30, 89), prior)
    assert len(candidates.paths_cm) == 1


def test_stretch_bound_excludes_long_detour():
    prior = make_map_prior([(40.0, 30.0, 60.0, 50.0)], 100.0, 80.0, 1.0, 5.0)
    free = ~prior["inflated"]
    # start off-centre: going round the far side is about 10% longer
    candidates = candidate_paths(free, (47, 10), (47, 89), prior, max_stretch=1.02)
    assert len(candidates.paths_cm) == 1
    candidates = candidate_paths(free, (47, 10), (47, 89), prior, max_stretch=1.3)
    assert len(candidates.paths_cm) == 2


def test_candidate_errors():
    prior = make_map_prior([(45.0, 0.0, 55.0, 60.0)], 100.0, 60.0, 1.0, 5.0)
    free = ~prior["inflated"]
    with pytest.raises(ValueError, match="unreachable"):
        candidate_paths(free, (30, 10), (30, 89), prior)
    with pytest.raises(ValueError, match="max_stretch"):
        candidate_paths(free, (30, 10), (30, 20), prior, max_stretch=0.5)
    with pytest.raises(ValueError, match="max_overlap"):
        candidate_paths(free, (30, 10), (30, 20), prior, max_overlap=2.0)
    # a bad start fails in the thread that builds the forward field: raised to the caller
    with pytest.raises(ValueError, match=r"start \(30, 50\) is a blocked cell"):
        candidate_paths(free, (30, 50), (30, 20), prior)
    with pytest.raises(ValueError, match=r"start \(300, 10\) is outside the grid"):
        candidate_paths(free, (300, 10), (30, 20), prior)
    with pytest.raises(ValueError, match=r"goal \(30, 50\) is a blocked cell"):
        candidate_paths(free, (30, 20), (30, 50), prior)


def test_nodes_expanded_counts_both_fields():
    prior = make_map_prior([(40.0, 30.0, 60.0, 50.0)], 100.0, 80.0, 1.0, 5.0)
    free = ~prior["inflated"]
    candidates = candidate_paths(free, (40, 10), (40, 89), prior)
    assert candidates.nodes_expanded == 2 * int(free.sum())
    np.testing.assert_allclose(candidates.backward_field, distance_field(free, (40, 89)))


# --------------------------------------------------------------------------- smoothing


def test_segment_test_refuses_diagonal_squeeze():
    """A segment through the corner shared by two blocked cells is not free."""
    free = np.ones((4, 4), dtype=bool)
    free[1, 2] = free[2, 1] = False
    prior = {"resolution_cm": 1.0, "origin_cm": np.zeros(2)}
    assert not segment_is_free(free, np.array([1.5, 1.5]), np.array([2.5, 2.5]), prior)
    assert segment_is_free(free, np.array([0.5, 0.5]), np.array([3.5, 0.5]), prior)
    assert not segment_is_free(free, np.array([0.5, 0.5]), np.array([4.5, 0.5]), prior)


def test_shortcut_path_shorter_and_free():
    prior, free, start, goal = _prior("dpf_gym/Static300x150-v0")
    result = shortest_path(free, _cell(prior, start), _cell(prior, goal))
    raw = result.path[:, ::-1] + 0.5
    smooth = shortcut_path(raw, free, prior)
    np.testing.assert_allclose(smooth[[0, -1]], raw[[0, -1]])
    length = np.sum(np.hypot(*np.diff(smooth, axis=0).T))
    assert length < result.cost - 1.0  # the octile zig-zag is gone
    assert len(smooth) < len(raw) // 10
    for a, b in zip(smooth[:-1], smooth[1:]):
        assert _segment_samples_free(free, a, b)


# --------------------------------------------------------------------------- fields


def test_static_field_matches_inflate_and_points_away():
    prior = make_map_prior([(40.0, 0.0, 50.0, 60.0)], 100.0, 60.0, 1.0, 5.0)
    field = static_field(prior["occupancy"], 1.0)
    for radius in (3.0, 5.0, 12.5):
        np.testing.assert_array_equal(
            field.inflated(radius), inflate(prior["occupancy"], radius, 1.0)
        )
    # left of the wall (x < 40), away from the wall is -x; right of it +x
    assert field.away[30, 30, 0] == pytest.approx(-1.0)
    assert field.away[30, 60, 0] == pytest.approx(1.0)
    assert field.clearance_cm[30, 30] == pytest.approx(40.0 - 30.5 - 0.5 + 0.5, abs=0.51)


def test_repulsive_potential_khatib_form():
    rho = np.array([1.0, 5.0, 10.0, 20.0, 40.0])
    u = repulsive_potential(rho, k_rep_cm2=50.0, d0_cm=20.0)
    expected = np.where(rho < 20.0, 0.5 * 50.0 * (1 / rho - 1 / 20.0) ** 2, 0.0)
    np.testing.assert_allclose(u, expected)
    assert np.all(np.diff(u) <= 0)  # decreasing with clearance, zero beyond d0


def test_first_conflict_space_time():
    samples = np.stack([np.linspace(0, 100, 26), np.zeros(26)], axis=1)
    arcs = samples[:, 0].copy()
    mask = np.array([1.0], dtype=np.float32)
    radius = np.array([5.0], dtype=np.float32)
    # a body parked on the path 50 cm ahead
    rel = np.array([[50.0, 0.0]], dtype=np.float32)
    still = np.zeros((1, 2), dtype=np.float32)
    index, body = first_conflict(samples, arcs, 0.0, 0.0, rel, still, radius, mask, 10, 0, 8, 2)
    assert body == 0 and samples[index, 0] == pytest.approx(36.0)  # 50 - 5 - 10 < x
    # the same body moving away at 20 cm/s is never met within the 2 s prediction
    away = np.array([[0.0, 20.0]], dtype=np.float32)
    assert first_conflict(samples, arcs, 0.0, 0.0, rel, away, radius, mask, 10, 0, 8, 2)[0] == -1
    # a masked-out row is ignored
    none = np.zeros(1, dtype=np.float32)
    assert first_conflict(samples, arcs, 0.0, 0.0, rel, still, radius, none, 10, 0, 8, 2)[0] == -1


def test_conflict_ahead_is_the_first_conflict_of_the_samples_within_the_horizon():
    """The per-step check of ``dpf_plus``, ``orca`` and A*: the samples between the robot's
    arc and the horizon, the first in path order whose constant-velocity body meets it,
    checked against a plain Python loop over the definition on random paths and bodies."""
    from dpf_gym.agents.tracking import RouteSamples
    from dpf_gym.planning.obstacles import conflict_ahead

    rng = np.random.default_rng(3)
    rr, margin, speed, predict = 10.0, 2.0, 25.0, 1.5
    hits = 0
    for _ in range(300):
        route = RouteSamples(rng.uniform(0, 200, size=(5, 2)), 4.0)
        samples, arcs = route.samples_cm, route.arc_cm
        progress = float(rng.uniform(-5, route.length_cm + 5))
        if rng.random() < 0.2:  # exactly on a sample's arc: that sample is checked
            progress = float(arcs[rng.integers(len(arcs))])
        horizon = float(rng.uniform(0, 120))
        rx, ry = (float(v) for v in rng.uniform(0, 200, 2))
        n = 6
        rel = rng.uniform(-80, 80, size=(n, 2)).astype(np.float32)
        vel = rng.uniform(-30, 30, size=(n, 2)).astype(np.float32)
        radius = rng.uniform(3, 15, size=n).astype(np.float32)
        mask = (rng.random(n) < 0.7).astype(np.float32)
        expected = (-1, -1)
        checked = [i for i in range(len(arcs)) if progress <= arcs[i] <= progress + horizon]
        for i in checked:
            t = min((arcs[i] - progress) / speed, predict)
            found = [
                k
                for k in range(n)
                if mask[k] > 0.5
                and math.hypot(
                    samples[i, 0] - (rx + rel[k, 0] + vel[k, 0] * t),
                    samples[i, 1] - (ry + rel[k, 1] + vel[k, 1] * t),
                )
                < radius[k] + rr + margin
            ]
            if found:
                expected = (i, found[0])
                break
        index, body, lo, hi = conflict_ahead(
            samples, arcs, progress, horizon, rx, ry, rel, vel, radius, mask, rr, margin,
            speed, predict,
        )  # fmt: skip
        assert (int(index), int(body)) == expected
        assert list(range(lo, hi)) == checked
        hits += expected[0] >= 0
    assert 30 < hits < 270  # both outcomes were exercised


def test_stamp_discs_blocks_swept_disc_only():
    free = np.ones((50, 50), dtype=bool)
    out = stamp_discs(free, [[10.0, 10.0]], [3.0], np.zeros(2), 1.0, [[10.0, 0.0]], 1.0)
    assert free.all()  # input untouched
    assert not out[10, 10] and not out[10, 20] and not out[10, 15]
    assert out[10, 25] and out[20, 15]
    assert (~out).sum() == pytest.approx(np.pi * 9 + 6 * 10, rel=0.25)
