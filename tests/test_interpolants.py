"""Tests for the private helpers of adoc_cvx.planning.interpolants that the covariance
classes rely on."""

from __future__ import annotations

import numpy as np

from adoc_cvx.planning.interpolants import _CovarianceClasses, _InterpolantStore, _unique_rows


def test_unique_rows_equal_numpy_unique_along_axis_0() -> None:
    rng = np.random.default_rng(3)
    base = rng.integers(-2, 3, size=(40, 4)).astype(float) / 4.0  # many ties per column
    rows = base[rng.integers(0, 40, 5000)]
    unique, inverse = _unique_rows(rows)
    want, want_inverse = np.unique(rows, axis=0, return_inverse=True)
    np.testing.assert_array_equal(unique, want)
    np.testing.assert_array_equal(inverse, want_inverse.reshape(-1))
    np.testing.assert_array_equal(unique[inverse], rows)


def test_class_assignment_does_not_depend_on_the_order_of_the_input() -> None:
    rng = np.random.default_rng(4)
    scale = rng.uniform(0.2, 0.6, size=(300, 2))
    covs = np.zeros((300, 2, 2))
    covs[:, 0, 0], covs[:, 1, 1] = scale[:, 0], scale[:, 1]
    ids, err = _CovarianceClasses(0.05).assign(covs)
    perm = rng.permutation(300)
    other = _CovarianceClasses(0.05)
    ids_perm, err_perm = other.assign(covs[perm])
    assert err <= 0.05 + 1e-12 and err_perm == err
    np.testing.assert_array_equal(ids_perm, ids[perm])


def _planted_store() -> tuple[_InterpolantStore, np.ndarray, np.ndarray, np.ndarray]:
    """A store over 60 edges whose interpolants repeat 40 distinct (class, mean) points,
    with the same mean under two classes planted too."""
    rng = np.random.default_rng(5)
    base_means = rng.uniform(0.0, 4.0, size=(20, 2))
    base = np.concatenate([base_means, base_means])  # the same means ...
    base_class = np.repeat([0, 1], 20)  # ... under two classes
    counts = rng.integers(0, 6, size=60)
    pick = rng.integers(0, 40, size=int(counts.sum()))
    owner = np.repeat(np.arange(60), counts)
    return (
        _InterpolantStore(owner, base[pick], base_class[pick], counts, 2),
        owner,
        base[pick],
        base_class[pick],
    )


def test_store_keeps_each_distinct_interpolant_once_and_every_edge_reads_its_own() -> None:
    store, owner, means, classes = _planted_store()
    assert len(store) == len(np.unique(np.column_stack([classes, means]), axis=0))
    assert store.n_interpolants == owner.size > len(store)
    # stored points are distinct
    assert len(np.unique(np.column_stack([store.classes, store.means]), axis=0)) == len(store)
    # every edge, in edge-major order, reads the point with its own mean and class
    counts, index = store.edge_index(np.arange(60))
    np.testing.assert_array_equal(counts, np.bincount(owner, minlength=60))
    np.testing.assert_array_equal(store.means[index], means)
    np.testing.assert_array_equal(store.classes[index], classes)
    # a per-point value summed per edge equals the sum over the repeated interpolants
    store.mass[:] = np.random.default_rng(6).uniform(size=len(store))
    direct = np.bincount(owner, weights=store.mass[index], minlength=60)
    for e in range(60):
        at = np.flatnonzero(owner == e)
        brute = sum(
            store.mass[
                np.flatnonzero(
                    np.all(store.means == means[i], axis=1) & (store.classes == classes[i])
                )[0]
            ]
            for i in at
        )
        assert direct[e] == brute


def test_store_edges_of_points_and_class_slices_match_brute_force() -> None:
    store, owner, means, classes = _planted_store()
    _, index = store.edge_index(np.arange(60))
    for c in (0, 1):
        idx, pts, _ = store.select(c, None, 0.0, 0.1)
        assert np.all(store.classes[idx] == c)
        assert idx.size == np.count_nonzero(store.classes == c)
        np.testing.assert_array_equal(pts, store.means[idx])
    some = np.array([0, 3, len(store) - 1])
    want = set(owner[np.isin(index, some)].tolist())
    assert set(store.edges_of(some).tolist()) == want


def test_edge_interpolants_are_those_of_gaussian_interpolation_bit_for_bit() -> None:
    """``_interpolants`` (one vectorised pass, the Monge map of each pair once) gives each
    edge's interior points n / T exactly as ``ot.interpolate`` of that pair at those times,
    in pair-major order, covariances only for the pairs that need them."""
    from adoc_cvx.ot import interpolate
    from adoc_cvx.planning.interpolants import _interpolants

    rng = np.random.default_rng(11)
    n = 40
    means0, means1 = rng.uniform(0, 10, (n, 2)), rng.uniform(0, 10, (n, 2))
    a, b = rng.normal(size=(n, 2, 2)), rng.normal(size=(n, 2, 2))
    covs0 = a @ a.transpose(0, 2, 1) * 0.1 + 0.05 * np.eye(2)
    covs1 = b @ b.transpose(0, 2, 1) * 0.1 + 0.05 * np.eye(2)
    steps = rng.integers(0, 9, n)
    need = rng.random(n) < 0.6
    owner, means, covs, cov_index = _interpolants(means0, covs0, means1, covs1, steps, need)
    assert np.array_equal(owner, np.repeat(np.arange(n), np.clip(steps - 1, 0, None)))
    cov_of = dict(zip(cov_index.tolist(), covs, strict=True))
    row = 0
    for p in range(n):
        if steps[p] < 2:
            continue
        t = np.arange(1, steps[p]) / steps[p]
        mu, cov = interpolate(means0[[p]], covs0[[p]], means1[[p]], covs1[[p]], t)
        for k in range(steps[p] - 1):
            assert np.array_equal(means[row], mu[k, 0])
            assert (row in cov_of) == need[p]
            if need[p]:
                assert np.array_equal(cov_of[row], cov[k, 0])
            row += 1
    assert row == owner.size
