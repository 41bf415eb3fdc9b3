"""Tests for adoc_cvx.control: gradients against finite differences and closed forms,
neighbour search against brute force, projection invariants, speed and stop rules."""

from __future__ import annotations

import math

import numpy as np
import ot
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from adoc_cvx.control import (
    APFController,
    APFParams,
    DensityGrid,
    attraction_gradient,
    attraction_potential,
    obstacle_gradient,
    obstacle_potential,
    project_steps,
    robot_repulsion_gradient,
    robot_repulsion_potential,
    target_points_gradient,
    target_points_potential,
)
from adoc_cvx.exceptions import ConfigError
from adoc_cvx.ot import GMM, gaussian_pdf
from adoc_cvx.world import OccupancyGrid


def empty_map(width: float = 4.0, height: float = 4.0, res: float = 0.05) -> OccupancyGrid:
    return OccupancyGrid(np.zeros((round(height / res), round(width / res)), bool), res)


def two_component_target() -> GMM:
    # one axis-aligned and one rotated component: both evaluation paths of sample_gmm
    return GMM(
        [0.6, 0.4],
        [[1.6, 1.8], [2.6, 2.3]],
        [[[0.20, 0.0], [0.0, 0.12]], [[0.15, 0.06], [0.06, 0.10]]],
    )


def central_difference(fun, positions: np.ndarray, robot: int, eps: float) -> np.ndarray:
    grad = np.zeros(2)
    for k in range(2):
        plus, minus = positions.copy(), positions.copy()
        plus[robot, k] += eps
        minus[robot, k] -= eps
        grad[k] = (fun(plus) - fun(minus)) / (2 * eps)
    return grad


# --------------------------------------------------------------------------- parameters


def test_params_defaults_follow_the_paper() -> None:
    p = APFParams()
    # gamma: 1 instead of the paper's 0.85 (decision 13)
    assert (p.gamma, p.rho_obstacle, p.rho_robot, p.speed, p.dt) == (1.0, 0.3, 0.1, 5.0, 0.01)
    assert p.step_length == pytest.approx(0.05)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("gamma", 0.0),
        ("gamma", 1.2),
        ("rho_obstacle", -0.3),
        ("rho_robot", 0.0),
        ("w1", 0.0),
        ("w2", -1.0),
        ("speed", float("nan")),
        ("dt", float("inf")),
        ("kde_bandwidth", 0.05),  # below density_resolution 0.1
        ("rho_floor", 0.2),  # above rho_robot
        ("max_backtracks", -1),
        ("max_backtracks", 2.5),
        ("w1", "big"),
    ],
)
def test_params_reject_bad_values_naming_the_field(field: str, value) -> None:
    with pytest.raises(ConfigError, match=rf"APFParams\.{field}") as info:
        APFParams(**{field: value})
    assert str(value) in str(info.value)


# --------------------------------------------------------------------------- density grid


def test_sample_gmm_matches_pdf_on_both_paths() -> None:
    grid = DensityGrid.covering((0, 4, 0, 4), 0.1)
    target = two_component_target()
    xs, ys = grid.cell_centers()
    xx, yy = np.meshgrid(xs, ys)
    ref = target.pdf(np.column_stack([xx.ravel(), yy.ravel()])).reshape(grid.shape)
    np.testing.assert_allclose(grid.sample_gmm(target), ref, rtol=1e-10, atol=1e-12)


def test_deposit_and_interpolation_are_adjoint() -> None:
    rng = np.random.default_rng(0)
    grid = DensityGrid.covering((0, 3, 0, 2), 0.1)
    points = rng.uniform((0, 0), (3, 2), size=(50, 2))
    field = rng.normal(size=grid.shape)
    counts = grid.deposit(points)
    assert counts.sum() == pytest.approx(50.0)
    assert np.sum(counts * field) == pytest.approx(grid.interpolate(field, points).sum())
    # the gradient is the exact derivative of the interpolant
    for i in range(5):
        fd = central_difference(
            lambda q, i=i: grid.interpolate(field, q)[i], points, robot=i, eps=1e-7
        )
        np.testing.assert_allclose(
            grid.interpolate_gradient(field, points[i : i + 1])[0], fd, rtol=1e-5, atol=1e-6
        )


# --------------------------------------------------------------------------- attraction


def test_attraction_gradient_matches_finite_differences_of_grid_potential() -> None:
    rng = np.random.default_rng(1)
    grid = DensityGrid.covering((0, 4, 0, 4), 0.1)
    target = two_component_target()
    positions = rng.uniform(1.0, 3.0, size=(40, 2))
    kwargs = {"gamma": 0.85, "bandwidth": 0.25}
    grad = attraction_gradient(positions, target, grid, **kwargs)
    scale = np.abs(grad).max()
    for i in range(10):
        fd = central_difference(
            lambda q: attraction_potential(q, target, grid, **kwargs), positions, i, 1e-6
        )
        # U is piecewise quadratic on the grid: agreement is to round-off (rtol 1e-5 of max)
        np.testing.assert_allclose(grad[i], fd, atol=1e-5 * scale)


