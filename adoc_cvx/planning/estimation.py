"""The robots' distribution estimated on the roadmap components.

Decisions (docs/decisions.md, "planning"):

* measured feedback on the roadmap components
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from adoc_cvx.ot import GMM, wg_distance
from adoc_cvx.ot.gaussian import CHI2_2DOF_95, CHI2_2DOF_99
from adoc_cvx.planning.collocation import collocation_components


def estimate_component_weights(
    positions: np.ndarray,
    component_means: np.ndarray,
    collocation_spacing: float,
    goal: GMM,
    *,
    n_collocation: int,
    grid_shape: tuple[int, int],
) -> np.ndarray:
    """Weights on the roadmap components G = G_C ∪ G_f estimated from robot positions.

    A robot inside the 95% ellipse of a goal component is assigned to the nearest such goal
    (Mahalanobis); any other robot to the collocation component of its grid cell.

    Parameters
    ----------
    positions : ndarray, shape (N, 2)
    component_means : ndarray, shape (K + L, 2)
        Unused beyond its length; kept so callers pass the roadmap's components.
    collocation_spacing : float
    goal : GMM
    n_collocation : int
        K; collocation component index = row * nx + col of the (ny, nx) grid (62).
    grid_shape : tuple of int
        (ny, nx) of the collocation grid.

    Returns
    -------
    ndarray, shape (K + L,)
    """
    n = positions.shape[0]
    maha2 = goal.mahalanobis_squared(positions)
    best_goal = np.argmin(maha2, axis=1)
    in_goal = maha2[np.arange(n), best_goal] <= CHI2_2DOF_95
    ny, nx = grid_shape
    cols = np.clip(np.floor(positions[:, 0] / collocation_spacing), 0, nx - 1).astype(np.intp)
    rows = np.clip(np.floor(positions[:, 1] / collocation_spacing), 0, ny - 1).astype(np.intp)
    index = np.where(in_goal, n_collocation + best_goal, rows * nx + cols)
    counts = np.bincount(index, minlength=component_means.shape[0]).astype(float)
    return counts / n


class SwarmEstimator:
    """The robots' distribution as a GMM on the roadmap components G = G_C ∪ G_f (see
    :func:`estimate_component_weights`), and its WG distance to the goal.

    Used for ``feedback: measured``, for ADOC's restart and for the recorded WG series.
    """

    def __init__(
        self, width: float, height: float, *, spacing: float, covariance: ArrayLike, goal: GMM
    ) -> None:
        coll_means, coll_covs = collocation_components(
            width, height, spacing=spacing, covariance=covariance
        )
        self.n_collocation = coll_means.shape[0]
        self.means = np.vstack([coll_means, goal.means])
        self.covariances = np.concatenate([coll_covs, goal.covariances])
        self.goal = goal
        self.spacing = spacing
        self.grid_shape = (int(round(height / spacing)), int(round(width / spacing)))

    def gmm(self, positions: np.ndarray) -> GMM:
        """The estimated robot PDF (components with at least one robot)."""
        w = estimate_component_weights(
            positions,
            self.means,
            self.spacing,
            self.goal,
            n_collocation=self.n_collocation,
            grid_shape=self.grid_shape,
        )
        keep = w > 0
        return GMM(w[keep], self.means[keep], self.covariances[keep], normalize=True)

    def refit(self, positions: np.ndarray, reference: GMM, *, prior_count: float) -> GMM:
        """The measured PDF for ``feedback: measured`` and ADOC's restart: the robots inside
        the 99% ellipse of their component of ``reference`` re-estimate it
        (:func:`refit_mixture`); the others are binned like :meth:`gmm`. Weights are
        shares of all robots."""
        n = positions.shape[0]
        fitted = refit_mixture(positions, reference, prior_count=prior_count)
        maha2 = fitted.mahalanobis_squared(positions)
        inlier = maha2.min(axis=1) <= CHI2_2DOF_99
        if inlier.all():
            return fitted
        parts = []
        if inlier.any():
            inner = refit_mixture(positions[inlier], reference, prior_count=prior_count)
            parts.append((inner, inlier.sum() / n))
        parts.append((self.gmm(positions[~inlier]), (~inlier).sum() / n))
        return GMM(
            np.concatenate([g.weights * share for g, share in parts]),
            np.concatenate([g.means for g, _ in parts]),
            np.concatenate([g.covariances for g, _ in parts]),
            normalize=True,
        )

    def wg_distance(self, positions: np.ndarray) -> float:
        """WG distance (17) from the estimated robot PDF to the goal (exact, ``"emd"``)."""
        return float(wg_distance(self.gmm(positions), self.goal, solver="emd").distance)


_REFIT_BATCH = 1_000_000  # robot x component entries per assignment batch (memory bound)


def owner_moments(
    positions: np.ndarray,
    owner: np.ndarray,
    reference_covariances: np.ndarray,
    prior_count: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Count, sample mean and shrunk covariance of the robots of each component.

    Parameters
    ----------
    positions : ndarray, shape (N, 2)
    owner : ndarray of int, shape (N,)
        Component of each robot, in ``[0, k)``.
    reference_covariances : ndarray, shape (k, 2, 2)
        The covariances the estimates shrink toward.
    prior_count : float
        c > 0: pseudo-robots at the reference covariance.

    Returns
    -------
    count : ndarray, shape (k,)
    means : ndarray, shape (k, 2)
        Sample means (0 where a component has no robot).
    covariances : ndarray, shape (k, 2, 2)
        ``(scatter + c * reference) / (count + c)``, the scatter about the sample means
        (the reference itself where a component has no robot).
    """
    k = reference_covariances.shape[0]
    count = np.bincount(owner, minlength=k).astype(float)
    sums = np.stack([np.bincount(owner, weights=positions[:, d], minlength=k) for d in (0, 1)], 1)
    means = np.zeros((k, 2))
    has = count > 0
    means[has] = sums[has] / count[has, None]
    centred = positions - means[owner]
    scatter = np.empty((k, 2, 2))
    for a in (0, 1):
        for b in (0, 1):
            prod = centred[:, a] * centred[:, b]
            scatter[:, a, b] = np.bincount(owner, weights=prod, minlength=k)
    covs = (scatter + prior_count * reference_covariances) / (count[:, None, None] + prior_count)
    return count, means, covs


