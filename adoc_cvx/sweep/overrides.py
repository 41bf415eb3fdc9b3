"""Dotted-key overrides of a scenario: ``{"planner.feedback": "measured"}``.

An override sets one key of the scenario's YAML form (:func:`adoc_cvx.config.config_to_dict`)
by its dotted path, and the result is validated again by :func:`adoc_cvx.config.load_config`,
exactly as if the key had been written in the file: a key the schema does not have is
reported with the key path, a did-you-mean hint and the keys allowed at that level; a bad
value with the rule it breaks. ``adoc-cvx run/compare --set KEY=VALUE`` and the ``set:`` axis
of a sweep file use this.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any

from adoc_cvx.config import ScenarioConfig, config_to_dict, load_config
from adoc_cvx.config.yaml_io import parse_yaml
from adoc_cvx.exceptions import ConfigError

__all__ = ["apply_overrides", "parse_override", "check_dotted_key"]


def _short(value: Any, limit: int = 60) -> str:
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


def parse_override(text: str) -> tuple[str, Any]:
    """Parse ``KEY=VALUE`` (the ``--set`` option); the value is read as YAML.

    Examples
    --------
    >>> parse_override("robots.count=2000")
    ('robots.count', 2000)
    >>> parse_override("control.rho_robot=1e-2")
    ('control.rho_robot', 0.01)

    Raises
    ------
    ConfigError
        Without ``=``, with a malformed key or malformed YAML value.
    """
    key, sep, value = text.partition("=")
    if not sep:
        raise ConfigError(f"expected KEY=VALUE (e.g. planner.feedback=measured), got {text!r}")
    key = check_dotted_key(key.strip())
    return key, parse_yaml(value, f"in the value of {key}")


def _set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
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
                f"override {key!r}: {where} holds a value ({_short(child)}), not keys"
            )
        node = child
    node[parts[-1]] = copy.deepcopy(value)


def _override_error(exc: ConfigError, overrides: Mapping[str, Any]) -> ConfigError:
    given = ", ".join(f"{key}={_short(value)}" for key, value in overrides.items())
    problems = tuple(getattr(exc, "problems", ()) or ())
    if problems:
        lines = [f"  - {path}: {message}" for path, message in problems]
        text = "\n".join([f"invalid override ({given}):", *lines])
    else:
        text = f"invalid override ({given}): {exc}"
    error = ConfigError(text)
    error.problems = problems  # type: ignore[attr-defined]
    return error


def apply_overrides(config: ScenarioConfig, overrides: Mapping[str, Any]) -> ScenarioConfig:
    """A copy of ``config`` with dotted keys set, validated like a scenario file.

    Parameters
    ----------
    config : ScenarioConfig
    overrides : mapping of str to object
        Dotted key of the YAML form → value in YAML form, e.g.
        ``{"planner.feedback": "measured", "robots.count": 2000}``. Keys inside free-form
        sections (``planner.solver_options.max_iter``) are allowed where the schema allows
        them.

    Returns
    -------
    ScenarioConfig
        ``config`` itself when ``overrides`` is empty.

    Raises
    ------
    ConfigError
        Before any work, for a key the schema does not have (naming it, with a did-you-mean
        hint and the keys allowed at that level), a key below a plain value
        (``robots.count.x``) or an invalid value; ``exc.problems`` lists ``(path, message)``.

    Examples
    --------
    >>> from adoc_cvx.config import load_config
    >>> cfg = apply_overrides(load_config("small"), {"planner.feedback": "measured"})
    >>> cfg.planner.feedback
    'measured'
    """
    if not overrides:
        return config
    data = config_to_dict(config)
    for key, value in overrides.items():
        _set_dotted(data, key, value)
    try:
        return load_config(data)
    except ConfigError as exc:
        raise _override_error(exc, overrides) from None
