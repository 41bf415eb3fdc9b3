r"""The interpolants :math:`g_{\iota j}^n` of (52) along the roadmap's edges, the covariance
classes their obstacle masses are evaluated with, and the bucketed storage that makes a local
map change touch only a few contiguous slices.

An edge :math:`\iota \to j` with :math:`T = \lceil W_2(g^\iota, g^j) / D \rceil` carries the
McCann interpolants at :math:`t = n / T`, :math:`n = 1..T-1`, one Gaussian every :math:`D` km
(:func:`_interpolants`). Only the map changes between steps, so all of them are computed once,
at construction.

Covariance classes
------------------
:func:`adoc_cvx.world.obstacle_mass` smooths the grid once per distinct covariance, so the
number of distinct covariances must stay small. Between two collocation components every
interpolant has the covariance :math:`\Sigma_c` exactly (the Monge map between equal
covariances is the identity), so those ~98% of the interpolants form one class.
Interpolants of edges touching a goal component are snapped to the nearest class
representative, within ``covariance_tolerance`` (km, in :math:`W_2` between the exact and the
representative covariance, i.e. the Bures distance); representatives are created greedily
where none is close enough and reused across edges (:class:`_CovarianceClasses`), and the
largest snapping error is reported by ``Roadmap.covariance_snap_error`` (0.015 km at the
paper's sizes, 13 classes for 586,812 interpolants). Means are never snapped.

Storage
-------
:class:`_InterpolantStore` keeps the distinct (class, mean) points of the interpolants (about
half of them repeat exactly, e.g. on the edges i -> j and j -> i: 303,694 points for the
paper roadmap's 586,812 interpolants) in (class, 1 km bucket row, bucket column) order, so that
one class is one slice (a rebuild) and the points near a changed box are a few contiguous
slices per class (a local update). Each point's mass is evaluated once; the edges read it.

Decisions (docs/decisions.md, "planning"):

* covariance classes for obstacle masses
"""

from __future__ import annotations

import math

import numpy as np

from adoc_cvx.ot import displaced_covariances, monge_map, w2_squared

_STEP_MARGIN = 1e-9  # ceil(W2 / D - margin): exact multiples of D are not rounded up
_BUCKET_KM = 1.0  # side of the spatial buckets interpolants are stored by


class _CovarianceClasses:
    """A growing set of representative covariances; each Gaussian is evaluated with the
    representative of its class, within ``tolerance`` km (Bures distance)."""

    def __init__(self, tolerance: float) -> None:
        self.tolerance = float(tolerance)
        self.representatives = np.empty((0, 2, 2))
        self.std_max = np.empty(0)

    def __len__(self) -> int:
        return int(self.representatives.shape[0])

    def _add(self, cov: np.ndarray) -> int:
        self.representatives = np.concatenate([self.representatives, cov[None]])
        self.std_max = np.append(self.std_max, math.sqrt(float(np.linalg.eigvalsh(cov)[-1])))
        return len(self) - 1

    def assign(self, covariances: np.ndarray) -> tuple[np.ndarray, float]:
        """Class id of every covariance and the largest snapping error (km).

        Parameters
        ----------
        covariances : ndarray, shape (n, 2, 2)

        Returns
        -------
        ids : ndarray of int, shape (n,)
        error : float
            max over the inputs of W2(N(0, cov), N(0, representative)).
        """
        n = covariances.shape[0]
        if n == 0:
            return np.zeros(0, dtype=np.intp), 0.0
        unique, inverse = _unique_rows(covariances.reshape(n, 4))
        unique_covs = unique.reshape(-1, 2, 2)
        n_unique = unique_covs.shape[0]
        ids = np.full(n_unique, -1, dtype=np.intp)
        err2 = np.zeros(n_unique)
        limit = self.tolerance**2 + 1e-14
        zeros_u = np.zeros((n_unique, 2))
        if len(self):
            d2 = w2_squared(zeros_u, unique_covs, np.zeros((len(self), 2)), self.representatives)
            best = np.argmin(d2, axis=1)
            best_d2 = d2[np.arange(n_unique), best]
            hit = best_d2 <= limit
            ids[hit] = best[hit]
            err2[hit] = best_d2[hit]
        pending = np.flatnonzero(ids < 0)
        n_before = len(self)
        # greedy cover; one pass per new class (few), not per covariance
        while pending.size:
            seed = pending[0]
            new_id = self._add(unique_covs[seed])
            d2 = w2_squared(
                zeros_u[pending], unique_covs[pending], np.zeros((1, 2)), unique_covs[seed][None]
            )[:, 0]
            take = d2 <= limit
            take[0] = True
            ids[pending[take]] = new_id
            err2[pending[take]] = d2[take]
            pending = pending[~take]
        if len(self) > n_before:
            # settle everything on its nearest representative, so that a covariance gets
            # the same class whatever order it was first met in
            d2 = w2_squared(zeros_u, unique_covs, np.zeros((len(self), 2)), self.representatives)
            ids = np.argmin(d2, axis=1)
            err2 = d2[np.arange(n_unique), ids]
        return ids[inverse], float(np.sqrt(err2.max()))


