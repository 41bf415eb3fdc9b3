"""The scenario families by name, :func:`generate`, and the recipes of the built-in
scenarios generated from them."""

from __future__ import annotations

import difflib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from types import MappingProxyType
from typing import Any

import numpy as np

from adoc_cvx.config import (
    ScenarioConfig,
    config_to_dict,
    dump_config,
    load_config,
    set_dotted,
)
from adoc_cvx.exceptions import ConfigError

from ._common import CommonParams
from ._fields import (
    ClutterParams,
    CrossingParams,
    CrowdParams,
    GoalsParams,
    build_clutter,
    build_crossing,
    build_crowd,
    build_goals,
)
from ._walls import MazeParams, NarrowParams, WallsParams, build_maze, build_narrow, build_walls

__all__ = [
    "Family",
    "FamilyParameter",
    "FAMILIES",
    "BUILTIN_RECIPES",
    "BuiltinRecipe",
    "family_names",
    "family_parameters",
    "make_params",
    "scenario_document",
    "generate",
    "builtin_recipe_yaml",
    "BUILTIN_VARIANTS",
    "BuiltinVariant",
    "builtin_variant_yaml",
]


@dataclass(frozen=True)
class Family:
    """A scenario family: its parameter dataclass, its builder and a one-line summary."""

    name: str
    params: type[CommonParams]
    build: Callable[[Any, str, int, np.random.Generator], dict]
    summary: str


@dataclass(frozen=True)
class FamilyParameter:
    """One parameter of a family: name, type (as annotated), default and description."""

    name: str
    type: str
    default: Any
    doc: str


FAMILIES: Mapping[str, Family] = MappingProxyType(
    {
        f.name: f
        for f in (
            Family("walls", WallsParams, build_walls, "k walls with gaps; prior errors optional"),
            Family("clutter", ClutterParams, build_clutter, "random discs and polygons"),
            Family("maze", MazeParams, build_maze, "a serpentine; a short cut optional"),
            Family("narrow", NarrowParams, build_narrow, "one gap in one wall"),
            Family("goals", GoalsParams, build_goals, "one start, many unequal goals"),
            Family("crowd", CrowdParams, build_crowd, "a large swarm, robot radius scaled"),
            Family("crossing", CrossingParams, build_crossing, "two groups swap sides"),
        )
    }
)


def family_names() -> tuple[str, ...]:
    """The family names, in :data:`FAMILIES` order."""
    return tuple(FAMILIES)


