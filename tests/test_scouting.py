"""Scouts (adoc_cvx.planning.scouting): the point they look at, its weight, its retirement,
and that on a map whose prior hides the short way they find it."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
from _grids import networkx_grid_graph

from adoc_cvx.exceptions import ParameterError
from adoc_cvx.ot import GMM
from adoc_cvx.planning import PlannerParams, ScoutPlan, scout_points, with_scouts
from adoc_cvx.planning.grid_paths import coarse_occupancy
from adoc_cvx.planning.scouting import _pessimistic_map
from adoc_cvx.world import OccupancyGrid

RES = 0.1
CELL = 0.2


def _wall_maps(gap_top: bool = True) -> tuple[OccupancyGrid, OccupancyGrid]:
    """A 6 x 4 km region, a wall at x in [2.9, 3.1]: m_k shows it with a gap at the top
    (y > 3.4); the whole wall is belief-only (never sensed)."""
    ny, nx_ = 40, 60
    occ = np.zeros((ny, nx_), dtype=bool)
    occ[:, 29:31] = True
    if gap_top:
        occ[34:, 29:31] = False
    return OccupancyGrid(occ, RES), OccupancyGrid(occ.copy(), RES)


def _goal(means: list[list[float]], weights: list[float] | None = None) -> GMM:
    n = len(means)
    return GMM(weights or [1.0 / n] * n, means, [0.04 * np.eye(2)] * n)


def _cell(p: np.ndarray) -> tuple[int, int]:
    return int(p[1] / CELL), int(p[0] / CELL)


def test_scout_point_is_the_last_free_cell_of_an_optimistic_shortest_path() -> None:
    m_k, belief = _wall_maps()
    mean, goal = np.array([[1.0, 1.0]]), np.array([[5.0, 1.0]])
    points, cells, pairs = scout_points(mean, m_k, belief, goal, resolution=CELL)
    assert points.shape == (1, 2) and pairs.tolist() == [[0, 0]]
    blocked, _ = coarse_occupancy(m_k, CELL)
    optimistic, _ = coarse_occupancy(OccupancyGrid(m_k.occupied & ~belief.occupied, RES), CELL)
    g_opt, g_bel = networkx_grid_graph(optimistic, CELL), networkx_grid_graph(blocked, CELL)
    start, target, point = _cell(mean[0]), _cell(goal[0]), _cell(points[0])
    d_opt = nx.dijkstra_path_length(g_opt, start, target)
    # the believed route goes round by the gap: a hidden gap on the straight line saves more
    # than two cells, so a scout is sent
    assert nx.dijkstra_path_length(g_bel, start, target) > d_opt + 2 * CELL
    # the point is free on m_k, on a shortest optimistic path, and next to the belief cell
    assert not blocked[point]
    via = nx.dijkstra_path_length(g_opt, start, point) + nx.dijkstra_path_length(
        g_opt, point, target
    )
    assert via == pytest.approx(d_opt)
    r, c = divmod(int(cells[0]), blocked.shape[1])
    assert blocked[r, c] and max(abs(r - point[0]), abs(c - point[1])) == 1
    assert points[0, 0] < 2.9  # before the wall, on the robots' side


def test_a_goal_only_beliefs_cut_off_gets_a_scout_at_the_first_belief_on_the_way() -> None:
    """m_k shows the wall closed from end to end, all of it belief-only: the goal is cut off
    on m_k (d_b infinite) but not on the optimistic map, so one scout per goal (from the
    component nearest to it) goes to the last free cell of an optimistic shortest path,
    next to its first belief cell; with the wall sensed (nothing belief-only) there is none
    (the enclosure is proven)."""
    m_k, belief = _wall_maps(gap_top=False)
    mean, goal = np.array([[1.0, 1.0]]), np.array([[5.0, 1.0]])
    blocked, _ = coarse_occupancy(m_k, CELL)
    g_bel = networkx_grid_graph(blocked, CELL)
    start, target = _cell(mean[0]), _cell(goal[0])
    assert not nx.has_path(g_bel, start, target)
    two = np.array([[2.0, 1.0], [1.0, 1.0]])  # the first is nearer the goal
    assert scout_points(two, m_k, belief, goal, resolution=CELL)[2].tolist() == [[0, 0]]
    points, cells, pairs = scout_points(mean, m_k, belief, goal, resolution=CELL)
    assert points.shape == (1, 2) and pairs.tolist() == [[0, 0]]
    optimistic, _ = coarse_occupancy(OccupancyGrid(m_k.occupied & ~belief.occupied, RES), CELL)
    g_opt = networkx_grid_graph(optimistic, CELL)
    point = _cell(points[0])
    via = nx.dijkstra_path_length(g_opt, start, point) + nx.dijkstra_path_length(
        g_opt, point, target
    )
    assert via == pytest.approx(nx.dijkstra_path_length(g_opt, start, target))
    r, c = divmod(int(cells[0]), blocked.shape[1])
    assert blocked[r, c] and not blocked[point] and max(abs(r - point[0]), abs(c - point[1])) == 1
    sensed = OccupancyGrid(np.zeros_like(belief.occupied), RES)
    assert scout_points(mean, m_k, sensed, goal, resolution=CELL)[0].shape == (0, 2)


def test_no_scout_when_the_believed_route_is_already_the_shortest() -> None:
    m_k, belief = _wall_maps()
    pdf = GMM([1.0], [[1.0, 3.8]], [0.04 * np.eye(2)])  # level with the gap: goes straight
    plan = ScoutPlan(_goal([[5.0, 3.8]]), resolution=CELL, fraction=0.05, sensor_radius=1.0)
    assert plan.augment(pdf, m_k, belief, 100) is pdf
    # and none when nothing is belief-only, or the fraction is 0
    mean_low = GMM([1.0], [[1.0, 1.0]], [0.04 * np.eye(2)])
    empty = OccupancyGrid(np.zeros_like(belief.occupied), RES)
    assert plan.augment(mean_low, m_k, empty, 100) is mean_low
    off = ScoutPlan(_goal([[5.0, 1.0]]), resolution=CELL, fraction=0.0, sensor_radius=1.0)
    assert off.augment(mean_low, m_k, belief, 100) is mean_low


def test_scout_components_take_their_weight_from_the_nearest_component() -> None:
    """Both points are nearest to the second component, which can spare 0.03: it alone pays."""
    pdf = GMM([0.25, 0.75], [[0.0, 0.0], [1.0, 1.0]], [np.eye(2), np.eye(2)])
    points, weights = np.array([[2.0, 2.0], [3.0, 3.0]]), np.array([0.01, 0.02])
    out = with_scouts(pdf, points, weights)
    assert out.n_components == 4
    np.testing.assert_allclose(out.weights.sum(), 1.0)
    np.testing.assert_allclose(out.weights[2:], weights)
    np.testing.assert_allclose(out.weights[:2], [0.25, 0.75 - 0.03])
    np.testing.assert_allclose(out.means[2:], points)


def test_scouts_of_a_tiny_swarm_never_take_more_than_a_quarter_of_it() -> None:
    """One robot and three points: one robot per point would be three swarms; the scouts'
    weights are scaled to a quarter together and the mass is kept."""
    pdf = GMM([0.4, 0.6], [[0.0, 0.0], [5.0, 5.0]], [np.eye(2), np.eye(2)])
    points = np.array([[0.5, 0.0], [5.5, 5.0], [4.0, 4.0]])
    out = with_scouts(pdf, points, np.ones(3))
    np.testing.assert_allclose(out.weights[2:], [0.25 / 3] * 3)
    np.testing.assert_allclose(out.weights.sum(), 1.0)
    assert np.all(out.weights >= 0)


def test_scouts_a_component_cannot_spare_come_from_every_component() -> None:
    """The first point's nearest component (weight 0.02) would lose more than half: its scout
    is paid by both in proportion; the second point's by its nearest alone."""
    pdf = GMM([0.02, 0.98], [[0.0, 0.0], [5.0, 5.0]], [np.eye(2), np.eye(2)])
    points, weights = np.array([[0.5, 0.0], [5.5, 5.0]]), np.array([0.015, 0.01])
    out = with_scouts(pdf, points, weights)
    kept = np.array([0.02, 0.98 - 0.01])
    np.testing.assert_allclose(out.weights[:2], kept * (1 - 0.015 / kept.sum()))
    np.testing.assert_allclose(out.weights.sum(), 1.0)


