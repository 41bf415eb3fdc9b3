"""End-to-end tests of the simulator loop (adoc_cvx.sim) on small scenarios.

Scenarios are dicts passed to ``load_config``: a 6 x 4 km region, a 0.1 km map grid, 30
robots and the ``emd`` transport solver, so that each run takes a fraction of a second.
"""

from __future__ import annotations

import numpy as np
import pytest
from _scenarios import diag_cov, free_scenario, interrupt_at_call

from adoc_cvx.api import simulate
from adoc_cvx.config import config_to_dict, load_config, with_overrides
from adoc_cvx.exceptions import SolverError
from adoc_cvx.methods import method_names
from adoc_cvx.ot import GMM
from adoc_cvx.planning import ADOCPlanner, check_success, estimate_component_weights
from adoc_cvx.sim import sample_initial_positions
from adoc_cvx.world import OccupancyGrid

#: Metrics that measure wall time and so differ between two identical runs.
TIMING_KEYS = {"solution_time_s", "timings_s", "planning_time_by_part_s"}


def _cov(v: float) -> list:
    return diag_cov(v)


def scenario(**top: object) -> dict:
    return free_scenario("sim-test", **top)


def _success_rule(config, positions):
    return check_success(positions, config.goal, config.success)


@pytest.fixture(scope="module")
def free_config():
    return load_config(scenario())


@pytest.fixture(scope="module")
def free_run(free_config):
    steps = []
    result = simulate(free_config, progress=steps.append)
    return result, steps


def test_obstacle_free_adoc_run_succeeds(free_config, free_run) -> None:
    result, _ = free_run
    m = result.metrics
    assert result.status == "success" and result.success and m["success"] is True
    assert m["status"] == "success" and m["method"] == "adoc"
    assert 0 < m["steps"] < free_config.time.max_steps
    assert result.positions.shape == (m["steps"] + 1, 30, 2)
    assert m["obstacle_collisions"] == 0
    assert m["replans"] == len(result.replan_records) >= 1
    # the swarm crossed the region: its centroid moved most of the 3 km to the goal mean
    # (success is declared on first entry into the goal's 99 % ellipse, 1.66 km wide)
    start, end = result.positions[0].mean(axis=0), result.positions[-1].mean(axis=0)
    goal = free_config.goal.means[0]
    # (the robots are inside that ellipse, radius sqrt(9.2103 * 0.3) = 1.66 km, so is their
    # centroid; measured 1.21 km with the transport law and its separation steering, 0.9 km
    # with the APF: success comes while the plan is still moving)
    ellipse_radius = np.sqrt(free_config.success.mahalanobis2 * 0.3)
    assert np.linalg.norm(start - goal) > 2.5
    assert np.linalg.norm(end - goal) < ellipse_radius
    # the last planned PDF sits on the goal
    assert result.planned_pdfs and result.planned_pdfs[-1][0] == m["steps"]


def test_on_steps_done_sees_the_final_result_before_its_metrics(free_config, free_run) -> None:
    """``on_steps_done`` is called once, after the last step, with everything of the
    result but the metrics (empty then); the run itself is unchanged by it, and
    ``initial_grids`` are the truth and prior the run used."""
    from dataclasses import fields

    from adoc_cvx.sim import initial_grids

    seen = []
    result = simulate(free_config, on_steps_done=seen.append)
    assert len(seen) == 1 and seen[0].metrics == {}
    assert np.array_equal(result.positions, free_run[0].positions)
    for key in ("steps", "mean_distance_km", "mean_energy_j_per_kg", "oracle_distance_km"):
        assert result.metrics[key] == free_run[0].metrics[key]
    for f in fields(result):
        if f.name != "metrics":
            a, b = getattr(seen[0], f.name), getattr(result, f.name)
            assert a is b, f.name
    truth, prior = initial_grids(free_config)
    assert np.array_equal(truth.occupied, result.truth.occupied)
    assert np.array_equal(prior.occupied, result.prior.occupied)


def test_success_rule_consistent_with_metrics(free_config, free_run) -> None:
    result, _ = free_run
    m = result.metrics
    final = _success_rule(free_config, result.positions[-1])
    assert final.success is True
    assert m["arrived_fraction"] == pytest.approx(final.arrived_fraction)
    assert m["fraction_per_component"] == pytest.approx(final.fraction_per_component.tolist())
    # the loop stops at the FIRST successful step: the frame before was not a success
    assert _success_rule(free_config, result.positions[-2]).success is False
    # the recorded arrival series ends at the final step with the same fraction
    assert result.series_steps[-1] == m["steps"]
    assert result.arrived_series[-1] == pytest.approx(final.arrived_fraction)