def _unique_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``numpy.unique(rows, axis=0, return_inverse=True)`` (the same lexicographic order),
    by one ``numpy.lexsort`` of the columns: 5x faster on the planner's 10^5 covariances."""
    n = rows.shape[0]
    order = np.lexsort(rows.T[::-1])
    ordered = rows[order]
    first = np.empty(n, dtype=bool)
    first[0] = True
    np.any(ordered[1:] != ordered[:-1], axis=1, out=first[1:])
    inverse = np.empty(n, dtype=np.intp)
    inverse[order] = np.cumsum(first) - 1
    return ordered[first], inverse


def _segment_index(starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Concatenation of ``arange(s, s + n)`` for every (s, n), without a Python loop."""
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, dtype=np.intp)
    offsets = np.cumsum(lengths) - lengths
    return np.repeat(starts - offsets, lengths) + np.arange(total)


def _steps(w2sq: np.ndarray, step_length: float) -> np.ndarray:
    """T = ceil(W2 / D) (0 where W2 = 0)."""
    return np.ceil(np.sqrt(w2sq) / step_length - _STEP_MARGIN).clip(0).astype(np.intp)


def _interpolants(
    means0: np.ndarray,
    covs0: np.ndarray,
    means1: np.ndarray,
    covs1: np.ndarray,
    steps: np.ndarray,
    need_covariances: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Interior interpolants t = n / T, n = 1..T-1, of every pair, pair-major.

    Returns
    -------
    owner : (M,) pair index; means : (M, 2); covs : (M', 2, 2) for the interpolants of
    pairs with ``need_covariances``; cov_index : (M',) positions of those in the M.
    """
    counts = np.clip(steps - 1, 0, None)
    owner = np.repeat(np.arange(steps.shape[0]), counts)
    first = np.cumsum(counts) - counts
    # t = n / T for n = 1..T-1 of each pair, all pairs at once
    times = (np.arange(owner.size) - first[owner] + 1) / steps[owner]
    means = (1.0 - times)[:, None] * means0[owner] + times[:, None] * means1[owner]
    cov_index = np.flatnonzero(need_covariances[owner])
    if cov_index.size == 0:
        return owner, means, np.zeros((0, 2, 2)), cov_index
    # the Monge map of each pair once (as ``interpolate`` does), each interpolant's
    # covariance from its pair's
    pairs, pair_of = np.unique(owner[cov_index], return_inverse=True)
    tmaps = monge_map(covs0[pairs], covs1[pairs])[pair_of]
    covs = displaced_covariances(covs0[owner[cov_index]], tmaps, times[cov_index])
    return owner, means, covs, cov_index


def _within(
    points: np.ndarray, box: tuple[float, float, float, float], margin: float | np.ndarray
) -> np.ndarray:
    """Whether each point lies in ``box`` (x0, y0, x1, y1) grown by ``margin`` (a scalar or
    one value per point), boundary included; shape (n,)."""
    x0, y0, x1, y1 = box
    return (
        (points[:, 0] >= x0 - margin)
        & (points[:, 0] <= x1 + margin)
        & (points[:, 1] >= y0 - margin)
        & (points[:, 1] <= y1 + margin)
    )


class _InterpolantStore:
    r"""The interior interpolants of every edge, stored as distinct (class, mean) points in
    (class, bucket row, bucket column) order, with their obstacle masses and occupancy under
    the current map.

    About half of the interpolants repeat another one exactly (the same class and mean, e.g.
    on the edges i -> j and j -> i); the mass and occupancy of each distinct point are
    evaluated once and every edge reads them through :meth:`edge_index`. The masses are
    evaluated point by point, so the edge sums equal those over the repeated interpolants
    bit for bit.

    Parameters
    ----------
    owner : ndarray of int, shape (M,)
        Edge of each interpolant, edge-major (as returned by :func:`_interpolants`).
    means : ndarray, shape (M, 2)
    classes : ndarray of int, shape (M,)
        Covariance class of each interpolant.
    counts : ndarray of int, shape (E,)
        Interpolants per edge.
    n_classes : int
        Classes that interpolants may belong to.

    Attributes
    ----------
    means, classes : ndarray, shape (P, 2), (P,)
        Mean and class of each stored distinct point (storage order), P <= M.
    mass : ndarray, shape (P,)
        :math:`\langle g_{\iota j}^n, m_k\rangle` (0 before any map).
    occupied : ndarray of bool, shape (P,)
        Whether the mean lies in an occupied cell of :math:`m_k`.
    n_interpolants : int
        M, the interpolants over all edges.
    """

    def __init__(
        self,
        owner: np.ndarray,
        means: np.ndarray,
        classes: np.ndarray,
        counts: np.ndarray,
        n_classes: int,
    ) -> None:
        self.edge_start = np.cumsum(counts) - counts  # edge-major positions
        self.edge_count = counts
        self.n_classes = n_classes
        self.n_interpolants = int(owner.shape[0])
        if owner.size:
            rows = np.column_stack([classes.astype(float), means])
            points, inverse = _unique_rows(rows)
            point_means, point_classes = points[:, 1:], points[:, 0].astype(np.intp)
        else:
            point_means, point_classes = means, classes
            inverse = np.zeros(0, dtype=np.intp)
        # storage order: by (class, bucket row, bucket column), so that one class is one
        # slice (a rebuild) and a box is a few slices per class (a local update)
        self.bucket_origin = point_means.min(axis=0) if owner.size else np.zeros(2)
        cells = np.floor((point_means - self.bucket_origin) / _BUCKET_KM).astype(np.intp)
        self.n_buckets = (
            (int(cells[:, 0].max()) + 1, int(cells[:, 1].max()) + 1) if owner.size else (1, 1)
        )
        nbx, nby = self.n_buckets
        key = (point_classes * nby + cells[:, 1]) * nbx + cells[:, 0]
        order = np.argsort(key, kind="stable")
        self.bucket_ptr = np.searchsorted(key[order], np.arange(self.n_classes * nbx * nby + 1))
        self.means = point_means[order]
        self.classes = point_classes[order]
        rank = np.empty_like(order)
        rank[order] = np.arange(order.size)
        self.edge_to_storage = rank[inverse]  # edge-major interpolant -> stored point
        # the edges of each stored point (CSR), for the edges a local update touches
        by_point = np.argsort(self.edge_to_storage, kind="stable")
        self._point_edges = owner[by_point]
        self._point_ptr = np.searchsorted(self.edge_to_storage[by_point], np.arange(order.size + 1))
        self.mass = np.zeros(order.size)
        self.occupied = np.zeros(order.size, dtype=bool)

    def __len__(self) -> int:
        return int(self.means.shape[0])

    def edges_of(self, idx: np.ndarray) -> np.ndarray:
        """Edges holding the stored points ``idx`` (with repeats), shape (k,)."""
        starts = self._point_ptr[idx]
        return self._point_edges[_segment_index(starts, self._point_ptr[idx + 1] - starts)]

    def _class_bounds(self, c: int) -> tuple[int, int]:
        per_class = self.n_buckets[0] * self.n_buckets[1]
        return self.bucket_ptr[c * per_class], self.bucket_ptr[(c + 1) * per_class]

    def select(
        self,
        c: int,
        region: tuple[float, float, float, float] | None,
        reach: float,
        res: float,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | slice] | None:
        """The interpolants of class ``c`` whose mass a change inside ``region`` may alter.

        Parameters
        ----------
        c : int
        region : tuple (x0, y0, x1, y1) of float, or None
            None: every interpolant of the class.
        reach : float
            Support radius (km) of the class (unused without a region).
        res : float
            Cell size of the map.

        Returns
        -------
        (idx, points, recheck) or None
            Storage positions, their means, and which of them may have changed occupancy
            (inside the box grown by one cell); None if there are none.
        """
        lo, hi = self._class_bounds(c)
        if lo == hi:
            return None
        if region is None:
            return np.arange(lo, hi), self.means[lo:hi], slice(None)
        x0, y0, x1, y1 = region
        nbx, nby = self.n_buckets
        ox, oy = self.bucket_origin
        cx = np.floor((np.array([x0 - reach, x1 + reach]) - ox) / _BUCKET_KM)
        cy = np.floor((np.array([y0 - reach, y1 + reach]) - oy) / _BUCKET_KM)
        bx0, bx1 = np.clip(cx, 0, nbx - 1).astype(np.intp)
        by0, by1 = np.clip(cy, 0, nby - 1).astype(np.intp)
        base = (c * nby + np.arange(by0, by1 + 1)) * nbx
        starts = self.bucket_ptr[base + bx0]
        cand = _segment_index(starts, self.bucket_ptr[base + bx1 + 1] - starts)
        pts = self.means[cand]
        near = _within(pts, region, reach)
        idx, pts = cand[near], pts[near]
        if idx.size == 0:
            return None
        # occupancy changes only inside the box
        return idx, pts, _within(pts, region, res)

    def edge_index(self, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Interpolant counts of ``edges`` and the storage positions of their interpolants,
        edge by edge in path order (shapes (len(edges),) and (counts.sum(),))."""
        counts = self.edge_count[edges]
        return counts, self.edge_to_storage[_segment_index(self.edge_start[edges], counts)]


def build_interpolants(
    node_means: np.ndarray,
    node_covariances: np.ndarray,
    node_class: np.ndarray,
    src: np.ndarray,
    dst: np.ndarray,
    steps: np.ndarray,
    classes: _CovarianceClasses,
) -> tuple[_InterpolantStore, float]:
    """Interpolants of every edge ``src -> dst`` with ``steps`` T (0: none), assigned to
    covariance classes (``classes`` grows); returns the store and the largest snapping error.

    Parameters
    ----------
    node_means : ndarray, shape (K + L, 2)
    node_covariances : ndarray, shape (K + L, 2, 2)
    node_class : ndarray of int, shape (K + L,)
        Covariance class of each node.
    src, dst : ndarray of int, shape (E,)
    steps : ndarray of int, shape (E,)
    classes : _CovarianceClasses

    Returns
    -------
    store : _InterpolantStore
    snap_error : float
        Largest W2 (km) between an interpolant's covariance and its class representative.
    """
    same_cov = np.all(node_covariances[src] == node_covariances[dst], axis=(1, 2))
    owner, interp_means, interp_covs, cov_index = _interpolants(
        node_means[src],
        node_covariances[src],
        node_means[dst],
        node_covariances[dst],
        steps,
        ~same_cov,
    )
    interp_class = node_class[src][owner]  # exact for equal endpoint covariances
    ids, interp_err = classes.assign(interp_covs)
    interp_class[cov_index] = ids
    counts = np.clip(steps - 1, 0, None)
    store = _InterpolantStore(owner, interp_means, interp_class, counts, len(classes))
    return store, interp_err
