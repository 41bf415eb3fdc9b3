"""Occupancy grids and their distance field (see :mod:`adoc_cvx.world`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike
from scipy import ndimage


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

    def segment_fractions(
        self, displacements: ArrayLike, *, spacing: float | None = None
    ) -> np.ndarray:
        """The sample fractions :meth:`segments_blocked` uses by default.

        ``t = k / m`` for ``k = 1..m``, one set for all segments, with
        ``m = max(1, ceil(max_i |d_i|_1 / spacing))``: consecutive samples of every segment
        are at most ``spacing`` apart along each axis (the L1 length bounds the number of
        cell crossings).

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

    # long: one vectorised pass; the keyword variants are a few masks on the same samples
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

        Each segment is sampled at the points ``start + t * displacement``, all segments
        at once; it is blocked when a sample lies in an occupied cell (or outside the grid,
        see ``outside``). Points are sampled, not cells traversed: cells are half-open
        (module docstring), so a diagonal through the common corner of two occupied cells
        only touches the free cell that owns the corner and is not blocked, and a segment
        that cuts across a cell's corner for less than the sample spacing can be missed.

        Parameters
        ----------
        starts : array_like, shape (n, 2)
        displacements : array_like, shape (n, 2)
            ``end - start`` of each segment (km); given rather than the ends so that callers
            that move by a displacement sample exactly the points they move to.
        spacing : float, optional
            Sample spacing (km) for the default fractions, see :meth:`segment_fractions`
            (half a cell by default: samples ``t = 1/m, ..., 1``, the start itself is not
            sampled).
        fractions : array_like, shape (m,) or (n, m), optional
            The sample fractions ``t`` instead (per segment when two-dimensional), e.g.
            including 0 to check the start, or excluding 1.
        outside : {"blocked", "free", "nearest"}
            A sample outside the grid blocks (``"blocked"``: robots may not leave the
            region), never blocks (``"free"``), or counts as the nearest edge cell
            (``"nearest"``).
        leave_occupied : bool
            A segment that starts in an occupied cell is blocked only by samples outside the
            grid (``outside="blocked"``), so that a robot can leave an obstacle.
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
        if fractions is None:
            t = self.segment_fractions(d, spacing=spacing)[None, :]
        else:
            t = np.asarray(fractions, dtype=float)
            t = t[None, :] if t.ndim == 1 else t
            if t.ndim != 2 or t.shape[0] not in (1, p.shape[0]):
                raise ValueError(f"fractions must be (m,) or ({p.shape[0]}, m), got {t.shape}")
        n, n_samples = p.shape[0], t.shape[1]
        if n == 0 or n_samples == 0:
            return np.zeros(n, dtype=bool)
        points = (p[:, None, :] + t[:, :, None] * d[:, None, :]).reshape(-1, 2)
        rows, cols, inside = self.cell_index(points)
        hit = self.occupied[rows, cols]
        if outside != "nearest":
            hit &= inside
        hit = hit.reshape(n, n_samples)
        inside = inside.reshape(n, n_samples)
        if leave_occupied or skip_end_cells:
            r0, c0, in0 = self.cell_index(p)
        if leave_occupied:
            hit &= ~(in0 & self.occupied[r0, c0])[:, None]
        if skip_end_cells:
            nx = self.shape[1]
            r1, c1, in1 = self.cell_index(p + d)
            cell = (rows * nx + cols).reshape(n, n_samples)
            hit &= cell != np.where(in0, r0 * nx + c0, -1)[:, None]
            hit &= cell != np.where(in1, r1 * nx + c1, -1)[:, None]
        if outside == "blocked":
            hit |= ~inside
        return hit.any(axis=1)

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
