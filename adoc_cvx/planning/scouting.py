r"""Scouts: a few robots look at the believed obstacles that the route goes around.

An obstacle of :math:`m_k` known only from the prior (a *belief*,
:meth:`adoc_cvx.mapping.Mapper.belief_only_mask`) may be wrong. The plan trusts it: a route
that goes around a believed wall never comes within sensor range of a gap the prior hides,
so the swarm never learns of it. A swarm is many sensors, so the cheap way to learn is to send
a few of them. For each component :math:`c` of the target PDF and each goal component
:math:`j`, compare the shortest grid path from :math:`\mu_c` to :math:`\mu_j` on
:math:`m_k` (:math:`d_b`, the belief) with the one on the *optimistic* map
:math:`m_k \setminus B` (:math:`d_o`, every belief-only cell passable; one Dijkstra per goal
on each map). When :math:`d_b - d_o` exceeds two grid cells, a hidden gap on the optimistic
path would shorten that route; the scout point is the last free cell of :math:`m_k` on the
optimistic path before its first belief-only cell. A component of weight
:math:`\max(f\,w_c\,w_j, 1/N)` (``fraction`` :math:`f`) at the point is added, its weight taken
from the component nearest to the point (:func:`with_scouts`), and flagged as a scout: the
tracking law serves it first, by its nearest robots. Like a frontier target (Yamauchi
1997), a point is kept until its belief cell is sensed (or the point itself becomes
occupied), and a new point within the sensor radius of a kept one adds nothing. What the
scouts sense either opens the gap (the map change lowers the cost to go and the planner
replans through it) or makes the wall sensed, which moves the optimistic path on, and the
next point with it, until :math:`d_o = d_b`; the scouts then rejoin the plan. A goal that
:math:`m_k` cuts off while the optimistic map does not (:math:`d_b = \infty`, :math:`d_o`
finite) gets one scout too, from the component nearest to it on the optimistic map: the
exploration (:mod:`adoc_cvx.planning.exploration`) prices the way through the beliefs, but
its plan can cross a sensed wall the robots cannot follow (the probe), so the scout goes
and looks at the first belief on the optimistic way, and sensing either opens it or
closes the enclosure that makes the goal unreachable.

The prior can be wrong the other way too: a passage it shows open may be closed. Given the
cells sensed at least once (``observed``, :attr:`adoc_cvx.mapping.MapUpdate.observed`), a
third Dijkstra per goal runs on the *pessimistic* map: :math:`m_k` with every unsensed free
cell within a sensor radius of one of its obstacles blocked (the narrow passages nobody
has looked at closed; a passage narrower than two sensor radii is one that a scout standing
in it sees across). When it lengthens the route of a pair by more than two cells
(:math:`d_p - d_b`), a *passage* point goes to the first cell of the route on :math:`m_k`
that the pessimistic map blocks, kept until that cell is sensed or occupied. The points
walk ahead along the route as its cells are sensed, so the scouts see each narrow passage
before the swarm commits to it. The pessimistic Dijkstra of a goal runs only when some
component's shortest path on :math:`m_k` to it enters a cell the pessimistic map blocks
(or cuts a blocked corner): otherwise that path is one of the pessimistic graph too and
:math:`d_p = d_b` exactly (:meth:`_Fields.route_hits`). It stops past the largest
:math:`d_b` of those components plus two cells, since only :math:`d_p - d_b > 2` cells is
asked. When the pessimistic map has only opened cells since a goal's row was searched,
the row is kept wherever every edge that got cheaper starts beyond that bound (then no path
within it changed: :meth:`_Fields._still_exact`). The coarse maps are kept while
:math:`m_k` and the belief grid are the same objects (each step senses more, but :math:`m_k`
rarely changes), and so are the cells near
:math:`m_k`'s obstacles that the pessimistic map closes where unsensed.

Decisions (docs/decisions.md, "planning"):

* scouts look at the believed obstacles the route goes around
* scouts also look at the narrow passages of the route nobody has sensed
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.sparse import csgraph

from adoc_cvx.ot import GMM
from adoc_cvx.planning.grid_paths import GridGraphs, coarse_occupancy, flat_cells
from adoc_cvx.world import OccupancyGrid

__all__ = ["ScoutPlan", "scout_points", "with_scouts"]

#: covariance (km^2) of a scout component: the scouts gather within about 0.1 km of the point
SCOUT_COVARIANCE = 0.01
#: the scouts' weights together never exceed this share of the swarm (the largest
#: ``scout_fraction``; with a handful of robots one robot per point would take them all)
MAX_SCOUT_SHARE = 0.25


class ScoutPlan:
    """Scout points of the components of a PDF (:func:`scout_points`), cached on the maps.

    Parameters
    ----------
    goal : GMM
        :math:`\\varphi_f` (its means are the Dijkstras' sources, its weights share the
        scouts among the goals).
    resolution : float
        Coarse grid cell (km) of the shortest paths.
    fraction : float
        :math:`f`: the share of a component's weight (times the goal's) sent to the scout
        point of the pair.
    sensor_radius : float
        A new point within this distance (km) of a kept one adds nothing.
    """

    def __init__(
        self, goal: GMM, *, resolution: float, fraction: float, sensor_radius: float
    ) -> None:
        self.goal_means = goal.means
        self.goal_weights = goal.weights
        self.sensor_radius = float(sensor_radius)
        self.resolution = float(resolution)
        self.fraction = float(fraction)
        self._key: tuple | None = None
        self._fields: _Fields | None = None
        self.n_field_updates = 0  # Dijkstra sets computed (their coarse map changed)
        #: the scout points being visited, (S, 2), their belief cells (S,) and weights (S,)
        self.points = np.zeros((0, 2))
        self._cells = np.zeros(0, dtype=np.intp)
        self._weights = np.zeros(0)
        self._pinch = np.zeros(0, dtype=bool)  # a point at a narrow unsensed passage
        self._no_belief: OccupancyGrid | None = None

    def augment(
        self,
        pdf: GMM,
        obstacle_map: OccupancyGrid,
        belief_only: OccupancyGrid | None,
        n: int,
        *,
        observed: OccupancyGrid | None = None,
    ) -> GMM:
        """``pdf`` with the scout components (``pdf`` itself when none); ``observed`` (the
        cells sensed at least once) adds the scouts of the narrow passages."""
        has_belief = belief_only is not None and belief_only.occupied.any()
        if self.fraction <= 0 or not (has_belief or observed is not None):
            self._keep(np.zeros(self.points.shape[0], dtype=bool))
            return pdf
        if belief_only is None:  # one empty grid kept, so the fields' cache key holds
            empty = self._no_belief
            if empty is None or empty.shape != obstacle_map.shape:
                empty = OccupancyGrid(
                    np.zeros_like(obstacle_map.occupied),
                    obstacle_map.resolution,
                    obstacle_map.origin,
                )
                self._no_belief = empty
            belief_only = empty
        key = (obstacle_map, belief_only, observed)
        if self._key is None or any(a is not b for a, b in zip(self._key, key, strict=True)):
            self._fields = _Fields.refreshed(
                self._fields,
                obstacle_map,
                belief_only,
                observed,
                self.goal_means,
                self.resolution,
                pinch_radius=self.sensor_radius,
            )
            self.n_field_updates = self._fields.n_updates
            self._key = key
        f = self._fields
        live = pdf.weights > 0
        means, weights = pdf.means[live], pdf.weights[live]
        self._keep(f.still_open(self.points, self._cells, self._pinch))
        points, cells, source, pinch = f.scout_points(means)
        self.n_field_updates = f.n_updates
        for i in range(points.shape[0]):  # a handful of components
            # a scout at a point senses its disk: a new point within it adds nothing
            near = np.linalg.norm(self.points - points[i], axis=1) <= self.sensor_radius
            if near.any():
                continue
            mean, goal = source[i]
            share = self.fraction * weights[mean] * self.goal_weights[goal]
            take = max(share, 1.0 / n)
            self.points = np.concatenate([self.points, points[i : i + 1]])
            self._cells = np.concatenate([self._cells, cells[i : i + 1]])
            self._weights = np.concatenate([self._weights, [take]])
            self._pinch = np.concatenate([self._pinch, pinch[i : i + 1]])
        if self.points.shape[0] == 0:
            return pdf
        return with_scouts(pdf, self.points, self._weights)

    def _keep(self, keep: np.ndarray) -> None:
        """Keep the scout points (and their cells, weights and kinds) where ``keep``."""
        self.points, self._cells, self._weights, self._pinch = (
            self.points[keep],
            self._cells[keep],
            self._weights[keep],
            self._pinch[keep],
        )


class _Fields:
    """Dijkstras from each goal cell on the coarse grid of m_k, of the optimistic map and of
    the pessimistic map."""

    def __init__(
        self, cell: float, origin: tuple[float, float], shape: tuple[int, int], goals: np.ndarray
    ) -> None:
        self.shape, self.cell, self.origin = shape, cell, origin
        self.goal_cells = self.cells(goals)
        size = shape[0] * shape[1]
        empty = np.full(size, -1, dtype=np.int8)  # equals no coarse map
        self.believed = self.optimistic = self.pessimistic = self.belief = empty
        self.observed = np.ones(size, dtype=bool)
        #: (L, cells) distances to each goal on m_k, on the optimistic and on the pessimistic
        #: map, and the predecessors leading each cell's shortest path toward the goal on m_k
        #: (``pred_believed``) and on the optimistic map (``pred``)
        self.d_believed = self.d_optimistic = np.zeros((0, size))
        self.pred = self.pred_believed = np.zeros((0, size), dtype=np.int32)
        #: ``d_optimistic`` is of an earlier optimistic map that blocked a subset of the
        #: current one's cells: a lower bound, made exact when a saving needs it
        self._optimistic_stale = False
        #: rows of distances to a goal on the pessimistic map, computed on demand
        #: (:meth:`pessimistic_distance`) and dropped when that map or m_k changes
        self._pessimistic_rows: dict[int, tuple[float, np.ndarray, np.ndarray | None]] = {}
        #: rows of distances on earlier pessimistic maps of this m_k that blocked every cell
        #: the current one blocks: upper bounds of the current distances where finite, as
        #: (limit, row, the graph's weights it was searched on; None: ``d_believed``'s)
        self._pessimistic_bounds: dict[int, tuple[float, np.ndarray, np.ndarray | None]] = {}
        self._route_hits: np.ndarray | None = None
        #: (pred_believed, its :class:`_AncestorTables`), kept while m_k is the same
        self._trees: tuple[np.ndarray, _AncestorTables] | None = None
        #: the (obstacle map, belief grid, resolution) the coarse maps were made of, and the
        #: (radius, cells near an obstacle of m_k) of the pessimistic map
        self._maps: tuple | None = None
        self._near: tuple[float, np.ndarray] | None = None
        self.n_updates = 0  # Dijkstra sets computed
        self.graphs = GridGraphs(shape, cell)

    # long: one refresh per coarse map, each a short comparison and a Dijkstra set
    @classmethod
    def refreshed(
        cls,
        fields: _Fields | None,
        obstacle_map: OccupancyGrid,
        belief_only: OccupancyGrid,
        observed: OccupancyGrid | None,
        goals: np.ndarray,
        resolution: float,
        *,
        pinch_radius: float,
    ) -> _Fields:
        """``fields`` (new ones if None or of another shape) on this step's coarse maps;
        each Dijkstra only when its own coarse map changed (fine sensing changes every
        step, the coarse maps rarely). Without ``observed`` there is no pessimistic map."""
        f = fields
        maps = (obstacle_map, belief_only, resolution)
        if (
            f is not None
            and f._maps is not None
            and all(a is b for a, b in zip(f._maps, maps, strict=True))
        ):
            believed = f.believed.reshape(f.shape)  # the same grids: the same coarse maps
        else:
            believed, optimistic, belief, cell = _coarse_maps(obstacle_map, belief_only, resolution)
            if f is None or f.shape != believed.shape:
                f = cls(cell, obstacle_map.origin, believed.shape, goals)
            f._maps = maps
            f.belief = belief.ravel()
            if not np.array_equal(f.believed, believed.ravel()):
                f.believed = believed.ravel()
                f.d_believed, f.pred_believed = _distances(f.graphs, believed, f.goal_cells)
                f.n_updates += 1
                f._pessimistic_rows, f._route_hits, f._near = {}, None, None
                f._pessimistic_bounds = {}
            if not np.array_equal(f.optimistic, optimistic.ravel()):
                # closed cells only (a belief sensed occupied): the distances can only grow,
                # so the last ones bound them from below until a saving needs them exact
                closed = f.optimistic.dtype == bool and not np.any(
                    f.optimistic > optimistic.ravel()
                )
                f.optimistic = optimistic.ravel()
                f._optimistic_stale = closed and f.d_optimistic.shape[0] == f.goal_cells.size
                if not f._optimistic_stale:
                    f._optimistic_distances()
        if observed is None:
            f.observed = np.ones(believed.size, dtype=bool)
            pessimistic = believed
        else:
            seen, _ = coarse_occupancy(observed, resolution)  # a cell with a sensed part
            radius = pinch_radius / f.cell
            if f._near is None or f._near[0] != radius:  # m_k's obstacles rarely change
                f._near = (radius, _near_obstacles(believed, radius))
            pessimistic = _pessimistic_map(believed, seen, radius, near=f._near[1])
            pessimistic.flat[f.goal_cells] = False
            f.observed = seen.ravel()
        if not np.array_equal(f.pessimistic, pessimistic.ravel()):
            opened = f.pessimistic.dtype == bool and not np.any(pessimistic.ravel() > f.pessimistic)
            f.pessimistic = pessimistic.ravel()
            if opened:  # only cells opened (more sensed): the distances can only shrink
                f._pessimistic_bounds.update(f._pessimistic_rows)
            else:
                f._pessimistic_bounds = {}
            f._pessimistic_rows, f._route_hits = {}, None
        return f

    def pessimistic_distance(self, goal: int, *, within: float = np.inf) -> np.ndarray:
        """Distances to goal ``goal`` on the pessimistic map, shape (cells,), exact up to
        ``within`` km and either exact or +inf beyond (the Dijkstra stops there): one
        Dijkstra after that map (or m_k) changed, unless the row is still exact
        (:meth:`_still_exact`), or for a larger ``within``."""
        limit, row, _ = self._pessimistic_rows.get(goal, (-1.0, None, None))
        if row is None or limit < within:
            weights = None
            if np.array_equal(self.pessimistic, self.believed):
                limit, row = np.inf, self.d_believed[goal]
            else:
                blocked = self.pessimistic.reshape(self.shape)
                weights = self.graphs.graph(blocked).data
                row, limit = self._still_exact(goal, weights, within), within
                if row is None:  # a cell of margin: no cell within ``within`` meets the cut-off
                    limit = within + self.cell
                    sources = self.goal_cells[goal : goal + 1]
                    row = _distances(self.graphs, blocked, sources, limit=limit)[0][0]
                    self.n_updates += 1
            self._pessimistic_rows[goal] = (limit, row, weights)
        return row

    def _still_exact(self, goal: int, weights: np.ndarray, within: float) -> np.ndarray | None:
        """Goal ``goal``'s row of an earlier pessimistic map of this m_k (only cheaper edges
        since), +inf beyond ``within``, if still exact within it on ``weights``; else None.
        A path that uses a cheaper edge u -> v first reaches u along unchanged edges, at
        least the old d(u): when every old d(u) + w(u, v) exceeds ``within``, no distance
        within it changed (floating-point addition is monotone)."""
        limit, row, old = self._pessimistic_bounds.get(goal, (-1.0, None, None))
        if row is None or old is None or limit < within or np.any(weights > old):
            return None
        cheaper = np.flatnonzero(weights < old)
        entered = row[self.graphs.edge_starts[cheaper]] + weights[cheaper]
        if cheaper.size and np.min(entered) <= within:
            return None
        return np.where(row <= within, row, np.inf)

    def route_hits(self) -> np.ndarray:
        """Whether the shortest path on m_k from each cell toward each goal
        (``pred_believed``) enters a cell the pessimistic map blocks or cuts one of its
        corners, shape (L, cells). Where it does not, that path is a path of the
        pessimistic graph too, so d_p = d_b there and no Dijkstra on the pessimistic map is
        needed (pointer doubling up the predecessor trees, whose ancestor tables are kept
        while m_k is the same: :func:`_route_hits`)."""
        if self._route_hits is None:
            if self._trees is None or self._trees[0] is not self.pred_believed:
                self._trees = (self.pred_believed, _AncestorTables(self.pred_believed, self.shape))
            self._route_hits = _route_hits(
                self.pred_believed, self.pessimistic, self.shape, self._trees[1]
            )
        return self._route_hits

    def cells(self, points: np.ndarray) -> np.ndarray:
        return flat_cells(points, self.origin, self.cell, self.shape)

    def still_open(self, points: np.ndarray, cells: np.ndarray, pinch: np.ndarray) -> np.ndarray:
        """Whether each scout point is still to be visited (a frontier target stays until it
        is reached or invalid): a belief point while its belief cell is belief-only and the
        point free on m_k, a passage point while its cell is free on m_k and unsensed."""
        if points.shape[0] == 0:
            return np.zeros(0, dtype=bool)
        belief = self.believed[cells] & self.belief[cells] & ~self.believed[self.cells(points)]
        passage = ~self.believed[cells] & ~self.observed[cells]
        return np.where(pinch, passage, belief)

    def _optimistic_distances(self) -> None:
        """The Dijkstras of the optimistic map (``d_optimistic``, ``pred``), exact."""
        self.d_optimistic, self.pred = _distances(
            self.graphs, self.optimistic.reshape(self.shape), self.goal_cells
        )
        self.n_updates += 1
        self._optimistic_stale = False

    def _saving(self, d_b: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """``d_b - d_o`` at ``cells`` where the optimistic map reaches them, else 0 (inf:
        cut off on m_k only), shape (L, C); an upper bound while ``d_optimistic`` is a
        stale lower bound (:meth:`refreshed`), where no bound over two cells means no
        exact saving over two cells either."""
        d_o = self.d_optimistic[:, cells]
        reachable = np.isfinite(d_o)
        return np.where(reachable, d_b - np.where(reachable, d_o, 0.0), 0.0)

    def scout_points(
        self, means: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Scout points (S, 2), the cell each looks at (S,), the (mean, goal) pair each
        serves, shape (S, 2), and whether it is a passage point (S,)."""
        cells = self.cells(means)
        d_b = self.d_believed[:, cells]  # (L, C)
        finite = np.isfinite(d_b)
        saving = self._saving(d_b, cells)
        if self._optimistic_stale and np.any(saving > 2 * self.cell):
            self._optimistic_distances()  # a bound admits a scout: the exact distances
            saving = self._saving(d_b, cells)
        d_o = self.d_optimistic[:, cells]
        # of the pairs m_k cuts off, one per goal: the component nearest to it
        cut = np.isinf(saving)
        nearest = np.argmin(np.where(cut, d_o, np.inf), axis=1)
        saving[cut & (np.arange(cells.size)[None, :] != nearest[:, None])] = 0.0
        # a route that a closed narrow passage would lengthen (inf: cut off); only a
        # route through a pessimistic cell can be; the risk is compared with two cells only,
        # so d_p is needed only up to the largest d_b + two cells (beyond, risk > two cells)
        risk = np.zeros_like(d_b)
        if finite.any():
            exposed = finite & self.route_hits()[:, cells]
            for goal in np.flatnonzero(exposed.any(axis=1)):  # a goal or two
                base = np.where(finite[goal], d_b[goal], 0)
                bound = self._pessimistic_bounds.get(int(goal), (None, None, None))[1]
                if bound is not None and goal not in self._pessimistic_rows:
                    # an earlier pessimistic map of m_k blocked more: its distances bound
                    # d_p from above, and where no bound exceeds two cells neither does d_p
                    at_most = np.where(exposed[goal], bound[cells] - base, 0)
                    if not np.any(at_most > 2 * self.cell):
                        risk[goal] = at_most
                        continue
                within = float(d_b[goal][exposed[goal]].max()) + 2 * self.cell
                d_p = self.pessimistic_distance(int(goal), within=within)[cells]
                risk[goal] = np.where(exposed[goal], d_p - base, 0)
        points, found, pairs, kinds = [], [], [], []
        for goal, i in np.argwhere(saving > 2 * self.cell):  # a handful of pairs
            cell, last = int(cells[i]), -1
            pred = self.pred[goal]
            while cell >= 0 and not self.believed[cell]:  # the path, toward the goal
                last, cell = cell, int(pred[cell])
            if cell < 0 or last < 0:
                continue
            points.append(last)
            found.append(cell)
            pairs.append((i, goal))
            kinds.append(False)
        for goal, i in np.argwhere(risk > 2 * self.cell):  # a handful of pairs
            cell = int(cells[i])
            pred = self.pred_believed[goal]
            while cell >= 0 and not self.pessimistic[cell]:  # the path on m_k, toward the goal
                cell = int(pred[cell])
            if cell < 0:
                continue
            points.append(cell)
            found.append(cell)
            pairs.append((i, goal))
            kinds.append(True)
        r, c = np.divmod(np.asarray(points, dtype=np.intp), self.shape[1])
        centres = np.column_stack([c + 0.5, r + 0.5]) * self.cell + self.origin
        return (
            centres.reshape(-1, 2),
            np.asarray(found, dtype=np.intp),
            np.asarray(pairs, dtype=np.intp).reshape(-1, 2),
            np.asarray(kinds, dtype=bool),
        )


