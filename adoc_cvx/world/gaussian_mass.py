r"""Gaussian-obstacle inner products :math:`\langle g, m_k\rangle` (eqs. 37 and 42).

:func:`obstacle_mass` computes :math:`\langle g, m\rangle = \int_W \mathcal{N}(x; \mu, \Sigma)
m(x)\,dx` with :math:`m` piecewise constant on the cells. Mass outside :math:`W` counts as
free (the region boundary is not an obstacle for this term; robots are kept inside by the
controller). Gaussians are truncated at 5 standard deviations (error < 1e-6).

Fast path, for many means sharing a covariance (:class:`ObstacleField`): the grid is
convolved (FFT) once with the exact cell-integral kernel :math:`K[d_r, d_c] =
\int_{\mathrm{cell}(d_r, d_c)} \mathcal{N}(x; 0, \Sigma)\,dx` (erf products for diagonal
:math:`\Sigma`; otherwise x is conditioned on y, exact erf in x and 3-point Gauss-Legendre
in y within each row), which gives the exact inner product for a mean at any cell centre;
other means are interpolated bilinearly, with error at most
:math:`\tfrac{h^2}{8}\, 4\varphi(1)\,[(\Sigma^{-1})_{xx} + (\Sigma^{-1})_{yy}]`
(about 1.2e-3 for 0.05 km cells and :math:`\Sigma = 0.5 I`; 3e-4 measured).

Exact path, for covariances shared by too few means to pay for a convolution (chosen per
covariance group by a measured cost model): per mean, the rows within 5 standard deviations,
conditioning x on y; the row integral is exact (erf) for diagonal :math:`\Sigma` and 3-point
Gauss-Legendre otherwise, and the x integral over each run of occupied cells in a row is
exact (erf).

Change of the mass between two maps that differ in a box (:func:`obstacle_mass_change`, the
planner's "cost raised" check): the mass is linear in the map, so it is the mass of the
difference image, one FFT convolution of the changed window per covariance.

Decisions (docs/decisions.md, "world"):

* obstacle mass outside W is free
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike
from scipy import fft as sp_fft
from scipy import ndimage
from scipy.special import ndtr

from adoc_cvx.world.grid import OccupancyGrid

_TRUNCATION_SIGMAS = 5.0  # Gaussian kernels and windows extend this many std devs
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(3)
# Relative costs, measured on this implementation: one exact (mean, run, quadrature node)
# term versus one padded cell of an FFT field (kernel, two FFTs, interpolation); they
# choose the path per covariance group in obstacle_mass.
_EXACT_COST_PER_RUN_NODE = 3.0
_FFT_COST_PER_CELL = 1.0


# --------------------------------------------------------------------------------------
# Gaussian-obstacle inner products
# --------------------------------------------------------------------------------------


def _as_covariance(cov: ArrayLike, name: str = "covariance") -> np.ndarray:
    c = np.asarray(cov, dtype=float)
    if c.shape != (2, 2):
        raise ValueError(f"{name} must have shape (2, 2), got {c.shape}")
    if not np.all(np.isfinite(c)):
        raise ValueError(f"{name} contains non-finite values: {c.tolist()}")
    if abs(c[0, 1] - c[1, 0]) > 1e-9 * max(1.0, abs(c).max()):
        raise ValueError(f"{name} is not symmetric: {c.tolist()}")
    if not (c[0, 0] > 0 and c[0, 0] * c[1, 1] - c[0, 1] * c[1, 0] > 0):
        raise ValueError(f"{name} is not positive definite: {c.tolist()}")
    return c


def _conditional(cov: np.ndarray) -> tuple[float, float, float]:
    """(sigma_y, beta, s) with x | y ~ N(mu_x + beta (y - mu_y), s^2)."""
    syy = cov[1, 1]
    beta = cov[0, 1] / syy
    s2 = cov[0, 0] - cov[0, 1] ** 2 / syy
    return math.sqrt(syy), beta, math.sqrt(s2)


def _cell_kernel_half(cov: np.ndarray, res: float) -> tuple[int, int]:
    """Kernel half-widths (hy, hx) in cells: 5 std devs plus one cell."""
    hx = int(math.ceil(_TRUNCATION_SIGMAS * math.sqrt(cov[0, 0]) / res)) + 1
    hy = int(math.ceil(_TRUNCATION_SIGMAS * math.sqrt(cov[1, 1]) / res)) + 1
    return hy, hx


def _cell_kernel(cov: np.ndarray, res: float) -> np.ndarray:
    """K[dr + hy, dc + hx] = integral of N(0, cov) over the cell offset by (dr, dc) cells
    from a cell centred at the origin, for |dr| <= hy, |dc| <= hx (5 std devs)."""
    hy, hx = _cell_kernel_half(cov, res)
    x_edges = (np.arange(-hx, hx + 2) - 0.5) * res
    y_edges = (np.arange(-hy, hy + 2) - 0.5) * res
    sy, beta, s = _conditional(cov)
    if beta == 0.0:
        ky = np.diff(ndtr(y_edges / sy))
        kx = np.diff(ndtr(x_edges / s))
        return ky[:, None] * kx[None, :]
    # Gauss-Legendre in y within each row, exact erf in x given y.
    y_lo = y_edges[:-1]
    nodes = y_lo[:, None] + 0.5 * res * (_GL_NODES[None, :] + 1.0)  # (rows, Q)
    w = (
        0.5
        * res
        * _GL_WEIGHTS[None, :]
        * np.exp(-0.5 * (nodes / sy) ** 2)
        / (sy * math.sqrt(2.0 * math.pi))
    )
    cdf = ndtr((x_edges[None, None, :] - beta * nodes[:, :, None]) / s)  # (rows, Q, edges)
    return np.einsum("rq,rqc->rc", w, np.diff(cdf, axis=2))


class _GridSpectrum:
    """rfft2 of an occupancy image, zero-padded for convolutions up to ``out_shape``; shared
    by the covariance groups of one :func:`obstacle_mass` call."""

    def __init__(self, image: np.ndarray, out_shape: tuple[int, int]) -> None:
        self.fshape = tuple(sp_fft.next_fast_len(int(n), real=True) for n in out_shape)
        self.spectrum = sp_fft.rfft2(np.asarray(image, dtype=np.float32), self.fshape)


_KERNEL_SPECTRA = 8  # kernel spectra an ObstacleField keeps (least recently used dropped)


class ObstacleField:
    r"""The smoothed obstacle field :math:`F = m * K_\Sigma` for one covariance.

    ``F(mu)`` is :math:`\langle \mathcal{N}(\mu, \Sigma), m\rangle`, exact at cell centres and
    bilinear in between. The field covers the grid padded by the kernel's half-width (5 std
    devs), so means outside the region are handled too; beyond that it is 0. It is computed
    and stored in float32 (FFT round-off below 1e-6, far below the bilinear error; 3x faster
    than float64).

    Parameters
    ----------
    grid : OccupancyGrid
    covariance : array_like, shape (2, 2)
    """

    def __init__(
        self, grid: OccupancyGrid, covariance: ArrayLike, *, _spectrum: _GridSpectrum | None = None
    ) -> None:
        self.covariance = _as_covariance(covariance)
        self.grid = grid
        self.kernel = _cell_kernel(self.covariance, grid.resolution).astype(np.float32)
        self._pad = ((self.kernel.shape[0] - 1) // 2, (self.kernel.shape[1] - 1) // 2)
        self._kernel_spectra: dict[tuple[int, ...], np.ndarray] = {}
        self._field = self._convolve(grid.occupied, _spectrum)

    @property
    def field(self) -> np.ndarray:
        """F on the padded lattice, float32, shape (ny + 2 hy, nx + 2 hx); entry (i, j) is the
        cell centre (i - hy, j - hx) of the grid. A read-only copy (:meth:`update` changes
        the field in place)."""
        out = self._field.copy()
        out.setflags(write=False)
        return out

    def _kernel_spectrum(self, fshape: tuple[int, ...]) -> np.ndarray:
        """rfft2 of the kernel zero-padded to ``fshape``, cached: local updates of one
        field mostly meet the same few FFT shapes."""
        cache = self._kernel_spectra
        spec = cache.pop(fshape, None)
        if spec is None:
            spec = sp_fft.rfft2(self.kernel, fshape)
            if len(cache) >= _KERNEL_SPECTRA:
                del cache[next(iter(cache))]  # least recently used
        cache[fshape] = spec
        return spec

    def _convolve(self, image: np.ndarray, spectrum: _GridSpectrum | None = None) -> np.ndarray:
        """Full linear convolution of ``image`` with the kernel (FFT), clipped to [0, 1]."""
        out_shape = (
            image.shape[0] + self.kernel.shape[0] - 1,
            image.shape[1] + self.kernel.shape[1] - 1,
        )
        if not image.any():
            return np.zeros(out_shape, dtype=np.float32)
        if spectrum is None or any(f < n for f, n in zip(spectrum.fshape, out_shape, strict=True)):
            spectrum = _GridSpectrum(image, out_shape)
        fshape = spectrum.fshape
        spec = spectrum.spectrum * sp_fft.rfft2(self.kernel, fshape)
        full = sp_fft.irfft2(spec, fshape)[: out_shape[0], : out_shape[1]]
        # FFT round-off leaves ~1e-16 noise where the field is exactly 0 or 1.
        return np.clip(full, 0.0, 1.0)

    def cell_field(self) -> np.ndarray:
        """F at the grid's cell centres, shape (ny, nx), float64."""
        py, px = self._pad
        ny, nx = self.grid.shape
        return self._field[py : py + ny, px : px + nx].astype(float)

    def mass(self, means: ArrayLike) -> np.ndarray:
        """Obstacle mass of N(mean, covariance) for each mean.

        Parameters
        ----------
        means : array_like, shape (n, 2)

        Returns
        -------
        ndarray, shape (n,)
        """
        mu = validate_means(means)
        res = self.grid.resolution
        x0, y0 = self.grid.origin
        py, px = self._pad
        cols = (mu[:, 0] - x0) / res - 0.5 + px
        rows = (mu[:, 1] - y0) / res - 0.5 + py
        out = ndimage.map_coordinates(
            self._field, np.vstack([rows, cols]), order=1, mode="constant", cval=0.0
        )
        return np.clip(out.astype(float), 0.0, 1.0)

    def update(self, grid: OccupancyGrid, bbox: tuple[float, float, float, float] | None) -> None:
        """Follow a change of the map, recomputing only around ``bbox``.

        Parameters
        ----------
        grid : OccupancyGrid
            The new map (same geometry).
        bbox : tuple (x0, y0, x1, y1) or None
            Covers every cell that changed (e.g. :attr:`MapUpdate.bbox`); None recomputes
            everything.
        """
        if grid.shape != self.grid.shape or grid.resolution != self.grid.resolution:
            raise ValueError("grid geometry differs from the field's grid")
        if grid.origin != self.grid.origin:
            raise ValueError("grid origin differs from the field's grid")
        old = self.grid
        self.grid = grid
        if bbox is None:
            self._field = self._convolve(grid.occupied)
            return
        r0, r1, c0, c1 = _bbox_to_slices(grid, bbox)
        if r0 >= r1 or c0 >= c1:
            return
        delta = grid.occupied[r0:r1, c0:c1].astype(float) - old.occupied[r0:r1, c0:c1]
        if not delta.any():
            return
        ky, kx = self.kernel.shape
        out_shape = (delta.shape[0] + ky - 1, delta.shape[1] + kx - 1)
        fshape = tuple(sp_fft.next_fast_len(n, real=True) for n in out_shape)
        spec = sp_fft.rfft2(delta.astype(np.float32), fshape) * self._kernel_spectrum(fshape)
        change = sp_fft.irfft2(spec, fshape)[: out_shape[0], : out_shape[1]]
        # Window r0:r1 of the grid maps to rows r0:r1 + ky - 1 of the padded field.
        window = self._field[r0 : r0 + out_shape[0], c0 : c0 + out_shape[1]]
        window += change
        np.clip(window, 0.0, 1.0, out=window)


