"""Issue 14: "unreachable" decided on the cells of the sensed obstacles, doubted obstacles,
and the replan when a map change lowers the cost to go."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from adoc_cvx.exceptions import UnreachableGoalError
from adoc_cvx.mapping import MapUpdate, make_mapper
from adoc_cvx.ot import GMM
from adoc_cvx.planning import (
    ADOCPlanner,
    PlannerParams,
    Roadmap,
    RouteGeodesics,
    SuccessParams,
    SwarmEstimator,
    SwarmFeedback,
    collocation_components,
)
from adoc_cvx.planning.exploration import enclosed_goals
from adoc_cvx.planning.segments import cost_to_go_drop
from adoc_cvx.world import OccupancyGrid, Rect, Region, rasterize

RES = 0.1
W, H = 8.0, 6.0


def _flood_fill_reaches(free: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> bool:
    """Brute force: breadth-first search over 8-connected free cells."""
    seen = np.zeros_like(free)
    queue = deque([start])
    seen[start] = True
    while queue:
        r, c = queue.popleft()
        if (r, c) == goal:
            return True
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                inside = 0 <= rr < free.shape[0] and 0 <= cc < free.shape[1]
                if inside and free[rr, cc] and not seen[rr, cc]:
                    seen[rr, cc] = True
                    queue.append((rr, cc))
    return False


RING = [(5.0, 0.8, 5.3, 2.8), (6.7, 0.8, 7.0, 2.8), (5.3, 0.8, 6.7, 1.1), (5.3, 2.5, 6.7, 2.8)]


@pytest.mark.parametrize("hole_rows", [0, 1, 3])
def test_enclosed_goals_matches_a_brute_force_flood_fill(hole_rows: int) -> None:
    ring = rasterize([Rect(*r) for r in RING], Region(W, H), RES)
    occupied = ring.occupied.copy()
    occupied[18 : 18 + hole_rows, 50:53] = False  # a hole through the ring's left wall
    grid = OccupancyGrid(occupied, RES)
    start = GMM([0.6, 0.4], [[1.5, 2.5], [3.0, 4.0]], [0.3 * np.eye(2)] * 2)
    # goal 0 inside the ring, goal 1 outside, goal 2 in the ring's right wall, one cell from
    # its inner face (so its nearest free cell is inside)
    goal = GMM([0.4, 0.4, 0.2], [[6.0, 1.8], [7.5, 4.5], [6.75, 1.85]], [0.2 * np.eye(2)] * 3)
    found = enclosed_goals(grid, start, goal)
    (s_row, s_col), free = (25, 15), ~occupied
    brute = tuple(
        i
        for i, cell in enumerate([(18, 60), (45, 75), (18, 66)])
        if not _flood_fill_reaches(free, (s_row, s_col), cell)
    )
    assert found == brute
    assert found == ((0, 2) if hole_rows == 0 else ())


def _planner(goal: GMM, **kw) -> ADOCPlanner:
    params = PlannerParams(d_th=2.5, solver="emd", **kw)
    means, covs = collocation_components(W, H, spacing=1.0, covariance=0.3 * np.eye(2))
    return ADOCPlanner(Roadmap(means, covs, goal, params), goal, params)


def _sensed(grid: OccupancyGrid) -> MapUpdate:
    """Every obstacle of ``grid`` sensed, nothing believed or doubted."""
    empty = OccupancyGrid(np.zeros(grid.shape, dtype=bool), RES)
    return MapUpdate(False, None, 0, empty, 1.0, grid, empty)


def test_a_cut_off_the_cells_do_not_confirm_is_probed_not_reported() -> None:
    start = GMM([1.0], [[1.5, 2.5]], [0.3 * np.eye(2)])
    goal = GMM([1.0], [[6.5, 3.5]], [0.2 * np.eye(2)])
    wall = rasterize([Rect(3.75, 0.0, 4.25, 6.0)], Region(W, H), RES)
    holed = wall.occupied.copy()
    holed[30, :] = False  # one 0.1 km row open at y = 3.0-3.1: finer than the roadmap
    holed_grid = OccupancyGrid(holed, RES)
    planner = _planner(goal)
    planner.reset(start, holed_grid)
    planner.roadmap.update_costs(holed_grid)
    assert not np.isfinite(planner.roadmap.cost_to_go([0])).any()  # the roadmap cuts it off
    planner.next_target(holed_grid, _sensed(holed_grid))  # the cells do not: no error
    assert planner.records[-1].exploring
    assert np.isfinite(planner.records[-1].value_bound)
    planner.reset(start, wall)  # the hole sensed closed: enclosed, named
    with pytest.raises(UnreachableGoalError, match=r"goal component\(s\) 0 .*flood fill"):
        planner.next_target(wall, _sensed(wall))


@pytest.mark.parametrize("kind", ["hilbert", "grid"])
def test_an_obstacle_found_partly_free_is_doubted_where_not_seen_since(kind: str) -> None:
    # prior: a wall (two touching rectangles: one obstacle) and a separate block
    prior = rasterize(
        [Rect(3.75, 0.0, 4.25, 3.0), Rect(3.75, 3.0, 4.25, 6.0), Rect(6.5, 2.0, 7.0, 3.0)],
        Region(W, H),
        RES,
    )
    truth = rasterize(
        [Rect(3.75, 3.0, 4.25, 6.0), Rect(6.5, 2.0, 7.0, 3.0)], Region(W, H), RES
    )  # the lower half of the wall is not there
    mapper = make_mapper(kind, truth=truth, prior=prior, sensor_radius=0.6)
    assert not mapper.update(np.array([[2.0, 5.0]])).doubted.occupied.any()  # nothing seen
    update = mapper.update(np.array([[3.5, 1.0]]))  # sees part of the lower half: free
    doubted = update.doubted.occupied
    seen = mapper.sensed_mask()
    m = mapper.obstacle_map().occupied
    wall = prior.occupied.copy()
    wall[:, 60:] = False
    # brute force: the wall's cells of m not seen since (or seen free), within the sensor
    # radius of a wall cell sensed free
    freed = np.argwhere(wall & seen & ~truth.occupied)
    cells = np.argwhere(np.ones(m.shape, dtype=bool))
    gap = np.sqrt(((cells[:, None, :] - freed[None, :, :]) ** 2).sum(-1)).min(axis=1) * RES
    near = (gap <= 0.6).reshape(m.shape)
    expected = m & wall & (~seen | ~truth.occupied) & near
    np.testing.assert_array_equal(doubted, expected)
    assert doubted[18, 39] and not doubted[45, 40]  # near the contradiction only
    assert not doubted[25, 67]  # the block was never contradicted
    # a doubted cell sensed again is known again: free (m clears it) or occupied (real)
    update = mapper.update(np.array([[3.6, 2.2]]))
    assert not update.doubted.occupied[18, 39] and mapper.sensed_mask()[18, 39]
    assert not (update.doubted.occupied & mapper.sensed_mask() & truth.occupied).any()


def test_a_cheaper_map_triggers_a_replan_and_a_small_change_does_not() -> None:
    start = GMM([1.0], [[1.5, 1.5]], [0.3 * np.eye(2)])
    goal = GMM([1.0], [[6.5, 1.5]], [0.2 * np.eye(2)])
    region = Region(W, H)
    upper = Rect(3.75, 2.0, 4.25, 4.8)  # the only gap at y = 4.8-6
    door = Rect(3.75, 0.0, 4.25, 2.0)
    far = Rect(0.2, 5.2, 0.6, 5.6)
    closed = rasterize([upper, door, far], region, RES)
    opened = rasterize([upper, far], region, RES)
    nudged = rasterize([upper, door], region, RES)  # frees a block far from every path
    planner = _planner(goal)
    planner.reset(start, closed)
    planner.next_target(closed)
    assert [r.reason for r in planner.records] == ["initial"]
    planner.next_target(nudged)  # cells freed, cost to go unchanged: no replan
    assert len(planner.records) == 1
    planner.next_target(opened)
    assert [r.reason for r in planner.records] == ["initial", "map_cheaper"]
    # the drop the trigger saw, recomputed on a fresh roadmap of the opened map
    first = planner.records[0]
    fresh = _planner(goal).roadmap
    fresh.update_costs(opened)
    assert planner.records[1].value_bound < first.value_bound
    assert planner.records[1].value_bound >= fresh.cost_to_go().min(axis=1).min()


def test_cost_to_go_drop_is_the_coupled_difference_of_shortest_paths() -> None:
    goal = GMM([0.5, 0.5], [[6.5, 1.5], [6.5, 4.5]], [0.2 * np.eye(2)] * 2)
    closed = rasterize([Rect(3.75, 0.0, 4.25, 5.0)], Region(W, H), RES)
    opened = rasterize([Rect(3.75, 2.0, 4.25, 5.0)], Region(W, H), RES)
    roadmap = _planner(goal).roadmap
    roadmap.update_costs(closed)
    old_table = roadmap.cost_to_go()
    nodes, goals = np.array([0, 9, 17]), np.array([0, 1, 0])
    weights = np.array([0.2, 0.5, 0.3])
    pairs = (nodes, goals, weights, old_table[nodes, goals])
    drop, predicted = cost_to_go_drop(roadmap, pairs, opened)
    fresh = _planner(goal).roadmap
    fresh.update_costs(opened)
    new = fresh.cost_to_go()[nodes, goals]
    assert predicted == pytest.approx(weights @ old_table[nodes, goals], rel=1e-12)
    assert drop == pytest.approx(weights @ (old_table[nodes, goals] - new), rel=1e-6)
    assert drop > 0


def _feedback(goal: GMM, feedback: str = "measured") -> SwarmFeedback:
    planner = _planner(goal)
    estimator = SwarmEstimator(W, H, spacing=1.0, covariance=0.3 * np.eye(2), goal=goal)
    return SwarmFeedback(
        planner,
        estimator,
        goal,
        SuccessParams(),
        feedback=feedback,
        tolerance=0.5,
        restart_after_steps=50,
    )


@pytest.mark.parametrize("feedback", ["planned", "measured"])
def test_an_enclosure_is_judged_from_the_robots_not_from_a_mean_in_the_wall(feedback) -> None:
    # the ring is sensed closed around goal 0; the robots lag below it, while the component
    # they follow has its mean in the ring's bottom wall, one cell from its inner face (so
    # its nearest free cell is inside the ring): judged from that mean the goal looks
    # reachable and the planner probes; judged from the robots it is enclosed
    ring = rasterize([Rect(*r) for r in RING], Region(W, H), RES)
    goal = GMM([0.5, 0.5], [[6.0, 1.8], [2.0, 4.5]], [0.1 * np.eye(2)] * 2)
    start = GMM([0.5, 0.5], [[6.0, 1.05], [2.0, 3.0]], [0.1 * np.eye(2)] * 2)
    assert enclosed_goals(ring, start, goal) == ()  # the mean's nearest free cell is inside
    rng = np.random.default_rng(3)
    robots = np.vstack(
        [[6.0, 0.4] + 0.1 * rng.standard_normal((20, 2)), [2.0, 3.0] + rng.random((20, 2))]
    )
    assert enclosed_goals(ring, robots, goal) == (0,)
    swarm = _feedback(goal, feedback)
    swarm.planner.reset(start, ring)
    with pytest.raises(UnreachableGoalError, match=r"goal component\(s\) 0 .*flood fill"):
        swarm.next_target(0, robots, ring, _sensed(ring))
    # with a hole in the ring the same swarm plans on
    holed = ring.occupied.copy()
    holed[8:11, 59:61] = False  # through the bottom wall at x = 5.9-6.1
    holed_grid = OccupancyGrid(holed, RES)
    swarm = _feedback(goal, feedback)
    swarm.planner.reset(start, holed_grid)
    swarm.next_target(0, robots, holed_grid, _sensed(holed_grid))
    assert swarm.planner.records


def test_the_probe_is_followed_on_the_sensed_obstacles() -> None:
    # the ring is closed in m_k, but its lower left corner is only inferred (occupied, never
    # sensed): the cells do not enclose the goal, the planner probes, and the segment is
    # followed on the sensed obstacles, on which a route into the ring exists (on m_k none)
    ring = rasterize([Rect(*r) for r in RING], Region(W, H), RES)
    known = ring.occupied.copy()
    known[8:14, 50:56] = False  # the corner x 5.0-5.6, y 0.8-1.4 not sensed
    known_grid = OccupancyGrid(known, RES)
    empty = OccupancyGrid(np.zeros(ring.shape, dtype=bool), RES)
    update = MapUpdate(False, None, 0, empty, 1.0, known_grid, empty)
    goal = GMM([0.5, 0.5], [[6.0, 1.8], [2.0, 4.5]], [0.1 * np.eye(2)] * 2)
    start = GMM([0.5, 0.5], [[7.6, 1.8], [2.0, 3.0]], [0.1 * np.eye(2)] * 2)
    planner = _planner(goal)
    planner.reset(start, ring)
    planner.next_target(ring, update)
    assert planner.records[-1].exploring
    assert planner.route_map is known_grid
    geodesics = RouteGeodesics()
    outside, inside = np.array([[7.6, 1.8]]), np.array([[6.0, 1.8]])
    assert np.isfinite(geodesics.distances(planner.route_map, outside, inside)).all()
    assert np.isinf(geodesics.distances(ring, outside, inside)).all()
