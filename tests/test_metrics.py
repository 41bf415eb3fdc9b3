"""Tests for adoc_cvx.metrics: closed forms of (63)-(64), Table I consistency, the success
rule on planted swarms, collisions and separations against brute force."""

from __future__ import annotations

import numpy as np
import pytest

from adoc_cvx.ot import GMM
from adoc_cvx.planning import success_rule
from adoc_cvx.sim import planned_distance_km
from adoc_cvx.sim.metrics import (
    CHI2_2DOF_95,
    ETA_KMH_TO_MS_SQUARED,
    compute_metrics,
    mean_distance_km,
    mean_energy_j_per_kg,
    min_separation_km,
    obstacle_collisions,
    separation_violations,
    step_equivalents,
    summarize,
    swept_collisions,
)
from adoc_cvx.world import OccupancyGrid

FULL_STEP_ENERGY = 0.5 * (1000 / 3600) ** 2 * 25.0  # J/kg added by one 5 km/h step


def constant_speed_trajectory(
    n_robots: int, moving_steps: np.ndarray, total_steps: int, *, speed=5.0, dt=0.01, seed=0
) -> np.ndarray:
    """Robot i moves at ``speed`` for its first moving_steps[i] steps, then waits."""
    rng = np.random.default_rng(seed)
    heading = rng.uniform(0, 2 * np.pi, n_robots)
    direction = np.column_stack([np.cos(heading), np.sin(heading)])
    t = np.arange(total_steps + 1)[:, None]
    travelled = np.minimum(t, moving_steps[None, :]) * speed * dt  # (T+1, N) km
    start = rng.uniform(0, 5, size=(n_robots, 2))
    return start[None] + travelled[..., None] * direction[None]


def test_eta_and_full_step_energy() -> None:
    assert ETA_KMH_TO_MS_SQUARED == pytest.approx(1 / 12.96)
    assert FULL_STEP_ENERGY == pytest.approx(0.964506, rel=1e-6)


def test_straight_constant_speed_closed_forms() -> None:
    moving = np.array([0, 10, 25, 40])
    traj = constant_speed_trajectory(4, moving, 40)
    assert mean_distance_km(traj) == pytest.approx(moving.mean() * 0.05, rel=1e-12)
    assert mean_energy_j_per_kg(traj, 0.01) == pytest.approx(
        moving.mean() * FULL_STEP_ENERGY, rel=1e-12
    )
    # half the speed: distance halves, energy quarters
    slow = constant_speed_trajectory(4, moving, 40, speed=2.5)
    assert mean_distance_km(slow) == pytest.approx(0.5 * mean_distance_km(traj))
    assert mean_energy_j_per_kg(slow, 0.01) == pytest.approx(
        0.25 * mean_energy_j_per_kg(traj, 0.01)
    )
    from_d, from_e = step_equivalents(mean_distance_km(traj), mean_energy_j_per_kg(traj, 0.01))
    assert from_d == pytest.approx(moving.mean()) and from_e == pytest.approx(moving.mean())


def test_table_i_pdf_apf_row_is_1999_full_speed_steps() -> None:
    traj = constant_speed_trajectory(3, np.full(3, 1999), 2000)
    assert mean_distance_km(traj) == pytest.approx(99.95, rel=1e-12)
    assert mean_energy_j_per_kg(traj, 0.01) == pytest.approx(1928.0478, abs=5e-4)


@pytest.mark.parametrize(
    ("row", "distance", "energy", "steps", "verdict"),
    [
        ("ADOC", 28.5623, 545.1525, 701, "slower"),
        ("PDF-APF", 99.95, 1928.0478, 2000, "constant"),
        ("SAPF", 100.8671, 3747.0543, 2000, "faster"),
        ("SPP", 41.9044, 808.1635, 1414, "constant"),
    ],
)
def test_table_i_consistency_with_constant_speed(row, distance, energy, steps, verdict) -> None:
    from_d, from_e = step_equivalents(distance, energy)
    gap = from_d - from_e
    assert from_d <= steps or verdict == "faster"
    if verdict == "constant":
        assert abs(gap) < 0.25  # the two counts agree: every moving step at 5 km/h
    elif verdict == "slower":
        assert gap == pytest.approx(6.03, abs=0.01)  # 571.25 vs 565.22: some slow steps
    else:
        assert from_d > steps  # more distance than T full-speed steps can cover
        rms_speed = 5.0 * np.sqrt(from_e / steps)
        assert rms_speed == pytest.approx(6.97, abs=0.01)


