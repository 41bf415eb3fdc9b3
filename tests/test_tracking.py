"""Tests for the tracking laws: the transport law (marginals, optimality against a brute-force
assignment, stability, an L-shaped corridor with a known geodesic, quantile points) and the
law registry (``apf`` is the paper's APF, the baselines use it)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from adoc_cvx.config import config_to_dict, load_config, tracking_params
from adoc_cvx.control import (
    APFController,
    APFParams,
    TrackingParams,
    TransportController,
    component_capacities,
    make_controller,
    quantile_points,
    transport_law,
)
from adoc_cvx.exceptions import ConfigError
from adoc_cvx.methods import PDFAPFMethod, SAPFMethod, SPPMethod
from adoc_cvx.ot import GMM, exact_transport_plan
from adoc_cvx.world import OccupancyGrid


def open_map(width: float = 10.0, height: float = 8.0, res: float = 0.05) -> OccupancyGrid:
    return OccupancyGrid(np.zeros((round(height / res), round(width / res)), bool), res)


def three_components(shift: float = 0.0) -> GMM:
    cov = np.array([0.3 * np.eye(2), [[0.4, 0.1], [0.1, 0.2]], 0.2 * np.eye(2)])
    return GMM([0.5, 0.3, 0.2], [[7.0 + shift, 2.0], [7.5 + shift, 6.0], [3.0 + shift, 6.5]], cov)


def test_capacities_are_largest_remainder_roundings() -> None:
    rng = np.random.default_rng(0)
    for _ in range(50):
        w = rng.dirichlet(np.ones(rng.integers(1, 12)))
        n = int(rng.integers(1, 1000))
        cap = component_capacities(w, n)
        assert cap.sum() == n
        assert np.all(np.abs(cap - w * n) < 1.0)
        # largest remainders: every rounded-up component has a remainder >= every rounded-down
        up = cap > np.floor(w * n + 1e-12)
        rem = w * n - np.floor(w * n)
        if up.any() and (~up).any():
            assert rem[up].min() >= rem[~up].max() - 1e-12


def test_assignment_marginals_equal_the_capacities_and_the_cost_is_optimal() -> None:
    rng = np.random.default_rng(1)
    grid = open_map()
    p = rng.uniform((0.2, 0.2), (9.8, 7.8), size=(37, 2))
    target = three_components()
    ctrl = TransportController(APFParams(), TrackingParams(switching_cost=0.0))
    ctrl.step(p, grid, target_pdf=target)
    cap = component_capacities(target.weights, p.shape[0])
    assert np.array_equal(np.bincount(ctrl.assignment, minlength=3), cap)
    assert_brute_force_optimal(ctrl, p, target, cap)


def assert_brute_force_optimal(ctrl, p, target: GMM, cap: np.ndarray) -> None:
    """The law's assignment costs what the best one does: the same geodesic costs, one
    column per robot slot, solved by ``linear_sum_assignment``."""
    fields = ctrl._fields
    mean_cells = fields.nearest_free(fields.cells(target.means))
    cost = fields.fields(mean_cells)[:, fields.nearest_free(fields.cells(p))].T  # (N, C)
    slots = np.repeat(np.arange(cap.size), cap)
    rows, cols = linear_sum_assignment(cost[:, slots])
    best = cost[rows, slots[cols]].sum()
    ours = cost[np.arange(p.shape[0]), ctrl.assignment].sum()
    assert ours == pytest.approx(best, rel=1e-12, abs=1e-9)


def test_components_of_no_capacity_get_no_robot_and_the_rest_is_optimal(monkeypatch) -> None:
    """Components whose weight rounds to no robot are left out of the group transport: they
    get nobody, the others get their capacities, and the cost is the brute-force optimum
    over every component (the dropped columns could carry nothing)."""
    rng = np.random.default_rng(4)
    grid = open_map()
    p = rng.uniform((0.2, 0.2), (9.8, 7.8), size=(41, 2))
    cov = np.array([0.3 * np.eye(2), 0.2 * np.eye(2), 0.2 * np.eye(2), 0.1 * np.eye(2)])
    means = [[7.0, 2.0], [1.0, 1.0], [3.0, 6.5], [5.0, 4.0]]
    target = GMM([0.6, 0.004, 0.392, 0.004], means, cov)  # 0.004 * 41 rounds to no robot
    cap = component_capacities(target.weights, p.shape[0])
    assert cap.tolist() == [25, 0, 16, 0]
    shapes = []
    original = transport_law.exact_transport_plan

    def recording(a, b, cost, **options):
        shapes.append(np.shape(cost))
        return original(a, b, cost, **options)

    monkeypatch.setattr(transport_law, "exact_transport_plan", recording)
    ctrl = TransportController(APFParams(), TrackingParams(switching_cost=0.0))
    ctrl.step(p, grid, target_pdf=target)
    assert shapes and all(shape[1] == 2 for shape in shapes)  # the two filled components
    assert np.array_equal(np.bincount(ctrl.assignment, minlength=4), cap)
    assert_brute_force_optimal(ctrl, p, target, cap)


def _surplus_swarm() -> tuple[np.ndarray, GMM]:
    """19 robots near (1, 2) and 31 near (1, 6) for components of 19.5 and 29.5 robots and a
    one-robot scout at (8, 2): the upper group has a surplus robot to send somewhere."""
    rng = np.random.default_rng(5)
    p = np.concatenate(
        [rng.normal((1.0, 2.0), 0.1, size=(19, 2)), rng.normal((1.0, 6.0), 0.1, size=(31, 2))]
    )
    cov = [0.05 * np.eye(2), 0.05 * np.eye(2), 0.01 * np.eye(2)]
    return p, GMM([0.39, 0.59, 0.02], [[1.5, 2.0], [1.5, 6.0], [8.0, 2.0]], cov)


def test_a_scout_component_takes_its_nearest_robot_and_the_rest_is_optimal() -> None:
    """The summed transport sends the upper surplus robot (8.1 km) rather than a lower robot
    (6.5 km) whose place the surplus would take; flagged as a scout, the component gets the
    nearest robot, and the others are the optimal transport of the remaining capacities."""
    grid = open_map()
    p, target = _surplus_swarm()
    summed = TransportController(APFParams(), TrackingParams(switching_cost=0.0))
    summed.step(p, grid, target_pdf=target)
    assert np.flatnonzero(summed.assignment == 2).tolist() != [] and np.all(
        np.flatnonzero(summed.assignment == 2) >= 19
    )
    ctrl = TransportController(APFParams(), TrackingParams(switching_cost=0.0))
    ctrl.step(p, grid, target_pdf=target, scouts=[False, False, True])
    cap = component_capacities(target.weights, p.shape[0])
    assert np.array_equal(np.bincount(ctrl.assignment, minlength=3), cap)
    fields = ctrl._fields
    mean_cells = fields.nearest_free(fields.cells(target.means))
    cost = fields.fields(mean_cells)[:, fields.nearest_free(fields.cells(p))].T  # (N, C)
    scout = np.flatnonzero(ctrl.assignment == 2)
    assert scout.tolist() == [int(np.argmin(cost[:, 2]))] and scout[0] < 19
    rest = np.flatnonzero(ctrl.assignment != 2)
    slots = np.repeat(np.arange(2), cap[:2])
    rows, cols = linear_sum_assignment(cost[rest][:, slots])
    best = cost[rest][rows, slots[cols]].sum()
    assert cost[rest, ctrl.assignment[rest]].sum() == pytest.approx(best, rel=1e-12, abs=1e-9)
    with pytest.raises(ValueError, match="one flag per component"):
        ctrl.step(p, grid, target_pdf=target, scouts=[True])


def test_scouts_nobody_can_reach_still_get_their_robots_and_the_marginals_hold() -> None:
    """Two one-robot scouts behind a closed wall (infinite geodesic from every robot): each
    takes a distinct robot (none counted twice) and every capacity is met."""
    occ = np.zeros((160, 200), dtype=bool)
    occ[:, 140:144] = True  # a wall from border to border at x = 7.0-7.2 km
    grid = OccupancyGrid(occ, 0.05)
    p, base = _surplus_swarm()
    cov = [0.05 * np.eye(2), 0.05 * np.eye(2), 0.01 * np.eye(2), 0.01 * np.eye(2)]
    target = GMM([0.39, 0.57, 0.02, 0.02], [[1.5, 2.0], [1.5, 6.0], [8.0, 2.0], [9.0, 6.0]], cov)
    ctrl = TransportController(APFParams(), TrackingParams(switching_cost=0.0))
    ctrl.step(p, grid, target_pdf=target, scouts=[False, False, True, True])
    cap = component_capacities(target.weights, p.shape[0])
    assert np.array_equal(np.bincount(ctrl.assignment, minlength=4), cap)


def test_switching_cost_bounds_the_swaps_on_a_moving_plan() -> None:
    rng = np.random.default_rng(2)
    grid = open_map(14.0)
    p = rng.uniform((0.5, 0.5), (6.0, 7.5), size=(120, 2))

    def switches(cost: float) -> int:
        ctrl = TransportController(APFParams(), TrackingParams(switching_cost=cost))
        q = p.copy()
        for k in range(80):
            q = ctrl.step(q, grid, target_pdf=three_components(0.05 * k)).new_positions
        return ctrl.total_switches

    with_cost, without = switches(0.5), switches(0.0)
    # a robot may change component when the plan moves it, but not back and forth: at most
    # one switch per 200 robot-steps (measured: 0 with the cost, 54 without)
    assert with_cost <= 120 * 80 // 200
    assert without > with_cost


def test_robots_spread_as_the_components_and_settle() -> None:
    grid = open_map()
    rng = np.random.default_rng(3)
    p = rng.uniform((0.5, 0.5), (2.0, 2.0), size=(400, 2))
    target = three_components()
    ctrl = TransportController(APFParams(), TrackingParams())
    for _ in range(400):
        out = ctrl.step(p, grid, target_pdf=target, final_target=True)
        p = out.new_positions
    assert not out.moving.any()  # every robot stands on its target point
    q = TrackingParams().target_quantile
    for c in range(3):
        mine = p[ctrl.assignment == c]
        assert abs(mine.shape[0] - target.weights[c] * 400) < 1
        d2 = target.mahalanobis_squared(mine)[:, c]
        # quantile points of the q-ellipse: a fraction s / q lies inside the s-ellipse
        inside_half = np.mean(d2 <= -2 * math.log(1 - q / 2))
        assert inside_half == pytest.approx(0.5, abs=0.12)
        # each robot is within half a step of its point inside the q-ellipse
        slack = (
            0.5 * APFParams().step_length / math.sqrt(np.linalg.eigvalsh(target.covariances[c])[0])
        )
        assert d2.max() <= (math.sqrt(-2 * math.log(1 - q)) + slack) ** 2


def test_quantile_points_are_the_conditioned_normal() -> None:
    z = quantile_points(4000, 0.9)
    r2 = (z**2).sum(axis=1)
    assert r2.max() <= -2 * math.log(0.1) + 1e-12
    for s in (0.2, 0.45, 0.7):
        assert np.mean(r2 <= -2 * math.log(1 - s)) == pytest.approx(s / 0.9, abs=0.01)
    assert np.abs(z.mean(axis=0)).max() < 0.02
    assert np.array_equal(quantile_points(10, 0.9), quantile_points(4000, 0.9)[:10])


def l_corridor(res: float = 0.05) -> OccupancyGrid:
    """An 8 x 8 km map, all walls except an L: x in [0, 2] (y in [0, 8]) and y in [6, 8]."""
    occ = np.ones((round(8 / res), round(8 / res)), bool)
    xs = (np.arange(occ.shape[1]) + 0.5) * res
    ys = (np.arange(occ.shape[0]) + 0.5) * res
    occ[:, xs < 2.0] = False
    occ[ys > 6.0, :] = False
    return OccupancyGrid(occ, res)


def test_the_law_reaches_a_goal_around_the_corner_of_an_l_corridor() -> None:
    grid = l_corridor()
    start = np.array([[1.0, 0.5]])
    goal = GMM([1.0], [[7.0, 7.0]], [0.01 * np.eye(2)])
    ctrl = TransportController(APFParams(), TrackingParams())
    p, travelled, steps = start, 0.0, 0
    while steps < 1000:
        out = ctrl.step(p, grid, target_pdf=goal, final_target=True)
        travelled += float(np.linalg.norm(out.new_positions - p))
        p, steps = out.new_positions, steps + 1
        if not out.moving.any():
            break
        assert not grid.is_occupied(p).any()
    target = ctrl.target_points(goal, ctrl.assignment, 1)
    assert np.linalg.norm(p - target) <= 0.5 * APFParams().step_length + 1e-12
    # the geodesic from (1, 0.5) around the corner (1, 7) to the target point: the free
    # space is convex on each leg, so it is the two straight legs via the inner corner
    corner = np.array([2.0, 6.0])
    geodesic = float(np.linalg.norm(corner - start[0]) + np.linalg.norm(target[0] - corner))
    ell = APFParams().step_length
    assert geodesic - ell <= travelled <= 1.15 * geodesic
    assert steps <= 1.15 * geodesic / APFParams().step_length + 2


def test_laws_by_name_and_the_literal_apf() -> None:
    prm = APFParams()
    assert isinstance(make_controller(prm), TransportController)
    literal = make_controller(prm, law="apf")
    assert isinstance(literal, APFController)
    assert literal.params.far_field_fraction == 0.0 and literal.params.surplus_tolerance == 1.0
    assisted = make_controller(prm, law="apf-assisted")
    assert assisted.params == prm
    with pytest.raises(ConfigError, match="control.law.*'bogus'.*transport"):
        make_controller(prm, law="bogus")
    for method in (PDFAPFMethod, SAPFMethod, SPPMethod):
        assert method.control_law == "apf"


def test_literal_apf_leaves_a_straggler_where_the_assisted_one_moves_it() -> None:
    """The far-field rule is the only thing that moves a robot beyond the kernel's reach of a
    PDF target: the paper's (53) has no pull there."""
    grid = open_map()
    target = GMM([1.0], [[8.0, 4.0]], [0.2 * np.eye(2)])
    p = np.vstack([np.random.default_rng(4).normal((8.0, 4.0), 0.4, size=(30, 2)), [[1.0, 1.0]]])
    literal = make_controller(APFParams(), law="apf").step(p, grid, target_pdf=target)
    assisted = make_controller(APFParams(), law="apf-assisted").step(p, grid, target_pdf=target)
    assert not literal.moving[-1]
    assert assisted.moving[-1]
    heading = assisted.velocities[-1] / np.linalg.norm(assisted.velocities[-1])
    assert heading @ (target.means[0] - p[-1]) / np.linalg.norm(target.means[0] - p[-1]) > 0.99


