"""Tests for adoc_cvx.gmm: closed forms, POT cross-checks, metric properties, validation."""

from __future__ import annotations

import numpy as np
import ot
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from adoc_cvx.ot import (
    GMM,
    gaussian_pdf,
    interpolate,
    mahalanobis_squared,
    monge_map,
    w2_squared,
)


def random_spd(rng: np.random.Generator, n: int, d: int = 2) -> np.ndarray:
    a = rng.normal(size=(n, d, d))
    return a @ np.swapaxes(a, 1, 2) + 0.05 * np.eye(d)


@pytest.mark.parametrize("d", [1, 2, 3])
def test_w2_squared_matches_pot(d: int) -> None:
    rng = np.random.default_rng(d)
    ma, mb = rng.normal(size=(6, d)), rng.normal(size=(5, d))
    sa, sb = random_spd(rng, 6, d), random_spd(rng, 5, d)
    got = w2_squared(ma, sa, mb, sb)
    ref = np.array(
        [
            [
                float(ot.gaussian.bures_wasserstein_distance(ma[i], mb[j], sa[i], sb[j])) ** 2
                for j in range(5)
            ]
            for i in range(6)
        ]
    )
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-10)


def test_w2_equal_covariances_is_squared_mean_distance() -> None:
    rng = np.random.default_rng(1)
    cov = random_spd(rng, 1)[0]
    ma, mb = rng.normal(size=(4, 2)), rng.normal(size=(3, 2))
    got = w2_squared(ma, np.repeat(cov[None], 4, 0), mb, np.repeat(cov[None], 3, 0))
    ref = ((ma[:, None, :] - mb[None, :, :]) ** 2).sum(-1)
    np.testing.assert_allclose(got, ref, atol=1e-12)


def test_w2_commuting_covariances_closed_form() -> None:
    # diagonal covariances commute: W2^2 = |m|^2 + sum (sqrt(a_i) - sqrt(b_i))^2
    a = np.diag([0.3, 2.0])
    b = np.diag([1.5, 0.4])
    m = np.array([1.0, -2.0])
    ref = m @ m + ((np.sqrt(np.diag(a)) - np.sqrt(np.diag(b))) ** 2).sum()
    got = w2_squared(np.zeros((1, 2)), a[None], m[None], b[None])[0, 0]
    assert got == pytest.approx(ref, rel=1e-12)


def test_w2_standard_normals_is_mean_norm() -> None:
    m = np.array([[3.0, 4.0]])
    assert np.sqrt(w2_squared(np.zeros((1, 2)), np.eye(2)[None], m, np.eye(2)[None]))[0, 0] == (
        pytest.approx(5.0)
    )


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_w2_metric_properties(seed: int) -> None:
    rng = np.random.default_rng(seed)
    means = rng.normal(scale=3.0, size=(3, 2))
    covs = random_spd(rng, 3)
    d2 = w2_squared(means, covs, means, covs)
    np.testing.assert_allclose(d2, d2.T, atol=1e-9)
    np.testing.assert_allclose(np.diag(d2), 0.0, atol=1e-9)
    d = np.sqrt(d2)
    assert d[0, 2] <= d[0, 1] + d[1, 2] + 1e-9


def test_w2_is_clamped_nonnegative() -> None:
    cov = np.array([[1e-8, 0.0], [0.0, 1e-8]])
    m = np.zeros((1, 2))
    assert w2_squared(m, cov[None], m, cov[None])[0, 0] >= 0.0


def test_w2_rejects_mismatched_shapes() -> None:
    with pytest.raises(ValueError, match="disagree"):
        w2_squared(np.zeros((2, 2)), np.eye(2)[None], np.zeros((1, 2)), np.eye(2)[None])


def test_monge_map_pushes_covariance() -> None:
    rng = np.random.default_rng(5)
    for d in (2, 3):
        a, b = random_spd(rng, 7, d), random_spd(rng, 7, d)
        t = monge_map(a, b)
        np.testing.assert_allclose(t @ a @ t, b, atol=1e-9)
        np.testing.assert_allclose(t, np.swapaxes(t, 1, 2), atol=1e-9)
        assert np.all(np.linalg.eigvalsh(t) > 0)


