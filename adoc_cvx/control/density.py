"""The density grid on which the attraction (53) is computed (decision 1 of
:mod:`adoc_cvx.control`).

Decisions (docs/decisions.md, "control"):

1. attraction on a density grid
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy import ndimage

from adoc_cvx.ot import GMM

__all__ = ["DensityGrid"]

_TRUNCATE = 4.0  # gaussian_filter truncation, in standard deviations
_WINDOW_SIGMAS = 7.0  # target components are evaluated within this many sigmas (e^-24.5)


@dataclass(frozen=True)
class DensityGrid:
    """A regular grid for the densities of (53); rows are y, like :class:`OccupancyGrid`.

    Parameters
    ----------
    origin : tuple of float
        Lower-left corner (x0, y0) of cell (0, 0), km.
    resolution : float
        Cell side, km.
    shape : tuple of int
        (ny, nx), each at least 3.
    """

    origin: tuple[float, float]
    resolution: float
    shape: tuple[int, int]

    def __post_init__(self) -> None:
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f"resolution must be a positive number, got {self.resolution}")
        ny, nx = (int(s) for s in self.shape)
        if ny < 3 or nx < 3:
            raise ValueError(f"a density grid needs at least 3 x 3 cells, got shape {self.shape}")
        object.__setattr__(self, "shape", (ny, nx))
        object.__setattr__(self, "origin", (float(self.origin[0]), float(self.origin[1])))
        object.__setattr__(self, "resolution", float(self.resolution))

    @classmethod
    def covering(cls, extent: tuple[float, float, float, float], resolution: float) -> DensityGrid:
        """The grid of side ``resolution`` whose cells cover ``extent = (x0, x1, y0, y1)``."""
        x0, x1, y0, y1 = (float(e) for e in extent)
        if not (x1 > x0 and y1 > y0):
            raise ValueError(f"extent {extent} is empty")
        nx = max(3, math.ceil((x1 - x0) / resolution - 1e-9))
        ny = max(3, math.ceil((y1 - y0) / resolution - 1e-9))
        return cls((x0, y0), resolution, (ny, nx))

    @property
    def cell_area(self) -> float:
        """Area of one cell, km^2."""
        return self.resolution**2

    def cell_centers(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell-centre coordinates ``xs (nx,)``, ``ys (ny,)``."""
        ny, nx = self.shape
        res = self.resolution
        return (
            self.origin[0] + (np.arange(nx) + 0.5) * res,
            self.origin[1] + (np.arange(ny) + 0.5) * res,
        )

    def _stencil(self, points: np.ndarray):
        """Triangular-shaped-cloud (quadratic B-spline) stencils along x and y.

        For each axis: node indices (n, 3), weights (n, 3), weight derivatives per km (n, 3)
        and a mask of points not clamped. Points closer than one cell centre to the grid's
        edge are clamped onto the second outermost centre (zero gradient there).
        """
        ny, nx = self.shape
        res = self.resolution
        out = []
        for coord, size, origin in (
            (points[:, 0], nx, self.origin[0]),
            (points[:, 1], ny, self.origin[1]),
        ):
            f = (coord - origin) / res - 0.5
            free = (f > 1.0) & (f < size - 2.0)
            f = np.clip(f, 1.0, size - 2.0)
            centre = np.rint(f).astype(np.intp)
            d = f - centre  # in [-1/2, 1/2]
            weights = np.column_stack([0.5 * (0.5 - d) ** 2, 0.75 - d**2, 0.5 * (0.5 + d) ** 2])
            slopes = np.column_stack([d - 0.5, -2.0 * d, 0.5 + d]) / res
            out.append((centre[:, None] + np.arange(-1, 2), weights, slopes, free))
        return out

    def deposit(self, points: ArrayLike) -> np.ndarray:
        """Triangular-shaped-cloud counts of the points, shape (ny, nx), summing to
        ``len(points)``."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        ny, nx = self.shape
        (ix, wx, _, _), (iy, wy, _, _) = self._stencil(p)
        flat = (iy[:, :, None] * nx + ix[:, None, :]).ravel()
        weights = (wy[:, :, None] * wx[:, None, :]).ravel()
        return np.bincount(flat, weights=weights, minlength=ny * nx).reshape(ny, nx)

    def interpolate(self, field: np.ndarray, points: ArrayLike) -> np.ndarray:
        """Quadratic B-spline interpolant of a (ny, nx) field at points (n, 2); the adjoint of
        :meth:`deposit`."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        (ix, wx, _, _), (iy, wy, _, _) = self._stencil(p)
        values = field[iy[:, :, None], ix[:, None, :]]
        return np.einsum("nab,na,nb->n", values, wy, wx)

    def interpolate_gradient(self, field: np.ndarray, points: ArrayLike) -> np.ndarray:
        """Exact gradient (n, 2) of :meth:`interpolate` (continuous in the points)."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        (ix, wx, sx, free_x), (iy, wy, sy, free_y) = self._stencil(p)
        values = field[iy[:, :, None], ix[:, None, :]]
        gx = np.einsum("nab,na,nb->n", values, wy, sx)
        gy = np.einsum("nab,na,nb->n", values, sy, wx)
        return np.column_stack([gx * free_x, gy * free_y])

    def smooth(self, field: np.ndarray, bandwidth: float) -> np.ndarray:
        """Convolution with a Gaussian kernel (zero padding) whose variance is
        ``bandwidth**2 - resolution**2 / 4``: together with the variance res^2/4 that one
        deposit or interpolation adds, the net kernel has standard deviation ``bandwidth``."""
        variance = bandwidth**2 - 0.25 * self.resolution**2
        if variance <= 0:
            raise ValueError(
                f"bandwidth {bandwidth} km is too small for grid resolution {self.resolution} km"
            )
        return ndimage.gaussian_filter(
            field,
            sigma=math.sqrt(variance) / self.resolution,
            mode="constant",
            cval=0.0,
            truncate=_TRUNCATE,
        )

    def sample_gmm(self, gmm: GMM) -> np.ndarray:
        """The mixture density at the cell centres, shape (ny, nx).

        Axis-aligned components are evaluated together as one separable matrix product;
        the others one by one, each inside a window of 7 standard deviations.
        """
        if gmm.dim != 2:
            raise ValueError(f"the target PDF must be two-dimensional, got dim {gmm.dim}")
        xs, ys = self.cell_centers()
        covs = gmm.covariances
        det = covs[:, 0, 0] * covs[:, 1, 1] - covs[:, 0, 1] ** 2
        norm = gmm.weights / (2.0 * np.pi * np.sqrt(det))
        scale = np.maximum(np.abs(covs[:, 0, 0]), np.abs(covs[:, 1, 1]))
        diagonal = np.abs(covs[:, 0, 1]) <= 1e-12 * scale
        out = np.zeros(self.shape)
        if diagonal.any():
            mu = gmm.means[diagonal]
            fx = np.exp(-0.5 * (xs[:, None] - mu[None, :, 0]) ** 2 / covs[diagonal, 0, 0])
            fy = np.exp(-0.5 * (ys[:, None] - mu[None, :, 1]) ** 2 / covs[diagonal, 1, 1])
            out += (fy * norm[diagonal]) @ fx.T
        res = self.resolution
        for comp in np.flatnonzero(~diagonal):  # loop over non-axis-aligned components only
            mx, my = gmm.means[comp]
            half = _WINDOW_SIGMAS * math.sqrt(np.linalg.eigvalsh(covs[comp])[-1])
            c0 = max(0, math.floor((mx - half - self.origin[0]) / res))
            c1 = min(self.shape[1], math.ceil((mx + half - self.origin[0]) / res) + 1)
            r0 = max(0, math.floor((my - half - self.origin[1]) / res))
            r1 = min(self.shape[0], math.ceil((my + half - self.origin[1]) / res) + 1)
            if c0 >= c1 or r0 >= r1:
                continue
            # the quadratic form on the window's (dx, dy) grid; adoc_cvx.ot.mahalanobis_squared
            # would need every cell as a point and rounds differently (other positions)
            prec = np.linalg.inv(covs[comp])
            dx = xs[c0:c1][None, :] - mx
            dy = ys[r0:r1][:, None] - my
            maha = prec[0, 0] * dx**2 + 2.0 * prec[0, 1] * dx * dy + prec[1, 1] * dy**2
            out[r0:r1, c0:c1] += norm[comp] * np.exp(-0.5 * maha)
        return out
