"""YAML reading for sweep files and ``--set`` values.

The same reading rules as scenario files (:mod:`adoc_cvx.config`): YAML 1.2 floats
(``1e-3`` is a float, not the string PyYAML's YAML 1.1 makes of it) and duplicate mapping keys
rejected. The config package keeps its loader private; this one follows the same two rules
and can be replaced by it once the config package exposes one.
"""

from __future__ import annotations

import re
from typing import Any

import yaml

from adoc_cvx.exceptions import ConfigError

__all__ = ["parse_yaml"]


class _Loader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 floats and duplicate keys rejected."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
            except TypeError:  # unhashable key: let the base class report it
                continue
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping",
                    node.start_mark,
                    f"found duplicate key {key!r} (first given on line {seen[key] + 1})",
                    key_node.start_mark,
                )
            seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def parse_yaml(text: str, origin: str) -> Any:
    """Parse YAML ``text``.

    Parameters
    ----------
    text : str
    origin : str
        Where the text comes from, for the error message (e.g. ``"in sweep.yaml"``).

    Returns
    -------
    object
        Plain Python data (dict, list, str, int, float, bool, None).

    Raises
    ------
    ConfigError
        On a YAML syntax error (with line and column) or a duplicate key.
    """
    try:
        return yaml.load(text, Loader=_Loader)  # _Loader is a SafeLoader subclass
    except yaml.YAMLError as exc:
        detail = " ".join(str(exc).split())
        raise ConfigError(f"malformed YAML {origin}: {detail}") from None