def _route_hits(
    pred: np.ndarray,
    blocked: np.ndarray,
    shape: tuple[int, int],
    tree: _AncestorTables | None = None,
) -> np.ndarray:
    """For each goal row of ``pred`` (predecessors toward the goal, < 0 at the goal and
    where unreachable) and each cell, whether its path enters a ``blocked`` cell (flat) or
    makes a diagonal move past a blocked corner, shape (L, cells).

    A cell's own step is hit when the cell is blocked or the move to its predecessor cuts a
    blocked corner; its path is hit when the step of the cell or of one of its ancestors is.
    By pointer doubling (``tree``, the :class:`_AncestorTables` of ``pred``, made here if not
    given): after pass k each cell holds whether one of the first 2^(k+1) steps of its path
    is hit, and the last pass covers every path to its root.
    """
    tree = _AncestorTables(pred, shape) if tree is None else tree
    hits = np.tile(blocked, pred.shape[0])
    hits[tree.diagonal] |= blocked[tree.corner_a] | blocked[tree.corner_b]
    if not hits.any():
        return hits.reshape(pred.shape)
    for ancestor in tree.jumps:
        hits |= hits[ancestor]
    return hits.reshape(pred.shape)


class _AncestorTables:
    """What :func:`_route_hits` needs of ``pred`` (shape (L, cells)), in flat (L * cells)
    indices: ``jumps[k]``, the 2^k-th ancestor of every cell (a root is its own parent; the
    last table takes every cell to its root), and the cells whose step to their parent is
    diagonal (``diagonal``) with the two cells of the corner it passes (``corner_a`` on
    the cell's row, ``corner_b`` on its parent's, as cells of the map)."""

    def __init__(self, pred: np.ndarray, shape: tuple[int, int]) -> None:
        n_goals, n = pred.shape
        cx = shape[1]
        cell = np.arange(n)
        parent = np.where(pred >= 0, pred, cell).astype(np.intp)
        r, c = np.divmod(cell, cx)
        pr, pc = np.divmod(parent, cx)
        diagonal = np.flatnonzero((r != pr) & (c != pc))  # flat (goal, cell); roots never
        at = diagonal % n
        self.diagonal = diagonal
        self.corner_a = r[at] * cx + pc.ravel()[diagonal]
        self.corner_b = pr.ravel()[diagonal] * cx + c[at]
        step = parent + (np.arange(n_goals) * n)[:, None]
        self.jumps = [step.ravel()]
        while True:
            further = self.jumps[-1][self.jumps[-1]]
            if np.array_equal(further, self.jumps[-1]):
                break
            self.jumps.append(further)