def test_energy_of_uneven_speeds_exceeds_constant_speed_of_same_distance() -> None:
    # Cauchy-Schwarz: for the same distance, varying speeds cost more energy
    traj = np.zeros((3, 1, 2))
    traj[1, 0] = [0.02, 0.0]
    traj[2, 0] = [0.10, 0.0]  # steps of 0.02 and 0.08 km
    even = np.zeros((3, 1, 2))
    even[1, 0] = [0.05, 0.0]
    even[2, 0] = [0.10, 0.0]
    assert mean_distance_km(traj) == pytest.approx(mean_distance_km(even))
    assert mean_energy_j_per_kg(traj, 0.01) > mean_energy_j_per_kg(even, 0.01)
    ref = 0.5 * ETA_KMH_TO_MS_SQUARED * (2.0**2 + 8.0**2)
    assert mean_energy_j_per_kg(traj, 0.01) == pytest.approx(ref)


def three_component_goal() -> GMM:
    return GMM(
        [0.5, 0.3, 0.2],
        [[4.0, 4.0], [10.0, 4.0], [7.0, 10.0]],
        [0.5 * np.eye(2), [[0.6, 0.2], [0.2, 0.4]], 0.3 * np.eye(2)],
    )


def test_samples_from_the_goal_succeed() -> None:
    goal = three_component_goal()
    for seed in range(5):
        check = success_rule(goal.sample(2000, seed), goal)
        assert check.success, check
        assert check.status == "success"
        assert check.arrived_fraction > 0.97
        np.testing.assert_allclose(check.fraction_per_component, goal.weights, atol=0.05)
        success, arrived = check  # unpacks as (success, arrived_fraction)
        assert success and arrived == check.arrived_fraction


def test_shares_within_0_02_need_stratified_samples_at_n_500() -> None:
    # i.i.d. component labels put a share sqrt(w (1 - w) / N) ~ 0.02 off its weight, so the
    # default 0.02 tolerance fails them often; the baselines' stratified goal samples hold
    # every share to rounding and pass (docs/decisions.md, "success needs 98 % arrived ...")
    goal = three_component_goal()
    iid = [success_rule(goal.sample(500, seed), goal).success for seed in range(40)]
    labels = goal.stratified_labels(500)
    strat = [success_rule(goal.sample_components(labels, s), goal).success for s in range(40)]
    assert np.mean(iid) < 0.7
    assert np.mean(strat) >= 0.95


def test_the_95_percent_ellipse_makes_exact_goal_samples_borderline() -> None:
    goal = three_component_goal()
    fractions = [
        success_rule(goal.sample(2000, seed), goal, mahalanobis2=CHI2_2DOF_95).arrived_fraction
        for seed in range(10)
    ]
    assert np.mean(fractions) == pytest.approx(0.95, abs=0.01)


def test_all_robots_in_one_component_fail_the_weight_check() -> None:
    goal = three_component_goal()
    one = GMM([1.0], goal.means[:1], goal.covariances[:1]).sample(1000, 1)
    check = success_rule(one, goal)
    assert not check.success
    assert check.status == "weights_mismatch"
    assert check.arrived_fraction > 0.97
    assert check.fraction_per_component[1] == 0.0
    assert check.weight_error == pytest.approx(check.fraction_per_component[0] - 0.5)


def test_robots_far_away_have_not_arrived() -> None:
    goal = three_component_goal()
    far = goal.sample(1000, 2)
    far[:100] += 30.0  # 10 % moved far away
    check = success_rule(far, goal)
    assert check.status == "too_few_arrived"
    assert check.arrived_fraction == pytest.approx(0.9, abs=0.02)
    assert check.fraction_per_component.sum() == pytest.approx(check.arrived_fraction)


