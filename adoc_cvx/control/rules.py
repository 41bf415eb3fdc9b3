"""The control rules beyond the paper (decisions 10-10d of :mod:`adoc_cvx.control`).

Where the literal potential (53) gives no useful pull, robots follow a far field instead:

* **far field** (10): robots where the smoothed target density is below
  ``far_field_fraction`` of its peak head for the component of largest responsibility
  under the widened, deficit-weighted target (:func:`_far_field_log_gradient`);
* **surplus** (10b): the outermost robots of an over-filled component
  (:func:`_surplus_robots`) do the same;
* **shortest paths** (10c): they follow the coarse grid's shortest path to that component's
  mean unless the next stretch is free (:class:`_FarFieldRouter`);
* **final target** (10d): when the target is the goal itself, a component counts as filled
  only by the robots inside its 99 % ellipse (:func:`_deficit_target`).

Robots are assigned to components by squared Mahalanobis distance, computed once per step
(:func:`_component_shares`).

Decisions (docs/decisions.md, "control"):

10. far-field rule for stragglers
10b. surplus robots are sent on
10c. far field along shortest paths
10d. final target is filled from inside
"""

from __future__ import annotations

import numpy as np

from adoc_cvx.control.params import APFParams
from adoc_cvx.ot import GMM
from adoc_cvx.planning import GridPathPlanner
from adoc_cvx.world import OccupancyGrid

__all__: list[str] = []  # internal to the controller; the package exports nothing from here

_LINE_OF_SIGHT_KM = 2.0


