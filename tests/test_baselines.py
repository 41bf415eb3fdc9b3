"""End-to-end tests of the baselines (issue 6) at small N, and of ``compare``.

Geometry: a 6 x 4 km region, 30 robots from N((1.5, 2), 0.2 I) to N((4.5, 2), 0.3 I), a
0.1 km map grid, the ``emd`` solver; the walls, where present, are in the prior AND the
true map (known to every method from the start).
"""

from __future__ import annotations

import csv
import itertools

import numpy as np
import pytest
from _scenarios import diag_cov, free_scenario

from adoc_cvx import api
from adoc_cvx.api import compare, simulate
from adoc_cvx.config import load_config
from adoc_cvx.io import REQUIRED_METRICS
from adoc_cvx.methods import SAPFMethod, SPPMethod
from adoc_cvx.ot import GMM
from adoc_cvx.planning import check_success
from adoc_cvx.sim import sample_initial_positions
from adoc_cvx.world import rasterize

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
ALL_METHODS = ("adoc", "pdf-apf", "sapf", "spp")


def _cov(v: float) -> list:
    return diag_cov(v)


def scenario(**top: object) -> dict:
    return free_scenario("baseline-test", **top)


def _rule(config, positions):
    return check_success(positions, config.goal, config.success)


@pytest.fixture(scope="module")
def free_config():
    return load_config(scenario())


@pytest.fixture(scope="module")
def comparison(free_config):
    return compare(free_config, methods=ALL_METHODS)


@pytest.mark.parametrize("method", ALL_METHODS)
def test_each_method_reaches_the_goal_on_an_obstacle_free_map(
    comparison, free_config, method
) -> None:
    result = comparison.runs[method]
    m = result.metrics
    assert _rule(free_config, result.positions[0]).success is False  # nothing to do at t = 0
    goal = free_config.goal.means[0]
    start = np.linalg.norm(result.positions[0].mean(axis=0) - goal)
    end = np.linalg.norm(result.positions[-1].mean(axis=0) - goal)
    assert m["obstacle_collisions"] == 0
    if method == "pdf-apf":
        # the paper's APF toward phi_f (law ``apf``): (53) pulls only where the goal's density
        # reaches, so the swarm's tail lags (Table I: PDF-APF fails); measured 63 % arrived
        # after the 200 steps, the centroid 1.24 km from the goal
        assert result.status == "max_steps"
        assert start - end > 1.2 and 0.3 < m["arrived_fraction"] < 0.95
        return
    assert result.status == "success", f"{method}: {result.message}"
    assert m["steps"] < free_config.time.max_steps
    # the centroid closed more than half of its ~3 km gap and ended inside the goal's 99 %
    # ellipse (radius 1.66 km): success is declared on the swarm's first entry into it, so it
    # need not sit on the goal yet (ADOC, tracking its still-moving plan: 1.21 km from it)
    radius = np.sqrt(free_config.success.mahalanobis2 * 0.3)
    assert start > 2.5 and start - end > 0.5 * start and end < radius
    # toward the goal: more than half the robots ended closer to it than they started
    d0 = np.linalg.norm(result.positions[0] - goal, axis=1)
    d1 = np.linalg.norm(result.positions[-1] - goal, axis=1)
    assert (d1 < d0 - 1.0).mean() > 0.5


def test_all_methods_share_metric_keys_success_rule_and_start(comparison, free_config):
    runs = comparison.runs
    keys = {name: set(r.metrics) for name, r in runs.items()}
    assert all(k == keys["adoc"] for k in keys.values()) and set(REQUIRED_METRICS) <= keys["adoc"]
    first = runs["adoc"].positions[0]
    for name, r in runs.items():
        np.testing.assert_array_equal(r.positions[0], first, err_msg=name)
        check = _rule(free_config, r.positions[-1])
        assert r.metrics["success"] == check.success == (r.status == "success"), name
        assert r.metrics["arrived_fraction"] == pytest.approx(check.arrived_fraction), name
        assert r.metrics["method"] == name
    # the shared start is the simulator's sampling with the scenario's seed
    truth = rasterize((), free_config.region, free_config.mapping.resolution)
    expected = sample_initial_positions(
        free_config.initial, 30, truth, np.random.default_rng(free_config.seed)
    )
    np.testing.assert_array_equal(first, expected)


def test_compare_writes_one_directory_per_method_and_table_one(comparison, tmp_path) -> None:
    out = comparison.save(tmp_path, figures=False)
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [*ALL_METHODS, "table1.csv", "table1.md"]
    )
    for name in ALL_METHODS:
        assert (out / name / "metrics.json").is_file() and (out / name / "config.yaml").is_file()
    md = (out / "table1.md").read_text()
    assert md == comparison.table_markdown and len(md.strip().splitlines()) == 2 + 4
    rows = list(csv.DictReader((out / "table1.csv").open()))
    assert [r["method"] for r in rows] == list(ALL_METHODS)
    for row in rows:
        m = comparison.runs[row["method"]].metrics
        assert int(row["steps"]) == m["steps"]
        assert float(row["mean_distance_km"]) == pytest.approx(m["mean_distance_km"])
        assert row["success"] == str(m["success"])