def test_a_scout_point_is_kept_until_its_belief_cell_is_sensed() -> None:
    m_k, belief = _wall_maps()
    goal = _goal([[5.0, 1.0]])
    pdf = GMM([1.0], [[1.0, 1.0]], [0.04 * np.eye(2)])
    plan = ScoutPlan(goal, resolution=CELL, fraction=0.02, sensor_radius=1.0)
    first = plan.augment(pdf, m_k, belief, 400)
    assert first.n_components == 2
    point = plan.points[0].copy()
    # the weight: the fraction of its source's, at least one robot
    np.testing.assert_allclose(first.weights[1], 0.02)
    tiny = ScoutPlan(goal, resolution=CELL, fraction=1e-4, sensor_radius=1.0)
    np.testing.assert_allclose(tiny.augment(pdf, m_k, belief, 400).weights[1], 1 / 400)
    # the component moves on a little (another row): the point stays, no second one within
    # the sensor radius
    moved = GMM([1.0], [[1.3, 1.3]], [0.04 * np.eye(2)])
    plan.augment(moved, m_k, belief, 400)
    np.testing.assert_array_equal(plan.points, point[None, :])
    # sensed: the wall near the point is no longer belief-only; the point retires and the
    # next one lies further along the wall, outside the sensed stretch
    sensed = belief.occupied.copy()
    sensed[:20, :] = False
    again = plan.augment(moved, m_k, OccupancyGrid(sensed, RES), 400)
    assert not np.any(np.all(plan.points == point, axis=1))
    assert again.n_components == 2 and plan.points[0, 1] >= 2.0 - CELL


