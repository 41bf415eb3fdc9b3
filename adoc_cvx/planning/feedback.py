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
the decision). When nothing moves the replan starts from the planned PDF itself.

:math:`g` and :math:`V` are measured on the map the plan is followed on (the planner's route
map: :math:`m_k` without the belief-only cells while the plan explores through them, else
without the doubted cells), so that a route the plan takes through a believed obstacle counts
as a route; robots that cannot reach :math:`\mu_c` on it have :math:`\delta_c = \infty`,
and robots cut off from every goal together with :math:`\mu_c` have :math:`\delta_c = 0`
(:func:`route_detour`).

The restart belongs to the same design (:class:`SwarmFeedback`, used by ADOC under both
feedback rules): once the plan has reached :math:`\varphi_f` and the robots have not met the
success rule ``restart_after_steps`` steps later, the plan starts again from
:func:`restart_start`, the refit of :math:`\varphi_f` to the robots *with* their shares (at
the goal the shares are what is wrong, and no tracking lag biases them), or the robots on the
roadmap nodes when the refit is out of every node's reach. Under ``feedback: planned`` that
is the only way the robots' positions enter the plan, besides the enclosure: at every replan
(and while the plan rests at :math:`\varphi_f`, whenever the sensed obstacles changed) the
run ends ``unreachable`` when the sensed obstacles enclose a goal component from every robot
(:func:`~adoc_cvx.planning.exploration.enclosed_goals` on the robots' cells).

Decisions (docs/decisions.md, "planning"):

* measured feedback replans only the components the robots left the route of
* measured feedback judges detours on the map the plan is followed on
* "unreachable" is decided on the cells of the sensed obstacles

Decisions (docs/decisions.md, "methods (baselines)"):

* restart from the measured PDF
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csgraph

from adoc_cvx.exceptions import UnreachableGoalError
from adoc_cvx.mapping import MapUpdate
from adoc_cvx.ot import GMM, w2_squared
from adoc_cvx.planning.adoc_planner import ADOCPlanner
from adoc_cvx.planning.arrival import SuccessParams, check_success
from adoc_cvx.planning.estimation import SwarmEstimator, hard_em_owner, owner_moments
from adoc_cvx.planning.exploration import enclosed_error, enclosed_goals
from adoc_cvx.planning.grid_paths import coarse_occupancy, grid_graph
from adoc_cvx.world import OccupancyGrid

__all__ = ["FeedbackStart", "RouteGeodesics", "SwarmFeedback", "measured_start", "restart_start"]

#: pseudo-robots shrinking a measured covariance toward the reference one
PRIOR_COUNT = 5.0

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
        dist = csgraph.dijkstra(graph, directed=True, indices=unique)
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


def route_detour(
    to_plan: np.ndarray, robots_to_goal: np.ndarray, plan_to_goal: np.ndarray
) -> np.ndarray:
    r""":math:`\delta_c = g(\bar x_c, \mu_c) + V(\mu_c) - V(\bar x_c)` with the unreachable
    cases spelled out: ``inf`` when the robots cannot reach the planned mean (``to_plan``
    infinite: the plan must start from where they are), 0 when both are cut off from every
    goal on the map but joined to each other (the map gives no route to compare them on, and
    a lag is never acted on).

    Parameters
    ----------
    to_plan, robots_to_goal, plan_to_goal : ndarray, shape (K,)
        :math:`g(\bar x_c, \mu_c)`, :math:`V(\bar x_c)`, :math:`V(\mu_c)` (km, ``inf``
        where no path).

    Returns
    -------
    ndarray, shape (K,)
    """
    joined = np.isfinite(to_plan)
    routed = joined & np.isfinite(robots_to_goal)
    detour = np.where(joined, 0.0, np.inf)
    detour[routed] = to_plan[routed] + plan_to_goal[routed] - robots_to_goal[routed]
    return detour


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
        The map the plan is followed on (:math:`m_k` without the belief-only cells when the
        plan explores, else without the doubted ones: ``ADOCPlanner.route_map``), so that
        a route the plan takes through a believed obstacle is a route.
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
    detour = route_detour(to_plan, to_goal[:k], to_goal[k:])
    detour = np.where(chosen, detour, 0.0)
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


def restart_start(
    positions: np.ndarray,
    reference: GMM,
    estimator: SwarmEstimator,
    planner: ADOCPlanner,
    *,
    prior_count: float = PRIOR_COUNT,
) -> GMM:
    """The start of a restart: the PDF the robots track (``reference``, :math:`\\varphi_f`
    once the plan is finished) re-estimated from their positions
    (:meth:`~adoc_cvx.planning.SwarmEstimator.refit`, shares included); if a refitted
    component is farther than d_th (W2) from every roadmap node, so that LP (48) could not
    move it, the robots' distribution on the roadmap components instead
    (:meth:`~adoc_cvx.planning.SwarmEstimator.gmm`, every component a node).

    Parameters
    ----------
    positions : ndarray, shape (N, 2)
    reference : GMM
    estimator : SwarmEstimator
    planner : ADOCPlanner
        Its roadmap's nodes and d_th.
    prior_count : float
        Pseudo-robots of the refit, > 0.

    Returns
    -------
    GMM
    """
    refit = estimator.refit(positions, reference, prior_count=prior_count)
    roadmap = planner.roadmap
    w2sq = w2_squared(refit.means, refit.covariances, roadmap.node_means, roadmap.node_covariances)
    if bool((w2sq.min(axis=1) < planner.d_th**2).all()):
        return refit
    return estimator.gmm(positions)


class SwarmFeedback:
    """What the robots' positions change in ADOC's plan, in one place: the restart (both
    feedback rules) and the measured start of a replan (``feedback: measured``).

    Parameters
    ----------
    planner : ADOCPlanner
    estimator : SwarmEstimator
    goal : GMM
        :math:`\\varphi_f`.
    success : SuccessParams
        The success rule the restart waits for.
    feedback : {"planned", "measured"}
    tolerance : float
        τ of :func:`measured_start` (km).
    restart_after_steps : int
        Steps after the plan reached :math:`\\varphi_f` before a restart; 0: never.

    Attributes
    ----------
    log : list of FeedbackStart
        Every measured start built (``feedback: measured``).
    replans : int
        Replans started from a measured start.
    restarts : int
    """

    def __init__(
        self,
        planner: ADOCPlanner,
        estimator: SwarmEstimator,
        goal: GMM,
        success: SuccessParams,
        *,
        feedback: str,
        tolerance: float,
        restart_after_steps: int,
    ) -> None:
        self.planner = planner
        self.estimator = estimator
        self.goal = goal
        self.success = success
        self.feedback = feedback
        self.tolerance = float(tolerance)
        self.restart_after_steps = int(restart_after_steps)
        self.geodesics = RouteGeodesics()
        self.reset()

    def reset(self) -> None:
        """Forget the log and the counters (a new run)."""
        self.log: list[FeedbackStart] = []
        self.replans = 0
        self.restarts = 0
        self._settled_since = 0
        self._checked: OccupancyGrid | None = None

    def next_target(
        self,
        step: int,
        positions: np.ndarray,
        obstacle_map: OccupancyGrid,
        map_update: MapUpdate,
    ) -> GMM:
        """The planner's next target at ``step`` with the robots at ``positions``: a restart
        first if it is due, the measured start if the step replans under ``feedback:
        measured``, then :meth:`ADOCPlanner.next_target`."""
        planner = self.planner
        if (
            planner.finished
            and self.restart_after_steps > 0
            and step - self._settled_since >= self.restart_after_steps
            and not check_success(
                positions, self.goal, self.success, obstacles=obstacle_map
            ).success
        ):
            # the plan is at phi_f but the robots are not: plan again from where they are
            planner.restart(restart_start(positions, planner.current, self.estimator, planner))
            self._settled_since = step
            self.restarts += 1
        due = planner.replan_due(obstacle_map, map_update)
        self._check_enclosure(positions, map_update, due)
        measured = None
        if self.feedback == "measured" and due:
            measured = self._measured(positions, obstacle_map, map_update)
            self.replans += measured is not None
        pdf = planner.next_target(obstacle_map, map_update, measured=measured)
        if not planner.finished:
            self._settled_since = step
        return pdf

    def _check_enclosure(self, positions: np.ndarray, map_update: MapUpdate, due: bool) -> None:
        """Raise :class:`~adoc_cvx.exceptions.UnreachableGoalError` if the sensed obstacles
        enclose a goal component from every robot (:func:`enclosed_goals` on the robots'
        cells); asked at every replan, and while the plan rests at :math:`\varphi_f`
        whenever the sensed obstacles changed (module notes)."""
        sensed = map_update.sensed_occupied
        if sensed is None or not (due or self.planner.finished):
            return
        if not due and sensed is self._checked:
            return
        self._checked = sensed
        enclosed = enclosed_goals(sensed, positions, self.goal)
        if enclosed:
            belief = map_update.belief_only
            explored = belief is not None and bool(belief.occupied.any())
            cause = UnreachableGoalError(
                "the sensed obstacles enclose a goal component", goal_indices=enclosed
            )
            raise enclosed_error(cause, self.goal, explored, enclosed)

    def _measured(
        self, positions: np.ndarray, obstacle_map: OccupancyGrid, map_update: MapUpdate
    ) -> GMM | None:
        """The measured start of a replan; None: start from the plan. The detours are
        measured on the map the plan is followed on (the planner's route map)."""
        start = measured_start(
            positions,
            self.planner.current,
            self.goal,
            self.planner._plan_map(obstacle_map, map_update),
            self.geodesics,
            tolerance=self.tolerance,
            prior_count=PRIOR_COUNT,
        )
        self.log.append(start)
        return start.pdf if start.replaced else None
