"""Tests of adoc_cvx.roadmap: collocation grid (62), edges (45), edge costs (42)/(52),
shortest paths (30), incremental cost updates."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest

from adoc_cvx.exceptions import UnreachableGoalError
from adoc_cvx.ot import GMM, interpolate, w2_squared
from adoc_cvx.planning import PlannerParams, Roadmap, collocation_components
from adoc_cvx.world import OccupancyGrid, Rect, Region, obstacle_mass, rasterize

REGION = Region(8.0, 6.0)
RES = 0.1
D_TH = 2.5
STEP = 0.1
MASS_ROUNDOFF = 1e-6  # float32 FFT round-off of adoc_cvx.mapping.ObstacleField


def _goal() -> GMM:
    return GMM(
        [0.5, 0.5],
        [[7.0, 1.5], [7.0, 4.5]],
        [[[0.4, 0.0], [0.0, 0.4]], [[0.5, 0.1], [0.1, 0.3]]],
    )


def _roadmap(**kwargs) -> Roadmap:
    means, covs = collocation_components(REGION.width, REGION.height)
    # the paper's edge costs (42)/(52); the length rule has tests/test_path_cost.py
    options = {"d_th": D_TH, "step_length": STEP, "path_cost": "w2_squared"}
    options.update(kwargs)
    return Roadmap(means, covs, _goal(), PlannerParams(**options))


def _map(*rects: Rect) -> OccupancyGrid:
    return rasterize(list(rects), REGION, RES)


def _bellman_ford(n_nodes: int, edges: np.ndarray, costs: np.ndarray, target: int) -> np.ndarray:
    """Distances from every node to ``target`` by plain Bellman-Ford relaxation."""
    dist = np.full(n_nodes, np.inf)
    dist[target] = 0.0
    for _ in range(n_nodes):
        candidate = costs + dist[edges[:, 1]]
        new = dist.copy()
        np.minimum.at(new, edges[:, 0], candidate)
        if np.array_equal(new, dist):
            break
        dist = new
    return dist


# ----------------------------------------------------------------------------- collocation


def test_collocation_components_follow_eq_62():
    means, covs = collocation_components(20, 16)
    assert means.shape == (320, 2) and covs.shape == (320, 2, 2)
    # index row * nx + col, means ((xi - 0.5), (zeta - 0.5)) km
    xi, zeta = 7, 11
    assert means[(zeta - 1) * 20 + (xi - 1)].tolist() == [xi - 0.5, zeta - 0.5]
    np.testing.assert_array_equal(covs, np.broadcast_to(0.5 * np.eye(2), (320, 2, 2)))
    scaled, _ = collocation_components(Region(4.0, 2.0), spacing=0.5, covariance=0.2)
    assert scaled.shape == (32, 2)
    assert scaled[0].tolist() == [0.25, 0.25] and scaled[-1].tolist() == [3.75, 1.75]


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        ((20, 16), {"spacing": 0.0}, "spacing"),
        ((0.5, 16), {}, "no collocation"),
        ((20, 16), {"covariance": [[1.0, 2.0], [2.0, 1.0]]}, "positive definite"),
        ((20,), {}, "region_height"),
    ],
)
def test_collocation_components_rejects_bad_input(args, kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        collocation_components(*args, **kwargs)


# ----------------------------------------------------------------------------- edges


def test_edges_are_the_pairs_closer_than_d_th_with_self_edges():
    rm = _roadmap()
    n = rm.n_nodes
    w2 = w2_squared(rm.node_means, rm.node_covariances, rm.node_means, rm.node_covariances)
    expected = {(int(i), int(j)) for i, j in zip(*np.nonzero(w2 < D_TH**2 - 1e-9), strict=True)}
    assert set(map(tuple, rm.edges.tolist())) == expected
    assert set(rm.graph.edges()) == expected
    assert all(rm.graph.has_edge(i, i) for i in range(n))
    # collocation pairs exactly d_th apart (e.g. 2.5 = hypot(1.5, 2)) are excluded
    a = 0  # node at (0.5, 0.5); (2.0, 2.5) lies exactly 2.5 km away
    b = 2 * 8 + 2  # row 2, col 2 -> (2.5, 2.5)
    assert math.isclose(math.dist(rm.node_means[a], rm.node_means[b]), math.hypot(2, 2))
    far = 3 * 8 + 2  # (2.5, 3.5): distance hypot(2, 3) > 2.5
    assert not rm.graph.has_edge(a, far)


def test_obstacle_free_costs_are_squared_w2():
    rm = _roadmap()
    src, dst = rm.edges.T
    coll = ~rm.node_is_goal[src] & ~rm.node_is_goal[dst]
    diff = rm.node_means[src] - rm.node_means[dst]
    np.testing.assert_allclose(rm.edge_costs[coll], np.sum(diff**2, axis=1)[coll], atol=1e-12)
    np.testing.assert_allclose(rm.edge_costs, rm.edge_w2_squared)
    rm.update_costs(_map())  # an empty map changes nothing
    np.testing.assert_allclose(rm.edge_costs, rm.edge_w2_squared, atol=1e-12)


@pytest.mark.parametrize("path_cost", ["w2_squared", "w2"])
def test_edge_costs_match_a_direct_evaluation_of_eq_52(path_cost):
    grid = _map(Rect(3.8, 0.0, 4.2, 3.0), Rect(5.5, 4.0, 6.0, 6.0))
    rm = _roadmap(block_occupied_paths=False, path_cost=path_cost)
    factor = rm.params.obstacle_factor  # 1 (paper) or D (length rule)
    rm.update_costs(grid)
    rng = np.random.default_rng(3)
    src_all, dst_all = rm.edges.T
    coll = np.flatnonzero(~rm.node_is_goal[dst_all] & ~rm.node_is_goal[src_all])
    goal_in = np.flatnonzero(rm.node_is_goal[dst_all] & (src_all != dst_all))
    picks = np.concatenate([rng.choice(coll, 25, replace=False), rng.choice(goal_in, 10)])
    for e in picks:
        i, j = rm.edges[e]
        w2 = w2_squared(
            rm.node_means[[i]],
            rm.node_covariances[[i]],
            rm.node_means[[j]],
            rm.node_covariances[[j]],
        )[0, 0]
        steps = math.ceil(math.sqrt(w2) / STEP - 1e-9)
        transport = w2 if path_cost == "w2_squared" else math.sqrt(w2) + rm.params.tie_break * w2
        masses = obstacle_mass(grid, rm.node_means[[j]], rm.node_covariances[j])[0]
        if steps > 1:
            mu, cov = interpolate(
                rm.node_means[[i]],
                rm.node_covariances[[i]],
                rm.node_means[[j]],
                rm.node_covariances[[j]],
                np.arange(1, steps) / steps,
            )
            masses += obstacle_mass(grid, mu[:, 0], cov[:, 0]).sum()
        expected = transport + factor * masses
        # collocation edges share one exact covariance; goal edges are snapped (tolerance)
        tol = factor * (MASS_ROUNDOFF * (steps + 1) if e in coll else 0.02 * max(steps, 1))
        assert rm.edge_costs[e] == pytest.approx(expected, abs=tol + 1e-12)
        assert rm.edge_costs[e] > transport - 1e-12


def test_covariance_snapping_is_within_tolerance():
    rm = _roadmap(covariance_tolerance=0.01)
    assert rm.covariance_snap_error <= 0.01 + 1e-12
    coarse = _roadmap(covariance_tolerance=0.2)
    assert coarse.n_covariance_classes < rm.n_covariance_classes
    # every node covariance is within the tolerance of its representative
    reps = rm._classes.representatives[rm._node_class]
    zero = np.zeros((rm.n_nodes, 2))
    d2 = np.diag(w2_squared(zero, rm.node_covariances, zero, reps))
    assert np.sqrt(d2.max()) <= 0.01 + 1e-12


# ----------------------------------------------------------------------------- shortest paths


@pytest.mark.parametrize("backend", ["networkx", "scipy"])
def test_cost_to_go_matches_bellman_ford(backend):
    grid = _map(Rect(3.8, 0.0, 4.2, 3.5), Rect(5.0, 2.5, 5.4, 6.0))
    rm = _roadmap()
    rm.update_costs(grid)
    table = rm.cost_to_go(backend=backend)
    finite = np.isfinite(rm.edge_costs)
    for col, goal_node in enumerate(rm.goal_nodes):
        brute = _bellman_ford(rm.n_nodes, rm.edges[finite], rm.edge_costs[finite], goal_node)
        np.testing.assert_allclose(table[:, col], brute, rtol=1e-12, atol=1e-12)
    subset = rm.cost_to_go([3, 17, rm.goal_nodes[0]], backend=backend)
    np.testing.assert_array_equal(subset, table[[3, 17, rm.goal_nodes[0]]])
    assert subset[2, 0] == 0.0


def test_backends_agree_and_path_cost_is_recomputed_edge_by_edge():
    rm = _roadmap()
    rm.update_costs(_map(Rect(2.8, 1.0, 3.2, 6.0)))
    a = rm.cost_to_go(backend="networkx")
    b = rm.cost_to_go(backend="scipy")
    np.testing.assert_array_equal(np.isinf(a), np.isinf(b))
    np.testing.assert_allclose(a[np.isfinite(a)], b[np.isfinite(b)], rtol=1e-12)
    path = rm.path(0, 1)
    assert path[0] == 0 and path[-1] == rm.goal_nodes[1]
    cost = sum(rm.graph[u][v]["weight"] for u, v in zip(path[:-1], path[1:], strict=True))
    assert cost == pytest.approx(a[0, 1], rel=1e-12)
    with pytest.raises(ValueError, match="shortest_path_backend"):
        rm.cost_to_go(backend="dijkstra")


# ----------------------------------------------------------------------------- walls and goals


def _crossings(rm: Roadmap, path: list[int], x_band: tuple[float, float]) -> list[float]:
    """y of every point where the straight edges of ``path`` cross the x band's centre."""
    xc = 0.5 * sum(x_band)
    ys = []
    for u, v in zip(path[:-1], path[1:], strict=True):
        (x0, y0), (x1, y1) = rm.node_means[u], rm.node_means[v]
        if (x0 - xc) * (x1 - xc) < 0:
            ys.append(y0 + (y1 - y0) * (xc - x0) / (x1 - x0))
    return ys