def test_robot_in_two_ellipses_goes_to_the_nearer_component() -> None:
    goal = GMM([0.5, 0.5], [[0.0, 0.0], [1.0, 0.0]], [np.eye(2), np.eye(2)])
    positions = np.array([[0.2, 0.0], [0.9, 0.0], [0.4, 0.0], [0.6, 0.0]])
    check = success_rule(positions, goal)
    np.testing.assert_allclose(check.fraction_per_component, [0.5, 0.5])
    check = success_rule(positions[[0, 2, 3]], goal)
    np.testing.assert_allclose(check.fraction_per_component, [2 / 3, 1 / 3])


def test_success_rule_validation() -> None:
    goal = three_component_goal()
    with pytest.raises(ValueError, match="fraction must lie in"):
        success_rule(np.zeros((3, 2)), goal, fraction=1.5)
    with pytest.raises(ValueError, match=r"positions must have shape \(N, 2\)"):
        success_rule(np.zeros((3, 3)), goal)
    with pytest.raises(ValueError, match="weight_tolerance"):
        success_rule(np.zeros((3, 2)), goal, weight_tolerance=-0.1)


def test_obstacle_collisions_count_robot_steps_against_the_truth() -> None:
    occupied = np.zeros((20, 20), bool)
    occupied[5:10, 5:10] = True  # [0.25, 0.5) x [0.25, 0.5) km
    truth = OccupancyGrid(occupied, 0.05)
    traj = np.full((6, 3, 2), 0.9)
    traj[0, 0] = [0.3, 0.3]  # in the obstacle at t = 0: not counted
    traj[2:5, 0] = [0.3, 0.3]  # three robot-steps in the obstacle
    traj[3, 1] = [1.2, 0.5]  # one step outside the region
    assert obstacle_collisions(traj, truth) == 4
    np.testing.assert_array_equal(obstacle_collisions(traj, truth, per_robot=True), [3, 1, 0])


def test_swept_collisions_catch_a_cut_corner_the_step_ends_miss() -> None:
    occupied = np.zeros((10, 10), bool)
    occupied[0, 1] = True  # x in [0.1, 0.2), y in [0, 0.1)
    truth = OccupancyGrid(occupied, 0.1)
    # a diagonal step from cell (0, 0) to cell (1, 1), through the corner of cell (0, 1)
    traj = np.array([[[0.08, 0.02], [0.5, 0.5]], [[0.14, 0.12], [0.55, 0.5]]])
    assert obstacle_collisions(traj, truth) == 0
    assert swept_collisions(traj, truth) == 1
    np.testing.assert_array_equal(swept_collisions(traj, truth, per_robot=True), [1, 0])
    # with a spacing longer than the step only the end points are looked up: missed
    assert swept_collisions(traj, truth, spacing=0.2) == 0


def test_swept_collisions_catch_a_long_jump_through_a_thin_wall() -> None:
    occupied = np.zeros((10, 40), bool)
    occupied[:, 20] = True  # a wall one cell thick at x in [1.0, 1.05)
    truth = OccupancyGrid(occupied, 0.05)
    rng = np.random.default_rng(1)
    traj = np.cumsum(rng.uniform(-0.01, 0.01, size=(6, 50, 2)), axis=0) + [0.4, 0.25]
    traj[3:, 7] = [1.6, 0.25]  # robot 7 jumps 1.2 km across the wall between t = 2 and 3
    assert obstacle_collisions(traj, truth) == 0
    np.testing.assert_array_equal(
        np.flatnonzero(swept_collisions(traj, truth, per_robot=True)), [7]
    )


def test_swept_collisions_contain_the_end_point_collisions() -> None:
    occupied = np.zeros((20, 20), bool)
    occupied[5:10, 5:10] = True
    truth = OccupancyGrid(occupied, 0.05)
    rng = np.random.default_rng(2)
    traj = np.cumsum(rng.normal(0.0, 0.04, size=(30, 40, 2)), axis=0) + 0.5
    ends = obstacle_collisions(traj, truth, per_robot=True)
    swept = swept_collisions(traj, truth, per_robot=True)
    assert ends.sum() > 0 and np.all(swept >= ends) and swept.sum() > ends.sum()
    with pytest.raises(ValueError, match="spacing"):
        swept_collisions(traj, truth, spacing=0.0)


