"""No default is written in two places: for EVERY key of every configuration section, the
default ``load_config`` fills in for an omitted key, the default of the parameter dataclass
that owns it and the documented defaults (README.md's Configuration table and the
``adoc_cvx.config`` docstring) must agree.

The keys are walked here from the dataclasses' fields themselves (not from the configuration
code under test), so a key the schema forgets, a stale or missing line of documentation and a
default changed in one place only all fail.
"""

from __future__ import annotations

import dataclasses
import re
import typing
from pathlib import Path

import numpy as np
import pytest

import adoc_cvx.config as config_module
from adoc_cvx.config import ScenarioConfig, config_to_dict, load_config
from adoc_cvx.config.keys import keys_of
from adoc_cvx.config.yaml_io import parse_yaml
from adoc_cvx.exceptions import ConfigError
from adoc_cvx.mapping import MAPPER_PARAMS
from adoc_cvx.ot import GMM

README = Path(__file__).resolve().parents[1] / "README.md"
REQUIRED = "required"
OUTPUT_DIR = "runs/<name>"  # documented default of output.dir: the scenario's own folder


def minimal(kind: str | None = None) -> dict:
    """Only the required keys (and a mapper kind): everything else takes its default."""
    cov = [[0.2, 0.0], [0.0, 0.2]]
    data = {
        "region": {"width": 10.0, "height": 8.0},
        "initial": {"weights": [1.0], "means": [[1.5, 4.0]], "covariances": [cov]},
        "goal": {"weights": [1.0], "means": [[8.5, 4.0]], "covariances": [cov]},
    }
    if kind is not None:
        data["mapping"] = {"kind": kind}
    return data


# ---------------------------------------------------------------------------------------------
# the keys and their dataclass defaults, from the dataclasses' fields
# ---------------------------------------------------------------------------------------------


def _yaml_form(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, typing.Mapping):
        return {k: _yaml_form(v) for k, v in value.items()}
    if isinstance(value, tuple | list):
        return [_yaml_form(v) for v in value]
    return value


def _field_default(field: dataclasses.Field):
    if field.default is not dataclasses.MISSING:
        return field.default
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    return dataclasses.MISSING


def _walk(cls: type, prefix: str, instance, kind: str | None):
    """(key, kind, dataclass default in YAML form or REQUIRED) for every YAML key of ``cls``."""
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        meta = f.metadata
        if meta.get("internal"):
            continue
        value = getattr(instance, f.name) if instance is not None else _field_default(f)
        if meta.get("flatten"):
            yield from _walk(hints[f.name], prefix, value, kind)
            continue
        key = ".".join(p for p in (prefix, meta.get("key") or f.name) if p)
        hint = hints[f.name]
        if value is dataclasses.MISSING and hint is GMM:
            for part in ("weights", "means", "covariances"):
                yield f"{key}.{part}", kind, REQUIRED
        elif value is dataclasses.MISSING and dataclasses.is_dataclass(hint):
            yield from _walk(hint, key, None, kind)
        elif value is dataclasses.MISSING:
            yield key, kind, REQUIRED
        elif key == "mapping.options":
            for name, params in MAPPER_PARAMS.items():
                yield from _walk(params, key, params(), name)
        elif dataclasses.is_dataclass(value) and not isinstance(value, GMM):
            yield from _walk(type(value), key, value, kind)
        else:
            yield key, kind, _yaml_form(value)


SCHEMA = list(_walk(ScenarioConfig, "", None, None))


def test_the_walk_sees_every_key_of_the_schema() -> None:
    # the keys the configuration code generates its schema from are exactly these
    def generated(cls, prefix=""):
        for key in keys_of(cls):
            dotted = ".".join(p for p in (prefix, *key.path) if p)
            if dataclasses.is_dataclass(key.hint) and key.hint is not GMM:
                yield from generated(key.hint, dotted)
            elif dotted == "mapping.options":
                for params in MAPPER_PARAMS.values():
                    yield from generated(params, dotted)
            elif key.hint is GMM:
                yield from (f"{dotted}.{part}" for part in ("weights", "means", "covariances"))
            else:
                yield dotted

    assert set(generated(ScenarioConfig)) == {key for key, _, _ in SCHEMA}
    assert len(SCHEMA) > 70  # every section, every mapper option


# ---------------------------------------------------------------------------------------------
# the documented defaults
# ---------------------------------------------------------------------------------------------


def _expand(names: list[str]) -> list[str]:
    """``a.b``, ``.c`` -> ``a.b``, ``a.c`` (siblings written with a leading dot)."""
    out = []
    for name in names:
        if name.startswith("."):
            parent = out[-1].rsplit(".", 1)[0]
            name = parent + name
        out.append(name)
    return out


def _default_text(cell: str, quote: str) -> str:
    if cell.strip().startswith(REQUIRED):
        return REQUIRED
    literals = re.findall(rf"{quote}([^`]+){quote}", cell)
    if not literals:
        raise AssertionError(f"no default in {cell!r}")
    return literals[-1]


