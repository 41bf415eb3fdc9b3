"""The simulator loop shared by every method, and the run metrics."""

from .loop import SimulationResult, StepInfo, sample_initial_positions, simulate
from .metrics import (
    ETA_KMH_TO_MS_SQUARED,
    compute_metrics,
    mean_distance_km,
    mean_energy_j_per_kg,
    min_separation_km,
    obstacle_collisions,
    step_equivalents,
    summarize,
)
from .protocol import MethodFactory, MethodTarget, SwarmMethod

__all__ = [
    "MethodFactory",
    "MethodTarget",
    "SwarmMethod",
    "StepInfo",
    "SimulationResult",
    "simulate",
    "sample_initial_positions",
    "ETA_KMH_TO_MS_SQUARED",
    "mean_distance_km",
    "mean_energy_j_per_kg",
    "step_equivalents",
    "obstacle_collisions",
    "min_separation_km",
    "summarize",
    "compute_metrics",
]