def test_separation_violations_on_hand_made_frames() -> None:
    traj = np.array(
        [
            [[0.0, 0.0], [0.0, 0.0], [5.0, 5.0], [9.0, 9.0]],  # t = 0: not counted
            [[0.0, 0.0], [0.15, 0.0], [5.0, 5.0], [9.0, 9.0]],  # 0-1 closer than 0.2
            [[0.0, 0.0], [0.2, 0.0], [5.0, 5.0], [9.0, 9.0]],  # exactly 0.2: no violation
            [[0.0, 0.0], [0.19, 0.0], [0.38, 0.0], [9.0, 9.0]],  # a chain 0-1-2
        ]
    )
    assert separation_violations(traj, 0.1) == 2 + 0 + 3
    np.testing.assert_array_equal(separation_violations(traj, 0.1, per_robot=True), [2, 2, 1, 0])
    assert separation_violations(traj, 0.001) == 0
    assert separation_violations(traj[:, :1], 0.1) == 0
    with pytest.raises(ValueError, match="radius"):
        separation_violations(traj, -1.0)


def test_separation_violations_match_brute_force() -> None:
    rng = np.random.default_rng(6)
    traj = rng.uniform(0, 2, size=(8, 60, 2))
    dist = np.linalg.norm(traj[:, :, None, :] - traj[:, None, :, :], axis=3)
    dist[:, np.arange(60), np.arange(60)] = np.inf
    close = (dist < 2 * 0.05).any(axis=2)[1:]  # (T, N), frames 1..T
    assert close.sum() > 0
    assert separation_violations(traj, 0.05) == close.sum()
    np.testing.assert_array_equal(separation_violations(traj, 0.05, per_robot=True), close.sum(0))


def test_planned_distance_of_a_translated_gaussian() -> None:
    start, end = np.array([1.0, 2.0]), np.array([4.0, 6.0])  # 5 km apart
    covs = [np.eye(2), np.diag([2.0, 0.5]), np.eye(2)]  # shape changes cost no distance
    pdfs = [GMM([1.0], [start + (end - start) * k / 7], [covs[k % 3]]) for k in range(8)]  # 7 steps
    assert planned_distance_km(pdfs) == pytest.approx(5.0, rel=1e-12)
    assert planned_distance_km(pdfs[:1]) == 0.0 and planned_distance_km([]) == 0.0
    # a detour: out 3 km and back, 6 km for no net displacement
    there = GMM([1.0], [start + [3.0, 0.0]], [np.eye(2)])
    home = GMM([1.0], [start], [np.eye(2)])
    assert planned_distance_km([home, there, home]) == pytest.approx(6.0)
    with pytest.raises(TypeError, match=r"pdfs\[1\]"):
        planned_distance_km([home, "not a GMM"])


def test_planned_distance_of_two_components_moving_different_distances() -> None:
    """Weights 0.3 and 0.7, 10 km apart; per step one moves 1 km and the other 2 km, so the
    optimal coupling keeps each with itself: 3 steps x (0.3 x 1 + 0.7 x 2) = 5.1 km."""
    cov = [0.1 * np.eye(2), 0.1 * np.eye(2)]
    pdfs = [GMM([0.3, 0.7], [[1.0 * k, 0.0], [2.0 * k, 10.0]], cov) for k in range(4)]
    assert planned_distance_km(pdfs) == pytest.approx(3 * (0.3 * 1 + 0.7 * 2), rel=1e-9)
    # one component splitting into two at (+-3, 0): each half moves 3 km
    split = GMM([0.5, 0.5], [[-3.0, 0.0], [3.0, 0.0]], cov)
    assert planned_distance_km([GMM([1.0], [[0.0, 0.0]], [np.eye(2)]), split]) == pytest.approx(3)