# a wall at x in [5.8, 6.2] with a gap y in [0, 2]; goal 1 at (7, 4.5) sits right behind it
WALL = (Rect(5.8, 2.0, 6.2, 6.0),)


def test_interpolated_goal_rule_uses_the_gap():
    rm = _roadmap()
    rm.update_costs(_map(*WALL))
    start = 4 * 8 + 4  # node (4.5, 4.5), 2.5 km left of goal 1, across the wall
    ys = _crossings(rm, rm.path(start, 1), (5.8, 6.2))
    assert ys and all(y <= 2.0 for y in ys)


def test_paper_goal_rule_jumps_the_wall():
    rm = _roadmap(goal_edge_rule="paper")
    rm.update_costs(_map(*WALL))
    start = 4 * 8 + 4
    path = rm.path(start, 1)
    ys = _crossings(rm, path, (5.8, 6.2))
    assert any(y > 2.0 for y in ys)  # the last edge flies over the wall into the goal
    into_goal = rm.node_is_goal[rm.edges[:, 1]]
    np.testing.assert_allclose(rm.edge_costs[into_goal], rm.edge_w2_squared[into_goal])


def test_enclosed_goal_is_unreachable():
    ring = (
        Rect(5.6, 3.2, 7.9, 3.4),
        Rect(5.6, 5.6, 7.9, 5.8),
        Rect(5.6, 3.2, 5.8, 5.8),
        Rect(7.7, 3.2, 7.9, 5.8),
    )
    rm = _roadmap()
    rm.update_costs(_map(*ring))
    table = rm.cost_to_go()
    inside = (
        (rm.node_means[:, 0] > 5.8)
        & (rm.node_means[:, 0] < 7.7)
        & (rm.node_means[:, 1] > 3.4)
        & (rm.node_means[:, 1] < 5.6)
    )
    assert np.all(np.isinf(table[~inside, 1]))
    assert np.all(np.isfinite(table[inside, 1]))
    assert np.all(np.isfinite(table[:, 0][~inside]))
    with pytest.raises(UnreachableGoalError, match=r"goal component 1 \(mean \[7.0, 4.5\]\)"):
        rm.path(0, 1)
    np.testing.assert_array_equal(
        rm.cost_to_go(backend="scipy")[:, 1] == np.inf, table[:, 1] == np.inf
    )


