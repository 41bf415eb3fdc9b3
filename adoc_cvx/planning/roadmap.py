r"""The ADOC roadmap: collocation components, the graph :math:`\mathcal{G} = (G, \mathcal{E})`,
its obstacle-dependent edge costs and the shortest paths that give the cost to go (30).

Section VI of the paper restricts the planned PDFs to mixtures of the components
:math:`G = G_C \cup G_f` (Assumption 2): K collocation Gaussians on a regular grid (62) and
the L goal components. Every component is a node of a directed graph with an edge wherever
two components are closer than :math:`d_{th}` in :math:`W_2` (45). Edge costs are the
modified (42) after eq. (52):

.. math::

    c_{\iota j} = W_2(g^\iota, g^j)^2 + \langle g^j, m_k\rangle
    + \sum_{n=1}^{T-1} \langle g_{\iota j}^n, m_k\rangle, \qquad
    T = \lceil W_2(g^\iota, g^j) / D \rceil,

where :math:`g_{\iota j}^n` is the McCann interpolant at :math:`t = n / T`, i.e. one
Gaussian every :math:`D` km along the edge. Shortest-path lengths from a node to a goal
node are the :math:`\tilde{\mathcal{L}}_k^{j, \jmath}` of (30), whose mixture (31) is the
upper bound :math:`\tilde{\mathcal{V}}_k` of Theorem 1.

Symbols
-------
==========================================  ===========================================
paper                                       code
==========================================  ===========================================
:math:`G_C`, (62)                           :func:`collocation_components`
:math:`G = G_C \cup G_f`, K, L              ``node_means``, ``node_covariances``,
                                            ``n_collocation``, ``n_goal``
:math:`\mathcal{G} = (G, \mathcal{E})`,     ``Roadmap.graph`` (networkx ``DiGraph``),
(45)                                        ``edges`` (E, 2)
:math:`c_{\iota j}` (42)/(52)               ``edge_costs`` (E,), attribute ``"weight"``
:math:`\langle g, m_k\rangle`               ``node_obstacle_mass``, via
                                            :func:`adoc_cvx.mapping.obstacle_mass`
:math:`g_{\iota j}^n`                       interpolants cached at construction
:math:`\tilde{\mathcal{L}}_k^{j, \jmath}`   :meth:`Roadmap.cost_to_go`
(30)
:math:`\mathcal{L}_k^{\iota, j}` (37)       :meth:`Roadmap.transport_costs`
:math:`d_{th}`, :math:`D`                   ``d_th``, ``step_length``
==========================================  ===========================================

Node ``i < K`` is collocation component ``i`` (index ``row * nx + col`` of the grid (62), x
fastest); node ``K + l`` is goal component ``l``.

Implementation
--------------
Only the map changes between steps, so all geometry is cached at construction: the
:math:`W_2^2` of every edge, every interpolant mean (about 587k at the paper's sizes) and a
*covariance class* per interpolant. :func:`adoc_cvx.mapping.obstacle_mass` smooths the grid
once per distinct covariance, so the number of distinct covariances must stay small.
Between two collocation components every interpolant has the covariance
:math:`\Sigma_c` exactly (the Monge map between equal covariances is the identity), so
those ~98% of the interpolants form one class. Interpolants of edges touching a goal
component are snapped to the nearest class representative, within
``covariance_tolerance`` (km, in :math:`W_2` between the exact and the representative
covariance, i.e. the Bures distance); representatives are created greedily where none is
close enough and reused across edges, and the largest snapping error is reported by
``Roadmap.covariance_snap_error`` (0.015 km at the paper's sizes, 13 classes for 586,812
interpolants). Means are never snapped.

Each roadmap class keeps a smoothed obstacle field (:class:`adoc_cvx.mapping.ObstacleField`,
one FFT convolution of the map with the cell-integral kernel, truncated at 5 standard
deviations); after a local change a field is corrected inside the changed box only
(``ObstacleField.update``), lazily, when its class is next needed.
:meth:`Roadmap.update_costs` re-evaluates only the interpolants and nodes within
``support_sigmas`` standard deviations plus three cells of the changed bounding box
(interpolants are stored in (class, 1 km bucket) order, so the candidates are a few
contiguous slices per class), re-sums only the affected edges with ``numpy.add.reduceat`` (the
same per-edge summation order as a full rebuild, so an incremental update reproduces a
rebuild to the fields' FFT round-off, below 1e-6 per Gaussian) and writes the ``"weight"``
attribute only of edges whose cost changed (a Python loop over the *changed* edges:
networkx stores attributes in dicts).
Gaussians whose covariance matches no roadmap class (met by the planner only) go to
:func:`adoc_cvx.mapping.obstacle_mass`, which picks its exact or FFT path per covariance.

Decisions
---------
* **Goal edges** (``goal_edge_rule``). By (42) an edge *into* a goal component carries no
  obstacle term, so with :math:`d_{th} = 4` km a shortest path can jump across a 1 km wall
  straight into a goal node, and goal nodes become obstacle-free hubs. The default
  ``"interpolated"`` charges :math:`\langle g^j, m\rangle` and the interpolated obstacle
  terms on those edges too (and they can be blocked, below); ``"paper"`` keeps the literal
  rule, where such an edge costs :math:`W_2^2` and ignores the map. Checked by
  ``test_paper_goal_rule_jumps_the_wall`` and ``test_interpolated_goal_rule_uses_the_gap``.
* **Known walls are hard** (``block_occupied_paths=True``, beyond the paper). An edge
  whose mean path (its endpoints and every interpolant mean, i.e. samples every D km)
  enters an occupied cell after having been in free space gets cost ``inf``; a path may
  *leave* an obstacle it starts in (a node swallowed by a newly mapped wall can still
  escape). The paper's costs are all finite, so a goal enclosed by walls would be
  "reachable" at a finite price and the planner would plan through the walls; with this
  rule it is reported unreachable. Edges that ignore the map (goal edges under
  ``"paper"``) are never blocked. Checked by ``test_enclosed_goal_is_unreachable`` and
  ``test_blocked_edge_rule``.
* **Threshold of (45).** An edge exists where :math:`W_2 < d_{th}` with a relative margin
  of 1e-9 on :math:`W_2^2`: on the grid many pairs are exactly :math:`d_{th}` apart and
  round-off would otherwise decide. :meth:`transport_costs` uses the same rule for the
  active sets (47), which the paper writes with :math:`\le`, so that the stage costs of a
  component sitting on a node equal that node's edge costs.
* **Self-edges** (:math:`W_2 = 0`) are in the graph: a component may stay. Their cost is
  :math:`\langle g^j, m\rangle` (no interpolants); with nonnegative costs they never
  shorten a path, so Dijkstra ignores them in effect and the scipy backend leaves them out.
* **Unreachable** goal components get :math:`+\infty` in :meth:`cost_to_go`; blocked edges
  (``inf`` weight) stay in the networkx graph and are dropped from the scipy matrix.
* **Before any map** is given the costs are those of an obstacle-free map.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import networkx as nx
import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike
from scipy.sparse.csgraph import dijkstra as _csgraph_dijkstra

from adoc_cvx.exceptions import UnreachableGoalError
from adoc_cvx.ot import GMM, interpolate, validate_covariances, w2_squared
from adoc_cvx.planning.params import GOAL_EDGE_RULES, SHORTEST_PATH_BACKENDS, PlannerParams
from adoc_cvx.world import ObstacleField, OccupancyGrid, obstacle_mass

__all__ = [
    "changed_bbox",
    "Roadmap",
    "CostUpdate",
    "TransportCosts",
    "GOAL_EDGE_RULES",
    "SHORTEST_PATH_BACKENDS",
]


_THRESHOLD_MARGIN = 1e-9  # relative margin on d_th**2 for the strict test of (45)
_STEP_MARGIN = 1e-9  # ceil(W2 / D - margin): exact multiples of D are not rounded up
_BUCKET_KM = 1.0  # side of the spatial buckets interpolants are stored by
_PAD_CELLS = 3.0  # kernel half-width rounding (1 cell) + bilinear interpolation (1) + 1 spare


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
        unique, inverse = np.unique(covariances.reshape(n, 4), axis=0, return_inverse=True)
        unique_covs = unique.reshape(-1, 2, 2)
        inverse = inverse.reshape(-1)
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


# --------------------------------------------------------------------------- helpers


def changed_bbox(
    old: OccupancyGrid, new: OccupancyGrid
) -> tuple[float, float, float, float] | None:
    """Bounding box of the cells that differ between two maps of the same geometry.

    Parameters
    ----------
    old, new : OccupancyGrid

    Returns
    -------
    tuple (x0, y0, x1, y1) of float, or None
        Cell edges in km; None if no cell differs.

    Raises
    ------
    ValueError
        If the grids differ in shape, resolution or origin.
    """
    if not _same_geometry(old, new):
        raise ValueError(
            f"maps differ in geometry: {old.shape} at {old.resolution} km from {old.origin} "
            f"vs {new.shape} at {new.resolution} km from {new.origin}"
        )
    changed = old.occupied != new.occupied
    rows = np.flatnonzero(changed.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(changed.any(axis=0))
    res = new.resolution
    ox, oy = new.origin
    return (
        ox + cols[0] * res,
        oy + rows[0] * res,
        ox + (cols[-1] + 1) * res,
        oy + (rows[-1] + 1) * res,
    )


def _same_geometry(a: OccupancyGrid, b: OccupancyGrid) -> bool:
    return a.shape == b.shape and a.resolution == b.resolution and a.origin == b.origin


def _segment_index(starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Concatenation of ``arange(s, s + n)`` for every (s, n), without a Python loop."""
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, dtype=np.intp)
    offsets = np.cumsum(lengths) - lengths
    return np.repeat(starts - offsets, lengths) + np.arange(total)