def test_min_separation_matches_brute_force() -> None:
    rng = np.random.default_rng(3)
    traj = rng.uniform(0, 2, size=(7, 40, 2))
    diff = traj[:, :, None, :] - traj[:, None, :, :]
    dist = np.linalg.norm(diff, axis=3)
    dist[:, np.arange(40), np.arange(40)] = np.inf
    assert min_separation_km(traj) == pytest.approx(dist.min())
    # stride 3 looks at frames 0, 3, 6 only
    assert min_separation_km(traj, frame_stride=3) == pytest.approx(dist[[0, 3, 6]].min())
    assert min_separation_km(traj[:, :1]) == np.inf
    with pytest.raises(ValueError, match="frame_stride"):
        min_separation_km(traj, frame_stride=0)


def test_summarize_collects_the_metrics() -> None:
    goal = GMM([1.0], [[2.0, 2.0]], [0.2 * np.eye(2)])
    truth = OccupancyGrid(np.zeros((80, 80), bool), 0.05)
    end = goal.sample(300, 4)
    start = end - [0.5, 0.0]
    traj = np.linspace(start, end, 11)  # 10 steps of 0.05 km: 5 km/h
    out = summarize(traj, dt=0.01, truth=truth, goal=goal, speed=5.0)
    assert out["steps"] == 10 and out["n_robots"] == 300
    assert out["mean_distance_km"] == pytest.approx(0.5)
    assert out["mean_energy_j_per_kg"] == pytest.approx(10 * FULL_STEP_ENERGY)
    assert out["success"] is True and out["arrived_fraction"] > 0.97
    assert out["obstacle_collisions"] == 0 and out["robots_collided"] == 0
    assert out["min_separation_km"] == pytest.approx(min_separation_km(traj))
    assert out["moving_steps_from_distance"] == pytest.approx(10.0)
    assert out["moving_steps_from_energy"] == pytest.approx(10.0)
    assert out["swept_collisions"] == 0
    assert out["oracle_distance_km"] > 0 and out["oracle_steps"] >= 1
    assert out["distance_ratio"] == pytest.approx(0.5 / out["oracle_distance_km"])
    assert out["time_ratio"] == pytest.approx(10 / out["oracle_steps"])
    assert compute_metrics(traj, dt=0.01, truth=truth, goal=goal, speed=5.0) == out


def test_trajectory_validation() -> None:
    with pytest.raises(ValueError, match=r"trajectory must have shape \(T \+ 1, N, 2\)"):
        mean_distance_km(np.zeros((5, 2)))
    with pytest.raises(ValueError, match="dt must be a positive"):
        mean_energy_j_per_kg(np.zeros((2, 3, 2)), 0.0)
    with pytest.raises(ValueError, match="non-finite"):
        mean_distance_km(np.full((2, 3, 2), np.nan))


def test_success_rule_accepts_a_share_exactly_at_the_tolerance() -> None:
    """19 of 20 robots arrived at a one-component goal: the share error is 0.05 up to
    round-off (1 - 0.95 = 0.050000000000000044) and must count as within 0.05."""
    from adoc_cvx.ot import GMM
    from adoc_cvx.planning import success_rule

    goal = GMM([1.0], [[0.0, 0.0]], [np.eye(2)])
    positions = np.zeros((20, 2))
    positions[0] = [10.0, 10.0]
    check = success_rule(positions, goal, fraction=0.95, weight_tolerance=0.05)
    assert check.success and check.arrived_fraction == pytest.approx(0.95)


def test_cumulative_mean_distance_ends_at_the_mean_distance() -> None:
    from adoc_cvx.sim import cumulative_mean_distance_km

    rng = np.random.default_rng(3)
    traj = np.cumsum(rng.normal(size=(130, 7, 2)), axis=0)
    running = cumulative_mean_distance_km(traj, chunk=16)  # blocks that do not divide 129
    assert running.shape == (130,) and running[0] == 0.0
    assert np.all(np.diff(running) >= 0)
    np.testing.assert_allclose(running[-1], mean_distance_km(traj), rtol=1e-12)
    k = 57  # a prefix of the trajectory has the prefix's mean distance
    np.testing.assert_allclose(running[k], mean_distance_km(traj[: k + 1]), rtol=1e-12)