def test_each_goal_gets_its_own_scout_point_shared_by_the_goal_weights() -> None:
    """One component bound for two goals: the near goal's believed route is straight (no
    scout), the far one's goes round the wall; its scout takes f * w_c * w_goal."""
    m_k, belief = _wall_maps()
    goal = _goal([[3.5, 3.8], [5.0, 1.0]], [0.3, 0.7])
    pdf = GMM([1.0], [[1.0, 2.0]], [0.04 * np.eye(2)])
    points, _, pairs = scout_points(pdf.means, m_k, belief, goal.means, resolution=CELL)
    assert pairs.tolist() == [[0, 1]]
    plan = ScoutPlan(goal, resolution=CELL, fraction=0.05, sensor_radius=1.0)
    out = plan.augment(pdf, m_k, belief, 1000)
    np.testing.assert_allclose(out.weights[1], 0.05 * 0.7)
    np.testing.assert_allclose(out.means[1], points[0])


def test_a_scout_point_that_becomes_occupied_retires() -> None:
    m_k, belief = _wall_maps()
    pdf = GMM([1.0], [[1.0, 1.0]], [0.04 * np.eye(2)])
    plan = ScoutPlan(_goal([[5.0, 1.0]]), resolution=CELL, fraction=0.02, sensor_radius=0.5)
    plan.augment(pdf, m_k, belief, 400)
    point = plan.points[0].copy()
    grown = m_k.occupied.copy()
    r, c = int(point[1] / RES), int(point[0] / RES)
    grown[r - 2 : r + 3, c - 2 : c + 3] = True  # a sensed obstacle now covers the point
    out = plan.augment(pdf, OccupancyGrid(grown, RES), belief, 400)
    assert not np.any(np.all(plan.points == point, axis=1))
    assert np.all(np.linalg.norm(out.means[1:] - point, axis=1) > 0)


@pytest.mark.parametrize(("shape", "resolution"), [((40, 60), 0.2), ((37, 41), 0.5), ((9, 7), 0.1)])
def test_coarse_occupancy_is_the_any_over_each_block(shape, resolution) -> None:
    """Brute force: a coarse cell is blocked iff some map cell inside it is occupied (the
    grid padded with free cells to whole blocks)."""
    occ = np.random.default_rng(3).random(shape) < 0.07
    blocked, cell = coarse_occupancy(OccupancyGrid(occ, RES), resolution)
    f = max(1, round(resolution / RES))
    assert cell == pytest.approx(f * RES)
    for r in range(blocked.shape[0]):
        for c in range(blocked.shape[1]):
            assert blocked[r, c] == occ[r * f : (r + 1) * f, c * f : (c + 1) * f].any()


@pytest.mark.parametrize("bad", [-0.01, 0.3])
def test_scout_fraction_outside_its_range_is_rejected(bad: float) -> None:
    with pytest.raises(ParameterError, match="scout_fraction"):
        PlannerParams(scout_fraction=bad)


