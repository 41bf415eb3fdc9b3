"""Tests of the planner's path cost (``planner.path_cost``, ``tie_break``, ``obstacle_weight``):
the paper's W2^2 edge costs make lattice shortest paths L1 staircases; the length W2 makes
them straight. docs/decisions.md, "planning": "edge costs by length"."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from adoc_cvx.exceptions import ParameterError
from adoc_cvx.ot import GMM
from adoc_cvx.planning import ADOCPlanner, PlannerParams, Roadmap, collocation_components
from adoc_cvx.world import Rect, Region, rasterize

REGION = Region(10.0, 10.0)
COV = 0.5 * np.eye(2)


def _roadmap(**kwargs) -> Roadmap:
    means, covs = collocation_components(REGION.width, REGION.height)
    goal = GMM([1.0], [[9.5, 9.5]], [COV])  # on the node (9.5, 9.5), same covariance
    options = {"d_th": 4.0, "step_length": 0.1}
    options.update(kwargs)
    return Roadmap(means, covs, goal, PlannerParams(**options))


def _node(rm: Roadmap, x: float, y: float) -> int:
    hit = np.flatnonzero(np.all(np.isclose(rm.node_means, [x, y]), axis=1) & ~rm.node_is_goal)
    return int(hit[0])


def test_squared_w2_cost_to_go_is_the_l1_distance_on_the_lattice():
    # sum of squared hops is minimised by unit hops: any monotone staircase, L1 = 16 km^2
    rm = _roadmap(path_cost="w2_squared")
    start = _node(rm, 1.5, 1.5)
    assert rm.cost_to_go()[start, 0] == pytest.approx(16.0, abs=1e-9)
    # the diagonal path costs the same as the staircase: ties the LP may split mass over
    diag_cost = 8 * 2.0
    assert diag_cost == pytest.approx(16.0)


def test_length_cost_to_go_is_the_straight_line_on_the_lattice():
    rm = _roadmap(path_cost="w2", tie_break=0.0)
    start = _node(rm, 1.5, 1.5)
    assert rm.cost_to_go()[start, 0] == pytest.approx(8 * math.sqrt(2), abs=1e-9)
    # off-axis: hops (3, 1) + (4, 0), since (4, 1) is longer than d_th = 4 km: +1.3 %
    other = _node(rm, 2.5, 8.5)
    euclid = math.hypot(7.0, 1.0)
    assert rm.cost_to_go()[other, 0] == pytest.approx(math.sqrt(10) + 4, abs=1e-9)
    assert euclid < rm.cost_to_go()[other, 0] <= 1.015 * euclid


def test_tie_break_adds_epsilon_w2_squared_and_prefers_short_collinear_hops():
    eps = 0.05
    rm = _roadmap(path_cost="w2", tie_break=eps)
    src, dst = rm.edges.T
    w2sq = rm.edge_w2_squared
    np.testing.assert_allclose(rm.edge_costs, np.sqrt(w2sq) + eps * w2sq, atol=1e-12)
    a, b, c = _node(rm, 1.5, 1.5), _node(rm, 2.5, 1.5), _node(rm, 3.5, 1.5)
    graph = rm.graph
    two_hops = graph[a][b]["weight"] + graph[b][c]["weight"]
    assert two_hops < graph[a][c]["weight"]  # 2 (1 + eps) < 2 + 4 eps


def test_obstacle_weight_scales_every_obstacle_term():
    grid = rasterize([Rect(4.0, 3.0, 5.0, 7.0)], REGION, 0.1)
    costs = {}
    for weight in (1.0, 0.25, 0.0):
        rm = _roadmap(path_cost="w2", tie_break=0.0, obstacle_weight=weight)
        rm.update_costs(grid)
        costs[weight] = rm.edge_costs
    finite = np.isfinite(costs[1.0])
    base = costs[0.0][finite]
    np.testing.assert_allclose(
        costs[0.25][finite] - base, 0.25 * (costs[1.0][finite] - base), rtol=1e-9, atol=1e-14
    )
    assert (costs[1.0][finite] - base).max() > 0.1  # the wall is charged at all
    np.testing.assert_array_equal(np.isfinite(costs[0.0]), finite)  # hard walls stay hard


def test_stay_penalty_is_the_transport_term_of_one_step():
    for path_cost, expected in (("w2_squared", 0.1**2), ("w2", 0.1 + 0.05 * 0.1**2)):
        params = PlannerParams(d_th=4.0, step_length=0.1, path_cost=path_cost, tie_break=0.05)
        rm = _roadmap(path_cost=path_cost, tie_break=0.05)
        planner = ADOCPlanner(rm, rm.goal, params)
        assert planner.stay_penalty == pytest.approx(expected)


@pytest.mark.parametrize(
    ("field", "value", "rule"),
    [
        ("path_cost", "w1", "must be one of"),
        ("tie_break", -0.1, ">= 0"),
        ("obstacle_weight", -1.0, ">= 0 (or None)"),
    ],
)
def test_rejects_bad_path_cost_options(field, value, rule):
    with pytest.raises(ParameterError, match=re.escape(rule)) as info:
        PlannerParams(**{field: value})
    assert field in str(info.value)
