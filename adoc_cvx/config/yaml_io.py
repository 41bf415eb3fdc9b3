"""Reading scenarios: YAML files (YAML 1.2 floats, duplicate keys rejected), the built-in
scenarios shipped in ``adoc_cvx/scenarios``, and writing a configuration back as YAML."""

from __future__ import annotations

import os
import re
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from adoc_cvx.exceptions import ConfigError

__all__ = ["builtin_name", "builtin_scenarios", "read_source", "parse_yaml", "dump_yaml"]


class _Loader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 floats (``1e-3``) and duplicate keys rejected."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: dict[Any, yaml.Mark] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
            except TypeError:  # unhashable key: let the base class report it
                continue
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping",
                    node.start_mark,
                    f"found duplicate key {key!r} (first given on line {seen[key].line + 1})",
                    key_node.start_mark,
                )
            seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def parse_yaml(text: str, origin: str) -> Any:
    """Parse YAML ``text`` (YAML 1.2 floats such as ``1e-3``; duplicate keys rejected).

    ``origin`` says where the text comes from, for the error message. Returns plain Python
    data; raises ConfigError on a syntax error (with line and column) or a duplicate key.
    Scenario files, sweep files and ``--set`` values are all read with it.
    """
    try:
        return yaml.load(text, Loader=_Loader)  # _Loader is a SafeLoader subclass
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        detail = "; ".join(str(part) for part in (exc.context, exc.problem) if part)
        raise ConfigError(f"{origin}: YAML syntax error{where}: {detail}") from exc
    except yaml.YAMLError as exc:
        raise ConfigError(f"{origin}: YAML error: {exc}") from exc


#: YAML files of the scenarios folder that are sweeps, not scenarios (``adoc-cvx sweep suite``).
_NOT_SCENARIOS = frozenset({"suite.yaml"})


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``adoc_cvx/scenarios`` (usable with
    :func:`load_config`)."""
    folder = resources.files("adoc_cvx").joinpath("scenarios")
    return sorted(
        entry.name[: -len(".yaml")]
        for entry in folder.iterdir()
        if entry.is_file() and entry.name.endswith(".yaml") and entry.name not in _NOT_SCENARIOS
    )


def builtin_name(source: str | os.PathLike) -> str | None:
    """The built-in scenario a string names (with or without ``.yaml``), else None."""
    if not isinstance(source, str):
        return None
    stem = source[: -len(".yaml")] if source.endswith(".yaml") else source
    return stem if stem in builtin_scenarios() else None


def read_source(source: str | os.PathLike) -> tuple[Any, str, str]:
    """(parsed YAML, origin for messages, default scenario name)."""
    path = Path(source)
    if path.is_file():
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"cannot read configuration file {str(path)!r}: {exc}") from exc
        origin = f"in {str(path)!r}"
        return parse_yaml(text, str(path)), origin, path.stem
    name = str(source)
    stem = builtin_name(source)
    if stem is not None:
        resource = resources.files("adoc_cvx").joinpath("scenarios", f"{stem}.yaml")
        text = resource.read_text(encoding="utf-8")
        return parse_yaml(text, f"built-in scenario {stem!r}"), f"in scenario {stem!r}", stem
    kind = "is a directory, not a YAML file" if path.is_dir() else "does not exist"
    raise ConfigError(
        f"configuration file {name!r} {kind} (looked for {str(path.resolve())!r}) and is not "
        f"a built-in scenario; built-in scenarios: {', '.join(builtin_scenarios()) or '(none)'}"
    )


def dump_yaml(data: dict[str, Any]) -> str:
    """A YAML document of ``data`` (keys in the given order) that :func:`parse_yaml` reads
    back to an equal dict."""
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