def test_attraction_matches_continuum_closed_form() -> None:
    """Grid U_att and its gradient vs. Gaussian closed forms (K_h * phi* is a GMM with
    covariances Sigma + h^2 I, K_h * K_h is a Gaussian of covariance 2 h^2 I). The grid
    keeps each robot's self-energy, whose sub-cell variation adds a force of relative size
    O(res / (h^2 N)); N = 200 makes it small."""
    rng = np.random.default_rng(2)
    grid = DensityGrid.covering((0, 4, 0, 4), 0.05)
    target = two_component_target()
    gamma, h, n = 0.85, 0.25, 200
    y = rng.uniform(1.3, 2.7, size=(n, 2))
    eye = np.eye(2)
    # U = int a^2 - 2 gamma int a phi + gamma^2 int phi^2
    pair_cov = target.covariances[:, None] + target.covariances[None, :]
    diff = target.means[:, None] - target.means[None, :]
    prec = np.linalg.inv(pair_cov)
    aa = np.exp(-0.5 * np.einsum("lmi,lmij,lmj->lm", diff, prec, diff)) / (
        2 * np.pi * np.sqrt(np.linalg.det(pair_cov))
    )
    int_a2 = target.weights @ aa @ target.weights
    smoothed_cov = target.covariances + h**2 * eye
    k_a = gaussian_pdf(y, target.means, smoothed_cov) @ target.weights  # (K_h * a)(y_j)
    k_phi = gaussian_pdf(y, y, np.repeat(2 * h**2 * eye[None], n, 0))  # (n, n)
    u_ref = int_a2 - 2 * gamma * k_a.mean() + gamma**2 * k_phi.mean()
    u_grid = attraction_potential(y, target, grid, gamma=gamma, bandwidth=h)
    assert u_grid == pytest.approx(u_ref, rel=0.02)
    # gradient: -(2 gamma / N) grad (K_h * r)(y_i)
    dens_a = gaussian_pdf(y, target.means, smoothed_cov)  # (n, L)
    prec_a = np.linalg.inv(smoothed_cov)
    grad_ka = -np.einsum(
        "nl,lij,nlj->ni", dens_a * target.weights, prec_a, y[:, None] - target.means
    )
    dy = y[:, None, :] - y[None, :, :]
    grad_kphi = -(k_phi[..., None] * dy).sum(axis=1) / (2 * h**2) / n
    grad_ref = -(2 * gamma / n) * (grad_ka - gamma * grad_kphi)
    got = attraction_gradient(y, target, grid, gamma=gamma, bandwidth=h)
    np.testing.assert_allclose(got, grad_ref, atol=0.05 * np.abs(grad_ref).max())


# --------------------------------------------------------------------------- repulsion


def wall_map() -> OccupancyGrid:
    occupied = np.zeros((100, 100), bool)  # 5 x 5 km
    occupied[:, 60:] = True  # a wall at x >= 3.0
    return OccupancyGrid(occupied, 0.05)


def test_obstacle_potential_and_gradient_on_a_wall() -> None:
    grid = wall_map()
    rng = np.random.default_rng(3)
    positions = np.column_stack([rng.uniform(2.72, 2.92, 12), rng.uniform(2.0, 3.0, 12)])
    rho = 3.0 - positions[:, 0]
    ref = 0.5 * (1 / rho - 1 / 0.3) ** 2
    np.testing.assert_allclose(obstacle_potential(positions, grid), ref, rtol=1e-9)
    grad = obstacle_gradient(positions, grid)
    # d/dx of 0.5 (1/(3-x) - 1/0.3)^2 = (1/rho - 1/0.3) / rho^2 (towards the wall: positive)
    np.testing.assert_allclose(grad[:, 0], (1 / rho - 1 / 0.3) / rho**2, rtol=1e-9)
    np.testing.assert_allclose(grad[:, 1], 0.0, atol=1e-9)
    for i in range(4):
        fd = central_difference(lambda q: obstacle_potential(q, grid).sum(), positions, i, 1e-6)
        np.testing.assert_allclose(grad[i], fd, rtol=1e-5, atol=1e-6)
    # outside the influence radius the potential and its gradient vanish
    far = np.array([[1.0, 2.5]])
    assert obstacle_potential(far, grid)[0] == 0.0
    assert np.all(obstacle_gradient(far, grid) == 0.0)


