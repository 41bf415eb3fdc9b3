"""What every parameter dataclass shares (python-control style per-module defaults).

Each algorithm owns one frozen dataclass of its parameters, with their defaults and their
checks (:class:`adoc_cvx.control.APFParams`, :class:`adoc_cvx.planning.PlannerParams`,
:class:`adoc_cvx.mapping.HilbertParams`, ...). The scenario configuration
(:mod:`adoc_cvx.config`) is composed of them: its YAML schema is generated from their fields
and defaults, and its dict form is derived from them, so no default is written twice.

This module holds the small pieces they share:

* :func:`option`, a :func:`dataclasses.field` that also records how the configuration names
  the field: ``key`` (the YAML key when it differs from the field name, dotted for nesting,
  e.g. ``"collocation.spacing"``), ``internal`` (an algorithm knob that is not a YAML key),
  ``flatten`` (a nested parameter dataclass whose keys sit directly in the parent section)
  and ``shape`` (of an array field);
* :class:`Checks`, which collects every rejected value of one object and raises them together
  as one :class:`~adoc_cvx.exceptions.ParameterError` carrying the field names as data;
* :class:`FrozenMapping`, a read-only, picklable mapping for mapping-valued parameters, and
  :class:`ValueEquality`, equality by value for dataclasses holding arrays.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable, Iterable, Iterator, Mapping
from typing import Any

import numpy as np

from adoc_cvx.exceptions import ParameterError

__all__ = [
    "option",
    "Checks",
    "covariance_issues",
    "FrozenMapping",
    "ValueEquality",
    "freeze",
    "thaw",
]


def option(
    default: Any = dataclasses.MISSING,
    *,
    default_factory: Any = dataclasses.MISSING,
    key: str | None = None,
    internal: bool = False,
    flatten: bool = False,
    shape: tuple[int, ...] | None = None,
) -> Any:
    """A dataclass field with the metadata the configuration reads.

    Parameters
    ----------
    default, default_factory
        As for :func:`dataclasses.field`.
    key : str, optional
        YAML key of the field when it differs from its name; dots nest (``"collocation.spacing"``
        is the key ``spacing`` of the mapping ``collocation``).
    internal : bool
        The field is an algorithm knob, settable from Python but not a YAML key.
    flatten : bool
        The field is a parameter dataclass whose keys sit directly in the parent's section.
    shape : tuple of int, optional
        Shape of an array-valued field (its YAML form is nested lists).
    """
    metadata = {"key": key, "internal": internal, "flatten": flatten, "shape": shape}
    return dataclasses.field(default=default, default_factory=default_factory, metadata=metadata)


def _is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def covariance_issues(covariances: np.ndarray) -> list[tuple[int, str]]:
    """The rule each matrix breaks, for those that are not symmetric positive definite.

    Parameters
    ----------
    covariances : ndarray, shape (n, d, d)

    Returns
    -------
    list of (int, str)
        (index, rule) pairs, in index order.
    """
    covs = np.asarray(covariances, dtype=float)
    if covs.shape[0] == 0:
        return []
    transposed = np.swapaxes(covs, 1, 2)
    asym = np.abs(covs - transposed).max(axis=(1, 2))
    scale = np.maximum(np.abs(covs).max(axis=(1, 2)), 1.0)
    eig_min = np.linalg.eigvalsh(0.5 * (covs + transposed))[:, 0]
    issues = []
    for i in np.flatnonzero((asym > 1e-9 * scale) | (eig_min <= 0)):
        if asym[i] > 1e-9 * scale[i]:
            issues.append((int(i), "a covariance must be symmetric"))
        else:
            issues.append(
                (
                    int(i),
                    f"not positive definite (smallest eigenvalue {eig_min[i]:.3g}); a "
                    "covariance must be symmetric positive definite",
                )
            )
    return issues


class Checks:
    """Collects the rejected values of one parameter object; :meth:`done` raises them.

    Each check method records an issue ``(field, value, rule)`` when the rule fails and returns
    whether it passed, so that cross-field rules can run only on fields that passed.

    Parameters
    ----------
    params : dataclass instance
        The object being checked (its class name prefixes the messages).
    sep : str
        Between the class name and the field in the messages (``"APFParams.gamma"``).
    """

    def __init__(self, params: Any, *, sep: str = ".") -> None:
        self._params = params
        self._owner = type(params).__name__
        self._sep = sep
        self.issues: list[tuple[str, Any, str]] = []

    def _value(self, name: str) -> Any:
        return getattr(self._params, name)

    def require(self, name: str, ok: bool, rule: str, *, value: Any = dataclasses.MISSING) -> bool:
        """Record ``rule`` for field ``name`` unless ``ok``."""
        if not ok:
            shown = self._value(name.partition("[")[0]) if value is dataclasses.MISSING else value
            self.issues.append((name, shown, rule))
        return bool(ok)

    def passed(self, *names: str) -> bool:
        """Whether none of ``names`` has an issue recorded."""
        bad = {name.partition("[")[0] for name, _, _ in self.issues}
        return not bad.intersection(names)

    def _set(self, name: str, value: Any) -> None:
        object.__setattr__(self._params, name, value)

    def number(
        self, *names: str, rule: str | None = None, test: Callable[[float], bool] | None = None
    ) -> bool:
        """Each field is a finite real number (stored as float) satisfying ``test``."""
        ok = True
        for name in names:
            value = self._value(name)
            if not self.require(name, _is_real(value), "must be a number"):
                ok = False
                continue
            if not self.require(name, math.isfinite(value), "must be finite"):
                ok = False
                continue
            self._set(name, float(value))
            if test is not None:
                ok &= self.require(name, bool(test(float(value))), rule or "is out of range")
        return ok

    def integer(
        self, *names: str, rule: str | None = None, test: Callable[[int], bool] | None = None
    ) -> bool:
        """Each field is a whole number (an integral float such as ``3.0`` counts; stored as
        int) satisfying ``test``."""
        ok = True
        for name in names:
            value = self._value(name)
            whole = isinstance(value, numbers.Integral) or (
                _is_real(value) and math.isfinite(value) and float(value).is_integer()
            )
            if not self.require(name, whole and not isinstance(value, bool), "must be an integer"):
                ok = False
                continue
            self._set(name, int(value))
            if test is not None:
                ok &= self.require(name, bool(test(int(value))), rule or "is out of range")
        return ok

    def flag(self, *names: str) -> bool:
        """Each field is a bool."""
        ok = True
        for name in names:
            value = self._value(name)
            if self.require(name, isinstance(value, bool | np.bool_), "must be a bool"):
                self._set(name, bool(value))
            else:
                ok = False
        return ok

    def one_of(self, name: str, allowed: Iterable[str]) -> bool:
        """The field is one of ``allowed``."""
        allowed = tuple(allowed)
        return self.require(name, self._value(name) in allowed, f"must be one of {allowed}")

    def done(self) -> None:
        """Raise every recorded issue as one :class:`~adoc_cvx.exceptions.ParameterError`."""
        if self.issues:
            raise ParameterError(self._owner, self.issues, sep=self._sep)


class FrozenMapping(Mapping):
    """A read-only, picklable mapping (``types.MappingProxyType`` cannot be pickled)."""

    __slots__ = ("_data",)

    def __init__(self, data: Mapping[str, Any] | None = None) -> None:
        object.__setattr__(self, "_data", dict(data or {}))

    def __getitem__(self, key: str) -> Any:
        return self._data[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __repr__(self) -> str:
        return f"FrozenMapping({self._data!r})"

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("FrozenMapping is read-only")

    def __reduce__(self):
        return (FrozenMapping, (self._data,))

    __hash__ = None  # type: ignore[assignment]


def freeze(value: Any) -> Any:
    """Mappings become :class:`FrozenMapping`, lists and tuples tuples, recursively."""
    if isinstance(value, Mapping):
        return FrozenMapping({str(k): freeze(v) for k, v in value.items()})
    if isinstance(value, list | tuple):
        return tuple(freeze(v) for v in value)
    return value


def thaw(value: Any) -> Any:
    """The inverse of :func:`freeze` with plain types: dicts, lists, Python scalars."""
    if isinstance(value, Mapping):
        return {str(k): thaw(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [thaw(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _plain(value: Any) -> Any:
    """A comparable, array-free image of a value (for ``__eq__``)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return (
            type(value).__name__,
            tuple((f.name, _plain(getattr(value, f.name))) for f in dataclasses.fields(value)),
        )
    if isinstance(value, np.ndarray):
        return ("ndarray", value.shape, value.tolist())
    if isinstance(value, Mapping):
        return ("mapping", tuple(sorted((str(k), _plain(v)) for k, v in value.items())))
    if isinstance(value, list | tuple):
        return tuple(_plain(v) for v in value)
    if isinstance(value, np.generic):
        return value.item()
    return value


class ValueEquality:
    """Equality by value, arrays included, for dataclasses declared with ``eq=False`` (the
    generated ``__eq__`` would compare arrays element-wise and fail on ``bool``)."""

    __slots__ = ()

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return _plain(self) == _plain(other)

    __hash__ = None  # type: ignore[assignment]
