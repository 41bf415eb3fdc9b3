r"""Obstacle-dependent costs of the roadmap: the edge costs (42)/(52) and the stage costs (37)
by the same rule.

Edge costs are the modified (42) after eq. (52):

.. math::

    c_{\iota j} = W_2(g^\iota, g^j)^2 + \langle g^j, m_k\rangle
    + \sum_{n=1}^{T-1} \langle g_{\iota j}^n, m_k\rangle, \qquad
    T = \lceil W_2(g^\iota, g^j) / D \rceil,

where :math:`g_{\iota j}^n` is the McCann interpolant at :math:`t = n / T`
(:mod:`adoc_cvx.planning.interpolants`), i.e. one Gaussian every :math:`D` km along the edge.

Implementation
--------------
Each covariance class of the roadmap keeps a smoothed obstacle field
(:class:`adoc_cvx.world.ObstacleField`, one FFT convolution of the map with the cell-integral
kernel, truncated at 5 standard deviations; :class:`_ClassFields`); after a local change a
field is corrected inside the changed box only (``ObstacleField.update``), lazily, when its
class is next needed. :meth:`_EdgeCosts.update` re-evaluates only the interpolants and nodes
within ``support_sigmas`` standard deviations plus three cells of the changed bounding box
(interpolants are stored in (class, 1 km bucket) order, so the candidates are a few contiguous
slices per class), re-sums only the affected edges with ``numpy.add.reduceat`` (the same
per-edge summation order as a full rebuild, so an incremental update reproduces a rebuild to
the fields' FFT round-off, below 1e-6 per Gaussian) and reports the edges whose cost changed
(the roadmap rewrites the networkx ``"weight"`` attribute of those only). Gaussians whose
covariance matches no roadmap class (met by the planner only) go to
:func:`adoc_cvx.world.obstacle_mass`, which picks its exact or FFT path per covariance.

Decisions (docs/decisions.md, "planning"):

* goal edges carry the obstacle terms
* known walls are hard
* costs before any map
* stage costs follow the edge-cost rule
* edge costs by length
* obstacle terms weighted by the step length
* incremental roadmap updates
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adoc_cvx.planning.interpolants import (
    _CovarianceClasses,
    _interpolants,
    _segment_index,
    _steps,
    _within,
    build_interpolants,
)
from adoc_cvx.world import ObstacleField, OccupancyGrid, obstacle_mass, obstacle_mass_change

__all__ = ["changed_bbox", "CostUpdate", "TransportCosts"]

_PAD_CELLS = 3.0  # kernel half-width rounding (1 cell) + bilinear interpolation (1) + 1 spare

Box = tuple[float, float, float, float]


# --------------------------------------------------------------------------- helpers


def changed_bbox(old: OccupancyGrid, new: OccupancyGrid) -> Box | None:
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
    if not old.same_geometry(new):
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
        Interpolant masses recomputed (distinct (class, mean) points).
    n_nodes : int
        Node masses recomputed.
    n_changed_edges : int
        Edges whose cost changed (their ``"weight"`` attribute was rewritten).
    time_s : float
        Wall time.
    """

    rebuilt: bool
    bbox: Box | None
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


# --------------------------------------------------------------------------- obstacle fields


