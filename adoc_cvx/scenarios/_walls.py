"""Families made of vertical walls: ``walls`` (k walls with gaps, optional prior errors in
both directions and an enclosed goal), ``narrow`` (one gap in one wall) and ``maze`` (a
serpentine, optionally with a short cut the prior gets wrong).

Each builder returns the YAML-form document of :func:`adoc_cvx.scenarios._common.base_document`
with ``initial``, ``goal`` and ``obstacles`` filled in; see :mod:`adoc_cvx.scenarios` for
the rules all families follow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ._common import (
    START_STRIP,
    CommonParams,
    base_document,
    param,
    require,
    strip_mixtures,
)

__all__ = [
    "WallsParams",
    "NarrowParams",
    "MazeParams",
    "build_walls",
    "build_narrow",
    "build_maze",
    "check_wall_layout",
]

#: Inner half-size (km) of the square ring that ``enclose_goal`` puts around a goal.
RING_HALF_SIZE = 1.0


@dataclass(frozen=True)
class WallsParams(CommonParams):
    """Parameters of the ``walls`` family: ``n_walls`` vertical walls between the start (left)
    and the goal (right), each with ``gaps_per_wall`` gaps of width ``gap_width``."""

    width: float = param(20.0, "region width W (km), a whole number")
    height: float = param(16.0, "region height H (km), a whole number")
    robots: int = param(500, "number of robots N")
    n_walls: int = param(2, "number of walls (centred on whole x, >= 2 km apart)")
    gaps_per_wall: int = param(2, "true gaps in each wall (>= 1)")
    gap_width: float = param(2.0, "width of every gap (km)")
    wall_thickness: float = param(0.5, "wall thickness (km)")
    n_start: int = param(2, "start components (left strip)")
    n_goal: int = param(3, "goal components (right strip)")
    prior_closed_gap: bool = param(False, "the prior shows one real gap closed")
    prior_open_gap: bool = param(False, "the prior shows one extra gap that is closed in truth")
    enclose_goal: bool = param(False, "a ring of true walls (not in the prior) encloses a goal")

    family: ClassVar[str] = "walls"

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("n_walls", "gaps_per_wall"):
            require(getattr(self, name) >= 1, self.family, name, "must be >= 1")
        slots = self.gaps_per_wall + (1 if self.prior_open_gap else 0)
        check_wall_layout(self, self.n_walls, slots, self.enclose_goal)


@dataclass(frozen=True)
class NarrowParams(CommonParams):
    """Parameters of the ``narrow`` family: one wall across the middle with a single gap of
    width ``gap_width``; the prior map is correct."""

    width: float = param(16.0, "region width W (km), a whole number")
    height: float = param(12.0, "region height H (km), a whole number")
    robots: int = param(500, "number of robots N")
    gap_width: float = param(1.2, "width of the single gap (km)")
    wall_thickness: float = param(0.5, "wall thickness (km)")
    n_start: int = param(2, "start components (left strip)")
    n_goal: int = param(2, "goal components (right strip)")

    family: ClassVar[str] = "narrow"

    def __post_init__(self) -> None:
        super().__post_init__()
        check_wall_layout(self, 1, 1, False)

    def as_walls(self) -> WallsParams:
        """The equivalent :class:`WallsParams` (one wall, one gap, correct prior)."""
        return WallsParams(
            width=self.width,
            height=self.height,
            robots=self.robots,
            resolution=self.resolution,
            max_steps=self.max_steps,
            n_walls=1,
            gaps_per_wall=1,
            gap_width=self.gap_width,
            wall_thickness=self.wall_thickness,
            n_start=self.n_start,
            n_goal=self.n_goal,
        )


@dataclass(frozen=True)
class MazeParams(CommonParams):
    """Parameters of the ``maze`` family: a serpentine of ``n_walls`` walls, open alternately
    at the top and the bottom by ``gap_width``; optionally a straight short cut through
    every wall that the prior gets wrong."""

    width: float = param(20.0, "region width W (km), a whole number")
    height: float = param(12.0, "region height H (km), a whole number")
    robots: int = param(500, "number of robots N")
    n_walls: int = param(4, "number of serpentine walls (centred on whole x, >= 2 km apart)")
    gap_width: float = param(2.0, "width of the openings at the wall ends and of the short cut")
    wall_thickness: float = param(0.5, "wall thickness (km)")
    n_start: int = param(2, "start components (left strip)")
    n_goal: int = param(2, "goal components (right strip)")
    prior_closed_gap: bool = param(False, "a true short cut that the prior shows closed")
    prior_open_gap: bool = param(False, "the prior shows a short cut that is closed in truth")

    family: ClassVar[str] = "maze"

    def __post_init__(self) -> None:
        super().__post_init__()
        family = self.family
        for name in ("n_walls", "n_start", "n_goal"):
            require(getattr(self, name) >= 1, family, name, "must be >= 1")
        _check_thickness(self)
        xs = wall_positions(family, self.width, self.n_walls)
        spacing = np.diff(xs).min() if xs.size > 1 else math.inf
        require(
            spacing - self.wall_thickness >= 1.5,
            family,
            "n_walls",
            f"corridors between the walls would be narrower than 1.5 km in width {self.width:g}",
        )
        require(
            0.5 <= self.gap_width <= self.height / 3,
            family,
            "gap_width",
            f"must lie in [0.5, height / 3 = {self.height / 3:g}] km (got {self.gap_width!r})",
        )
        require(
            not (self.prior_closed_gap and self.prior_open_gap),
            family,
            "prior_open_gap",
            "give at most one of prior_closed_gap and prior_open_gap",
        )
        if self.prior_closed_gap or self.prior_open_gap:
            _shortcut_candidates(family, self.gap_width, self.height)
        _check_bands(family, self.height, self.n_start, "n_start", 1.0)
        _check_bands(family, self.height, self.n_goal, "n_goal", 1.0)


def _check_thickness(p: Any) -> None:
    require(
        0.1 <= p.wall_thickness <= 1.0,
        p.family,
        "wall_thickness",
        f"must lie in [0.1, 1] km (got {p.wall_thickness!r})",
    )


def check_wall_layout(p: Any, n_walls: int, slots: int, ring: bool) -> None:
    """The checks ``walls`` and ``narrow`` share: the walls, ``slots`` gaps per wall and the
    start and goal components fit (with room for the goal's ring if ``ring``)."""
    family = p.family
    for name in ("n_start", "n_goal"):
        require(getattr(p, name) >= 1, family, name, "must be >= 1")
    require(
        0.5 <= p.gap_width <= p.height / 2,
        family,
        "gap_width",
        f"must lie in [0.5, height / 2 = {p.height / 2:g}] km (got {p.gap_width!r})",
    )
    _check_thickness(p)
    wall_positions(family, p.width, n_walls)
    gap_candidates(family, slots, p.gap_width, p.height)
    _check_bands(family, p.height, p.n_start, "n_start", 1.0)
    separation = RING_HALF_SIZE + p.wall_thickness + 0.1 if ring else 1.0
    _check_bands(family, p.height, p.n_goal, "n_goal", separation)


# --- geometry ------------------------------------------------------------------------------


def wall_positions(family: str, width: float, n_walls: int) -> np.ndarray:
    """x of the walls' centres (whole km), shape (n_walls,): evenly between the start and
    goal strips, at least 4 km from both sides and 2 km apart."""
    lo, hi = START_STRIP[1], width - START_STRIP[1]
    k = np.arange(1, n_walls + 1)
    xs = np.floor(lo + (hi - lo) * k / (n_walls + 1) + 0.5)
    ok = xs.min() >= 4 and xs.max() <= width - 4
    ok = ok and (n_walls == 1 or np.diff(xs).min() >= 2)
    require(
        bool(ok),
        family,
        "n_walls",
        f"{n_walls} wall(s) do not fit in width {width:g} km (walls stand at whole x, at "
        "least 4 km from the sides and 2 km apart)",
    )
    return xs


def gap_candidates(family: str, n_slots: int, gap_width: float, height: float) -> list:
    """For each of ``n_slots`` equal horizontal bands of a wall, the possible gap centres
    (half-integer y, so a row of collocation means runs through the gap) that keep the gap
    0.5 km inside its band; raises if a band has none."""
    band = height / n_slots
    half = 0.5 * gap_width + 0.5
    out = []
    for k in range(n_slots):
        lo, hi = k * band + half, (k + 1) * band - half
        centres = np.arange(math.ceil(lo - 0.5), math.floor(hi - 0.5) + 1) + 0.5
        require(
            centres.size > 0,
            family,
            "gap_width",
            f"{n_slots} gap(s) of {gap_width:g} km do not fit in one wall of height "
            f"{height:g} km (each needs gap_width + 1 km of wall around it)",
        )
        out.append(centres)
    return out


def _check_bands(family: str, height: float, n: int, name: str, separation: float) -> None:
    """``n`` components one per band (see ``strip_means``) stay ``separation`` km apart."""
    band = height / n
    require(
        band - 2 * min(0.25 * band, 0.5) >= separation and band >= 1.5,
        family,
        name,
        f"{n} components do not fit in height {height:g} km ({separation:g} km apart)",
    )


def _shortcut_candidates(family: str, gap_width: float, height: float) -> np.ndarray:
    """Centres (half-integer y) of a short cut that keeps 1 km of wall to the end openings."""
    lo, hi = 1.5 * gap_width + 1.0, height - 1.5 * gap_width - 1.0
    centres = np.arange(math.ceil(lo - 0.5), math.floor(hi - 0.5) + 1) + 0.5
    require(
        centres.size > 0,
        family,
        "gap_width",
        f"no room for a short cut of {gap_width:g} km between the openings in height {height:g} km",
    )
    return centres


def wall_items(
    x: float, thickness: float, gaps: list[tuple[float, float]], height: float
) -> list[dict]:
    """Rect items of a vertical wall centred at ``x`` spanning [0, height] except ``gaps``
    (pairs (y0, y1), km)."""
    x0, x1 = round(x - 0.5 * thickness, 3), round(x + 0.5 * thickness, 3)
    items, y = [], 0.0
    for g0, g1 in sorted(gaps):
        if g0 > y:
            items.append({"rect": [x0, round(y, 3), x1, round(g0, 3)]})
        y = max(y, g1)
    if y < height:
        items.append({"rect": [x0, round(y, 3), x1, float(height)]})
    return items


def ring_items(
    centre: np.ndarray, half_size: float, thickness: float, size: tuple[float, float]
) -> list[dict]:
    """Rect items of a closed square ring around ``centre`` (inner half-size, thickness in
    km), clipped to the region [0, W] x [0, H] (whose boundary then closes it)."""
    cx, cy = (float(v) for v in centre)
    a, b = half_size, half_size + thickness
    sides = [
        (cx - b, cy - b, cx - a, cy + b),
        (cx + a, cy - b, cx + b, cy + b),
        (cx - a, cy - b, cx + a, cy - a),
        (cx - a, cy + a, cx + a, cy + b),
    ]
    items = []
    for x0, y0, x1, y1 in sides:
        x0, y0 = max(x0, 0.0), max(y0, 0.0)
        x1, y1 = min(x1, size[0]), min(y1, size[1])
        if x1 > x0 and y1 > y0:
            items.append({"rect": [round(x0, 3), round(y0, 3), round(x1, 3), round(y1, 3)]})
    return items


# --- builders ------------------------------------------------------------------------------


def build_walls(p: WallsParams, name: str, seed: int, rng: np.random.Generator) -> dict:
    """The ``walls`` document (see :class:`WallsParams`)."""
    family = p.family
    xs = wall_positions(family, p.width, p.n_walls)
    half = 0.5 * p.gap_width
    fake_wall = int(rng.integers(p.n_walls)) if p.prior_open_gap else -1
    true_gaps, prior_gaps = [], []
    for k in range(p.n_walls):
        n_slots = p.gaps_per_wall + (1 if k == fake_wall else 0)
        slots = [
            float(rng.choice(c)) for c in gap_candidates(family, n_slots, p.gap_width, p.height)
        ]
        fake = int(rng.integers(n_slots)) if k == fake_wall else -1
        gaps = [(c - half, c + half) for c in slots]
        true_gaps.append([g for i, g in enumerate(gaps) if i != fake])
        prior_gaps.append(list(gaps))
    if p.prior_closed_gap:
        k = int(rng.integers(p.n_walls))
        hidden = true_gaps[k][int(rng.integers(len(true_gaps[k])))]
        prior_gaps[k] = [g for g in prior_gaps[k] if g != hidden]
    initial, goal, goal_means = strip_mixtures(rng, p)
    truth = [
        i for k, x in enumerate(xs) for i in wall_items(x, p.wall_thickness, true_gaps[k], p.height)
    ]
    prior = [
        i
        for k, x in enumerate(xs)
        for i in wall_items(x, p.wall_thickness, prior_gaps[k], p.height)
    ]
    if p.enclose_goal:
        target = goal_means[int(rng.integers(p.n_goal))]
        truth += ring_items(target, RING_HALF_SIZE, p.wall_thickness, (p.width, p.height))
    doc = base_document(p, name, seed, passage=p.gap_width, path_length=p.width + p.height / 2)
    doc.update(initial=initial, goal=goal, obstacles={"truth": truth, "prior": prior})
    return doc


def build_narrow(p: NarrowParams, name: str, seed: int, rng: np.random.Generator) -> dict:
    """The ``narrow`` document (see :class:`NarrowParams`): the walls family with one wall
    and one gap."""
    return build_walls(p.as_walls(), name, seed, rng)


def build_maze(p: MazeParams, name: str, seed: int, rng: np.random.Generator) -> dict:
    """The ``maze`` document (see :class:`MazeParams`)."""
    family = p.family
    xs = wall_positions(family, p.width, p.n_walls)
    g, h = p.gap_width, p.height
    flip = int(rng.integers(2))
    openings = [(h - g, h) if (k + flip) % 2 == 0 else (0.0, g) for k in range(p.n_walls)]
    shortcut = None
    if p.prior_closed_gap or p.prior_open_gap:
        c = float(rng.choice(_shortcut_candidates(family, g, h)))
        shortcut = (c - 0.5 * g, c + 0.5 * g)
    truth_gaps = [[o] for o in openings]
    prior_gaps = [[o] for o in openings]
    if shortcut is not None:
        for gaps in truth_gaps if p.prior_closed_gap else prior_gaps:
            gaps.append(shortcut)
    initial, goal, _ = strip_mixtures(rng, p)
    truth = [i for k, x in enumerate(xs) for i in wall_items(x, p.wall_thickness, truth_gaps[k], h)]
    prior = [i for k, x in enumerate(xs) for i in wall_items(x, p.wall_thickness, prior_gaps[k], h)]
    spacing = float(np.diff(xs).min()) if xs.size > 1 else p.width
    passage = min(g, spacing - p.wall_thickness)
    route = p.width + (p.n_walls + 1) * h  # up and down every corridor
    doc = base_document(p, name, seed, passage=passage, path_length=route)
    doc.update(initial=initial, goal=goal, obstacles={"truth": truth, "prior": prior})
    return doc