def test_pessimistic_map_closes_the_unsensed_cells_within_the_radius_of_an_obstacle() -> None:
    """Brute force: a cell is blocked iff m_k blocks it, or it is unsensed and some blocked
    cell lies within the radius (in cells, centre to centre)."""
    rng = np.random.default_rng(11)
    believed = rng.random((18, 23)) < 0.06
    seen = rng.random(believed.shape) < 0.4
    radius = 2.6
    out = _pessimistic_map(believed, seen, radius)
    obstacles = np.argwhere(believed)
    for (r, c), value in np.ndenumerate(out):
        near = np.any(np.hypot(obstacles[:, 0] - r, obstacles[:, 1] - c) <= radius)
        assert value == (believed[r, c] or (near and not seen[r, c]))
    assert np.array_equal(_pessimistic_map(believed, seen, 0.5), believed)


def _gap_wall() -> OccupancyGrid:
    """A 6 x 4 km region, a wall at x in [2.9, 3.1] with a 1 km gap at y in [1.5, 2.5]."""
    occ = np.zeros((40, 60), dtype=bool)
    occ[:, 29:31] = True
    occ[15:25, 29:31] = False
    return OccupancyGrid(occ, RES)


def test_a_scout_goes_ahead_to_a_narrow_passage_nobody_has_sensed() -> None:
    """The only route crosses a 1 km gap (narrower than two sensor radii) that nobody sensed:
    a passage scout goes to the route's first cell within a sensor radius of the wall; once
    the robots' side and the gap are sensed, the point moves on past the gap; when every
    cell is sensed, no passage scout is left."""
    m_k = _gap_wall()
    none = OccupancyGrid(np.zeros_like(m_k.occupied), RES)
    seen = np.zeros_like(m_k.occupied)
    seen[:, :10] = True  # around the start only
    pdf = GMM([1.0], [[0.5, 2.0]], [0.04 * np.eye(2)])
    plan = ScoutPlan(_goal([[5.5, 2.0]]), resolution=CELL, fraction=0.05, sensor_radius=1.0)
    # without the sensed cells there are only belief scouts, and no cell is belief-only here
    assert plan.augment(pdf, m_k, none, 100) is pdf
    out = plan.augment(pdf, m_k, none, 100, observed=OccupancyGrid(seen, RES))
    assert out.n_components == 2 and plan.points.shape == (1, 2)
    point = plan.points[0]
    # on the straight route (coarse row y 2.0-2.2), at its first cell within a sensor radius
    # (five cells) of a wall cell: (2.1, 2.1) is 4.5 cells from the wall end at (2.9, 1.5)
    assert point == pytest.approx([2.1, 2.1])
    seen[:, :31] = True  # the left side and the gap are sensed
    plan.augment(pdf, m_k, none, 100, observed=OccupancyGrid(seen.copy(), RES))
    assert plan.points.shape == (1, 2) and plan.points[0, 0] > 3.0  # past the gap
    everything = OccupancyGrid(np.ones_like(m_k.occupied), RES)
    assert plan.augment(pdf, m_k, none, 100, observed=everything) is pdf
    assert plan.points.shape == (0, 2)