def test_runs_report_the_planned_path_length() -> None:
    """The planned PDF's path length is in metrics.json for PDF methods (equal to the last
    entry of its series, and at least the W2 displacement of the plan's first to last PDF),
    and absent for point-target methods."""
    from _scenarios import free_scenario

    from adoc_cvx.api import run
    from adoc_cvx.config import load_config

    cfg = load_config(free_scenario(robots={"count": 20, "speed": 5.0}))
    adoc = run(cfg, method="adoc")
    planned = adoc.metrics["planned_distance_km"]
    assert planned == pytest.approx(adoc.sim.planned_distance_series[-1])
    # the plan moves its mass toward the goal mean 3 km away at about D = 0.05 km a step,
    # and the run stops when the swarm enters the goal's ellipse
    steps, step_length = adoc.metrics["steps"], cfg.planner.step_length
    assert 0.5 * step_length * steps < planned < min(4.0, 1.5 * step_length * steps + 0.1)
    assert adoc.metrics["planned_ratio"] == pytest.approx(
        planned / adoc.metrics["oracle_distance_km"]
    )
    sapf = run(cfg, method="sapf")
    assert (
        sapf.metrics["planned_distance_km"] is None and sapf.sim.planned_distance_series.size == 0
    )


def test_arrived_fractions_at_both_ellipses() -> None:
    # robots at squared Mahalanobis distances 1 (inside both), 7 (only inside the 99 %
    # ellipse: 5.99 < 7 < 9.21) and 10 (outside both) of a unit goal component
    goal = GMM([1.0], [[5.0, 5.0]], [[[1.0, 0.0], [0.0, 1.0]]])
    radii = np.sqrt([1.0, 7.0, 10.0, 1.0, 7.0, 7.0])
    angle = np.linspace(0.0, 2 * np.pi, radii.size, endpoint=False)  # no two robots coincide
    final = 5.0 + radii[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
    traj = np.stack([final, final])
    truth = OccupancyGrid(np.zeros((20, 20), dtype=bool), 0.5)
    out = summarize(traj, dt=0.01, truth=truth, goal=goal)
    assert out["arrived_fraction_95"] == pytest.approx(2 / 6)
    assert out["arrived_fraction_99"] == pytest.approx(5 / 6)
    assert out["arrived_fraction"] == out["arrived_fraction_99"]  # the default rule: 99 %
    assert out["separation_violations"] == 0  # radius 0: point robots
    close = final.copy()
    close[1] = close[0] + [0.01, 0.0]
    out = summarize(np.stack([final, close]), dt=0.01, truth=truth, goal=goal, radius=0.01)
    assert out["separation_violations"] == 2  # both robots of the pair, at t = 1


@pytest.mark.parametrize("stride", [1, 3])
def test_separations_in_one_pass_equal_the_pairwise_brute_force(stride: int) -> None:
    """The minimum separation (frames 0, k, 2k, ... and the last) and the violations per
    robot (frames 1..T, another robot closer than 2 r), as ``summarize`` computes them in
    one k-d tree pass per frame, against all pairwise distances of every frame."""
    from adoc_cvx.sim.metrics import _separation_metrics

    rng = np.random.default_rng(stride)
    traj = rng.uniform(0, 2, size=(12, 40, 2))
    traj[:, 1] = traj[:, 0] + rng.uniform(-0.01, 0.01, size=(12, 2))  # a close pair
    traj[5, 7] = traj[5, 8]  # two robots on one point
    radius = 0.004
    gaps = np.linalg.norm(traj[:, :, None] - traj[:, None, :], axis=-1)
    gaps[:, np.arange(40), np.arange(40)] = np.inf
    frames = sorted(set(range(0, 12, stride)) | {11})
    nearest = gaps.min(axis=2)
    per_robot = (nearest[1:] < 2 * radius).sum(axis=0)
    assert min_separation_km(traj, frame_stride=stride) == nearest[frames].min()
    assert np.array_equal(separation_violations(traj, radius, per_robot=True), per_robot)
    both = _separation_metrics(traj, stride, radius)
    assert both == {
        "min_separation_km": nearest[frames].min(),
        "separation_violations": int(per_robot.sum()),
    }
    assert (
        per_robot.sum() > 0 and _separation_metrics(traj, stride, 0.0)["separation_violations"] == 0
    )
