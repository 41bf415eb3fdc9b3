"""The region, its obstacles and occupancy grids.

Conventions
-----------
The region is W = [0, width] x [0, height] in km. An :class:`OccupancyGrid` stores a boolean
array ``occupied`` of shape (ny, nx); cell (r, c) covers
x in [x0 + c*res, x0 + (c+1)*res) and y in [y0 + r*res, y0 + (r+1)*res): rows are y.

Distances (for the APF obstacle repulsion rho_i) are measured to the nearest occupied cell
*or the region boundary*: the grid is padded with one ring of occupied cells before the
Euclidean distance transform. The field is the distance from a cell centre to the nearest
occupied cell centre minus half a cell (so it approximates the distance to the occupied
cell's edge, and is 0 inside obstacles); between centres it is interpolated bilinearly.

Obstacles and rasterization
---------------------------
Obstacles are closed sets given by frozen shapes :class:`Rect`, :class:`Circle` and
:class:`Polygon` (each with ``.contains(points)``, ``.kind``, ``.bounds``, ``.area``), parsed
from configuration items by :func:`parse_obstacles`. :func:`rasterize` marks a cell occupied
when its *centre* lies in a shape (closed: boundary included). The rasterized area therefore
differs from the true area by at most the cells the shape's boundary passes through (about
perimeter x resolution), and an obstacle thinner than one cell may vanish.

Range sensing (paper Section II)
--------------------------------
The field of view of robot i is the closed disk of radius r around x_i; the sensed set S(t)
is their union. On the grid, :func:`sensed_mask` marks cell (r, c) sensed exactly when
``(xc - x_i)**2 + (yc - y_i)**2 <= r**2`` for some robot, with (xc, yc) the cell centre. It
is computed exactly, with no robots x cells work: for each robot and each grid row its disk
crosses, the sensed columns form one interval (end points fixed up against the rule above);
the intervals go into a per-row difference array (``numpy.bincount``) whose running sum is
the union. Cost: n_robots x (2 r / resolution) intervals plus one pass over the grid.

With ``occlusion=True`` a cell is sensed only if it is also in line of sight: the segment
from the robot to the cell centre, sampled every resolution / 3 at most, meets no occupied
cell of ``truth`` other than the target cell itself and the robot's own cell (the first wall
cell along a ray is seen, what lies behind it is not). Robots farther than
r + sqrt(2) resolution from every occupied cell cannot be occluded and take the exact disk
path; the others are processed in vectorised batches (a summed-area table of the
occluders skips every segment whose bounding box holds none).

The decisions behind these rules are recorded in ``docs/decisions.md``.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from matplotlib.path import Path
from numpy.typing import ArrayLike
from scipy import ndimage
from scipy.spatial import cKDTree

from adoc_cvx.exceptions import ConfigError

__all__ = [
    "OccupancyGrid",
    "Region",
    "Rect",
    "Circle",
    "Polygon",
    "Shape",
    "SHAPE_KINDS",
    "parse_obstacles",
    "rasterize",
    "sensed_mask",
]


@dataclass(frozen=True)
class OccupancyGrid:
    """A boolean occupancy grid over the region.

    Parameters
    ----------
    occupied : ndarray of bool, shape (ny, nx)
        ``True`` where the cell is occupied; rows are y.
    resolution : float
        Cell side in km.
    origin : tuple of float
        (x0, y0) of the lower-left corner of cell (0, 0).
    """

    occupied: np.ndarray
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        occ = np.asarray(self.occupied, dtype=bool)
        if occ.ndim != 2:
            raise ValueError(f"occupied must be 2-D (ny, nx), got shape {occ.shape}")
        if not (np.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f"resolution must be a positive number, got {self.resolution}")
        occ = occ.copy()
        occ.setflags(write=False)
        object.__setattr__(self, "occupied", occ)
        object.__setattr__(self, "resolution", float(self.resolution))
        object.__setattr__(self, "origin", (float(self.origin[0]), float(self.origin[1])))

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx)."""
        return self.occupied.shape  # type: ignore[return-value]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) in km, for ``imshow(..., origin="lower")``."""
        ny, nx = self.shape
        x0, y0 = self.origin
        return (x0, x0 + nx * self.resolution, y0, y0 + ny * self.resolution)

    def cell_centers(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell-centre coordinates.

        Returns
        -------
        xs : ndarray, shape (nx,)
        ys : ndarray, shape (ny,)
        """
        ny, nx = self.shape
        x0, y0 = self.origin
        res = self.resolution
        return x0 + (np.arange(nx) + 0.5) * res, y0 + (np.arange(ny) + 0.5) * res

    def cell_index(self, points: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Row and column of the cell holding each point.

        Parameters
        ----------
        points : array_like, shape (n, 2)

        Returns
        -------
        rows, cols : ndarray of int, shape (n,)
            Clipped into the grid.
        inside : ndarray of bool, shape (n,)
            Whether the point lies inside the grid's extent.
        """
        p = np.atleast_2d(np.asarray(points, dtype=float))
        ny, nx = self.shape
        cols_f = np.floor((p[:, 0] - self.origin[0]) / self.resolution)
        rows_f = np.floor((p[:, 1] - self.origin[1]) / self.resolution)
        inside = (cols_f >= 0) & (cols_f < nx) & (rows_f >= 0) & (rows_f < ny)
        cols = np.clip(cols_f, 0, nx - 1).astype(np.intp)
        rows = np.clip(rows_f, 0, ny - 1).astype(np.intp)
        return rows, cols, inside

    def is_occupied(self, points: ArrayLike) -> np.ndarray:
        """Whether each point lies in an occupied cell; points outside the grid count as
        occupied (robots may not leave the region).

        Parameters
        ----------
        points : array_like, shape (n, 2)

        Returns
        -------
        ndarray of bool, shape (n,)
        """
        rows, cols, inside = self.cell_index(points)
        return ~inside | self.occupied[rows, cols]

    @cached_property
    def distance_field(self) -> np.ndarray:
        """Distance (km) from each cell centre to the nearest occupied cell or the region
        boundary, shape (ny, nx); 0 on occupied cells."""
        padded = np.pad(self.occupied, 1, constant_values=True)
        centre_dist = ndimage.distance_transform_edt(~padded)[1:-1, 1:-1]
        field = np.clip(centre_dist - 0.5, 0.0, None) * self.resolution
        field[self.occupied] = 0.0
        field.setflags(write=False)
        return field

    @cached_property
    def _distance_gradient(self) -> tuple[np.ndarray, np.ndarray]:
        gy, gx = np.gradient(self.distance_field, self.resolution)
        return gx, gy

    def _fractional_index(self, points: np.ndarray) -> np.ndarray:
        res = self.resolution
        cols = (points[:, 0] - self.origin[0]) / res - 0.5
        rows = (points[:, 1] - self.origin[1]) / res - 0.5
        return np.vstack([rows, cols])

    def distance_to_obstacle(self, points: ArrayLike) -> np.ndarray:
        """Distance (km) from each point to the nearest occupied cell or region boundary.

        Parameters
        ----------
        points : array_like, shape (n, 2)

        Returns
        -------
        ndarray, shape (n,)
        """
        p = np.atleast_2d(np.asarray(points, dtype=float))
        idx = self._fractional_index(p)
        return ndimage.map_coordinates(self.distance_field, idx, order=1, mode="nearest")

    def distance_and_gradient(self, points: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Distance to the nearest obstacle and its spatial gradient at each point.

        Parameters
        ----------
        points : array_like, shape (n, 2)

        Returns
        -------
        distance : ndarray, shape (n,)
        gradient : ndarray, shape (n, 2)
            d(distance)/dx, d(distance)/dy (points away from obstacles).
        """
        p = np.atleast_2d(np.asarray(points, dtype=float))
        idx = self._fractional_index(p)
        gx, gy = self._distance_gradient
        dist = ndimage.map_coordinates(self.distance_field, idx, order=1, mode="nearest")
        grad = np.column_stack(
            [
                ndimage.map_coordinates(gx, idx, order=1, mode="nearest"),
                ndimage.map_coordinates(gy, idx, order=1, mode="nearest"),
            ]
        )
        return dist, grad


# --------------------------------------------------------------------------------------
# Region and obstacle shapes
# --------------------------------------------------------------------------------------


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
        for name in ("width", "height"):
            value = getattr(self, name)
            if not (_is_real(value) and math.isfinite(value) and value > 0):
                raise ValueError(f"Region {name} must be a positive finite number, got {value!r}")
            object.__setattr__(self, name, float(value))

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
    def _path(self) -> Path:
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

_SENSE_BATCH_ELEMENTS = 2_000_000  # robot-rows per vectorised batch (memory bound)
_OCCLUSION_BATCH_ELEMENTS = 4_000_000  # robot x cell x sample lookups per batch
_DENSE_FACTOR = 2.0  # intervals per padded cell above which the dense method is used


def _same_geometry(a: OccupancyGrid, b: OccupancyGrid) -> bool:
    return a.shape == b.shape and a.resolution == b.resolution and a.origin == b.origin


def _disk_intervals(
    grid: OccupancyGrid, positions: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per robot and grid row, the column interval [c_lo, c_hi] of sensed cell centres.

    Returns flat arrays (rows, c_lo, c_hi) over valid (non-empty, in-grid) intervals.
    """
    ny, nx = grid.shape
    res = grid.resolution
    x0, y0 = grid.origin
    r2 = radius * radius
    px = positions[:, 0:1]
    py = positions[:, 1:2]
    half = int(math.ceil(radius / res)) + 1
    offsets = np.arange(-half, half + 1)
    base = np.floor((positions[:, 1] - y0) / res).astype(np.int64)
    rows = base[:, None] + offsets[None, :]
    dy = y0 + (rows + 0.5) * res - py
    dy2 = dy * dy
    rem = r2 - dy2
    valid = (rem >= 0.0) & (rows >= 0) & (rows < ny)
    half_width = np.sqrt(np.where(valid, rem, 0.0))
    c_lo = np.ceil((px - half_width - x0) / res - 0.5)
    c_hi = np.floor((px + half_width - x0) / res - 0.5)

    def inside(cols: np.ndarray) -> np.ndarray:
        dx = x0 + (cols + 0.5) * res - px
        return dx * dx + dy2 <= r2

    # Fix the end points up against the exact rule (floating-point rounding of sqrt).
    c_lo = np.where(inside(c_lo - 1.0), c_lo - 1.0, c_lo)
    c_lo = np.where(inside(c_lo), c_lo, c_lo + 1.0)
    c_hi = np.where(inside(c_hi + 1.0), c_hi + 1.0, c_hi)
    c_hi = np.where(inside(c_hi), c_hi, c_hi - 1.0)
    c_lo = np.maximum(c_lo, 0.0)
    c_hi = np.minimum(c_hi, nx - 1.0)
    valid &= c_lo <= c_hi
    return rows[valid], c_lo[valid].astype(np.int64), c_hi[valid].astype(np.int64)


def _disk_union(grid: OccupancyGrid, positions: np.ndarray, radius: float) -> np.ndarray:
    ny, nx = grid.shape
    half = int(math.ceil(radius / grid.resolution)) + 1
    n_intervals = positions.shape[0] * (2 * half + 1)
    if n_intervals > _DENSE_FACTOR * (ny + 2 * half) * (nx + 2 * half):
        return _disk_union_dense(grid, positions, radius)
    return _disk_union_intervals(grid, positions, radius)


def _disk_union_dense(grid: OccupancyGrid, positions: np.ndarray, radius: float) -> np.ndarray:
    """Exact disk union for dense swarms: distance transform of the robots' cells, then an
    exact nearest-robot test (k-d tree) on the thin band where the cell level is ambiguous.

    A robot lies within resolution / sqrt(2) of its cell centre, so a cell centre within
    r - resolution / sqrt(2) of an occupied robot cell's centre is certainly sensed and one
    farther than r + resolution / sqrt(2) from all of them certainly is not.
    """
    ny, nx = grid.shape
    res = grid.resolution
    x0, y0 = grid.origin
    pad = int(math.ceil(radius / res)) + 2
    cols = np.floor((positions[:, 0] - x0) / res).astype(np.int64) + pad
    rows = np.floor((positions[:, 1] - y0) / res).astype(np.int64) + pad
    keep = (rows >= 0) & (rows < ny + 2 * pad) & (cols >= 0) & (cols < nx + 2 * pad)
    if not keep.any():
        return np.zeros((ny, nx), dtype=bool)
    holds_robot = np.zeros((ny + 2 * pad, nx + 2 * pad), dtype=bool)
    holds_robot[rows[keep], cols[keep]] = True
    cell_dist = ndimage.distance_transform_edt(~holds_robot)[pad:-pad, pad:-pad] * res
    slack = res / math.sqrt(2.0) + 1e-9 * max(1.0, radius)
    mask = cell_dist <= radius - slack
    band_r, band_c = np.nonzero((cell_dist > radius - slack) & (cell_dist <= radius + slack))
    if band_r.size:
        near = positions[keep]
        tree = cKDTree(near)
        centres = np.column_stack([x0 + (band_c + 0.5) * res, y0 + (band_r + 0.5) * res])
        _, idx = tree.query(centres, k=1, distance_upper_bound=radius + slack)
        found = idx < near.shape[0]
        idx = np.where(found, idx, 0)
        dx = centres[:, 0] - near[idx, 0]
        dy = centres[:, 1] - near[idx, 1]
        mask[band_r, band_c] = found & (dx * dx + dy * dy <= radius * radius)
    return mask


def _disk_union_intervals(grid: OccupancyGrid, positions: np.ndarray, radius: float) -> np.ndarray:
    ny, nx = grid.shape
    stride = nx + 1
    # Per-row difference array: +1 where an interval starts, -1 one past its end. Counts
    # stay below 2**53, so float64 weights (one bincount) sum exactly.
    diff = np.zeros(ny * stride)
    rows_per_robot = 2 * (int(math.ceil(radius / grid.resolution)) + 1) + 1
    batch = max(1, _SENSE_BATCH_ELEMENTS // rows_per_robot)
    for lo in range(0, positions.shape[0], batch):
        rows, c_lo, c_hi = _disk_intervals(grid, positions[lo : lo + batch], radius)
        flat = rows * stride
        marks = np.concatenate([flat + c_lo, flat + c_hi + 1])
        signs = np.concatenate([np.ones(flat.size), -np.ones(flat.size)])
        diff += np.bincount(marks, weights=signs, minlength=ny * stride)
    coverage = np.cumsum(diff.reshape(ny, stride), axis=1)
    return coverage[:, :nx] > 0.5


def _visible_cells(
    occluders: np.ndarray,
    grid: OccupancyGrid,
    positions: np.ndarray,
    radius: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the cells in line of sight within the disk of each robot.

    A segment can only meet cells inside the bounding box of its two end cells, so a
    summed-area table first clears every candidate whose box holds no occluder other than
    the target and robot cells; only the rest are sampled.
    """
    ny, nx = grid.shape
    res = grid.resolution
    x0, y0 = grid.origin
    half = int(math.ceil(radius / res)) + 1
    # Pad so that every cell a robot's disk can reach has an index (padding is free space).
    pad = half + 1
    occ = np.zeros((ny + 2 * pad, nx + 2 * pad), dtype=bool)
    occ[pad:-pad, pad:-pad] = occluders
    width = occ.shape[1]
    occ_flat = occ.ravel()
    table = np.zeros((occ.shape[0] + 1, width + 1), dtype=np.int64)
    table[1:, 1:] = np.cumsum(np.cumsum(occ, axis=0), axis=1)
    off = np.arange(-half, half + 1)
    d_rows, d_cols = (a.ravel() for a in np.meshgrid(off, off, indexing="ij"))
    n_samples = int(math.ceil(3.0 * radius / res)) + 1
    t = np.arange(1, n_samples) / n_samples  # interior points of each segment
    batch = max(1, _OCCLUSION_BATCH_ELEMENTS // (d_rows.size * 8))
    out_rows, out_cols = [], []
    for lo in range(0, positions.shape[0], batch):
        p = positions[lo : lo + batch]
        r_cell = np.floor((p[:, 1] - y0) / res).astype(np.int64)
        c_cell = np.floor((p[:, 0] - x0) / res).astype(np.int64)
        rows = r_cell[:, None] + d_rows[None, :]
        cols = c_cell[:, None] + d_cols[None, :]
        dx = x0 + (cols + 0.5) * res - p[:, 0:1]
        dy = y0 + (rows + 0.5) * res - p[:, 1:2]
        keep = (dx * dx + dy * dy <= radius * radius) & (rows >= 0) & (rows < ny)
        keep &= (cols >= 0) & (cols < nx)
        robot, cand = np.nonzero(keep)
        rows_k, cols_k = rows[robot, cand], cols[robot, cand]
        dx_k, dy_k = dx[robot, cand], dy[robot, cand]
        # Occluders in the bounding box of (robot cell, target cell), padded coordinates.
        rr, rc = r_cell[robot] + pad, c_cell[robot] + pad
        tr, tc = rows_k + pad, cols_k + pad
        r_lo, r_hi = np.minimum(rr, tr), np.maximum(rr, tr) + 1
        c_lo, c_hi = np.minimum(rc, tc), np.maximum(rc, tc) + 1
        in_box = table[r_hi, c_hi] - table[r_lo, c_hi] - table[r_hi, c_lo] + table[r_lo, c_lo]
        target_flat = tr * width + tc
        robot_flat = rr * width + rc
        in_box -= occ_flat[target_flat]
        in_box -= occ_flat[robot_flat] & (robot_flat != target_flat)
        seen = in_box == 0
        check = np.flatnonzero(~seen)
        if check.size:
            sx = p[robot[check], 0:1] + t[None, :] * dx_k[check, None]
            sy = p[robot[check], 1:2] + t[None, :] * dy_k[check, None]
            s_flat = (np.floor((sy - y0) / res).astype(np.int64) + pad) * width + (
                np.floor((sx - x0) / res).astype(np.int64) + pad
            )
            blocked = occ_flat[s_flat]
            blocked &= s_flat != target_flat[check, None]
            blocked &= s_flat != robot_flat[check, None]
            seen[check] = ~blocked.any(axis=1)
        out_rows.append(rows_k[seen])
        out_cols.append(cols_k[seen])
    if not out_rows:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(out_rows), np.concatenate(out_cols)


def sensed_mask(
    grid: OccupancyGrid,
    positions: ArrayLike,
    radius: float,
    *,
    occlusion: bool = False,
    truth: OccupancyGrid | None = None,
) -> np.ndarray:
    """Cells covered by the robots' range sensors, S(t) of the paper (Section II).

    A cell is sensed when its centre lies within ``radius`` of some robot (closed disk);
    see the module docstring for the exact, vectorised method.

    Parameters
    ----------
    grid : OccupancyGrid
        Supplies the geometry (shape, resolution, origin); its occupancy is not used unless
        it is also the occluder (``occlusion=True`` and ``truth=None``).
    positions : array_like, shape (n, 2)
        Robot positions (km); robots outside the grid still sense the cells within reach.
    radius : float
        Sensor range r (km), > 0.
    occlusion : bool, keyword-only
        If True, cells hidden behind occupied ``truth`` cells are not sensed (line of sight).
        Off by default, as in the paper.
    truth : OccupancyGrid or None, keyword-only
        The occluding obstacles (same geometry as ``grid``); defaults to ``grid``.

    Returns
    -------
    ndarray of bool, shape (ny, nx)
    """
    p = _points_array(positions, "positions")
    if not np.all(np.isfinite(p)):
        raise ValueError("positions contain non-finite values (NaN or inf)")
    if not (_is_real(radius) and math.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be a positive finite number, got {radius!r}")
    radius = float(radius)
    if p.shape[0] == 0:
        return np.zeros(grid.shape, dtype=bool)
    if not occlusion:
        return _disk_union(grid, p, radius)
    occ_grid = grid if truth is None else truth
    if not _same_geometry(occ_grid, grid):
        raise ValueError(
            f"truth must have the geometry of grid (shape {grid.shape}, resolution "
            f"{grid.resolution}, origin {grid.origin}); got shape {occ_grid.shape}, "
            f"resolution {occ_grid.resolution}, origin {occ_grid.origin}"
        )
    occluders = occ_grid.occupied
    # Distance from each cell centre to the nearest occupied cell centre, km (inf if none).
    if occluders.any():
        clearance = ndimage.distance_transform_edt(~occluders) * grid.resolution
    else:
        clearance = np.full(grid.shape, np.inf)
    rows, cols, inside = grid.cell_index(p)
    # A robot lies within resolution / sqrt(2) of its cell centre; samples lie within the
    # disk, and a sample can sit in an occupied cell only if that cell's centre is within
    # radius + resolution / sqrt(2) of the robot.
    free_view = inside & (clearance[rows, cols] > radius + math.sqrt(2.0) * grid.resolution)
    mask = (
        _disk_union(grid, p[free_view], radius) if free_view.any() else np.zeros(grid.shape, bool)
    )
    shadowed = p[~free_view]
    if shadowed.shape[0]:
        vis_rows, vis_cols = _visible_cells(occluders, grid, shadowed, radius)
        mask[vis_rows, vis_cols] = True
    return mask
