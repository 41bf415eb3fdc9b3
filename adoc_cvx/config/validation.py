"""The checks that span sections: grids that must tile the region, the collocation grid
against ``d_th``, the mixtures (weights, covariances, components inside the region and in
free space) and the obstacles (inside the region).

Each section's own values are checked by its dataclass; what is here needs two sections at
once. Every check adds to a :class:`~adoc_cvx.config.problems.Problems` instead of raising,
so that all problems are reported together.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from adoc_cvx.config.keys import shape_to_item
from adoc_cvx.config.problems import Problems, join, short
from adoc_cvx.ot import GMM
from adoc_cvx.params import covariance_issues
from adoc_cvx.world import ObstacleEvent, Region, Shape, event_problems, parse_obstacles

__all__ = [
    "WEIGHT_TOLERANCE",
    "check_identity",
    "check_grids",
    "build_gmm",
    "build_obstacles",
    "check_free",
]

WEIGHT_TOLERANCE = 1e-6
_EXACT_WEIGHT_TOLERANCE = 1e-9  # GMM's own tolerance: within it the weights are kept as given


def check_identity(name: str, seed: int | None, problems: Problems) -> None:
    """``name`` must be a non-empty string, ``seed`` an integer >= 0 or null."""
    if not name.strip():
        problems.bad_value("name", name, "must be a non-empty string")
    if seed is not None and seed < 0:
        problems.bad_value("seed", seed, "must be a non-negative integer or null")


def _check_divides(
    problems: Problems, path: str, step: float, size: tuple[float, float], why: str
) -> None:
    """``step`` must fit a whole number of times into the region's width and height."""
    counts = [length / step for length in size]
    if any(abs(c - round(c)) > 1e-6 for c in counts):
        problems.bad_value(
            path,
            step,
            f"must divide region.width ({size[0]:g}) and region.height ({size[1]:g}) a whole "
            f"number of times (got {counts[0]:.6g} x {counts[1]:.6g}); {why}",
        )


def check_grids(
    problems: Problems,
    region: Region | None,
    resolution: float,
    spacing: float,
    d_th: float,
    failed: set[str],
) -> None:
    """The map cells and the collocation grid (62) must tile the region, and ``d_th`` must
    exceed the collocation spacing; keys in ``failed`` (their own checks failed) are skipped."""
    spacing_ok = "planner.collocation.spacing" not in failed
    if spacing_ok and "planner.d_th" not in failed and d_th <= spacing:
        problems.bad_value(
            "planner.d_th",
            d_th,
            f"must exceed planner.collocation.spacing ({spacing:g}): edges need W2 < d_th "
            "(45) and neighbouring collocation components are `spacing` apart",
        )
    if region is None:
        return
    size = (region.width, region.height)
    short_side = min(size)
    if "mapping.resolution" not in failed:
        if resolution > short_side / 2:
            problems.bad_value(
                "mapping.resolution",
                resolution,
                f"must be at most half the region's shorter side ({short_side / 2:g} km)",
            )
        else:
            why = "the occupancy grids tile the region with whole cells"
            _check_divides(problems, "mapping.resolution", resolution, size, why)
    if spacing_ok:
        if spacing > short_side:
            problems.bad_value(
                "planner.collocation.spacing",
                spacing,
                f"must be at most the region's shorter side ({short_side:g} km) so that the "
                "collocation grid (62) has at least one component",
            )
        else:
            why = "the collocation grid (62) tiles the region"
            _check_divides(problems, "planner.collocation.spacing", spacing, size, why)


def build_gmm(
    problems: Problems, path: str, values: Mapping[str, Any], region: Region | None
) -> GMM | None:
    """The mixture of ``values`` (weights, means, covariances), or None with its problems
    added: counts that differ, negative weights, weights not summing to 1 (within
    :data:`WEIGHT_TOLERANCE`, then renormalised), covariances not SPD, means outside the
    region."""
    before = len(problems)
    weights = np.asarray(values["weights"], dtype=float)
    means = np.asarray(values["means"], dtype=float).reshape(-1, 2)
    covs = np.asarray(values["covariances"], dtype=float).reshape(-1, 2, 2)
    n = weights.size
    for key, count in (("means", means.shape[0]), ("covariances", covs.shape[0])):
        if count != n:
            problems.add(
                f"{path}.{key}",
                f"has {count} entries but {path}.weights has {n}; give one per component",
            )
    for i in np.flatnonzero(weights < 0):
        problems.bad_value(f"{path}.weights[{i}]", float(weights[i]), "weights must be >= 0")
    total = float(weights.sum())
    if abs(total - 1.0) > WEIGHT_TOLERANCE:
        problems.add(
            f"{path}.weights",
            f"sum to {total!r}; they must sum to 1 (tolerance {WEIGHT_TOLERANCE:g})",
        )
    for i, rule in covariance_issues(covs):
        problems.bad_value(join(f"{path}.covariances", i), covs[i].tolist(), rule)
    if region is not None:
        upper = np.array([region.width, region.height])
        outside = ~np.all((means > 0) & (means < upper), axis=1)
        for i in np.flatnonzero(outside):
            problems.bad_value(
                f"{path}.means[{i}]",
                means[i].tolist(),
                f"must lie strictly inside the region (0, {upper[0]:g}) x (0, {upper[1]:g})",
            )
    if len(problems) > before:
        return None
    return GMM(weights, means, covs, normalize=abs(total - 1.0) > _EXACT_WEIGHT_TOLERANCE)


