"""Measured feedback (docs/decisions.md, "measured feedback is a hard-EM refit"): the refit
estimate against brute force, and ``feedback: measured`` on a deliberately lagging swarm."""

from __future__ import annotations

import numpy as np
import pytest

from adoc_cvx.config import config_to_dict, load_config
from adoc_cvx.methods import ADOCMethod
from adoc_cvx.ot import GMM
from adoc_cvx.planning import RouteGeodesics, measured_start, restart_start
from adoc_cvx.planning.estimation import refit_mixture
from adoc_cvx.planning.feedback import route_detour
from adoc_cvx.sim import simulate
from adoc_cvx.world import OccupancyGrid


def test_refit_matches_a_brute_force_hard_em_step() -> None:
    rng = np.random.default_rng(3)
    reference = GMM(
        [0.5, 0.3, 0.2],
        [[0.0, 0.0], [3.0, 0.0], [9.0, 9.0]],  # nobody near the third component
        [np.eye(2) * 0.5, np.diag([0.3, 0.8]), np.eye(2)],
    )
    positions = np.vstack(
        [rng.normal([0.4, 0.2], 0.5, (40, 2)), rng.normal([3.2, 0.1], 0.4, (25, 2))]
    )
    c = 5.0
    fit = refit_mixture(positions, reference, prior_count=c)
    # brute force: each robot's most likely component, one robot at a time
    score = np.array(
        [
            [
                np.log(w)
                - 0.5 * np.log(np.linalg.det(s))
                - 0.5 * (x - m) @ np.linalg.inv(s) @ (x - m)
                for w, m, s in zip(
                    reference.weights, reference.means, reference.covariances, strict=True
                )
            ]
            for x in positions
        ]
    )
    owner = score.argmax(axis=1)
    used = np.unique(owner)
    assert fit.n_components == used.size == 2
    for i, k in enumerate(used):
        pts = positions[owner == k]
        assert fit.weights[i] == pytest.approx(len(pts) / len(positions))
        np.testing.assert_allclose(fit.means[i], pts.mean(axis=0))
        scatter = (pts - pts.mean(axis=0)).T @ (pts - pts.mean(axis=0))
        expected = (scatter + c * reference.covariances[k]) / (len(pts) + c)
        np.testing.assert_allclose(fit.covariances[i], expected)


def test_a_single_robot_keeps_a_proper_covariance() -> None:
    reference = GMM([1.0], [[1.0, 1.0]], [np.eye(2) * 0.4])
    fit = refit_mixture(np.array([[1.2, 0.9]]), reference, prior_count=5.0)
    np.testing.assert_allclose(fit.covariances[0], reference.covariances[0] * 5 / 6)
    np.testing.assert_allclose(fit.means[0], [1.2, 0.9])


def _slow_small(feedback: str, law: str = "transport") -> dict:
    data = config_to_dict(load_config("small"))
    data["control"]["law"] = law
    data["robots"]["speed"] = 3.0  # the plan moves D = 0.05 km per step = 5 km/h: robots lag
    data["planner"]["feedback"] = feedback
    return load_config(data)


@pytest.mark.parametrize(
    "law",
    [
        "transport",
        "apf-assisted",
    ],
)
def test_measured_feedback_converges_with_a_lagging_swarm(law: str) -> None:
    """Robots at 3 km/h behind a plan paced for 5 km/h: measured feedback succeeds no later
    than 1.1 x the planned-feedback run (transport: 183 and 183 steps); the robots lag on
    the plan's route, so no replan moved the plan back to them (every detour within its
    tolerance while the lag grew past 2 km)."""
    planned = simulate(_slow_small("planned", law), ADOCMethod)
    methods = []

    def factory(config, rng=None):
        methods.append(ADOCMethod(config, rng=rng))
        return methods[-1]

    measured = simulate(_slow_small("measured", law), factory)
    assert planned.success and measured.success
    assert measured.metrics["steps"] <= 1.1 * planned.metrics["steps"]
    log = methods[0].feedback_log
    assert len(log) >= 5
    assert not any(start.moved.any() for start in log)
    assert all(np.all(start.detour <= start.tolerance) for start in log)


