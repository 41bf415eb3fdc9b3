"""Planning in Wasserstein-GMM space: collocation (62), the roadmap and its edge costs
(45)(42)(52), cost-to-go (30), the ADOC planner (Algorithm 1), grid shortest paths, the
arrival rule and the swarm estimate on the roadmap components; the parameter dataclasses of
the planners (:class:`PlannerParams`, :class:`BaselineParams`) and of the arrival rule
(:class:`SuccessParams`).

Modules: :mod:`~adoc_cvx.planning.params` (the parameters);
:mod:`~adoc_cvx.planning.collocation` (62); :mod:`~adoc_cvx.planning.roadmap` (the
graph (45)), :mod:`~adoc_cvx.planning.interpolants` (52), :mod:`~adoc_cvx.planning.edge_costs`
(42)/(52)/(37) and :mod:`~adoc_cvx.planning.cost_to_go` (30); the planner
:mod:`~adoc_cvx.planning.adoc_planner` (Algorithm 1) with :mod:`~adoc_cvx.planning.pruning`,
:mod:`~adoc_cvx.planning.pacing`, :mod:`~adoc_cvx.planning.segments` and
:mod:`~adoc_cvx.planning.records`; :mod:`~adoc_cvx.planning.grid_paths`,
:mod:`~adoc_cvx.planning.arrival`, :mod:`~adoc_cvx.planning.estimation` and
:mod:`~adoc_cvx.planning.feedback` (the start of a replan under measured feedback).
"""

from .adoc_planner import ADOCPlanner
from .arrival import SuccessCheck, SuccessParams, check_success, goal_regions, success_rule
from .collocation import collocation_components
from .edge_costs import CostUpdate, TransportCosts, changed_bbox
from .estimation import SwarmEstimator, estimate_component_weights
from .feedback import FeedbackStart, RouteGeodesics, SwarmFeedback, measured_start, restart_start
from .grid_paths import GridGraphs, GridPathPlanner, grid_graph
from .pacing import mass_quantile_length
from .params import (
    FEEDBACK_RULES,
    GOAL_EDGE_RULES,
    PACE_RULES,
    PATH_COSTS,
    SHORTEST_PATH_BACKENDS,
    BaselineParams,
    PlannerParams,
)
from .records import REPLAN_REASONS, ReplanRecord
from .roadmap import Roadmap
from .scouting import ScoutPlan, scout_points, with_scouts

__all__ = [
    "PlannerParams",
    "BaselineParams",
    "SuccessParams",
    "FEEDBACK_RULES",
    "PATH_COSTS",
    "ADOCPlanner",
    "FeedbackStart",
    "RouteGeodesics",
    "measured_start",
    "restart_start",
    "SwarmFeedback",
    "ReplanRecord",
    "REPLAN_REASONS",
    "PACE_RULES",
    "mass_quantile_length",
    "success_rule",
    "SuccessCheck",
    "check_success",
    "goal_regions",
    "collocation_components",
    "SwarmEstimator",
    "estimate_component_weights",
    "GridPathPlanner",
    "grid_graph",
    "GridGraphs",
    "changed_bbox",
    "Roadmap",
    "ScoutPlan",
    "scout_points",
    "with_scouts",
    "CostUpdate",
    "TransportCosts",
    "GOAL_EDGE_RULES",
    "SHORTEST_PATH_BACKENDS",
]
