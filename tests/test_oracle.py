"""Tests for adoc_cvx.sim.oracle: the oracle bound against an independent brute force
(heapq Dijkstra on the grid, every permutation for min-sum and bottleneck), the bottleneck
search against every permutation, the subsample rule and the unreachable cases."""

from __future__ import annotations

import heapq
import itertools
import math

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from adoc_cvx.exceptions import UnreachableGoalError
from adoc_cvx.ot import GMM
from adoc_cvx.sim import (
    OracleBound,
    bottleneck_assignment_cost,
    oracle_bound,
    sample_free_positions,
    summarize,
)
from adoc_cvx.world import OccupancyGrid

SPEED, DT = 5.0, 0.01  # 0.05 km per step


def walled_map(fine: int) -> OccupancyGrid:
    """2 km x 2 km, cells of 0.1 / fine km, a wall x in [0.9, 1.1) km, y < 1.5 km."""
    res = 0.1 / fine
    n = 20 * fine
    occ = np.zeros((n, n), dtype=bool)
    occ[: 15 * fine, 9 * fine : 11 * fine] = True
    if fine > 1:
        occ[15 * fine, 9 * fine] = True  # one fine cell that blocks a whole coarse cell
    return OccupancyGrid(occ, res)


def brute_coarse(truth: OccupancyGrid, factor: int) -> np.ndarray:
    ny, nx = truth.shape
    return np.array(
        [
            [truth.occupied[r : r + factor, c : c + factor].any() for c in range(0, nx, factor)]
            for r in range(0, ny, factor)
        ]
    )


