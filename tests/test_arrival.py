"""The arrival rule on a map: a robot arrives only on its component's side of the walls
(docs/decisions.md, "a robot arrives only on its component's side of the walls")."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

from adoc_cvx.ot import GMM
from adoc_cvx.planning import goal_regions, success_rule
from adoc_cvx.sim.metrics import summarize
from adoc_cvx.world import OccupancyGrid

CHI2_99 = 9.2103


def walled_grid(*rects: tuple[float, float, float, float], size=(10.0, 10.0), res=0.1):
    """A grid of ``size`` km with the given (x0, x1, y0, y1) rectangles occupied."""
    ny, nx_ = round(size[1] / res), round(size[0] / res)
    occupied = np.zeros((ny, nx_), dtype=bool)
    for x0, x1, y0, y1 in rects:
        occupied[round(y0 / res) : round(y1 / res), round(x0 / res) : round(x1 / res)] = True
    return OccupancyGrid(occupied, res)


def one_goal(mean=(5.0, 5.0), var=1.0) -> GMM:
    return GMM([1.0], [mean], [var * np.eye(2)])


def test_a_wall_across_the_ellipse_leaves_its_far_side_out() -> None:
    # the 99 % ellipse of N((5, 5), I) has radius 3.03 km; the wall at x = 6..6.4 cuts it
    goal = one_goal()
    grid = walled_grid((6.0, 6.4, 0.0, 10.0))
    near = np.column_stack([np.full(50, 4.5), np.linspace(4.0, 6.0, 50)])
    far = np.column_stack([np.full(50, 7.0), np.linspace(4.0, 6.0, 50)])
    robots = np.vstack([near, far])
    assert goal.mahalanobis_squared(far).max() < CHI2_99  # the far side is inside the ellipse
    without = success_rule(robots, goal)
    assert without.success and without.arrived_fraction == 1.0
    with_map = success_rule(robots, goal, obstacles=grid)
    assert not with_map.success and with_map.status == "too_few_arrived"
    assert with_map.arrived_fraction == 0.5
    assert success_rule(near, goal, obstacles=grid).success


def test_a_gap_inside_the_ellipse_joins_the_far_side_and_one_outside_does_not() -> None:
    goal = one_goal()
    far = np.column_stack([np.full(20, 7.0), np.linspace(4.5, 5.5, 20)])
    # a wall with a 1 km gap at y = 4.5..5.5, inside the ellipse: the far side is connected
    gap_inside = walled_grid((6.0, 6.4, 0.0, 4.5), (6.0, 6.4, 5.5, 10.0))
    assert success_rule(far, goal, obstacles=gap_inside).arrived_fraction == 1.0
    # the gap at y = 9..10 lies outside the ellipse (9 - 5 > 3.03): only a way around it
    gap_outside = walled_grid((6.0, 6.4, 0.0, 9.0))
    assert success_rule(far, goal, obstacles=gap_outside).arrived_fraction == 0.0


def test_the_region_of_a_mean_inside_an_obstacle_is_the_piece_nearest_to_it() -> None:
    # the mean (5, 5) lies in the wall x = 4.8..5.6; the nearest free cell is on its left
    goal = one_goal()
    grid = walled_grid((4.8, 5.6, 0.0, 10.0))
    regions = goal_regions(goal, grid, mahalanobis2=CHI2_99).reshape(100, 100)
    cols = np.nonzero(regions.any(axis=0))[0]
    assert cols.max() == 47 and cols.min() < 20  # left of the wall only
    left, right = np.array([[4.0, 5.0]]), np.array([[6.5, 5.0]])
    assert success_rule(left, goal, obstacles=grid).arrived_fraction == 1.0
    assert success_rule(right, goal, obstacles=grid).arrived_fraction == 0.0


def brute_force_regions(goal: GMM, grid: OccupancyGrid, mahalanobis2: float) -> np.ndarray:
    """The rule written out cell by cell: centres in the ellipse, grown by the 8 neighbours,
    minus occupied cells, then a breadth-first search (networkx) from the mean's cell or the
    nearest candidate cell."""
    ny, nx_ = grid.shape
    xs, ys = grid.cell_centers()
    out = np.zeros((goal.n_components, ny * nx_), dtype=bool)
    for comp in range(goal.n_components):
        inv = np.linalg.inv(goal.covariances[comp])
        inside = np.zeros((ny, nx_), dtype=bool)
        for r in range(ny):
            for c in range(nx_):
                d = np.array([xs[c], ys[r]]) - goal.means[comp]
                inside[r, c] = d @ inv @ d <= mahalanobis2
        candidate = np.zeros_like(inside)
        for r in range(ny):
            for c in range(nx_):
                window = inside[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2]
                candidate[r, c] = window.any() and not grid.occupied[r, c]
        graph = nx.Graph()
        cells = [(r, c) for r in range(ny) for c in range(nx_) if candidate[r, c]]
        graph.add_nodes_from(cells)
        for r, c in cells:
            for dr, dc in ((0, 1), (1, 0)):
                if r + dr < ny and c + dc < nx_ and candidate[r + dr, c + dc]:
                    graph.add_edge((r, c), (r + dr, c + dc))
        if not cells:
            continue
        mc = int(np.floor(goal.means[comp][0] / grid.resolution))
        mr = int(np.floor(goal.means[comp][1] / grid.resolution))
        if 0 <= mr < ny and 0 <= mc < nx_ and candidate[mr, mc]:
            start = (mr, mc)
        else:
            start = min(
                cells,
                key=lambda rc: (
                    (xs[rc[1]] - goal.means[comp][0]) ** 2 + (ys[rc[0]] - goal.means[comp][1]) ** 2
                ),
            )
        for r, c in nx.node_connected_component(graph, start):
            out[comp, r * nx_ + c] = True
    return out


@pytest.mark.parametrize("seed", range(4))
def test_goal_regions_match_a_brute_force_search(seed: int) -> None:
    rng = np.random.default_rng(seed)
    occupied = np.zeros((40, 50), dtype=bool)
    for _ in range(6):  # random walls, some thin, some crossing the ellipses
        r, c = rng.integers(0, 40), rng.integers(0, 50)
        h, w = (rng.integers(1, 30), rng.integers(1, 3))
        if rng.random() < 0.5:
            h, w = w, h
        occupied[r : r + h, c : c + w] = True
    grid = OccupancyGrid(occupied, 0.2)
    means = rng.uniform((1, 1), (9, 7), size=(3, 2))
    covs = []
    for _ in range(3):
        a = rng.normal(size=(2, 2))
        covs.append(0.3 * a @ a.T + 0.2 * np.eye(2))
    goal = GMM([0.3, 0.3, 0.4], means, covs)
    fast = goal_regions(goal, grid, mahalanobis2=CHI2_99)
    np.testing.assert_array_equal(fast, brute_force_regions(goal, grid, CHI2_99))
    # and the rule counts exactly the robots inside an ellipse whose region holds them
    robots = rng.uniform((0, 0), (10, 8), size=(400, 2))
    rows, cols, _ = grid.cell_index(robots)
    maha = goal.mahalanobis_squared(robots)
    counted = ((maha <= CHI2_99) & fast[:, rows * 50 + cols].T).any(axis=1)
    arrived = success_rule(robots, goal, obstacles=grid).arrived_fraction
    assert arrived == pytest.approx(counted.mean())


def test_summarize_counts_arrival_on_the_final_map() -> None:
    # two frames; a wall appears at frame 1 between the robots and the goal's mean
    goal = one_goal()
    robots = np.column_stack([np.full(10, 7.0), np.linspace(4.5, 5.5, 10)])
    traj = np.stack([robots - [0.05, 0.0], robots])
    open_map = walled_grid()
    walled = walled_grid((6.0, 6.4, 0.0, 10.0))
    before = summarize(traj, dt=0.01, truth=open_map, goal=goal)
    assert before["success"] and before["arrived_fraction_99"] == 1.0
    after = summarize(traj, dt=0.01, truth=open_map, goal=goal, truth_changes=[(1, walled)])
    assert not after["success"] and after["arrived_fraction"] == 0.0
    assert after["arrived_fraction_99"] == 0.0 and after["arrived_fraction_95"] == 0.0


def test_robots_outside_an_enclosed_goal_do_not_arrive_at_it() -> None:
    # enclosed-goal without bodies, seed 1: the middle goal component lies inside a ring of
    # walls; before this rule 40 % of the robots waited outside the ring, inside its 99 %
    # ellipse, and the run ended in "success" at step 467 (the law of that time)
    from adoc_cvx.api import run_config
    from adoc_cvx.config import config_to_dict, load_config

    data = config_to_dict(load_config("enclosed-goal"))
    data["robots"]["radius"] = 0.0
    data["seed"] = 1
    data["output"]["figures"] = False
    run = run_config(load_config(data)).sim
    metrics = run.metrics
    assert not metrics["success"]
    assert metrics["fraction_per_component"][1] == 0.0  # nobody is inside the ring
    # robots inside the middle component's 99 % ellipse but outside the ring (where 40 % of
    # that run's robots once waited) arrive without the map and not with it
    from adoc_cvx.world import ChangingWorld

    cfg = load_config(data)
    grid = ChangingWorld(
        cfg.obstacles.truth, cfg.obstacles.events, cfg.region, cfg.mapping.resolution
    ).grid
    m2 = cfg.success.mahalanobis2
    xs, ys = grid.cell_centers()
    centres = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    maha = cfg.goal.mahalanobis_squared(centres)
    others = np.delete(maha, 1, axis=1).min(axis=1) > m2
    ring = goal_regions(cfg.goal, grid, mahalanobis2=m2)[1]
    outside = centres[(maha[:, 1] <= m2) & others & ~grid.occupied.ravel() & ~ring]
    inside = centres[(maha[:, 1] <= m2) & others & ring]
    assert outside.shape[0] > 50 and inside.shape[0] > 10
    assert success_rule(outside, cfg.goal).arrived_fraction == 1.0  # the rule without the map
    assert success_rule(outside, cfg.goal, obstacles=grid).arrived_fraction == 0.0
    assert success_rule(inside, cfg.goal, obstacles=grid).arrived_fraction == 1.0


def test_of_the_built_in_scenarios_only_enclosed_goal_has_a_wall_across_a_goal_ellipse() -> None:
    # where every free cell of every (grown) goal ellipse is in its region, on every true
    # map of the run, the rule with the map equals the rule without it; this is why the
    # efficiency suite's other scenarios kept their results when the rule came in
    from scipy import ndimage

    from adoc_cvx.config import builtin_scenarios, load_config
    from adoc_cvx.world import ChangingWorld

    cut = {}
    for name in builtin_scenarios():
        cfg = load_config(name)
        world = ChangingWorld(
            cfg.obstacles.truth, cfg.obstacles.events, cfg.region, cfg.mapping.resolution
        )
        grids = [world.grid]
        for step in sorted(set(world.event_steps)):
            if world.advance(step) is not None:
                grids.append(world.grid)
        m2 = cfg.success.mahalanobis2
        lost = 0
        for grid in grids:
            regions = goal_regions(cfg.goal, grid, mahalanobis2=m2)
            xs, ys = grid.cell_centers()
            centres = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
            maha = cfg.goal.mahalanobis_squared(centres)
            for comp in range(cfg.goal.n_components):
                ellipse = (maha[:, comp] <= m2).reshape(grid.shape)
                grown = ndimage.binary_dilation(ellipse, structure=np.ones((3, 3)))
                lost += int(((grown & ~grid.occupied).ravel() & ~regions[comp]).sum())
        cut[name] = lost
    assert cut.pop("enclosed-goal") > 100  # the ring's outside, inside the middle ellipse
    assert cut == dict.fromkeys(cut, 0)


def test_the_planner_restarts_a_swarm_that_waits_behind_a_wall_of_its_map(monkeypatch) -> None:
    # the plan rests at phi_f and the robots wait inside the goal's ellipse, but on the far
    # side of a wall of m_k: with the map they have not arrived, so the plan restarts
    from types import SimpleNamespace

    import adoc_cvx.planning.feedback as feedback
    from adoc_cvx.planning import SuccessParams, SwarmFeedback

    goal = one_goal()
    starts = []

    class RestingPlanner:
        finished = True
        current = None

        def restart(self, start):
            starts.append(start)

        def replan_due(self, obstacle_map, map_update):
            return False

        def next_target(self, obstacle_map, map_update, measured=None):
            return goal

    monkeypatch.setattr(feedback, "restart_start", lambda *args: "from the robots")
    far = np.column_stack([np.full(40, 7.0), np.linspace(4.0, 6.0, 40)])
    no_sensing = SimpleNamespace(sensed_occupied=None)
    for grid, restarts in ((walled_grid(), 0), (walled_grid((6.0, 6.4, 0.0, 10.0)), 1)):
        loop = SwarmFeedback(
            RestingPlanner(),
            None,
            goal,
            SuccessParams(),
            feedback="planned",
            tolerance=0.5,
            restart_after_steps=50,
        )
        assert loop.next_target(60, far, grid, no_sensing) is goal
        assert loop.restarts == restarts
    assert starts == ["from the robots"]
