r"""Families in open or cluttered fields: ``clutter`` (random discs and polygons, some unknown),
``goals`` (one start, many unequal goal components), ``crowd`` (a large swarm with a matching
robot radius) and ``crossing`` (two groups swapping sides).

Obstacles of ``clutter`` and ``goals`` are placed one per cell of a jittered lattice whose
cells are ``2 radius_max + clearance`` wide, each shape keeping ``clearance / 2`` from its
cell's edges: any two obstacles are at least ``clearance`` apart, none touches the left or
right side of the region, so the free space is connected and every such scenario is
solvable on its true map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ._common import (
    PAPER_BODY_RADIUS,
    PAPER_RHO_ROBOT,
    START_STRIP,
    CommonParams,
    base_document,
    gmm_section,
    jittered_lattice,
    lattice_cells,
    param,
    random_covariances,
    random_shapes,
    require,
    rounded_weights,
    strip_mixtures,
)
from ._walls import WallsParams, build_walls, check_wall_layout

__all__ = [
    "ClutterParams",
    "GoalsParams",
    "CrowdParams",
    "CrossingParams",
    "build_clutter",
    "build_goals",
    "build_crowd",
    "build_crossing",
    "crowd_rho_robot",
]


def _check_obstacles(p: Any, box: tuple[float, float, float, float], n: int) -> None:
    """Radii, clearance, unknown fraction and room for ``n`` obstacles in ``box``."""
    family = p.family
    require(
        0.2 <= p.radius_min <= p.radius_max <= 2.0,
        family,
        "radius_max",
        f"need 0.2 <= radius_min <= radius_max <= 2 km (got {p.radius_min!r}, {p.radius_max!r})",
    )
    require(
        0.5 <= p.clearance <= 5.0, family, "clearance", f"must lie in [0.5, 5] km ({p.clearance!r})"
    )
    require(
        0.0 <= p.unknown_fraction <= 1.0,
        family,
        "unknown_fraction",
        f"must lie in [0, 1] (got {p.unknown_fraction!r})",
    )
    for name in ("n_discs", "n_polygons"):
        require(getattr(p, name, 0) >= 0, family, name, "must be >= 0")
    nx, ny = lattice_cells(box, _cell(p))
    n_cells = nx * ny
    require(
        n <= n_cells,
        family,
        "n_discs",
        f"{n} obstacles do not fit: the obstacle area {_box_text(box)} holds {n_cells} cells of "
        f"{_cell(p):g} km (2 radius_max + clearance); lower the count, radius_max or clearance",
    )


def _cell(p: Any) -> float:
    """Lattice cell (km) of the obstacles: room for the largest one and half the clearance
    on each side."""
    return 2 * p.radius_max + p.clearance + 0.04


def _box_text(box: tuple[float, float, float, float]) -> str:
    return f"[{box[0]:g}, {box[2]:g}] x [{box[1]:g}, {box[3]:g}] km"


def _obstacles(
    rng: np.random.Generator, p: Any, box: tuple, n_discs: int, n_polygons: int
) -> dict[str, list]:
    """``obstacles`` section: shapes on the jittered lattice; a ``unknown_fraction`` of
    them (rounded) missing from the prior."""
    n = n_discs + n_polygons
    radii = np.round(rng.uniform(p.radius_min, p.radius_max, size=n), 2)
    # rounding the centres and radii moves a shape by < 0.02 km
    centres = jittered_lattice(rng, n, box, _cell(p), radii + 0.5 * p.clearance + 0.02)
    truth = random_shapes(rng, centres, radii, n_discs)
    n_unknown = int(math.floor(p.unknown_fraction * n + 0.5))
    unknown = set(rng.choice(n, size=n_unknown, replace=False).tolist()) if n else set()
    prior = [item for i, item in enumerate(truth) if i not in unknown]
    return {"truth": truth, "prior": prior}


@dataclass(frozen=True)
class ClutterParams(CommonParams):
    """Parameters of the ``clutter`` family: ``n_discs`` discs and ``n_polygons`` polygons
    between the start and goal strips, a fraction ``unknown_fraction`` of them absent from
    the prior."""

    family: ClassVar[str] = "clutter"

    width: float = param(20.0, "region width W (km), a whole number")
    height: float = param(16.0, "region height H (km), a whole number")
    robots: int = param(400, "number of robots N")
    n_discs: int = param(20, "number of discs")
    n_polygons: int = param(6, "number of star-shaped polygons (3-7 vertices)")
    radius_min: float = param(0.3, "smallest obstacle radius (km)")
    radius_max: float = param(0.6, "largest obstacle radius (km)")
    clearance: float = param(1.2, "least free gap between two obstacles (km)")
    unknown_fraction: float = param(0.5, "fraction of the obstacles absent from the prior")
    n_start: int = param(2, "start components (left strip)")
    n_goal: int = param(2, "goal components (right strip)")

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("n_start", "n_goal"):
            require(getattr(self, name) >= 1, self.family, name, "must be >= 1")
            require(
                self.height / getattr(self, name) >= 1.5,
                self.family,
                name,
                f"too many components for height {self.height:g} km",
            )
        require(self.width >= 10, self.family, "width", f"must be >= 10 km ({self.width:g})")
        _check_obstacles(self, self.box, self.n_discs + self.n_polygons)

    @property
    def box(self) -> tuple[float, float, float, float]:
        """The obstacle area: x in [3.5, W - 3.5], the full height."""
        return (3.5, 0.0, self.width - 3.5, self.height)


def build_clutter(p: ClutterParams, name: str, seed: int, rng: np.random.Generator) -> dict:
    """The ``clutter`` document (see :class:`ClutterParams`)."""
    obstacles = _obstacles(rng, p, p.box, p.n_discs, p.n_polygons)
    initial, goal, _ = strip_mixtures(rng, p)
    doc = base_document(p, name, seed, passage=p.clearance, path_length=p.width + p.height / 2)
    doc.update(initial=initial, goal=goal, obstacles=obstacles)
    return doc


@dataclass(frozen=True)
class GoalsParams(CommonParams):
    """Parameters of the ``goals`` family: one start component at the left and ``n_goals``
    goal components of unequal weights (proportional to 1, 2, ..., n_goals in random order,
    the heavier ones wider) spread over the right part of the region, with ``n_discs``
    discs between them."""

    family: ClassVar[str] = "goals"

    width: float = param(30.0, "region width W (km), a whole number")
    height: float = param(20.0, "region height H (km), a whole number")
    robots: int = param(800, "number of robots N")
    n_goals: int = param(5, "goal components")
    goal_spacing: float = param(4.0, "cell of the lattice the goals are drawn on (km)")
    n_discs: int = param(6, "discs between the start and the goals")
    radius_min: float = param(0.3, "smallest disc radius (km)")
    radius_max: float = param(0.8, "largest disc radius (km)")
    clearance: float = param(1.5, "least free gap between two discs (km)")
    unknown_fraction: float = param(0.0, "fraction of the discs absent from the prior")

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.n_goals >= 1, self.family, "n_goals", "must be >= 1")
        require(
            2.5 <= self.goal_spacing <= 10,
            self.family,
            "goal_spacing",
            f"must lie in [2.5, 10] km (got {self.goal_spacing!r})",
        )
        nx, ny = lattice_cells(self.goal_box, self.goal_spacing)
        n_cells = nx * ny
        require(
            self.n_goals <= n_cells,
            self.family,
            "n_goals",
            f"{self.n_goals} goals do not fit: the goal area {_box_text(self.goal_box)} "
            f"holds {n_cells} cells of {self.goal_spacing:g} km",
        )
        if self.n_discs:
            require(
                self.disc_box[2] - self.disc_box[0] > 0,
                self.family,
                "n_discs",
                f"no room for discs in width {self.width:g} km",
            )
            _check_obstacles(self, self.disc_box, self.n_discs)

    @property
    def goal_box(self) -> tuple[float, float, float, float]:
        """The goal area: x in [0.55 W, W - 1], y in [1, H - 1] (km)."""
        return (round(0.55 * self.width, 2), 1.0, self.width - 1.0, self.height - 1.0)

    @property
    def disc_box(self) -> tuple[float, float, float, float]:
        """The disc area: x in [4, 0.55 W - 1.5], the full height (km)."""
        return (4.0, 0.0, round(0.55 * self.width - 1.5, 2), self.height)


def build_goals(p: GoalsParams, name: str, seed: int, rng: np.random.Generator) -> dict:
    """The ``goals`` document (see :class:`GoalsParams`)."""
    start = np.array([[rng.uniform(*START_STRIP), p.height / 2 + rng.uniform(-1.0, 1.0)]])
    initial = gmm_section(np.ones(1), start, random_covariances(rng, 1, (0.4, 0.7)))
    means = jittered_lattice(rng, p.n_goals, p.goal_box, p.goal_spacing, 1.0)
    weights = rounded_weights(rng.permutation(np.arange(1, p.n_goals + 1)).astype(float))
    scale = np.clip(0.3 * np.sqrt(p.n_goals * weights), 0.15, 0.6)
    covs = random_covariances(rng, p.n_goals, (0.8, 1.2)) * scale[:, None, None]
    goal = gmm_section(weights, means, covs)
    obstacles = {"truth": [], "prior": []}
    if p.n_discs:
        obstacles = _obstacles(rng, p, p.disc_box, p.n_discs, 0)
    doc = base_document(p, name, seed, passage=p.clearance, path_length=p.width + p.height / 2)
    doc.update(initial=initial, goal=goal, obstacles=obstacles)
    return doc


def crowd_body_radius(robots: int) -> float:
    r"""The robot body radius (km) for ``robots`` robots: the paper scenario's 0.01 km up to
    500 robots, :math:`0.01\sqrt{500 / N}` beyond (the scale benchmark's rule, so that
    :math:`\varphi \ge 2r` keeps holding), rounded to 0.01 m."""
    if robots <= 500:
        return PAPER_BODY_RADIUS
    return round(PAPER_BODY_RADIUS * math.sqrt(500.0 / robots), 5)


def crowd_rho_robot(robots: int) -> float:
    r"""The robot-robot influence radius :math:`\varphi` (km) for ``robots`` robots: the paper's
    0.1 km up to 500 robots, :math:`0.1\sqrt{500 / N}` beyond (the rule of the scale benchmark,
    ``benchmarks/run.py``, which keeps each robot's expected number of neighbours at the
    paper's level), rounded to 0.1 m."""
    if robots <= 500:
        return PAPER_RHO_ROBOT
    return round(PAPER_RHO_ROBOT * math.sqrt(500.0 / robots), 4)


@dataclass(frozen=True)
class CrowdParams(CommonParams):
    r"""Parameters of the ``crowd`` family: a large swarm through ``n_walls`` walls with
    ``gaps_per_wall`` wide gaps (the ``walls`` layout), with ``control.rho_robot``
    (:math:`\varphi`) set by :func:`crowd_rho_robot` and the body radius ``robots.radius`` by
    :func:`crowd_body_radius`: both shrink as :math:`\sqrt{500/N}` above 500 robots."""

    family: ClassVar[str] = "crowd"

    width: float = param(20.0, "region width W (km), a whole number")
    height: float = param(16.0, "region height H (km), a whole number")
    robots: int = param(3000, "number of robots N (phi = 0.1 sqrt(500 / N) km above 500)")
    n_walls: int = param(1, "number of walls")
    gaps_per_wall: int = param(2, "gaps in each wall")
    gap_width: float = param(3.0, "width of every gap (km)")
    wall_thickness: float = param(0.5, "wall thickness (km)")
    n_start: int = param(4, "start components (left strip)")
    n_goal: int = param(3, "goal components (right strip)")

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("n_walls", "gaps_per_wall"):
            require(getattr(self, name) >= 1, self.family, name, "must be >= 1")
        check_wall_layout(self, self.n_walls, self.gaps_per_wall, False)

    def as_walls(self) -> WallsParams:
        """The equivalent :class:`~adoc_cvx.scenarios.WallsParams` (correct prior)."""
        shared = {k: v for k, v in self.items() if k in WallsParams.__dataclass_fields__}
        return WallsParams(**shared)


def build_crowd(p: CrowdParams, name: str, seed: int, rng: np.random.Generator) -> dict:
    """The ``crowd`` document (see :class:`CrowdParams`)."""
    doc = build_walls(p.as_walls(), name, seed, rng)
    doc["control"] = {"rho_robot": crowd_rho_robot(p.robots)}
    doc["robots"]["radius"] = crowd_body_radius(p.robots)
    return doc


@dataclass(frozen=True)
class CrossingParams(CommonParams):
    """Parameters of the ``crossing`` family: two groups on an open field swap sides, group A
    from the left strip to the right strip on the upper lane, group B from right to left on
    the lower lane, ``lane_separation`` km apart.

    The robots are unlabelled: the planner moves mass to the goal components that are
    cheapest to reach, so the groups swap sides only where that is cheaper than moving along
    their own side to the other group's goal. The lanes must therefore lie farther apart than
    the two sides (``lane_separation >= width - 2``); with closer lanes every method would
    just exchange the groups' places on each side. Optimal transport never lets two flows
    meet head-on in an open field, so the lanes pass each other rather than cross."""

    family: ClassVar[str] = "crossing"

    width: float = param(10.0, "region width W (km), a whole number")
    height: float = param(16.0, "region height H (km), a whole number")
    robots: int = param(400, "number of robots N")
    lane_separation: float = param(9.0, "vertical distance between the two lanes (km)")
    weight_a: float = param(0.5, "share of the robots in group A (upper lane, left to right)")

    def __post_init__(self) -> None:
        super().__post_init__()
        require(
            self.lane_separation >= self.width - 2,
            self.family,
            "lane_separation",
            f"must be at least width - 2 = {self.width - 2:g} km (got {self.lane_separation!r}) "
            "so that swapping sides is the optimal transport",
        )
        require(
            self.lane_separation <= self.height - 3,
            self.family,
            "lane_separation",
            f"must be at most height - 3 = {self.height - 3:g} km (got "
            f"{self.lane_separation!r}) so that the lanes lie 1.5 km inside the region",
        )
        require(
            0.1 <= self.weight_a <= 0.9,
            self.family,
            "weight_a",
            f"must lie in [0.1, 0.9] (got {self.weight_a!r})",
        )


def build_crossing(p: CrossingParams, name: str, seed: int, rng: np.random.Generator) -> dict:
    """The ``crossing`` document (see :class:`CrossingParams`)."""
    w, h = p.width, p.height
    upper, lower = h / 2 + p.lane_separation / 2, h / 2 - p.lane_separation / 2
    left = rng.uniform(*START_STRIP, size=2)
    right = w - rng.uniform(*START_STRIP, size=2)
    dy = rng.uniform(-0.25, 0.25, size=4)
    starts = np.array([[left[0], upper + dy[0]], [right[0], lower + dy[1]]])
    goals = np.array([[right[1], upper + dy[2]], [left[1], lower + dy[3]]])
    weights = rounded_weights(np.array([p.weight_a, 1.0 - p.weight_a]))
    initial = gmm_section(weights, starts, random_covariances(rng, 2, (0.2, 0.4)))
    goal = gmm_section(weights, goals, random_covariances(rng, 2, (0.2, 0.4)))
    doc = base_document(p, name, seed, passage=4.0, path_length=w + h / 2)
    doc.update(initial=initial, goal=goal)
    return doc
