"""Single Gaussians: W2 (closed form), Monge maps, McCann interpolation, densities and
Mahalanobis distances."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

_WEIGHT_TOL = 1e-9

#: Quantiles of the chi-square distribution with 2 degrees of freedom: a point lies inside the
#: 95 % (99 %) ellipse of a 2-D Gaussian when its squared Mahalanobis distance is at most this.
CHI2_2DOF_95 = 5.991464547107979  # -2 ln(0.05)
CHI2_2DOF_99 = 9.210340371976182  # -2 ln(0.01)


def _as_float_array(value: ArrayLike, name: str) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} contains non-finite values (NaN or inf)")
    return array


def validate_covariances(covariances: ArrayLike, *, name: str = "covariances") -> np.ndarray:
    """Check a stack of covariance matrices and return it as a float array.

    Parameters
    ----------
    covariances : array_like, shape (n, d, d)
        Symmetric positive-definite matrices.
    name : str
        Used in error messages.

    Returns
    -------
    ndarray, shape (n, d, d)

    Raises
    ------
    ValueError
        Naming the first component that is not square, symmetric, or positive definite.
    """
    covs = _as_float_array(covariances, name)
    if covs.ndim != 3 or covs.shape[1] != covs.shape[2]:
        raise ValueError(f"{name} must have shape (n, d, d), got {covs.shape}")
    asym = np.abs(covs - np.swapaxes(covs, 1, 2)).max(axis=(1, 2), initial=0.0)
    scale = np.maximum(np.abs(covs).max(axis=(1, 2), initial=0.0), 1.0)
    bad = np.flatnonzero(asym > 1e-9 * scale)
    if bad.size:
        raise ValueError(f"{name}[{bad[0]}] is not symmetric: {covs[bad[0]].tolist()}")
    if covs.shape[0]:
        eig_min = np.linalg.eigvalsh(covs)[:, 0]
        bad = np.flatnonzero(eig_min <= 0.0)
        if bad.size:
            raise ValueError(
                f"{name}[{bad[0]}] is not positive definite "
                f"(smallest eigenvalue {eig_min[bad[0]]:.3g}): {covs[bad[0]].tolist()}"
            )
    return covs


def mahalanobis_squared(points: ArrayLike, means: ArrayLike, covariances: ArrayLike) -> np.ndarray:
    r"""Squared Mahalanobis distances of many points to many Gaussians.

    :math:`d^2_{ml} = (x_m - \mu_l)^\top \Sigma_l^{-1} (x_m - \mu_l)`. A point lies inside
    the 95 % (99 %) ellipse of a 2-D Gaussian when :math:`d^2 \le` ``CHI2_2DOF_95``
    (``CHI2_2DOF_99``).

    This is the package's one implementation of the quadratic form (arrival rule, component
    estimation, the control's component shares and :func:`gaussian_pdf` all call it); its
    arithmetic (explicit inverse, one three-operand ``einsum``) is what those callers used,
    so their results are unchanged to the bit.

    Parameters
    ----------
    points : array_like, shape (m, d)
    means : array_like, shape (L, d)
    covariances : array_like, shape (L, d, d)
        Symmetric positive definite (not checked here; see :func:`validate_covariances`).

    Returns
    -------
    ndarray, shape (m, L)

    Examples
    --------
    >>> mahalanobis_squared([[2.0, 0.0]], [[0.0, 0.0]], [4.0 * np.eye(2)]).tolist()
    [[1.0]]
    """
    x = np.atleast_2d(np.asarray(points, dtype=float))
    mu = np.atleast_2d(np.asarray(means, dtype=float))
    covs = np.asarray(covariances, dtype=float).reshape(-1, mu.shape[1], mu.shape[1])
    if x.shape[1] != mu.shape[1] or covs.shape[0] != mu.shape[0]:
        raise ValueError(
            f"shapes disagree: points {x.shape}, means {mu.shape}, covariances {covs.shape}"
        )
    prec = np.linalg.inv(covs)
    diff = x[:, None, :] - mu[None, :, :]
    return np.einsum("mli,lij,mlj->ml", diff, prec, diff)


def gaussian_pdf(points: ArrayLike, means: ArrayLike, covariances: ArrayLike) -> np.ndarray:
    """Densities of many Gaussians at many points.

    Parameters
    ----------
    points : array_like, shape (m, d)
    means : array_like, shape (n, d)
    covariances : array_like, shape (n, d, d)

    Returns
    -------
    ndarray, shape (m, n)
    """
    x = np.atleast_2d(np.asarray(points, dtype=float))
    mu = np.atleast_2d(np.asarray(means, dtype=float))
    covs = np.asarray(covariances, dtype=float).reshape(-1, mu.shape[1], mu.shape[1])
    d = mu.shape[1]
    _, logdet = np.linalg.slogdet(covs)
    maha = mahalanobis_squared(x, mu, covs)
    return np.exp(-0.5 * maha - 0.5 * logdet[None, :] - 0.5 * d * np.log(2.0 * np.pi))


def _trace_sqrt_product(covs_a: np.ndarray, covs_b: np.ndarray) -> np.ndarray:
    """tr[(A^{1/2} B A^{1/2})^{1/2}] for all pairs, shape (na, nb)."""
    d = covs_a.shape[-1]
    if d == 2:
        # tr(AB) = sum_ij A_ij B_ji as one matrix product over the flattened entries
        tr_ab = covs_a.reshape(-1, 4) @ np.swapaxes(covs_b, 1, 2).reshape(-1, 4).T
        det_a = covs_a[:, 0, 0] * covs_a[:, 1, 1] - covs_a[:, 0, 1] * covs_a[:, 1, 0]
        det_b = covs_b[:, 0, 0] * covs_b[:, 1, 1] - covs_b[:, 0, 1] * covs_b[:, 1, 0]
        delta = np.sqrt(np.clip(np.multiply.outer(det_a, det_b), 0.0, None))
        return np.sqrt(np.clip(tr_ab + 2.0 * delta, 0.0, None))
    if d == 1:
        return np.sqrt(np.multiply.outer(covs_a[:, 0, 0], covs_b[:, 0, 0]))
    vals, vecs = np.linalg.eigh(covs_a)
    sqrt_a = np.einsum("aij,aj,akj->aik", vecs, np.sqrt(np.clip(vals, 0, None)), vecs)
    inner = np.einsum("aij,bjk,akl->abil", sqrt_a, covs_b, sqrt_a)
    eig = np.linalg.eigvalsh(inner)
    return np.sqrt(np.clip(eig, 0.0, None)).sum(axis=-1)


def w2_squared(
    means_a: ArrayLike,
    covs_a: ArrayLike,
    means_b: ArrayLike,
    covs_b: ArrayLike,
) -> np.ndarray:
    r"""Squared 2-Wasserstein distances between two sets of Gaussians, eq. (16).

    :math:`W_2^2 = \|\mu_a - \mu_b\|^2 + \operatorname{tr}[\Sigma_a + \Sigma_b
    - 2(\Sigma_a^{1/2}\Sigma_b\Sigma_a^{1/2})^{1/2}]`, clamped at 0 against round-off.

    Parameters
    ----------
    means_a : array_like, shape (na, d)
    covs_a : array_like, shape (na, d, d)
    means_b : array_like, shape (nb, d)
    covs_b : array_like, shape (nb, d, d)

    Returns
    -------
    ndarray, shape (na, nb)
    """
    mu_a = np.atleast_2d(np.asarray(means_a, dtype=float))
    mu_b = np.atleast_2d(np.asarray(means_b, dtype=float))
    d = mu_a.shape[1]
    sa = np.asarray(covs_a, dtype=float).reshape(-1, d, d)
    sb = np.asarray(covs_b, dtype=float).reshape(-1, d, d)
    if sa.shape[0] != mu_a.shape[0] or sb.shape[0] != mu_b.shape[0]:
        raise ValueError(
            f"means and covariances disagree: {mu_a.shape[0]} vs {sa.shape[0]} (a), "
            f"{mu_b.shape[0]} vs {sb.shape[0]} (b)"
        )
    sq_a = np.einsum("ij,ij->i", mu_a, mu_a)
    sq_b = np.einsum("ij,ij->i", mu_b, mu_b)
    mean_term = sq_a[:, None] + sq_b[None, :] - 2.0 * (mu_a @ mu_b.T)
    tr_a = np.trace(sa, axis1=1, axis2=2)
    tr_b = np.trace(sb, axis1=1, axis2=2)
    cov_term = tr_a[:, None] + tr_b[None, :] - 2.0 * _trace_sqrt_product(sa, sb)
    return np.clip(mean_term + cov_term, 0.0, None)


def monge_map(covs0: ArrayLike, covs1: ArrayLike) -> np.ndarray:
    r"""Matrices :math:`T_i` of the optimal linear maps from :math:`N(0, \Sigma_0^i)` to
    :math:`N(0, \Sigma_1^i)`, pairwise (not all pairs).

    Parameters
    ----------
    covs0, covs1 : array_like, shape (n, d, d)

    Returns
    -------
    ndarray, shape (n, d, d)
        Symmetric positive definite with :math:`T \Sigma_0 T = \Sigma_1`.
    """
    a = np.asarray(covs0, dtype=float)
    b = np.asarray(covs1, dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"covariance stacks differ in shape: {a.shape} vs {b.shape}")
    d = a.shape[-1]
    if d == 2:
        det_a = np.linalg.det(a)
        det_b = np.linalg.det(b)
        delta = np.sqrt(det_a * det_b)
        s = np.sqrt(np.einsum("nij,nji->n", a, b) + 2.0 * delta)
        inv_a = np.linalg.inv(a)
        return (b + delta[:, None, None] * inv_a) / s[:, None, None]
    vals, vecs = np.linalg.eigh(a)
    sqrt_a = np.einsum("nij,nj,nkj->nik", vecs, np.sqrt(vals), vecs)
    isqrt_a = np.einsum("nij,nj,nkj->nik", vecs, 1.0 / np.sqrt(vals), vecs)
    inner = sqrt_a @ b @ sqrt_a
    ivals, ivecs = np.linalg.eigh(inner)
    sqrt_inner = np.einsum("nij,nj,nkj->nik", ivecs, np.sqrt(np.clip(ivals, 0, None)), ivecs)
    return isqrt_a @ sqrt_inner @ isqrt_a


def interpolate(
    means0: ArrayLike,
    covs0: ArrayLike,
    means1: ArrayLike,
    covs1: ArrayLike,
    t: ArrayLike,
) -> tuple[np.ndarray, np.ndarray]:
    r"""McCann displacement interpolation between pairs of Gaussians.

    :math:`\mu_t = (1-t)\mu_0 + t\mu_1`,
    :math:`\Sigma_t = ((1-t)I + tT)\,\Sigma_0\,((1-t)I + tT)` with ``T`` from
    :func:`monge_map`; the curve has constant speed, :math:`W_2(g_0, g_t) = t W_2(g_0, g_1)`.

    Parameters
    ----------
    means0, means1 : array_like, shape (n, d)
        Start and end means of the ``n`` pairs.
    covs0, covs1 : array_like, shape (n, d, d)
    t : array_like, shape (m,)
        Interpolation times in [0, 1].

    Returns
    -------
    means : ndarray, shape (m, n, d)
    covariances : ndarray, shape (m, n, d, d)
    """
    mu0 = np.atleast_2d(np.asarray(means0, dtype=float))
    mu1 = np.atleast_2d(np.asarray(means1, dtype=float))
    d = mu0.shape[1]
    s0 = np.asarray(covs0, dtype=float).reshape(-1, d, d)
    s1 = np.asarray(covs1, dtype=float).reshape(-1, d, d)
    times = np.atleast_1d(np.asarray(t, dtype=float))
    if mu0.shape != mu1.shape or s0.shape != s1.shape or s0.shape[0] != mu0.shape[0]:
        raise ValueError(
            f"pair shapes disagree: means {mu0.shape} / {mu1.shape}, "
            f"covariances {s0.shape} / {s1.shape}"
        )
    if np.any((times < 0) | (times > 1)):
        raise ValueError("interpolation times must lie in [0, 1]")
    tmap = monge_map(s0, s1)
    means = (1.0 - times)[:, None, None] * mu0[None] + times[:, None, None] * mu1[None]
    return means, displaced_covariances(s0[None], tmap[None], times[:, None])


def displaced_covariances(covs0: np.ndarray, tmaps: np.ndarray, t: np.ndarray) -> np.ndarray:
    r"""The covariances :math:`\Sigma_t = ((1-t)I + tT)\,\Sigma_0\,((1-t)I + tT)` of the
    McCann interpolation (:func:`interpolate`), given the Monge maps :math:`T`
    (:func:`monge_map`), symmetrised against round-off; the leading axes broadcast.

    Parameters
    ----------
    covs0, tmaps : ndarray, shape (..., d, d)
    t : ndarray, shape (...)

    Returns
    -------
    ndarray, shape (..., d, d)
    """
    t = np.asarray(t, dtype=float)[..., None, None]
    lin = (1.0 - t) * np.eye(tmaps.shape[-1]) + t * tmaps
    covs = lin @ covs0 @ lin
    return 0.5 * (covs + np.swapaxes(covs, -1, -2))