def _pessimistic_map(
    believed: np.ndarray,
    seen: np.ndarray,
    radius_cells: float,
    *,
    near: np.ndarray | None = None,
) -> np.ndarray:
    """m_k with every unsensed free cell within ``radius_cells`` of one of its obstacles
    blocked: the narrow passages nobody has looked at closed (``near``: those cells,
    :func:`_near_obstacles`, if already known)."""
    if near is None:
        near = _near_obstacles(believed, radius_cells)
    return believed | (near & ~seen)


def _near_obstacles(believed: np.ndarray, radius_cells: float) -> np.ndarray:
    """The cells within ``radius_cells`` (centre to centre) of a blocked cell of
    ``believed``, the blocked ones included; ``believed`` itself below one cell."""
    reach = int(np.floor(radius_cells))
    if reach < 1 or not believed.any():
        return believed.copy()
    y, x = np.mgrid[-reach : reach + 1, -reach : reach + 1]
    disk = x * x + y * y <= radius_cells * radius_cells
    return ndimage.binary_dilation(believed, structure=disk)


def _coarse_maps(
    obstacle_map: OccupancyGrid, belief_only: OccupancyGrid, resolution: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """m_k, the optimistic map m_k minus the belief-only cells, and the belief-only cells on
    the coarse grid (a coarse cell is blocked when a map cell inside is), and its cell."""
    believed, cell = coarse_occupancy(obstacle_map, resolution)
    sensed = OccupancyGrid(
        obstacle_map.occupied & ~belief_only.occupied, obstacle_map.resolution, obstacle_map.origin
    )
    optimistic, _ = coarse_occupancy(sensed, resolution)
    belief, _ = coarse_occupancy(belief_only, resolution)
    return believed, optimistic, belief, cell


def _distances(
    graphs: GridGraphs, blocked: np.ndarray, sources: np.ndarray, *, limit: float = np.inf
):
    """(len(sources), cells) distances and predecessors; a blocked source reaches nothing;
    cells farther than ``limit`` km may be left at +inf."""
    graph = graphs.graph(blocked)
    dist, pred = csgraph.dijkstra(
        graph, directed=True, indices=sources, return_predecessors=True, limit=limit
    )
    dead = blocked.ravel()[sources]
    dist[dead], pred[dead] = np.inf, -9999
    return dist, pred


def scout_points(
    means: np.ndarray,
    obstacle_map: OccupancyGrid,
    belief_only: OccupancyGrid,
    goal_means: np.ndarray,
    *,
    resolution: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scout points of ``means`` (module notes).

    Returns
    -------
    points : ndarray, shape (S, 2)
    cells : ndarray of int, shape (S,)
        The coarse belief cell each point looks at.
    pairs : ndarray of int, shape (S, 2)
        The row of ``means`` and the goal component each point serves.
    """
    fields = _Fields.refreshed(
        None, obstacle_map, belief_only, None, goal_means, resolution, pinch_radius=0.0
    )
    means = np.asarray(means, dtype=float).reshape(-1, 2)
    points, cells, pairs, _ = fields.scout_points(means)
    return points, cells, pairs


def with_scouts(pdf: GMM, points: np.ndarray, weights: np.ndarray) -> GMM:
    """``pdf`` with a component of weight ``weights[s]`` at each scout point, the mass kept.

    Each scout's weight is taken from the component (of positive weight) whose mean is
    nearest to its point: its robots are the nearest, and the tracking law's
    capacity-constrained assignment fills each component's capacity, so the component that
    gives up the weight is the one whose robot goes (decision "the transport law serves
    the scouts first, by their nearest robots"). Where that would take more than half of a
    component, its scouts' weight is taken from every component in proportion. Weights
    summing to more than :data:`MAX_SCOUT_SHARE` are scaled down to it.
    """
    w = np.asarray(pdf.weights, dtype=float)
    weights = np.asarray(weights, dtype=float)
    total = float(weights.sum())
    if total > MAX_SCOUT_SHARE:
        weights = weights * (MAX_SCOUT_SHARE / total)
    d2 = ((points[:, None, :] - pdf.means[None, :, :]) ** 2).sum(-1)  # (S, C)
    d2[:, w <= 0] = np.inf
    take = np.bincount(np.argmin(d2, axis=1), weights=weights, minlength=w.size)
    spare = take <= 0.5 * w
    kept = np.where(spare, w - take, w)
    rest = float(take[~spare].sum())  # from every component in proportion
    kept = kept * (1.0 - rest / float(kept.sum()))
    cov = np.broadcast_to(SCOUT_COVARIANCE * np.eye(2), (points.shape[0], 2, 2))
    return GMM(
        np.concatenate([kept, weights]),
        np.concatenate([pdf.means, points]),
        np.concatenate([pdf.covariances, cov]),
        normalize=True,
    )