def test_blocked_edge_rule():
    # an obstacle swallowing node (3.5, 2.5): edges into it are blocked, edges out are not
    rm = _roadmap()
    rm.update_costs(_map(Rect(3.0, 2.0, 4.0, 3.0)))
    node = 2 * 8 + 3
    src, dst = rm.edges.T
    into = (dst == node) & (src != node)
    out = (src == node) & (dst != node)
    assert np.all(np.isinf(rm.edge_costs[into]))
    assert np.all(np.isfinite(rm.edge_costs[out]))
    # an edge passing over the obstacle between two free nodes is blocked
    left, right = 2 * 8 + 2, 2 * 8 + 4
    assert math.isinf(rm.graph[left][right]["weight"])
    soft = _roadmap(block_occupied_paths=False)
    soft.update_costs(_map(Rect(3.0, 2.0, 4.0, 3.0)))
    assert np.all(np.isfinite(soft.edge_costs))
    assert soft.graph[left][right]["weight"] > 4.0  # W2^2 = 4 plus the obstacle terms


# ----------------------------------------------------------------------------- updates


def test_the_networkx_graph_is_built_on_first_use_and_follows_the_costs():
    """The default scipy backend never builds the networkx graph; built late (after map
    updates and a change of the hard-wall rule) or early (then updated), it holds the same
    weights, equal to ``edge_costs``, and the networkx backend gives scipy's cost to go."""
    occupied = np.zeros((60, 80), dtype=bool)
    occupied[10:40, 38:42] = True
    late, early = _roadmap(), _roadmap()
    assert isinstance(early.graph, nx.DiGraph)
    for rm in (late, early):
        rm.update_costs(OccupancyGrid(occupied, RES))
        second = occupied.copy()
        second[20:45, 10:14] = True
        rm.update_costs(OccupancyGrid(second, RES))
        assert rm.set_hard_walls(False) > 0
        rm.cost_to_go()  # the scipy backend
    assert not late._nx.built
    for rm in (late, early):
        weights = np.array([rm.graph[u][v]["weight"] for u, v in rm.edges.tolist()])
        np.testing.assert_array_equal(weights, rm.edge_costs)
        assert rm.graph.number_of_edges() == rm.n_edges
    np.testing.assert_allclose(
        late.cost_to_go(backend="networkx"), late.cost_to_go(backend="scipy"), rtol=1e-12
    )
    with pytest.raises(ValueError, match="n_nodes"):
        from adoc_cvx.planning.cost_to_go import cost_to_go_table

        cost_to_go_table(None, late.goal_nodes, late.edges, late.edge_costs, "scipy")