def hard_em_owner(positions: np.ndarray, reference: GMM) -> np.ndarray:
    r"""Each robot's most likely component of ``reference``, the argmax of
    :math:`\log w_k - \tfrac12 \log\det\Sigma_k - \tfrac12 (x - \mu_k)^\top \Sigma_k^{-1}
    (x - \mu_k)`, in batches (memory O(batch)).

    Parameters
    ----------
    positions : ndarray, shape (N, 2)
    reference : GMM

    Returns
    -------
    ndarray of int, shape (N,)
    """
    n = positions.shape[0]
    k = reference.n_components
    log_w = np.log(np.maximum(reference.weights, 1e-300))
    _, log_det = np.linalg.slogdet(reference.covariances)
    owner = np.empty(n, dtype=np.intp)
    batch = max(1, _REFIT_BATCH // max(k, 1))
    for lo in range(0, n, batch):
        chunk = positions[lo : lo + batch]
        score = log_w - 0.5 * log_det - 0.5 * reference.mahalanobis_squared(chunk)
        owner[lo : lo + batch] = np.argmax(score, axis=1)
    return owner


def refit_mixture(positions: np.ndarray, reference: GMM, *, prior_count: float) -> GMM:
    r"""The robots' distribution as the reference mixture re-estimated from their positions:
    one hard-EM step started at ``reference`` (the planned PDF the robots are tracking).

    Each robot is assigned to the component of largest :math:`w_k\,\mathcal N(x; \mu_k,
    \Sigma_k)`; a component's weight is its share of robots, its mean their mean, and its
    covariance their scatter shrunk toward the reference covariance,
    :math:`(S_k + c\,\Sigma_k) / (n_k + c)` with :math:`c` = ``prior_count`` pseudo-robots,
    so that a component holding one or two robots stays a proper Gaussian. Components no
    robot chose are dropped. Cost O(N K) in batches (K the reference's components).

    Parameters
    ----------
    positions : ndarray, shape (N, 2)
    reference : GMM
    prior_count : float
        c > 0.

    Returns
    -------
    GMM
    """
    n = positions.shape[0]
    owner = hard_em_owner(positions, reference)
    count, sample_means, shrunk = owner_moments(
        positions, owner, reference.covariances, prior_count
    )
    keep = count > 0
    means, covs = sample_means[keep], shrunk[keep]
    return GMM(count[keep] / n, means, covs, normalize=True)
