"""Gaussian mixtures: the immutable, validated :class:`GMM`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from adoc_cvx.ot.gaussian import (
    _WEIGHT_TOL,
    _as_float_array,
    gaussian_pdf,
    mahalanobis_squared,
    validate_covariances,
)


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

    def mahalanobis_squared(self, points: ArrayLike) -> np.ndarray:
        """Squared Mahalanobis distance of each point to each component
        (:func:`~adoc_cvx.ot.gaussian.mahalanobis_squared`).

        Parameters
        ----------
        points : array_like, shape (m, d)

        Returns
        -------
        ndarray, shape (m, n_components)
        """
        return mahalanobis_squared(points, self.means, self.covariances)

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

    def stratified_labels(self, n: int) -> np.ndarray:
        """Component labels of ``n`` points holding every component's share exactly, to
        rounding: ``floor(n w)`` each, the remainder to the largest fractional parts (ties to
        the lower index).

        Returns
        -------
        ndarray of int, shape (n,)
            Sorted by component.
        """
        quota = int(n) * self.weights
        counts = np.floor(quota).astype(int)
        short = int(n) - int(counts.sum())
        order = np.argsort(-(quota - counts), kind="stable")
        counts[order[:short]] += 1
        return np.repeat(np.arange(self.n_components), counts)

    def sample_components(
        self, labels: np.ndarray, rng: int | np.random.Generator | None = None
    ) -> np.ndarray:
        """One point from component ``labels[i]`` for every ``i``.

        Parameters
        ----------
        labels : ndarray of int, shape (n,)
        rng : int, Generator or None

        Returns
        -------
        ndarray, shape (n, d)
        """
        gen = np.random.default_rng(rng)
        labels = np.asarray(labels, dtype=np.intp)
        chol = np.linalg.cholesky(self.covariances)
        z = gen.standard_normal((labels.shape[0], self.dim))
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
