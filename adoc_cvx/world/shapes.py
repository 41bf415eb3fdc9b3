"""The region, obstacle shapes, parsing and rasterization (see :mod:`adoc_cvx.world`)."""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from adoc_cvx.exceptions import ConfigError
from adoc_cvx.params import Checks
from adoc_cvx.world.grid import OccupancyGrid

if TYPE_CHECKING:
    import matplotlib.path


def _is_real(value: object) -> bool:
    """A real number (Python or NumPy), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _points_array(points: ArrayLike, name: str = "points") -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.ndim == 1 and p.shape == (2,):
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"{name} must have shape (n, 2), got {p.shape}")
    return p


@dataclass(frozen=True)
class Region:
    """The region of interest W = [0, width] x [0, height] (km).

    Parameters
    ----------
    width, height : float
        Positive and finite.
    """

    width: float
    height: float

    def __post_init__(self) -> None:
        check = Checks(self, sep=" ")  # a ParameterError (a ValueError) names each bad side
        for name in ("width", "height"):
            value = getattr(self, name)
            if check.require(
                name,
                _is_real(value) and math.isfinite(value) and value > 0,
                "must be a positive finite number",
            ):
                object.__setattr__(self, name, float(value))
        check.done()

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1) = (0, 0, width, height)."""
        return (0.0, 0.0, self.width, self.height)

    def contains(self, points: ArrayLike) -> np.ndarray:
        """Whether each point lies in the closed region.

        Parameters
        ----------
        points : array_like, shape (n, 2)

        Returns
        -------
        ndarray of bool, shape (n,)
        """
        p = _points_array(points)
        return (
            (p[:, 0] >= 0.0) & (p[:, 0] <= self.width) & (p[:, 1] >= 0.0) & (p[:, 1] <= self.height)
        )


def _check_finite(values: Sequence[float], what: str) -> None:
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"{what} must be finite, got {list(values)}")


@dataclass(frozen=True)
class Rect:
    """Closed axis-aligned rectangle [x0, x1] x [y0, y1] (km); requires x1 > x0, y1 > y0."""

    x0: float
    y0: float
    x1: float
    y1: float

    kind = "rect"

    def __post_init__(self) -> None:
        values = [float(v) for v in (self.x0, self.y0, self.x1, self.y1)]
        _check_finite(values, "coordinates [x0, y0, x1, y1]")
        x0, y0, x1, y1 = values
        if not x1 > x0:
            raise ValueError(f"x1 must be > x0 (non-zero width), got x0={x0:g}, x1={x1:g}")
        if not y1 > y0:
            raise ValueError(f"y1 must be > y0 (non-zero height), got y0={y0:g}, y1={y1:g}")
        for name, v in zip(("x0", "y0", "x1", "y1"), values, strict=True):
            object.__setattr__(self, name, v)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1)."""
        return (self.x0, self.y0, self.x1, self.y1)

    @property
    def area(self) -> float:
        """Area in km^2."""
        return (self.x1 - self.x0) * (self.y1 - self.y0)

    def contains(self, points: ArrayLike) -> np.ndarray:
        """Whether each point lies in the closed rectangle.

        Parameters
        ----------
        points : array_like, shape (n, 2)

        Returns
        -------
        ndarray of bool, shape (n,)
        """
        p = _points_array(points)
        x, y = p[:, 0], p[:, 1]
        return (x >= self.x0) & (x <= self.x1) & (y >= self.y0) & (y <= self.y1)


@dataclass(frozen=True)
class Circle:
    """Closed disk of centre (cx, cy) and radius r > 0 (km)."""

    cx: float
    cy: float
    r: float

    kind = "circle"

    def __post_init__(self) -> None:
        values = [float(v) for v in (self.cx, self.cy, self.r)]
        _check_finite(values, "[cx, cy, r]")
        if not values[2] > 0:
            raise ValueError(f"radius must be > 0, got {values[2]:g}")
        for name, v in zip(("cx", "cy", "r"), values, strict=True):
            object.__setattr__(self, name, v)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1) of the bounding box."""
        return (self.cx - self.r, self.cy - self.r, self.cx + self.r, self.cy + self.r)

    @property
    def area(self) -> float:
        """Area in km^2."""
        return math.pi * self.r**2

    def contains(self, points: ArrayLike) -> np.ndarray:
        """Whether each point lies in the closed disk.

        Parameters
        ----------
        points : array_like, shape (n, 2)

        Returns
        -------
        ndarray of bool, shape (n,)
        """
        p = _points_array(points)
        return (p[:, 0] - self.cx) ** 2 + (p[:, 1] - self.cy) ** 2 <= self.r**2


