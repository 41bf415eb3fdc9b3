"""The method registry: names to factories ``factory(config, *, rng) -> SwarmMethod``."""

from __future__ import annotations

from adoc_cvx.methods.adoc import ADOCMethod
from adoc_cvx.methods.baselines import PDFAPFMethod, SAPFMethod, SPPMethod
from adoc_cvx.sim.protocol import MethodFactory

__all__ = ["register_method", "method_names", "method_factory"]

_METHODS: dict[str, MethodFactory] = {
    "adoc": ADOCMethod,
    "pdf-apf": PDFAPFMethod,
    "sapf": SAPFMethod,
    "spp": SPPMethod,
}


def register_method(name: str, factory: MethodFactory) -> None:
    """Register a method factory ``factory(config, *, rng) -> SwarmMethod`` under ``name``."""
    _METHODS[name] = factory


def method_names() -> list[str]:
    """Names of the registered methods."""
    return sorted(_METHODS)


def method_factory(name: str) -> MethodFactory:
    """The factory registered under ``name`` (``planner.method``).

    Raises
    ------
    ValueError
        If no method is registered under ``name``; the message lists the registered ones.
    """
    if name not in _METHODS:
        raise ValueError(f"planner.method: unknown method {name!r}; allowed: {method_names()}")
    return _METHODS[name]