def test_compare_writes_fig3(comparison, tmp_path, monkeypatch) -> None:
    drawn = []

    # tested in test_results; slow to render
    def per_run_figures(result, pending, out, *, animation):
        drawn.append(result.method)
        return set()

    monkeypatch.setattr(api, "_write_figures", per_run_figures)
    out = comparison.save(tmp_path, figures=True)
    assert (out / "fig3_trajectories.png").read_bytes()[:8] == PNG_SIGNATURE
    assert drawn == list(ALL_METHODS)


def test_sapf_assignment_is_an_optimal_permutation_shared_with_spp(free_config) -> None:
    n = 7
    grid = rasterize((), free_config.region, free_config.mapping.resolution)
    starts = sample_initial_positions(free_config.initial, n, grid, np.random.default_rng(1))
    sapf = SAPFMethod(free_config, rng=np.random.default_rng(11))
    sapf.reset(starts, grid)
    goal = free_config.goal  # stratified: every component's share exact; no obstacle to redraw
    samples = goal.sample_components(goal.stratified_labels(n), np.random.default_rng(11))
    # a permutation of the sampled goal positions
    order = np.lexsort(sapf.goal_points.T)
    np.testing.assert_array_equal(sapf.goal_points[order], samples[np.lexsort(samples.T)])
    # with the least total Euclidean distance (brute force over the 5040 permutations)
    cost = np.linalg.norm(starts - sapf.goal_points, axis=1).sum()
    best = min(
        np.linalg.norm(starts - samples[list(p)], axis=1).sum()
        for p in itertools.permutations(range(n))
    )
    assert cost == pytest.approx(best, rel=1e-12)
    spp = SPPMethod(free_config, rng=np.random.default_rng(11))
    spp.reset(starts, grid)
    np.testing.assert_array_equal(spp.paths.goal_points, sapf.goal_points)


def _gap_scenario(gap: tuple[float, float], start_y: float, goal_y: float, **top) -> dict:
    wall = [{"rect": [2.8, 0.0, 3.2, gap[0]]}, {"rect": [2.8, gap[1], 3.2, 4.0]}]
    return scenario(
        obstacles={"truth": wall, "prior": wall},
        initial={"weights": [1.0], "means": [[1.2, start_y]], "covariances": [_cov(0.1)]},
        goal={"weights": [1.0], "means": [[4.8, goal_y]], "covariances": [_cov(0.15)]},
        time={"dt": 0.01, "max_steps": 300},
        planner={**scenario()["planner"], "method": "spp"},
        **top,
    )


def _crossings_y(positions: np.ndarray, x: float) -> np.ndarray:
    """y of every robot-step that crosses the vertical line at ``x`` (either way)."""
    before, after = positions[:-1], positions[1:]
    cross = (before[..., 0] < x) != (after[..., 0] < x)
    return np.concatenate([before[..., 1][cross], after[..., 1][cross]])


def test_spp_passes_a_known_wall_through_its_gap() -> None:
    config = load_config(_gap_scenario((1.5, 2.5), 2.0, 2.0))
    result = simulate(config)
    assert result.status == "success", result.message
    assert result.metrics["obstacle_collisions"] == 0
    # some robots start beside the gap (initial std 0.32 km): they are funnelled through it
    assert (np.abs(result.positions[0][:, 1] - 2.0) > 0.5).sum() >= 2
    crossed = (result.positions[0][:, 0] < 2.8) & (result.positions[-1][:, 0] > 3.2)
    assert crossed.mean() >= 0.95
    ys = _crossings_y(result.positions, 2.8)
    assert ys.size and (ys > 1.5).all() and (ys < 2.5).all()
    ys = _crossings_y(result.positions, 3.2)
    assert (ys > 1.5).all() and (ys < 2.5).all()


def test_spp_turns_around_a_wall_corner_to_an_off_axis_gap() -> None:
    config = load_config(_gap_scenario((2.6, 3.6), 1.5, 1.5))
    result = simulate(config)
    assert result.metrics["obstacle_collisions"] == 0
    assert result.status == "success", result.message


def test_pdf_apf_target_is_the_final_goal(free_config) -> None:
    """PDF-APF's target is phi_f from the first step, so the controller treats it as final
    (decision 10d of control.py), as it does for ADOC once the plan has reached phi_f."""
    from adoc_cvx.methods import PDFAPFMethod

    target = PDFAPFMethod(free_config).target(0, None, None, None)
    assert target.final and target.pdf is free_config.goal and target.points is None


def test_baseline_goal_samples_hold_every_weight_exactly_after_redraws() -> None:
    from adoc_cvx.methods.baselines import _sample_free
    from adoc_cvx.world import Rect, Region

    region = Region(30.0, 10.0)
    goal = GMM(
        [0.3, 0.45, 0.25],
        [[5.0, 5.0], [15.0, 5.0], [25.0, 5.0]],
        np.tile(0.5 * np.eye(2), (3, 1, 1)),
    )
    # a wall through the middle of the second component forces re-draws there
    grid = rasterize([Rect(14.5, 0.0, 15.5, 10.0)], region, 0.1)
    for n in (7, 100, 501):
        pts = _sample_free(goal, n, grid, np.random.default_rng(n))
        assert not grid.is_occupied(pts).any()
        nearest = np.argmin(np.abs(pts[:, None, 0] - goal.means[None, :, 0]), axis=1)
        counts = np.bincount(nearest, minlength=3)
        np.testing.assert_array_equal(counts, np.bincount(goal.stratified_labels(n), minlength=3))
        assert np.all(np.abs(counts / n - goal.weights) <= 1.0 / n)
