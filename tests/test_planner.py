"""Tests of adoc_cvx.planner (ADOC Algorithm 1, lines 3-14) on small maps."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pytest

from adoc_cvx.exceptions import UnreachableGoalError
from adoc_cvx.ot import GMM, solve_transport_lp, wg_distance
from adoc_cvx.planning import ADOCPlanner, PlannerParams, Roadmap, collocation_components
from adoc_cvx.planning.pruning import prune_coupling
from adoc_cvx.world import OccupancyGrid, Rect, Region, obstacle_mass, rasterize

REGION = Region(10.0, 8.0)
RES = 0.1
D_TH = 2.5
STEP = 0.1
GOAL = GMM(
    [0.5, 0.5],
    [[8.5, 1.5], [8.5, 6.5]],
    [[[0.4, 0.0], [0.0, 0.4]], [[0.45, 0.1], [0.1, 0.35]]],
)
INITIAL = GMM(
    [0.6, 0.4],
    [[1.2, 2.0], [1.0, 5.8]],
    [[[0.6, 0.1], [0.1, 0.5]], [[0.5, 0.0], [0.0, 0.5]]],
)
# a wall at x in [4.8, 5.2] with one gap, y in [3, 6]
WALL_BAND = (4.8, 5.2)
GAP = (3.0, 6.0)
WALLS = (Rect(4.8, 0.0, 5.2, 3.0), Rect(4.8, 6.0, 5.2, 8.0))


def _grid(*rects: Rect) -> OccupancyGrid:
    return rasterize(list(rects), REGION, RES)


def _roadmap(**kwargs) -> Roadmap:
    means, covs = collocation_components(REGION.width, REGION.height)
    return Roadmap(means, covs, GOAL, PlannerParams(d_th=D_TH, step_length=STEP, **kwargs))


def _planner(roadmap: Roadmap | None = None, **kwargs) -> ADOCPlanner:
    options = {"solver": "emd", "pace": "wg"}  # pace: what these tests were written for
    options.update(kwargs)
    roadmap = _roadmap() if roadmap is None else roadmap
    return ADOCPlanner(roadmap, GOAL, dataclasses.replace(roadmap.params, **options))


def _run(planner: ADOCPlanner, grid: OccupancyGrid, max_steps: int = 400) -> list[GMM]:
    planner.reset(INITIAL, grid)
    pdfs = []
    for _ in range(max_steps):
        pdfs.append(planner.next_target(grid, None))
        if planner.finished:
            break
    return pdfs


def _pdf_obstacle_mass(pdf: GMM, grid: OccupancyGrid) -> float:
    return float(pdf.weights @ obstacle_mass(grid, pdf.means, pdf.covariances))


# ----------------------------------------------------------------------------- free space


def test_obstacle_free_run_reaches_the_goal_and_stays_in_the_region():
    grid = _grid()
    planner = _planner()
    pdfs = _run(planner, grid)
    assert planner.finished
    last = pdfs[-1]
    assert last is planner.goal
    assert wg_distance(last, GOAL, solver="emd").distance == 0.0
    # the target of the final segment is phi_f within the pruning tolerance
    assert planner.records[-1].reaches_goal
    assert wg_distance(planner.target, GOAL, solver="emd").distance <= planner.goal_tolerance
    for pdf in pdfs:
        assert np.all(REGION.contains(pdf.means))
    # absorbing: phi_f is returned for ever
    assert planner.next_target(grid, None) is planner.goal
    # the planned PDFs move at most about D per step in WG distance (eq. 52)
    for a, b in zip(pdfs[:-1], pdfs[1:], strict=True):
        assert wg_distance(a, b, solver="emd").distance <= STEP * 1.5
    assert [r.reason for r in planner.records][0] == "initial"
    assert {r.reason for r in planner.records[1:]} == {"scheduled"}


# ----------------------------------------------------------------------------- walls


@pytest.mark.parametrize(("path_cost", "mass_bound"), [("w2_squared", 0.05), ("w2", 0.1)])
def test_planned_mass_passes_through_the_gap(path_cost, mass_bound):
    # the paper's costs keep the planned PDFs within the 0.05 obstacle bound; the length rule
    # (obstacle terms weighted by D) buys distance with up to 0.1 of mass on the walls
    grid = _grid(*WALLS)
    planner = _planner(_roadmap(path_cost=path_cost), path_cost=path_cost)
    pdfs = _run(planner, grid)
    assert planner.finished
    crossed = False
    for pdf in pdfs:
        x, y = pdf.means[:, 0], pdf.means[:, 1]
        in_band = (x >= WALL_BAND[0]) & (x <= WALL_BAND[1])
        assert np.all((y[in_band] >= GAP[0]) & (y[in_band] <= GAP[1]))
        crossed |= bool(in_band.any())
        assert not grid.is_occupied(pdf.means).any()
        assert _pdf_obstacle_mass(pdf, grid) <= mass_bound
    assert crossed
    assert max(r.max_obstacle_mass for r in planner.records) <= mass_bound
    if mass_bound <= planner.obstacle_mass_bound:
        assert not any(r.obstacle_bound_exceeded for r in planner.records)


def test_paper_goal_rule_reproduces_the_jump_across_the_wall():
    # goal 0 sits right behind a solid wall, within d_th of nodes in front of it
    goal = GMM([0.5, 0.5], [[6.2, 1.5], [8.5, 6.5]], GOAL.covariances)
    wall = (Rect(4.8, 0.0, 5.2, 5.0),)
    grid = _grid(*wall)
    means, covs = collocation_components(REGION.width, REGION.height)
    start = GMM([1.0], [[3.5, 1.5]], [0.5 * np.eye(2)])

    def plan(rule: str) -> list[GMM]:
        params = PlannerParams(d_th=D_TH, step_length=STEP, goal_edge_rule=rule)
        roadmap = Roadmap(means, covs, goal, params)
        planner = ADOCPlanner(roadmap, goal, dataclasses.replace(params, solver="emd", pace="wg"))
        planner.reset(start, grid)
        out = []
        for _ in range(300):
            out.append(planner.next_target(grid, None))
            if planner.finished:
                break
        assert planner.finished
        return out

    def through_wall(pdfs: list[GMM]) -> bool:
        return any(grid.is_occupied(p.means).any() for p in pdfs)

    assert through_wall(plan("paper"))
    assert not through_wall(plan("interpolated"))


def test_map_change_triggers_a_replan_that_avoids_the_new_wall():
    grid = _grid(*WALLS)
    planner = _planner()
    planner.reset(INITIAL, grid)
    for _ in range(30):
        planner.next_target(grid, None)
    assert not planner.finished
    n_before = len(planner.records)
    # close the gap: the segment being followed now runs into a wall
    closed = _grid(*WALLS, Rect(4.8, 3.0, 5.2, 5.0))
    assert planner.replan_due(closed, None) is planner.replan_on_map_change
    pdf = planner.next_target(closed, None)
    assert len(planner.records) == n_before + 1
    assert planner.records[-1].reason == "map_change"
    assert planner.records[-1].step == 30
    for _ in range(400):
        assert not closed.is_occupied(pdf.means).any()
        if planner.finished:
            break
        pdf = planner.next_target(closed, None)
    assert planner.finished
    # a change far from the segment does not trigger a replan
    planner2 = _planner()
    planner2.reset(INITIAL, grid)
    for _ in range(2):
        planner2.next_target(grid, None)
    assert planner2.segment_steps > 3
    far = _grid(*WALLS, Rect(9.5, 7.5, 9.9, 7.9))
    assert not planner2.replan_due(far, None)
    n = len(planner2.records)
    planner2.next_target(far, None)
    assert len(planner2.records) == n


def test_replan_due_predicts_every_replan():
    grid = _grid(*WALLS)
    planner = _planner()
    planner.reset(INITIAL, grid)
    for _ in range(120):
        due = planner.replan_due(grid, None)
        n = len(planner.records)
        planner.next_target(grid, None)
        assert (len(planner.records) == n + 1) == due
        if planner.finished:
            break


# ----------------------------------------------------------------------------- optimality


def test_predicted_cost_to_go_never_increases_on_a_static_map():
    """Corollary 2.1 / Theorem 1 on a static map.

    At replan r the LP value is V_r = S_r + C_r (stage cost plus the predicted cost to go
    C_r = value_bound). Following the shortest paths behind C_r from the target reached is
    feasible at replan r + 1 and costs C_r, plus the obstacle term and the stay penalty of
    mass that already sits on its goal and stays, plus what pruning moved. Hence
    V_{r+1} <= C_r + max_l <g_f^l, m> + stay_penalty + pruned_mass * max finite cost to go:
    the value never exceeds the cost to go predicted one replan earlier, and C decreases.
    """
    grid = _grid(*WALLS)
    roadmap = _roadmap()
    planner = _planner(roadmap)
    _run(planner, grid)
    assert planner.finished
    records = planner.records
    goal_mass = roadmap.node_obstacle_mass[roadmap.goal_nodes].max()
    max_ctg = roadmap.cost_to_go()[np.isfinite(roadmap.cost_to_go())].max()
    assert len(records) > 5
    for prev, nxt in zip(records[:-1], records[1:], strict=True):
        # mass already on its goal that stays pays the stay penalty (at most all of it)
        slack = goal_mass + planner.stay_penalty + prev.pruned_mass * max_ctg + 1e-9
        assert nxt.objective <= prev.value_bound + slack
        assert nxt.value_bound <= prev.value_bound + slack
        assert prev.objective == pytest.approx(prev.stage_cost + prev.value_bound, rel=1e-9)
    assert records[-1].value_bound < 1e-9  # the last segment lands on phi_f


def test_emd_and_clarabel_plans_have_equal_objectives():
    grid = _grid(*WALLS)
    for start in (INITIAL, GMM([0.3, 0.7], [[3.5, 2.5], [2.5, 4.5]], [0.5 * np.eye(2)] * 2)):
        objectives = {}
        for solver in ("emd", "CLARABEL"):
            planner = _planner(solver=solver)
            planner.reset(start, grid)
            planner.next_target(grid, None)
            objectives[solver] = planner.records[0].objective
            assert planner.records[0].solver == solver
        assert objectives["CLARABEL"] == pytest.approx(objectives["emd"], rel=1e-6, abs=1e-7)


def test_clarabel_run_reaches_the_goal():
    planner = _planner(solver="CLARABEL")
    _run(planner, _grid(*WALLS))
    assert planner.finished


# ----------------------------------------------------------------------------- failures


def test_enclosed_goal_is_reported_unreachable():
    ring = (
        Rect(7.2, 5.2, 9.8, 5.4),
        Rect(7.2, 7.6, 9.8, 7.8),
        Rect(7.2, 5.2, 7.4, 7.8),
        Rect(9.6, 5.2, 9.8, 7.8),
    )
    grid = _grid(*ring)
    planner = _planner()
    planner.reset(INITIAL, grid)
    with pytest.raises(UnreachableGoalError, match=r"1 \(mean \[8.5, 6.5\]\)") as info:
        planner.next_target(grid, None)
    assert info.value.goal_indices == (1,)
    assert planner.records == []
    with pytest.raises(UnreachableGoalError):  # still raises, never loops
        planner.next_target(grid, None)


def test_obstacle_bound_violation_is_flagged_and_logged(caplog):
    grid = _grid(*WALLS)
    start = GMM([1.0], [[4.5, 1.5]], [0.5 * np.eye(2)])  # right next to the wall
    planner = _planner()
    planner.reset(start, grid)
    with caplog.at_level(logging.WARNING, logger="adoc_cvx.planning"):
        planner.next_target(grid, None)
    record = planner.records[0]
    assert record.obstacle_bound_exceeded
    assert record.max_obstacle_mass > planner.obstacle_mass_bound
    assert any("on known obstacles, above" in m for m in caplog.messages)
    # later violations are flagged as well but logged at INFO, not as warnings again
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="adoc_cvx.planning"):
        planner.restart(start)
        planner.next_target(grid, None)
    assert planner.records[-1].obstacle_bound_exceeded
    levels = [r.levelno for r in caplog.records if "on known obstacles, above" in r.getMessage()]
    assert levels == [logging.INFO]
    planner.reset(start, grid)  # a new run warns again
    with caplog.at_level(logging.WARNING, logger="adoc_cvx.planning"):
        caplog.clear()
        planner.next_target(grid, None)
    assert any(r.levelno == logging.WARNING for r in caplog.records)


def test_measured_pdf_replaces_the_planned_one_at_a_replan():
    grid = _grid()
    planner = _planner()
    planner.reset(INITIAL, grid)
    measured = GMM([0.5, 0.25, 0.25], [[2.0, 2.0], [2.5, 4.0], [1.5, 6.0]], [0.5 * np.eye(2)] * 3)
    first = planner.next_target(grid, None, measured=measured)
    assert planner.records[0].n_components == 3
    # the first planned PDF is one interpolation step away from the measured one
    assert wg_distance(first, measured, solver="emd").distance <= STEP * 1.01
    assert wg_distance(first, INITIAL, solver="emd").distance > STEP


# ----------------------------------------------------------------------------- internals


def test_pruning_keeps_the_source_marginal_exact():
    plan = np.array(
        [
            [0.30, 0.0004, 0.10, 0.0],
            [0.0, 0.0003, 0.0, 0.2993],
            [0.0, 0.0002, 0.0, 0.0],  # a row whose only mass is in a dropped column
        ]
    )
    source = plan.sum(axis=1)
    pruned, moved = prune_coupling(plan, source, 1e-3)
    np.testing.assert_allclose(pruned.sum(axis=1), source, rtol=1e-12)
    assert pruned[0, 1] == 0.0 and pruned[1, 1] == 0.0
    assert pruned[2, 1] == pytest.approx(0.0002)  # kept: nowhere else to go
    assert moved == pytest.approx(0.0007)
    lp = solve_transport_lp(
        [0.5, 0.5], [1.0], [[1.0, np.inf], [np.inf, 1.0]], [[1.0], [2.0]], solver="emd"
    )
    kept, _ = prune_coupling(lp.plan, np.array([0.5, 0.5]), 1e-3)
    np.testing.assert_allclose(kept, lp.plan)


def test_rejects_bad_configuration():
    roadmap = _roadmap()
    with pytest.raises(ValueError, match="installed solvers"):
        ADOCPlanner(roadmap, GOAL, dataclasses.replace(roadmap.params, solver="NOPE"))
    other = GMM([1.0], [[5.0, 5.0]], [np.eye(2)])
    with pytest.raises(ValueError, match="goal components differ"):
        ADOCPlanner(roadmap, other)
    with pytest.raises(ValueError, match="prune"):
        ADOCPlanner(roadmap, GOAL, dataclasses.replace(roadmap.params, prune=1.5))
    with pytest.raises(ValueError, match="pace"):
        ADOCPlanner(roadmap, GOAL, dataclasses.replace(roadmap.params, pace="fast"))
    with pytest.raises(RuntimeError, match="reset"):
        ADOCPlanner(roadmap, GOAL).next_target(_grid(), None)


def test_mass_quantile_length_matches_its_definition():
    """The smallest pair distance with at least `quantile` of the moving mass at or below it
    (brute force over candidates), raised to max / max_speedup; stays (d = 0) do not count."""
    from adoc_cvx.planning import mass_quantile_length

    rng = np.random.default_rng(4)
    for _ in range(50):
        n = int(rng.integers(1, 9))
        d = rng.choice([0.0, 1.0, 1.2, np.sqrt(2.0), 2.5], size=n)
        w = rng.uniform(0.01, 1.0, size=n)
        q, speedup = float(rng.uniform(0.1, 1.0)), float(rng.uniform(1.0, 2.0))
        moving = d > 0
        if not moving.any():
            assert mass_quantile_length(d, w, quantile=q, max_speedup=speedup) == 0.0
            continue
        total = w[moving].sum()
        brute = min(c for c in d[moving] if w[moving & (d <= c)].sum() >= q * total - 1e-12)
        expected = max(brute, d.max() / speedup)
        got = mass_quantile_length(d, w, quantile=q, max_speedup=speedup)
        assert got == pytest.approx(expected, rel=1e-12)
    # the case it exists for: a heavy straight hop and a light diagonal one share a segment;
    # max_pair would pace both by the diagonal (sqrt 2), this rule by the heavy hop
    hops, mass = np.array([1.0, np.sqrt(2.0)]), np.array([0.9, 0.1])
    assert mass_quantile_length(hops, mass, quantile=0.5, max_speedup=1.5) == 1.0
    assert mass_quantile_length(hops, mass, quantile=0.5, max_speedup=1.2) == np.sqrt(2) / 1.2


def test_segment_length_and_steps_follow_the_pace_rules():
    """ "wg" paces by the coupling's d~ of (22), "max_pair" by the longest pair, and
    "mass_quantile" by mass_quantile_length; T_k = ceil(length / D) with exact multiples of D
    not rounded up, and at least one step."""
    from adoc_cvx.planning.pacing import (
        coupling_distance,
        mass_quantile_length,
        segment_length,
        segment_steps,
    )

    weights, w2sq = np.array([0.25, 0.75]), np.array([4.0, 1.0])
    distance = coupling_distance(weights, w2sq)
    assert distance == pytest.approx(np.sqrt(0.25 * 4.0 + 0.75 * 1.0), rel=1e-15)
    kw = {"quantile": 0.5, "max_speedup": 1.5}
    assert segment_length("wg", weights, w2sq, distance, **kw) == distance
    assert segment_length("max_pair", weights, w2sq, distance, **kw) == 2.0
    expected = mass_quantile_length(np.sqrt(w2sq), weights, **kw)
    assert segment_length("mass_quantile", weights, w2sq, distance, **kw) == expected
    assert segment_steps(0.3, 0.1) == 3  # 0.3 / 0.1 = 2.9999999999999996 in floats
    assert segment_steps(0.31, 0.1) == 4
    assert segment_steps(0.0, 0.1) == 1


@pytest.mark.parametrize("pace", ["max_pair", "mass_quantile"])
def test_pace_bounds_how_fast_each_planned_component_moves(pace):
    """Within a segment each coupled pair moves along its W2 geodesic at constant speed
    d_pair / T_k. max_pair: no pair faster than D per step. mass_quantile (q = 0.5, speedup
    1.5): no pair faster than 1.5 D, and at least half the moving mass at most D."""
    from adoc_cvx.ot import w2_squared

    grid = _grid(*WALLS)
    planner = _planner(pace=pace, pace_quantile=0.5, pace_max_speedup=1.5)
    planner.reset(INITIAL, grid)
    pdfs = [planner.next_target(grid, None) for _ in range(120)]
    checked = 0
    speeds_seen = []
    for a, b in zip(pdfs[:-1], pdfs[1:], strict=True):
        if a.n_components != b.n_components or planner.goal in (a, b):
            continue  # a segment boundary (pairs merged) or the absorbing goal
        if not np.allclose(a.weights, b.weights):
            continue
        speed = np.sqrt(w2_squared(a.means, a.covariances, b.means, b.covariances).diagonal())
        moving = speed > 1e-9
        if not moving.any():
            continue
        speeds_seen.append(speed.max())
        if pace == "max_pair":
            assert speed.max() <= STEP * (1 + 1e-6)
        else:
            assert speed.max() <= 1.5 * STEP * (1 + 1e-6)
            slow = moving & (speed <= STEP * (1 + 1e-6))
            assert a.weights[slow].sum() >= 0.5 * a.weights[moving].sum() - 1e-9
        checked += 1
    assert checked > 20
    # segments are paced by their pairs, not slower: T_k = ceil(L / D) for hops L >= 1 km
    # loses at most one step, so the fastest pair moves at least D * L / (L + D)
    assert max(speeds_seen) >= STEP * 1.0 / (1.0 + STEP)


# ----------------------------------------------------------------------- goal in transit


def _planner_from_the_left(goal: GMM) -> tuple[ADOCPlanner, Roadmap, OccupancyGrid]:
    """A CLARABEL planner on the test map, reset with one component at (1, 4) and its edge
    costs computed."""
    means, covs = collocation_components(REGION.width, REGION.height)
    params = PlannerParams(d_th=D_TH, step_length=STEP, solver="CLARABEL")
    roadmap = Roadmap(means, covs, goal, params)
    planner = ADOCPlanner(roadmap, goal, params)
    grid = _grid()
    planner.reset(GMM([1.0], [[1.0, 4.0]], [0.4 * np.eye(2)]), grid)
    roadmap.update_costs(grid)
    return planner, roadmap, grid


def test_a_stay_costs_one_step_on_goal_nodes_too():
    # goals at x = 4.5 and 8.5 on one line, the near one on the far one's route: mass bound
    # for the far goal that reaches the near goal's node must go on. A free stay there ties
    # with moving on (the cost to go drops by the hop's cost), so the LP may park it
    # (measured on the five-goal scenario: docs/decisions.md, "staying costs one step").
    goal = GMM([0.3, 0.7], [[4.5, 4.0], [8.5, 4.0]], [0.4 * np.eye(2)] * 2)
    planner, roadmap, grid = _planner_from_the_left(goal)
    on_goal = GMM([1.0], goal.means[:1], goal.covariances[:1])  # exactly the near goal's node
    costs, _ = planner._stage_costs(on_goal)
    node = roadmap.n_collocation  # the near goal's node
    plain = roadmap.transport_costs(on_goal.means, on_goal.covariances).cost[0, node]
    assert planner.stay_penalty > 0
    assert costs.cost[0, node] == pytest.approx(plain + planner.stay_penalty, rel=1e-12)
    steps = 0
    while not planner.finished and steps < 400:
        planner.next_target(grid, None)
        steps += 1
    assert planner.finished and steps <= 1.2 * (8.5 - 1.0) / STEP  # 7.5 km at D per step


def test_a_move_shorter_than_half_a_step_costs_a_stay():
    """A component just off a node (0.4 of a step away): its move onto the node takes a step
    and moves nothing, so it is charged like a stay; a component a step away is not. Without
    the charge the move onto the node beat moving on, and a paced segment that replans kept
    the component there (serpentine seed 0: ~120 steps, decision "staying costs one step")."""
    goal = GMM([1.0], [[8.5, 4.0]], [0.4 * np.eye(2)])
    planner, roadmap, grid = _planner_from_the_left(goal)
    node = int(np.argmin(np.linalg.norm(roadmap.node_means - [4.5, 4.5], axis=1)))
    for offset, charged in ((0.4 * STEP, True), (1.0 * STEP, False)):
        mean = roadmap.node_means[node] + [offset, 0.0]
        near = GMM([1.0], [mean], roadmap.node_covariances[node][None])
        costs, _ = planner._stage_costs(near)
        plain = roadmap.transport_costs(near.means, near.covariances).cost[0, node]
        extra = planner.stay_penalty if charged else 0.0
        assert costs.cost[0, node] == pytest.approx(plain + extra, rel=1e-12)


# --------------------------------------------------------------- weights that do not fit


def _hall_feasible(a, b, allowed) -> bool:
    """Independent check: is there a transport of a onto b on the allowed pairs (HiGHS)?"""
    from scipy.optimize import linprog

    rows, cols = np.nonzero(allowed)
    n, m = allowed.shape
    a_eq = np.zeros((n + m, rows.size))
    a_eq[rows, np.arange(rows.size)] = 1.0
    a_eq[n + cols, np.arange(rows.size)] = 1.0
    res = linprog(np.zeros(rows.size), A_eq=a_eq, b_eq=np.r_[a, b], bounds=(0, None))
    return res.status == 0


def test_reachability_check_decides_lp_feasibility_exactly():
    # every goal and every source has a route, yet the weights may not fit (Hall's condition):
    # check_reachable must raise exactly when no transport on the reachable pairs exists
    from adoc_cvx.planning.cost_to_go import check_reachable

    outcomes = []
    for seed in range(6):
        rng = np.random.default_rng(seed)
        n, m, j = 3, 3, 4
        start = GMM(rng.dirichlet(np.ones(n)), rng.uniform(0, 5, (n, 2)), [np.eye(2)] * n)
        goal = GMM(rng.dirichlet(np.ones(m)), rng.uniform(0, 5, (m, 2)), [np.eye(2)] * m)
        for _ in range(40):
            stage = np.where(rng.random((n, j)) < 0.4, 1.0, np.inf)
            ctg = np.where(rng.random((j, m)) < 0.4, 1.0, np.inf)
            allowed = (np.isfinite(stage).astype(int) @ np.isfinite(ctg).astype(int)) > 0
            if not allowed.any(axis=0).all() or not allowed.any(axis=1).all():
                continue  # the per-goal / per-source checks, tested elsewhere
            feasible = _hall_feasible(start.weights, goal.weights, allowed)
            outcomes.append(feasible)
            if feasible:
                check_reachable(start, goal, stage, ctg)
            else:
                with pytest.raises(UnreachableGoalError, match="cannot receive their weight"):
                    check_reachable(start, goal, stage, ctg)
    assert sum(outcomes) >= 20 and len(outcomes) - sum(outcomes) >= 20  # both kinds decided


def test_weights_that_do_not_fit_name_the_short_goal():
    from adoc_cvx.planning.cost_to_go import check_reachable

    start = GMM([0.8, 0.2], [[0.0, 0.0], [1.0, 0.0]], [np.eye(2)] * 2)
    goal = GMM([0.5, 0.5], [[5.0, 0.0], [5.0, 3.0]], [np.eye(2)] * 2)
    stage = np.array([[1.0, np.inf], [1.0, 1.0]])  # source 0 reaches node 0 only
    ctg = np.array([[1.0, np.inf], [np.inf, 1.0]])  # node 0 leads to goal 0 only
    with pytest.raises(UnreachableGoalError, match=r"goal component\(s\) 1 ") as info:
        check_reachable(start, goal, stage, ctg)
    assert info.value.goal_indices == (1,)
    assert "0.3 too little" in str(info.value)


def test_an_inexact_lp_solve_falls_back_to_the_exact_one(monkeypatch):
    # a CVXPY solve that ends inexact must not end the run: the planner re-solves exactly
    import adoc_cvx.ot.step_lp as step_lp
    from adoc_cvx.exceptions import SolverError

    real = step_lp._solve_step_cvxpy
    calls = []

    def inexact(*args, **kwargs):
        calls.append(kwargs.get("solver", args[4] if len(args) > 4 else None))
        raise SolverError("stub inexact end", status="optimal_inaccurate", solver="CLARABEL")

    monkeypatch.setattr(step_lp, "_solve_step_cvxpy", inexact)
    grid = _grid(*WALLS)
    planner = _planner(solver="CLARABEL")
    assert planner.fallback_solvers[-1] == "emd"
    planner.reset(INITIAL, grid)
    planner.next_target(grid, None)
    assert calls and planner.records[0].solver == "emd"
    monkeypatch.setattr(step_lp, "_solve_step_cvxpy", real)
    exact = _planner(solver="emd")
    exact.reset(INITIAL, grid)
    exact.next_target(grid, None)
    assert planner.records[0].objective == pytest.approx(exact.records[0].objective, rel=1e-12)
