"""A scenario written as changes to another: the ``base`` key of a scenario document.

A document with ``base: paper`` (a built-in scenario name) or ``base: other.yaml`` (a path,
relative to the document's own folder) holds only what differs from that scenario::

    base: paper
    robots: {count: 2000}
    control: {law: apf}

:func:`with_base` reads the base (which may itself have a base) and lays the document over
it before anything is validated:

* mappings are merged key by key, at every depth; any other value (a list, a number, a
  string, null) replaces the base's, so ``obstacles: {truth: []}`` empties the true
  obstacles and keeps the prior;
* the base's ``name`` and ``output.dir`` are not taken: the result is another scenario, named
  after its own file (or its ``name``) and run into ``runs/<name>``, so it never writes over
  the base's results;
* a ``mapping.kind`` other than the base's drops the base's ``mapping.options`` (they are
  another mapper's); the new kind's defaults apply.

The resulting configuration is complete: :func:`~adoc_cvx.config.config_to_dict` and the
``config.yaml`` a run writes hold every key and no ``base``.

Decisions (docs/decisions.md, "config and scenarios"):

* a scenario file may be written as changes to a base
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path
from typing import Any

from adoc_cvx.config.dotted import short_repr
from adoc_cvx.config.schema import MappingConfig
from adoc_cvx.config.yaml_io import builtin_name, builtin_scenarios, read_source
from adoc_cvx.exceptions import ConfigError

__all__ = ["BASE_KEY", "merged_over", "with_base"]

#: The key of a scenario document that names the scenario it changes.
BASE_KEY = "base"

#: The mapper kind of a document that gives none.
_DEFAULT_KIND = next(f.default for f in dataclasses.fields(MappingConfig) if f.name == "kind")


def merged_over(base: dict[str, Any], changes: dict[str, Any]) -> dict[str, Any]:
    """``changes`` laid over ``base``: mappings merged key by key at every depth, any other
    value of ``changes`` replacing the base's (module notes). Neither argument is modified."""
    out = dict(base)
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merged_over(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def with_base(
    data: dict[str, Any], origin: str, directory: Path | None = None
) -> tuple[dict[str, Any], str]:
    """``data`` laid over the scenario its ``base`` names, without the key, and the origin
    for messages (naming the base); ``data`` itself when it has no base.

    Parameters
    ----------
    data : dict
        A parsed scenario document.
    origin : str
        Where it comes from, for messages (``"in 'config.yaml'"``).
    directory : Path, optional
        The folder a relative ``base`` path is taken from (the document's); the working
        directory if None.

    Raises
    ------
    ConfigError
        ``base`` is not a non-empty string, names neither a file nor a built-in scenario, is
        not a mapping, or the bases form a cycle.
    """
    return _resolved(data, origin, directory, ())


def _resolved(
    data: dict[str, Any], origin: str, directory: Path | None, chain: tuple[str, ...]
) -> tuple[dict[str, Any], str]:
    if BASE_KEY not in data:
        return data, origin
    changes = dict(data)
    name = changes.pop(BASE_KEY)
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(
            f"{origin}: base: got {short_repr(name)}; expected a built-in scenario name "
            f"({', '.join(builtin_scenarios())}) or the path of a YAML scenario file"
        )
    raw, base_origin, base_dir, identity = _read_base(name, origin, directory)
    if identity in chain:
        cycle = " -> ".join((*chain, identity))
        raise ConfigError(f"{origin}: base: the bases form a cycle ({cycle})")
    if not isinstance(raw, dict):
        raise ConfigError(
            f"{origin}: base {name!r}: the scenario {base_origin} is not a mapping of keys"
        )
    base, _ = _resolved(raw, base_origin, base_dir, (*chain, identity))
    base = {key: value for key, value in base.items() if key != "name"}
    if isinstance(base.get("output"), dict):
        base["output"] = {key: v for key, v in base["output"].items() if key != "dir"}
    mapping, base_mapping = changes.get("mapping"), base.get("mapping")
    if isinstance(mapping, dict) and isinstance(base_mapping, dict) and "kind" in mapping:
        if mapping["kind"] != base_mapping.get("kind", _DEFAULT_KIND):
            base["mapping"] = {k: v for k, v in base_mapping.items() if k != "options"}
    return merged_over(base, changes), f"{origin} (on base {name!r})"


def _read_base(name: str, origin: str, directory: Path | None) -> tuple[Any, str, Path | None, str]:
    """(parsed base, its origin, its folder or None for a built-in, its identity)."""
    path = Path(name)
    if not path.is_absolute() and directory is not None:
        path = directory / path
    if path.is_file():
        raw, base_origin, _ = read_source(path)
        resolved = path.resolve()
        return raw, base_origin, resolved.parent, str(resolved)
    stem = builtin_name(name)
    if stem is not None:
        raw, base_origin, _ = read_source(stem)
        return raw, base_origin, None, f"built-in {stem!r}"
    raise ConfigError(
        f"{origin}: base: {name!r} is neither a file (looked for {str(path.resolve())!r}) nor "
        f"a built-in scenario; built-in scenarios: {', '.join(builtin_scenarios())}"
    )