class _ClassFields:
    """One smoothed obstacle field per roadmap covariance class, kept up to date lazily.

    Parameters
    ----------
    classes : _CovarianceClasses
    n_own : int
        Classes ``0 .. n_own - 1`` are the roadmap's own (they get a field); later ones were
        added for the planner's Gaussians and go to :func:`adoc_cvx.world.obstacle_mass`.

    Attributes
    ----------
    map : OccupancyGrid or None
        The map the fields describe (None: obstacle-free).
    """

    def __init__(self, classes: _CovarianceClasses, n_own: int) -> None:
        self.classes = classes
        self.n_own = n_own
        self.map: OccupancyGrid | None = None
        self._fields: dict[int, ObstacleField] = {}
        self._pending: dict[int, Box] = {}

    def change_map(self, grid: OccupancyGrid, bbox: Box | None) -> None:
        """Take a new map; fields catch up lazily in :meth:`field` (``bbox`` None: drop all)."""
        self.map = grid
        if bbox is None:
            self._fields.clear()
            self._pending.clear()
            return
        for c in self._fields:
            old = self._pending.get(c)
            self._pending[c] = (
                bbox
                if old is None
                else (
                    min(old[0], bbox[0]),
                    min(old[1], bbox[1]),
                    max(old[2], bbox[2]),
                    max(old[3], bbox[3]),
                )
            )

    def field(self, c: int) -> ObstacleField | None:
        """The smoothed field of roadmap class ``c`` for the current map (None: not own)."""
        if c >= self.n_own:
            return None
        field = self._fields.get(c)
        if field is None:
            field = ObstacleField(self.map, self.classes.representatives[c])
            self._fields[c] = field
        elif c in self._pending:
            field.update(self.map, self._pending.pop(c))
        return field

    def masses(self, points: np.ndarray, classes: np.ndarray) -> np.ndarray:
        """<g, m_k> of Gaussians at ``points`` with the covariances of ``classes``."""
        out = np.zeros(points.shape[0])
        grid = self.map
        if grid is None or points.shape[0] == 0:
            return out
        order = np.argsort(classes, kind="stable")
        bounds = np.flatnonzero(np.diff(classes[order])) + 1
        pooled: list[np.ndarray] = []
        # one smoothed field per distinct covariance (a handful), never one per Gaussian
        for group in np.split(order, bounds):
            field = self.field(int(classes[group[0]]))
            if field is not None:
                out[group] = field.mass(points[group])
            else:
                pooled.append(group)
        if pooled:
            idx = np.concatenate(pooled)
            # classes met only by the planner: obstacle_mass picks exact or FFT per class
            out[idx] = obstacle_mass(grid, points[idx], self.classes.representatives[classes[idx]])
        return out


# --------------------------------------------------------------------------- edge costs


