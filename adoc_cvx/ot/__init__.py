"""Optimal transport in Gaussian-mixture space: Gaussians (W2, Monge map, McCann
interpolation), mixtures, the WG metric (17), the transport LP (48) and the solver registry."""

from .gaussian import (
    gaussian_pdf,
    interpolate,
    mahalanobis_squared,
    monge_map,
    validate_covariances,
    w2_squared,
)
from .mixture import GMM
from .transport import (
    EMD,
    StepLPResult,
    TransportResult,
    available_solvers,
    check_solver,
    clear_problem_cache,
    composed_cost,
    solve_transport_lp,
    wg_distance,
)

__all__ = [
    "w2_squared",
    "monge_map",
    "interpolate",
    "validate_covariances",
    "gaussian_pdf",
    "mahalanobis_squared",
    "GMM",
    "EMD",
    "TransportResult",
    "StepLPResult",
    "available_solvers",
    "check_solver",
    "wg_distance",
    "solve_transport_lp",
    "composed_cost",
    "clear_problem_cache",
]
