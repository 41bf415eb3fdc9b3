"""Tests for the baselines' assignment and grid shortest paths (no simulator needed)."""

from __future__ import annotations

import itertools

import networkx as nx
import numpy as np
import pytest
from _grids import networkx_grid_graph

from adoc_cvx.methods import assign_goals
from adoc_cvx.planning import GridPathPlanner, grid_graph
from adoc_cvx.world import OccupancyGrid


def test_assignment_is_optimal_permutation_against_brute_force() -> None:
    rng = np.random.default_rng(0)
    starts, goals = rng.uniform(0, 5, (6, 2)), rng.uniform(0, 5, (6, 2))
    perm = assign_goals(starts, goals)
    assert sorted(perm.tolist()) == list(range(6))
    cost = np.linalg.norm(starts - goals[perm], axis=1).sum()
    best = min(
        np.linalg.norm(starts - goals[list(p)], axis=1).sum()
        for p in itertools.permutations(range(6))
    )
    assert cost == pytest.approx(best)


def test_blocked_assignment_is_a_permutation_and_beats_random() -> None:
    rng = np.random.default_rng(1)
    starts, goals = rng.uniform(0, 10, (300, 2)), rng.uniform(0, 10, (300, 2))
    perm = assign_goals(starts, goals, exact_max=64)
    assert np.array_equal(np.sort(perm), np.arange(300))
    blocked_cost = np.linalg.norm(starts - goals[perm], axis=1).sum()
    exact_cost = np.linalg.norm(starts - goals[assign_goals(starts, goals)], axis=1).sum()
    random_cost = np.linalg.norm(starts - goals[rng.permutation(300)], axis=1).sum()
    assert exact_cost <= blocked_cost < random_cost


def test_assignment_rejects_size_mismatch() -> None:
    with pytest.raises(ValueError, match="3 starts but 2 goals"):
        assign_goals(np.zeros((3, 2)), np.zeros((2, 2)))


def _wall_map() -> OccupancyGrid:
    # 6 x 4 km at 0.05 km; a wall at x in [2.5, 3) with a gap at y in [3, 3.5)
    occ = np.zeros((80, 120), dtype=bool)
    occ[:60, 50:60] = True
    occ[70:, 50:60] = True
    return OccupancyGrid(occ, 0.05)


def test_grid_graph_distances_match_networkx() -> None:
    blocked = np.zeros((5, 6), dtype=bool)
    blocked[1:4, 2] = True
    graph = grid_graph(blocked, 0.5)
    g = networkx_grid_graph(blocked, 0.5)
    cy, cx = blocked.shape
    from scipy.sparse import csgraph

    dist = csgraph.dijkstra(graph, directed=True, indices=[0])[0]
    ref = nx.single_source_dijkstra_path_length(g, (0, 0))
    for (r, c), d in ref.items():
        assert dist[r * cx + c] == pytest.approx(d)
    assert np.isinf(dist[[r * cx + 2 for r in range(1, 4)]]).all()


def test_grid_graph_is_symmetric_and_its_directed_dijkstra_is_the_undirected_one() -> None:
    """Both directions are stored (each edge joins a cell to a later one, so one direction is
    the upper triangle): a directed Dijkstra on the graph gives scipy's undirected answer on
    one direction, distances and predecessors to the bit."""
    from scipy import sparse
    from scipy.sparse import csgraph

    rng = np.random.default_rng(3)
    for _ in range(10):
        blocked = rng.random((30, 40)) < 0.2
        factor = 1.0 + rng.random(blocked.shape)
        graph = grid_graph(blocked, 0.2, node_factor=factor)
        assert (graph != graph.T).nnz == 0
        sources = rng.choice(np.flatnonzero(~blocked.ravel()), 3, replace=False)
        d, p = csgraph.dijkstra(graph, directed=True, indices=sources, return_predecessors=True)
        one_way = sparse.triu(graph).tocsr()
        d1, p1 = csgraph.dijkstra(
            one_way, directed=False, indices=sources, return_predecessors=True
        )
        assert np.array_equal(d, d1) and np.array_equal(p, p1)