def _parse_shapes(
    problems: Problems, items: Any, region: Region, label: str
) -> tuple[Shape, ...] | None:
    """The shapes of the list ``items`` (each inside the region), or None with the problem
    added under its item's key path."""
    try:
        return tuple(parse_obstacles(items, region, label=label))
    except ValueError as exc:  # parse_obstacles raises ConfigError (a ValueError)
        where, sep, rest = str(exc).partition(": ")
        if sep and where.startswith(label):
            problems.add(where, rest)
        else:
            problems.add(label, str(exc))
        return None


def build_obstacles(
    problems: Problems, values: Mapping[str, Any], region: Region | None, max_steps: int
) -> dict[str, tuple[Any, ...]]:
    """The ``truth`` and ``prior`` shapes (each item inside the region) and the ``events``
    (:class:`~adoc_cvx.world.ObstacleEvent`, checked by :func:`~adoc_cvx.world.event_problems`
    against ``time.max_steps``), by key."""
    shapes: dict[str, tuple[Any, ...]] = {"truth": (), "prior": (), "events": ()}
    if region is None:
        return shapes
    for key in ("truth", "prior"):
        shapes[key] = _parse_shapes(problems, values.get(key, []), region, f"obstacles.{key}") or ()
    events = []
    unparsed = set()  # events with a shape that could not be parsed
    for i, item in enumerate(values.get("events") or []):
        parts = {}
        for key in ("add", "remove"):
            label = f"obstacles.events[{i}].{key}"
            parts[key] = _parse_shapes(problems, item.get(key) or [], region, label)
            if parts[key] is None:
                unparsed.add(f"[{i}]")
        events.append(ObstacleEvent(item["step"], parts["add"] or (), parts["remove"] or ()))
    truth_ok = "obstacles.truth" not in {p.split("[")[0] for p in problems.paths()}
    found = event_problems(
        shapes["truth"], events, max_steps, check_presence=not unparsed and truth_ok
    )
    for where, value, rule in found:
        if where in unparsed:  # "adds nothing" because its shapes were rejected
            continue
        shown = shape_to_item(value) if isinstance(value, Shape) else value
        problems.bad_value(f"obstacles.events{where}", shown, rule)
    shapes["events"] = tuple(events)
    return shapes


def _inside(
    problems: Problems,
    path: str,
    means: np.ndarray,
    shapes: Sequence[Shape],
    obstacles_path: str,
    what: str,
    skip: np.ndarray | None = None,
) -> np.ndarray:
    """Report every component mean inside one of ``shapes`` (except those in ``skip``);
    return the mask of reported components, shape (n,)."""
    hit = np.zeros(means.shape[0], dtype=bool)
    if not shapes or means.shape[0] == 0:
        return hit
    inside = np.vstack([np.asarray(shape.contains(means), dtype=bool) for shape in shapes]).T
    if skip is not None:
        inside[skip] = False
    for comp, shape_index in zip(*np.nonzero(inside), strict=True):
        if hit[comp]:
            continue  # one message per component
        hit[comp] = True
        problems.bad_value(
            f"{path}.means[{comp}]",
            means[comp].tolist(),
            f"inside obstacle {obstacles_path}[{shape_index}] "
            f"({short(shape_to_item(shapes[shape_index]))}); {what}",
        )
    return hit


def check_free(
    problems: Problems,
    mixtures: Mapping[str, Mapping[str, Any]],
    shapes: Mapping[str, Sequence[Shape]],
) -> None:
    """Start (``initial``) and goal components must be centred outside the prior's and the
    true obstacles (one message per component)."""
    for path, values in mixtures.items():
        means = np.asarray(values["means"], dtype=float).reshape(-1, 2)
        role = "start" if path == "initial" else "goal"
        in_prior = _inside(
            problems,
            path,
            means,
            shapes["prior"],
            "obstacles.prior",
            f"a {role} component must be centred in known free space",
        )
        _inside(
            problems,
            path,
            means,
            shapes["truth"],
            "obstacles.truth",
            f"a {role} component must be centred in free space",
            skip=in_prior,
        )
