"""Collecting configuration problems: every one is reported at once, each with its key path,
the offending value and what is allowed."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from adoc_cvx.exceptions import ConfigError

__all__ = ["Problems", "short", "join", "format_loc", "scan_keys"]


def short(value: Any, limit: int = 80) -> str:
    """``repr(value)`` cut to ``limit`` characters (arrays shown as nested lists)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def join(path: str, key: Any) -> str:
    """``path.key``, or ``path[key]`` for an integer index."""
    if isinstance(key, int) and not isinstance(key, bool):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else str(key)


def format_loc(loc: Sequence[Any]) -> str:
    """A pydantic error location as a key path."""
    path = ""
    for part in loc:
        path = join(path, part)
    return path or "<top level>"


class Problems:
    """Collects ``(path, message)`` pairs; raised together as one ConfigError."""

    def __init__(self) -> None:
        self.items: list[tuple[str, str]] = []

    def __len__(self) -> int:
        return len(self.items)

    def paths(self) -> set[str]:
        """The key paths reported so far."""
        return {path for path, _ in self.items}

    def add(self, path: str, message: str) -> None:
        self.items.append((path, message))

    def bad_value(self, path: str, value: Any, allowed: str) -> None:
        self.add(path, f"got {short(value)}; {allowed}")

    def raise_if_any(self, origin: str) -> None:
        if not self.items:
            return
        n = len(self.items)
        lines = [f"  - {path}: {message}" for path, message in self.items]
        header = f"invalid configuration {origin} ({n} problem{'s' if n > 1 else ''}):"
        exc = ConfigError("\n".join([header, *lines]))
        exc.problems = tuple(self.items)  # type: ignore[attr-defined]
        raise exc


def scan_keys(value: Any, path: str, problems: Problems) -> None:
    """Report mapping keys that are not strings (YAML turns bare true/yes/on/1 into bool/int)."""
    if isinstance(value, Mapping):
        for key, sub in value.items():
            if isinstance(key, str):
                scan_keys(sub, join(path, key), problems)
                continue
            where = f"{path}.{key}" if path else str(key)
            if key is True and path == "obstacles":
                problems.add(
                    where,
                    "YAML reads the bare key `true:` as the boolean True; give the true "
                    "obstacles under `truth:` instead",
                )
            elif isinstance(key, bool):
                problems.add(
                    where,
                    f"key {key!r} is a boolean: YAML reads bare true/false/yes/no/on/off keys "
                    "as booleans; quote the key or rename it",
                )
            else:
                problems.add(
                    where, f"keys must be strings, got {key!r} ({type(key).__name__}); quote it"
                )
    elif isinstance(value, list | tuple):
        for i, sub in enumerate(value):
            scan_keys(sub, join(path, i), problems)