def test_following_waypoints_goes_through_the_gap_and_reaches_goal() -> None:
    grid = _wall_map()
    start = np.array([[1.0, 0.5], [0.5, 1.5]])
    goal = np.array([[5.0, 0.5], [5.5, 1.0]])
    planner = GridPathPlanner(goal, resolution=0.25)
    assert planner.update(grid)
    assert not planner.update(grid)  # unchanged map: no recomputation
    pos = start.copy()
    crossed_y = []
    for _ in range(400):
        way = planner.waypoints(pos)
        step = way - pos
        norm = np.linalg.norm(step, axis=1, keepdims=True)
        new = pos + np.where(norm > 0.05, 0.05 * step / np.maximum(norm, 1e-12), step)
        crossing = (pos[:, 0] < 2.75) & (new[:, 0] >= 2.75)
        crossed_y.extend(new[crossing, 1].tolist())
        assert not grid.is_occupied(new).any()
        pos = new
    np.testing.assert_allclose(pos, goal, atol=1e-9)
    assert crossed_y and all(3.0 <= y <= 3.5 for y in crossed_y)


def test_map_change_triggers_recomputation() -> None:
    grid = _wall_map()
    planner = GridPathPlanner(np.array([[5.0, 0.5]]), resolution=0.25)
    planner.update(grid)
    occ = grid.occupied.copy()
    occ[60:70, 50:60] = True  # close the gap
    closed = OccupancyGrid(occ, 0.05)
    assert planner.update(closed)
    way = planner.waypoints(np.array([[1.0, 0.5]]))
    np.testing.assert_allclose(way, [[5.0, 0.5]])  # no route left: head straight for the goal


def test_goal_index_set_goals_and_line_of_sight() -> None:
    """Several robots may share one goal point (``goal_index``); new goals recompute the paths
    only when their cells move; line of sight matches a fine brute-force sampling."""
    grid = _wall_map()
    planner = GridPathPlanner(np.array([[5.0, 0.5], [0.5, 3.8]]), resolution=0.25)
    planner.update(grid)
    pos = np.array([[1.0, 0.5], [1.2, 0.7], [5.5, 1.0]])
    own = GridPathPlanner(np.array([[5.0, 0.5], [5.0, 0.5], [0.5, 3.8]]), resolution=0.25)
    own.update(grid)
    np.testing.assert_allclose(planner.waypoints(pos, np.array([0, 0, 1])), own.waypoints(pos))
    with pytest.raises(ValueError, match="goal_index must have shape"):
        planner.waypoints(pos, np.array([0, 1]))
    planner.set_goals(np.array([[5.01, 0.51], [0.51, 3.79]]))  # same cells
    assert not planner.update(grid)
    planner.set_goals(np.array([[5.6, 0.5], [0.5, 3.8]]))
    assert planner.update(grid)
    rng = np.random.default_rng(2)
    starts, ends = rng.uniform(0.05, 3.95, (200, 2)), rng.uniform(0.05, 3.95, (200, 2))
    starts[:, 0] *= 1.5
    ends[:, 0] *= 1.5
    got = planner.line_of_sight(starts, ends)
    blocked = planner.coarse_blocked(grid)
    t = np.linspace(0, 1, 2001)
    fine = starts[:, None, :] + t[None, :, None] * (ends - starts)[:, None, :]
    cols = np.clip((fine[..., 0] / 0.25).astype(int), 0, blocked.shape[1] - 1)
    rows = np.clip((fine[..., 1] / 0.25).astype(int), 0, blocked.shape[0] - 1)
    brute = ~blocked[rows, cols].any(axis=1)
    assert 20 < brute.sum() < 180
    # quarter-cell sampling may miss a corner the fine sampling clips: allow a few
    assert (got != brute).sum() <= 4 and not (~got & brute).any()
    cut = planner.line_of_sight(np.array([[1.0, 1.0]]), np.array([[5.0, 1.0]]), max_length=1.0)
    assert (
        cut.tolist() == [True]
        and not planner.line_of_sight(np.array([[1.0, 1.0]]), np.array([[5.0, 1.0]]))[0]
    )


