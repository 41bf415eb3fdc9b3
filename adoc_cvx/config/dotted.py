"""Dotted keys of a scenario's YAML form (``"planner.feedback"``): their form, and setting
one in a document (:func:`adoc_cvx.config.config_to_dict`). Used by the sweep's overrides
(``--set`` and the ``set:`` axis) and by the built-in scenario variants."""

from __future__ import annotations

import copy
from typing import Any

from adoc_cvx.exceptions import ConfigError

__all__ = ["check_dotted_key", "set_dotted", "short_repr"]


def short_repr(value: Any, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters (for error messages)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def check_dotted_key(key: Any) -> str:
    """Check the form of a dotted key (``"planner.feedback"``) and return it.

    Only the form is checked here (a non-empty string of non-empty parts); whether the
    schema has the key is checked when the override is applied.

    Raises
    ------
    ConfigError
        If ``key`` is not a string or has an empty part (``"planner..d_th"``).
    """
    if not isinstance(key, str):
        raise ConfigError(f"an override key must be a dotted string, got {key!r}")
    if not key or any(not part.strip() for part in key.split(".")):
        raise ConfigError(f"override key {key!r}: expected dotted names like 'planner.feedback'")
    return key


def set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    """Set ``data[a][b][c] = value`` for ``key == "a.b.c"``; missing levels are created (the
    schema then reports the unknown key)."""
    parts = check_dotted_key(key).split(".")
    node = data
    for depth, part in enumerate(parts[:-1]):
        if part not in node:
            node[part] = {}
        child = node[part]
        if not isinstance(child, dict):
            where = ".".join(parts[: depth + 1])
            raise ConfigError(
                f"override {key!r}: {where} holds a value ({short_repr(child)}), not keys"
            )
        node = child
    node[parts[-1]] = copy.deepcopy(value)