class _EdgeCosts:
    r"""The map-dependent part of a roadmap: obstacle masses and occupancy of its nodes and
    interpolants, blocked flags and edge costs (modified (42)).

    Parameters
    ----------
    node_means : ndarray, shape (K + L, 2)
    node_covariances : ndarray, shape (K + L, 2, 2)
    node_is_goal : ndarray of bool, shape (K + L,)
    src, dst : ndarray of int, shape (E,)
        The edges (45).
    edge_w2_squared : ndarray, shape (E,)
    edge_steps : ndarray of int, shape (E,)
        T of each edge (0 for self-edges).
    step_length, goal_edge_rule, covariance_tolerance, support_sigmas, block_occupied_paths
        As in :class:`~adoc_cvx.planning.Roadmap`.

    Attributes
    ----------
    costs : ndarray, shape (E,)
        The edge costs, updated in place.
    node_obstacle_mass : ndarray, shape (K + L,)
        :math:`\langle g^j, m_k\rangle`, updated in place.
    """

    def __init__(
        self,
        node_means: np.ndarray,
        node_covariances: np.ndarray,
        node_is_goal: np.ndarray,
        src: np.ndarray,
        dst: np.ndarray,
        edge_w2_squared: np.ndarray,
        edge_steps: np.ndarray,
        *,
        step_length: float,
        goal_edge_rule: str,
        covariance_tolerance: float,
        support_sigmas: float,
        block_occupied_paths: bool,
        path_cost: str = "w2_squared",
        tie_break: float = 0.0,
        obstacle_weight: float = 1.0,
    ) -> None:
        self.path_cost, self.tie_break = path_cost, tie_break
        self.obstacle_weight = obstacle_weight
        self.node_means, self.node_covariances = node_means, node_covariances
        self.node_is_goal = node_is_goal
        self.src, self.dst = src, dst
        self.edge_w2_squared = edge_w2_squared
        self.step_length = step_length
        self.goal_edge_rule = goal_edge_rule
        self.support_sigmas = support_sigmas
        self.block_occupied_paths = block_occupied_paths
        # edges whose cost depends on the map (all but goal edges under the paper's rule)
        self.charged = ~node_is_goal[dst] | (goal_edge_rule == "interpolated")
        # covariance classes and interpolants (cached: only the map changes)
        self.classes = _CovarianceClasses(covariance_tolerance)
        self.node_class, node_err = self.classes.assign(node_covariances)
        steps = np.where(self.charged, edge_steps, 0)
        self.store, interp_err = build_interpolants(
            node_means, node_covariances, self.node_class, src, dst, steps, self.classes
        )
        self.snap_error = max(node_err, interp_err)
        self.fields = _ClassFields(self.classes, self.store.n_classes)
        # map-dependent state (obstacle-free until update)
        n_nodes, n_edges = node_means.shape[0], src.shape[0]
        self.node_obstacle_mass = np.zeros(n_nodes)
        self.node_occupied = np.zeros(n_nodes, dtype=bool)
        self.edge_obstacle = np.zeros(n_edges)
        self.edge_blocked = np.zeros(n_edges, dtype=bool)
        # exploration (adoc_cvx.planning.exploration): c * belief masses, off by default
        self.belief_weight = 0.0
        self.belief_node = np.zeros(n_nodes)
        self.belief_edge = np.zeros(n_edges)
        self.belief_fields: _ClassFields | None = None
        self.costs = self.assemble(np.arange(n_edges))

    @property
    def map(self) -> OccupancyGrid | None:
        """The map the current costs were computed from (None: obstacle-free)."""
        return self.fields.map

    def replace_map(self, grid: OccupancyGrid) -> None:
        """Take ``grid``, equal in every cell to the current map: nothing to recompute."""
        self.fields.map = grid

    def transport_term(self, w2_squared: np.ndarray) -> np.ndarray:
        r"""The transport part of a cost: :math:`W_2^2` (the paper's (42)) or, under
        ``path_cost="w2"``, the length :math:`W_2 + \epsilon W_2^2`."""
        w2sq = np.asarray(w2_squared, dtype=float)
        if self.path_cost == "w2":
            return np.sqrt(w2sq) + self.tie_break * w2sq
        return w2sq.copy()

    def assemble(self, edges: np.ndarray) -> np.ndarray:
        """Cost of the given edges from the cached masses (modified (42))."""
        obstacle = self.node_obstacle_mass[self.dst[edges]] + self.edge_obstacle[edges]
        if self.belief_fields is not None:
            obstacle = obstacle + self.belief_weight * self.belief_edge[edges]
        cost = self.transport_term(self.edge_w2_squared[edges]) + np.where(
            self.charged[edges], self.obstacle_weight * obstacle, 0.0
        )
        if self.block_occupied_paths:
            cost = np.where(self.edge_blocked[edges] & self.charged[edges], np.inf, cost)
        return cost

    def update(self, grid: OccupancyGrid, region: Box | None) -> tuple[int, int, np.ndarray]:
        """Bring the costs up to ``grid``, changed inside ``region`` (None: anywhere).

        Returns
        -------
        n_interpolants, n_nodes : int
            Interpolant (distinct points) and node masses recomputed.
        changed : ndarray of int
            Edges whose cost changed (``costs`` holds their new values).
        """
        self.fields.change_map(grid, region)
        n_interp, touched = self._refresh_interpolants(grid, region)
        if region is None:
            nodes = np.arange(self.node_means.shape[0])
        else:
            nodes = self._nodes_near(region, grid.resolution)
        self.node_obstacle_mass[nodes] = self.fields.masses(
            self.node_means[nodes], self.node_class[nodes]
        )
        self.node_occupied[nodes] = grid.is_occupied(self.node_means[nodes])
        if region is None:
            edges = np.arange(self.src.shape[0])
        else:
            node_hit = np.zeros(self.node_means.shape[0], dtype=bool)
            node_hit[nodes] = True
            touched |= node_hit[self.src] | node_hit[self.dst]
            edges = np.flatnonzero(touched)
        self._reduce_edges(edges)
        new_cost = self.assemble(edges)
        old_cost = self.costs[edges]
        differs = new_cost != old_cost  # inf == inf: a still-blocked edge is unchanged
        changed = edges[differs]
        self.costs[changed] = new_cost[differs]
        return n_interp, int(nodes.size), changed

    def _refresh_interpolants(
        self, grid: OccupancyGrid, region: Box | None
    ) -> tuple[int, np.ndarray]:
        """Recompute masses and occupancy of the interpolants a change in ``region`` (None:
        anywhere) may alter, class by class; returns (count, touched-edge mask)."""
        touched = np.zeros(self.src.shape[0], dtype=bool)
        std = self.classes.std_max
        store = self.store
        res = grid.resolution
        n_done = 0
        for c in range(store.n_classes):  # a handful of classes; rows are vectorised
            reach = 0.0 if region is None else self.support_sigmas * std[c] + _PAD_CELLS * res
            found = store.select(c, region, reach, res)
            if found is None:
                continue
            idx, pts, recheck = found
            store.mass[idx] = self.fields.field(c).mass(pts)
            store.occupied[idx[recheck]] = grid.is_occupied(pts[recheck])
            touched[store.edges_of(idx)] = True
            n_done += idx.size
        return n_done, touched

    def _nodes_near(self, region: Box, res: float) -> np.ndarray:
        """Nodes whose obstacle mass a change inside ``region`` may alter."""
        reach = self.support_sigmas * self.classes.std_max[self.node_class] + _PAD_CELLS * res
        return np.flatnonzero(_within(self.node_means, region, reach))

    def _reduce_edges(self, edges: np.ndarray) -> None:
        """Per-edge sums of interpolant masses and blocked flags for the given edges."""
        counts, index = self.store.edge_index(edges)
        sums = np.zeros(edges.shape[0])
        nonempty = counts > 0
        if index.size:
            seg_starts = (np.cumsum(counts) - counts)[nonempty]
            sums[nonempty] = np.add.reduceat(self.store.mass[index], seg_starts)
        self.edge_obstacle[edges] = sums
        self.edge_blocked[edges] = _blocked(
            self.node_occupied[self.src[edges]],
            self.store.occupied[index],
            counts,
            self.node_occupied[self.dst[edges]],
        )

    def obstacle_masses(
        self, mu: np.ndarray, cov: np.ndarray, obstacle_map: OccupancyGrid | None
    ) -> np.ndarray:
        """<g, m> with covariances snapped to the classes (see ``Roadmap.obstacle_masses``)."""
        if obstacle_map is None or obstacle_map is self.map:
            if self.map is None:
                return np.zeros(mu.shape[0])
            classes, _ = self.classes.assign(cov)
            return self.fields.masses(mu, classes)
        if mu.shape[0] == 0:
            return np.zeros(0)
        classes, _ = self.classes.assign(cov)
        return obstacle_mass(obstacle_map, mu, self.classes.representatives[classes])

    def obstacle_mass_change(
        self,
        mu: np.ndarray,
        cov: np.ndarray,
        old_map: OccupancyGrid,
        new_map: OccupancyGrid,
        bbox: Box,
    ) -> np.ndarray:
        """<g, new - old> with covariances snapped to the classes (see
        ``Roadmap.obstacle_mass_change``)."""
        if mu.shape[0] == 0:
            return np.zeros(0)
        classes, _ = self.classes.assign(cov)
        return obstacle_mass_change(
            old_map, new_map, mu, self.classes.representatives[classes], bbox
        )

    def fresh_costs(
        self, mu: np.ndarray, cov: np.ndarray, targets: np.ndarray, w2sq: np.ndarray
    ) -> np.ndarray:
        """Edge-rule costs of pairs (Gaussian p -> node targets[p])."""
        charged = ~self.node_is_goal[targets] | (self.goal_edge_rule == "interpolated")
        steps = np.where(charged, _steps(w2sq, self.step_length), 0)
        cost = self.transport_term(w2sq)
        grid = self.map
        if grid is None or not charged.any():
            return cost
        tgt_cov = self.node_covariances[targets]
        owner, means, covs, cov_index = _interpolants(
            mu, cov, self.node_means[targets], tgt_cov, steps, np.ones(steps.shape[0], dtype=bool)
        )
        classes, _ = self.classes.assign(covs)
        interp_class = np.zeros(owner.shape[0], dtype=np.intp)
        interp_class[cov_index] = classes
        mass = self.fields.masses(means, interp_class)
        node_mass = self.node_obstacle_mass[targets]
        if self.belief_fields is not None:  # exploration: the belief term, same interpolants
            mass = mass + self.belief_weight * self.belief_fields.masses(means, interp_class)
            node_mass = node_mass + self.belief_weight * self.belief_node[targets]
        obstacle = np.bincount(owner, weights=mass, minlength=steps.shape[0])
        cost = cost + np.where(charged, self.obstacle_weight * (node_mass + obstacle), 0.0)
        if self.block_occupied_paths:
            counts = np.clip(steps - 1, 0, None)
            blocked = _blocked(
                grid.is_occupied(mu),
                grid.is_occupied(means),
                counts,
                self.node_occupied[targets],
            )
            cost = np.where(blocked & charged, np.inf, cost)
        return cost