def test_without_belief_cells_the_fields_are_not_refreshed_for_the_same_maps(monkeypatch) -> None:
    """A mapper that reports no belief cells (None): the same maps twice refresh once."""
    from adoc_cvx.planning import scouting

    calls = []
    original = scouting._Fields.refreshed.__func__

    def counted(cls, *args, **kwargs):
        calls.append(1)
        return original(cls, *args, **kwargs)

    monkeypatch.setattr(scouting._Fields, "refreshed", classmethod(counted))
    m_k = _gap_wall()
    seen = np.zeros_like(m_k.occupied)
    seen[:, :10] = True
    observed = OccupancyGrid(seen, RES)
    pdf = GMM([1.0], [[0.5, 2.0]], [0.04 * np.eye(2)])
    plan = ScoutPlan(_goal([[5.5, 2.0]]), resolution=CELL, fraction=0.05, sensor_radius=1.0)
    plan.augment(pdf, m_k, None, 100, observed=observed)
    plan.augment(pdf, m_k, None, 100, observed=observed)
    assert len(calls) == 1 and plan.points.shape == (1, 2)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_route_hits_marks_exactly_the_paths_a_pessimistic_map_can_lengthen(seed: int) -> None:
    """``_route_hits`` against a walk of every path (brute force), and where a path is not
    hit the pessimistic distance equals the believed one (full Dijkstras on both maps)."""
    from scipy.sparse import csgraph

    from adoc_cvx.planning.grid_paths import GridGraphs
    from adoc_cvx.planning.scouting import _route_hits

    rng = np.random.default_rng(seed)
    shape = (18, 23)
    believed = rng.random(shape) < 0.15
    pessimistic = believed | (rng.random(shape) < 0.08)
    goals = np.flatnonzero(~pessimistic.ravel())[[0, -1]]
    graphs = GridGraphs(shape, 0.25)
    d_b, pred = csgraph.dijkstra(
        graphs.graph(believed), directed=True, indices=goals, return_predecessors=True
    )
    d_p = csgraph.dijkstra(graphs.graph(pessimistic), directed=True, indices=goals)
    flat = pessimistic.ravel()
    hits = _route_hits(pred, flat, shape)
    cx = shape[1]
    for g in range(goals.size):
        for cell in range(flat.size):
            if not np.isfinite(d_b[g, cell]):
                continue
            hit, at = bool(flat[cell]), cell
            while pred[g, at] >= 0:
                nxt = int(pred[g, at])
                (r, c), (nr, nc) = divmod(at, cx), divmod(nxt, cx)
                if r != nr and c != nc:
                    hit |= bool(flat[r * cx + nc] or flat[nr * cx + c])
                hit |= bool(flat[nxt])
                at = nxt
            assert hits[g, cell] == hit
            if not hit:
                assert d_p[g, cell] == pytest.approx(d_b[g, cell], abs=1e-12)
    assert hits.any() and not hits[np.isfinite(d_b)].all()