def test_grid_graphs_give_the_shortest_paths_of_grid_graph() -> None:
    """GridGraphs (one structure per shape, left-out edges at infinite weight): the same
    distances and predecessors as grid_graph of each map, to the bit; a map of another
    shape is refused."""
    from scipy.sparse import csgraph

    from adoc_cvx.planning import GridGraphs

    rng = np.random.default_rng(4)
    graphs = GridGraphs((25, 33), 0.25)
    for _ in range(10):
        blocked = rng.random((25, 33)) < 0.25
        sources = rng.choice(np.flatnonzero(~blocked.ravel()), 3, replace=False)
        d, p = csgraph.dijkstra(
            grid_graph(blocked, 0.25), directed=True, indices=sources, return_predecessors=True
        )
        d2, p2 = csgraph.dijkstra(
            graphs.graph(blocked), directed=True, indices=sources, return_predecessors=True
        )
        assert np.array_equal(d, d2) and np.array_equal(p, p2)
    with pytest.raises(ValueError, match="shape"):
        graphs.graph(np.zeros((5, 5), dtype=bool))


def test_grid_graphs_built_from_a_kept_map_equal_a_full_build() -> None:
    """A map a few cells away from a kept one gets that one's weights with the edges at the
    changed cells (ends or corners) re-evaluated: bit for bit the weights of a fresh
    build, whether cells open or close, for maps interleaved as the scouts use them."""
    from adoc_cvx.planning import GridGraphs

    rng = np.random.default_rng(7)
    shape = (20, 27)
    graphs = GridGraphs(shape, 0.25)
    maps = [rng.random(shape) < 0.2 for _ in range(3)]
    for step in range(40):
        k = step % 3  # three lineages, as m_k, the optimistic and the pessimistic maps
        flip = rng.integers(0, maps[k].size, size=rng.integers(0, 4))
        maps[k].flat[flip] = ~maps[k].flat[flip]
        fresh = GridGraphs(shape, 0.25).graph(maps[k])
        built = graphs.graph(maps[k])
        assert np.array_equal(built.data, fresh.data)
        assert np.array_equal(built.indices, fresh.indices)
    assert len(graphs._kept) == GridGraphs.KEPT_MAPS


def test_free_neighbours_are_the_moves_of_the_grid_graph() -> None:
    """``free_neighbours`` allows exactly the moves that ``grid_graph`` has as edges (free
    target inside the grid, no corner cutting), checked cell by cell on a random grid."""
    from adoc_cvx.planning.grid_paths import free_neighbours, grid_graph

    rng = np.random.default_rng(4)
    blocked = rng.random((9, 11)) < 0.3
    cy, cx = blocked.shape
    graph = grid_graph(blocked, 0.5).tocsr()
    free_cells = np.flatnonzero(~blocked.ravel())
    rows, cols = np.divmod(free_cells, cx)
    nr, nc, valid = free_neighbours(rows, cols, ~blocked)
    for k, cell in enumerate(free_cells):
        edges = set(graph.indices[graph.indptr[cell] : graph.indptr[cell + 1]])
        edges |= set(np.flatnonzero(graph[:, cell].toarray().ravel()))
        allowed = {int(nr[k, m] * cx + nc[k, m]) for m in range(8) if valid[k, m]}
        assert allowed == edges


def test_flat_cells_is_the_clamped_row_major_cell_of_each_point() -> None:
    """Against the definition, cell by cell: the cell whose square holds the point, the
    index truncated toward zero and clamped to the grid (points outside, on either side)."""
    from adoc_cvx.planning.grid_paths import flat_cells

    rng = np.random.default_rng(7)
    shape, origin, res = (13, 17), (-1.5, 2.0), 0.25
    points = rng.uniform((-3.0, 0.0), (4.0, 6.0), size=(500, 2))
    got = flat_cells(points, origin, res, shape)
    for (x, y), cell in zip(points, got, strict=True):
        col = min(max(int((x - origin[0]) / res), 0), shape[1] - 1)
        row = min(max(int((y - origin[1]) / res), 0), shape[0] - 1)
        assert cell == row * shape[1] + col
    inside = (points[:, 0] > origin[0]) & (points[:, 1] > origin[1])
    inside &= (points[:, 0] < origin[0] + shape[1] * res) & (
        points[:, 1] < origin[1] + shape[0] * res
    )
    assert inside.any() and (~inside).any()
