r"""Gaussians, Gaussian mixtures and their Wasserstein geometry.

The planner works in the Wasserstein-GMM space of the paper (Section IV): robot PDFs are
Gaussian mixtures, distances between components are the closed-form 2-Wasserstein distance
(16), and intermediate PDFs along a transport are McCann displacement interpolants.

Symbols
-------
=================================  ==========================================
paper                              code
=================================  ==========================================
:math:`\omega`, :math:`g`            ``GMM.weights``, components of ``GMM``
:math:`\mu`, :math:`\Sigma`          ``means``, ``covariances``
:math:`W_2(g_1, g_2)^2` (16)         :func:`w2_squared`
:math:`g_{\iota j}^n` (after 52)     :func:`interpolate`
=================================  ==========================================

In two dimensions (what the planner uses) every matrix square root is in closed form:
for SPD ``A``, ``B`` with :math:`\delta = \sqrt{\det A \det B}` and
:math:`s = \sqrt{\operatorname{tr}(AB) + 2\delta}`,
:math:`\operatorname{tr}(A^{1/2} B A^{1/2})^{1/2} = s` and the optimal (Monge) map from
:math:`N(\cdot, A)` to :math:`N(\cdot, B)` is :math:`T = (B + \delta A^{-1}) / s`
(Cayley–Hamilton gives :math:`TAT = B`). Other dimensions use batched eigendecompositions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "GMM",
    "w2_squared",
    "monge_map",
    "interpolate",
    "validate_covariances",
    "gaussian_pdf",
]

_WEIGHT_TOL = 1e-9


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


@dataclass(frozen=True, init=False)
class GMM:
    """A validated, immutable Gaussian mixture.

    Parameters
    ----------
    weights : array_like, shape (n,)
        Non-negative, summing to 1 within 1e-9 (pass ``normalize=True`` to rescale instead).
    means : array_like, shape (n, d)
    covariances : array_like, shape (n, d, d)
        Symmetric positive definite.
    normalize : bool, keyword-only
        Divide the weights by their sum instead of requiring them to sum to one.

    Examples
    --------
    >>> g = GMM([0.5, 0.5], [[0.0, 0.0], [2.0, 0.0]], [np.eye(2), np.eye(2)])
    >>> g.n_components
    2
    """

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray

    def __init__(
        self,
        weights: ArrayLike,
        means: ArrayLike,
        covariances: ArrayLike,
        *,
        normalize: bool = False,
    ) -> None:
        w = _as_float_array(weights, "weights")
        mu = _as_float_array(means, "means")
        if w.ndim != 1:
            raise ValueError(f"weights must be one-dimensional, got shape {w.shape}")
        if mu.ndim != 2:
            raise ValueError(f"means must have shape (n, d), got {mu.shape}")
        if mu.shape[0] != w.shape[0]:
            raise ValueError(
                f"weights has {w.shape[0]} components but means has {mu.shape[0]} rows"
            )
        if w.shape[0] == 0:
            raise ValueError("a GMM needs at least one component")
        covs = validate_covariances(covariances)
        if covs.shape[0] != w.shape[0] or covs.shape[1] != mu.shape[1]:
            raise ValueError(
                f"covariances has shape {covs.shape}; expected ({w.shape[0]}, "
                f"{mu.shape[1]}, {mu.shape[1]}) to match weights and means"
            )
        negative = np.flatnonzero(w < 0)
        if negative.size:
            raise ValueError(f"weights[{negative[0]}] = {w[negative[0]]} is negative")
        total = w.sum()
        if normalize:
            if total <= 0:
                raise ValueError("cannot normalise weights that sum to zero")
            w = w / total
        elif abs(total - 1.0) > _WEIGHT_TOL:
            raise ValueError(
                f"weights sum to {total!r}, not 1 (tolerance {_WEIGHT_TOL}); "
                "pass normalize=True to rescale them"
            )
        for name, arr in (("weights", w), ("means", mu), ("covariances", covs)):
            arr = np.array(arr, dtype=float, copy=True)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GMM):
            return NotImplemented
        return (
            np.array_equal(self.weights, other.weights)
            and np.array_equal(self.means, other.means)
            and np.array_equal(self.covariances, other.covariances)
        )

    def __hash__(self) -> int:
        return hash((self.weights.tobytes(), self.means.tobytes(), self.covariances.tobytes()))

    @property
    def n_components(self) -> int:
        """Number of components."""
        return int(self.weights.shape[0])

    @property
    def dim(self) -> int:
        """Dimension of the space."""
        return int(self.means.shape[1])

    def pdf(self, x: ArrayLike) -> np.ndarray:
        """Evaluate the mixture density.

        Parameters
        ----------
        x : array_like, shape (m, d) or (d,)

        Returns
        -------
        ndarray, shape (m,) (a scalar array for a single point)
        """
        points = np.asarray(x, dtype=float)
        single = points.ndim == 1
        points = np.atleast_2d(points)
        dens = gaussian_pdf(points, self.means, self.covariances) @ self.weights
        return dens[0] if single else dens

    def sample(self, n: int, rng: int | np.random.Generator | None = None) -> np.ndarray:
        """Draw ``n`` points.

        Parameters
        ----------
        n : int
        rng : int, Generator or None
            Seed or generator (resolved with :func:`numpy.random.default_rng`).

        Returns
        -------
        ndarray, shape (n, d)
        """
        gen = np.random.default_rng(rng)
        labels = gen.choice(self.n_components, size=int(n), p=self.weights)
        chol = np.linalg.cholesky(self.covariances)
        z = gen.standard_normal((int(n), self.dim))
        return self.means[labels] + np.einsum("nij,nj->ni", chol[labels], z)

    def prune(self, threshold: float) -> GMM:
        """Drop components whose weight is below ``threshold`` and renormalise.

        Raises
        ------
        ValueError
            If every weight is below the threshold.
        """
        keep = self.weights >= threshold
        if not keep.any():
            raise ValueError(
                f"prune threshold {threshold} removes every component "
                f"(largest weight {self.weights.max():.3g})"
            )
        return GMM(self.weights[keep], self.means[keep], self.covariances[keep], normalize=True)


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
    prec = np.linalg.inv(covs)
    _, logdet = np.linalg.slogdet(covs)
    diff = x[:, None, :] - mu[None, :, :]
    maha = np.einsum("mni,nij,mnj->mn", diff, prec, diff)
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
    eye = np.eye(d)
    means = (1.0 - times)[:, None, None] * mu0[None] + times[:, None, None] * mu1[None]
    lin = (1.0 - times)[:, None, None, None] * eye + times[:, None, None, None] * tmap[None]
    covs = lin @ s0[None] @ lin
    covs = 0.5 * (covs + np.swapaxes(covs, -1, -2))
    return means, covs