def brute_force_repulsion(positions: np.ndarray, phi: float) -> tuple[float, np.ndarray]:
    diff = positions[:, None, :] - positions[None, :, :]
    dist = np.linalg.norm(diff, axis=2)
    np.fill_diagonal(dist, np.inf)
    active = dist <= phi
    value = np.where(active, 0.5 * (1 / dist - 1 / phi) ** 2, 0.0).sum()  # ordered pairs
    slope = np.where(active, -(1 / dist - 1 / phi) / dist**2, 0.0)
    grad = 2 * (slope[..., None] * diff / dist[..., None]).sum(axis=1)
    return float(value), grad


def test_robot_repulsion_matches_brute_force_and_finite_differences() -> None:
    rng = np.random.default_rng(4)
    positions = rng.uniform(0, 0.6, size=(60, 2))
    ref_value, ref_grad = brute_force_repulsion(positions, 0.1)
    assert ref_value > 0
    assert robot_repulsion_potential(positions, rho_robot=0.1) == pytest.approx(ref_value)
    grad = robot_repulsion_gradient(positions, rho_robot=0.1)
    np.testing.assert_allclose(grad, ref_grad, rtol=1e-9, atol=1e-9 * np.abs(ref_grad).max())
    for i in range(5):
        fd = central_difference(
            lambda q: robot_repulsion_potential(q, rho_robot=0.1), positions, i, 1e-7
        )
        np.testing.assert_allclose(grad[i], fd, rtol=1e-4, atol=1e-6 * np.abs(grad).max())


def test_target_points_well() -> None:
    positions = np.array([[0.0, 0.0], [0.05, 0.0], [3.0, 4.0]])
    points = np.zeros((3, 2))
    np.testing.assert_allclose(
        target_points_potential(positions, points, capture_radius=0.1), [0.0, 0.0125, 4.95]
    )
    grad = target_points_gradient(positions, points, capture_radius=0.1)
    np.testing.assert_allclose(grad, [[0, 0], [0.5, 0], [0.6, 0.8]])
    for i in (1, 2):
        fd = central_difference(
            lambda q: target_points_potential(q, points, capture_radius=0.1).sum(),
            positions,
            i,
            1e-7,
        )
        np.testing.assert_allclose(grad[i], fd, rtol=1e-6)


# --------------------------------------------------------------------------- controller


def test_step_moves_along_minus_gradient_of_the_potential_at_current_positions() -> None:
    """Decision 2: (57) is evaluated at u = 0, so the direction of each moving robot is
    -grad U(X_k) (U as reported by APFController.potential, checked by finite differences)."""
    rng = np.random.default_rng(5)
    grid = empty_map()
    target = two_component_target()
    positions = rng.uniform(1.2, 2.8, size=(60, 2))
    positions[1] = positions[0] + [0.04, 0.0]  # one pair inside the repulsion radius
    # the literal (57): no far-field or surplus rule (decisions 10, 10b), whose robots follow
    # another direction
    ctrl = APFController(APFParams(far_field_fraction=0.0, surplus_tolerance=1.0), region_grid=grid)
    out = ctrl.step(positions, grid, target_pdf=target)
    grad = ctrl.gradient(positions, grid, target_pdf=target)
    checked = 0
    for i in np.flatnonzero(out.moving & ~out.projected)[:8]:
        fd = central_difference(
            lambda q: ctrl.potential(q, grid, target_pdf=target), positions, i, 1e-6
        )
        np.testing.assert_allclose(grad[i], fd, rtol=1e-4, atol=1e-6 * np.abs(grad).max())
        direction = out.velocities[i] / np.linalg.norm(out.velocities[i])
        assert direction @ (-fd / np.linalg.norm(fd)) > 1 - 1e-8
        checked += 1
    assert checked >= 5
    assert out.moving[0] and out.moving[1]  # the close pair is pushed apart
    assert (out.new_positions[1] - out.new_positions[0])[0] > 0.04


def test_speed_rule_and_step_bookkeeping() -> None:
    rng = np.random.default_rng(6)
    grid = empty_map()
    positions = rng.uniform(0.5, 3.5, size=(80, 2))
    points = rng.uniform(0.5, 3.5, size=(80, 2))
    params = APFParams()
    out = APFController(params).step(positions, grid, target_points=points)
    speed = np.linalg.norm(out.velocities, axis=1)
    free = out.moving & ~out.projected
    assert free.sum() > 40
    np.testing.assert_allclose(speed[free], params.speed, rtol=1e-12)
    assert np.all(speed[~out.moving] == 0)
    np.testing.assert_allclose(out.new_positions, positions + out.velocities * params.dt)
    assert out.n_projected == int(out.projected.sum())
    assert out.potential_after < out.potential_before
    assert out.status == "moved"


