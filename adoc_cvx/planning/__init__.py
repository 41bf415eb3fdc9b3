"""Planning in Wasserstein-GMM space: collocation (62), the roadmap and its edge costs
(45)(42)(52), cost-to-go (30), the ADOC planner (Algorithm 1), grid shortest paths, the
arrival rule and the swarm estimate on the roadmap components."""

from .adoc_planner import (
    PACE_RULES,
    REPLAN_REASONS,
    ADOCPlanner,
    ReplanRecord,
    mass_quantile_length,
)
from .arrival import SuccessCheck, check_success, success_rule
from .collocation import collocation_components
from .estimation import SwarmEstimator, estimate_component_weights
from .grid_paths import GridPathPlanner, grid_graph
from .roadmap import (
    GOAL_EDGE_RULES,
    SHORTEST_PATH_BACKENDS,
    CostUpdate,
    Roadmap,
    TransportCosts,
    changed_bbox,
)

__all__ = [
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
