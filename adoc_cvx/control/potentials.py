r"""The potentials of Section VI-A and their gradients, eqs. (53)–(56).

================================================  ============================================
paper                                             code
================================================  ============================================
:math:`U_{att}` (53), on a :class:`DensityGrid`     :func:`attraction_potential`,
                                                  :func:`attraction_gradient` (decision 1)
:math:`U_{obs}^i` (after 53)                        :func:`obstacle_potential`,
                                                  :func:`obstacle_gradient`
:math:`U_{rob}^{i,\ell}` (54), summed as in (56)    :func:`robot_repulsion_potential`,
                                                  :func:`robot_repulsion_gradient` (decision 4)
per-robot target points (SAPF, SPP)               :func:`target_points_potential`,
                                                  :func:`target_points_gradient` (decision 5)
================================================  ============================================

Decisions are numbered as in :mod:`adoc_cvx.control`.

Decisions (docs/decisions.md, "control"):

1. attraction on a density grid
2. prediction at u = 0
4. ordered pairs in (56)
5. target points in a quadratic-then-conic well
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from adoc_cvx.control.density import DensityGrid
from adoc_cvx.control.params import _as_positions
from adoc_cvx.ot import GMM
from adoc_cvx.world import OccupancyGrid

__all__ = [
    "attraction_potential",
    "attraction_gradient",
    "obstacle_potential",
    "obstacle_gradient",
    "robot_repulsion_potential",
    "robot_repulsion_gradient",
    "target_points_potential",
    "target_points_gradient",
]


@dataclass(frozen=True)
class _AttractionField:
    smoothed_residual: np.ndarray  # s = G r on the grid, (ny, nx)
    target_norm2: float  # int phi*^2 on the grid
    value: float  # U_att on the grid


def _attraction_field(
    positions: np.ndarray,
    target_on_grid: np.ndarray,
    smoothed_target: np.ndarray,
    grid: DensityGrid,
    gamma: float,
    bandwidth: float,
) -> _AttractionField:
    n = positions.shape[0]
    area = grid.cell_area
    density = grid.deposit(positions) / (max(n, 1) * area)
    kde = grid.smooth(density, bandwidth)  # phi_tilde at the cell centres
    residual = target_on_grid - gamma * kde  # r of (53)
    value = float(area * np.sum(residual**2))
    smoothed = smoothed_target - gamma * grid.smooth(kde, bandwidth)  # G r
    return _AttractionField(smoothed, float(area * np.sum(target_on_grid**2)), value)


def attraction_potential(
    positions: ArrayLike,
    target_pdf: GMM,
    grid: DensityGrid,
    *,
    gamma: float = 1.0,
    bandwidth: float = 0.25,
) -> float:
    r"""The attractive potential (53) on a grid, unscaled.

    :math:`U_{att} = \Delta A\sum_c [\hat\wp^*(x_c) - \gamma\tilde\wp(x_c)]^2`, where
    :math:`\tilde\wp` is the Gaussian KDE (std ``bandwidth``) of the positions, computed by a
    cloud-in-cell deposit and ``gaussian_filter``.

    Parameters
    ----------
    positions : array_like, shape (N, 2)
    target_pdf : GMM
        Two-dimensional target density.
    grid : DensityGrid
    gamma, bandwidth : float

    Returns
    -------
    float
    """
    p = _as_positions(positions)
    a = grid.sample_gmm(target_pdf)
    return _attraction_field(p, a, grid.smooth(a, bandwidth), grid, gamma, bandwidth).value


def attraction_gradient(
    positions: ArrayLike,
    target_pdf: GMM,
    grid: DensityGrid,
    *,
    gamma: float = 1.0,
    bandwidth: float = 0.25,
) -> np.ndarray:
    r"""Exact gradient of :func:`attraction_potential` with respect to each position.

    :math:`\partial U_{att}/\partial y_i = -\frac{2\gamma}{N}\nabla\overline{(G r)}(y_i)`
    (bilinear interpolant of the smoothed residual).

    Returns
    -------
    ndarray, shape (N, 2)
    """
    p = _as_positions(positions)
    a = grid.sample_gmm(target_pdf)
    field = _attraction_field(p, a, grid.smooth(a, bandwidth), grid, gamma, bandwidth)
    n = max(p.shape[0], 1)
    return -(2.0 * gamma / n) * grid.interpolate_gradient(field.smoothed_residual, p)


def _obstacle_terms(
    distance: np.ndarray, rho_obstacle: float, rho_floor: float
) -> tuple[np.ndarray, np.ndarray]:
    """U_obs and dU_obs/drho for distances (n,)."""
    rho = np.maximum(distance, rho_floor)
    active = distance <= rho_obstacle
    excess = np.where(active, 1.0 / rho - 1.0 / rho_obstacle, 0.0)
    return 0.5 * excess**2, -excess / rho**2


def obstacle_potential(
    positions: ArrayLike,
    obstacle_map: OccupancyGrid,
    *,
    rho_obstacle: float = 0.3,
    rho_floor: float = 1e-3,
) -> np.ndarray:
    r"""Per-robot obstacle potential :math:`U_{obs}^i = \frac12(1/\rho_i - 1/\varrho)^2
    1(\rho_i \le \varrho)`, with :math:`\rho_i` the map's distance to the nearest occupied cell
    or the region boundary, clipped below at ``rho_floor``.

    Returns
    -------
    ndarray, shape (N,)
    """
    p = _as_positions(positions)
    value, _ = _obstacle_terms(obstacle_map.distance_to_obstacle(p), rho_obstacle, rho_floor)
    return value


def obstacle_gradient(
    positions: ArrayLike,
    obstacle_map: OccupancyGrid,
    *,
    rho_obstacle: float = 0.3,
    rho_floor: float = 1e-3,
) -> np.ndarray:
    r"""Gradient :math:`-(1/\rho - 1/\varrho)\rho^{-2}\nabla\rho` of :func:`obstacle_potential`.

    Returns
    -------
    ndarray, shape (N, 2)
    """
    p = _as_positions(positions)
    dist, dgrad = obstacle_map.distance_and_gradient(p)
    _, slope = _obstacle_terms(dist, rho_obstacle, rho_floor)
    return slope[:, None] * dgrad


@dataclass(frozen=True)
class _Pairs:
    i: np.ndarray
    j: np.ndarray
    diff: np.ndarray  # y_i - y_j, (P, 2)
    dist: np.ndarray  # (P,)


def _robot_pairs(positions: np.ndarray, radius: float, tree: cKDTree | None = None) -> _Pairs:
    if positions.shape[0] < 2:
        empty = np.zeros(0, dtype=np.intp)
        return _Pairs(empty, empty, np.zeros((0, 2)), np.zeros(0))
    tree = cKDTree(positions) if tree is None else tree
    pairs = tree.query_pairs(radius, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    diff = positions[i] - positions[j]
    return _Pairs(i, j, diff, np.sqrt(np.einsum("pk,pk->p", diff, diff)))


def _robot_terms(
    distance: np.ndarray, rho_robot: float, rho_floor: float
) -> tuple[np.ndarray, np.ndarray]:
    """U_rob (54) and dU_rob/drho for pair distances."""
    return _obstacle_terms(distance, rho_robot, rho_floor)


def robot_repulsion_potential(
    positions: ArrayLike, *, rho_robot: float = 0.1, rho_floor: float = 1e-3
) -> float:
    r"""Total robot-robot repulsion :math:`\sum_{i \ne \ell} U_{rob}^{i,\ell}` of (54)/(56),
    over ordered pairs (each unordered pair counts twice).

    Returns
    -------
    float
    """
    p = _as_positions(positions)
    pairs = _robot_pairs(p, rho_robot)
    value, _ = _robot_terms(pairs.dist, rho_robot, rho_floor)
    return float(2.0 * value.sum())


def _robot_gradient_from_pairs(
    pairs: _Pairs, n: int, rho_robot: float, rho_floor: float
) -> np.ndarray:
    _, slope = _robot_terms(pairs.dist, rho_robot, rho_floor)
    coincident = pairs.dist <= 0
    direction = pairs.diff / np.where(coincident, 1.0, pairs.dist)[:, None]
    direction[coincident] = (1.0, 0.0)  # coincident robots: push apart along x
    force = 2.0 * slope[:, None] * direction  # d/dy_i of 2 U_rob(|y_i - y_j|)
    grad = np.empty((n, 2))
    for k in range(2):
        grad[:, k] = np.bincount(pairs.i, weights=force[:, k], minlength=n) - np.bincount(
            pairs.j, weights=force[:, k], minlength=n
        )
    return grad


def robot_repulsion_gradient(
    positions: ArrayLike, *, rho_robot: float = 0.1, rho_floor: float = 1e-3
) -> np.ndarray:
    """Gradient of :func:`robot_repulsion_potential` with respect to each position.

    Returns
    -------
    ndarray, shape (N, 2)
    """
    p = _as_positions(positions)
    return _robot_gradient_from_pairs(_robot_pairs(p, rho_robot), p.shape[0], rho_robot, rho_floor)


def target_points_potential(
    positions: ArrayLike, target_points: ArrayLike, *, capture_radius: float = 0.1
) -> np.ndarray:
    r"""Per-robot target-point well :math:`\psi(d) = d^2/(2R)` (d <= R), :math:`d - R/2`
    beyond, :math:`d = \|x_i - p_i\|`.

    Returns
    -------
    ndarray, shape (N,)
    """
    p = _as_positions(positions)
    q = _as_positions(target_points, "target_points")
    d = np.linalg.norm(p - q, axis=1)
    r = capture_radius
    return np.where(d <= r, 0.5 * d**2 / r, d - 0.5 * r)


def target_points_gradient(
    positions: ArrayLike, target_points: ArrayLike, *, capture_radius: float = 0.1
) -> np.ndarray:
    """Gradient ``(x_i - p_i) / max(d_i, R)`` of :func:`target_points_potential`.

    Returns
    -------
    ndarray, shape (N, 2)
    """
    p = _as_positions(positions)
    q = _as_positions(target_points, "target_points")
    diff = p - q
    d = np.linalg.norm(diff, axis=1)
    return diff / np.maximum(d, capture_radius)[:, None]


def _kernel_self_term(step: float, bandwidth: float) -> float:
    """||K_h(. - y - delta) - K_h(. - y)||^2 for |delta| = step (2-D Gaussians)."""
    return (
        2.0 * (1.0 - math.exp(-(step**2) / (4.0 * bandwidth**2))) / (4.0 * math.pi * bandwidth**2)
    )