def _blocked(
    start_occupied: np.ndarray,
    interp_occupied: np.ndarray,
    lengths: np.ndarray,
    end_occupied: np.ndarray,
) -> np.ndarray:
    """Whether each sampled path enters an occupied cell after a free one.

    Path p is the sequence ``[start_occupied[p], interp_occupied[seg p], end_occupied[p]]``
    with ``lengths[p]`` interpolants; blocked iff the sequence has a free -> occupied step.
    """
    n_paths = lengths.shape[0]
    seq_len = lengths + 2
    starts = np.cumsum(seq_len) - seq_len
    seq = np.empty(int(seq_len.sum()), dtype=bool)
    seq[starts] = start_occupied
    seq[starts + seq_len - 1] = end_occupied
    inner = _segment_index(starts + 1, lengths)
    seq[inner] = interp_occupied
    rise = ~seq[:-1] & seq[1:]
    rise[(starts[1:] - 1)] = False  # no step across two paths
    owner = np.repeat(np.arange(n_paths), seq_len)[1:]
    return np.bincount(owner[rise], minlength=n_paths) > 0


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
    total = int(counts.sum())
    owner = np.repeat(np.arange(steps.shape[0]), counts)
    means = np.empty((total, 2))
    cov_rows: list[np.ndarray] = []
    cov_values: list[np.ndarray] = []
    first = np.cumsum(counts) - counts
    # one interpolate() call per distinct T (at most d_th / D of them), not per pair
    for t_count in np.unique(steps[counts > 0]):
        pairs = np.flatnonzero(steps == t_count)
        times = np.arange(1, t_count) / t_count
        mu, cov = interpolate(means0[pairs], covs0[pairs], means1[pairs], covs1[pairs], times)
        # (T-1, n_pairs, ...) -> pair-major positions first[p] + n - 1
        pos = first[pairs][None, :] + np.arange(t_count - 1)[:, None]
        means[pos.ravel()] = mu.reshape(-1, 2)
        need = need_covariances[pairs]
        if need.any():
            cov_rows.append(pos[:, need].ravel())
            cov_values.append(cov[:, need].reshape(-1, 2, 2))
    if cov_rows:
        cov_index = np.concatenate(cov_rows)
        covs = np.concatenate(cov_values)
    else:
        cov_index = np.zeros(0, dtype=np.intp)
        covs = np.zeros((0, 2, 2))
    return owner, means, covs, cov_index


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class CostUpdate:
    """What :meth:`Roadmap.update_costs` did.

    Attributes
    ----------
    rebuilt : bool
        Every interpolant and node was recomputed (no previous map, another geometry, or
        ``full=True``).
    bbox : tuple of float or None
        The changed region used, (x0, y0, x1, y1) km; None for a rebuild or no change.
    n_interpolants : int
        Interpolant masses recomputed.
    n_nodes : int
        Node masses recomputed.
    n_changed_edges : int
        Edges whose cost changed (their ``"weight"`` attribute was rewritten).
    time_s : float
        Wall time.
    """

    rebuilt: bool
    bbox: tuple[float, float, float, float] | None
    n_interpolants: int
    n_nodes: int
    n_changed_edges: int
    time_s: float