def test_a_new_sensing_on_the_same_map_keeps_the_coarse_maps_and_the_near_cells(
    monkeypatch,
) -> None:
    """Only ``observed`` changed (the same m_k and belief grids): the coarse maps and the
    cells near m_k's obstacles are not computed again, and the pessimistic map still
    equals ``_pessimistic_map`` of the new sensing."""
    from adoc_cvx.planning import scouting

    counts = {"coarse": 0, "near": 0}
    coarse, near = scouting._coarse_maps, scouting._near_obstacles

    def counted(name, function):
        def wrapped(*args, **kwargs):
            counts[name] += 1
            return function(*args, **kwargs)

        return wrapped

    monkeypatch.setattr(scouting, "_coarse_maps", counted("coarse", coarse))
    monkeypatch.setattr(scouting, "_near_obstacles", counted("near", near))
    m_k = _gap_wall()
    none = OccupancyGrid(np.zeros_like(m_k.occupied), RES)
    goals = np.array([[5.5, 2.0]])
    fields = None
    for right in (10, 20, 31):
        seen = np.zeros_like(m_k.occupied)
        seen[:, :right] = True
        observed = OccupancyGrid(seen, RES)
        fields = scouting._Fields.refreshed(
            fields, m_k, none, observed, goals, CELL, pinch_radius=1.0
        )
        believed = fields.believed.reshape(fields.shape)
        seen_coarse, _ = coarse_occupancy(observed, CELL)
        expected = believed | (near(believed, 1.0 / CELL) & ~seen_coarse)  # _pessimistic_map
        expected.flat[fields.goal_cells] = False
        assert np.array_equal(fields.pessimistic, expected.ravel())
    assert counts == {"coarse": 1, "near": 1}
    # m_k changes (the wall's lower part goes): both are computed again, for the new m_k
    opened = m_k.occupied.copy()
    opened[: opened.shape[0] // 2] = False
    m_k2 = OccupancyGrid(opened, RES)
    fields = scouting._Fields.refreshed(fields, m_k2, none, observed, goals, CELL, pinch_radius=1.0)
    believed = fields.believed.reshape(fields.shape)
    assert not np.array_equal(believed, coarse_occupancy(m_k, CELL)[0])
    expected = believed | (near(believed, 1.0 / CELL) & ~seen_coarse)
    expected.flat[fields.goal_cells] = False
    assert np.array_equal(fields.pessimistic, expected.ravel())
    assert counts == {"coarse": 2, "near": 2}


def test_the_pessimistic_distance_is_exact_within_its_bound_and_cached_for_smaller_ones(
    monkeypatch,
) -> None:
    """``pessimistic_distance(goal, within=d)``: the full Dijkstra's distances wherever they
    are at most ``d`` (beyond: those or +inf); a second call with a smaller bound reuses
    the row, a larger one searches again."""
    from scipy.sparse import csgraph

    from adoc_cvx.planning import scouting

    m_k = _gap_wall()
    none = OccupancyGrid(np.zeros_like(m_k.occupied), RES)
    seen = np.zeros_like(m_k.occupied)
    seen[:, :10] = True
    fields = scouting._Fields.refreshed(
        None, m_k, none, OccupancyGrid(seen, RES), np.array([[5.5, 2.0]]), CELL, pinch_radius=1.0
    )
    assert not np.array_equal(fields.pessimistic, fields.believed)
    full = csgraph.dijkstra(
        fields.graphs.graph(fields.pessimistic.reshape(fields.shape)),
        directed=True,
        indices=fields.goal_cells[:1],
    )[0]
    calls = []
    original = scouting._distances
    monkeypatch.setattr(
        scouting, "_distances", lambda *a, **k: calls.append(k) or original(*a, **k)
    )
    within = 2.0
    row = fields.pessimistic_distance(0, within=within)
    close = full <= within
    assert close.any() and np.isinf(row[~close & (full > within + CELL)]).all()
    assert np.array_equal(row[close], full[close])
    fields.pessimistic_distance(0, within=1.0)
    assert len(calls) == 1
    again = fields.pessimistic_distance(0)
    assert len(calls) == 2 and np.array_equal(again, full)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fields_kept_across_sensing_give_the_scout_points_of_fresh_ones(seed: int) -> None:
    """m_k fixed while sensing goes on: belief cells are sensed occupied (the optimistic map
    only closes cells) and more cells are observed (the pessimistic map only opens cells).
    Fields refreshed step by step, which keep the earlier distances as bounds, give at
    every step the scout points of fields built afresh on that step's maps, and do skip
    Dijkstras on the way (the optimistic bound was enough at some step, and the pessimistic
    Dijkstras are no more than the fresh fields'; seed 2 exercises the pessimistic bounds)."""
    from adoc_cvx.planning import scouting

    rng = np.random.default_rng(seed)
    ny, nx_ = 40, 60
    occ = np.zeros((ny, nx_), dtype=bool)
    for _ in range(6):  # walls with gaps
        c = int(rng.integers(8, 52))
        occ[:, c : c + 2] = True
        gap = int(rng.integers(2, 34))
        occ[gap : gap + int(rng.integers(2, 5)), c : c + 2] = False
    m_k = OccupancyGrid(occ, RES)
    belief = occ & (rng.random(occ.shape) < 0.7)
    seen = rng.random(occ.shape) < 0.05
    goals = np.array([[5.7, 0.3], [5.7, 3.7]])
    kept, kept_calls, fresh_calls, bounded = None, [0], [0], False
    original = scouting._Fields.pessimistic_distance

    def counted(calls):
        def call(self, goal, *, within=np.inf):
            calls[0] += 1
            return original(self, goal, within=within)

        return call

    for _ in range(25):
        means = rng.uniform([0.2, 0.2], [2.0, 3.8], size=(6, 2))
        belief_grid, seen_grid = OccupancyGrid(belief.copy(), RES), OccupancyGrid(seen.copy(), RES)
        args = (m_k, belief_grid, seen_grid, goals, CELL)
        scouting._Fields.pessimistic_distance = counted(kept_calls)
        try:
            kept = scouting._Fields.refreshed(kept, *args, pinch_radius=0.6)
            got = kept.scout_points(means)
            bounded |= kept._optimistic_stale
            scouting._Fields.pessimistic_distance = counted(fresh_calls)
            want = scouting._Fields.refreshed(None, *args, pinch_radius=0.6).scout_points(means)
        finally:
            scouting._Fields.pessimistic_distance = original
        for a, b in zip(got, want, strict=True):
            np.testing.assert_array_equal(a, b)
        belief &= rng.random(occ.shape) < 0.9  # some beliefs sensed occupied
        seen |= rng.random(occ.shape) < 0.08  # more cells observed
    assert bounded and kept_calls[0] <= fresh_calls[0]


def _check_pessimistic_row(fields, within: float) -> int:
    """``pessimistic_distance(0, within)`` against a new Dijkstra on the current pessimistic
    map: equal within the bound, +inf or equal beyond; returns the Dijkstras it ran."""
    from scipy.sparse import csgraph

    before = fields.n_updates
    row = fields.pessimistic_distance(0, within=within)
    full = csgraph.dijkstra(
        fields.graphs.graph(fields.pessimistic.reshape(fields.shape)),
        directed=True,
        indices=fields.goal_cells[:1],
    )[0]
    close = full <= within
    np.testing.assert_array_equal(row[close], full[close])
    assert np.all(np.isinf(row[~close]) | (row[~close] == full[~close]))
    return fields.n_updates - before


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_pessimistic_row_kept_across_opened_maps_is_exact_within_its_bound(
    seed: int, monkeypatch
) -> None:
    """As more cells are observed (the pessimistic map only opens cells), a goal's row of an
    earlier map is kept where every edge that got cheaper starts beyond the bound: it then
    equals a new Dijkstra on the current map at every cell within the bound and is +inf
    beyond; where an opened cell lies within the bound the row is searched again."""
    from adoc_cvx.planning import scouting

    rng = np.random.default_rng(seed)
    occ = np.zeros((40, 60), dtype=bool)
    for c in (15, 30, 45):
        occ[:, c : c + 2] = True
        gap = int(rng.integers(4, 30))
        occ[gap : gap + 4, c : c + 2] = False
    m_k = OccupancyGrid(occ, RES)
    none = OccupancyGrid(np.zeros_like(occ), RES)
    seen = np.zeros_like(occ)
    seen[:, 50:] = True  # near the goal first, then sensing spreads west
    kept, original = [], scouting._Fields._still_exact

    def counted(self, goal, weights, within):
        row = original(self, goal, weights, within)
        kept.append(row is not None)
        return row

    monkeypatch.setattr(scouting._Fields, "_still_exact", counted)
    fields, searched = None, 0
    for step in range(12):
        grid = OccupancyGrid(seen.copy(), RES)
        fields = scouting._Fields.refreshed(
            fields, m_k, none, grid, np.array([[5.7, 2.0]]), CELL, pinch_radius=0.6
        )
        searched += _check_pessimistic_row(fields, 1.0 + 0.15 * step)
        west = 46 - 4 * step
        seen[:, max(west, 0) : west + 4] |= rng.random((40, west + 4 - max(west, 0))) < 0.9
    assert sum(kept) >= 2 and searched >= 2


def test_a_pessimistic_row_is_searched_again_when_a_cell_opens_within_its_bound() -> None:
    """The gap of the wall is closed on the pessimistic map while unsensed. Sensing cells
    that no path within the bound reaches (behind the closed gap) keeps the goal's row (no
    Dijkstra, still exact); sensing the gap, within the bound, opens a way to the west side,
    and the row is searched again."""
    from adoc_cvx.planning import scouting

    occ = _gap_wall().occupied.copy()
    occ[30:34, 8:10] = True  # a block in the west, whose surroundings stay partly unsensed
    m_k = OccupancyGrid(occ, RES)
    none = OccupancyGrid(np.zeros_like(occ), RES)
    seen = np.zeros_like(occ)
    seen[:, 31:45] = True  # east of the wall, near the goal

    def refreshed(fields):
        grid = OccupancyGrid(seen.copy(), RES)
        goals = np.array([[5.5, 2.0]])
        return scouting._Fields.refreshed(fields, m_k, none, grid, goals, CELL, pinch_radius=0.6)

    fields = refreshed(None)
    assert _check_pessimistic_row(fields, 4.0) == 1
    seen[:, :5] = True  # beside the west block, behind the closed gap
    fields = refreshed(fields)
    assert not np.array_equal(fields.pessimistic, fields.believed)
    assert _check_pessimistic_row(fields, 4.0) == 0  # kept: nothing cheaper within 4 km
    seen[:, 20:31] = True  # the gap and the wall's west side
    fields = refreshed(fields)
    assert not np.array_equal(fields.pessimistic, fields.believed)
    assert _check_pessimistic_row(fields, 4.0) == 1  # the gap opened within the bound
    row = fields.pessimistic_distance(0, within=4.0).reshape(fields.shape)
    assert np.isfinite(row[:, :14]).any()  # the west side reached