def _plan_at(means, covariance=0.1):
    means = np.asarray(means, dtype=float)
    return GMM(
        np.full(len(means), 1 / len(means)),
        means,
        np.tile(np.eye(2) * covariance, (len(means), 1, 1)),
    )


def _wall_map(wall: bool) -> OccupancyGrid:
    """10 x 6 km, 0.05 km cells; with ``wall``, a wall at x in [4.5, 5) from y = 1.5 to 6 (the
    way round is through y < 1.5)."""
    occupied = np.zeros((120, 200), dtype=bool)
    if wall:
        occupied[30:, 90:100] = True
    return OccupancyGrid(occupied, resolution=0.05)


@pytest.mark.parametrize("wall", [False, True])
def test_lagging_robots_keep_the_plan_and_diverted_ones_replace_it(wall: bool) -> None:
    """Goal at (9, 1). Component 0's robots lag 2 km behind it on the straight route: its
    detour is ~0 and the plan is kept. Component 1's robots stand 2.8 km off, ahead and to
    the side (no wall), or behind a wall the plan's mean is beyond (wall): the measured
    component replaces the planned one, with the robots' mean and share."""
    rng = np.random.default_rng(0)
    goal = GMM([1.0], [[9.0, 1.0]], [np.eye(2) * 0.2])
    plan = _plan_at([[6.0, 1.0], [6.0, 3.5]])
    lagging = rng.normal([4.0, 1.0], 0.15, (60, 2))
    if wall:
        diverted = rng.normal([3.0, 3.5], 0.15, (40, 2))
    else:
        diverted = rng.normal([8.0, 5.5], 0.15, (40, 2))
    positions = np.vstack([lagging, diverted])
    obstacle_map = _wall_map(wall)
    start = measured_start(
        positions, plan, goal, obstacle_map, RouteGeodesics(), tolerance=0.5, prior_count=5.0
    )
    # independent geodesics: networkx on the same coarse grid
    assert start.detour[0] < 0.3
    assert start.moved.tolist() == [False, True]
    assert start.replaced
    # component 0 keeps its planned weight; component 1's robots (share 0.4) move to their
    # mean and the rest of its weight (0.5 - 0.4) stays where it was planned
    assert start.share == pytest.approx([0.6, 0.4])
    assert start.pdf.n_components == 3
    kept = np.flatnonzero(np.all(np.isclose(start.pdf.means, plan.means[0]), axis=1))
    assert kept.size == 1 and start.pdf.weights[kept[0]] == pytest.approx(0.5)
    rest = np.flatnonzero(np.all(np.isclose(start.pdf.means, plan.means[1]), axis=1))
    assert rest.size == 1 and start.pdf.weights[rest[0]] == pytest.approx(0.1)
    moved = np.flatnonzero(np.isclose(start.pdf.means, diverted.mean(axis=0)).all(axis=1))
    assert moved.size == 1
    assert start.pdf.weights[moved[0]] == pytest.approx(0.4)
    straight = np.hypot(*(diverted.mean(axis=0) - plan.means[1]))
    if wall:  # round the wall's end at y = 1.5: 5.02 + 3.91 - 6.94 = 1.99 km in the plane
        assert start.detour[1] > 1.6 and straight == pytest.approx(3.0, abs=0.1)
    else:  # 2.83 + 3.91 - 4.61 = 2.12 km in the plane; 1.74 on the 8-connected grid
        assert 1.5 < start.detour[1] < 2.6


def test_robots_on_the_plan_give_the_plan_itself() -> None:
    """Robots drawn from the planned PDF: nothing differs beyond sampling error, the start
    is the planned PDF object itself."""
    rng = np.random.default_rng(1)
    goal = GMM([1.0], [[9.0, 1.0]], [np.eye(2) * 0.2])
    plan = _plan_at([[6.0, 1.0], [6.0, 3.5]])
    positions = plan.sample(400, rng)
    start = measured_start(
        positions, plan, goal, _wall_map(False), RouteGeodesics(), tolerance=0.5, prior_count=5.0
    )
    assert not start.replaced and start.pdf is plan