def test_control_law_key_is_validated_and_reaches_the_params() -> None:
    data = config_to_dict(load_config("small"))
    assert data["control"]["law"] == "transport"
    data["control"]["law"] = "apf"
    assert tracking_params(load_config(data)).law == "apf"
    data["control"]["law"] = "magic"
    with pytest.raises(ConfigError, match="control.law"):
        load_config(data)
    data["control"]["law"] = "transport"
    data["control"]["reassign_every"] = 0
    with pytest.raises(ConfigError, match="control.reassign_every"):
        load_config(data)


def test_separation_steering_turns_closing_robots_sideways_and_held_back_robots_away() -> None:
    """rho_robot = 0.1 km. Two converging robots are turned apart; a robot closing in on a
    robot that stays is turned across its heading by the push weighted by the closing
    speed (hand-computed); two robots moving in parallel are left alone unless the safety
    layer held one back, which then takes the whole push, backwards part included; a
    robot far from all, a robot that is not moving, and separation 0 keep their
    directions."""
    from adoc_cvx.control import APFParams, TrackingParams, TransportController

    s = np.sqrt(0.5)
    p = np.array(
        [
            [1.0, 1.0],  # 0, 1: converging (heading up and toward each other)
            [1.05, 1.0],
            [5.0, 5.0],  # 2: nobody within rho_robot
            [3.0, 3.0],  # 3: closing in on 4, which stays, 60 m ahead and 10 m aside
            [3.01, 3.06],
            [7.0, 1.0],  # 5, 6: side by side, both heading up (parallel)
            [7.05, 1.0],
        ]
    )
    direction = np.array([[s, s], [-s, s], [0, 1], [0, 1], [0, 1], [0, 1], [0, 1]], float)
    moving = np.array([True, True, True, True, False, True, True])
    steer = TransportController(APFParams(), TrackingParams(separation=1.0))
    out = steer._separated(p, direction, moving, steer._held_back(p))
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0)
    assert out[0, 0] < direction[0, 0] and out[1, 0] > direction[1, 0]  # apart along x
    np.testing.assert_array_equal(out[2], direction[2])  # no neighbour within rho_robot
    # robot 3: offset to 4 is (-0.01, -0.06); closing speed 0.06 / d; push across (0, 1)
    d = np.hypot(0.01, 0.06)
    push_x = -0.01 / d * (1 - d / 0.1) * min(1.0, 0.06 / d)
    np.testing.assert_allclose(out[3], np.array([push_x, 1.0]) / np.hypot(push_x, 1.0))
    np.testing.assert_array_equal(out[4], direction[4])  # not moving: left as it is
    np.testing.assert_array_equal(out[5:], direction[5:])  # parallel: not closing in
    # the safety layer held robot 5 back at the last step: the whole push of robot 6
    steer._sent = p.copy()
    steer._sent[5, 1] += 0.05
    held = steer._separated(p, direction, moving, steer._held_back(p))
    np.testing.assert_allclose(held[5], np.array([-0.5, 1.0]) / np.hypot(0.5, 1.0))
    np.testing.assert_array_equal(held[6], direction[6])
    diagonal = direction.copy()
    diagonal[5] = [s, s]  # toward 6 as well: the push is not cut to the part across it
    held = steer._separated(p, diagonal, moving, steer._held_back(p))
    np.testing.assert_allclose(held[5], np.array([s - 0.5, s]) / np.hypot(s - 0.5, s))
    off = TransportController(APFParams(), TrackingParams(separation=0.0))
    unheld = off._held_back(p)
    np.testing.assert_array_equal(off._separated(p, direction, moving, unheld), direction)