def test_incremental_updates_equal_a_rebuild():
    rng = np.random.default_rng(7)
    base = np.zeros((60, 80), dtype=bool)
    base[10:40, 38:42] = True
    rm = _roadmap()
    rm.update_costs(OccupancyGrid(base, RES))
    occupied = base.copy()
    for _ in range(4):
        r, c = rng.integers(0, 55), rng.integers(0, 75)
        occupied[r : r + 5, c : c + 5] ^= True  # add or remove a 0.5 km block
        grid = OccupancyGrid(occupied, RES)
        before = rm.edge_costs.copy()
        update = rm.update_costs(grid)
        assert not update.rebuilt and update.n_interpolants < rm.n_interpolants
        assert update.n_changed_edges == int(np.sum(before != rm.edge_costs))
        fresh = _roadmap()
        fresh.update_costs(grid)
        np.testing.assert_array_equal(np.isinf(rm.edge_costs), np.isinf(fresh.edge_costs))
        fin = np.isfinite(fresh.edge_costs)
        # mapping's fields are float32 (FFT round-off < 1e-6 per Gaussian); a Gaussian missed
        # by the local update would be off by its whole mass change
        tol = MASS_ROUNDOFF * (rm.edge_steps.max() + 1)
        np.testing.assert_allclose(rm.edge_costs[fin], fresh.edge_costs[fin], rtol=0, atol=tol)
        np.testing.assert_allclose(
            rm.node_obstacle_mass, fresh.node_obstacle_mass, atol=MASS_ROUNDOFF
        )
        weights = np.array([rm.graph[u][v]["weight"] for u, v in rm.edges.tolist()])
        np.testing.assert_array_equal(weights, rm.edge_costs)
        np.testing.assert_allclose(
            rm.cost_to_go()[np.isfinite(fresh.cost_to_go())],
            fresh.cost_to_go()[np.isfinite(fresh.cost_to_go())],
            atol=100 * tol,
        )
    same = rm.update_costs(grid)
    assert same.n_changed_edges == 0 and same.n_interpolants == 0