@dataclass(frozen=True)
class TransportCosts:
    r"""Stage costs (37) of moving arbitrary Gaussians onto the roadmap's components.

    Attributes
    ----------
    w2_squared : ndarray, shape (n, K + L)
        :math:`W_2^2` from each Gaussian to each node.
    cost : ndarray, shape (n, K + L)
        :math:`\mathcal{L}^{\iota j}`; ``inf`` outside the active set (47) and on blocked
        moves.
    active : ndarray of bool, shape (n, K + L)
        The active sets :math:`\mathcal{I}^\iota` of (47) (:math:`W_2 < d_{th}`).
    node_match : ndarray of int, shape (n,)
        The node each Gaussian is identical to, or -1.
    """

    w2_squared: np.ndarray
    cost: np.ndarray
    active: np.ndarray
    node_match: np.ndarray


# --------------------------------------------------------------------------- the roadmap


class Roadmap:
    r"""Directed graph over :math:`G = G_C \cup G_f` with obstacle-dependent edge costs.

    Parameters
    ----------
    coll_means : array_like, shape (K, 2)
        Collocation means (see :func:`collocation_components`).
    coll_covs : array_like, shape (K, 2, 2)
    goal : GMM
        :math:`\varphi_f`; its L components become nodes K..K+L-1 (weights unused here).
    params : PlannerParams
        The roadmap reads ``d_th`` (edge threshold of (45), km), ``step_length`` (D of (52):
        interpolants every D along an edge), ``goal_edge_rule`` (obstacle terms on edges into
        goal components, see the module notes), ``shortest_path_backend`` (default backend of
        :meth:`cost_to_go`), ``covariance_tolerance`` (largest W2, km, between an
        interpolant's covariance and the one used for its obstacle mass; 0 keeps only exact
        duplicates together), ``support_sigmas`` (radius, in standard deviations plus two
        cells, beyond which a map change is taken not to affect a Gaussian's obstacle mass)
        and ``block_occupied_paths`` (``inf`` cost for moves whose mean path enters a known
        obstacle).

    Attributes
    ----------
    graph : networkx.DiGraph
        Nodes 0..K+L-1 (attributes ``mean``, ``goal``); edges with ``weight`` (the cost)
        and ``w2_squared``.
    edges : ndarray of int, shape (E, 2)
        (source, target), sorted by source; self-edges included.
    """

    def __init__(
        self,
        coll_means: ArrayLike,
        coll_covs: ArrayLike,
        goal: GMM,
        params: PlannerParams = PlannerParams(),  # noqa: B008 (frozen, so a safe default)
    ) -> None:
        if not isinstance(goal, GMM):
            raise TypeError(f"goal must be a GMM, got {type(goal).__name__}")
        if goal.dim != 2:
            raise ValueError(f"goal must be two-dimensional, got dim {goal.dim}")
        means = np.asarray(coll_means, dtype=float)
        if means.ndim != 2 or means.shape[1] != 2 or means.shape[0] == 0:
            raise ValueError(f"coll_means must have shape (K, 2) with K >= 1, got {means.shape}")
        covs = validate_covariances(coll_covs, name="coll_covs")
        if covs.shape != (means.shape[0], 2, 2):
            raise ValueError(
                f"coll_covs must have shape ({means.shape[0]}, 2, 2) to match coll_means, "
                f"got {covs.shape}"
            )
        if not isinstance(params, PlannerParams):
            raise TypeError(f"params must be a PlannerParams, got {type(params).__name__}")
        self.params = params
        self.d_th = params.d_th
        self.step_length = params.step_length
        goal_edge_rule = params.goal_edge_rule
        self.goal_edge_rule = goal_edge_rule
        self.shortest_path_backend = params.shortest_path_backend
        self.support_sigmas = params.support_sigmas
        self.block_occupied_paths = params.block_occupied_paths
        self.goal = goal
        self.n_collocation = int(means.shape[0])
        self.n_goal = goal.n_components
        n_nodes = self.n_collocation + self.n_goal
        self.goal_nodes = np.arange(self.n_collocation, n_nodes)
        self.node_means = np.vstack([means, goal.means])
        self.node_covariances = np.concatenate([covs, goal.covariances])
        self.node_is_goal = np.zeros(n_nodes, dtype=bool)
        self.node_is_goal[self.n_collocation :] = True
        for arr in (self.node_means, self.node_covariances, self.node_is_goal, self.goal_nodes):
            arr.setflags(write=False)

        # ---- edges (45)
        self._w2sq_nodes = w2_squared(
            self.node_means, self.node_covariances, self.node_means, self.node_covariances
        )
        self._w2sq_nodes.setflags(write=False)
        src, dst = np.nonzero(self._w2sq_nodes < self._threshold)
        self.edges = np.column_stack([src, dst])
        self.edges.setflags(write=False)
        n_edges = src.shape[0]
        self._src, self._dst = src, dst
        self._edge_offsets = np.searchsorted(src, np.arange(n_nodes + 1))
        self.edge_w2_squared = self._w2sq_nodes[src, dst]
        self.edge_w2_squared.setflags(write=False)
        self.edge_steps = _steps(self.edge_w2_squared, self.step_length)
        self.edge_steps[src == dst] = 0
        # edges whose cost depends on the map (all but goal edges under the paper's rule)
        self._charged = ~self.node_is_goal[dst] | (goal_edge_rule == "interpolated")

        # ---- covariance classes and interpolants (cached: only the map changes)
        self._classes = _CovarianceClasses(params.covariance_tolerance)
        self._node_class, node_err = self._classes.assign(self.node_covariances)
        steps = np.where(self._charged, self.edge_steps, 0)
        same_cov = np.all(self.node_covariances[src] == self.node_covariances[dst], axis=(1, 2))
        owner, interp_means, interp_covs, cov_index = _interpolants(
            self.node_means[src],
            self.node_covariances[src],
            self.node_means[dst],
            self.node_covariances[dst],
            steps,
            ~same_cov,
        )
        interp_class = self._node_class[src][owner]  # exact for equal endpoint covariances
        ids, interp_err = self._classes.assign(interp_covs)
        interp_class[cov_index] = ids
        self.covariance_snap_error = max(node_err, interp_err)
        counts = np.clip(steps - 1, 0, None)
        self._edge_interp_start = np.cumsum(counts) - counts  # edge-major positions
        self._edge_interp_count = counts
        self._n_own_classes = len(self._classes)
        self._fields: dict[int, ObstacleField] = {}
        self._field_pending: dict[int, tuple[float, float, float, float]] = {}
        # storage order: by (class, bucket row, bucket column), so that one class is one
        # slice (a rebuild) and a box is a few slices per class (a local update)
        self._bucket_origin = interp_means.min(axis=0) if owner.size else np.zeros(2)
        cells = np.floor((interp_means - self._bucket_origin) / _BUCKET_KM).astype(np.intp)
        self._n_buckets = (
            (int(cells[:, 0].max()) + 1, int(cells[:, 1].max()) + 1) if owner.size else (1, 1)
        )
        nbx, nby = self._n_buckets
        key = (interp_class * nby + cells[:, 1]) * nbx + cells[:, 0]
        order = np.argsort(key, kind="stable")
        self._bucket_ptr = np.searchsorted(
            key[order], np.arange(self._n_own_classes * nbx * nby + 1)
        )
        self._interp_edge = owner[order]
        self._interp_means = interp_means[order]
        self._interp_class = interp_class[order]
        self._edge_to_storage = np.empty_like(order)
        self._edge_to_storage[order] = np.arange(order.size)

        # ---- map-dependent state (obstacle-free until update_costs)
        self._map: OccupancyGrid | None = None
        self._interp_mass = np.zeros(owner.shape[0])
        self._interp_occupied = np.zeros(owner.shape[0], dtype=bool)
        self.node_obstacle_mass = np.zeros(n_nodes)
        self._node_occupied = np.zeros(n_nodes, dtype=bool)
        self._edge_obstacle = np.zeros(n_edges)
        self._edge_blocked = np.zeros(n_edges, dtype=bool)
        self.edge_costs = self._assemble_costs(np.arange(n_edges))

        # ---- the networkx graph; edge data dicts kept in edge order for O(changed) updates
        graph = nx.DiGraph()
        graph.add_nodes_from(
            (i, {"mean": tuple(self.node_means[i]), "goal": bool(self.node_is_goal[i])})
            for i in range(n_nodes)
        )
        graph.add_edges_from(
            (u, v, {"weight": c, "w2_squared": w})
            for u, v, c, w in zip(
                src.tolist(),
                dst.tolist(),
                self.edge_costs.tolist(),
                self.edge_w2_squared.tolist(),
                strict=True,
            )
        )
        self.graph = graph
        succ = graph.succ
        self._edge_data = [succ[u][v] for u, v in zip(src.tolist(), dst.tolist(), strict=True)]
        self._ctg_cache: dict[str, np.ndarray] = {}

    # ------------------------------------------------------------------ properties

    @property
    def _threshold(self) -> float:
        return self.d_th**2 * (1.0 - _THRESHOLD_MARGIN)

    @property
    def n_nodes(self) -> int:
        """K + L."""
        return self.n_collocation + self.n_goal

    @property
    def n_edges(self) -> int:
        """Number of edges E (self-edges included)."""
        return int(self._src.shape[0])

    @property
    def n_interpolants(self) -> int:
        """Cached interpolants (over all edges whose cost depends on the map)."""
        return int(self._interp_edge.shape[0])

    @property
    def n_covariance_classes(self) -> int:
        """Distinct covariances used for obstacle masses so far."""
        return len(self._classes)

    @property
    def obstacle_map(self) -> OccupancyGrid | None:
        """The map the current costs were computed from (None: obstacle-free)."""
        return self._map

    @property
    def node_w2_squared(self) -> np.ndarray:
        """:math:`W_2^2` between all nodes, shape (K + L, K + L) (read-only)."""
        return self._w2sq_nodes

    @staticmethod
    def _check_backend(backend: str) -> str:
        if backend not in SHORTEST_PATH_BACKENDS:
            raise ValueError(
                f"shortest_path_backend must be one of {SHORTEST_PATH_BACKENDS}, got {backend!r}"
            )
        return backend

    # ------------------------------------------------------------------ costs

    def _assemble_costs(self, edges: np.ndarray) -> np.ndarray:
        """Cost of the given edges from the cached masses (modified (42))."""
        cost = self.edge_w2_squared[edges] + np.where(
            self._charged[edges],
            self.node_obstacle_mass[self._dst[edges]] + self._edge_obstacle[edges],
            0.0,
        )
        if self.block_occupied_paths:
            cost = np.where(self._edge_blocked[edges] & self._charged[edges], np.inf, cost)
        return cost

    def _refresh_interpolants(
        self, grid: OccupancyGrid, region: tuple[float, float, float, float] | None
    ) -> tuple[int, np.ndarray]:
        """Recompute masses and occupancy of the interpolants a change in ``region`` (None:
        anywhere) may alter, class by class; returns (count, touched-edge mask)."""
        touched = np.zeros(self.n_edges, dtype=bool)
        std = self._classes.std_max
        nbx, nby = self._n_buckets
        per_class = nbx * nby
        ox, oy = self._bucket_origin
        res = grid.resolution
        n_done = 0
        for c in range(self._n_own_classes):  # a handful of classes; rows are vectorised
            lo, hi = self._bucket_ptr[c * per_class], self._bucket_ptr[(c + 1) * per_class]
            if lo == hi:
                continue
            if region is None:
                idx = np.arange(lo, hi)
                pts = self._interp_means[lo:hi]
                recheck = slice(None)
            else:
                x0, y0, x1, y1 = region
                reach = self.support_sigmas * std[c] + _PAD_CELLS * res
                cx = np.floor((np.array([x0 - reach, x1 + reach]) - ox) / _BUCKET_KM)
                cy = np.floor((np.array([y0 - reach, y1 + reach]) - oy) / _BUCKET_KM)
                bx0, bx1 = np.clip(cx, 0, nbx - 1).astype(np.intp)
                by0, by1 = np.clip(cy, 0, nby - 1).astype(np.intp)
                base = (c * nby + np.arange(by0, by1 + 1)) * nbx
                starts = self._bucket_ptr[base + bx0]
                cand = _segment_index(starts, self._bucket_ptr[base + bx1 + 1] - starts)
                pts = self._interp_means[cand]
                near = (
                    (pts[:, 0] >= x0 - reach)
                    & (pts[:, 0] <= x1 + reach)
                    & (pts[:, 1] >= y0 - reach)
                    & (pts[:, 1] <= y1 + reach)
                )
                idx, pts = cand[near], pts[near]
                if idx.size == 0:
                    continue
                # occupancy changes only inside the box
                recheck = (
                    (pts[:, 0] >= x0 - res)
                    & (pts[:, 0] <= x1 + res)
                    & (pts[:, 1] >= y0 - res)
                    & (pts[:, 1] <= y1 + res)
                )
            self._interp_mass[idx] = self._field(c).mass(pts)
            self._interp_occupied[idx[recheck]] = grid.is_occupied(pts[recheck])
            touched[self._interp_edge[idx]] = True
            n_done += idx.size
        return n_done, touched

    def _nodes_near(self, region: tuple[float, float, float, float], res: float) -> np.ndarray:
        """Nodes whose obstacle mass a change inside ``region`` may alter."""
        x0, y0, x1, y1 = region
        reach = self.support_sigmas * self._classes.std_max[self._node_class] + _PAD_CELLS * res
        nm = self.node_means
        return np.flatnonzero(
            (nm[:, 0] >= x0 - reach)
            & (nm[:, 0] <= x1 + reach)
            & (nm[:, 1] >= y0 - reach)
            & (nm[:, 1] <= y1 + reach)
        )

    def update_costs(
        self,
        obstacle_map: OccupancyGrid,
        bbox: Sequence[float] | None = None,
        *,
        full: bool = False,
    ) -> CostUpdate:
        """Recompute edge costs for a new obstacle map :math:`m_k`.

        Parameters
        ----------
        obstacle_map : OccupancyGrid
            :math:`m_k`.
        bbox : sequence of 4 floats, optional
            (x0, y0, x1, y1) km holding every cell that changed since the previous map.
            Default: computed by comparing the two grids (a few microseconds).
        full : bool, keyword-only
            Recompute everything.

        Returns
        -------
        CostUpdate
        """
        start = time.perf_counter()
        if not isinstance(obstacle_map, OccupancyGrid):
            raise TypeError(
                f"obstacle_map must be an OccupancyGrid, got {type(obstacle_map).__name__}"
            )
        previous = self._map
        rebuild = full or previous is None or not _same_geometry(previous, obstacle_map)
        region: tuple[float, float, float, float] | None = None
        if not rebuild:
            if bbox is None:
                region = changed_bbox(previous, obstacle_map)
            else:
                region = tuple(float(v) for v in bbox)  # type: ignore[assignment]
                if len(region) != 4 or not region[0] <= region[2] or not region[1] <= region[3]:
                    raise ValueError(
                        f"bbox must be (x0, y0, x1, y1) with x0 <= x1, y0 <= y1, got {bbox!r}"
                    )
            if region is None:
                self._map = obstacle_map
                return CostUpdate(False, None, 0, 0, 0, time.perf_counter() - start)
        self._map = obstacle_map
        self._invalidate_fields(None if rebuild else region)
        n_interp, touched = self._refresh_interpolants(obstacle_map, None if rebuild else region)
        if rebuild:
            nodes = np.arange(self.n_nodes)
        else:
            nodes = self._nodes_near(region, obstacle_map.resolution)
        self.node_obstacle_mass[nodes] = self._masses(
            self.node_means[nodes], self._node_class[nodes]
        )
        self._node_occupied[nodes] = obstacle_map.is_occupied(self.node_means[nodes])
        if rebuild:
            edges = np.arange(self.n_edges)
        else:
            node_hit = np.zeros(self.n_nodes, dtype=bool)
            node_hit[nodes] = True
            touched |= node_hit[self._src] | node_hit[self._dst]
            edges = np.flatnonzero(touched)
        self._reduce_edges(edges)
        new_cost = self._assemble_costs(edges)
        old_cost = self.edge_costs[edges]
        differs = new_cost != old_cost  # inf == inf: a still-blocked edge is unchanged
        changed = edges[differs]
        self.edge_costs[changed] = new_cost[differs]
        data = self._edge_data
        for e, c in zip(changed.tolist(), new_cost[differs].tolist(), strict=True):
            data[e]["weight"] = c  # networkx attributes of changed edges only
        if changed.size:
            self._ctg_cache.clear()
        return CostUpdate(
            rebuild,
            None if rebuild else region,
            n_interp,
            int(nodes.size),
            int(changed.size),
            time.perf_counter() - start,
        )

    def _invalidate_fields(self, bbox: tuple[float, float, float, float] | None) -> None:
        """Note a map change; fields catch up lazily in :meth:`_field` (None: drop all)."""
        if bbox is None:
            self._fields.clear()
            self._field_pending.clear()
            return
        for c in self._fields:
            old = self._field_pending.get(c)
            self._field_pending[c] = (
                bbox
                if old is None
                else (
                    min(old[0], bbox[0]),
                    min(old[1], bbox[1]),
                    max(old[2], bbox[2]),
                    max(old[3], bbox[3]),
                )
            )

    def _field(self, c: int) -> ObstacleField | None:
        """The smoothed field of roadmap class ``c`` for the current map (None: not own)."""
        if c >= self._n_own_classes:
            return None
        field = self._fields.get(c)
        if field is None:
            field = ObstacleField(self._map, self._classes.representatives[c])
            self._fields[c] = field
        elif c in self._field_pending:
            field.update(self._map, self._field_pending.pop(c))
        return field

    def _masses(self, points: np.ndarray, classes: np.ndarray) -> np.ndarray:
        """<g, m_k> of Gaussians at ``points`` with the covariances of ``classes``."""
        out = np.zeros(points.shape[0])
        grid = self._map
        if grid is None or points.shape[0] == 0:
            return out
        order = np.argsort(classes, kind="stable")
        bounds = np.flatnonzero(np.diff(classes[order])) + 1
        pooled: list[np.ndarray] = []
        # one smoothed field per distinct covariance (a handful), never one per Gaussian
        for group in np.split(order, bounds):
            field = self._field(int(classes[group[0]]))
            if field is not None:
                out[group] = field.mass(points[group])
            else:
                pooled.append(group)
        if pooled:
            idx = np.concatenate(pooled)
            # classes met only by the planner: obstacle_mass picks exact or FFT per class
            out[idx] = obstacle_mass(grid, points[idx], self._classes.representatives[classes[idx]])
        return out

    def obstacle_masses(
        self,
        means: ArrayLike,
        covariances: ArrayLike,
        obstacle_map: OccupancyGrid | None = None,
    ) -> np.ndarray:
        r"""Obstacle masses :math:`\langle g, m\rangle` with covariances snapped to classes.

        Covariances are snapped to the roadmap's covariance classes (within
        ``covariance_tolerance``), so Gaussians near the roadmap's own covariances reuse its
        smoothed fields.

        Parameters
        ----------
        means : array_like, shape (n, 2)
        covariances : array_like, shape (n, 2, 2)
        obstacle_map : OccupancyGrid, optional
            Default: the map of the last :meth:`update_costs` (zeros before the first).
            Another map is evaluated with :func:`adoc_cvx.mapping.obstacle_mass` on the
            snapped covariances.

        Returns
        -------
        ndarray, shape (n,)
        """
        mu = np.asarray(means, dtype=float).reshape(-1, 2)
        cov = np.asarray(covariances, dtype=float).reshape(-1, 2, 2)
        if cov.shape[0] != mu.shape[0]:
            raise ValueError(f"{mu.shape[0]} means but {cov.shape[0]} covariances")
        if obstacle_map is None or obstacle_map is self._map:
            if self._map is None:
                return np.zeros(mu.shape[0])
            classes, _ = self._classes.assign(cov)
            return self._masses(mu, classes)
        if mu.shape[0] == 0:
            return np.zeros(0)
        classes, _ = self._classes.assign(cov)
        return obstacle_mass(obstacle_map, mu, self._classes.representatives[classes])

    def _reduce_edges(self, edges: np.ndarray) -> None:
        """Per-edge sums of interpolant masses and blocked flags for the given edges."""
        counts = self._edge_interp_count[edges]
        index = self._edge_to_storage[_segment_index(self._edge_interp_start[edges], counts)]
        sums = np.zeros(edges.shape[0])
        nonempty = counts > 0
        if index.size:
            seg_starts = (np.cumsum(counts) - counts)[nonempty]
            sums[nonempty] = np.add.reduceat(self._interp_mass[index], seg_starts)
        self._edge_obstacle[edges] = sums
        self._edge_blocked[edges] = _blocked(
            self._node_occupied[self._src[edges]],
            self._interp_occupied[index],
            counts,
            self._node_occupied[self._dst[edges]],
        )

    # ------------------------------------------------------------------ shortest paths

    def _ctg_table(self, backend: str) -> np.ndarray:
        table = self._ctg_cache.get(backend)
        if table is not None:
            return table
        n_nodes, goals = self.n_nodes, self.goal_nodes
        table = np.full((n_nodes, self.n_goal), np.inf)
        if backend == "networkx":
            reverse = self.graph.reverse(copy=False)
            # L single-source runs on the reversed graph, not |I_k| * L pair queries
            for col, goal_node in enumerate(goals.tolist()):
                lengths = nx.single_source_dijkstra_path_length(reverse, goal_node, weight="weight")
                nodes = np.fromiter(lengths.keys(), dtype=np.intp, count=len(lengths))
                table[nodes, col] = np.fromiter(lengths.values(), dtype=float, count=len(lengths))
        else:
            keep = np.isfinite(self.edge_costs) & (self._src != self._dst)
            reverse = sp.csr_matrix(
                (self.edge_costs[keep], (self._dst[keep], self._src[keep])),
                shape=(n_nodes, n_nodes),
            )
            table = _csgraph_dijkstra(reverse, directed=True, indices=goals).T.copy()
        table.setflags(write=False)
        self._ctg_cache[backend] = table
        return table

    def clear_cost_to_go_cache(self) -> None:
        """Forget the cached shortest-path tables (the next :meth:`cost_to_go` recomputes)."""
        self._ctg_cache.clear()

    def cost_to_go(
        self, nodes: ArrayLike | None = None, *, backend: str | None = None
    ) -> np.ndarray:
        r"""Shortest-path costs :math:`\tilde{\mathcal{L}}^{j, \jmath}` (30) to every goal.

        Computed with L single-source Dijkstra runs from the goal nodes on the reversed
        graph and cached until the costs change.

        Parameters
        ----------
        nodes : array_like of int, shape (n,), optional
            Node indices j (default: all K + L).
        backend : {"networkx", "scipy"}, keyword-only, optional
            Default: ``shortest_path_backend``.

        Returns
        -------
        ndarray, shape (n, L)
            ``inf`` where no finite path exists.
        """
        name = self._check_backend(self.shortest_path_backend if backend is None else backend)
        table = self._ctg_table(name)
        if nodes is None:
            return table.copy()
        idx = np.asarray(nodes, dtype=np.intp).reshape(-1)
        if idx.size and (idx.min() < 0 or idx.max() >= self.n_nodes):
            raise ValueError(f"nodes must lie in [0, {self.n_nodes}), got {idx.min()}..{idx.max()}")
        return table[idx]

    def path(self, node: int, goal_index: int) -> list[int]:
        """A shortest path from ``node`` to goal component ``goal_index`` (for plotting).

        Returns
        -------
        list of int
            Node indices from ``node`` to ``K + goal_index``.

        Raises
        ------
        UnreachableGoalError
            If no finite path exists.
        """
        if not 0 <= goal_index < self.n_goal:
            raise ValueError(f"goal_index must lie in [0, {self.n_goal}), got {goal_index}")
        if not 0 <= node < self.n_nodes:
            raise ValueError(f"node must lie in [0, {self.n_nodes}), got {node}")
        if not np.isfinite(self.cost_to_go([node])[0, goal_index]):
            mean = self.goal.means[goal_index].tolist()
            raise UnreachableGoalError(
                f"no path from node {node} reaches goal component {goal_index} (mean {mean})",
                goal_indices=(goal_index,),
            )
        return nx.dijkstra_path(self.graph, node, int(self.goal_nodes[goal_index]), weight="weight")

    # ------------------------------------------------------------------ stage costs

    def match_nodes(self, means: ArrayLike, covariances: ArrayLike) -> np.ndarray:
        """Index of the node identical to each Gaussian (same mean and covariance), or -1.

        Parameters
        ----------
        means : array_like, shape (n, 2)
        covariances : array_like, shape (n, 2, 2)

        Returns
        -------
        ndarray of int, shape (n,)
        """
        mu = np.asarray(means, dtype=float).reshape(-1, 2)
        cov = np.asarray(covariances, dtype=float).reshape(-1, 2, 2)
        same = np.all(mu[:, None, :] == self.node_means[None], axis=2) & np.all(
            cov[:, None] == self.node_covariances[None], axis=(2, 3)
        )
        hit = same.any(axis=1)
        return np.where(hit, np.argmax(same, axis=1), -1)

    def transport_costs(
        self, means: ArrayLike, covariances: ArrayLike, *, d_th: float | None = None
    ) -> TransportCosts:
        r"""Stage costs (37) from arbitrary Gaussians to every node, by the edge-cost rule.

        :math:`\mathcal{L}^{\iota j} = W_2^2 + \langle g^j, m_k\rangle + \sum_n \langle
        g_{\iota j}^n, m_k\rangle` on the active set (47), with the interpolated terms only
        where the edge rule charges them (under ``"paper"`` a move into a goal costs
        :math:`W_2^2 + \langle g^j, m_k\rangle`, (37) literally), and ``inf`` on blocked
        moves. A Gaussian identical to a node gets that node's edge costs (a stay costs
        :math:`\langle g^j, m_k\rangle`), so a planned PDF on the roadmap sees exactly the
        costs of the graph. Uses the map of the last :meth:`update_costs`.

        Parameters
        ----------
        means : array_like, shape (n, 2)
        covariances : array_like, shape (n, 2, 2)
        d_th : float, keyword-only, optional
            Threshold of the active sets (default: the roadmap's).

        Returns
        -------
        TransportCosts
        """
        mu = np.asarray(means, dtype=float).reshape(-1, 2)
        cov = validate_covariances(np.asarray(covariances, dtype=float).reshape(-1, 2, 2))
        if cov.shape[0] != mu.shape[0]:
            raise ValueError(f"{mu.shape[0]} means but {cov.shape[0]} covariances")
        threshold = self._threshold if d_th is None else float(d_th) ** 2 * (1 - _THRESHOLD_MARGIN)
        n, n_nodes = mu.shape[0], self.n_nodes
        match = self.match_nodes(mu, cov)
        w2sq = w2_squared(mu, cov, self.node_means, self.node_covariances)
        matched = match >= 0
        w2sq[matched] = self._w2sq_nodes[match[matched]]
        active = w2sq < threshold
        cost = np.full((n, n_nodes), np.inf)
        paper_goal = self.node_is_goal & (self.goal_edge_rule == "paper")
        extra = np.where(paper_goal, self.node_obstacle_mass, 0.0)  # (37) on "paper" goal moves

        fast = matched & (threshold <= self._threshold)
        if fast.any():
            rows = np.flatnonzero(fast)
            starts = self._edge_offsets[match[rows]]
            counts = self._edge_offsets[match[rows] + 1] - starts
            edge_idx = _segment_index(starts, counts)
            row_idx = np.repeat(rows, counts)
            cols = self._dst[edge_idx]
            keep = active[row_idx, cols]
            cost[row_idx[keep], cols[keep]] = self.edge_costs[edge_idx[keep]] + extra[cols[keep]]
        slow_rows = np.flatnonzero(~fast)
        if slow_rows.size:
            pr, pc = np.nonzero(active[slow_rows])
            pr = slow_rows[pr]
            cost[pr, pc] = self._fresh_costs(mu[pr], cov[pr], pc, w2sq[pr, pc]) + extra[pc]
        return TransportCosts(w2_squared=w2sq, cost=cost, active=active, node_match=match)

    def _fresh_costs(
        self, mu: np.ndarray, cov: np.ndarray, targets: np.ndarray, w2sq: np.ndarray
    ) -> np.ndarray:
        """Edge-rule costs of pairs (Gaussian p -> node targets[p])."""
        charged = ~self.node_is_goal[targets] | (self.goal_edge_rule == "interpolated")
        steps = np.where(charged, _steps(w2sq, self.step_length), 0)
        cost = w2sq.copy()
        grid = self._map
        if grid is None or not charged.any():
            return cost
        tgt_cov = self.node_covariances[targets]
        owner, means, covs, cov_index = _interpolants(
            mu, cov, self.node_means[targets], tgt_cov, steps, np.ones(steps.shape[0], dtype=bool)
        )
        classes, _ = self._classes.assign(covs)
        interp_class = np.zeros(owner.shape[0], dtype=np.intp)
        interp_class[cov_index] = classes
        mass = self._masses(means, interp_class)
        obstacle = np.bincount(owner, weights=mass, minlength=steps.shape[0])
        cost = cost + np.where(charged, self.node_obstacle_mass[targets] + obstacle, 0.0)
        if self.block_occupied_paths:
            counts = np.clip(steps - 1, 0, None)
            blocked = _blocked(
                grid.is_occupied(mu),
                grid.is_occupied(means),
                counts,
                self._node_occupied[targets],
            )
            cost = np.where(blocked & charged, np.inf, cost)
        return cost
