"""Exceptions raised by adoc_cvx; each subclasses the builtin a caller would catch."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

__all__ = [
    "ConfigError",
    "ParameterError",
    "SolverError",
    "UnreachableGoalError",
    "MissingDependency",
]


class ConfigError(ValueError):
    """A configuration value is missing, malformed or inconsistent (names the key path)."""


class ParameterError(ConfigError):
    """A parameter dataclass (``APFParams``, ``PlannerParams``, ...) rejected its values.

    The offending fields are carried as data, so that the configuration layer names the YAML
    key path of each without parsing the message.

    Parameters
    ----------
    owner : str
        The class that rejected the values, e.g. ``"APFParams"``.
    issues : sequence of (field, value, rule)
        Every rejected value: the field name (``"fallback_solvers[1]"`` for an item of a
        sequence field), the value given and the rule it breaks (``"must be > 0"``).
    sep : str
        Between owner and field in the message: ``"APFParams.gamma must ..."``.

    Attributes
    ----------
    owner : str
    issues : tuple of (str, object, str)
    field, value, rule
        Those of the first issue.
    """

    def __init__(self, owner: str, issues: Sequence[tuple[str, Any, str]], sep: str = ".") -> None:
        if not issues:
            raise ValueError("a ParameterError needs at least one issue")
        self.owner = owner
        self.issues = tuple((str(f), v, str(r)) for f, v, r in issues)
        self.field, self.value, self.rule = self.issues[0]
        self._sep = sep
        super().__init__("; ".join(f"{owner}{sep}{f} {r}, got {v!r}" for f, v, r in self.issues))

    def __reduce__(self):
        return (type(self), (self.owner, self.issues, self._sep))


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
