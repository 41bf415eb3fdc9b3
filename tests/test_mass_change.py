"""Tests for adoc_cvx.world.obstacle_mass_change (the replan check's <g, m_new - m_old>):
a closed form for one added cell, and the difference of two full ObstacleFields."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import ndtr

from adoc_cvx.world import ObstacleField, OccupancyGrid, obstacle_mass_change


def test_one_added_cell_changes_the_mass_by_its_gaussian_integral() -> None:
    res, sigma = 0.05, 0.1
    old = OccupancyGrid(np.zeros((60, 80), dtype=bool), res)
    occ = old.occupied.copy()
    occ[30, 40] = True  # cell [2.0, 2.05) x [1.5, 1.55)
    new = OccupancyGrid(occ, res)
    centre = np.array([[2.025, 1.525], [2.025 + 2 * res, 1.525 - res]])
    cov = np.repeat((sigma**2 * np.eye(2))[None], 2, axis=0)
    got = obstacle_mass_change(old, new, centre, cov, (2.0, 1.5, 2.05, 1.55))
    half = res / 2 / sigma
    on = (ndtr(half) - ndtr(-half)) ** 2
    off = (ndtr(5 * half) - ndtr(3 * half)) * (ndtr(3 * half) - ndtr(half))
    np.testing.assert_allclose(got, [on, off], rtol=1e-5)
    # removing it is the opposite change; far away nothing changes
    back = obstacle_mass_change(new, old, centre, cov, (2.0, 1.5, 2.05, 1.55))
    np.testing.assert_allclose(back, -got, rtol=1e-6)
    far = obstacle_mass_change(old, new, [[0.3, 0.3]], cov[:1], (2.0, 1.5, 2.05, 1.55))
    assert far[0] == 0.0


@pytest.mark.parametrize("seed", [0, 1])
def test_change_is_the_difference_of_two_full_fields(seed: int) -> None:
    rng = np.random.default_rng(seed)
    res = 0.05
    occ = rng.random((64, 90)) < 0.02  # sparse: fields stay below 1 (no clipping)
    old = OccupancyGrid(occ, res)
    occ2 = occ.copy()
    occ2[20:30, 40:55] = rng.random((10, 15)) < 0.3  # obstacles added and removed
    new = OccupancyGrid(occ2, res)
    bbox = (40 * res, 20 * res, 55 * res, 30 * res)
    covs = [np.diag([0.02, 0.03]), np.array([[0.04, 0.012], [0.012, 0.02]])]
    means = rng.uniform([1.0, 0.3], [3.6, 2.0], size=(200, 2))
    which = rng.integers(0, 2, 200)
    cov = np.stack(covs)[which]
    got = obstacle_mass_change(old, new, means, cov, bbox)
    brute = np.empty(200)
    for k, c in enumerate(covs):
        rows = which == k
        brute[rows] = ObstacleField(new, c).mass(means[rows]) - ObstacleField(old, c).mass(
            means[rows]
        )
    assert np.abs(brute).max() > 1e-2  # the change matters for some Gaussians
    np.testing.assert_allclose(got, brute, rtol=0.0, atol=2e-6)


def test_mass_change_rejects_other_geometry() -> None:
    a = OccupancyGrid(np.zeros((10, 10), dtype=bool), 0.1)
    b = OccupancyGrid(np.zeros((10, 12), dtype=bool), 0.1)
    with pytest.raises(ValueError, match="geometry"):
        obstacle_mass_change(a, b, [[0.5, 0.5]], np.eye(2)[None] * 0.01, (0, 0, 1, 1))