def test_warm_started_group_transport_keeps_the_marginals_and_the_optimum(monkeypatch) -> None:
    """Above ``WARM_START_MIN_GROUPS`` the group transport starts from the last step's
    potentials: every step's plan is still optimal (its cost equals a cold solve's), the
    capacities are met exactly, and the swaps stay as bounded as with the cold solve."""
    monkeypatch.setattr(transport_law, "WARM_START_MIN_GROUPS", 1)
    solves = []
    original = transport_law.warm_transport_plan

    def recording(a, b, cost, v_init=None):
        out = original(a, b, cost, v_init)
        solves.append((a, b, cost, out))
        return out

    monkeypatch.setattr(transport_law, "warm_transport_plan", recording)
    rng = np.random.default_rng(2)
    grid = open_map(14.0)
    q = rng.uniform((0.5, 0.5), (6.0, 7.5), size=(120, 2))
    ctrl = TransportController(APFParams())
    for k in range(60):
        target = three_components(0.05 * k)
        q = ctrl.step(q, grid, target_pdf=target).new_positions
        cap = component_capacities(target.weights, q.shape[0])
        assert np.array_equal(np.bincount(ctrl.assignment, minlength=3), cap)
    assert len(solves) == 60 and sum(out.warm for *_, out in solves) == 59
    for a, b, cost, out in solves:
        cold = exact_transport_plan(a, b, cost)
        assert (out.plan * cost).sum() == pytest.approx((cold * cost).sum(), rel=1e-12)
    assert ctrl.total_switches <= 120 * 60 // 200