def _segments_cross(vertices: np.ndarray) -> tuple[int, int] | None:
    """First pair (i, j) of non-adjacent polygon edges that intersect, or None.

    Edge i joins vertex i to vertex i + 1 (cyclically). Vectorised over all edge pairs
    (polygons are small); touching counts as crossing.
    """
    n = len(vertices)
    a = vertices
    b = np.roll(vertices, -1, axis=0)
    i, j = np.triu_indices(n, k=2)
    keep = ~((i == 0) & (j == n - 1))  # first and last edges share vertex 0
    i, j = i[keep], j[keep]
    if i.size == 0:
        return None
    p1, p2, q1, q2 = a[i], b[i], a[j], b[j]

    def orient(u: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
        return (v[:, 0] - u[:, 0]) * (w[:, 1] - u[:, 1]) - (v[:, 1] - u[:, 1]) * (w[:, 0] - u[:, 0])

    def on_segment(u: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
        # w collinear with u-v: does it lie within the segment's bounding box?
        return (
            (np.minimum(u[:, 0], v[:, 0]) <= w[:, 0])
            & (w[:, 0] <= np.maximum(u[:, 0], v[:, 0]))
            & (np.minimum(u[:, 1], v[:, 1]) <= w[:, 1])
            & (w[:, 1] <= np.maximum(u[:, 1], v[:, 1]))
        )

    o1, o2 = orient(p1, p2, q1), orient(p1, p2, q2)
    o3, o4 = orient(q1, q2, p1), orient(q1, q2, p2)
    proper = (o1 * o2 < 0) & (o3 * o4 < 0)
    touching = (
        ((o1 == 0) & on_segment(p1, p2, q1))
        | ((o2 == 0) & on_segment(p1, p2, q2))
        | ((o3 == 0) & on_segment(q1, q2, p1))
        | ((o4 == 0) & on_segment(q1, q2, p2))
    )
    hit = np.flatnonzero(proper | touching)
    if hit.size == 0:
        return None
    return int(i[hit[0]]), int(j[hit[0]])


@dataclass(frozen=True)
class Polygon:
    """Closed simple polygon given by its vertices (km), in either orientation.

    Parameters
    ----------
    vertices : sequence of (x, y)
        At least 3 finite vertices, no repeated closing vertex needed; the polygon must have
        non-zero area and must not self-intersect.
    """

    vertices: tuple[tuple[float, float], ...]

    kind = "polygon"

    def __post_init__(self) -> None:
        try:
            v = np.asarray(self.vertices, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"vertices must be a list of [x, y] pairs ({exc})") from None
        if v.ndim != 2 or v.shape[1] != 2:
            raise ValueError(f"vertices must be a list of [x, y] pairs, got shape {v.shape}")
        if len(v) >= 2 and np.array_equal(v[0], v[-1]):
            v = v[:-1]  # an explicitly closed ring
        if len(v) < 3:
            raise ValueError(f"a polygon needs at least 3 vertices, got {len(v)}")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"vertices must be finite, got {v.tolist()}")
        if np.any(np.all(v == np.roll(v, -1, axis=0), axis=1)):
            raise ValueError("consecutive vertices must differ (repeated vertex)")
        crossing = _segments_cross(v)
        if crossing is not None:
            raise ValueError(
                f"polygon self-intersects: edge {crossing[0]} meets edge {crossing[1]}"
            )
        if abs(self._signed_area(v)) <= 0.0:
            raise ValueError("polygon has zero area (collinear vertices)")
        object.__setattr__(self, "vertices", tuple((float(x), float(y)) for x, y in v))

    @staticmethod
    def _signed_area(v: np.ndarray) -> float:
        x, y = v[:, 0], v[:, 1]
        return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1) of the bounding box."""
        v = np.asarray(self.vertices)
        return (
            float(v[:, 0].min()),
            float(v[:, 1].min()),
            float(v[:, 0].max()),
            float(v[:, 1].max()),
        )

    @property
    def area(self) -> float:
        """Area in km^2 (shoelace formula)."""
        return abs(self._signed_area(np.asarray(self.vertices)))

    @cached_property
    def _path(self) -> matplotlib.path.Path:
        # imported here: a run without polygons or figures does not load matplotlib
        from matplotlib.path import Path

        return Path(np.asarray(self.vertices), closed=False)

    def contains(self, points: ArrayLike) -> np.ndarray:
        """Whether each point lies in the polygon.

        Uses :meth:`matplotlib.path.Path.contains_points`; points exactly on an edge may go
        either way.

        Parameters
        ----------
        points : array_like, shape (n, 2)

        Returns
        -------
        ndarray of bool, shape (n,)
        """
        p = _points_array(points)
        if p.shape[0] == 0:
            return np.zeros(0, dtype=bool)
        return self._path.contains_points(p)


Shape = Rect | Circle | Polygon

#: Configuration key -> shape class, in the order error messages list them.
SHAPE_KINDS: dict[str, type[Rect] | type[Circle] | type[Polygon]] = {
    "rect": Rect,
    "circle": Circle,
    "polygon": Polygon,
}

_EXPECTED = {
    "rect": (4, "[x0, y0, x1, y1]"),
    "circle": (3, "[cx, cy, r]"),
}


def _number_list(value: object, kind: str) -> list[float]:
    count, layout = _EXPECTED[kind]
    if isinstance(value, str | bytes) or not isinstance(value, Sequence):
        raise ValueError(f"expected a list of {count} numbers {layout}, got {value!r}")
    if len(value) != count:
        raise ValueError(f"expected {count} numbers {layout}, got {len(value)}: {list(value)!r}")
    out = []
    for v in value:
        if not _is_real(v):
            raise ValueError(f"expected {count} numbers {layout}, got {list(value)!r}")
        out.append(float(v))
    return out


def _build_shape(kind: str, value: object) -> Shape:
    if kind == "polygon":
        if isinstance(value, str | bytes) or not isinstance(value, Sequence):
            raise ValueError(f"expected a list of [x, y] vertices, got {value!r}")
        for k, vertex in enumerate(value):
            if (
                isinstance(vertex, str | bytes)
                or not isinstance(vertex, Sequence)
                or len(vertex) != 2
                or not all(_is_real(c) for c in vertex)
            ):
                raise ValueError(f"vertex {k} must be a pair of numbers [x, y], got {vertex!r}")
        return Polygon(tuple((float(x), float(y)) for x, y in value))
    numbers = _number_list(value, kind)
    return SHAPE_KINDS[kind](*numbers)


def parse_obstacles(
    items: Sequence[Mapping[str, object]], region: Region, *, label: str = "obstacles"
) -> tuple[Shape, ...]:
    """Build obstacle shapes from configuration items.

    Parameters
    ----------
    items : sequence of mapping
        Each item has exactly one key: ``{"rect": [x0, y0, x1, y1]}``,
        ``{"circle": [cx, cy, r]}`` or ``{"polygon": [[x, y], ...]}`` (km).
    region : Region
        Every shape must lie inside the closed region.
    label : str, keyword-only
        Prefix naming the list in error messages, e.g. ``"obstacles.truth"``.

    Returns
    -------
    tuple of Rect, Circle or Polygon

    Raises
    ------
    ConfigError
        (a ``ValueError``) naming the item by index and kind, e.g.
        ``"obstacles.truth[3] (circle): radius must be > 0, got 0"``.
    """
    if isinstance(items, str | bytes | Mapping) or not isinstance(items, Sequence):
        raise ConfigError(f"{label}: expected a list of obstacles, got {type(items).__name__}")
    shapes: list[Shape] = []
    allowed = ", ".join(SHAPE_KINDS)
    tol = 1e-9 * max(region.width, region.height)
    for index, item in enumerate(items):
        where = f"{label}[{index}]"
        if not isinstance(item, Mapping) or len(item) != 1:
            raise ConfigError(
                f"{where}: expected a mapping with exactly one key out of {allowed}, got {item!r}"
            )
        ((kind, value),) = item.items()
        if kind not in SHAPE_KINDS:
            raise ConfigError(f"{where}: unknown obstacle kind {kind!r}; expected one of {allowed}")
        try:
            shape = _build_shape(kind, value)
        except ValueError as exc:
            raise ConfigError(f"{where} ({kind}): {exc}") from None
        x0, y0, x1, y1 = shape.bounds
        if x0 < -tol or y0 < -tol or x1 > region.width + tol or y1 > region.height + tol:
            raise ConfigError(
                f"{where} ({kind}): must lie inside the region [0, {region.width:g}] x "
                f"[0, {region.height:g}], but its bounding box is "
                f"[{x0:g}, {y0:g}, {x1:g}, {y1:g}]"
            )
        shapes.append(shape)
    return tuple(shapes)


def _cells_along(n: int, res: float, lo: float, hi: float) -> tuple[int, int]:
    """Index range [i0, i1) of cells whose centre (i + 0.5) * res may lie in [lo, hi]."""
    i0 = max(int(math.floor(lo / res - 0.5)), 0)
    i1 = min(int(math.ceil(hi / res - 0.5)) + 1, n)
    return i0, max(i1, i0)


def rasterize(shapes: Sequence[Shape], region: Region, resolution: float = 0.05) -> OccupancyGrid:
    """Occupancy grid of the union of shapes over the region.

    A cell is occupied when its centre lies in (the closed set of) some shape. Each shape is
    tested only on the cell centres inside its bounding box, in closed form for rectangles
    and circles and with :meth:`matplotlib.path.Path.contains_points` for polygons.

    Parameters
    ----------
    shapes : sequence of Rect, Circle or Polygon
    region : Region
        Its width and height must be whole multiples of ``resolution`` (to 1e-6 cells).
    resolution : float
        Cell side in km.

    Returns
    -------
    OccupancyGrid
        Shape (round(height / resolution), round(width / resolution)), origin (0, 0).
    """
    if not (_is_real(resolution) and math.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be a positive finite number, got {resolution!r}")
    res = float(resolution)
    counts = []
    for name, size in (("width", region.width), ("height", region.height)):
        cells = size / res
        if abs(cells - round(cells)) > 1e-6:
            raise ValueError(
                f"region {name} {size:g} km is not a whole number of {res:g} km cells "
                f"({cells:.6g}); choose a resolution that divides it"
            )
        counts.append(int(round(cells)))
    nx, ny = counts
    occupied = np.zeros((ny, nx), dtype=bool)
    for shape in shapes:
        bx0, by0, bx1, by1 = shape.bounds
        c0, c1 = _cells_along(nx, res, bx0, bx1)
        r0, r1 = _cells_along(ny, res, by0, by1)
        if c0 >= c1 or r0 >= r1:
            continue
        xs = (np.arange(c0, c1) + 0.5) * res
        ys = (np.arange(r0, r1) + 0.5) * res
        if isinstance(shape, Rect):
            inside = ((ys >= shape.y0) & (ys <= shape.y1))[:, None] & (
                (xs >= shape.x0) & (xs <= shape.x1)
            )[None, :]
        elif isinstance(shape, Circle):
            inside = (ys[:, None] - shape.cy) ** 2 + (xs[None, :] - shape.cx) ** 2 <= shape.r**2
        elif isinstance(shape, Polygon):
            gx, gy = np.meshgrid(xs, ys)
            inside = shape.contains(np.column_stack([gx.ravel(), gy.ravel()])).reshape(gx.shape)
        else:
            raise TypeError(f"unsupported shape {shape!r}; expected Rect, Circle or Polygon")
        occupied[r0:r1, c0:c1] |= inside
    return OccupancyGrid(occupied, res, (0.0, 0.0))


# --------------------------------------------------------------------------------------
# Range sensing
# --------------------------------------------------------------------------------------