def _kinds(text: str) -> tuple[str, ...]:
    match = re.match(r"\s*\(([\w, ]+)\)", text)
    return tuple(k.strip() for k in match.group(1).split(",")) if match else ()


def readme_defaults(text: str) -> dict[tuple[str, str | None], str]:
    """(key, mapper kind or None) -> the documented default, from README's table."""
    section = text.split("## Configuration", 1)[1].split("\n## ", 1)[0]
    out: dict[tuple[str, str | None], str] = {}
    for line in section.splitlines():
        if not line.startswith("| `"):
            continue
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
        names = _expand(re.findall(r"`([^`]+)`", cells[0]))
        default = _default_text(cells[2], "`")
        for name in names:
            for kind in _kinds(cells[1]) or (None,):
                out[(name, kind)] = default
    return out


def docstring_defaults(text: str) -> dict[tuple[str, str | None], str]:
    """(key, mapper kind or None) -> the documented default, from the config docstring."""
    out: dict[tuple[str, str | None], str] = {}
    entry = re.compile(r"^((?:``[^`]+``(?:, )?)+)( \([\w, ]+\))? = (.+)$")
    for line in text.splitlines():
        match = entry.match(line)
        if match is None:
            continue
        names = re.findall(r"``([^`]+)``", match.group(1))
        default = _default_text(match.group(3), "``")
        for name in names:
            for kind in _kinds(match.group(2) or "") or (None,):
                out[(name, kind)] = default
    return out


# ---------------------------------------------------------------------------------------------
# the comparison
# ---------------------------------------------------------------------------------------------


def _loaded(kind: str | None) -> dict:
    return config_to_dict(load_config(minimal(kind)))


def _at(data: dict, key: str):
    for part in key.split("."):
        data = data[part]
    return data


def _required_is_required(key: str) -> bool:
    data = minimal()
    *parents, last = key.split(".")
    node = data
    for part in parents:
        node = node[part]
    del node[last]
    with pytest.raises(ConfigError) as info:
        load_config(data)
    return f"{key}: required key is missing" in str(info.value)


def disagreements(readme: str, docstring: str) -> list[str]:
    """Every key whose loaded, dataclass and documented defaults are not all equal."""
    documented = {"README.md": readme_defaults(readme), "docstring": docstring_defaults(docstring)}
    loaded = {kind: _loaded(kind) for kind in (None, *MAPPER_PARAMS)}
    problems = []
    for key, kind, dataclass_default in SCHEMA:
        for where, table in documented.items():
            text = table.get((key, kind), table.get((key, None)))
            if text is None:
                problems.append(f"{key} ({kind or 'any kind'}): not documented in {where}")
                continue
            if dataclass_default == REQUIRED:
                if text != REQUIRED or not _required_is_required(key):
                    problems.append(f"{key}: required, but {where} says {text!r}")
                continue
            yaml_default = _at(loaded[kind], key)
            if key == "output.dir":  # None in the dataclass: the scenario's folder
                agree = text == OUTPUT_DIR and dataclass_default is None
                agree &= yaml_default == "runs/custom"
            else:
                documented_default = parse_yaml(text, where)
                agree = documented_default == dataclass_default == yaml_default
            if not agree:
                problems.append(
                    f"{key}: dataclass {dataclass_default!r}, load_config {yaml_default!r}, "
                    f"{where} {text!r}"
                )
    schema_keys = {key for key, _, _ in SCHEMA}
    for where, table in documented.items():
        problems += [
            f"{where} documents {k!r}, not a key" for k, _ in table if k not in schema_keys
        ]
    return problems


def test_every_default_agrees_in_code_yaml_readme_and_docstring() -> None:
    assert disagreements(README.read_text(encoding="utf-8"), config_module.__doc__) == []


@pytest.mark.parametrize(
    ("where", "old", "new"),
    [
        ("README.md", "| `planner.d_th` | edge threshold d_th (45)–(47) | `4` |", "`5` |"),
        ("README.md", "| `mapping.options.hit_logit` |", "| `mapping.options.hit_logitt` |"),
        ("docstring", "``control.w1`` = ``30``", "``control.w1`` = ``31``"),
        ("docstring", "``success.fraction`` = ``0.98``\n", ""),
    ],
)
def test_a_default_changed_in_one_place_is_caught(where: str, old: str, new: str) -> None:
    readme, docstring = README.read_text(encoding="utf-8"), config_module.__doc__
    if where == "README.md":
        assert old in readme
        if new.startswith("`"):  # replace the default cell only
            new = old.rsplit("`4` |", 1)[0] + new
        readme = readme.replace(old, new)
    else:
        assert old in docstring
        docstring = docstring.replace(old, new)
    assert disagreements(readme, docstring)


def test_the_schema_has_no_default_of_its_own() -> None:
    # an omitted key is absent from the validated values: the dataclass fills it in
    from adoc_cvx.config.models import model_of

    model = model_of(ScenarioConfig)
    for name, field in model.model_fields.items():
        assert field.default is None or field.is_required(), name
