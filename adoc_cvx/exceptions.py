"""Exceptions raised by adoc_cvx; each subclasses the builtin a caller would catch."""

from __future__ import annotations

__all__ = ["ConfigError", "SolverError", "UnreachableGoalError", "MissingDependency"]


class ConfigError(ValueError):
    """A configuration value is missing, malformed or inconsistent (names the key path)."""


class SolverError(RuntimeError):
    """A solver ended without an optimal solution.

    Attributes
    ----------
    status : str
        The status string reported by the solver (CVXPY's, or ours for ``"emd"``).
    solver : str
        The solver name as given to the registry.
    """

    def __init__(self, message: str, *, status: str = "unknown", solver: str = "unknown"):
        super().__init__(message)
        self.status = status
        self.solver = solver


class UnreachableGoalError(RuntimeError):
    """No path in the roadmap reaches one or more goal components (names them)."""

    def __init__(self, message: str, *, goal_indices: tuple[int, ...] = ()):
        super().__init__(message)
        self.goal_indices = tuple(goal_indices)


class MissingDependency(ImportError):
    """An optional dependency needed for the requested feature is not installed."""