def _family(name: str) -> Family:
    if not isinstance(name, str) or name not in FAMILIES:
        close = difflib.get_close_matches(str(name), FAMILIES, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ConfigError(
            f"unknown scenario family {name!r}{hint}; families: {', '.join(FAMILIES)}"
        )
    return FAMILIES[name]


def family_parameters(family: str) -> tuple[FamilyParameter, ...]:
    """The parameters of ``family`` with their types, defaults and descriptions."""
    cls = _family(family).params
    return tuple(
        FamilyParameter(f.name, str(f.type), f.default, f.metadata.get("doc", ""))
        for f in fields(cls)
    )


def make_params(family: str, **params: Any) -> CommonParams:
    """The family's parameter dataclass with ``params`` set (the rest at their defaults).

    Raises
    ------
    ConfigError
        For an unknown family or parameter (naming the allowed ones), or a value out of its
        range or of the wrong type.
    """
    fam = _family(family)
    allowed = [f.name for f in fields(fam.params)]
    unknown = [key for key in params if key not in allowed]
    if unknown:
        close = difflib.get_close_matches(unknown[0], allowed, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ConfigError(
            f"scenario family {family!r}: unknown parameter {unknown[0]!r}{hint}; "
            f"parameters: {', '.join(allowed)}"
        )
    return fam.params(**params)


def _check_seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ConfigError(f"scenario seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def scenario_document(family: str, seed: int, **params: Any) -> dict[str, Any]:
    """The YAML-form document (plain dicts and lists) of a generated scenario, before
    validation: :func:`generate` passes it to :func:`adoc_cvx.config.load_config`; edit it
    first to change settings the family does not take as parameters.

    Parameters and errors are those of :func:`generate`.
    """
    p = make_params(family, **params)
    seed = _check_seed(seed)
    rng = np.random.default_rng(seed)
    return _family(family).build(p, f"{family}-s{seed}", seed, rng)


def generate(family: str, seed: int, **params: Any) -> ScenarioConfig:
    """Generate a scenario of a family.

    Parameters
    ----------
    family : str
        One of :data:`FAMILIES`: ``walls``, ``clutter``, ``maze``, ``narrow``, ``goals``,
        ``crowd``, ``crossing``.
    seed : int
        Seed of :func:`numpy.random.default_rng`, >= 0; also the scenario's ``seed`` (the
        robots' initial sample). The same (family, seed, params) give an equal scenario.
    **params
        The family's parameters (see :func:`family_parameters`, e.g. ``n_walls=3``); the
        others keep their defaults.

    Returns
    -------
    ScenarioConfig
        Named ``"<family>-s<seed>"``, validated by :func:`adoc_cvx.config.load_config`.

    Raises
    ------
    ConfigError
        For an unknown family or parameter (naming the allowed ones), a value out of range,
        or a layout that does not fit the region (e.g. too many walls for its width).

    Examples
    --------
    >>> cfg = generate("narrow", 3, gap_width=1.5)
    >>> cfg.name, cfg.robots.count
    ('narrow-s3', 500)
    """
    return load_config(scenario_document(family, seed, **params))


@dataclass(frozen=True)
class BuiltinRecipe:
    """How a built-in scenario is generated: family, seed, parameters, and the description
    written on the first line of its file."""

    family: str
    seed: int
    params: Mapping[str, Any]
    description: str


#: The built-in scenarios made by the families (adoc_cvx/scenarios/<name>.yaml): family, seed
#: and parameters, and the description written on the file's first line.
BUILTIN_RECIPES: Mapping[str, BuiltinRecipe] = MappingProxyType(
    {
        "narrow": BuiltinRecipe(
            "narrow", 1, {"robots": 500, "gap_width": 1.2}, "one 1.2 km gap in one wall"
        ),
        "clutter": BuiltinRecipe(
            "clutter",
            1,
            {"robots": 400, "n_discs": 28, "n_polygons": 0, "unknown_fraction": 0.5},
            "28 discs, half of them unknown",
        ),
        "goals": BuiltinRecipe(
            "goals",
            1,
            {"robots": 800, "n_goals": 5, "width": 30.0, "height": 20.0},
            "one start, five unequal goals",
        ),
        "prior-open": BuiltinRecipe(
            "walls",
            1,
            {"robots": 500, "n_walls": 2, "gaps_per_wall": 1, "prior_open_gap": True},
            "the prior shows a passage open that is closed",
        ),
        "prior-closed": BuiltinRecipe(
            "walls",
            1,
            {
                "robots": 400,
                "n_walls": 1,
                "gaps_per_wall": 1,
                "prior_closed_gap": True,
                "prior_open_gap": True,
            },
            "the prior shows the wall's only gap closed and a closed one open",
        ),
        "enclosed-goal": BuiltinRecipe(
            "walls",
            1,
            {"robots": 400, "n_walls": 1, "gaps_per_wall": 1, "enclose_goal": True},
            "a goal component enclosed by a ring the prior does not show (unsolvable)",
        ),
        "serpentine": BuiltinRecipe(
            "maze",
            1,
            {"robots": 500, "prior_closed_gap": True},
            "serpentine; the prior shows its short cut closed",
        ),
        "crowd": BuiltinRecipe("crowd", 1, {"robots": 3000}, "3000 robots, phi 0.1 sqrt(500/N)"),
        "crossing": BuiltinRecipe("crossing", 1, {"robots": 400}, "two groups swap sides"),
    }
)


def builtin_recipe_yaml(name: str) -> str:
    """The text of the built-in scenario file ``name`` (a key of :data:`BUILTIN_RECIPES`):
    a comment naming its recipe, then the generated scenario, renamed ``name``."""
    recipe = BUILTIN_RECIPES[name]
    data = config_to_dict(generate(recipe.family, recipe.seed, **recipe.params))
    args = ", ".join(f"{k}={v!r}" for k, v in recipe.params.items())
    header = (
        f"# {recipe.description}\n"
        f"# Generated by adoc_cvx.scenarios.generate({recipe.family!r}, {recipe.seed}, {args})\n"
        "# and renamed; regenerate with adoc_cvx.scenarios.builtin_recipe_yaml(name).\n"
    )
    return _named_yaml(data, name, header)


def _named_yaml(data: dict, name: str, header: str) -> str:
    """``header`` and the scenario ``data`` renamed ``name`` (output in ``runs/<name>``),
    validated and dumped."""
    data["name"] = name
    data["output"]["dir"] = f"runs/{name}"
    return header + dump_config(load_config(data))


@dataclass(frozen=True)
class BuiltinVariant:
    """A built-in scenario that is another built-in with some keys set: the base scenario's
    name, the settings (dotted key -> value) and the description of its first line."""

    base: str
    settings: Mapping[str, Any]
    description: str


#: Built-in scenarios that are a shipped scenario with some keys set
#: (adoc_cvx/scenarios/<name>.yaml, written by :func:`builtin_variant_yaml`).
BUILTIN_VARIANTS: Mapping[str, BuiltinVariant] = MappingProxyType(
    {
        "paper-measured": BuiltinVariant(
            "paper",
            {"planner.feedback": "measured"},
            "the paper scenario, re-planned from the robots' measured PDF",
        ),
    }
)


def builtin_variant_yaml(name: str) -> str:
    """The text of the built-in scenario file ``name`` (a key of :data:`BUILTIN_VARIANTS`):
    a comment naming its base and settings, then the base scenario with them, renamed."""
    variant = BUILTIN_VARIANTS[name]
    data = config_to_dict(load_config(variant.base))
    for key, value in variant.settings.items():
        set_dotted(data, key, value)
    settings = ", ".join(f"{k}: {v}" for k, v in variant.settings.items())
    header = (
        f"# {variant.description}\n"
        f"# The built-in scenario {variant.base!r} with {settings}; regenerate with\n"
        "# adoc_cvx.scenarios.builtin_variant_yaml(name).\n"
    )
    return _named_yaml(data, name, header)