def _component_shares(
    positions: np.ndarray, target: GMM
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each robot's nearest target component (smallest Mahalanobis distance), that squared
    distance, and the share of robots per component.

    Returns
    -------
    nearest : ndarray of int, shape (N,)
    mahalanobis2 : ndarray, shape (N,)
    share : ndarray, shape (C,)
    """
    maha = target.mahalanobis_squared(positions)
    nearest = np.argmin(maha, axis=1)
    share = np.bincount(nearest, minlength=target.n_components) / positions.shape[0]
    return nearest, maha[np.arange(positions.shape[0]), nearest], share


#: With a final target a robot fills a component only inside its 99 % ellipse (the chi^2_2
#: quantile), so a crowd stuck just outside a component does not make it look full. The
#: rounded 9.2103, not ``adoc_cvx.ot.gaussian.CHI2_2DOF_99`` (9.21034...): a robot with a
#: squared distance in between would count differently, so the value is kept as it was.
_FILLED_MAHALANOBIS2 = 9.2103


def _deficit_target(
    positions: np.ndarray,
    target: GMM,
    *,
    inside_only: bool = False,
    shares: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> GMM:
    """The target re-weighted by how much of each component is still unfilled.

    Robots are assigned to the component of smallest Mahalanobis distance (with
    ``inside_only``, counted only inside its 99 % ellipse); component c keeps weight
    max(w_c - share_c, 0). When nothing is unfilled the target itself is returned.
    ``shares`` is :func:`_component_shares` of the same positions and target, if already
    computed this step.
    """
    nearest, maha, share = _component_shares(positions, target) if shares is None else shares
    if inside_only:
        inside = maha <= _FILLED_MAHALANOBIS2
        share = np.bincount(nearest[inside], minlength=target.n_components) / positions.shape[0]
    deficit = np.clip(target.weights - share, 0.0, None)
    if deficit.sum() <= 1e-12:
        return target
    return GMM(deficit, target.means, target.covariances, normalize=True)


def _surplus_robots(
    positions: np.ndarray,
    target: GMM,
    *,
    tolerance: float,
    shares: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Indices of the surplus robots (decision 10b): for every target component holding
    more than its weight plus ``tolerance`` of the robots (nearest by Mahalanobis distance),
    the outermost robots beyond that share, farthest first. Sorted ascending. ``shares`` as
    for :func:`_deficit_target`."""
    n = positions.shape[0]
    nearest, maha, share = _component_shares(positions, target) if shares is None else shares
    excess = np.floor((share - target.weights - tolerance) * n + 1e-9).astype(np.intp)
    excess = np.clip(excess, 0, None)
    if not excess.any():
        return np.zeros(0, dtype=np.intp)
    order = np.lexsort((-maha, nearest))  # by component, outermost first
    counts = np.bincount(nearest, minlength=target.n_components)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    rank = np.arange(n) - starts[nearest[order]]
    return np.sort(order[rank < excess[nearest[order]]])


def _far_field_log_gradient(
    points: np.ndarray, target: GMM, bandwidth: float
) -> tuple[np.ndarray, np.ndarray]:
    """Gradient of log sum_c w_c N(x; mu_c, Sigma_c + bandwidth^2 I), shape (n, 2), and the
    component of largest responsibility, shape (n,). Log-space responsibilities, so both are
    defined at any distance from the target.

    The squared Mahalanobis distances here are a by-product of the gradient's
    precision-weighted differences, ``d . (P d)``; :func:`adoc_cvx.ot.mahalanobis_squared`
    sums the same quadratic form in another order (``d_i P_ij d_j``), which differs in the
    last bits, so it is not used here: the robots' positions would change (measured: by up
    to 0.7 km after 500 PDF-APF steps on the paper scenario, the differences grow)."""
    covs = target.covariances + bandwidth**2 * np.eye(2)
    prec = np.linalg.inv(covs)
    diff = points[:, None, :] - target.means[None, :, :]
    pull = -np.einsum("cij,ncj->nci", prec, diff)
    maha = -np.einsum("nci,nci->nc", diff, pull)
    _, logdet = np.linalg.slogdet(covs)
    log_r = np.log(np.maximum(target.weights, 1e-300))[None, :] - 0.5 * (maha + logdet[None, :])
    log_r -= log_r.max(axis=1, keepdims=True)
    resp = np.exp(log_r)
    resp /= resp.sum(axis=1, keepdims=True)
    return np.einsum("nc,nci->ni", resp, pull), np.argmax(resp, axis=1)


def _unit(vectors: np.ndarray) -> np.ndarray:
    """Rows scaled to unit length; zero rows stay zero."""
    norm = np.linalg.norm(vectors, axis=1, keepdims=True)
    return np.where(norm > 0, vectors / np.maximum(norm, 1e-300), 0.0)


def _far_field_direction(points: np.ndarray, target: GMM, bandwidth: float) -> np.ndarray:
    """Unit vectors along the gradient of log sum_c w_c N(x; mu_c, Sigma_c + bandwidth^2 I),
    shape (n, 2); zero where the gradient vanishes."""
    return _unit(_far_field_log_gradient(points, target, bandwidth)[0])


class _FarFieldRouter:
    """Unit directions of far-field robots (decisions 10, 10c), with the coarse-grid shortest
    paths kept between steps.

    Parameters
    ----------
    params : APFParams
        Uses ``far_field_bandwidth``, ``far_field_grid`` and ``rho_obstacle`` (the paths' soft
        clearance).
    """

    def __init__(self, params: APFParams) -> None:
        self.params = params
        self._paths: GridPathPlanner | None = None

    def directions(
        self, points: np.ndarray, target: GMM, obstacle_map: OccupancyGrid
    ) -> np.ndarray:
        """Toward the component of largest deficit-weighted responsibility, along a shortest
        path of the coarse grid of ``obstacle_map`` (or straight along the log-gradient when
        ``far_field_grid`` is 0).

        Parameters
        ----------
        points : ndarray, shape (n, 2)
            Positions of the far-field robots.
        target : GMM
            The deficit-weighted target (:func:`_deficit_target`).
        obstacle_map : OccupancyGrid

        Returns
        -------
        ndarray, shape (n, 2)
            Unit vectors (zero where no direction is defined).
        """
        prm = self.params
        log_grad, component = _far_field_log_gradient(points, target, prm.far_field_bandwidth)
        if prm.far_field_grid <= 0:
            return _unit(log_grad)
        paths = self._paths
        if paths is None:
            paths = GridPathPlanner(
                target.means, resolution=prm.far_field_grid, clearance=prm.rho_obstacle
            )
            self._paths = paths
        paths.set_goals(target.means)
        paths.update(obstacle_map)
        # where the next stretch toward the component is in the open, go straight (the grid's
        # 8 directions would zigzag); elsewhere follow the shortest path
        clear = paths.line_of_sight(points, target.means[component], max_length=_LINE_OF_SIGHT_KM)
        direction = _unit(log_grad)
        hidden = ~clear
        if hidden.any():
            ways = paths.waypoints(points[hidden], component[hidden], keep_lanes=False)
            direction[hidden] = _unit(ways - points[hidden])
        return direction
