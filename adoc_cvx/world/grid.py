"""Occupancy grids and their distance field (see :mod:`adoc_cvx.world`)."""

from __future__ import annotations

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
