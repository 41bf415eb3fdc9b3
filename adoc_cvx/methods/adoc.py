"""ADOC (Algorithm 1) as a method of the shared simulator.

Decisions (docs/decisions.md, "methods (baselines)"):

* restart from the measured PDF

Decisions (docs/decisions.md, "planning"):

* measured feedback on the roadmap components
* measured feedback replans only the components the robots left the route of
"""

from __future__ import annotations

from typing import Any

import numpy as np

from adoc_cvx.config import ScenarioConfig, swarm_estimator
from adoc_cvx.mapping import MapUpdate
from adoc_cvx.ot import GMM, w2_squared
from adoc_cvx.planning import (
    ADOCPlanner,
    FeedbackStart,
    Roadmap,
    RouteGeodesics,
    collocation_components,
    measured_start,
)
from adoc_cvx.planning.arrival import check_success
from adoc_cvx.sim.protocol import MethodTarget
from adoc_cvx.world import OccupancyGrid

PRIOR_COUNT = 5.0


class ADOCMethod:
    """ADOC (Algorithm 1): the macroscopic planner of :mod:`adoc_cvx.planner` as a method."""

    name = "adoc"

    def __init__(self, config: ScenarioConfig, *, rng: np.random.Generator | None = None) -> None:
        params = config.planner.adoc
        width, height = config.region.width, config.region.height
        coll_means, coll_covs = collocation_components(
            width,
            height,
            spacing=params.collocation_spacing,
            covariance=params.collocation_covariance,
        )
        self._goal = config.goal
        self._estimator = swarm_estimator(config)
        self._feedback = params.feedback
        self._initial = config.initial
        self.roadmap = Roadmap(coll_means, coll_covs, config.goal, params)
        self.planner = ADOCPlanner(self.roadmap, config.goal, params)
        self._success = config.success
        self._settle_steps = params.restart_after_steps
        self._last_restart = 0
        self.restarts = 0
        self._feedback_tolerance = params.feedback_tolerance
        self.feedback_replans = 0
        self._geodesics = RouteGeodesics()
        self.feedback_log: list[FeedbackStart] = []

    @property
    def replan_records(self) -> list[Any]:
        return self.planner.records

    def measured_pdf(self, positions: np.ndarray) -> GMM:
        """The robots' distribution: the planned PDF they track, re-estimated from their
        positions (:meth:`~adoc_cvx.planning.SwarmEstimator.refit`); if a refitted component
        is farther than d_th (W2) from every roadmap node, so that LP (48) could not move it,
        the robots' distribution on the roadmap components instead
        (:meth:`~adoc_cvx.planning.SwarmEstimator.gmm`)."""
        refit = self._estimator.refit(positions, self.planner.current, prior_count=PRIOR_COUNT)
        roadmap = self.planner.roadmap
        w2sq = w2_squared(
            refit.means, refit.covariances, roadmap.node_means, roadmap.node_covariances
        )
        if bool((w2sq.min(axis=1) < self.planner.d_th**2).all()):
            return refit
        return self._estimator.gmm(positions)

    def reset(self, positions: np.ndarray, obstacle_map: OccupancyGrid) -> None:
        self.planner.reset(self._initial, obstacle_map)
        self.feedback_log = []

    def target(
        self,
        step: int,
        positions: np.ndarray,
        obstacle_map: OccupancyGrid,
        map_update: MapUpdate,
    ) -> MethodTarget:
        if (
            self.planner.finished
            and self._settle_steps > 0
            and step - self._last_restart >= self._settle_steps
            and not self._arrived(positions)
        ):
            # the plan is at phi_f but the robots are not: plan again from where they are
            self.planner.restart(self.measured_pdf(positions))
            self._last_restart = step
            self.restarts += 1
        measured = None
        if self._feedback == "measured" and self.planner.replan_due(obstacle_map, map_update):
            measured = self._feedback_start(positions, obstacle_map)
            self.feedback_replans += measured is not None
        pdf = self.planner.next_target(obstacle_map, map_update, measured=measured)
        if not self.planner.finished:
            self._last_restart = step
        route = self.planner.route_map
        route = None if route is obstacle_map else route
        return MethodTarget(pdf=pdf, final=self.planner.finished, route_map=route)

    def _feedback_start(self, positions: np.ndarray, obstacle_map: OccupancyGrid) -> GMM | None:
        """The measured start of a replan or restart; None: start from the plan."""
        start = measured_start(
            positions,
            self.planner.current,
            self._goal,
            obstacle_map,
            self._geodesics,
            tolerance=self._feedback_tolerance,
            prior_count=PRIOR_COUNT,
        )
        self.feedback_log.append(start)
        return start.pdf if start.replaced else None

    def _arrived(self, positions: np.ndarray) -> bool:
        return check_success(positions, self._goal, self._success).success


# --------------------------------------------------------------------------------------
# The loop