@pytest.mark.parametrize("d", [2, 3])
def test_interpolation_is_constant_speed_geodesic(d: int) -> None:
    rng = np.random.default_rng(11 + d)
    n = 5
    m0, m1 = rng.normal(size=(n, d)), rng.normal(size=(n, d)) * 3
    s0, s1 = random_spd(rng, n, d), random_spd(rng, n, d)
    times = np.array([0.0, 0.25, 0.6, 1.0])
    means, covs = interpolate(m0, s0, m1, s1, times)
    assert means.shape == (4, n, d) and covs.shape == (4, n, d, d)
    np.testing.assert_allclose(means[0], m0)
    np.testing.assert_allclose(covs[-1], s1, atol=1e-9)
    total = np.sqrt(np.diag(w2_squared(m0, s0, m1, s1)))
    for k, t in enumerate(times):
        from_start = np.sqrt(np.diag(w2_squared(m0, s0, means[k], covs[k])))
        to_end = np.sqrt(np.diag(w2_squared(means[k], covs[k], m1, s1)))
        np.testing.assert_allclose(from_start, t * total, atol=1e-6)
        np.testing.assert_allclose(to_end, (1 - t) * total, atol=1e-6)


def test_interpolate_rejects_times_outside_unit_interval() -> None:
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        interpolate(np.zeros((1, 2)), np.eye(2)[None], np.ones((1, 2)), np.eye(2)[None], [1.5])


def test_gmm_validation_messages() -> None:
    eye = np.eye(2)
    with pytest.raises(ValueError, match=r"weights\[1\].*negative"):
        GMM([1.5, -0.5], [[0, 0], [1, 1]], [eye, eye])
    with pytest.raises(ValueError, match="sum to"):
        GMM([0.5, 0.6], [[0, 0], [1, 1]], [eye, eye])
    with pytest.raises(ValueError, match=r"covariances\[1\] is not positive definite"):
        GMM([0.5, 0.5], [[0, 0], [1, 1]], [eye, -eye])
    with pytest.raises(ValueError, match=r"covariances\[0\] is not symmetric"):
        GMM([1.0], [[0, 0]], [[[1.0, 0.5], [0.0, 1.0]]])
    with pytest.raises(ValueError, match="means has 1 rows"):
        GMM([0.5, 0.5], [[0, 0]], [eye, eye])
    with pytest.raises(ValueError, match="non-finite"):
        GMM([1.0], [[np.nan, 0]], [eye])
    g = GMM([1.0, 3.0], [[0, 0], [1, 1]], [eye, eye], normalize=True)
    np.testing.assert_allclose(g.weights, [0.25, 0.75])


def test_gmm_is_immutable() -> None:
    g = GMM([1.0], [[0.0, 0.0]], [np.eye(2)])
    with pytest.raises(ValueError):
        g.means[0, 0] = 3.0
    with pytest.raises(AttributeError):
        g.weights = np.array([1.0])  # type: ignore[misc]


def test_gmm_pdf_integrates_to_one_and_matches_scipy() -> None:
    from scipy.stats import multivariate_normal

    cov = np.array([[0.5, 0.2], [0.2, 0.3]])
    g = GMM([0.3, 0.7], [[0.0, 0.0], [2.0, 1.0]], [np.eye(2), cov])
    pts = np.random.default_rng(0).normal(size=(20, 2))
    ref = 0.3 * multivariate_normal([0, 0], np.eye(2)).pdf(pts) + 0.7 * multivariate_normal(
        [2, 1], cov
    ).pdf(pts)
    np.testing.assert_allclose(g.pdf(pts), ref, rtol=1e-12)
    xs = np.linspace(-8, 10, 361)
    xx, yy = np.meshgrid(xs, xs)
    dens = g.pdf(np.column_stack([xx.ravel(), yy.ravel()]))
    assert dens.sum() * (xs[1] - xs[0]) ** 2 == pytest.approx(1.0, abs=1e-4)
    assert gaussian_pdf(pts, g.means, g.covariances).shape == (20, 2)


def test_gmm_sample_moments_and_determinism() -> None:
    cov = np.array([[0.5, 0.2], [0.2, 0.3]])
    g = GMM([0.25, 0.75], [[0.0, 0.0], [4.0, 1.0]], [np.eye(2), cov])
    x = g.sample(200_000, rng=3)
    mean = 0.25 * g.means[0] + 0.75 * g.means[1]
    np.testing.assert_allclose(x.mean(0), mean, atol=0.02)
    np.testing.assert_array_equal(g.sample(10, rng=7), g.sample(10, rng=7))


def test_gmm_prune_renormalises() -> None:
    eye = np.eye(2)
    g = GMM([0.6, 0.39, 0.01], [[0, 0], [1, 1], [2, 2]], [eye, eye, eye])
    p = g.prune(0.05)
    assert p.n_components == 2
    np.testing.assert_allclose(p.weights, np.array([0.6, 0.39]) / 0.99)
    with pytest.raises(ValueError, match="removes every component"):
        g.prune(0.9)


