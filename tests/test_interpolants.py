"""Tests for the private helpers of adoc_cvx.planning.interpolants that the covariance
classes rely on."""

from __future__ import annotations

import numpy as np

from adoc_cvx.planning.interpolants import _CovarianceClasses, _unique_rows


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
