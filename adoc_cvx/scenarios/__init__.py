r"""Scenario families: generated scenarios, reproducible from (family, seed, parameters).

The built-in YAML scenarios (``paper``, ``small``, those made by the families, see
:data:`BUILTIN_RECIPES`, and the variants of shipped ones, :data:`BUILTIN_VARIANTS`) live
in this folder as package data; :func:`adoc_cvx.config.load_config` finds them by name.

:func:`generate` builds one scenario of a family::

    >>> from adoc_cvx.scenarios import generate, solvability
    >>> cfg = generate("walls", 3, n_walls=3, prior_closed_gap=True)
    >>> cfg.name
    'walls-s3'
    >>> solvability(cfg).solvable
    True

=============  =================================================================================
family         what it builds (parameters: :func:`family_parameters`, dataclasses ``*Params``)
=============  =================================================================================
``walls``      ``n_walls`` walls with ``gaps_per_wall`` gaps of ``gap_width``; the prior can
               show a real gap closed (``prior_closed_gap``) or a closed one open
               (``prior_open_gap``); ``enclose_goal`` rings a goal with unknown walls
               (unsolvable)
``clutter``    ``n_discs`` discs and ``n_polygons`` polygons, ``unknown_fraction`` of them
               absent from the prior
``maze``       a serpentine of ``n_walls`` walls; optionally a straight short cut the prior
               shows closed (``prior_closed_gap``) or shows open (``prior_open_gap``)
``narrow``     one wall with a single gap of ``gap_width``
``goals``      one start and ``n_goals`` goal components of unequal weights
``crowd``      ``robots`` = 3000 by default, ``control.rho_robot`` = 0.1 sqrt(500 / N) km
``crossing``   two groups on an open field swap sides
=============  =================================================================================

Every generated scenario is valid by construction: its YAML-form document
(:func:`scenario_document`) passes :func:`adoc_cvx.config.load_config`, the one validation
path; component means lie strictly inside the region and in the free space of the prior and
the true map; covariances are symmetric positive definite; weights sum to 1. A layout that
cannot fit (too many walls for the width, a gap wider than its wall) is a
:class:`~adoc_cvx.exceptions.ConfigError` naming the parameter, whatever the seed. Other
settings are the paper's (5 km/h, 0.01 h steps, 1 km sensor radius, 1 km collocation
spacing) with a collocation covariance narrow enough for the family's gaps and a step
budget sized to the region; see :mod:`adoc_cvx.scenarios._common`.

:func:`solvability` labels a scenario on its TRUE map (grid reachability from every start
component's mean to every goal component's mean); :func:`is_solvable` is its boolean.

Decisions (docs/decisions.md, "config and scenarios"):

* paper scenario obstacle geometry
* small scenario uses narrower collocation components
"""

from ._common import CommonParams, collocation_variance
from ._fields import ClutterParams, CrossingParams, CrowdParams, GoalsParams, crowd_rho_robot
from ._registry import (
    BUILTIN_RECIPES,
    BUILTIN_VARIANTS,
    FAMILIES,
    BuiltinRecipe,
    BuiltinVariant,
    Family,
    FamilyParameter,
    builtin_recipe_yaml,
    builtin_variant_yaml,
    family_names,
    family_parameters,
    generate,
    make_params,
    scenario_document,
)
from ._solvability import Solvability, is_solvable, solvability
from ._walls import MazeParams, NarrowParams, WallsParams

__all__ = [
    "generate",
    "scenario_document",
    "make_params",
    "family_names",
    "family_parameters",
    "FAMILIES",
    "Family",
    "FamilyParameter",
    "BUILTIN_RECIPES",
    "BuiltinRecipe",
    "builtin_recipe_yaml",
    "BUILTIN_VARIANTS",
    "BuiltinVariant",
    "builtin_variant_yaml",
    "Solvability",
    "solvability",
    "is_solvable",
    "CommonParams",
    "WallsParams",
    "NarrowParams",
    "MazeParams",
    "ClutterParams",
    "GoalsParams",
    "CrowdParams",
    "CrossingParams",
    "crowd_rho_robot",
    "collocation_variance",
]
