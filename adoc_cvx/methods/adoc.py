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

from adoc_cvx.config import ScenarioConfig, swarm_estimator, tracking_params
from adoc_cvx.mapping import MapUpdate
from adoc_cvx.ot import GMM
from adoc_cvx.planning import (
    ADOCPlanner,
    FeedbackStart,
    Roadmap,
    ScoutPlan,
    SwarmFeedback,
    collocation_components,
    restart_start,
)
from adoc_cvx.sim.protocol import MethodTarget
from adoc_cvx.world import OccupancyGrid


class ADOCMethod:
    """ADOC (Algorithm 1): the macroscopic planner of :mod:`adoc_cvx.planner` as a method;
    the robots' positions enter through :class:`~adoc_cvx.planning.SwarmFeedback` (the
    restart, and the measured start under ``feedback: measured``)."""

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
        self._initial = config.initial
        self.roadmap = Roadmap(coll_means, coll_covs, config.goal, params)
        self.planner = ADOCPlanner(self.roadmap, config.goal, params)
        self.feedback = SwarmFeedback(
            self.planner,
            swarm_estimator(config),
            config.goal,
            config.success,
            feedback=params.feedback,
            tolerance=params.feedback_tolerance,
            restart_after_steps=params.restart_after_steps,
        )
        self.scouts = ScoutPlan(
            config.goal,
            resolution=tracking_params(config).path_grid,
            fraction=params.scout_fraction,
            sensor_radius=config.sensor.radius,
        )

    @property
    def replan_records(self) -> list[Any]:
        return self.planner.records

    @property
    def feedback_log(self) -> list[FeedbackStart]:
        """Every measured start built (``feedback: measured``)."""
        return self.feedback.log

    @property
    def restarts(self) -> int:
        return self.feedback.restarts

    @property
    def feedback_replans(self) -> int:
        return self.feedback.replans

    def measured_pdf(self, positions: np.ndarray) -> GMM:
        """The start a restart would use now (:func:`~adoc_cvx.planning.restart_start`)."""
        return restart_start(positions, self.planner.current, self.feedback.estimator, self.planner)

    def reset(self, positions: np.ndarray, obstacle_map: OccupancyGrid) -> None:
        self.planner.reset(self._initial, obstacle_map)
        self.feedback.reset()

    def target(
        self,
        step: int,
        positions: np.ndarray,
        obstacle_map: OccupancyGrid,
        map_update: MapUpdate,
    ) -> MethodTarget:
        pdf = self.feedback.next_target(step, positions, obstacle_map, map_update)
        scouts = None
        if not self.planner.finished:
            planned = pdf.n_components
            pdf = self.scouts.augment(
                pdf,
                obstacle_map,
                map_update.belief_only,
                np.asarray(positions).shape[0],
                observed=map_update.observed,
            )
            if pdf.n_components > planned:  # the scout components come last
                scouts = np.arange(pdf.n_components) >= planned
        route = self.planner.route_map
        route = None if route is obstacle_map else route
        return MethodTarget(pdf=pdf, final=self.planner.finished, route_map=route, scouts=scouts)


# --------------------------------------------------------------------------------------
# The loop
