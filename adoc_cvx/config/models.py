"""The YAML schema: pydantic models generated from the configuration's dataclasses.

:func:`model_of` turns a dataclass section into a pydantic model with one field per YAML key
(:func:`adoc_cvx.config.keys.keys_of`), its type made strict (no silent coercion of
``"1"`` to 1 or of 1 to ``True``; an integral float such as ``3.0`` counts as an integer)
and unknown keys rejected. The models carry no defaults: an omitted key is absent from the
validated values and takes the dataclass default when the section is built. No pydantic
object leaves :mod:`adoc_cvx.config`.
"""

from __future__ import annotations

import difflib
import functools
import types
import typing
from collections.abc import Mapping, Sequence
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import (
    AllowInfNan,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    Strict,
    ValidationError,
    create_model,
)

from adoc_cvx.config.keys import Key, is_section, keys_of
from adoc_cvx.config.problems import Problems, format_loc, short
from adoc_cvx.ot import GMM
from adoc_cvx.world import Shape

__all__ = ["model_of", "validate", "GMMModel"]


def _whole(value: Any) -> Any:
    """An integral float (YAML ``3.0``) as the integer it is; anything else unchanged."""
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


_Float = Annotated[float, Strict(), AllowInfNan(False)]
_Int = Annotated[int, BeforeValidator(_whole), Strict()]
_Bool = Annotated[bool, Strict()]
_Str = Annotated[str, Strict()]
_Point = tuple[_Float, _Float]
_Matrix = tuple[_Point, _Point]
_SCALARS = {float: _Float, int: _Int, bool: _Bool, str: _Str}


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class GMMModel(_Model):
    """A mixture as YAML: one weight, mean and covariance per component."""

    weights: list[_Float] = Field(min_length=1)
    means: list[_Point]
    covariances: list[_Matrix]


def _array_type(shape: tuple[int, ...]) -> Any:
    if not shape:
        return _Float
    inner = _array_type(shape[1:])
    return tuple[(inner,) * shape[0]]


def _schema_type(hint: Any, shape: tuple[int, ...] | None = None) -> Any:
    """The strict pydantic type of a field of type ``hint``."""
    if hint is GMM:
        return GMMModel
    if is_section(hint):
        return model_of(hint)
    if hint in _SCALARS:
        return _SCALARS[hint]
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is Literal:
        return hint
    if origin in (Union, types.UnionType):
        if all(is_section(a) for a in args):  # one of several parameter classes, by a kind key
            return dict[_Str, Any]
        return Union[tuple(a if a is type(None) else _schema_type(a) for a in args)]  # noqa: UP007
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        item = args[0]
        return list[dict[_Str, Any]] if item == Shape else list[_schema_type(item)]
    if hint is np.ndarray and shape is not None:
        return _array_type(shape)
    if origin is Mapping or hint is Mapping:
        return dict[_Str, Any]
    raise TypeError(f"no YAML schema for a field of type {hint!r}")


def _grouped(keys: Sequence[Key]) -> dict[str, Any]:
    """The keys as a tree by their paths (a dotted key makes a nested mapping)."""
    tree: dict[str, Any] = {}
    for key in keys:
        node = tree
        for part in key.path[:-1]:
            node = node.setdefault(part, {})
        node[key.path[-1]] = key
    return tree


def _model(name: str, tree: Mapping[str, Any]) -> type[BaseModel]:
    fields: dict[str, Any] = {}
    for key_name, item in tree.items():
        if isinstance(item, Mapping):
            fields[key_name] = (_model(f"{name}_{key_name}", item), None)
        else:
            default = ... if item.required else None  # defaults live in the dataclasses
            fields[key_name] = (_schema_type(item.hint, item.shape), default)
    return create_model(name, __base__=_Model, **fields)


@functools.cache
def model_of(cls: type) -> type[BaseModel]:
    """The pydantic model of dataclass section ``cls`` (cached)."""
    return _model(f"_{cls.__name__}Model", _grouped(keys_of(cls)))


def _model_at(root: type[BaseModel], loc: Sequence[Any]) -> type[BaseModel] | None:
    model = root
    for part in loc:
        if not isinstance(part, str) or part not in model.model_fields:
            return None
        annotation = model.model_fields[part].annotation
        if not (isinstance(annotation, type) and issubclass(annotation, BaseModel)):
            return None
        model = annotation
    return model


def _unknown_key(root: type[BaseModel], loc: Sequence[Any], unknown: str | None) -> str:
    """The message for the unknown key at ``loc``: the keys allowed beside it, and the
    closest one."""
    model = _model_at(root, loc[:-1])
    allowed = list(model.model_fields) if model is not None else []
    if unknown is not None:  # a mapper option: the allowed ones depend on mapping.kind
        return f"unknown option for {unknown}; allowed options: {', '.join(sorted(allowed))}"
    close = difflib.get_close_matches(str(loc[-1]), allowed, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return f"unknown key{hint}; allowed keys here: {', '.join(allowed)}"


def _translate(
    exc: ValidationError,
    root: type[BaseModel],
    problems: Problems,
    prefix: tuple[str, ...],
    unknown: str | None,
) -> None:
    for err in exc.errors(include_url=False):
        loc, kind = tuple(err["loc"]), err["type"]
        where = format_loc(prefix + loc)
        if kind == "invalid_key":  # non-string keys, already reported by scan_keys
            continue
        if kind == "extra_forbidden":
            problems.add(where, _unknown_key(root, loc, unknown))
        elif kind in ("model_type", "model_attributes_type", "dict_type"):
            model = _model_at(root, loc)
            allowed = f" with keys among: {', '.join(model.model_fields)}" if model else ""
            problems.bad_value(where, err["input"], f"expected a mapping{allowed}")
        elif kind == "missing":
            if isinstance(loc[-1], int):
                problems.add(
                    format_loc(prefix + loc[:-1]), f"too few entries: {short(err['input'])}"
                )
            else:
                problems.add(where, "required key is missing")
        else:
            msg = err["msg"]
            problems.bad_value(where, err["input"], msg[:1].lower() + msg[1:])


def validate(
    cls: type,
    data: Any,
    problems: Problems,
    *,
    prefix: tuple[str, ...] = (),
    unknown: str | None = None,
) -> dict[str, Any] | None:
    """Check ``data`` against the schema of section ``cls``.

    Returns the validated values with only the keys given (or None, with every problem added
    to ``problems``): unknown keys (with a did-you-mean hint, or for mapper options the
    options ``unknown`` names), missing required keys, wrong types.
    """
    root = model_of(cls)
    try:
        return root.model_validate(data).model_dump(exclude_unset=True)
    except ValidationError as exc:
        _translate(exc, root, problems, prefix, unknown)
        return None