def test_progress_callback_once_per_step_with_increasing_steps(free_config, free_run) -> None:
    result, infos = free_run
    steps = [info.step for info in infos]
    assert steps == list(range(1, result.metrics["steps"] + 1))
    assert all(info.max_steps == free_config.time.max_steps for info in infos)
    replans = [info.replans for info in infos]
    assert replans == sorted(replans) and replans[-1] == result.metrics["replans"]
    elapsed = [info.elapsed_s for info in infos]
    assert elapsed == sorted(elapsed) and all(info.step_time_s >= 0 for info in infos)
    assert infos[-1].arrived_fraction == pytest.approx(result.metrics["arrived_fraction"])


def test_table_one_consistency_at_full_speed(free_config) -> None:
    """Point robots (``robots.radius = 0``: the safety layer slows nobody for a neighbour):
    every move covers speed * dt = 0.05 km, so D(0) = 0.05 x mean moving steps and the
    distance and energy step counts of Table I agree (metrics decision 2)."""
    data = config_to_dict(free_config)
    data["robots"]["radius"] = 0.0
    result = simulate(load_config(data))
    m = result.metrics
    lengths = np.linalg.norm(np.diff(result.positions, axis=0), axis=2)  # (T, N)
    moving = lengths > 1e-12
    full = free_config.robots.speed * free_config.time.dt
    np.testing.assert_allclose(lengths[moving], full, rtol=1e-9)
    mean_moving_steps = moving.sum(axis=0).mean()
    assert m["mean_distance_km"] == pytest.approx(full * mean_moving_steps, rel=1e-9)
    assert m["moving_steps_from_distance"] == pytest.approx(mean_moving_steps, rel=1e-9)
    assert m["moving_steps_from_energy"] == pytest.approx(mean_moving_steps, rel=1e-9)
    assert m["mean_energy_j_per_kg"] == pytest.approx(
        0.5 * (1000 / 3600) ** 2 * free_config.robots.speed**2 * mean_moving_steps, rel=1e-9
    )


def test_same_seed_same_run_different_seed_different_run(free_config, free_run) -> None:
    first, _ = free_run
    again = simulate(free_config)
    np.testing.assert_array_equal(again.positions, first.positions)
    same = {k: v for k, v in first.metrics.items() if k not in TIMING_KEYS}
    assert {k: v for k, v in again.metrics.items() if k not in TIMING_KEYS} == same
    np.testing.assert_array_equal(again.wg_distance_series, first.wg_distance_series)
    other = simulate(with_overrides(free_config, seed=1))
    assert not np.allclose(other.positions[0], first.positions[0])


def test_run_stops_at_max_steps_without_success(free_config) -> None:
    config = load_config(scenario(time={"dt": 0.01, "max_steps": 5}))
    result = simulate(config)
    assert result.status == "max_steps" and not result.success
    assert result.metrics["steps"] == 5 and result.metrics["success"] is False
    assert "max_steps = 5" in result.message
    assert _success_rule(config, result.positions[-1]).success is False


def test_measured_feedback_runs_to_success() -> None:
    config = load_config(
        scenario(
            time={"dt": 0.01, "max_steps": 300},
            planner={**scenario()["planner"], "feedback": "measured"},
        )
    )
    result = simulate(config)
    assert config.planner.feedback == "measured"
    assert result.status == "success", result.message
    assert result.metrics["obstacle_collisions"] == 0 and result.metrics["replans"] >= 1


def _enclosing_box() -> list[dict]:
    """Four walls around the goal mean (4.5, 2): an inner free box 3.9..5.1 x 1.4..2.6."""
    return [
        {"rect": [3.6, 1.1, 5.4, 1.4]},
        {"rect": [3.6, 2.6, 5.4, 2.9]},
        {"rect": [3.6, 1.1, 3.9, 2.9]},
        {"rect": [5.1, 1.1, 5.4, 2.9]},
    ]


