"""Planning in Wasserstein-GMM space: collocation (62), the roadmap and its edge costs
(45)(42)(52), cost-to-go (30), the ADOC planner (Algorithm 1), grid shortest paths, the
arrival rule and the swarm estimate on the roadmap components; the parameter dataclasses of
the planners (:class:`PlannerParams`, :class:`BaselineParams`) and of the arrival rule
(:class:`SuccessParams`)."""

from .adoc_planner import (
    REPLAN_REASONS,
    ADOCPlanner,
    ReplanRecord,
    mass_quantile_length,
)
from .arrival import SuccessCheck, SuccessParams, check_success, success_rule
from .collocation import collocation_components
from .estimation import SwarmEstimator, estimate_component_weights
from .grid_paths import GridPathPlanner, grid_graph
from .params import (
    FEEDBACK_RULES,
    GOAL_EDGE_RULES,
    PACE_RULES,
    SHORTEST_PATH_BACKENDS,
    BaselineParams,
    PlannerParams,
)
from .roadmap import CostUpdate, Roadmap, TransportCosts, changed_bbox

__all__ = [
    "PlannerParams",
    "BaselineParams",
    "SuccessParams",
    "FEEDBACK_RULES",
    "ADOCPlanner",
    "ReplanRecord",
    "REPLAN_REASONS",
    "PACE_RULES",
    "mass_quantile_length",
    "success_rule",
    "SuccessCheck",
    "check_success",
    "collocation_components",
    "SwarmEstimator",
    "estimate_component_weights",
    "GridPathPlanner",
    "grid_graph",
    "changed_bbox",
    "Roadmap",
    "CostUpdate",
    "TransportCosts",
    "GOAL_EDGE_RULES",
    "SHORTEST_PATH_BACKENDS",
]
