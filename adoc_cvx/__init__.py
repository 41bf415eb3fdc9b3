"""adoc_cvx: adaptive distributed optimal control (ADOC) of very large robot swarms.

Robot PDFs are Gaussian mixtures planned in Wasserstein-GMM space over a collocation
roadmap whose costs follow an obstacle map learned online; the transport LP of each step is
a CVXPY problem (Clarabel by default) and an artificial potential field moves the robots.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from adoc_cvx.exceptions import ConfigError, MissingDependency, SolverError, UnreachableGoalError
from adoc_cvx.gmm import GMM, interpolate, w2_squared

try:
    __version__ = version("adoc-cvx")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"

__all__ = [
    "GMM",
    "ConfigError",
    "MissingDependency",
    "SolverError",
    "UnreachableGoalError",
    "interpolate",
    "w2_squared",
    "__version__",
]