def test_coincident_or_lagging_components_keep_their_planned_weights() -> None:
    """A split the LP just made (two components at one mean, weights 0.3 and 0.2) and a
    swarm lagging 0.7 km behind its leading component: the hard-EM shares are far from the
    weights (all of the split's robots go to its heavier half, the laggards to the component
    behind), but no robot left the route, so the start is the planned PDF itself."""
    rng = np.random.default_rng(2)
    goal = GMM([1.0], [[9.0, 1.0]], [np.eye(2) * 0.2])
    plan = GMM(
        [0.3, 0.2, 0.25, 0.25],
        [[6.0, 1.0], [6.0, 1.0], [4.0, 3.0], [5.0, 3.0]],
        np.tile(np.eye(2) * 0.1, (4, 1, 1)),
    )
    positions = np.vstack(
        [
            rng.normal([6.0, 1.0], 0.3, (250, 2)),
            rng.normal([4.0, 3.0], 0.3, (125, 2)),
            rng.normal([4.3, 3.0], 0.3, (125, 2)),  # lagging 0.7 km behind (5, 3)
        ]
    )
    start = measured_start(
        positions, plan, goal, _wall_map(False), RouteGeodesics(), tolerance=0.5, prior_count=5.0
    )
    assert start.share[1] < 0.05 and start.share[0] > 0.45  # the split is not identifiable
    assert start.share[3] < 0.2  # the laggards look like the component behind
    assert not start.replaced and start.pdf is plan


def test_route_geodesics_match_networkx_on_the_coarse_grid() -> None:
    import networkx as nx

    from adoc_cvx.planning import grid_graph

    geo = RouteGeodesics(resolution=0.25)
    obstacle_map = _wall_map(True)
    src = np.array([[3.0, 3.5], [6.0, 3.5]])
    dst = np.array([[9.0, 1.0], [1.0, 1.0]])
    dist = geo.distances(obstacle_map, src, dst)
    blocked = np.zeros((24, 40), dtype=bool)
    blocked[6:, 18:20] = True
    graph = nx.from_scipy_sparse_array(grid_graph(blocked, 0.25))
    cell = lambda p: int(p[1] / 0.25) * 40 + int(p[0] / 0.25)  # noqa: E731
    for i, s in enumerate(src):
        for j, d in enumerate(dst):
            expected = nx.shortest_path_length(graph, cell(s), cell(d), weight="weight")
            assert dist[i, j] == pytest.approx(expected)
    # round the wall's end at y = 1.5: (3, 3.5) -> (4.75, 1.5) -> (9, 1) is 6.94 km, not 6.5
    assert 6.9 < dist[0, 0] < 8.0


def test_restart_start_falls_back_to_the_roadmap_estimate_when_the_refit_cannot_move() -> None:
    """A swarm spread over the region around a one-component plan refits to a component wider
    than d_th from every node (the LP could not move it); the restart then starts from the
    robots on the roadmap components, every one of which is a node."""
    config = load_config("paper")  # 20 x 16 km, d_th = 4 km
    method = ADOCMethod(config, rng=np.random.default_rng(0))
    grid = OccupancyGrid(np.zeros((160, 200), dtype=bool), 0.1)
    rng = np.random.default_rng(1)
    compact = rng.normal([3.0, 3.0], 0.3, size=(200, 2))
    method.reset(compact, grid)
    roadmap, d_th = method.planner.roadmap, method.planner.d_th

    def nearest_w2sq(pdf: GMM) -> np.ndarray:
        from adoc_cvx.ot import w2_squared

        w2sq = w2_squared(pdf.means, pdf.covariances, roadmap.node_means, roadmap.node_covariances)
        return w2sq.min(axis=1)

    estimator = method.feedback.estimator
    # robots near the plan: the refit itself, movable
    near = restart_start(compact, method.planner.current, estimator, method.planner)
    assert np.all(nearest_w2sq(near) < d_th**2)
    # robots all over the region: the refit would be stuck; the estimate is on the nodes
    spread = np.column_stack([rng.uniform(0.1, 19.9, 400), rng.uniform(0.1, 15.9, 400)])
    refit = estimator.refit(spread, method.planner.current, prior_count=20.0)
    start = restart_start(spread, method.planner.current, estimator, method.planner)
    assert not np.all(nearest_w2sq(refit) < d_th**2)  # the refit could not move
    assert np.allclose(nearest_w2sq(start), 0.0, atol=1e-9)  # every component is a node
    np.testing.assert_allclose(start.weights.sum(), 1.0)


