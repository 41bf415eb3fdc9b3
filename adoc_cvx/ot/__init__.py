"""Optimal transport in Gaussian-mixture space: Gaussians (W2, Monge map, McCann
interpolation), mixtures, the WG metric (17), the transport LP (48) and the solver registry.

Modules: :mod:`~adoc_cvx.ot.gaussian` (single Gaussians), :mod:`~adoc_cvx.ot.mixture`
(:class:`GMM`), :mod:`~adoc_cvx.ot.solvers` (solver names, fallbacks, the CVXPY solve call),
:mod:`~adoc_cvx.ot.wg_metric` (the WG metric (17) and the exact ``"emd"`` method) and
:mod:`~adoc_cvx.ot.step_lp` (LP (48) of one ADOC step).
"""

from .gaussian import (
    displaced_covariances,
    gaussian_pdf,
    interpolate,
    mahalanobis_squared,
    monge_map,
    validate_covariances,
    w2_squared,
)
from .mixture import GMM
from .solvers import EMD, available_solvers, check_solver
from .step_lp import StepLPResult, clear_problem_cache, composed_cost, solve_transport_lp
from .wg_metric import (
    TransportResult,
    WarmTransport,
    exact_transport_plan,
    warm_transport_plan,
    wg_distance,
)

__all__ = [
    "exact_transport_plan",
    "warm_transport_plan",
    "WarmTransport",
    "w2_squared",
    "monge_map",
    "interpolate",
    "displaced_covariances",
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