def test_stop_rule_with_target_points() -> None:
    grid = empty_map()
    points = np.array([[1.0, 1.0], [2.0, 1.0], [3.0, 1.0], [1.0, 3.0], [2.0, 3.0], [2.03, 3.0]])
    positions = points.copy()
    positions[1] += [0.02, 0.0]  # within half a step: a full step would overshoot -> stop
    positions[2] += [0.03, 0.0]  # beyond half a step: the step lowers U -> move
    positions[3] += [0.0, -1.0]  # far: move toward the point at full speed
    # robots 4 and 5 sit on their points 0.03 km apart: repulsion must push them apart
    out = APFController(APFParams()).step(positions, grid, target_points=points)
    np.testing.assert_array_equal(out.moving, [False, False, True, True, True, True])
    np.testing.assert_allclose(out.velocities[2], [-5.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(out.velocities[3], [0.0, 5.0], atol=1e-12)
    assert out.velocities[4, 0] < 0 < out.velocities[5, 0]
    settled = APFController(APFParams()).step(points[:4], grid, target_points=points[:4])
    assert not settled.moving.any()
    assert settled.status == "settled"
    assert settled.potential_after == settled.potential_before


def test_swarm_moves_toward_target_pdf_and_potential_decreases() -> None:
    rng = np.random.default_rng(7)
    grid = empty_map(10.0, 8.0)
    target = GMM([1.0], [[5.5, 4.0]], [1.5 * np.eye(2)])
    positions = GMM([1.0], [[4.0, 4.0]], [1.5 * np.eye(2)]).sample(250, rng)
    positions = positions[~grid.is_occupied(positions)][:200]
    reference = target.sample(1000, rng)

    def w2(p: np.ndarray) -> float:
        return float(np.sqrt(ot.emd2([], [], ot.dist(p, reference))))

    ctrl = APFController(APFParams(), region_grid=grid)
    start, start_x = w2(positions), positions[:, 0].mean()
    for _ in range(60):
        out = ctrl.step(positions, grid, target_pdf=target)
        assert out.potential_after <= out.potential_before
        positions = out.new_positions
    assert w2(positions) < 0.6 * start
    assert positions[:, 0].mean() > start_x + 0.8  # the target is 1.5 km to the right


def test_robots_never_enter_known_obstacles_and_pass_a_gap() -> None:
    occupied = np.zeros((80, 80), bool)  # 4 x 4 km, wall at x in [2, 2.2] with a gap
    occupied[:, 40:44] = True
    occupied[34:46, 40:44] = False  # gap y in [1.7, 2.3]
    grid = OccupancyGrid(occupied, 0.05)
    rng = np.random.default_rng(8)
    # 10 robots lined up with the gap, 30 heading straight into the wall
    aligned = np.column_stack([rng.uniform(0.6, 1.6, 10), rng.uniform(1.9, 2.1, 10)])
    blocked = np.column_stack([rng.uniform(0.6, 1.6, 30), rng.uniform(0.3, 1.3, 30)])
    positions = np.vstack([aligned, blocked])
    points = np.column_stack([np.full(40, 3.4), positions[:, 1]])
    ctrl = APFController(APFParams())
    for _ in range(150):
        out = ctrl.step(positions, grid, target_points=points)
        assert not grid.is_occupied(out.new_positions).any()
        assert out.n_projected == int(out.projected.sum())
        positions = out.new_positions
    assert np.all(positions[:10, 0] > 2.2)  # through the gap
    assert np.all(positions[10:, 0] < 2.0)  # held in front of the wall (APF local minimum)
    assert grid.distance_to_obstacle(positions[10:]).min() > 0.05  # and kept off it


def test_projection_slides_along_a_wall() -> None:
    grid = wall_map()  # wall at x >= 3.0
    positions = np.array([[2.98, 2.0], [2.0, 2.0], [2.98, 4.98]])
    steps = np.array([[0.03, 0.03], [0.03, 0.03], [0.03, 0.03]])
    new, projected = project_steps(positions, steps, grid)
    np.testing.assert_array_equal(projected, [True, False, True])
    np.testing.assert_allclose(new[0], [2.98, 2.03])  # slid along y
    np.testing.assert_allclose(new[1], [2.03, 2.03])
    np.testing.assert_allclose(new[2], positions[2])  # corner: both axes blocked -> stays


def test_robot_inside_a_newly_occupied_cell_may_leave() -> None:
    occupied = np.zeros((40, 40), bool)
    occupied[18:22, 18:22] = True  # around (1.0, 1.0)
    grid = OccupancyGrid(occupied, 0.05)
    positions = np.array([[1.01, 1.01]])
    new, projected = project_steps(positions, np.array([[0.05, 0.0]]), grid)
    assert not projected[0]
    np.testing.assert_allclose(new[0], [1.06, 1.01])


@st.composite
def projection_case(draw):
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    density = draw(st.floats(0.0, 0.5))
    occupied = rng.random((30, 40)) < density
    grid = OccupancyGrid(occupied, 0.05)
    free = np.argwhere(~occupied)
    if free.size == 0:
        occupied[0, 0] = False
        grid = OccupancyGrid(occupied, 0.05)
        free = np.argwhere(~occupied)
    cells = free[rng.integers(0, len(free), size=50)]
    positions = (cells[:, ::-1] + rng.uniform(0, 1, size=(50, 2))) * 0.05
    steps = rng.uniform(-0.075, 0.075, size=(50, 2))
    return grid, positions, steps


@settings(max_examples=60, deadline=None)
@given(projection_case())
def test_projection_never_leaves_free_cells(case) -> None:
    grid, positions, steps = case
    new, projected = project_steps(positions, steps, grid)
    assert not grid.is_occupied(new).any()
    moved = new - positions
    np.testing.assert_allclose(moved[~projected], steps[~projected])
    slid = moved[projected]
    ok = (
        np.all(slid == 0, axis=1)
        | (np.isclose(slid[:, 0], steps[projected, 0]) & (slid[:, 1] == 0))
        | ((slid[:, 0] == 0) & np.isclose(slid[:, 1], steps[projected, 1]))
    )
    assert ok.all()


def test_step_input_errors() -> None:
    grid = empty_map()
    ctrl = APFController(APFParams(), region_grid=grid)
    positions = np.array([[1.0, 1.0], [2.0, 2.0]])
    target = two_component_target()
    with pytest.raises(ValueError, match="exactly one of target_pdf"):
        ctrl.step(positions, grid)
    with pytest.raises(ValueError, match="exactly one of target_pdf"):
        ctrl.step(positions, grid, target_pdf=target, target_points=positions)
    with pytest.raises(ValueError, match=r"target_points has shape \(1, 2\)"):
        ctrl.step(positions, grid, target_points=positions[:1])
    with pytest.raises(ValueError, match=r"positions\[1\] .* outside the region"):
        ctrl.step(np.array([[1.0, 1.0], [5.0, 1.0]]), grid, target_pdf=target)
    with pytest.raises(ValueError, match=r"positions must have shape \(N, 2\)"):
        ctrl.step(np.zeros((3, 3)), grid, target_pdf=target)
    with pytest.raises(ValueError, match="controller's region"):
        ctrl.step(positions, empty_map(5.0, 4.0), target_pdf=target)
    far = GMM([1.0], [[50.0, 50.0]], [0.1 * np.eye(2)])
    with pytest.raises(ValueError, match="no mass inside the region"):
        ctrl.step(positions, grid, target_pdf=far)


def test_far_field_rule_moves_stragglers_toward_the_unfilled_target() -> None:
    """Decision 10: a robot far outside the target's support is classified far and heads for
    the unfilled component at full speed (the literal (53) only pushes it out of the crowd)."""
    from adoc_cvx.control import APFController, APFParams
    from adoc_cvx.ot import GMM
    from adoc_cvx.world import OccupancyGrid

    grid = OccupancyGrid(np.zeros((80, 120), dtype=bool), 0.05)  # 6 x 4 km, empty
    target = GMM([0.5, 0.5], [[1.0, 1.0], [5.0, 3.0]], [0.1 * np.eye(2), 0.1 * np.eye(2)])
    rng = np.random.default_rng(0)
    crowd = rng.normal([1.0, 1.0], 0.3, size=(40, 2)).clip(0.1, 3.9)
    straggler = np.array([[2.6, 2.3]])  # nearer the filled component 0 than the empty one
    pos = np.vstack([crowd, straggler])
    only_far = APFParams(surplus_tolerance=1.0)  # decision 10 alone (10b is tested below)
    literal = APFParams(far_field_fraction=0.0, surplus_tolerance=1.0)
    on = APFController(only_far).step(pos, grid, target_pdf=target)
    off = APFController(literal).step(pos, grid, target_pdf=target)
    to_empty = np.array([5.0, 3.0]) - straggler[0]
    ctl = APFController(only_far)
    assert ctl._far_robots(pos, grid, target).tolist() == [40]  # only the straggler is far
    assert APFController(literal)._far_robots(pos, grid, target).size == 0
    from adoc_cvx.control.rules import _deficit_target

    np.testing.assert_allclose(_deficit_target(pos, target).weights, [0.0, 1.0])
    off_move = off.new_positions[-1] - straggler[0]
    move = on.new_positions[-1] - straggler[0]
    assert not np.allclose(off_move, move)
    assert np.linalg.norm(move) == pytest.approx(0.05, rel=1e-9)
    # the crowd fills component 0, so the straggler is sent to the empty component 1 at (5, 3)
    assert move @ to_empty / (np.linalg.norm(move) * np.linalg.norm(to_empty)) > 0.95


def test_surplus_rule_sends_the_outer_robots_of_an_overfilled_component_to_the_empty_one() -> None:
    """Decision 10b: component 0 holds every robot but only half the weight; exactly its
    outermost robots beyond weight + tolerance (brute-force Mahalanobis ranking) are
    redirected, toward the empty component, while an exactly filled mixture has none."""
    from adoc_cvx.control import APFController, APFParams
    from adoc_cvx.control.rules import _surplus_robots
    from adoc_cvx.ot import GMM
    from adoc_cvx.world import OccupancyGrid

    grid = OccupancyGrid(np.zeros((80, 120), dtype=bool), 0.05)  # 6 x 4 km, empty
    cov = np.array([[0.1, 0.02], [0.02, 0.05]])
    target = GMM([0.5, 0.5], [[1.0, 1.0], [5.0, 3.0]], [cov, 0.1 * np.eye(2)])
    rng = np.random.default_rng(3)
    pos = rng.multivariate_normal([1.0, 1.0], cov, size=400).clip(0.05, 3.95)
    diff = pos - [1.0, 1.0]
    maha = np.einsum("ni,ij,nj->n", diff, np.linalg.inv(cov), diff)
    n_surplus = 400 - 200 - 4  # share 1.0 against weight 0.5 + tolerance 0.01
    expected = np.sort(np.argsort(-maha)[:n_surplus])
    got = _surplus_robots(pos, target, tolerance=0.01)
    assert got.tolist() == expected.tolist()
    assert maha[got].min() >= np.delete(maha, got).max()  # the outermost ones
    # robots split 50/50 between the components: nothing is over-filled
    balanced = np.vstack([pos[:200], rng.normal([5.0, 3.0], 0.2, size=(200, 2))])
    assert _surplus_robots(balanced, target, tolerance=0.01).size == 0
    # two over-filled components, one empty: each gives up exactly its own excess
    three = GMM([0.2, 0.2, 0.6], [[1.0, 1.0], [1.0, 3.0], [5.0, 3.0]], [cov, cov, cov])
    both = np.vstack([pos[:150], pos[150:300] + [0.0, 2.0]])  # 150 robots at each
    got3 = _surplus_robots(both, three, tolerance=0.0)
    assert np.bincount(got3 // 150, minlength=2).tolist() == [90, 90]  # 150 - 0.2 * 300
    # a surplus robot heads for the empty component at full speed: straight along the
    # log-gradient (far_field_grid = 0), or along the 8-connected shortest path (within 45 deg)
    for grid_side, min_cosine in ((0.0, 0.9), (0.25, math.cos(math.radians(45.0)) - 1e-9)):
        params = APFParams(far_field_fraction=0.0, far_field_grid=grid_side)
        out = APFController(params).step(pos, grid, target_pdf=target)
        moves = out.new_positions[expected] - pos[expected]
        assert np.allclose(np.linalg.norm(moves, axis=1), 0.05, rtol=1e-9)
        to_empty = np.array([5.0, 3.0]) - pos[expected]
        cosine = np.einsum("ni,ni->n", moves, to_empty) / (
            np.linalg.norm(moves, axis=1) * np.linalg.norm(to_empty, axis=1)
        )
        assert cosine.min() > min_cosine


def test_far_field_robot_goes_around_a_wall_on_the_shortest_path() -> None:
    """Decision 10c: a lone straggler whose target lies behind a wall reaches it through the
    gap by following the coarse grid's shortest path; the straight log-gradient rule presses
    it against the wall (it slides, but never past the wall's end)."""
    from adoc_cvx.control import APFController, APFParams
    from adoc_cvx.ot import GMM
    from adoc_cvx.world import OccupancyGrid

    occ = np.zeros((80, 120), dtype=bool)  # 6 x 4 km; wall x in [2.5, 3), gap y in [3, 3.5)
    occ[:60, 50:60] = True
    occ[70:, 50:60] = True
    grid = OccupancyGrid(occ, 0.05)
    target = GMM([1.0], [[4.5, 1.0]], [0.05 * np.eye(2)])
    final = {}
    for grid_side in (0.25, 0.0):
        ctrl = APFController(APFParams(far_field_grid=grid_side), region_grid=grid)
        p = np.array([[1.5, 1.0]])
        for _ in range(160):  # 8 km of travel; the path via the gap is about 7 km
            p = ctrl.step(p, grid, target_pdf=target).new_positions
            assert not grid.is_occupied(p).any()
        final[grid_side] = p[0]
    assert np.linalg.norm(final[0.25] - [4.5, 1.0]) < 0.6
    assert final[0.0][0] < 2.5


def test_far_field_parameters_are_validated() -> None:
    from adoc_cvx.control import APFParams
    from adoc_cvx.exceptions import ConfigError

    with pytest.raises(ConfigError, match="far_field_fraction"):
        APFParams(far_field_fraction=1.5)
    with pytest.raises(ConfigError, match="far_field_bandwidth"):
        APFParams(far_field_bandwidth=0.0)
    with pytest.raises(ConfigError, match="surplus_tolerance"):
        APFParams(surplus_tolerance=1.5)
    with pytest.raises(ConfigError, match="surplus_tolerance"):
        APFParams(surplus_tolerance=-0.1)


def test_clearance_keeps_robots_one_cell_off_known_obstacles() -> None:
    """Decision 11: with clearance_cells = 1 a robot never steps into a cell adjacent to a
    known obstacle; with 0 it may."""
    from adoc_cvx.control import APFController, APFParams, project_steps
    from adoc_cvx.world import OccupancyGrid

    occ = np.zeros((40, 40), dtype=bool)
    occ[:, 20:] = True  # wall for x >= 1.0 km at 0.05 km cells
    grid = OccupancyGrid(occ, 0.05)
    start = np.array([[0.9 - 0.01, 1.0]])  # in cell column 17, two cells from the wall
    step = np.array([[0.05, 0.0]])  # two such steps end in column 19, next to the wall
    ctl = APFController(APFParams())
    inflated = ctl.clearance_map(grid)
    assert inflated.occupied[:, 19].all() and not inflated.occupied[:, 18].any()
    new, _ = project_steps(start, 2 * step, inflated)
    assert not inflated.is_occupied(new).any()
    new_plain, _ = project_steps(start, 2 * step, grid)
    assert grid.cell_index(new_plain)[1][0] == 19  # plain map: the adjacent cell is entered
    assert APFController(APFParams(clearance_cells=0)).clearance_map(grid) is grid


@pytest.mark.parametrize("cells", [1, 2, 3])
def test_clearance_map_is_the_iterated_eight_neighbour_dilation(cells: int) -> None:
    """The separable running maximum gives exactly ``cells`` 3 x 3 binary dilations, walls
    at the border included."""
    from scipy import ndimage

    from adoc_cvx.control import clearance_map
    from adoc_cvx.world import OccupancyGrid

    occ = np.random.default_rng(cells).random((31, 45)) < 0.02
    occ[0, 7] = occ[-1, -1] = True
    want = ndimage.binary_dilation(occ, structure=np.ones((3, 3), bool), iterations=cells)
    assert np.array_equal(clearance_map(OccupancyGrid(occ, 0.05), cells).occupied, want)


@pytest.mark.parametrize("cells", [1, 2, 3])
def test_clearance_map_from_the_previous_one_equals_the_full_dilation(cells: int) -> None:
    """Along a sequence of maps that gain and lose blocks (at the edges too), the dilation
    updated from the previous map's equals the full one; another grid is dilated in full."""
    from adoc_cvx.control import clearance_map

    rng = np.random.default_rng(cells)
    occupied = rng.random((60, 80)) < 0.02
    previous = None
    for step in range(40):
        occupied = occupied.copy()
        r, c = rng.integers(-2, 60), rng.integers(-2, 80)
        block = (slice(max(r, 0), r + rng.integers(1, 6)), slice(max(c, 0), c + rng.integers(1, 6)))
        occupied[block] = step % 3 != 2  # sensed occupied, or found free
        grid = OccupancyGrid(occupied, 0.05)
        full = clearance_map(grid, cells)
        updated = clearance_map(grid, cells, previous=previous)
        assert np.array_equal(updated.occupied, full.occupied), step
        previous = (grid, updated)
    other = OccupancyGrid(occupied[:50], 0.05)  # another shape: no window to update
    assert np.array_equal(
        clearance_map(other, cells, previous=previous).occupied,
        clearance_map(other, cells).occupied,
    )


def test_gamma_below_one_overfills_the_heavier_component() -> None:
    """Decision 13: with gamma = 0.85 the attraction (53) prefers a 0.65 / 0.35 split of the
    robots over the target's own 0.6 / 0.4; with gamma = 1 the target's split is preferred."""
    from adoc_cvx.control import DensityGrid, attraction_potential
    from adoc_cvx.ot import GMM

    grid = DensityGrid.covering((0.0, 8.0, 0.0, 4.0), 0.1)
    cov = 0.2 * np.eye(2)
    target = GMM([0.6, 0.4], [[2.0, 2.0], [6.0, 2.0]], [cov, cov])
    z = np.random.default_rng(0).standard_normal((4000, 2)) * np.sqrt(0.2)

    def split(share: float) -> np.ndarray:
        n0 = int(round(share * 4000))
        return np.vstack([z[:n0] + [2.0, 2.0], z[n0:] + [6.0, 2.0]])

    def u(share: float, gamma: float) -> float:
        return attraction_potential(split(share), target, grid, gamma=gamma)

    assert u(0.65, 0.85) < u(0.60, 0.85)
    assert u(0.60, 1.0) < u(0.65, 1.0)


@pytest.mark.parametrize("step_length_km", [0.05, 0.15])  # below and above rho_robot
def test_single_move_changes_equal_brute_force_potential_differences(step_length_km) -> None:
    """Decision 6a: the stop rule's per-robot change of U (robot i alone moved to its trial
    point, partners found by one tree query) equals U(moved) - U(now) recomputed from
    scratch, for a crowd with many pairs inside the repulsion radius."""
    from adoc_cvx.control import APFController, APFParams

    grid = empty_map()
    target = two_component_target()
    rng = np.random.default_rng(11)
    positions = rng.uniform(1.5, 2.2, size=(80, 2))  # about 4 partners within 0.1 km each
    params = APFParams(speed=step_length_km / 0.01)
    ctrl = APFController(params, region_grid=grid)
    grad, att_delta, obs_value, pairs, tree, u_now = ctrl._gradient(positions, grid, target, None)
    assert pairs.i.size > 120
    idx = np.arange(0, 80, 3)
    direction = rng.normal(size=(idx.size, 2))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    trial = positions[idx] + params.step_length * direction
    got = ctrl._single_move_change(positions, idx, trial, grid, att_delta, obs_value, pairs, tree)
    u0 = ctrl.potential(positions, grid, target_pdf=target)
    assert u_now == pytest.approx(u0, rel=1e-12)
    for m, i in enumerate(idx):
        moved = positions.copy()
        moved[i] = trial[m]
        expected = ctrl.potential(moved, grid, target_pdf=target) - u0
        # the attraction's change is linearised in the KDE self-term (decision 6a)
        assert got[m] == pytest.approx(expected, rel=1e-6, abs=1e-6 * abs(u0))


def test_final_target_counts_only_robots_inside_a_component_as_filling_it() -> None:
    """Decision 10d: a crowd stuck 1.2 km from component B (outside its 99 % ellipse) fills B
    when every robot counts at its nearest component, but not once the target is final."""
    from adoc_cvx.control import APFController, APFParams
    from adoc_cvx.control.rules import _deficit_target
    from adoc_cvx.ot import GMM
    from adoc_cvx.world import OccupancyGrid

    grid = OccupancyGrid(np.zeros((80, 120), dtype=bool), 0.05)  # 6 x 4 km, empty
    target = GMM([0.5, 0.5], [[1.0, 1.0], [5.0, 3.0]], [0.1 * np.eye(2), 0.1 * np.eye(2)])
    rng = np.random.default_rng(2)
    in_a = rng.normal([1.0, 1.0], 0.15, size=(20, 2))
    near_b = rng.normal([3.8, 3.0], 0.05, size=(21, 2))  # Mahalanobis^2 about 14 > 9.21
    straggler = np.array([[3.0, 0.4]])
    pos = np.vstack([in_a, near_b, straggler])
    counted = _deficit_target(pos, target)
    assert counted is target  # nothing looks unfilled
    inside = _deficit_target(pos, target, inside_only=True)
    assert inside.weights[1] > 0.9  # B is (almost) all that is missing
    # the flag reaches the rule: with it the straggler is a far-field robot steered by the
    # inside-only deficit, i.e. exactly the direction computed from `inside`
    from adoc_cvx.control.rules import _far_field_direction

    ctrl = APFController(APFParams(surplus_tolerance=1.0, far_field_grid=0.0))
    out = ctrl.step(pos, grid, target_pdf=target, final_target=True)
    move = out.new_positions[-1] - straggler[0]
    expected = _far_field_direction(straggler, inside, ctrl.params.far_field_bandwidth)[0]
    np.testing.assert_allclose(move / np.linalg.norm(move), expected, atol=1e-9)
    out = ctrl.step(pos, grid, target_pdf=target, final_target=False)
    move = out.new_positions[-1] - straggler[0]
    expected = _far_field_direction(straggler, counted, ctrl.params.far_field_bandwidth)[0]
    np.testing.assert_allclose(move / np.linalg.norm(move), expected, atol=1e-9)