def brute_dijkstra(blocked: np.ndarray, res: float, source: tuple[int, int]) -> dict:
    """Cell -> shortest path length, 8-connected, a diagonal needs both orthogonals free."""
    ny, nx = blocked.shape
    best = {source: 0.0}
    heap = [(0.0, source)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if d > best[(r, c)]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                r2, c2 = r + dr, c + dc
                if (dr, dc) == (0, 0) or not (0 <= r2 < ny and 0 <= c2 < nx):
                    continue
                if blocked[r2, c2] or (dr and dc and (blocked[r + dr, c] or blocked[r, c + dc])):
                    continue
                d2 = d + res * math.hypot(dr, dc)
                if d2 < best.get((r2, c2), math.inf) - 1e-12:
                    best[(r2, c2)] = d2
                    heapq.heappush(heap, (d2, (r2, c2)))
    return best


def brute_oracle(starts, goals, blocked, res):
    cells = lambda p: [(int(y // res), int(x // res)) for x, y in p]  # noqa: E731
    s_cells, g_cells = cells(starts), cells(goals)
    assert not any(blocked[c] for c in s_cells + g_cells)  # the test needs no snapping
    cost = np.array([[brute_dijkstra(blocked, res, s).get(g, math.inf) for g in g_cells]
                     for s in s_cells])  # fmt: skip
    n = len(starts)
    perms = list(itertools.permutations(range(n)))
    sums = [sum(cost[i, p[i]] for i in range(n)) for p in perms]
    longest = [max(cost[i, p[i]] for i in range(n)) for p in perms]
    return min(sums) / n, min(longest), cost


@pytest.mark.parametrize("fine", [1, 2])
def test_oracle_equals_brute_force_on_a_walled_map(fine: int) -> None:
    truth = walled_map(fine)
    starts = np.array([[0.25, 0.15], [0.35, 0.85], [0.55, 1.25], [0.15, 0.45], [0.65, 0.35],
                       [0.45, 1.75], [0.75, 0.95]])  # fmt: skip
    goal = GMM([0.6, 0.4], [[1.55, 0.5], [1.5, 1.0]], [0.01 * np.eye(2), 0.005 * np.eye(2)])
    seed = 11
    goals = sample_free_positions(goal, len(starts), truth, np.random.default_rng(seed))
    blocked = brute_coarse(truth, fine)
    mean, longest, cost = brute_oracle(starts, goals, blocked, 0.1)
    got = oracle_bound(starts, goal, truth, speed=SPEED, dt=DT, seed=seed)
    assert isinstance(got, OracleBound) and got.exact and got.n_matched == got.n_robots == 7
    assert got.resolution == pytest.approx(0.1)
    assert got.distance_km == pytest.approx(mean, rel=1e-12)
    assert got.longest_km == pytest.approx(longest, rel=1e-12)
    assert got.steps == math.ceil(longest / (SPEED * DT) - 1e-9)
    # the wall matters: robots below y = 1 km go round it, well beyond the straight line
    straight = np.linalg.norm(starts[:, None] - goals[None], axis=2)
    low = starts[:, 1] < 1.0
    assert np.all(cost[low] > straight[low] + 0.3)
    # the nearest-partner relaxation is a bound of the exact values
    assert got.relaxed_distance_km <= got.distance_km + 1e-12
    assert got.relaxed_longest_km <= got.longest_km + 1e-12


def test_separator_geodesics_equal_one_dijkstra_per_cell() -> None:
    """Through the separator (a column or row strictly between the two sides) the table is
    the one of a Dijkstra from every cell, on a map with two walls, each with a gap; with no
    line between the sides (interleaved cells) the direct path is taken."""
    from scipy.sparse import csgraph

    from adoc_cvx.planning import grid_graph
    from adoc_cvx.sim.oracle import _geodesics, _separator

    rng = np.random.default_rng(8)
    blocked = rng.random((30, 40)) < 0.12
    blocked[:, 18:20] = True
    blocked[5:9, 18:20] = False  # gap of 4 cells in the wall between the sides
    graph = grid_graph(blocked, 0.1)
    free = np.flatnonzero(~blocked.ravel())
    left = rng.choice(free[free % 40 < 12], 25)
    right = rng.choice(free[free % 40 > 26], 30)
    sep = _separator(blocked, np.unique(left), np.unique(right))
    assert sep.size == 4 and np.all(sep % 40 >= 18) and np.all(sep % 40 <= 19)
    brute = csgraph.dijkstra(graph, indices=left)[:, right]
    got = _geodesics(graph, left, right, blocked)
    assert np.array_equal(np.isfinite(got), np.isfinite(brute))
    assert np.isfinite(brute).mean() > 0.5  # most pairs connect through the gap
    ok = np.isfinite(brute)
    np.testing.assert_allclose(got[ok], brute[ok], rtol=1e-12, atol=0.0)
    # rows: the same through a row between a lower and an upper set
    low, high = free[free // 40 < 4], free[free // 40 > 20]
    assert _separator(blocked, low, high).size < min(np.unique(low).size, 40)
    brute = csgraph.dijkstra(graph, indices=low)[:, high]
    got = _geodesics(graph, low, high, blocked)
    ok = np.isfinite(brute)
    np.testing.assert_allclose(got[ok], brute[ok], rtol=1e-12, atol=0.0)
    # interleaved sides: no separator, one Dijkstra per distinct cell
    mixed = rng.choice(free, 20)
    assert _separator(blocked, mixed, rng.choice(free, 20)).size == blocked.size


def test_one_fine_cell_blocks_its_coarse_cell() -> None:
    """The fine map of walled_map(2) leaves the row y in [1.5, 1.55) open at x = 0.9 km;
    on the 0.1 km grid that coarse cell is blocked, so a robot going through the gap next to
    the wall's top has a longer geodesic than on walled_map(1)."""
    starts = np.array([[0.85, 1.45]])
    goal = GMM([1.0], [[1.15, 1.45]], [1e-6 * np.eye(2)])
    on_coarse = oracle_bound(starts, goal, walled_map(1), speed=SPEED, dt=DT, seed=0)
    on_fine = oracle_bound(starts, goal, walled_map(2), speed=SPEED, dt=DT, seed=0)
    assert on_fine.distance_km > on_coarse.distance_km + 0.05


def test_bottleneck_equals_every_permutation() -> None:
    rng = np.random.default_rng(5)
    infeasible = 0
    for forbidden in [0.0] * 5 + [0.2] * 10 + [0.6] * 10:
        cost = rng.integers(0, 6, size=(6, 6)).astype(float)  # many ties
        cost[rng.random((6, 6)) < forbidden] = np.inf
        perms = itertools.permutations(range(6))
        best = min(max(cost[i, p[i]] for i in range(6)) for p in perms)
        if math.isinf(best):
            infeasible += 1
            with pytest.raises(UnreachableGoalError):
                bottleneck_assignment_cost(cost)
        else:
            assert bottleneck_assignment_cost(cost) == best
            rows, cols = linear_sum_assignment(cost)  # a feasible matching: an upper bound
            upper = cost[rows, cols].max()
            assert bottleneck_assignment_cost(cost, upper=upper) == best
    assert 0 < infeasible < 25  # both branches were exercised


def test_bottleneck_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="square"):
        bottleneck_assignment_cost(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="upper"):
        bottleneck_assignment_cost(np.array([[1.0, 2.0], [2.0, 3.0]]), upper=1.0)
    with pytest.raises(ValueError, match="NaN"):
        bottleneck_assignment_cost(np.array([[np.nan, 1.0], [1.0, 1.0]]))
    # finite entries everywhere needed but no perfect matching: rows 0 and 1 share column 0
    cost = np.array([[1.0, np.inf, np.inf], [2.0, np.inf, np.inf], [3.0, 1.0, 1.0]])
    with pytest.raises(UnreachableGoalError):
        bottleneck_assignment_cost(cost)


def test_subsample_is_seeded_and_raised_to_the_relaxation() -> None:
    truth = walled_map(1)
    rng = np.random.default_rng(2)
    starts = sample_free_positions(GMM([1.0], [[0.4, 0.8]], [0.03 * np.eye(2)]), 60, truth, rng)
    goal = GMM([1.0], [[1.5, 0.8]], [0.03 * np.eye(2)])
    a = oracle_bound(starts, goal, truth, speed=SPEED, dt=DT, seed=3, max_robots=20)
    b = oracle_bound(starts, goal, truth, speed=SPEED, dt=DT, seed=3, max_robots=20)
    assert a == b and not a.exact and (a.n_matched, a.n_robots) == (20, 60)
    assert a.distance_km >= a.relaxed_distance_km and a.longest_km >= a.relaxed_longest_km
    assert a.steps >= math.ceil(a.relaxed_longest_km / (SPEED * DT) - 1e-9)
    full = oracle_bound(starts, goal, truth, speed=SPEED, dt=DT, seed=3)
    assert full.exact and full.distance_km == pytest.approx(a.distance_km, rel=0.15)


def test_start_next_to_a_wall_is_moved_to_a_free_coarse_cell() -> None:
    truth = walled_map(2)  # fine cell (30, 18) blocks the 0.1 km cell (15, 9)
    starts = np.array([[0.975, 1.525]])  # fine cell (30, 19): free, in that blocked cell
    assert not truth.is_occupied(starts)[0]
    goal = GMM([1.0], [[0.975, 1.525]], [1e-8 * np.eye(2)])
    got = oracle_bound(starts, goal, truth, speed=SPEED, dt=DT, seed=0)
    assert got.distance_km == 0.0 and got.steps == 0  # both moved to the same free cell


def test_walled_off_goal_raises_and_summarize_records_nan() -> None:
    occ = np.zeros((20, 20), dtype=bool)
    occ[8:14, 8:14] = True
    occ[9:13, 9:13] = False  # an empty room with no door
    truth = OccupancyGrid(occ, 0.1)
    goal = GMM([1.0], [[1.1, 1.1]], [1e-4 * np.eye(2)])
    starts = np.array([[0.2, 0.2], [0.3, 0.2]])
    with pytest.raises(UnreachableGoalError, match="walled off"):
        oracle_bound(starts, goal, truth, speed=SPEED, dt=DT, seed=0)
    traj = np.stack([starts, starts + [0.05, 0.0]])
    out = summarize(traj, dt=DT, truth=truth, goal=goal, speed=SPEED)
    assert math.isnan(out["oracle_distance_km"]) and math.isnan(out["oracle_steps"])
    assert math.isnan(out["distance_ratio"]) and math.isnan(out["time_ratio"])


def test_oracle_validation() -> None:
    truth = walled_map(1)
    goal = GMM([1.0], [[1.5, 0.5]], [0.01 * np.eye(2)])
    starts = np.array([[0.2, 0.2]])
    with pytest.raises(ValueError, match="starts must have shape"):
        oracle_bound(np.zeros((3, 3)), goal, truth, speed=SPEED, dt=DT)
    with pytest.raises(ValueError, match="speed"):
        oracle_bound(starts, goal, truth, speed=0.0, dt=DT)
    with pytest.raises(ValueError, match="dt"):
        oracle_bound(starts, goal, truth, speed=SPEED, dt=-1.0)
    with pytest.raises(ValueError, match="max_robots"):
        oracle_bound(starts, goal, truth, speed=SPEED, dt=DT, max_robots=0)
    with pytest.raises(ValueError, match="resolution"):
        oracle_bound(starts, goal, truth, speed=SPEED, dt=DT, resolution=float("nan"))


def test_summarize_reports_the_oracle_of_its_starts() -> None:
    truth = walled_map(2)
    rng = np.random.default_rng(4)
    starts = sample_free_positions(GMM([1.0], [[0.4, 1.0]], [0.02 * np.eye(2)]), 30, truth, rng)
    goal = GMM([1.0], [[1.6, 1.0]], [0.02 * np.eye(2)])
    traj = np.stack([starts + [0.0, 0.05 * k] for k in range(4)])  # 3 steps up
    out = summarize(traj, dt=DT, truth=truth, goal=goal, speed=SPEED, oracle_seed=9)
    bound = oracle_bound(starts, goal, truth, speed=SPEED, dt=DT, seed=9)
    assert out["oracle_distance_km"] == bound.distance_km
    assert out["oracle_steps"] == bound.steps
    assert out["distance_ratio"] == pytest.approx(out["mean_distance_km"] / bound.distance_km)
    assert out["time_ratio"] == pytest.approx(3 / bound.steps)
    # the default seed comes from the starts: the same run gives the same oracle
    again = summarize(traj, dt=DT, truth=truth, goal=goal, speed=SPEED)
    assert again == summarize(traj, dt=DT, truth=truth, goal=goal, speed=SPEED)
    assert "oracle_steps" not in summarize(traj, dt=DT, truth=truth, goal=goal)


def test_oracle_of_a_changing_world_uses_the_final_truth() -> None:
    # the wall at x = 0.9-1.1 km opens at frame 2: the oracle of the run is the one on the
    # final map (a straight crossing), shorter than the one on the map at t = 0
    truth = walled_map(2)
    opened = OccupancyGrid(np.zeros(truth.shape, dtype=bool), truth.resolution)
    rng = np.random.default_rng(4)
    starts = sample_free_positions(GMM([1.0], [[0.4, 1.0]], [0.02 * np.eye(2)]), 30, truth, rng)
    goal = GMM([1.0], [[1.6, 1.0]], [0.02 * np.eye(2)])
    traj = np.stack([starts + [0.05 * k, 0.0] for k in range(4)])
    out = summarize(
        traj,
        dt=DT,
        truth=truth,
        goal=goal,
        speed=SPEED,
        oracle_seed=9,
        truth_changes=[(2, opened)],
    )
    final = oracle_bound(starts, goal, opened, speed=SPEED, dt=DT, seed=9)
    first = oracle_bound(starts, goal, truth, speed=SPEED, dt=DT, seed=9)
    assert out["oracle_distance_km"] == final.distance_km
    assert out["oracle_steps"] == final.steps
    assert final.distance_km < first.distance_km
