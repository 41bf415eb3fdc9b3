r"""The ADOC roadmap: collocation components and goal components as the nodes of a graph
:math:`\mathcal{G} = (G, \mathcal{E})` (45), with obstacle-dependent edge costs and the
shortest paths that give the cost to go (30).

Section VI of the paper restricts the planned PDFs to mixtures of the components
:math:`G = G_C \cup G_f` (Assumption 2): K collocation Gaussians on a regular grid (62) and
the L goal components. Every component is a node of a directed graph with an edge wherever
two components are closer than :math:`d_{th}` in :math:`W_2` (45). Edge costs are the
modified (42) after eq. (52) (:mod:`adoc_cvx.planning.edge_costs`, on the interpolants of
:mod:`adoc_cvx.planning.interpolants`); shortest-path lengths from a node to a goal node are
the :math:`\tilde{\mathcal{L}}_k^{j, \jmath}` of (30) (:mod:`adoc_cvx.planning.cost_to_go`),
whose mixture (31) is the upper bound :math:`\tilde{\mathcal{V}}_k` of Theorem 1.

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
                                            :func:`adoc_cvx.world.obstacle_mass`
:math:`g_{\iota j}^n`                       interpolants cached at construction
:math:`\tilde{\mathcal{L}}_k^{j, \jmath}`   :meth:`Roadmap.cost_to_go`
(30)
:math:`\mathcal{L}_k^{\iota, j}` (37)       :meth:`Roadmap.transport_costs`
:math:`d_{th}`, :math:`D`                   ``d_th``, ``step_length``
==========================================  ===========================================

Node ``i < K`` is collocation component ``i`` (index ``row * nx + col`` of the grid (62), x
fastest); node ``K + l`` is goal component ``l``.

Only the map changes between steps, so all geometry is cached at construction: the
:math:`W_2^2` of every edge, every interpolant mean (about 587k at the paper's sizes) and a
covariance class per interpolant; :meth:`Roadmap.update_costs` then re-evaluates only what a
map change can alter. The networkx graph ``Roadmap.graph`` is built on first access (the
``"networkx"`` shortest-path backend, :meth:`Roadmap.path`), from then on with the
``"weight"`` attribute rewritten only on edges whose cost changed (a Python loop over the
*changed* edges: networkx stores attributes in dicts); the default ``"scipy"`` backend works
on the arrays and never builds it (25 ms of the paper run's set-up, and the loop at every
update).

Decisions (docs/decisions.md, "planning"):

* threshold of (45) with a margin
* self-edges
* goal edges carry the obstacle terms
* known walls are hard
* costs before any map
* covariance classes for obstacle masses
* incremental roadmap updates
* unreachable goals raise
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import networkx as nx
import numpy as np
from numpy.typing import ArrayLike

from adoc_cvx.exceptions import UnreachableGoalError
from adoc_cvx.ot import GMM, validate_covariances, w2_squared
from adoc_cvx.planning.cost_to_go import (
    LazyDiGraph,
    _check_backend,
    cost_to_go_table,
    shortest_path,
)
from adoc_cvx.planning.edge_costs import (
    CostUpdate,
    TransportCosts,
    _CovarianceClasses,
    _EdgeCosts,
    changed_bbox,
)
from adoc_cvx.planning.exploration import belief_masses
from adoc_cvx.planning.interpolants import _segment_index, _steps
from adoc_cvx.planning.params import GOAL_EDGE_RULES, PlannerParams
from adoc_cvx.world import OccupancyGrid

__all__ = ["Roadmap", "GOAL_EDGE_RULES"]


_THRESHOLD_MARGIN = 1e-9  # relative margin on d_th**2 for the strict test of (45)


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
        and ``w2_squared``. Built on first access, then kept in step with the costs.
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
        self._set_nodes(means, covs)
        self._set_edges()
        self._costs = _EdgeCosts(
            self.node_means,
            self.node_covariances,
            self.node_is_goal,
            self._src,
            self._dst,
            self.edge_w2_squared,
            self.edge_steps,
            step_length=self.step_length,
            goal_edge_rule=self.goal_edge_rule,
            covariance_tolerance=params.covariance_tolerance,
            support_sigmas=self.support_sigmas,
            block_occupied_paths=self.block_occupied_paths,
            path_cost=params.path_cost,
            tie_break=params.tie_break,
            obstacle_weight=params.obstacle_factor,
        )
        self._nx = LazyDiGraph(self.node_means, self.node_is_goal, self.edges, self.edge_w2_squared)
        self._ctg_cache: dict[str, np.ndarray] = {}

    # ------------------------------------------------------------------ construction

    def _set_nodes(self, means: np.ndarray, covs: np.ndarray) -> None:
        """Nodes G = G_C u G_f: the K collocation components, then the L goal components."""
        self.n_collocation = int(means.shape[0])
        self.n_goal = self.goal.n_components
        n_nodes = self.n_collocation + self.n_goal
        self.goal_nodes = np.arange(self.n_collocation, n_nodes)
        self.node_means = np.vstack([means, self.goal.means])
        self.node_covariances = np.concatenate([covs, self.goal.covariances])
        self.node_is_goal = np.zeros(n_nodes, dtype=bool)
        self.node_is_goal[self.n_collocation :] = True
        for arr in (self.node_means, self.node_covariances, self.node_is_goal, self.goal_nodes):
            arr.setflags(write=False)

    def _set_edges(self) -> None:
        """Edges (45): every ordered pair closer than d_th in W2, self-edges included."""
        self._w2sq_nodes = w2_squared(
            self.node_means, self.node_covariances, self.node_means, self.node_covariances
        )
        self._w2sq_nodes.setflags(write=False)
        src, dst = np.nonzero(self._w2sq_nodes < self._threshold)
        self.edges = np.column_stack([src, dst])
        self.edges.setflags(write=False)
        self._src, self._dst = src, dst
        self._edge_offsets = np.searchsorted(src, np.arange(self.n_nodes + 1))
        self.edge_w2_squared = self._w2sq_nodes[src, dst]
        self.edge_w2_squared.setflags(write=False)
        self.edge_steps = _steps(self.edge_w2_squared, self.step_length)
        self.edge_steps[src == dst] = 0

    @property
    def graph(self) -> nx.DiGraph:
        """The networkx graph of the current costs, built on first access and kept in step
        with the costs from then on (the default ``"scipy"`` backend never needs it)."""
        return self._nx.graph(self.edge_costs)

    def _costs_changed(self, changed: np.ndarray) -> None:
        """After the costs of edges ``changed`` changed: drop the cached cost-to-go tables
        and bring the networkx graph's weights (if built) up to them."""
        if changed.size:
            self._ctg_cache.clear()
            self._nx.costs_changed(changed, self.edge_costs)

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
    def edge_costs(self) -> np.ndarray:
        """:math:`c_{\\iota j}` of every edge, shape (E,) (``inf``: blocked); updated in place
        by :meth:`update_costs`."""
        return self._costs.costs

    @property
    def node_obstacle_mass(self) -> np.ndarray:
        """:math:`\\langle g^j, m_k\\rangle` of every node, shape (K + L,)."""
        return self._costs.node_obstacle_mass

    @property
    def covariance_snap_error(self) -> float:
        """Largest W2 (km) between a node's or interpolant's covariance and its class's."""
        return self._costs.snap_error

    @property
    def n_interpolants(self) -> int:
        """Distinct cached interpolants, (class, mean) points (over all edges whose cost depends
        on the map; repeats are evaluated once)."""
        return len(self._costs.store)

    @property
    def n_covariance_classes(self) -> int:
        """Distinct covariances used for obstacle masses so far."""
        return len(self._classes)

    @property
    def obstacle_map(self) -> OccupancyGrid | None:
        """The map the current costs were computed from (None: obstacle-free)."""
        return self._costs.map

    def transport_term(self, w2_squared: ArrayLike) -> np.ndarray:
        r"""Transport part of the edge and move costs for the given :math:`W_2^2` values:
        :math:`W_2^2` itself, or :math:`W_2 + \epsilon W_2^2` under ``path_cost: w2``
        (docs/decisions.md, "planning": "edge costs by length")."""
        return self._costs.transport_term(np.asarray(w2_squared, dtype=float))

    @property
    def node_w2_squared(self) -> np.ndarray:
        """:math:`W_2^2` between all nodes, shape (K + L, K + L) (read-only)."""
        return self._w2sq_nodes

    @property
    def _classes(self) -> _CovarianceClasses:
        return self._costs.classes

    @property
    def _node_class(self) -> np.ndarray:
        return self._costs.node_class

    _check_backend = staticmethod(_check_backend)

    # ------------------------------------------------------------------ costs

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
        previous = self._costs.map
        rebuild = full or previous is None or not previous.same_geometry(obstacle_map)
        region: tuple[float, float, float, float] | None = None
        if not rebuild:
            region = _changed_region(previous, obstacle_map, bbox)
            if region is None:
                self._costs.replace_map(obstacle_map)
                return CostUpdate(False, None, 0, 0, 0, time.perf_counter() - start)
        n_interp, n_nodes, changed = self._costs.update(obstacle_map, region)
        self._costs_changed(changed)
        return CostUpdate(
            rebuild,
            None if rebuild else region,
            n_interp,
            n_nodes,
            int(changed.size),
            time.perf_counter() - start,
        )

    def set_belief(self, belief_only: OccupancyGrid | None, weight: float = 1.0) -> int:
        r"""Add (or, with None, remove) the exploration term ``weight`` times the obstacle
        masses on the belief-only cells to every edge and stage cost
        (:mod:`adoc_cvx.planning.exploration`).

        Parameters
        ----------
        belief_only : OccupancyGrid or None
            The cells occupied only by prior belief; None or an empty grid removes the term.
        weight : float
            The prior confidence c, >= 0.

        Returns
        -------
        int
            Edges whose cost changed.
        """
        costs = self._costs
        if belief_only is None or not belief_only.occupied.any():
            if costs.belief_fields is None:
                return 0
            costs.belief_fields = None
        else:
            if not weight >= 0:
                raise ValueError(f"weight must be >= 0, got {weight!r}")
            costs.belief_node, costs.belief_edge, costs.belief_fields = belief_masses(
                costs, belief_only
            )
            costs.belief_weight = float(weight)
        return self._reassemble()

    def set_hard_walls(self, hard: bool) -> int:
        """Turn the hard-wall rule (``block_occupied_paths``) on or off for the edge and
        stage costs until called again; returns the edges whose cost changed. Off, a move
        through a known obstacle costs its obstacle masses (the probe of
        :mod:`adoc_cvx.planning.exploration`)."""
        hard = bool(hard) and self.block_occupied_paths
        if self._costs.block_occupied_paths == hard:
            return 0
        self._costs.block_occupied_paths = hard
        return self._reassemble()

    def _reassemble(self) -> int:
        """Re-assemble every edge cost from the cached masses; returns the edges changed."""
        costs = self._costs
        edges = np.arange(self.n_edges)
        new = costs.assemble(edges)
        differs = new != costs.costs
        changed = edges[differs]
        costs.costs[changed] = new[differs]
        self._costs_changed(changed)
        return int(changed.size)

    @property
    def exploring(self) -> bool:
        """Whether the exploration term of :meth:`set_belief` is in the costs."""
        return self._costs.belief_fields is not None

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
            Another map is evaluated with :func:`adoc_cvx.world.obstacle_mass` on the
            snapped covariances.

        Returns
        -------
        ndarray, shape (n,)
        """
        mu = np.asarray(means, dtype=float).reshape(-1, 2)
        cov = np.asarray(covariances, dtype=float).reshape(-1, 2, 2)
        if cov.shape[0] != mu.shape[0]:
            raise ValueError(f"{mu.shape[0]} means but {cov.shape[0]} covariances")
        return self._costs.obstacle_masses(mu, cov, obstacle_map)

    def obstacle_mass_change(self, means, covariances, old_map, new_map, bbox) -> np.ndarray:
        """:meth:`obstacle_masses` of ``new_map`` minus those of ``old_map``, from the window
        ``bbox`` they differ in (:func:`adoc_cvx.world.obstacle_mass_change`); shape (n,)."""
        mu, cov = np.reshape(means, (-1, 2)), np.reshape(covariances, (-1, 2, 2))
        return self._costs.obstacle_mass_change(mu, cov, old_map, new_map, bbox)

    # ------------------------------------------------------------------ shortest paths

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
        table = self._ctg_cache.get(name)
        if table is None:
            graph = self.graph if name == "networkx" else None
            table = cost_to_go_table(
                graph, self.goal_nodes, self.edges, self.edge_costs, name, n_nodes=self.n_nodes
            )
            self._ctg_cache[name] = table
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
        return shortest_path(self.graph, node, int(self.goal_nodes[goal_index]))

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
        # (37) on "paper" goal moves
        extra = np.where(paper_goal, self.params.obstacle_factor * self.node_obstacle_mass, 0.0)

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
            cost[pr, pc] = self._costs.fresh_costs(mu[pr], cov[pr], pc, w2sq[pr, pc]) + extra[pc]
        return TransportCosts(w2_squared=w2sq, cost=cost, active=active, node_match=match)


def _changed_region(
    previous: OccupancyGrid, new: OccupancyGrid, bbox: Sequence[float] | None
) -> tuple[float, float, float, float] | None:
    """The box holding every changed cell: ``bbox`` checked, or computed from the two maps."""
    if bbox is None:
        return changed_bbox(previous, new)
    region = tuple(float(v) for v in bbox)
    if len(region) != 4 or not region[0] <= region[2] or not region[1] <= region[3]:
        raise ValueError(f"bbox must be (x0, y0, x1, y1) with x0 <= x1, y0 <= y1, got {bbox!r}")
    return region  # type: ignore[return-value]