def _bbox_to_slices(
    grid: OccupancyGrid, bbox: tuple[float, float, float, float]
) -> tuple[int, int, int, int]:
    """Rows r0:r1, cols c0:c1 of every cell meeting the closed box (one cell of margin)."""
    x0, y0, x1, y1 = (float(v) for v in bbox)
    res = grid.resolution
    ox, oy = grid.origin
    ny, nx = grid.shape
    c0 = max(int(math.floor((x0 - ox) / res)) - 1, 0)
    c1 = min(int(math.ceil((x1 - ox) / res)) + 1, nx)
    r0 = max(int(math.floor((y0 - oy) / res)) - 1, 0)
    r1 = min(int(math.ceil((y1 - oy) / res)) + 1, ny)
    return r0, r1, c0, c1


def validate_means(means: ArrayLike) -> np.ndarray:
    """Check an array of 2-D points (Gaussian means) and return it as floats.

    Parameters
    ----------
    means : array_like, shape (n, 2) or (2,)
        A single point is read as shape (1, 2).

    Returns
    -------
    ndarray, shape (n, 2)

    Raises
    ------
    ValueError
        On another shape or non-finite values.
    """
    mu = np.asarray(means, dtype=float)
    if mu.ndim == 1 and mu.shape == (2,):
        mu = mu[None, :]
    if mu.ndim != 2 or mu.shape[1] != 2:
        raise ValueError(f"means must have shape (n, 2), got {mu.shape}")
    if not np.all(np.isfinite(mu)):
        raise ValueError("means contain non-finite values (NaN or inf)")
    return mu


