"""How the configuration's dataclasses map to YAML keys, in both directions.

:func:`keys_of` lists the YAML keys of a dataclass section from its fields (names, types,
defaults and the metadata of :func:`adoc_cvx.params.option`); :func:`to_yaml` derives the
YAML-form dict of any section from it, :func:`from_yaml` builds a section from validated
YAML values (omitted keys take the dataclass defaults) and names each rejected value by its
key path. Nothing here lists a field by hand.
"""

from __future__ import annotations

import dataclasses
import functools
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from adoc_cvx.exceptions import ParameterError
from adoc_cvx.ot import GMM
from adoc_cvx.params import thaw
from adoc_cvx.world import Circle, Polygon, Rect, Shape

__all__ = [
    "Key",
    "keys_of",
    "is_section",
    "lookup",
    "default_of",
    "to_yaml",
    "from_yaml",
    "key_path",
    "shape_to_item",
]


@dataclass(frozen=True)
class Key:
    """One YAML key of a section.

    Attributes
    ----------
    path : tuple of str
        The key inside its section, nested (``("collocation", "spacing")``).
    attrs : tuple of str
        Where its value is on the section object (``("adoc", "collocation_spacing")``).
    hint : type
        The field's type.
    default : object
        The dataclass default (``dataclasses.MISSING`` for a required key).
    shape : tuple of int or None
        Shape of an array-valued field.
    """

    path: tuple[str, ...]
    attrs: tuple[str, ...]
    hint: Any
    default: Any
    shape: tuple[int, ...] | None

    @property
    def required(self) -> bool:
        return self.default is dataclasses.MISSING

    @property
    def dotted(self) -> str:
        return ".".join(self.path)


def _default(field: dataclasses.Field) -> Any:
    if field.default is not dataclasses.MISSING:
        return field.default
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    return dataclasses.MISSING


def _path(field: dataclasses.Field) -> tuple[str, ...]:
    """The YAML key of a field inside its section (its metadata ``key``, dots nesting)."""
    return tuple((field.metadata.get("key") or field.name).split("."))


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def is_section(hint: Any) -> bool:
    """Whether values of type ``hint`` are YAML mappings of keys (a dataclass other than the
    GMM, whose mapping is its weights, means and covariances)."""
    return isinstance(hint, type) and dataclasses.is_dataclass(hint) and hint is not GMM


@functools.cache
def keys_of(cls: type) -> tuple[Key, ...]:
    """The YAML keys of dataclass ``cls``, in field order; ``internal`` fields are skipped and
    ``flatten`` fields contribute their own keys."""
    hints = _hints(cls)
    keys: list[Key] = []
    for f in dataclasses.fields(cls):
        meta = f.metadata
        if meta.get("internal"):
            continue
        if meta.get("flatten"):
            inner = keys_of(hints[f.name])
            keys += [dataclasses.replace(k, attrs=(f.name, *k.attrs)) for k in inner]
            continue
        keys.append(Key(_path(f), (f.name,), hints[f.name], _default(f), meta.get("shape")))
    return tuple(keys)


def _join(prefix: str, *parts: str) -> str:
    return ".".join(p for p in (prefix, *parts) if p)


def key_path(cls: type, field: str, prefix: str = "") -> str:
    """The YAML key path of ``field`` of ``cls`` under ``prefix`` (``"fallback_solvers[1]"``
    becomes ``"planner.fallback_solvers[1]"``)."""
    name, bracket, rest = field.partition("[")
    for key in keys_of(cls):
        if key.attrs == (name,):
            return _join(prefix, *key.path) + bracket + rest
    return _join(prefix, name) + bracket + rest


def shape_to_item(shape: Any) -> dict[str, Any]:
    """The YAML item ``{rect: ...}`` / ``{circle: ...}`` / ``{polygon: ...}`` of a shape."""
    if isinstance(shape, Rect):
        return {"rect": [shape.x0, shape.y0, shape.x1, shape.y1]}
    if isinstance(shape, Circle):
        return {"circle": [shape.cx, shape.cy, shape.r]}
    if isinstance(shape, Polygon):
        return {"polygon": [[float(x), float(y)] for x, y in shape.vertices]}
    raise TypeError(f"not an obstacle shape: {shape!r}")


def _dump(value: Any) -> Any:
    if isinstance(value, GMM):
        return {
            "weights": value.weights.tolist(),
            "means": value.means.tolist(),
            "covariances": value.covariances.tolist(),
        }
    if isinstance(value, Shape):
        return shape_to_item(value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return to_yaml(value)
    if isinstance(value, list | tuple):
        return [_dump(v) for v in value]
    return thaw(value)


def to_yaml(section: Any) -> dict[str, Any]:
    """The YAML form of a section: plain dicts, lists, str, int, float, bool and None, with
    the YAML key names and nesting."""
    out: dict[str, Any] = {}
    for key in keys_of(type(section)):
        value = section
        for attr in key.attrs:
            value = getattr(value, attr)
        node = out
        for part in key.path[:-1]:
            node = node.setdefault(part, {})
        node[key.path[-1]] = _dump(value)
    return out


def lookup(values: Mapping[str, Any], path: tuple[str, ...]) -> tuple[bool, Any]:
    """``(True, value)`` at the nested key ``path`` of ``values``, else ``(False, None)``."""
    node: Any = values
    for part in path:
        if not isinstance(node, Mapping) or part not in node:
            return False, None
        node = node[part]
    return True, node


def default_of(cls: type, values: Mapping[str, Any] | None, dotted: str) -> Any:
    """The value of key ``dotted`` of section ``cls``: as given in ``values``, else the
    dataclass default."""
    for key in keys_of(cls):
        if key.dotted == dotted:
            present, value = lookup(values or {}, key.path)
            return value if present else key.default
    raise KeyError(f"{cls.__name__} has no key {dotted!r}")


def _convert(hint: Any, value: Any) -> Any:
    """A validated YAML value as the field's Python type (lists become tuples for tuple
    fields; numbers and mappings are converted by the dataclasses' own checks)."""
    if typing.get_origin(hint) is tuple and isinstance(value, list):
        return tuple(value)
    return value


def from_yaml(
    cls: type,
    values: Mapping[str, Any] | None,
    prefix: str,
    problems: Any,
    **given: Any,
) -> Any | None:
    """Build section ``cls`` from its validated YAML ``values`` (omitted keys keep the
    dataclass defaults; ``given`` sets fields directly).

    Every value the dataclasses reject is added to ``problems`` (``bad_value(path, value,
    rule)``) under its key path below ``prefix``; returns None if there was any.
    """
    values = values or {}
    hints = _hints(cls)
    kwargs: dict[str, Any] = dict(given)
    ok = True
    for f in dataclasses.fields(cls):
        if f.name in given or f.metadata.get("internal"):
            continue
        hint = hints[f.name]
        if f.metadata.get("flatten"):
            kwargs[f.name] = part = from_yaml(hint, values, prefix, problems)
            ok &= part is not None
            continue
        path = _path(f)
        present, value = lookup(values, path)
        if not present:
            continue
        if is_section(hint):
            value = from_yaml(hint, value, _join(prefix, *path), problems)
            ok &= value is not None
        kwargs[f.name] = _convert(hint, value)
    if not ok:
        return None
    try:
        return cls(**kwargs)
    except ParameterError as exc:
        for field, value, rule in exc.issues:
            problems.bad_value(key_path(cls, field, prefix), value, rule)
        return None
