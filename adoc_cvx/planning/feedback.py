r"""Measured feedback: the start of a replan, from the planned PDF and the robots' positions.

At a replan under ``feedback: measured`` the robots are split among the components of the
planned PDF :math:`\varphi_k` they track by one hard-EM step (each robot to its most likely
component, :func:`~adoc_cvx.planning.estimation.refit_mixture`). A component c is then
re-planned from where its robots are (their mean and scatter) only when following the plan
would cost them a detour: with :math:`g(a, b)` the geodesic distance on a coarse grid of
:math:`m_k` and :math:`V(x) = \min_l g(x, \mu_{f,l})` the distance to the nearest goal,

.. math::  \delta_c = g(\bar x_c, \mu_c) + V(\mu_c) - V(\bar x_c) \ \ge 0

is the extra length of going through :math:`\mu_c` on the way to the goal. Robots that lag
behind the plan on its route have :math:`\delta_c \approx 0` (the tracking law brings them
on; re-planning from behind them would only move the plan backward), robots ahead of it have
:math:`\delta_c = 2 g`, and robots pushed off the route (a wall found, a jam) have a
positive :math:`\delta_c`. The robots of c are re-planned from where they are when
:math:`\delta_c` exceeds the tolerance

.. math::  \tau_c = \tau + 0.1\, g(\bar x_c, \mu_c) + 2\,r + 3 \sqrt{\lambda_{\max}(S_c) / n_c}

(``feedback_tolerance`` τ, the 8-connected grid's excess length, two coarse cells r, three
standard errors of the robots' mean). Only those robots move: a new component at their
mean and scatter carries their share :math:`s_c`, and the planned component keeps the rest
of its weight, :math:`\max(w_c - s_c, 0)`, where it was planned; every other component keeps
its planned weight (the start is renormalised when some :math:`s_c > w_c`). The shares of the
hard-EM split are never used on their own: under the tracking law the robots of a component
lag toward the component behind it and share the robots of coincident components (a split
the LP just made) unevenly, so the shares are biased where nothing is wrong (module notes of
the decision). When nothing moves the replan starts from the planned PDF itself. (ADOC's
restart, once the plan has reached :math:`\varphi_f`, still starts from the refit PDF.)

Decisions (docs/decisions.md, "planning"):

* measured feedback replans only the components the robots left the route of
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csgraph

from adoc_cvx.ot import GMM
from adoc_cvx.planning.estimation import hard_em_owner, owner_moments
from adoc_cvx.planning.grid_paths import coarse_occupancy, grid_graph
from adoc_cvx.world import OccupancyGrid

__all__ = ["FeedbackStart", "RouteGeodesics", "measured_start"]

#: the 8-connected grid's paths exceed the straight line by up to 8.2 %
_GRID_EXCESS = 0.1
#: standard errors of a mean that count as sampling noise
_STANDARD_ERRORS = 3.0


class RouteGeodesics:
    """Geodesic distances on a coarse grid of a map (blocked where any map cell is occupied),
    cached per map object.

    Parameters
    ----------
    resolution : float
        Coarse cell side (km), rounded to a whole number of map cells.
    """

    def __init__(self, resolution: float = 0.25) -> None:
        self.resolution = float(resolution)
        self._map: OccupancyGrid | None = None

    def _update(self, obstacle_map: OccupancyGrid) -> None:
        if obstacle_map is self._map:
            return
        self._blocked, self._res = coarse_occupancy(obstacle_map, self.resolution)
        self._origin = obstacle_map.origin
        self._shape = self._blocked.shape
        self._map = obstacle_map

    @property
    def cell_size(self) -> float:
        """The coarse cell side of the last map (km)."""
        return self._res

    def _cells(self, points: np.ndarray) -> np.ndarray:
        cy, cx = self._shape
        c = np.clip(((points[:, 0] - self._origin[0]) / self._res).astype(np.intp), 0, cx - 1)
        r = np.clip(((points[:, 1] - self._origin[1]) / self._res).astype(np.intp), 0, cy - 1)
        return r * cx + c

    def distances(
        self, obstacle_map: OccupancyGrid, sources: np.ndarray, targets: np.ndarray
    ) -> np.ndarray:
        """Geodesic distance (km) from every source point to every target point; the cells of
        both are kept open (a point in free space may share a coarse cell with a wall).

        Parameters
        ----------
        obstacle_map : OccupancyGrid
        sources : ndarray, shape (S, 2)
        targets : ndarray, shape (T, 2)

        Returns
        -------
        ndarray, shape (S, T)
            ``inf`` where no free path joins them.
        """
        self._update(obstacle_map)
        src, dst = self._cells(sources), self._cells(targets)
        routable = self._blocked.copy()
        routable.flat[np.concatenate([src, dst])] = False
        graph = grid_graph(routable, self._res)
        unique, inverse = np.unique(src, return_inverse=True)
        dist = csgraph.dijkstra(graph, directed=False, indices=unique)
        return dist[inverse][:, dst]


@dataclass(frozen=True)
class FeedbackStart:
    """The start of a replan under measured feedback.

    Attributes
    ----------
    pdf : GMM
        The planned components (those re-planned with the rest of their weight, where it
        is positive) followed by one measured component per re-planned one; the planned PDF
        itself when ``replaced`` is False.
    replaced : bool
        Some component was re-planned from its robots.
    detour : ndarray, shape (K,)
        :math:`\\delta_c` (km) of every planned component (0 for components no robot chose).
    tolerance : ndarray, shape (K,)
        :math:`\\tau_c` (km).
    moved : ndarray of bool, shape (K,)
        Components whose robots were re-planned from where they are.
    share : ndarray, shape (K,)
        :math:`s_c`, the robots' share of every planned component (hard-EM split).
    """

    pdf: GMM
    replaced: bool
    detour: np.ndarray
    tolerance: np.ndarray
    moved: np.ndarray
    share: np.ndarray


# long: one pass of the rule of the module notes, kept in one place to read against them
def measured_start(
    positions: np.ndarray,
    plan: GMM,
    goal: GMM,
    obstacle_map: OccupancyGrid,
    geodesics: RouteGeodesics,
    *,
    tolerance: float,
    prior_count: float,
) -> FeedbackStart:
    """The start of a replan from the planned PDF ``plan`` and the robots' ``positions``.

    Parameters
    ----------
    positions : ndarray, shape (N, 2)
    plan : GMM
        :math:`\\varphi_k`, the planned PDF the robots track (:math:`\\varphi_f` once the plan
        has reached the goal).
    goal : GMM
        :math:`\\varphi_f`.
    obstacle_map : OccupancyGrid
        :math:`m_k`.
    geodesics : RouteGeodesics
    tolerance : float
        τ of the module notes (km), >= 0.
    prior_count : float
        Pseudo-robots shrinking a measured covariance toward the planned one, > 0.

    Returns
    -------
    FeedbackStart
    """
    n = positions.shape[0]
    k = plan.n_components
    owner = hard_em_owner(positions, plan)
    count, sample_means, covs = owner_moments(positions, owner, plan.covariances, prior_count)
    chosen = count > 0
    means = plan.means.copy()
    means[chosen] = sample_means[chosen]

    points = np.vstack([means, plan.means])
    dist = geodesics.distances(obstacle_map, points, np.vstack([plan.means, goal.means]))
    to_plan = dist[np.arange(k), np.arange(k)]  # g(x_c, mu_c)
    to_goal = dist[:, k:].min(axis=1)  # V of the measured means, then of the planned ones
    with np.errstate(invalid="ignore"):
        detour = np.where(chosen, to_plan + to_goal[k:] - to_goal[:k], 0.0)
    detour = np.where(np.isnan(detour), np.inf, detour)  # a component cut off from the goal
    spread = np.linalg.eigvalsh(covs)[:, -1]
    tol = (
        tolerance
        + _GRID_EXCESS * np.where(np.isfinite(to_plan), to_plan, 0.0)
        + 2.0 * geodesics.cell_size
        + _STANDARD_ERRORS * np.sqrt(spread / np.maximum(count, 1.0))
    )
    moved = chosen & (detour > tol)
    share = count / n
    if not moved.any():
        return FeedbackStart(plan, False, detour, tol, moved, share)
    w = plan.weights
    rest = np.where(moved, np.maximum(w - share, 0.0), w)
    keep = rest > 0
    start = GMM(
        np.concatenate([rest[keep], share[moved]]),
        np.vstack([plan.means[keep], means[moved]]),
        np.concatenate([plan.covariances[keep], covs[moved]]),
        normalize=True,
    )
    return FeedbackStart(start, True, detour, tol, moved, share)