def test_explicit_bbox_and_full_rebuild():
    rm = _roadmap()
    rm.update_costs(_map())
    grid = _map(Rect(1.0, 1.0, 1.5, 1.5))
    update = rm.update_costs(grid, bbox=(1.0, 1.0, 1.5, 1.5))
    assert update.bbox == (1.0, 1.0, 1.5, 1.5) and update.n_changed_edges > 0
    costs = rm.edge_costs.copy()
    again = rm.update_costs(grid, full=True)
    assert again.rebuilt and again.n_interpolants == rm.n_interpolants
    tol = MASS_ROUNDOFF * (rm.edge_steps.max() + 1)  # FFT round-off of the fields
    np.testing.assert_allclose(costs, rm.edge_costs, rtol=0, atol=tol)
    with pytest.raises(ValueError, match="bbox"):
        rm.update_costs(grid, bbox=(2.0, 1.0, 1.0, 3.0))
    with pytest.raises(TypeError, match="OccupancyGrid"):
        rm.update_costs(np.zeros((60, 80), dtype=bool))


# ----------------------------------------------------------------------------- stage costs


def test_transport_costs_of_node_components_equal_edge_costs():
    rm = _roadmap()
    rm.update_costs(_map(Rect(3.8, 0.0, 4.2, 3.0)))
    nodes = np.array([5, 20, rm.goal_nodes[1]])
    fast = rm.transport_costs(rm.node_means[nodes], rm.node_covariances[nodes])
    np.testing.assert_array_equal(fast.node_match, nodes)
    for row, node in enumerate(nodes):
        out = rm.edges[:, 0] == node
        np.testing.assert_array_equal(fast.cost[row, rm.edges[out, 1]], rm.edge_costs[out])
        others = np.setdiff1d(np.arange(rm.n_nodes), rm.edges[out, 1])
        assert np.all(np.isinf(fast.cost[row, others]))
    # the general path (a covariance off by 1e-9, so no node matches) agrees
    slow = rm.transport_costs(rm.node_means[nodes], rm.node_covariances[nodes] + 1e-9 * np.eye(2))
    assert np.all(slow.node_match == -1)
    np.testing.assert_array_equal(np.isinf(slow.cost), np.isinf(fast.cost))
    fin = np.isfinite(fast.cost)
    np.testing.assert_allclose(slow.cost[fin], fast.cost[fin], atol=1e-6)


def test_rejects_bad_options():
    means, covs = collocation_components(4, 4)
    with pytest.raises(ValueError, match="goal_edge_rule"):
        Roadmap(means, covs, _goal(), PlannerParams(goal_edge_rule="free"))
    with pytest.raises(ValueError, match="networkx"):
        Roadmap(means, covs, _goal(), PlannerParams(shortest_path_backend="bellman"))
    with pytest.raises(ValueError, match="d_th"):
        Roadmap(means, covs, _goal(), PlannerParams(d_th=-1.0))
    with pytest.raises(ValueError, match="coll_covs"):
        Roadmap(means, covs[:3], _goal())
    assert isinstance(_roadmap().graph, nx.DiGraph)
