"""Dotted-key overrides of a scenario: ``{"planner.feedback": "measured"}``.

An override sets one key of the scenario's YAML form (:func:`adoc_cvx.config.config_to_dict`)
by its dotted path, and the result is validated again by :func:`adoc_cvx.config.load_config`,
exactly as if the key had been written in the file: a key the schema does not have is
reported with the key path, a did-you-mean hint and the keys allowed at that level; a bad
value with the rule it breaks. ``adoc-cvx run/compare --set KEY=VALUE`` and the ``set:`` axis
of a sweep file use this.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from adoc_cvx.config import (
    ScenarioConfig,
    check_dotted_key,
    config_to_dict,
    load_config,
    set_dotted,
)
from adoc_cvx.config.dotted import short_repr as _short
from adoc_cvx.config.yaml_io import parse_yaml
from adoc_cvx.exceptions import ConfigError

__all__ = ["apply_overrides", "parse_override", "check_dotted_key"]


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
        set_dotted(data, key, value)
    try:
        return load_config(data)
    except ConfigError as exc:
        raise _override_error(exc, overrides) from None