def test_line_of_sight_skips_only_segments_far_from_the_walls(monkeypatch) -> None:
    """The wall-distance certificate of ``line_of_sight`` gives the sampled answer."""
    occupied = np.zeros((160, 200), bool)
    occupied[40:120, 60:70] = True
    occupied[10:30, 120:180] = True
    grid = OccupancyGrid(occupied, 0.05)
    ctrl = TransportController(APFParams())
    ctrl._fields.update(grid)
    fields = ctrl._fields
    rng = np.random.default_rng(3)
    starts = rng.uniform((0, 0), (10, 8), size=(4000, 2))
    ends = starts + rng.normal(0, 2.0, size=starts.shape)
    fast = fields.line_of_sight(starts, ends, 2.0)
    check = rng.random(starts.shape[0]) < 0.5
    some = fields.line_of_sight(starts, ends, 2.0, check=check)
    monkeypatch.setattr(fields, "_wall_distance", np.zeros_like(fields._wall_distance))
    sampled = fields.line_of_sight(starts, ends, 2.0)
    assert np.array_equal(fast, sampled)
    assert np.array_equal(some, sampled | ~check)
    assert 0.1 < sampled.mean() < 0.9  # both answers occur


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fields_repaired_after_a_map_change_equal_new_searches(seed: int) -> None:
    """Along a sequence of map changes (mostly cells sensed occupied, some cleared) and of
    delay prices, every row the fields return is bit-equal to a new Dijkstra on the current
    graph; rows are repaired where only edges got dearer and dropped where one got cheaper,
    and the table holds no row nobody asked for since the last change."""
    from scipy.sparse import csgraph

    from adoc_cvx.control.geodesic_fields import GeodesicFields

    rng = np.random.default_rng(seed)
    occupied = np.zeros((128, 160), dtype=bool)  # 0.125 km cells: 2 x 2 per coarse cell
    occupied[rng.integers(0, 128, 60), rng.integers(0, 160, 60)] = True
    fields = GeodesicFields(0.25, 0.3)
    fields.update(OccupancyGrid(occupied, 0.125))
    sources = rng.choice(fields.n_cells, 8, replace=False)
    dropped, graph, since, before = 0, None, set(), set()  # sources asked since each change
    for step in range(14):
        occupied = occupied.copy()
        r, c = rng.integers(0, 120), rng.integers(0, 152)
        if step % 5 == 4:  # cells found free (around an occupied one): edges get cheaper
            r, c = np.argwhere(occupied)[rng.integers(0, occupied.sum())]
            occupied[max(r - 3, 0) : r + 3, max(c - 3, 0) : c + 3] = False
        else:
            occupied[r : r + rng.integers(1, 5), c : c + rng.integers(1, 5)] = True
        fields.update(OccupancyGrid(occupied, 0.125))
        if step % 4 == 3:
            delay = np.zeros(fields.n_cells)
            delay[rng.integers(0, fields.n_cells, 40)] = step / 10  # prices only rise
            fields.price(delay)
        if fields._graph is not graph:  # the weights changed
            graph, since, before = fields._graph, set(), since
            dropped += len(fields._row_of) == 0
        asked = fields.nearest_free(np.concatenate([sources[: 4 + step % 5], [step * 37]]))
        rows = fields.rows(asked)
        fresh = csgraph.dijkstra(fields._graph, directed=True, indices=asked)
        np.testing.assert_array_equal(fields.table[rows], fresh)
        since |= set(asked.tolist())
        assert set(fields._row_of) <= since | before  # no row nobody asked for lately
        sources = rng.permutation(sources)
    assert fields.n_repaired > 20 and dropped >= 2


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_scouts_take_their_nearest_free_robots_in_order_ties_by_index(seed: int) -> None:
    """``_serve_scouts`` (one sort for all scouts) gives what serving the scouts one after
    another by a stable sort of the robots still free gives, with ties and inf distances."""
    from adoc_cvx.control.transport_law import _serve_scouts

    rng = np.random.default_rng(seed)
    n, n_cells, n_comp = 60, 25, 6
    table = rng.integers(0, 5, (n_comp, n_cells)).astype(float)  # many ties
    table[rng.random(table.shape) < 0.1] = np.inf
    mean_rows = rng.permutation(n_comp)
    cells = rng.integers(0, n_cells, n)
    capacity = rng.integers(0, 9, n_comp)
    scouts = rng.random(n_comp) < 0.6
    got = np.full(n, -1, dtype=np.intp)
    _serve_scouts(got, table, mean_rows, capacity, cells, scouts)
    want = np.full(n, -1, dtype=np.intp)
    for c in np.flatnonzero(scouts):
        free = [i for i in range(n) if want[i] < 0]
        ranked = sorted(free, key=lambda i: (table[mean_rows[c], cells[i]], i))
        want[ranked[: capacity[c]]] = c
    np.testing.assert_array_equal(got, want)


