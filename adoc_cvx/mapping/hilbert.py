r"""The ``"hilbert"`` mapper (default; Ramos & Ott 2016, the paper's ref. [26]).

:math:`h(x) = \sigma(b(x) + w^\top \phi(x))` where :math:`\phi` are Gaussian RBF features
on a lattice of inducing points (``feature_spacing``, ``length_scale``; each feature is
the product of two 1-D Gaussians truncated at ``cutoff`` length scales, so the design
matrix is a tensor product :math:`K_y W K_x^\top` and every evaluation or gradient is two
small dense matrix products), and the offset :math:`b(x) = \pm c\,` ``prior_logit``
carries the prior map, :math:`c` = ``prior_confidence`` in (0, 1] scaling the offset (a
less trusted prior is overturned by less evidence, and spills of nearby sensed cells turn
its cells sooner): with :math:`w = 0` the map is the prior, so unobserved space keeps the
prior's belief, whatever :math:`c`. The weights minimise the regularised logistic loss
:math:`\sum_{c\ \mathrm{observed}} \ell(y_c, b_c + \phi_c^\top w) +
\tfrac{\lambda}{2}\lVert w\rVert^2` over every cell observed so far, with labels
:math:`y_c` = the true occupancy of the cell (a noise-free range sensor, as in the
paper). Training is online and local: a sensing step only triggers work on *newly*
observed cells whose label disagrees with the current map :math:`m`; the features whose
support touches such cells are grouped into connected blocks (tiles of at most
``max_block`` features a side), and each block is solved by damped Newton iterations
(Armijo backtracking) with all other weights held fixed: block coordinate descent on
the convex loss, using all observed data under the block's support. The block Hessian
is banded once the unknowns are ordered with the block's shorter side fastest; it is
assembled from tensor products (on every ``hessian_stride``-th cell, an accurate
quadrature since the features are smooth on the cell scale; loss and gradient use every
cell, so the optimum is exact) and factorised with LAPACK's banded Cholesky. Observed
cells a fit turned wrong are retrained in up to ``max_rounds`` rounds. Only the window
under a block's support is re-evaluated. Sensing only known cells costs one sensing
pass and no training. The obstacle map is :math:`m = [h > 0.5]` or the cell's last
observation was occupied: the smooth classifier may leave a thin wall cell free, the
noise-free sensor does not. Training runs with one BLAS thread (``threadpoolctl``): the blocks
are small dense problems, for which BLAS threads only add synchronisation.

Decisions (docs/decisions.md, "mapping"):

* prior as a logit offset
* local Newton, not SGD
* labels are the true occupancy
* one BLAS thread in Hilbert training
* a cell last sensed occupied is occupied in m
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike
from scipy import ndimage
from scipy.linalg import LinAlgError, cho_solve_banded, cholesky_banded
from scipy.special import expit
from threadpoolctl import ThreadpoolController

from adoc_cvx.mapping.base import _BaseMapper
from adoc_cvx.mapping.params import HilbertParams
from adoc_cvx.world import OccupancyGrid, validate_means

__all__ = ["HilbertMapper"]


@lru_cache(maxsize=1)
def _blas_controller() -> ThreadpoolController:
    return ThreadpoolController()


def _support_overlap(feature_cells: np.ndarray) -> int:
    """Largest index gap between two features whose cell supports intersect."""
    lo, hi = feature_cells[:, 0], feature_cells[:, 1]
    # Feature k > i overlaps feature i when lo[k] < hi[i]; lo is non-decreasing.
    last = np.searchsorted(lo, hi, side="left") - 1
    return int(max((last - np.arange(len(lo))).max(), 0))


@lru_cache(maxsize=64)
def _band_layout(n_s: int, n_f: int, q_s: int, q_f: int) -> tuple[np.ndarray, ...]:
    """Where each entry (i, di, j, dj) of the band products goes in LAPACK upper banded
    storage of the (n_s n_f)-square Hessian with unknown u = i * n_f + j."""
    i, di, j, dj = np.meshgrid(
        np.arange(n_s), np.arange(q_s + 1), np.arange(n_f), np.arange(-q_f, q_f + 1), indexing="ij"
    )
    keep = (i + di < n_s) & (j + dj >= 0) & (j + dj < n_f) & ((di > 0) | (dj >= 0))
    src = np.flatnonzero(keep.ravel())
    i, di, j, dj = i.ravel()[src], di.ravel()[src], j.ravel()[src], dj.ravel()[src]
    v = (i + di) * n_f + (j + dj)
    bandwidth = q_s * n_f + q_f
    return bandwidth - (di * n_f + dj), v, src


def _band_products(
    a_s: np.ndarray, a_f: np.ndarray, q_s: int, q_f: int, k: int
) -> tuple[np.ndarray, np.ndarray]:
    """Feature products of the banded Newton Hessian of one block, on every ``k``-th cell.

    H[(i,j),(i+di,j+dj)] = sum_rc As[r,i] As[r,i+di] D[r,c] Af[c,j] Af[c,j+dj] (+ lam),
    summed over every hessian_stride-th row and column (times stride^2): the features are
    smooth on the cell scale, so this is an accurate quadrature of the exact Hessian; the
    loss and gradient stay exact, so the optimum is unchanged. Returns ``pair_s``, shape
    (rows, n_s (q_s + 1)), and ``pair_f``, shape (columns, n_f (2 q_f + 1)), so that the band
    is ``pair_s.T @ D @ pair_f``.
    """
    n_s, n_f = a_s.shape[1], a_f.shape[1]
    a_s_h, a_f_h = a_s[k // 2 :: k], a_f[k // 2 :: k]
    pad_s = np.pad(a_s_h, ((0, 0), (0, q_s)))
    pair_s = a_s_h[:, :, None] * np.lib.stride_tricks.sliding_window_view(pad_s, q_s + 1, 1)
    pair_s = pair_s.reshape(a_s_h.shape[0], n_s * (q_s + 1)) * float(k * k)
    pad_f = np.pad(a_f_h, ((0, 0), (q_f, q_f)))
    pair_f = a_f_h[:, :, None] * np.lib.stride_tricks.sliding_window_view(pad_f, 2 * q_f + 1, 1)
    pair_f = pair_f.reshape(a_f_h.shape[0], n_f * (2 * q_f + 1))
    return pair_s, pair_f


_HILBERT = HilbertParams()  # the defaults of HilbertMapper's options


class HilbertMapper(_BaseMapper):
    """Hilbert occupancy map with the prior map as logit offset (module docstring).

    Parameters
    ----------
    truth, prior : OccupancyGrid
    sensor_radius : float
    occlusion : bool
    feature_spacing : float
        Inducing-point lattice spacing (km).
    length_scale : float
        RBF length scale (km).
    cutoff : float
        Features are truncated beyond ``cutoff * length_scale`` along each axis.
    prior_logit : float
        Logit of the prior map (+ occupied, - free).
    prior_confidence : float
        In (0, 1]: |b(x)| = ``prior_confidence * prior_logit``.
    regularization : float
        lambda, the weights' Gaussian prior precision.
    newton_iterations : int
        Newton iterations per block and round at most.
    newton_tol : float
        Stop when half the Newton decrement squared falls below this (nats).
    hessian_stride : int
        The Newton Hessian sums over every ``hessian_stride``-th cell along each axis (scaled
        up accordingly); the loss and gradient always use every observed cell.
    max_block : int
        Blocks larger than this many features a side are split into tiles.
    max_rounds : int
        Rounds of retraining cells a fit broke, per update.

    The options' defaults and checks are those of :class:`~adoc_cvx.mapping.HilbertParams`
    (kept as ``params``).
    """

    kind = "hilbert"

    def __init__(
        self,
        truth: OccupancyGrid,
        prior: OccupancyGrid,
        sensor_radius: float,
        occlusion: bool = False,
        *,
        feature_spacing: float = _HILBERT.feature_spacing,
        length_scale: float = _HILBERT.length_scale,
        cutoff: float = _HILBERT.cutoff,
        prior_logit: float = _HILBERT.prior_logit,
        prior_confidence: float = _HILBERT.prior_confidence,
        regularization: float = _HILBERT.regularization,
        newton_iterations: int = _HILBERT.newton_iterations,
        newton_tol: float = _HILBERT.newton_tol,
        hessian_stride: int = _HILBERT.hessian_stride,
        max_block: int = _HILBERT.max_block,
        max_rounds: int = _HILBERT.max_rounds,
    ) -> None:
        super().__init__(truth, prior, sensor_radius, occlusion)
        self.params = p = HilbertParams(
            feature_spacing=feature_spacing,
            length_scale=length_scale,
            cutoff=cutoff,
            prior_logit=prior_logit,
            prior_confidence=prior_confidence,
            regularization=regularization,
            newton_iterations=newton_iterations,
            newton_tol=newton_tol,
            hessian_stride=hessian_stride,
            max_block=max_block,
            max_rounds=max_rounds,
        )
        self.feature_spacing = p.feature_spacing
        self.length_scale = p.length_scale
        self.cutoff = p.cutoff
        self.prior_logit = p.prior_logit
        self.prior_confidence = p.prior_confidence
        self.regularization = p.regularization
        self.newton_iterations = p.newton_iterations
        self.newton_tol = p.newton_tol
        self.hessian_stride = p.hessian_stride
        self.max_block = p.max_block
        self.max_rounds = p.max_rounds

        xs, ys = truth.cell_centers()
        x_min, x_max, y_min, y_max = truth.extent
        self._fx = self._feature_centres(x_min, x_max)
        self._fy = self._feature_centres(y_min, y_max)
        self._kx, self._x_support, self._x_rows = self._axis_features(xs, self._fx)
        self._ky, self._y_support, self._y_rows = self._axis_features(ys, self._fy)
        self._x_overlap = _support_overlap(self._x_rows)
        self._y_overlap = _support_overlap(self._y_rows)
        self._weights = np.zeros((self._ky.shape[1], self._kx.shape[1]))
        offset = self.prior_confidence * self.prior_logit
        self._offset = np.where(prior.occupied, offset, -offset)
        self._logit = self._offset.copy()
        self._classified = self._logit > 0.0  # h > 0.5, the classifier alone

    def _feature_centres(self, lo: float, hi: float) -> np.ndarray:
        """Inducing-point coordinates along one axis: lo, lo + s, ... up to hi."""
        s = self.feature_spacing
        return lo + s * np.arange(int(math.floor((hi - lo) / s + 1e-9)) + 1)

    def _axis_kernel(self, coords: np.ndarray, f_centres: np.ndarray) -> np.ndarray:
        """Truncated 1-D RBF values, shape (len(coords), len(f_centres))."""
        d = coords[:, None] - f_centres[None, :]
        reach = self.cutoff * self.length_scale
        return np.where(np.abs(d) <= reach, np.exp(-0.5 * (d / self.length_scale) ** 2), 0.0)

    def _axis_features(
        self, centres: np.ndarray, f_centres: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """1-D feature matrix (cells, features), per-cell feature ranges, per-feature cells."""
        k = self._axis_kernel(centres, f_centres)
        nz = k > 0
        cell_lo = np.argmax(nz, axis=1)
        cell_hi = nz.shape[1] - np.argmax(nz[:, ::-1], axis=1)
        cell_lo = np.where(nz.any(axis=1), cell_lo, 0)
        cell_hi = np.where(nz.any(axis=1), cell_hi, 0)
        feat_lo = np.argmax(nz, axis=0)
        feat_hi = nz.shape[0] - np.argmax(nz[::-1, :], axis=0)
        feat_lo = np.where(nz.any(axis=0), feat_lo, 0)
        feat_hi = np.where(nz.any(axis=0), feat_hi, 0)
        return k, np.stack([cell_lo, cell_hi], axis=1), np.stack([feat_lo, feat_hi], axis=1)

    @property
    def n_features(self) -> int:
        """Number of RBF features (inducing points)."""
        return int(self._weights.size)

    def occupancy_probability(self) -> np.ndarray:
        """h(x) at the cell centres, shape (ny, nx)."""
        return expit(self._logit)

    def probability_at(self, points: ArrayLike) -> np.ndarray:
        """The continuous Hilbert map h(x) at arbitrary points.

        The offset b(x) is the prior logit of the cell holding x (points outside the grid
        use the nearest cell).

        Parameters
        ----------
        points : array_like, shape (n, 2)

        Returns
        -------
        ndarray, shape (n,)
        """
        p = validate_means(points)
        rows, cols, _ = self.prior.cell_index(p)
        logit = self._offset[rows, cols].copy()
        for lo in range(0, p.shape[0], 4096):
            chunk = slice(lo, lo + 4096)
            kx = self._axis_kernel(p[chunk, 0], self._fx)  # (m, n_fx)
            ky = self._axis_kernel(p[chunk, 1], self._fy)  # (m, n_fy)
            logit[chunk] += np.einsum("mi,ij,mj->m", ky, self._weights, kx)
        return expit(logit)

    # -- training ------------------------------------------------------------------------
    def _blocks(self, triggers: np.ndarray) -> list[tuple[slice, slice]]:
        """Rectangular feature blocks covering every feature whose support holds a trigger."""
        tr, tc = np.nonzero(triggers)
        n_fy, n_fx = self._weights.shape
        i_lo, i_hi = self._y_support[tr, 0], self._y_support[tr, 1]
        j_lo, j_hi = self._x_support[tc, 0], self._x_support[tc, 1]
        stride = n_fx + 1
        size = (n_fy + 1) * stride
        marks = (
            np.bincount(i_lo * stride + j_lo, minlength=size)
            - np.bincount(i_lo * stride + j_hi, minlength=size)
            - np.bincount(i_hi * stride + j_lo, minlength=size)
            + np.bincount(i_hi * stride + j_hi, minlength=size)
        ).reshape(n_fy + 1, stride)
        touched = np.cumsum(np.cumsum(marks, axis=0), axis=1)[:n_fy, :n_fx] > 0
        labels, _ = ndimage.label(touched, structure=np.ones((3, 3), dtype=bool))
        blocks = []
        step = self.max_block
        for sl in ndimage.find_objects(labels):
            if sl is None:
                continue
            rows, cols = sl
            for a in range(rows.start, rows.stop, step):
                for b in range(cols.start, cols.stop, step):
                    blocks.append(
                        (slice(a, min(a + step, rows.stop)), slice(b, min(b + step, cols.stop)))
                    )
        return blocks

    def _fit_block(self, fi: slice, fj: slice) -> tuple[int, int, int, int]:
        """Newton-solve the weights of one feature block; return its cell window."""
        r0, r1 = int(self._y_rows[fi.start, 0]), int(self._y_rows[fi.stop - 1, 1])
        c0, c1 = int(self._x_rows[fj.start, 0]), int(self._x_rows[fj.stop - 1, 1])
        a_y = self._ky[r0:r1, fi]
        a_x = self._kx[c0:c1, fj]
        obs = self._observed[r0:r1, c0:c1]
        y = self._labels[r0:r1, c0:c1].astype(float)
        z0 = self._logit[r0:r1, c0:c1]
        w0 = self._weights[fi, fj]
        lam = self.regularization
        # The Hessian is banded once the unknowns are ordered with the block's shorter side
        # running fastest: work in (slow, fast) = (y, x) or, transposed, (x, y).
        transposed = w0.shape[1] > w0.shape[0]
        if transposed:
            a_s, a_f, q_s, q_f = a_x, a_y, self._x_overlap, self._y_overlap
            obs, y, z0, w0 = obs.T, y.T, z0.T, w0.T
        else:
            a_s, a_f, q_s, q_f = a_y, a_x, self._y_overlap, self._x_overlap
        obs = obs.astype(float)
        n_s, n_f = w0.shape
        q_s, q_f = min(q_s, n_s - 1), min(q_f, n_f - 1)
        k = self.hessian_stride
        pair_s, pair_f = _band_products(a_s, a_f, q_s, q_f, k)
        ab_rows, ab_cols, src = _band_layout(n_s, n_f, q_s, q_f)
        bandwidth = q_s * n_f + q_f

        def objective(delta: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
            z = z0 + a_s @ delta @ a_f.T
            e = np.exp(-np.abs(z))
            # log(1 + exp(z)) - y z, and the probability sigmoid(z), from one exponential.
            loss = float(np.sum(obs * (np.maximum(z, 0.0) + np.log1p(e) - y * z)))
            p = np.where(z >= 0.0, 1.0, e) / (1.0 + e)
            w = w0 + delta
            return loss + 0.5 * lam * float(np.sum(w * w)), z, p

        delta = np.zeros_like(w0)
        f, z, p = objective(delta)
        for _ in range(self.newton_iterations):
            grad = a_s.T @ (obs * (p - y)) @ a_f + lam * (w0 + delta)
            d = (obs * p * (1.0 - p))[k // 2 :: k, k // 2 :: k]
            band = (pair_s.T @ (d @ pair_f)).ravel()
            ab = np.zeros((bandwidth + 1, n_s * n_f))
            ab[ab_rows, ab_cols] = band[src]
            ab[bandwidth] += lam
            try:
                factor = cholesky_banded(ab, lower=False, check_finite=False)
                step = -cho_solve_banded((factor, False), grad.ravel(), check_finite=False)
            except LinAlgError:  # pragma: no cover - H is SPD (lam > 0); numerical guard
                step = -grad.ravel() / ab[bandwidth]
            step = step.reshape(n_s, n_f)
            decrement = -float(np.sum(grad * step))
            if decrement <= 0.0:  # no descent direction left (round-off): converged
                break
            t = 1.0
            while True:  # backtracking (Armijo) line search
                f_new, z_new, p_new = objective(delta + t * step)
                if f_new <= f - 0.25 * t * decrement or t < 1e-4:
                    break
                t *= 0.5
            delta = delta + t * step
            f, z, p = f_new, z_new, p_new
            if 0.5 * decrement < self.newton_tol:
                break
        w_new = w0 + delta
        if transposed:
            w_new, z = w_new.T, z.T
        self._weights[fi, fj] = w_new
        self._logit[r0:r1, c0:c1] = z
        classified = self._classified[r0:r1, c0:c1]
        np.greater(z, 0.0, out=classified)
        # m is the classifier's h > 0.5, and occupied wherever the sensor last saw an
        # obstacle (decisions.md, "mapping", "a cell last sensed occupied is occupied in m").
        hits = self._observed[r0:r1, c0:c1] & self._labels[r0:r1, c0:c1]
        np.logical_or(classified, hits, out=self._map[r0:r1, c0:c1])
        return r0, r1, c0, c1

    def _incorporate(
        self, sensed: np.ndarray, new: np.ndarray
    ) -> tuple[np.ndarray, tuple[int, int, int, int]] | None:
        triggers = new & (self._classified != self._labels)
        # Cells held occupied by an earlier hit and re-sensed free (the world changed) leave
        # m unless the classifier holds them.
        unheld = new & self._map & ~self._classified & ~self._labels
        if not triggers.any() and not unheld.any():
            return None
        before = self._map.copy()
        ny, nx = self._map.shape
        if unheld.any():  # rare (a truth change): report the whole grid as the window
            self._map[unheld] = False
            if not triggers.any():
                return before, (0, ny, 0, nx)
            # The Newton blocks are small dense problems: BLAS threads only add
            # synchronisation (measured 2-10x slower on a loaded 2-core machine).
            with _blas_controller().limit(limits=1, user_api="blas"):
                self._train(triggers, before)
            return before, (0, ny, 0, nx)
        with _blas_controller().limit(limits=1, user_api="blas"):
            return self._train(triggers, before)

    def _train(
        self, triggers: np.ndarray, before: np.ndarray
    ) -> tuple[np.ndarray, tuple[int, int, int, int]]:
        ny, nx = self._map.shape
        box = [ny, 0, nx, 0]
        for _ in range(self.max_rounds):
            wrong_before = self._classified != self._labels
            touched = np.zeros_like(triggers)
            for fi, fj in self._blocks(triggers):
                r0, r1, c0, c1 = self._fit_block(fi, fj)
                touched[r0:r1, c0:c1] = True
                box = [min(box[0], r0), max(box[1], r1), min(box[2], c0), max(box[3], c1)]
            # Observed cells a fit turned wrong are retrained in the next round.
            wrong = self._classified != self._labels
            triggers = touched & self._observed & ~wrong_before & wrong
            if not triggers.any():
                break
        return before, (box[0], box[1], box[2], box[3])
