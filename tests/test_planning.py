"""Grid search (A*, Dijkstra), distance fields and path helpers of :mod:`dpf_gym.planning`.

Expected costs come from hand calculation or from an independent reference: an explicit
move graph built cell by cell in Python and solved by ``scipy.sparse.csgraph.dijkstra``.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from dpf_gym.planning import (
    PathResult,
    distance_field,
    path_from_field,
    path_length,
    path_to_cm,
    shortest_path,
)

SQRT2 = math.sqrt(2.0)
METHODS = ("astar", "dijkstra")


# --------------------------------------------------------------------------- reference


def reference_graph(free: np.ndarray, extra_cost: np.ndarray | None = None):
    """The move graph written out edge by edge: u -> v costs step * (1 + extra_cost[v])."""
    n_rows, n_cols = free.shape
    rows, cols, weights = [], [], []
    for r in range(n_rows):
        for c in range(n_cols):
            if not free[r, c]:
                continue
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    if (dr, dc) == (0, 0):
                        continue
                    nr, nc = r + dr, c + dc
                    if not (0 <= nr < n_rows and 0 <= nc < n_cols) or not free[nr, nc]:
                        continue
                    if dr and dc and not (free[r + dr, c] and free[r, c + dc]):
                        continue  # corner cutting
                    step = SQRT2 if dr and dc else 1.0
                    penalty = 0.0 if extra_cost is None else extra_cost[nr, nc]
                    rows.append(r * n_cols + c)
                    cols.append(nr * n_cols + nc)
                    weights.append(step * (1.0 + penalty))
    size = n_rows * n_cols
    return coo_matrix((weights, (rows, cols)), shape=(size, size)).tocsr()


def reference_cost(free, start, goal, extra_cost=None) -> float:
    n_cols = free.shape[1]
    dist = dijkstra(reference_graph(free, extra_cost), indices=start[0] * n_cols + start[1])
    return float(dist[goal[0] * n_cols + goal[1]])


def reference_cost_to_go(free, goal, extra_cost=None) -> np.ndarray:
    """Cost of the best path from every cell to goal: Dijkstra on the transposed graph."""
    graph = reference_graph(free, extra_cost).T.tocsr()
    dist = dijkstra(graph, indices=goal[0] * free.shape[1] + goal[1])
    dist = dist.reshape(free.shape)
    dist[~free] = np.inf
    return dist


def assert_legal_path(free, path, start, goal, cost, extra_cost=None) -> None:
    """Each step a legal 8-move between free cells, no corner cut; summed cost == cost."""
    path = np.asarray(path)
    assert path.dtype == np.int64 and path.ndim == 2 and path.shape[1] == 2
    assert tuple(path[0]) == tuple(start) and tuple(path[-1]) == tuple(goal)
    assert all(free[r, c] for r, c in path)
    total = 0.0
    for (r, c), (nr, nc) in zip(path[:-1], path[1:], strict=True):
        dr, dc = nr - r, nc - c
        assert max(abs(dr), abs(dc)) == 1, f"step {(r, c)} -> {(nr, nc)} is not an 8-move"
        if dr and dc:
            assert free[r + dr, c] and free[r, c + dc], f"corner cut at {(r, c)} -> {(nr, nc)}"
        step = SQRT2 if dr and dc else 1.0
        total += step * (1.0 + (0.0 if extra_cost is None else extra_cost[nr, nc]))
    assert math.isclose(total, cost, rel_tol=1e-9, abs_tol=1e-12)


# --------------------------------------------------------------------------- hand cases


@pytest.mark.parametrize("method", METHODS)
def test_open_grid_diagonal_costs_sqrt2_per_step(method):
    free = np.ones((5, 5), dtype=bool)
    result = shortest_path(free, (0, 0), (4, 4), method)
    assert isinstance(result, PathResult)
    assert result.found and result.method == method
    assert result.cost == pytest.approx(4 * SQRT2)
    np.testing.assert_array_equal(result.path, [[i, i] for i in range(5)])


@pytest.mark.parametrize("method", METHODS)
def test_knight_move_costs_one_straight_plus_one_diagonal(method):
    free = np.ones((3, 3), dtype=bool)
    result = shortest_path(free, (0, 0), (1, 2), method)
    assert result.cost == pytest.approx(1 + SQRT2)
    assert len(result.path) == 3
    assert_legal_path(free, result.path, (0, 0), (1, 2), result.cost)


@pytest.mark.parametrize("method", METHODS)
def test_start_equal_goal_is_a_one_cell_path_of_cost_zero(method):
    free = np.ones((3, 4), dtype=bool)
    result = shortest_path(free, (1, 2), (1, 2), method)
    assert result.found and result.cost == 0.0
    np.testing.assert_array_equal(result.path, [[1, 2]])
    assert result.nodes_expanded == 1


@pytest.mark.parametrize("method", METHODS)
def test_no_diagonal_squeeze_between_two_blocked_cells(method):
    free = np.array([[True, False], [False, True]])
    result = shortest_path(free, (0, 0), (1, 1), method)
    assert not result.found
    assert result.cost == math.inf
    assert result.path.shape == (0, 2)


@pytest.mark.parametrize("method", METHODS)
def test_diagonal_past_one_blocked_corner_is_not_allowed(method):
    # MovingAI rule: both orthogonal neighbours must be free, so (0,0)->(1,1) goes round.
    free = np.array([[True, True], [False, True]])
    result = shortest_path(free, (0, 0), (1, 1), method)
    assert result.cost == pytest.approx(2.0)
    np.testing.assert_array_equal(result.path, [[0, 0], [0, 1], [1, 1]])


@pytest.mark.parametrize("method", METHODS)
def test_wall_with_gap_forces_detour(method):
    # 7 columns, wall in column 3 except the top row: from (3, 0) to (3, 6) over row 0.
    free = np.ones((4, 7), dtype=bool)
    free[1:, 3] = False
    result = shortest_path(free, (3, 0), (3, 6), method)
    # The gap (0, 3) can only be entered from (0, 2) or (0, 4): the diagonals from (1, 2)
    # and (1, 4) would cut the wall's corner (1, 3). (3,0)->(0,2) is 2 diagonals + 1
    # straight, (0,2)->(0,4) 2 straight, (0,4)->(3,6) 1 straight + 2 diagonals.
    assert result.cost == pytest.approx(4 + 4 * SQRT2)
    assert_legal_path(free, result.path, (3, 0), (3, 6), result.cost)
    assert result.cost == pytest.approx(reference_cost(free, (3, 0), (3, 6)))


@pytest.mark.parametrize("method", METHODS)
def test_unreachable_goal_reports_not_found(method):
    free = np.ones((5, 5), dtype=bool)
    free[:, 2] = False
    result = shortest_path(free, (0, 0), (4, 4), method)
    assert result.found is False
    assert result.cost == math.inf
    assert result.path.shape == (0, 2) and result.path.dtype == np.int64
    # the whole start component (2 columns of 5) was searched before giving up
    assert result.nodes_expanded == 10


def test_astar_on_open_ground_closes_only_the_path():
    # Many equally short paths: the larger-g tie-break keeps A* on one of them.
    free = np.ones((60, 60), dtype=bool)
    astar = shortest_path(free, (0, 0), (10, 20), "astar")
    dijkstra_result = shortest_path(free, (0, 0), (10, 20), "dijkstra")
    assert astar.cost == pytest.approx(10 + 10 * SQRT2)
    assert astar.nodes_expanded == len(astar.path) == 21
    assert dijkstra_result.nodes_expanded > 10 * astar.nodes_expanded


def test_same_query_gives_the_same_path_and_count():
    rng = np.random.default_rng(3)
    free = rng.random((40, 40)) > 0.25
    free[0, 0] = free[39, 39] = True
    first = shortest_path(free, (0, 0), (39, 39))
    second = shortest_path(free.copy(), (0, 0), (39, 39))
    np.testing.assert_array_equal(first.path, second.path)
    assert first.nodes_expanded == second.nodes_expanded


def test_numeric_zero_one_grid_is_accepted_as_bool():
    free_int = np.array([[1, 1, 1], [0, 0, 1], [1, 1, 1]], dtype=np.int8)
    result = shortest_path(free_int, (2, 0), (0, 0))
    assert result.cost == pytest.approx(reference_cost(free_int.astype(bool), (2, 0), (0, 0)))
    # (1, 0) and (1, 1) blocked; every diagonal past them would cut a corner: 6 straight
    assert result.cost == pytest.approx(6.0)


# --------------------------------------------------------------------------- extra_cost


@pytest.mark.parametrize("method", METHODS)
def test_extra_cost_on_a_cell_detours_around_it(method):
    free = np.ones((3, 3), dtype=bool)
    plain = shortest_path(free, (1, 0), (1, 2), method)
    np.testing.assert_array_equal(plain.path, [[1, 0], [1, 1], [1, 2]])
    extra = np.zeros((3, 3))
    extra[1, 1] = 10.0  # through the centre: 1 * 11 + 1 = 12 > 2 * sqrt(2) round it
    result = shortest_path(free, (1, 0), (1, 2), method, extra_cost=extra)
    assert result.cost == pytest.approx(2 * SQRT2)
    assert tuple(result.path[1]) in {(0, 1), (2, 1)}
    assert_legal_path(free, result.path, (1, 0), (1, 2), result.cost, extra)


@pytest.mark.parametrize("method", METHODS)
def test_extra_cost_is_paid_on_entering_a_cell_scaled_by_step_length(method):
    free = np.ones((1, 3), dtype=bool)
    extra = np.array([[100.0, 0.0, 0.5]])  # the start's penalty is never paid
    result = shortest_path(free, (0, 0), (0, 2), method, extra_cost=extra)
    assert result.cost == pytest.approx(1.0 * 1.0 + 1.0 * 1.5)
    diagonal = shortest_path(
        np.ones((2, 2), dtype=bool), (0, 0), (1, 1), method, extra_cost=np.full((2, 2), 0.25)
    )
    assert diagonal.cost == pytest.approx(SQRT2 * 1.25)


def test_both_methods_agree_on_cost_with_extra_cost():
    rng = np.random.default_rng(11)
    free = rng.random((50, 70)) > 0.2
    extra = rng.random((50, 70)) * 3.0
    starts_goals = [((0, 0), (49, 69)), ((25, 3), (4, 60)), ((49, 0), (0, 69))]
    checked = 0
    for start, goal in starts_goals:
        free[start] = free[goal] = True
        astar = shortest_path(free, start, goal, "astar", extra_cost=extra)
        dijk = shortest_path(free, start, goal, "dijkstra", extra_cost=extra)
        expected = reference_cost(free, start, goal, extra)
        assert astar.cost == pytest.approx(expected, rel=1e-9)
        assert dijk.cost == pytest.approx(expected, rel=1e-9)
        assert astar.nodes_expanded <= dijk.nodes_expanded
        if astar.found:
            checked += 1
            assert_legal_path(free, astar.path, start, goal, astar.cost, extra)
            assert_legal_path(free, dijk.path, start, goal, dijk.cost, extra)
    assert checked >= 2


@pytest.mark.parametrize(
    ("extra", "word"),
    [
        (np.full((3, 3), -0.1), ">= 0"),
        (np.array([[0, 0, 0], [0, np.nan, 0], [0, 0, 0]]), "NaN"),
        (np.zeros((3, 4)), "shape"),
    ],
)
def test_bad_extra_cost_raises(extra, word):
    free = np.ones((3, 3), dtype=bool)
    with pytest.raises(ValueError, match="extra_cost") as info:
        shortest_path(free, (0, 0), (2, 2), extra_cost=extra)
    assert word in str(info.value)
    with pytest.raises(ValueError, match="extra_cost"):
        distance_field(free, (2, 2), extra_cost=extra)


# --------------------------------------------------------------------------- errors


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(
    ("start", "goal", "word", "value"),
    [
        ((5, 0), (0, 0), "start", "(5, 0)"),
        ((0, -1), (0, 0), "start", "(0, -1)"),
        ((0, 0), (0, 7), "goal", "(0, 7)"),
        ((0, 0), (-1, 2), "goal", "(-1, 2)"),
    ],
)
def test_endpoint_outside_grid_raises_naming_it(method, start, goal, word, value):
    free = np.ones((5, 7), dtype=bool)
    with pytest.raises(ValueError) as info:
        shortest_path(free, start, goal, method)
    message = str(info.value)
    assert message.startswith(word) and value in message and "(5, 7)" in message
    assert "outside" in message


@pytest.mark.parametrize("which", ["start", "goal"])
def test_endpoint_on_blocked_cell_raises_naming_it(which):
    free = np.ones((4, 4), dtype=bool)
    free[2, 3] = False
    args = ((2, 3), (0, 0)) if which == "start" else ((0, 0), (2, 3))
    with pytest.raises(ValueError) as info:
        shortest_path(free, *args)
    message = str(info.value)
    assert message.startswith(which) and "(2, 3)" in message and "blocked" in message
    assert "(4, 4)" in message
    if which == "goal":
        with pytest.raises(ValueError, match=r"^goal \(2, 3\) is a blocked"):
            distance_field(free, (2, 3))


@pytest.mark.parametrize(
    "bad_free",
    [
        np.ones(5, dtype=bool),
        np.ones((2, 2, 2), dtype=bool),
        np.array([["a", "b"], ["c", "d"]]),
        np.array([[0, 1], [2, 1]]),
        np.array([[0.5, 1.0], [1.0, 1.0]]),
        [[1, 1], [1]],
    ],
    ids=["1d", "3d", "strings", "int-2", "float-half", "ragged"],
)
def test_bad_free_grid_raises(bad_free):
    with pytest.raises(ValueError, match="free must be a 2-D bool array"):
        shortest_path(bad_free, (0, 0), (0, 1))


def test_bad_endpoint_type_and_method_raise():
    free = np.ones((3, 3), dtype=bool)
    with pytest.raises(ValueError, match="start must be a"):
        shortest_path(free, (0.5, 1), (2, 2))
    with pytest.raises(ValueError, match="goal must be a"):
        shortest_path(free, (0, 0), (1, 2, 3))
    with pytest.raises(ValueError, match="method"):
        shortest_path(free, (0, 0), (2, 2), method="bfs")


# --------------------------------------------------------------------------- distance field


def test_distance_field_hand_values():
    free = np.ones((5, 7), dtype=bool)
    free[1:4, 3] = False
    field, expanded = distance_field(free, (2, 6), return_expanded=True)
    assert expanded == free.sum()
    assert field[2, 6] == 0.0
    assert field[2, 5] == pytest.approx(1.0)
    assert field[1, 5] == pytest.approx(SQRT2)
    assert np.isinf(field[1:4, 3]).all()
    # round the wall's top: (2,0)->(1,1)->(0,2) 2 diag, (0,3),(0,4) 2 straight, 2 diag down
    assert field[2, 0] == pytest.approx(2 + 4 * SQRT2)


def test_distance_field_with_extra_cost_is_cost_to_go_not_cost_from():
    # Entering-cell penalties make the graph asymmetric: check both directions by hand.
    free = np.ones((1, 3), dtype=bool)
    extra = np.array([[0.0, 1.0, 5.0]])
    to_right = distance_field(free, (0, 2), extra_cost=extra)
    np.testing.assert_allclose(to_right, [[1 * 2 + 1 * 6, 6.0, 0.0]])
    to_left = distance_field(free, (0, 0), extra_cost=extra)
    np.testing.assert_allclose(to_left, [[0.0, 1.0, 1 * 2 + 1 * 1]])


def test_distance_field_marks_blocked_and_unreachable_inf():
    free = np.ones((4, 6), dtype=bool)
    free[:, 2] = False
    field, expanded = distance_field(free, (0, 0), return_expanded=True)
    assert np.isinf(field[:, 2:]).all()
    assert np.isfinite(field[:, :2]).all()
    assert expanded == 8
    assert field.dtype == np.float64 and field.shape == free.shape


def test_distance_field_matches_shortest_path_costs():
    rng = np.random.default_rng(5)
    free = rng.random((60, 45)) > 0.3
    goal = tuple(int(x) for x in np.argwhere(free)[len(np.argwhere(free)) // 2])
    extra = rng.random(free.shape)
    for extra_cost in (None, extra):
        field = distance_field(free, goal, extra_cost=extra_cost)
        cells = np.argwhere(free)[::97]
        for start in map(tuple, cells):
            for method in METHODS:
                result = shortest_path(free, start, goal, method, extra_cost=extra_cost)
                assert result.found == np.isfinite(field[start])
                if result.found:
                    assert result.cost == pytest.approx(field[start], rel=1e-9)


# --------------------------------------------------------------------------- path helpers


def test_path_from_field_descends_optimally_and_deterministically():
    free = np.ones((5, 7), dtype=bool)
    free[1:4, 3] = False
    field = distance_field(free, (2, 6))
    path = path_from_field(field, free, (2, 0))
    assert_legal_path(free, path, (2, 0), (2, 6), field[2, 0])
    # From (2, 0) the moves (-1, +1) and (+1, +1) tie; ties go to the first neighbour in
    # the order (-1,0), (+1,0), (0,-1), (0,+1), (-1,-1), (-1,+1), (+1,-1), (+1,+1), so the
    # path takes the detour over row 0, not the mirror one over row 4
    np.testing.assert_array_equal(path[:3], [[2, 0], [1, 1], [0, 2]])


def test_path_from_field_with_extra_cost_needs_the_same_extra_cost():
    free = np.ones((3, 3), dtype=bool)
    extra = np.zeros((3, 3))
    extra[1, 1] = 10.0
    field = distance_field(free, (1, 2), extra_cost=extra)
    path = path_from_field(field, free, (1, 0), extra_cost=extra)
    assert_legal_path(free, path, (1, 0), (1, 2), 2 * SQRT2, extra)


def test_path_from_field_unreachable_start_is_empty():
    free = np.ones((3, 5), dtype=bool)
    free[:, 2] = False
    field = distance_field(free, (0, 4))
    path = path_from_field(field, free, (0, 0))
    assert path.shape == (0, 2)


def test_path_from_field_rejects_a_field_with_a_false_minimum():
    free = np.ones((3, 3), dtype=bool)
    field = np.ones((3, 3))  # no zero, no descent
    with pytest.raises(ValueError, match="cannot be descended"):
        path_from_field(field, free, (1, 1))
    with pytest.raises(ValueError, match="shape"):
        path_from_field(np.ones((2, 3)), free, (1, 1))


def test_path_length_is_octile():
    assert path_length(np.array([[0, 0], [1, 1], [1, 2]])) == pytest.approx(SQRT2 + 1)
    assert path_length(np.array([[0, 0], [1, 1], [1, 2]]), resolution=2.5) == pytest.approx(
        2.5 * (SQRT2 + 1)
    )
    # turning points only: a 3-diagonal run then a 2-straight run keeps its grid length
    assert path_length(np.array([[0, 0], [3, 3], [3, 5]])) == pytest.approx(3 * SQRT2 + 2)
    assert path_length(np.zeros((1, 2), dtype=int)) == 0.0
    assert path_length(np.zeros((0, 2), dtype=int)) == 0.0
    with pytest.raises(ValueError, match="shape"):
        path_length(np.zeros((3, 3)))


def test_path_length_of_a_found_path_equals_its_plain_cost():
    rng = np.random.default_rng(8)
    free = rng.random((40, 40)) > 0.25
    free[0, 0] = free[39, 39] = True
    result = shortest_path(free, (0, 0), (39, 39))
    assert result.found
    assert path_length(result.path) == pytest.approx(result.cost)


def test_path_to_cm_uses_cell_centres_resolution_and_origin():
    prior = {
        "occupancy": np.zeros((4, 5), dtype=bool),
        "resolution_cm": 2.0,
        "origin_cm": np.array([10.0, 20.0]),
    }
    xy = path_to_cm(np.array([[0, 0], [1, 3]]), prior)
    # cell (row, col) centre: x = 10 + (col + 0.5) * 2, y = 20 + (row + 0.5) * 2
    np.testing.assert_allclose(xy, [[11.0, 21.0], [17.0, 23.0]])
    assert path_to_cm(np.zeros((0, 2), dtype=np.int64), prior).shape == (0, 2)


# --------------------------------------------------------------------------- properties


@st.composite
def grids_with_endpoints(draw, with_extra: bool):
    n_rows = draw(st.integers(1, 9))
    n_cols = draw(st.integers(1, 9))
    density = draw(st.sampled_from([0.0, 0.15, 0.3, 0.45]))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    free = rng.random((n_rows, n_cols)) >= density
    cells = [(r, c) for r in range(n_rows) for c in range(n_cols)]
    start = draw(st.sampled_from(cells))
    goal = draw(st.sampled_from(cells))
    free[start] = free[goal] = True
    extra = None
    if with_extra:
        extra = rng.choice([0.0, 0.0, 0.3, 1.0, 4.0], size=(n_rows, n_cols)) * rng.random(
            (n_rows, n_cols)
        )
    return free, start, goal, extra


@settings(max_examples=150, deadline=None)
@given(case=st.one_of(grids_with_endpoints(False), grids_with_endpoints(True)))
def test_shortest_path_matches_reference_graph(case):
    free, start, goal, extra = case
    expected = reference_cost(free, start, goal, extra)
    results = {m: shortest_path(free, start, goal, m, extra_cost=extra) for m in METHODS}
    for result in results.values():
        assert result.found == math.isfinite(expected)
        if result.found:
            assert result.cost == pytest.approx(expected, rel=1e-9, abs=1e-12)
            assert_legal_path(free, result.path, start, goal, result.cost, extra)
        else:
            assert result.cost == math.inf and result.path.shape == (0, 2)
    assert results["astar"].nodes_expanded <= results["dijkstra"].nodes_expanded


@settings(max_examples=100, deadline=None)
@given(case=st.one_of(grids_with_endpoints(False), grids_with_endpoints(True)))
def test_distance_field_matches_reference_and_descends(case):
    free, start, goal, extra = case
    field, expanded = distance_field(free, goal, extra_cost=extra, return_expanded=True)
    expected = reference_cost_to_go(free, goal, extra)
    np.testing.assert_array_equal(np.isinf(field), np.isinf(expected))
    finite = np.isfinite(expected)
    np.testing.assert_allclose(field[finite], expected[finite], rtol=1e-9, atol=1e-12)
    assert expanded == int(finite.sum())
    path = path_from_field(field, free, start, extra_cost=extra)
    if finite[start]:
        assert_legal_path(free, path, start, goal, field[start], extra)
    else:
        assert path.shape == (0, 2)


@settings(max_examples=100, deadline=None)
@given(case=grids_with_endpoints(False))
def test_distance_field_two_queue_search_equals_heap_search_bitwise(case):
    # Without extra cost the field comes from the two-FIFO-queue Dijkstra; an all-zero extra
    # cost takes the binary-heap search with identical move costs. Same floats, same count.
    free, _start, goal, _extra = case
    fast, fast_expanded = distance_field(free, goal, return_expanded=True)
    heap, heap_expanded = distance_field(
        free, goal, extra_cost=np.zeros(free.shape), return_expanded=True
    )
    np.testing.assert_array_equal(fast, heap)
    assert fast_expanded == heap_expanded


def test_distance_field_two_queue_search_equals_heap_search_on_the_600x600_map():
    import dpf_gym  # noqa: F401  (registers the ids)

    env = gym.make("dpf_gym/Dynamic600x600-v0")
    _, info = env.reset(seed=0)
    free = ~info["map_prior"]["inflated"]
    goal = tuple(int(v) for v in np.argwhere(free)[-1])
    np.testing.assert_array_equal(
        distance_field(free, goal), distance_field(free, goal, extra_cost=np.zeros(free.shape))
    )


# --------------------------------------------------------------------------- benchmark


def test_planner_speed_benchmark_runs_and_agrees_with_scipy(capsys):
    # the benchmark itself checks distance_field against scipy on each grid (exit 1 if not)
    from dpf_gym.bench.planner_speed import main

    assert main(["--repeats", "1", "--no-subprocess", "--json"]) == 0
    assert '"ratio_ours_over_scipy"' in capsys.readouterr().out
