"""Optimal transport in Gaussian-mixture space: Gaussians (W2, Monge map, McCann
interpolation), mixtures, the WG metric (17), the transport LP (48) and the solver registry.

Modules: :mod:`~adoc_cvx.ot.gaussian` (single Gaussians), :mod:`~adoc_cvx.ot.mixture`
(:class:`GMM`), :mod:`~adoc_cvx.ot.solvers` (solver names, fallbacks, the CVXPY solve call),
:mod:`~adoc_cvx.ot.wg_metric` (the WG metric (17) and the exact ``"emd"`` method) and
:mod:`~adoc_cvx.ot.step_lp` (LP (48) of one ADOC step). The last three import CVXPY or POT
and are imported on first use of one of their names.
"""

import importlib
from typing import Any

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

# the modules that import CVXPY or POT are imported on first use of one of their names, so
# that ``import adoc_cvx`` (and ``adoc-cvx --help``) does not pay for the solvers
_LAZY = {
    "EMD": "solvers",
    "available_solvers": "solvers",
    "check_solver": "solvers",
    "StepLPResult": "step_lp",
    "clear_problem_cache": "step_lp",
    "composed_cost": "step_lp",
    "solve_transport_lp": "step_lp",
    "TransportResult": "wg_metric",
    "WarmTransport": "wg_metric",
    "exact_transport_plan": "wg_metric",
    "warm_transport_plan": "wg_metric",
    "wg_distance": "wg_metric",
}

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


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