def test_route_detour_spells_out_the_unreachable_cases() -> None:
    """Finite: g + V(mu) - V(x); robots that cannot reach the planned mean: inf (re-plan
    them); both cut off from every goal but joined: 0 (no route to compare on, never a
    move: the old rule gave inf - inf = nan -> inf and moved every such component)."""
    inf = np.inf
    detour = route_detour(
        np.array([1.0, inf, 2.0, inf]),
        np.array([5.0, 3.0, inf, inf]),
        np.array([4.5, 1.0, inf, inf]),
    )
    np.testing.assert_array_equal(detour, [0.5, inf, 0.0, inf])


def _wrong_prior_wall(feedback: str) -> dict:
    """8 x 6 km: the prior shows the wall's gap at y 1-2.5 (closed in truth) and the wall
    closed where its only real gap is (y 4.5-5.5): once the false gap is sensed, m_k cuts
    the goal off and the plan explores through the believed wall (no scouts: they would
    find the real gap first, ``tests/test_exploration.py``)."""
    doc = config_to_dict(load_config("small"))
    doc["obstacles"] = {
        "truth": [{"rect": [3.75, 0.0, 4.25, 4.5]}, {"rect": [3.75, 5.5, 4.25, 6.0]}],
        "prior": [{"rect": [3.75, 0.0, 4.25, 1.0]}, {"rect": [3.75, 2.5, 4.25, 6.0]}],
    }
    doc["time"]["max_steps"] = 600
    doc["planner"]["solver"] = "emd"
    doc["planner"]["feedback"] = feedback
    doc["planner"]["scout_fraction"] = 0.0
    return load_config(doc)


def test_measured_feedback_through_a_believed_wall_keeps_the_plan() -> None:
    """The detours are measured on the map the plan is followed on (the believed wall
    removed while the plan explores): the robots that follow the plan through the believed
    wall are not off its route. On m_k itself every component was cut off from the goal,
    every detour infinite and every component re-planned at every replan (measured before
    the fix: 225 steps against 206 planned, 72 moves, up to 9 start components against 3)."""
    planned = simulate(_wrong_prior_wall("planned"), ADOCMethod)
    methods = []

    def factory(config, rng=None):
        methods.append(ADOCMethod(config, rng=rng))
        return methods[-1]

    measured = simulate(_wrong_prior_wall("measured"), factory)
    assert planned.success and measured.success
    assert any(r.exploring for r in measured.replan_records)
    # the bound (T within 10 % of planned); 220 against 209 since the Hilbert map
    # holds sensed-occupied cells; the old rule's failure is caught by the detours below
    assert measured.metrics["steps"] <= 1.10 * planned.metrics["steps"]
    log = methods[0].feedback_log
    assert len(log) >= 10
    # before the fix every detour was infinite; now a robot group is cut off from its plan
    # mean only where a sensed obstacle sits on it (1 of ~100 on this map)
    detours = np.concatenate([np.asarray(start.detour, dtype=float) for start in log])
    assert np.isinf(detours).mean() <= 0.05
    most = max(r.n_components for r in planned.replan_records)
    # no fragmentation: the old rule reached 9 start components against 3; one re-planned
    # group may split off one component
    assert max(r.n_components for r in measured.replan_records) <= most + 1
