"""adoc_cvx: adaptive distributed optimal control (ADOC) of very large robot swarms.

Robot PDFs are Gaussian mixtures planned in Wasserstein-GMM space over a collocation
roadmap whose costs follow an obstacle map learned online; the transport LP of each step is
a CVXPY problem (Clarabel by default) and an artificial potential field moves the robots.

The notebook API is re-exported here (imported lazily, so ``import adoc_cvx`` stays fast):

>>> from adoc_cvx import load_config, run        # doctest: +SKIP
>>> result = run(load_config("small"), solver="emd")  # doctest: +SKIP
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version
from typing import Any

import adoc_cvx.deferred_imports  # noqa: F401 - first: defers numpy.f2py before scipy loads
from adoc_cvx.exceptions import ConfigError, MissingDependency, SolverError, UnreachableGoalError
from adoc_cvx.ot.gaussian import interpolate, w2_squared
from adoc_cvx.ot.mixture import GMM

try:
    __version__ = version("adoc-cvx")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"

_LAZY = {
    "run": "adoc_cvx.api",
    "compare": "adoc_cvx.api",
    "RunResult": "adoc_cvx.api",
    "ComparisonResult": "adoc_cvx.api",
    "load_result": "adoc_cvx.api",
    "load_config": "adoc_cvx.config",
    "builtin_scenarios": "adoc_cvx.config",
    "with_overrides": "adoc_cvx.config",
    "ScenarioConfig": "adoc_cvx.config",
    "available_solvers": "adoc_cvx.ot",
    "wg_distance": "adoc_cvx.ot",
    "solve_transport_lp": "adoc_cvx.ot",
    "simulate": "adoc_cvx.api",
    "Region": "adoc_cvx.world",
    "Rect": "adoc_cvx.world",
    "Circle": "adoc_cvx.world",
    "Polygon": "adoc_cvx.world",
    "OccupancyGrid": "adoc_cvx.world",
}

__all__ = [
    "GMM",
    "ConfigError",
    "MissingDependency",
    "SolverError",
    "UnreachableGoalError",
    "interpolate",
    "w2_squared",
    "__version__",
    *_LAZY,
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'adoc_cvx' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
