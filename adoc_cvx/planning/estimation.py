"""The robots' distribution estimated on the roadmap components.

Decisions (docs/decisions.md, "planning"):

* measured feedback on the roadmap components
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from adoc_cvx.ot import GMM, wg_distance
from adoc_cvx.ot.gaussian import CHI2_2DOF_95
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

    def wg_distance(self, positions: np.ndarray) -> float:
        """WG distance (17) from the estimated robot PDF to the goal (exact, ``"emd"``)."""
        return float(wg_distance(self.gmm(positions), self.goal, solver="emd").distance)
