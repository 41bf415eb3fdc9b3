"""The simulator loop shared by every method, the run metrics and the oracle bound."""

from .environment import environment_summary, run_environment
from .loop import SimulationResult, StepInfo, initial_grids, sample_initial_positions, simulate
from .metrics import (
    ETA_KMH_TO_MS_SQUARED,
    compute_metrics,
    cumulative_mean_distance_km,
    mean_distance_km,
    mean_energy_j_per_kg,
    min_separation_km,
    obstacle_collisions,
    separation_violations,
    step_equivalents,
    summarize,
    swept_collisions,
)
from .oracle import (
    ORACLE_MAX_ROBOTS,
    ORACLE_RESOLUTION_KM,
    OracleBound,
    bottleneck_assignment_cost,
    oracle_bound,
)
from .plan_length import planned_distance_km
from .protocol import MethodFactory, MethodTarget, SwarmMethod
from .sampling import sample_free_positions

__all__ = [
    "cumulative_mean_distance_km",
    "MethodFactory",
    "MethodTarget",
    "SwarmMethod",
    "StepInfo",
    "SimulationResult",
    "simulate",
    "initial_grids",
    "sample_initial_positions",
    "sample_free_positions",
    "ETA_KMH_TO_MS_SQUARED",
    "mean_distance_km",
    "mean_energy_j_per_kg",
    "step_equivalents",
    "obstacle_collisions",
    "swept_collisions",
    "min_separation_km",
    "separation_violations",
    "summarize",
    "compute_metrics",
    "ORACLE_RESOLUTION_KM",
    "ORACLE_MAX_ROBOTS",
    "OracleBound",
    "oracle_bound",
    "bottleneck_assignment_cost",
    "planned_distance_km",
    "run_environment",
    "environment_summary",
]
