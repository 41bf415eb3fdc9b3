"""Occupancy grids and their distance field (see :mod:`adoc_cvx.world`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike
from scipy import ndimage

#: up to this reach (cells) :meth:`OccupancyGrid.closer_than` dilates by rows of runs instead
#: of computing the distance field: on the 400 x 320 paper grid the dilation took 0.4 ms at
#: 7 cells, 1.4 ms at 31 and 6.9 ms at 121, a fresh transform 5.4-6.5 ms each time
DILATION_MAX_REACH = 100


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

    def same_geometry(self, other: OccupancyGrid) -> bool:
        """Whether ``other`` has this grid's shape, resolution and origin (cell for cell the
        same cells, whatever they hold)."""
        return (
            self.shape == other.shape
            and self.resolution == other.resolution
            and self.origin == other.origin
        )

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
        rows, cols, inside = self._cell_coordinates(p[:, 0], p[:, 1])
        return rows.astype(np.intp), cols.astype(np.intp), inside

    def _cell_coordinates(
        self, xs: np.ndarray, ys: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Row and column (as floats, clipped into the grid) of the cell holding each point,
        and whether it is inside, for coordinate arrays of any (equal) shape."""
        ny, nx = self.shape
        cols = np.subtract(xs, self.origin[0])
        cols /= self.resolution
        np.floor(cols, out=cols)
        rows = np.subtract(ys, self.origin[1])
        rows /= self.resolution
        np.floor(rows, out=rows)
        inside = cols >= 0
        inside &= cols < nx
        inside &= rows >= 0
        inside &= rows < ny
        if not inside.all():
            np.clip(cols, 0, nx - 1, out=cols)
            np.clip(rows, 0, ny - 1, out=rows)
        return rows, cols, inside

    def _flat_cell_index(self, xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``row * nx + col`` of the cell of :meth:`cell_index` and whether the point is
        inside, for coordinate arrays of any (equal) shape."""
        rows, cols, inside = self._cell_coordinates(xs, ys)
        rows *= self.shape[1]
        rows += cols
        return rows.astype(np.intp), inside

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

    def segment_fractions(
        self, displacements: ArrayLike, *, spacing: float | None = None
    ) -> np.ndarray:
        """The sample fractions :meth:`segments_blocked` uses by default.

        ``t = k / m`` for ``k = 1..m``, one set for all segments, with
        ``m = max(1, ceil(max_i |d_i|_1 / spacing))``: consecutive samples of every segment
        are at most ``spacing`` apart in L1 distance (so along each axis too), and every
        stretch of a segment longer than that (L1) holds a sample.

        Parameters
        ----------
        displacements : array_like, shape (n, 2)
        spacing : float, optional
            Default: half a cell.

        Returns
        -------
        ndarray, shape (m,)
        """
        d = np.atleast_2d(np.asarray(displacements, dtype=float))
        step = 0.5 * self.resolution if spacing is None else float(spacing)
        if not (math.isfinite(step) and step > 0):
            raise ValueError(f"spacing must be a positive number, got {spacing!r}")
        longest = float(np.abs(d).sum(axis=1).max(initial=0.0))
        n_samples = max(1, math.ceil(longest / step))
        return np.arange(1, n_samples + 1) / n_samples

    def segments_blocked(
        self,
        starts: ArrayLike,
        displacements: ArrayLike,
        *,
        spacing: float | None = None,
        fractions: ArrayLike | None = None,
        outside: str = "blocked",
        leave_occupied: bool = False,
        skip_end_cells: bool = False,
    ) -> np.ndarray:
        """Whether each segment ``start -> start + displacement`` meets an occupied cell.

        Each segment is sampled at the points ``start + t * displacement``, all segments at
        once; it is blocked when a sample lies in an occupied cell (or outside the grid, see
        ``outside``). Points are sampled, not cells traversed: a segment may cut between two
        occupied cells that touch at a corner (cells are half-open, the corner point belongs
        to one of the four cells only), and it may miss a cell it crosses for less than the
        sample spacing (a clipped corner).

        Parameters
        ----------
        starts : array_like, shape (n, 2)
        displacements : array_like, shape (n, 2)
            ``end - start`` of each segment (km); given rather than the ends so that a
            caller moving by a displacement samples exactly the points it moves to.
        spacing : float, optional
            Sample spacing (km, L1) of the default fractions ``t = 1/m, ..., 1`` (the start
            itself is not sampled); half a cell by default (:meth:`segment_fractions`).
        fractions : array_like, shape (m,) or (n, m), optional
            The fractions ``t`` instead (per segment when two-dimensional).
        outside : {"blocked", "free", "nearest"}
            A sample outside the grid blocks (robots may not leave the region), never
            blocks, or counts as the nearest edge cell.
        leave_occupied : bool
            A segment starting in an occupied cell is blocked only by samples outside the
            grid (with ``outside="blocked"``): a robot may leave an obstacle.
        skip_end_cells : bool
            Samples in the start's or the end's own cell never block (line of sight: the
            target cell is seen, whatever it holds).

        Returns
        -------
        ndarray of bool, shape (n,)
        """
        if outside not in ("blocked", "free", "nearest"):
            raise ValueError(f"outside must be 'blocked', 'free' or 'nearest', got {outside!r}")
        p = np.atleast_2d(np.asarray(starts, dtype=float))
        d = np.atleast_2d(np.asarray(displacements, dtype=float))
        if p.ndim != 2 or p.shape[1] != 2 or d.shape != p.shape:
            raise ValueError(f"starts and displacements must be (n, 2), got {p.shape}, {d.shape}")
        t = self._fractions(d, spacing, fractions)
        if p.shape[0] == 0 or t.shape[1] == 0:
            return np.zeros(p.shape[0], dtype=bool)
        xs = t * d[:, 0:1]  # the samples p + t d, coordinate by coordinate
        xs += p[:, 0:1]
        ys = t * d[:, 1:2]
        ys += p[:, 1:2]
        cell, inside = self._flat_cell_index(xs, ys)
        hit = np.take(self.occupied.ravel(), cell)
        if outside != "nearest":
            hit &= inside
        if leave_occupied or skip_end_cells:
            start_cell, start_inside = self._flat_cell_index(p[:, 0], p[:, 1])
        if leave_occupied:
            hit &= ~(start_inside & self.occupied.ravel()[start_cell])[:, None]
        if skip_end_cells:
            end = p + d
            end_cell, end_inside = self._flat_cell_index(end[:, 0], end[:, 1])
            hit &= cell != np.where(start_inside, start_cell, -1)[:, None]
            hit &= cell != np.where(end_inside, end_cell, -1)[:, None]
        if outside == "blocked":
            hit |= ~inside
        return hit.any(axis=1)

    def segments_touch_occupied(
        self, starts: ArrayLike, displacements: ArrayLike, *, leave_start_cell: bool = True
    ) -> np.ndarray:
        """Whether each straight step ``start -> start + displacement`` touches an occupied
        cell, exactly (the swept test of :mod:`adoc_cvx.control.safety`).

        Unlike :meth:`segments_blocked`, nothing is sampled: the segment's points
        ``start + t * displacement``, ``0 < t <= 1``, are intersected with the closed square
        of every occupied cell its bounding box meets (slab method), so a step that cuts
        the corner of an occupied cell by any amount is caught, and so is one that slides
        along its edge. The start point itself (``t = 0``) is excluded, so a robot standing
        on the edge of an occupied cell may step away from it. A step whose end lies outside
        the grid also counts (the region is convex: both ends inside keep the whole step
        inside). A zero displacement never touches.

        Parameters
        ----------
        starts, displacements : array_like, shape (n, 2)
            Start points and ``end - start`` (km).
        leave_start_cell : bool
            The (half-open) cell holding the start is not counted when it is occupied, so a
            robot that the map now places in an obstacle may leave it.

        Returns
        -------
        ndarray of bool, shape (n,)
        """
        p = np.atleast_2d(np.asarray(starts, dtype=float))
        d = np.atleast_2d(np.asarray(displacements, dtype=float))
        if p.ndim != 2 or p.shape[1] != 2 or d.shape != p.shape:
            raise ValueError(f"starts and displacements must be (n, 2), got {p.shape}, {d.shape}")
        moving = np.any(d != 0, axis=1)
        end = p + d
        _, _, end_inside = self._cell_coordinates(end[:, 0], end[:, 1])
        touched = moving & ~end_inside
        seg = np.flatnonzero(moving & end_inside)
        if seg.size:
            cand_seg, rows, cols = self._swept_candidates(p[seg], d[seg], leave_start_cell)
            hit = _segment_meets_cells(
                p[seg][cand_seg], d[seg][cand_seg], rows, cols, self.resolution, self.origin
            )
            touched[seg[cand_seg[hit]]] = True
        return touched

    def _swept_candidates(
        self, p: np.ndarray, d: np.ndarray, leave_start_cell: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The occupied cells whose closed squares may meet each segment: ``(segment, row,
        col)`` triples, from the bounding boxes of pieces no longer than a cell per axis."""
        res, (ox, oy), (ny, nx) = self.resolution, self.origin, self.shape
        n_pieces = np.maximum(1, np.ceil(np.abs(d).max(axis=1) / res)).astype(np.intp)
        piece = np.repeat(np.arange(p.shape[0]), n_pieces)
        k = np.arange(piece.size) - np.repeat(np.cumsum(n_pieces) - n_pieces, n_pieces)
        a = p[piece] + (k / n_pieces[piece])[:, None] * d[piece]  # k = 0: the start, exactly
        b = p[piece] + ((k + 1) / n_pieces[piece])[:, None] * d[piece]  # last: the end
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        tol = 1e-9  # cells: a square touching the box edge within round-off is a candidate
        col_lo = np.ceil((lo[:, 0] - ox) / res - tol).astype(np.intp) - 1
        col_hi = np.floor((hi[:, 0] - ox) / res + tol).astype(np.intp)
        row_lo = np.ceil((lo[:, 1] - oy) / res - tol).astype(np.intp) - 1
        row_hi = np.floor((hi[:, 1] - oy) / res + tol).astype(np.intp)
        width = int((col_hi - col_lo).max()) + 1
        height = int((row_hi - row_lo).max()) + 1
        rows = (row_lo[:, None] + np.arange(height))[:, :, None] + np.zeros(width, np.intp)
        cols = (col_lo[:, None] + np.arange(width))[:, None, :] + np.zeros((1, height, 1), np.intp)
        valid = (rows <= row_hi[:, None, None]) & (cols <= col_hi[:, None, None])
        valid &= (rows >= 0) & (rows < ny) & (cols >= 0) & (cols < nx)
        flat = np.where(valid, rows * nx + cols, 0)
        valid &= np.take(self.occupied.ravel(), flat)
        if leave_start_cell:
            start_cell, start_inside = self._flat_cell_index(p[:, 0], p[:, 1])
            own = np.where(start_inside, start_cell, -1)[piece]
            valid &= flat != own[:, None, None]
        which, r_idx, c_idx = np.nonzero(valid)
        return piece[which], rows[which, r_idx, c_idx], cols[which, r_idx, c_idx]

    def _fractions(
        self, displacements: np.ndarray, spacing: float | None, fractions: ArrayLike | None
    ) -> np.ndarray:
        """The sample fractions of :meth:`segments_blocked` as an array (1 or n, m)."""
        if fractions is None:
            return self.segment_fractions(displacements, spacing=spacing)[None, :]
        t = np.asarray(fractions, dtype=float)
        t = t[None, :] if t.ndim == 1 else t
        n = displacements.shape[0]
        if t.ndim != 2 or t.shape[0] not in (1, n):
            raise ValueError(f"fractions must be (m,) or ({n}, m), got {t.shape}")
        return t

    def with_occupied(self, occupied: np.ndarray) -> OccupancyGrid:
        """A grid of this geometry with ``occupied``, whose :attr:`distance_field` is updated
        from this grid's (when computed) around the removed and added cells instead of from
        scratch (:func:`_updated_centre_distance`; the same values to the bit)."""
        new = OccupancyGrid(occupied, self.resolution, self.origin)
        self.__dict__.pop("_previous", None)  # keep one link: no chain of old grids
        object.__setattr__(new, "_previous", self)
        return new

    @cached_property
    def _centre_distance(self) -> np.ndarray:
        """Cells from each cell centre to the nearest occupied cell centre or the padding
        ring beyond the boundary, shape (ny, nx) (Euclidean distance transform)."""
        previous = self.__dict__.pop("_previous", None)
        if previous is not None and "_centre_distance" in previous.__dict__:
            updated = _updated_centre_distance(
                previous.occupied, previous.__dict__["_centre_distance"], self.occupied
            )
            if updated is not None:
                return updated
        padded = np.pad(self.occupied, 1, constant_values=True)
        return ndimage.distance_transform_edt(~padded)[1:-1, 1:-1]

    @cached_property
    def distance_field(self) -> np.ndarray:
        """Distance (km) from each cell centre to the nearest occupied cell or the region
        boundary, shape (ny, nx); 0 on occupied cells."""
        field = np.clip(self._centre_distance - 0.5, 0.0, None) * self.resolution
        field[self.occupied] = 0.0
        field.setflags(write=False)
        return field

    def closer_than(self, distance: float) -> np.ndarray:
        """Whether each cell's :attr:`distance_field` is below ``distance`` km, shape
        (ny, nx).

        Without the field at hand, a dilation of the occupied cells and the boundary ring by
        every cell offset whose centre distance passes the same test (in the same floating
        point: ``max(sqrt(dy^2 + dx^2) - 0.5, 0) * resolution < distance``) gives the same
        cells. The offsets form a disk, each of whose rows is a run ``|dx| <= w(dy)``, so the
        dilation is an OR of shifted rows of "occupied within w columns" arrays, which grow
        by two shifted ORs per w: about 4 x reach array ORs in all, against a distance
        transform's fixed cost (:data:`DILATION_MAX_REACH`).
        """
        if "distance_field" in self.__dict__ or distance <= 0:
            return self.distance_field < distance
        reach = int(math.ceil(distance / self.resolution + 1.0))  # farther offsets fail
        if reach > DILATION_MAX_REACH:
            return self.distance_field < distance
        k = np.arange(-reach, reach + 1)
        centre = np.sqrt((k[:, None] ** 2 + k[None, :] ** 2).astype(float))
        offsets = np.clip(centre - 0.5, 0.0, None) * self.resolution < distance
        half = offsets.sum(axis=1) // 2  # each row of the disk is a run symmetric in dx
        ny, nx = self.occupied.shape
        padded = np.pad(self.occupied, reach, constant_values=True)  # the boundary ring
        within = padded[:, reach : reach + nx].copy()  # occupied within w columns, w = 0
        near = np.zeros((ny, nx), dtype=bool)
        for w in range(int(half.max()) + 1):
            if w:
                within |= padded[:, reach - w : reach - w + nx]
                within |= padded[:, reach + w : reach + w + nx]
            for dy in np.flatnonzero((half == w) & offsets.any(axis=1)):
                near |= within[dy : dy + ny]  # row y reads padded row y + dy (offset dy - reach)
        return near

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


def _segment_meets_cells(
    p: np.ndarray,
    d: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    resolution: float,
    origin: tuple[float, float],
) -> np.ndarray:
    """Whether ``p + t d`` for some ``0 < t <= 1`` lies in the closed square of cell
    ``(row, col)``, element-wise (slab method); shapes (m, 2), (m, 2), (m,), (m,)."""
    lo = np.column_stack([origin[0] + cols * resolution, origin[1] + rows * resolution])
    hi = lo + resolution
    moving = d != 0
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (lo - p) / d, (hi - p) / d
    inside = (lo <= p) & (p <= hi)  # for an axis without motion: always or never in the slab
    t_min = np.where(moving, np.minimum(ta, tb), np.where(inside, -np.inf, np.inf))
    t_max = np.where(moving, np.maximum(ta, tb), np.where(inside, np.inf, -np.inf))
    t_enter = np.maximum(t_min.max(axis=1), 0.0)
    t_exit = np.minimum(t_max.min(axis=1), 1.0)
    return (t_enter <= t_exit) & (t_exit > 0.0)


# --------------------------------------------------------------------------------------
# Region and obstacle shapes
# --------------------------------------------------------------------------------------


def _changed_window(
    changed: np.ndarray, old_distance: np.ndarray
) -> tuple[np.ndarray, np.ndarray, tuple[int, int, int, int]]:
    """The rows and columns holding changed cells, and the window (r0, r1, c0, c1) of the
    cells within the largest old distance of their box: no other cell can change."""
    ny, nx = changed.shape
    rows = np.flatnonzero(changed.any(axis=1))
    cols = np.flatnonzero(changed.any(axis=0))
    reach = int(math.ceil(float(old_distance.max())))
    r0, r1 = max(rows[0] - reach, 0), min(rows[-1] + reach + 1, ny)
    c0, c1 = max(cols[0] - reach, 0), min(cols[-1] + reach + 1, nx)
    return rows, cols, (int(r0), int(r1), int(c0), int(c1))


def _updated_centre_distance(
    old_occupied: np.ndarray, old_distance: np.ndarray, occupied: np.ndarray
) -> np.ndarray | None:
    """The centre distance transform of ``occupied`` from that of ``old_occupied``, exactly;
    None when the cells that can change are most of the grid (then a full transform is as
    cheap).

    Removed cells first (:func:`_removed_centre_distance`), then added ones
    (:func:`_added_centre_distance`).
    """
    if np.array_equal(old_occupied, occupied):
        return old_distance
    kept = old_occupied & occupied
    distance = old_distance
    if np.any(old_occupied & ~occupied):
        distance = _removed_centre_distance(old_occupied, old_distance, kept)
        if distance is None:
            return None
    if np.array_equal(kept, occupied):
        return distance
    return _added_centre_distance(kept, distance, occupied)


def _added_centre_distance(
    old_occupied: np.ndarray, old_distance: np.ndarray, occupied: np.ndarray
) -> np.ndarray | None:
    """The transform after cells were only added (``occupied`` contains ``old_occupied``).

    The new distance is ``min(old, distance to the added cells)``. That can be smaller than
    the old one only where a cell's Chebyshev distance to the box of the added cells is below
    its old distance; there the distance to the added cells is the transform of that window
    (every added cell lies inside it).
    """
    added = occupied & ~old_occupied
    ny, nx = occupied.shape
    rows, cols, (r0, r1, c0, c1) = _changed_window(added, old_distance)
    rr = np.arange(r0, r1)[:, None]
    cc = np.arange(c0, c1)[None, :]
    chebyshev = np.maximum(
        np.maximum(rows[0] - rr, rr - rows[-1]).clip(0),
        np.maximum(cols[0] - cc, cc - cols[-1]).clip(0),
    )
    can_change = chebyshev < old_distance[r0:r1, c0:c1]
    hit_rows = np.flatnonzero(can_change.any(axis=1))
    hit_cols = np.flatnonzero(can_change.any(axis=0))
    w0, w1 = r0 + hit_rows[0], r0 + hit_rows[-1] + 1  # the added cells themselves can change
    v0, v1 = c0 + hit_cols[0], c0 + hit_cols[-1] + 1
    if (w1 - w0) * (v1 - v0) > 0.5 * ny * nx:
        return None
    to_added = ndimage.distance_transform_edt(~added[w0:w1, v0:v1])
    out = old_distance.copy()
    np.minimum(out[w0:w1, v0:v1], to_added, out=out[w0:w1, v0:v1])
    return out


def _removed_centre_distance(
    old_occupied: np.ndarray, old_distance: np.ndarray, occupied: np.ndarray
) -> np.ndarray | None:
    """The transform after cells were only removed (``occupied`` inside ``old_occupied``).

    Distances only grow. A cell whose old distance is below its distance to the removed
    cells keeps its nearest occupied cell, so its distance; the others (at most as far from
    the removed cells as the largest old distance) are recomputed by the transform of a
    window around them, on the padded grid (the padding ring stays occupied), grown until
    every recomputed distance is at most the distance to the nearest cell outside the window
    (an occupied cell outside is no nearer), where it is exact.
    """
    removed = old_occupied & ~occupied
    ny, nx = occupied.shape
    rows, cols, (r0, r1, c0, c1) = _changed_window(removed, old_distance)
    if (r1 - r0) * (c1 - c0) > 0.5 * ny * nx:
        return None
    to_removed = ndimage.distance_transform_edt(~removed[r0:r1, c0:c1])
    s_rows, s_cols = np.nonzero(old_distance[r0:r1, c0:c1] >= to_removed)  # the stale cells
    s_rows += r0
    s_cols += c0
    padded = np.pad(occupied, 1, constant_values=True)  # cell (r, c) is padded (r+1, c+1)
    top, bottom = int(s_rows.min()) + 1, int(s_rows.max()) + 2
    left, right = int(s_cols.min()) + 1, int(s_cols.max()) + 2
    margin = int(math.ceil(float(old_distance[s_rows, s_cols].max()))) + 1  # new >= old there
    while True:
        w0, w1 = max(top - margin, 0), min(bottom + margin, ny + 2)
        v0, v1 = max(left - margin, 0), min(right + margin, nx + 2)
        if (w1 - w0) * (v1 - v0) > 0.5 * (ny + 2) * (nx + 2):
            return None
        local = ndimage.distance_transform_edt(~padded[w0:w1, v0:v1])
        rr, cc = s_rows + 1 - w0, s_cols + 1 - v0
        inf = np.inf
        # distance to the nearest cell outside the window (none beyond the padded grid)
        outside = np.minimum.reduce(
            [
                rr + 1 if w0 > 0 else np.full(rr.shape, inf),
                (w1 - w0) - rr if w1 < ny + 2 else np.full(rr.shape, inf),
                cc + 1 if v0 > 0 else np.full(cc.shape, inf),
                (v1 - v0) - cc if v1 < nx + 2 else np.full(cc.shape, inf),
            ]
        )
        values = local[rr, cc]
        if np.all(values <= outside):
            out = old_distance.copy()
            out[s_rows, s_cols] = values
            return out
        margin *= 2