def test_enclosed_goal_is_reported_unreachable_at_once() -> None:
    box = _enclosing_box()
    config = load_config(
        scenario(
            obstacles={"truth": box, "prior": box},
            goal={"weights": [1.0], "means": [[4.5, 2.0]], "covariances": [_cov(0.05)]},
            # sensed whole at step 0: a never-sensed prior box would be explored first
            sensor={"radius": 8.0, "occlusion": False},
        )
    )
    result = simulate(config)
    assert result.status == "unreachable" and not result.success
    assert "enclosed by sensed obstacles" in result.message
    assert result.metrics["status"] == "unreachable" and result.metrics["success"] is False
    assert "goal component" in result.message and "reached" in result.message
    assert result.metrics["steps"] <= 1  # found during planning, not at max_steps = 200
    assert result.positions.shape[0] == result.metrics["steps"] + 1


def test_keyboard_interrupt_inside_the_loop_keeps_what_was_recorded(
    free_config, monkeypatch
) -> None:
    interrupt_at_call(monkeypatch, 8)
    result = simulate(free_config)
    assert result.status == "interrupted" and result.metrics["status"] == "interrupted"
    assert result.metrics["success"] is False
    assert result.metrics["steps"] == 7 and result.positions.shape == (8, 30, 2)
    assert "step 7" in result.message


def test_solver_failure_ends_the_run_with_status(free_config, monkeypatch) -> None:
    original = ADOCPlanner.next_target
    calls = {"n": 0}

    def next_target(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 4:
            raise SolverError("LP infeasible", status="infeasible", solver="emd")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(ADOCPlanner, "next_target", next_target)
    result = simulate(free_config)
    assert result.status == "solver_failed" and result.metrics["success"] is False
    assert "LP infeasible" in result.message and result.metrics["steps"] == 3


@pytest.fixture(scope="module")
def small_run():
    config = with_overrides(load_config("small"), solver="emd")
    return config, simulate(config)


def test_adoc_on_small_scenario_never_collides_with_the_true_map(small_run) -> None:
    config, result = small_run
    assert result.status == "success", result.message
    assert result.metrics["obstacle_collisions"] == 0
    assert result.metrics["robots_collided"] == 0
    # an independent check against the rasterised true map
    truth = result.truth
    assert not truth.is_occupied(result.positions[1:].reshape(-1, 2)).any()
    # the round obstacle is not in the prior: the map learned it, and ADOC replanned
    assert result.prior.occupied.sum() < truth.occupied.sum()
    final_map = result.map_snapshots[-1][1]
    assert final_map.is_occupied(np.array([[5.6, 3.0]]))[0]
    assert result.metrics["replans"] >= 2
    # no robot ever exceeds the speed rule
    lengths = np.linalg.norm(np.diff(result.positions, axis=0), axis=2)
    assert lengths.max() <= config.robots.speed * config.time.dt * (1 + 1e-9)


def test_sample_initial_positions_avoid_true_obstacles() -> None:
    occupied = np.zeros((40, 60), dtype=bool)
    occupied[15:25, 10:20] = True  # a block over [1, 2] x [1.5, 2.5] km
    truth = OccupancyGrid(occupied, 0.1)
    initial = GMM([1.0], [[1.5, 2.0]], [np.eye(2) * 0.3])
    a = sample_initial_positions(initial, 500, truth, np.random.default_rng(3))
    b = sample_initial_positions(initial, 500, truth, np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    assert a.shape == (500, 2) and not truth.is_occupied(a).any()
    # region's [0, 6] x [0, 4]: out-of-region samples were redrawn too
    assert (a >= 0).all() and (a[:, 0] <= 6).all() and (a[:, 1] <= 4).all()


def test_estimate_component_weights_assigns_goal_ellipses_then_cells() -> None:
    goal = GMM([0.5, 0.5], [[4.5, 1.5], [4.5, 3.5]], [np.eye(2) * 0.05] * 2)
    positions = np.array(
        [
            [4.5, 1.5],  # goal 0
            [4.6, 3.4],  # goal 1
            [0.2, 0.3],  # cell (row 0, col 0)
            [2.7, 3.1],  # cell (row 3, col 2)
        ]
    )
    k, shape = 24, (4, 6)
    weights = estimate_component_weights(
        positions, np.zeros((k + 2, 2)), 1.0, goal, n_collocation=k, grid_shape=shape
    )
    expected = np.zeros(k + 2)
    expected[[k, k + 1, 0, 3 * 6 + 2]] = 0.25
    np.testing.assert_array_equal(weights, expected)


def test_registered_methods_are_the_four_of_the_paper() -> None:
    assert method_names() == ["adoc", "pdf-apf", "sapf", "spp"]