def test_the_marginals_follow_the_weights_when_they_change_and_change_back() -> None:
    """The capacities are kept while the weights stay the same; a change of the weights
    (or of N) gives the new capacities at once."""
    grid = open_map()
    p = np.random.default_rng(5).uniform((0.5, 0.5), (9.5, 7.5), size=(97, 2))
    ctrl = TransportController(APFParams())
    first = three_components()
    second = GMM([0.6, 0.3, 0.1], first.means, first.covariances)
    for target in (first, first, second, first, second):
        ctrl.step(p, grid, target_pdf=target)
        want = component_capacities(target.weights, p.shape[0])
        assert np.array_equal(np.bincount(ctrl.assignment, minlength=3), want)
    ctrl.step(p[:50], grid, target_pdf=second)
    want = component_capacities(second.weights, 50)
    assert np.array_equal(np.bincount(ctrl.assignment, minlength=3), want)


def _fields_on(occupied: np.ndarray):
    from adoc_cvx.control.geodesic_fields import GeodesicFields

    fields = GeodesicFields(0.25, 0.3)
    fields.update(OccupancyGrid(occupied, 0.125))  # 2 x 2 map cells per coarse cell
    return fields


def test_a_source_reuses_the_field_of_the_nearest_held_cell_one_move_away() -> None:
    """``reused_sources``: a held source keeps its own field; a source without one takes the
    held cell of the shortest move (orthogonal before diagonal, then the lowest cell), never
    one two moves away nor one past a blocked corner (no edge there); with none, itself."""
    occupied = np.zeros((40, 40), dtype=bool)  # 20 x 20 coarse cells
    occupied[20:22, 12:14] = True  # coarse cell (10, 6) blocked
    fields = _fields_on(occupied)
    cx = fields.shape[1]

    def cell(r: int, c: int) -> int:
        return r * cx + c

    held = [cell(5, 5), cell(6, 6), cell(5, 8), cell(11, 6)]
    fields.rows(np.array(held))
    cases = {
        (5, 5): (5, 5),  # its own field
        (6, 5): (5, 5),  # two orthogonal moves, to (5, 5) and (6, 6): the lower cell
        (4, 6): (5, 5),  # only a diagonal move
        (6, 7): (6, 6),  # orthogonal (6, 6) before the lower diagonal (5, 8)
        (9, 9): (9, 9),  # nothing held within one move
        (10, 5): (10, 5),  # (11, 6) is diagonal past the blocked (10, 6): no edge
        (12, 5): (11, 6),  # (11, 6) diagonal with both corners free
        (5, 10): (5, 10),  # (5, 8) is two moves away
    }
    got = fields.reused_sources(np.array([cell(*q) for q in cases]))
    assert got.tolist() == [cell(*a) for a in cases.values()]
    assert fields.n_dijkstra == len(held)
    # the choice is recomputed when the table changes: (9, 9)'s neighbour gets a field
    fields.rows(np.array([cell(9, 10)]))
    assert fields.reused_sources(np.array([cell(9, 9)])).tolist() == [cell(9, 10)]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_reused_field_differs_from_the_own_by_at_most_the_move(seed: int) -> None:
    """On random maps, with delay prices: wherever a source reuses a neighbour's field, the
    two fields differ by at most the cost of the move between them at every cell (and are
    infinite at the same cells)."""
    rng = np.random.default_rng(seed)
    occupied = rng.random((64, 80)) < 0.04
    fields = _fields_on(occupied)
    delay = np.where(rng.random(fields.n_cells) < 0.1, 1.5, 0.0)
    fields.price(delay)
    free = np.flatnonzero(~fields._blocked.ravel())
    fields.rows(rng.choice(free, 60, replace=False))
    sources = rng.choice(free, 200, replace=False)
    reused = fields.reused_sources(sources)
    moved = np.flatnonzero(reused != sources)
    assert moved.size > 10
    graph = fields._graph.tocsr()
    own = fields.fields(sources[moved])
    theirs = fields.fields(reused[moved])
    for k, (b, a) in enumerate(zip(sources[moved], reused[moved], strict=True)):
        move = graph[b, a]
        assert 0 < move < np.inf
        finite = np.isfinite(own[k])
        np.testing.assert_array_equal(finite, np.isfinite(theirs[k]))
        assert np.all(np.abs(own[k][finite] - theirs[k][finite]) <= move * (1 + 1e-12))


def test_field_reuse_halves_the_fields_of_a_moving_plan_and_the_marginals_hold() -> None:
    """On a plan whose means cross the coarse grid, ``field_reuse`` computes about one field
    per two cells a mean enters; without it, one per cell. The marginals hold either way."""
    rng = np.random.default_rng(4)
    grid = open_map(14.0)
    p0 = rng.uniform((0.5, 0.5), (6.0, 7.5), size=(150, 2))
    counts = {}
    for reuse in (True, False):
        ctrl = TransportController(APFParams(), TrackingParams(field_reuse=reuse))
        p = p0.copy()
        for k in range(60):
            target = three_components(0.05 * k)
            p = ctrl.step(p, grid, target_pdf=target).new_positions
            cap = component_capacities(target.weights, p.shape[0])
            assert np.array_equal(np.bincount(ctrl.assignment, minlength=3), cap)
        counts[reuse] = ctrl._fields.n_dijkstra
    assert counts[True] <= 0.65 * counts[False]
    with pytest.raises(ValueError, match="field_reuse"):
        TrackingParams(field_reuse=1)