def test_gmm_equality_is_by_value() -> None:
    a = GMM([0.5, 0.5], [[0.0, 0.0], [1.0, 1.0]], [np.eye(2), np.eye(2)])
    b = GMM([0.5, 0.5], [[0.0, 0.0], [1.0, 1.0]], [np.eye(2), np.eye(2)])
    c = GMM([0.5, 0.5], [[0.0, 0.0], [1.0, 2.0]], [np.eye(2), np.eye(2)])
    assert a == b and hash(a) == hash(b)
    assert a != c


@pytest.mark.parametrize("d", [1, 2, 3])
def test_mahalanobis_squared_matches_the_per_point_formula(d: int) -> None:
    """(x - mu)^T Sigma^-1 (x - mu), point by point with a linear solve; the GMM method and
    the densities use the same numbers."""
    rng = np.random.default_rng(d)
    covs = random_spd(rng, 4, d)
    means = rng.normal(size=(4, d))
    points = 3.0 * rng.normal(size=(25, d))
    got = mahalanobis_squared(points, means, covs)
    expected = np.array(
        [
            [(x - m) @ np.linalg.solve(c, x - m) for m, c in zip(means, covs, strict=True)]
            for x in points
        ]
    )
    assert got.shape == (25, 4)
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-12)
    g = GMM(np.full(4, 0.25), means, covs)
    np.testing.assert_array_equal(g.mahalanobis_squared(points), got)
    _, logdet = np.linalg.slogdet(covs)
    density = np.exp(-0.5 * got - 0.5 * logdet - 0.5 * d * np.log(2 * np.pi))
    np.testing.assert_array_equal(gaussian_pdf(points, means, covs), density)


def test_mahalanobis_squared_closed_forms() -> None:
    """Isotropic: |x - mu|^2 / s^2; diagonal: sum of squared standardised coordinates; the
    mean itself is at distance 0."""
    got = mahalanobis_squared([[3.0, 4.0], [0.0, 0.0]], [[0.0, 0.0]], [4.0 * np.eye(2)])
    np.testing.assert_allclose(got, [[25.0 / 4.0], [0.0]], rtol=1e-15)
    diag = mahalanobis_squared([[1.0, 2.0]], [[0.0, 0.0]], [np.diag([0.25, 16.0])])
    np.testing.assert_allclose(diag, [[4.0 + 0.25]], rtol=1e-15)
    with pytest.raises(ValueError, match="shapes disagree"):
        mahalanobis_squared(np.zeros((3, 2)), np.zeros((2, 3)), np.stack([np.eye(3)] * 2))


def test_stratified_labels_hold_every_share_to_rounding() -> None:
    rng = np.random.default_rng(0)
    for _ in range(50):
        k = int(rng.integers(1, 7))
        weights = rng.dirichlet(np.ones(k))
        gmm = GMM(weights, rng.normal(size=(k, 2)), np.tile(np.eye(2), (k, 1, 1)))
        n = int(rng.integers(1, 2000))
        labels = gmm.stratified_labels(n)
        counts = np.bincount(labels, minlength=k)
        assert labels.shape == (n,) and counts.sum() == n
        assert np.all(np.abs(counts - n * gmm.weights) < 1.0)
        # largest remainder: every count is floor or ceil, the ceilings go to larger remainders
        frac = n * gmm.weights - np.floor(n * gmm.weights)
        up = counts > np.floor(n * gmm.weights)
        if up.any() and (~up).any():
            assert frac[up].min() >= frac[~up].max() - 1e-12


def test_sample_components_draws_from_the_given_components() -> None:
    gmm = GMM([0.5, 0.5], [[0.0, 0.0], [10.0, 0.0]], [np.eye(2), 0.25 * np.eye(2)])
    labels = np.repeat([0, 1], 4000)
    pts = gmm.sample_components(labels, 1)
    np.testing.assert_allclose(pts[:4000].mean(axis=0), [0.0, 0.0], atol=0.06)
    np.testing.assert_allclose(pts[4000:].mean(axis=0), [10.0, 0.0], atol=0.03)
    np.testing.assert_allclose(np.cov(pts[4000:].T), 0.25 * np.eye(2), atol=0.02)
    np.testing.assert_array_equal(pts, gmm.sample_components(labels, 1))  # seeded