def smoothed_obstacle_field(grid: OccupancyGrid, covariance: ArrayLike) -> np.ndarray:
    r"""The obstacle mass :math:`\langle \mathcal{N}(c, \Sigma), m\rangle` for a Gaussian
    centred at each cell centre c.

    Parameters
    ----------
    grid : OccupancyGrid
    covariance : array_like, shape (2, 2)

    Returns
    -------
    ndarray, shape (ny, nx)

    See Also
    --------
    ObstacleField : the same field kept up to date after local map changes.
    """
    return ObstacleField(grid, covariance).cell_field()


def _row_runs(occupied: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Runs of occupied cells per row: pointer (ny + 1,), start col, stop col (exclusive)."""
    ny, nx = occupied.shape
    padded = np.zeros((ny, nx + 2), dtype=np.int8)
    padded[:, 1:-1] = occupied
    edges = np.diff(padded, axis=1)  # +1 at a run start, -1 one past its end
    s_rows, s_cols = np.nonzero(edges == 1)
    _, e_cols = np.nonzero(edges == -1)
    ptr = np.zeros(ny + 1, dtype=np.int64)
    np.cumsum(np.bincount(s_rows, minlength=ny), out=ptr[1:])
    return ptr, s_cols, e_cols


_EXACT_PAIR_BATCH = 250_000


def _exact_mass(grid: OccupancyGrid, means: np.ndarray, covs: np.ndarray) -> np.ndarray:
    """Per-mean inner products (see the module docstring, "Exact path")."""
    n = means.shape[0]
    out = np.zeros(n)
    if n == 0 or not grid.occupied.any():
        return out
    res = grid.resolution
    ox, oy = grid.origin
    ny, _ = grid.shape
    ptr, run_c0, run_c1 = _row_runs(grid.occupied)
    run_x0 = ox + run_c0 * res
    run_x1 = ox + run_c1 * res
    run_row = np.repeat(np.arange(ny), np.diff(ptr))
    syy = covs[:, 1, 1]
    sy = np.sqrt(syy)
    beta = covs[:, 0, 1] / syy
    s = np.sqrt(covs[:, 0, 0] - covs[:, 0, 1] ** 2 / syy)
    r_lo = np.clip(np.floor((means[:, 1] - _TRUNCATION_SIGMAS * sy - oy) / res), 0, ny)
    r_hi = np.clip(np.ceil((means[:, 1] + _TRUNCATION_SIGMAS * sy - oy) / res), 0, ny)
    first = ptr[r_lo.astype(np.int64)]
    count = ptr[r_hi.astype(np.int64)] - first
    diagonal = beta == 0.0
    # Pairs (mean, run), in batches of means so memory stays bounded.
    bounds = np.searchsorted(np.cumsum(count), np.arange(0, count.sum(), _EXACT_PAIR_BATCH))
    bounds = np.unique(np.concatenate([[0], bounds, [n]]))
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        cnt = count[a:b]
        total = int(cnt.sum())
        if total == 0:
            continue
        k = np.repeat(np.arange(a, b), cnt)
        start = np.repeat(first[a:b] - np.cumsum(cnt) + cnt, cnt)
        j = start + np.arange(total)
        row = run_row[j]
        y_lo = oy + row * res
        mx, my = means[k, 0], means[k, 1]
        contrib = np.zeros(total)
        dg = diagonal[k]
        if dg.any():
            kk = k[dg]
            p_row = ndtr((y_lo[dg] + res - my[dg]) / sy[kk]) - ndtr((y_lo[dg] - my[dg]) / sy[kk])
            p_run = ndtr((run_x1[j[dg]] - mx[dg]) / s[kk]) - ndtr((run_x0[j[dg]] - mx[dg]) / s[kk])
            contrib[dg] = p_row * p_run
        rot = ~dg
        if rot.any():
            kk = k[rot]
            nodes = y_lo[rot][:, None] + 0.5 * res * (_GL_NODES[None, :] + 1.0)
            z = (nodes - my[rot][:, None]) / sy[kk][:, None]
            w = (
                (0.5 * res * _GL_WEIGHTS)[None, :]
                * np.exp(-0.5 * z * z)
                / (sy[kk][:, None] * math.sqrt(2.0 * math.pi))
            )
            centre = mx[rot][:, None] + beta[kk][:, None] * (nodes - my[rot][:, None])
            sk = s[kk][:, None]
            p_run = ndtr((run_x1[j[rot]][:, None] - centre) / sk) - ndtr(
                (run_x0[j[rot]][:, None] - centre) / sk
            )
            contrib[rot] = np.sum(w * p_run, axis=1)
        out[a:b] += np.bincount(k - a, weights=contrib, minlength=b - a)
    return np.clip(out, 0.0, 1.0)


def _check_distinct_covariances(unique: np.ndarray, first: np.ndarray, cov: np.ndarray) -> None:
    """Raise on the first distinct covariance (rows of ``unique``, shape (u, 4), first met at
    ``cov[first]``) that is not symmetric positive definite."""
    a, b, c, d = unique.T
    bad = ~(
        np.isfinite(unique).all(axis=1)
        & (np.abs(b - c) <= 1e-9 * np.maximum(1.0, np.abs(unique).max(axis=1)))
        & (a > 0)
        & (a * d - b * c > 0)
    )
    if bad.any():
        k = int(first[np.flatnonzero(bad)[0]])
        _as_covariance(cov[k], name=f"covariances[{k}]")  # raises with the reason


def obstacle_mass(grid: OccupancyGrid, means: ArrayLike, covariances: ArrayLike) -> np.ndarray:
    r"""Obstacle mass :math:`\langle g, m\rangle = \int_W \mathcal{N}(x; \mu, \Sigma)\, m(x)\,dx`
    of many Gaussians (eqs. 37 and 42).

    Mass outside the region counts as free. Gaussians sharing a covariance use the smoothed
    field (one FFT convolution, then bilinear interpolation at the means); covariances shared
    by too few means for that to pay off use the exact per-mean path (module docstring).

    Parameters
    ----------
    grid : OccupancyGrid
        The obstacle map m (occupied cells are 1).
    means : array_like, shape (n, 2)
    covariances : array_like, shape (2, 2) or (n, 2, 2)
        One shared covariance or one per mean; symmetric positive definite.

    Returns
    -------
    ndarray, shape (n,)
        Values in [0, 1].
    """
    mu = validate_means(means)
    n = mu.shape[0]
    cov = np.asarray(covariances, dtype=float)
    if cov.shape == (2, 2):
        if n == 0:
            return np.zeros(0)
        return ObstacleField(grid, cov).mass(mu)
    if cov.ndim != 3 or cov.shape[1:] != (2, 2) or cov.shape[0] != n:
        raise ValueError(
            f"covariances must have shape (2, 2) or ({n}, 2, 2) to match means, got {cov.shape}"
        )
    if n == 0:
        return np.zeros(0)
    flat = cov.reshape(n, 4)
    if np.all(flat == flat[0]):
        return ObstacleField(grid, cov[0]).mass(mu)
    unique, first, inverse, counts = np.unique(
        flat, axis=0, return_index=True, return_inverse=True, return_counts=True
    )
    inverse = inverse.ravel()
    _check_distinct_covariances(unique, first, cov)
    out = np.zeros(n)
    if not grid.occupied.any():
        return out
    # Cost model (per covariance group): exact = means x window rows x runs per row x
    # quadrature nodes; fast = padded cells of one FFT field.
    n_runs = int(np.count_nonzero(np.diff(grid.occupied.astype(np.int8), axis=1) == 1))
    runs_per_row = n_runs / grid.shape[0] + 1.0
    res = grid.resolution
    ny, nx = grid.shape
    sd_x, sd_y = np.sqrt(unique[:, 0]), np.sqrt(unique[:, 3])
    nodes = np.where(unique[:, 1] == 0.0, 1.0, float(len(_GL_NODES)))
    exact_cost = counts * (2 * _TRUNCATION_SIGMAS * sd_y / res) * runs_per_row * nodes
    fft_cost = (ny + 2 * _TRUNCATION_SIGMAS * sd_y / res) * (
        nx + 2 * _TRUNCATION_SIGMAS * sd_x / res
    )
    use_fft = exact_cost * _EXACT_COST_PER_RUN_NODE > fft_cost * _FFT_COST_PER_CELL
    order = np.argsort(inverse, kind="stable")
    offsets = np.concatenate([[0], np.cumsum(counts)])
    fast = np.flatnonzero(use_fft).tolist()
    if fast:
        half_y = max(_cell_kernel_half(unique[k].reshape(2, 2), res)[0] for k in fast)
        half_x = max(_cell_kernel_half(unique[k].reshape(2, 2), res)[1] for k in fast)
        spectrum = _GridSpectrum(grid.occupied, (ny + 2 * half_y, nx + 2 * half_x))
        for k in fast:
            members = order[offsets[k] : offsets[k + 1]]
            field = ObstacleField(grid, unique[k].reshape(2, 2), _spectrum=spectrum)
            out[members] = field.mass(mu[members])
    if not use_fft.all():
        idx = np.flatnonzero(~use_fft[inverse])
        out[idx] = _exact_mass(grid, mu[idx], cov[idx])
    return out


def obstacle_mass_change(
    old: OccupancyGrid,
    new: OccupancyGrid,
    means: ArrayLike,
    covariances: ArrayLike,
    bbox: tuple[float, float, float, float],
) -> np.ndarray:
    r"""Change of the obstacle mass :math:`\langle g, m_{new} - m_{old}\rangle` of many
    Gaussians, for two maps that differ only inside ``bbox``.

    The mass is linear in the map, so the change is the mass of the difference image: per
    distinct covariance, one FFT convolution of the changed window with the cell-integral
    kernel of :class:`ObstacleField` (float32, as ``ObstacleField.update``), read bilinearly
    at the means. It equals ``ObstacleField(new, cov).mass(means) - ObstacleField(old,
    cov).mass(means)`` up to the FFT round-off (below 1e-6) wherever neither field is
    clipped, at the cost of a window instead of the whole grid.

    Parameters
    ----------
    old, new : OccupancyGrid
        Same geometry.
    means : array_like, shape (n, 2)
    covariances : array_like, shape (n, 2, 2)
    bbox : tuple (x0, y0, x1, y1) of float
        Covers every cell that differs (e.g. :func:`adoc_cvx.planning.changed_bbox`).

    Returns
    -------
    ndarray, shape (n,)
        Positive where obstacles were added near a Gaussian, negative where removed.
    """
    if old.shape != new.shape or old.resolution != new.resolution or old.origin != new.origin:
        raise ValueError("old and new maps differ in geometry")
    mu = validate_means(means)
    cov = np.asarray(covariances, dtype=float).reshape(-1, 2, 2)
    if cov.shape[0] != mu.shape[0]:
        raise ValueError(f"{mu.shape[0]} means but {cov.shape[0]} covariances")
    out = np.zeros(mu.shape[0])
    r0, r1, c0, c1 = _bbox_to_slices(new, bbox)
    if mu.shape[0] == 0 or r0 >= r1 or c0 >= c1:
        return out
    delta = new.occupied[r0:r1, c0:c1].astype(np.float32) - old.occupied[r0:r1, c0:c1]
    if not delta.any():
        return out
    res = new.resolution
    x0, y0 = new.origin
    flat = np.ascontiguousarray(cov.reshape(-1, 4))
    # groups of equal covariances (bytes; their order does not matter)
    _, first, inverse = np.unique(
        flat.view(np.dtype((np.void, flat.itemsize * 4))).ravel(),
        return_index=True,
        return_inverse=True,
    )
    inverse = inverse.reshape(-1)
    spectra: dict[tuple[int, int], np.ndarray] = {}
    for k, row in enumerate(first):  # one small convolution per distinct covariance
        kernel = _cell_kernel(_as_covariance(flat[row].reshape(2, 2)), res).astype(np.float32)
        ky, kx = kernel.shape
        out_shape = (delta.shape[0] + ky - 1, delta.shape[1] + kx - 1)
        fshape = tuple(sp_fft.next_fast_len(n, real=True) for n in out_shape)
        if fshape not in spectra:
            spectra[fshape] = sp_fft.rfft2(delta, fshape)
        spec = spectra[fshape] * sp_fft.rfft2(kernel, fshape)
        change = sp_fft.irfft2(spec, fshape)[: out_shape[0], : out_shape[1]]
        members = np.flatnonzero(inverse == k)
        # entry (i, j) of ``change`` is the cell centre (r0 + i - hy, c0 + j - hx)
        cols = (mu[members, 0] - x0) / res - 0.5 - c0 + (kx - 1) // 2
        rows = (mu[members, 1] - y0) / res - 0.5 - r0 + (ky - 1) // 2
        out[members] = ndimage.map_coordinates(
            change, np.vstack([rows, cols]), order=1, mode="constant", cval=0.0
        )
    return out
