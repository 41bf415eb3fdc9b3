r"""Shortest-path distance fields on a coarse grid of the map, for the transport law
(:mod:`adoc_cvx.control.transport_law`): the geodesic costs of its assignment, the
straight-line test and the next cell of a robot's path around obstacles.

Decisions (docs/decisions.md, "control"):

* the transport law's distance fields are repaired after a map change
* a component's distance field may be a neighbouring cell's
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from adoc_cvx.control.params import _row_norms
from adoc_cvx.planning.grid_paths import GridGraphs, coarsen_cells, flat_cells, free_neighbours
from adoc_cvx.planning.interpolants import _segment_index
from adoc_cvx.world import OccupancyGrid

__all__ = ["GeodesicFields"]


class GeodesicFields:
    """Shortest-path distances on a coarse 8-connected grid of the map (soft clearance as in
    :class:`~adoc_cvx.planning.GridPathPlanner`), one Dijkstra per source cell, repaired
    (or searched again) when the coarse grid changes.

    The distance fields live as the rows of one table (``table``, shape (rows, cells)); a
    source cell's row is computed once per coarse grid (:meth:`rows`) and every lookup is a
    fancy index into the table, so a step copies no field. The graph is stored symmetric
    and searched as directed, which gives the same distances as an undirected search of
    the one-sided graph without transposing it at every call.

    :meth:`price` multiplies each cell's cost by ``1 + delay`` (delay pricing,
    :mod:`adoc_cvx.control.delays`): the edges are re-weighted on the coarse grid's
    unweighted graph (the weights :func:`~adoc_cvx.planning.grid_graph` gives with the
    product as node factor). The unweighted graphs of successive
    coarse grids come from one :class:`~adoc_cvx.planning.grid_paths.GridGraphs` (edges a
    grid leaves out kept at infinite length, a grid sensed a little more built from the last
    one), whose Dijkstras give the same distances as on ``grid_graph``.

    A row outlives one change of the graph. When the edge weights change (a new coarse grid,
    new delay prices) and no edge got cheaper, the rows asked for since the last change are
    kept, and repaired when asked for again (:meth:`_repair`) instead of searched again:
    only the cells whose shortest-path tree (kept with the row) runs through an edge that
    got dearer can change, and their distances come from one Dijkstra over those cells
    alone, entered from the cells around them at their kept distances. A repaired row
    equals a new search to the bit (the same sums, in the same order, along each shortest
    path; see the module's decisions). When an edge got cheaper every row is dropped, as
    are the rows nobody asked for since the last change (so the table holds about the rows
    of one grid).
    """

    def __init__(self, resolution: float, clearance: float, clearance_penalty: float = 4.0):
        self.resolution = resolution
        self.clearance = clearance
        self.clearance_penalty = clearance_penalty
        self._map: OccupancyGrid | None = None
        self._blocked: np.ndarray | None = None
        self._graph = None
        self._graphs: GridGraphs | None = None  # the coarse grids' graphs, built incrementally
        self._lengths = None  # the coarse grid's unweighted graph and its edges' end cells
        self._clearance_factor: np.ndarray | None = None
        self._delay: np.ndarray | None = None  # the priced delay of each cell, or None
        self._row_of: dict[int, int] = {}
        #: :meth:`reused_sources`' choices (source cell -> cell): dropped with the rows, and
        #: around each new row
        self._reused: dict[int, int] = {}
        self._buffer = np.zeros((0, 0))  # capacity doubles, so adding rows is amortised O(1)
        self._pred_buffer = np.zeros((0, 0), dtype=np.int32)  # each row's shortest-path tree
        # which rows are of the current weights; the others are of the previous weights, in
        # which the edges ``_dearer`` were cheaper and no edge was dearer
        self._current = np.zeros(0, dtype=bool)
        self._dearer = np.zeros(0, dtype=np.intp)
        self._fractions: dict[int, np.ndarray] = {}  # line_of_sight's samples, by their count
        self.n_dijkstra = 0
        self.n_repaired = 0

    @property
    def table(self) -> np.ndarray:
        """The distance fields, shape (rows, cells): the rows :meth:`rows` returned since
        the weights last changed are of the current graph (others may be of an earlier)."""
        return self._buffer[: len(self._row_of)]

    @property
    def n_cells(self) -> int:
        """Cells of the current coarse grid."""
        return int(self._blocked.size)

    def update(self, obstacle_map: OccupancyGrid) -> None:
        """Move to the coarse grid of ``obstacle_map`` (nothing when it is the same); a new
        coarse grid is a new version of the weights (the rows are repaired when asked for)."""
        if obstacle_map is self._map:
            return
        factor = max(1, int(round(self.resolution / obstacle_map.resolution)))
        blocked = coarsen_cells(obstacle_map.occupied, factor)
        self._map = obstacle_map
        self.res = factor * obstacle_map.resolution
        self.origin = obstacle_map.origin
        self._coarse = OccupancyGrid(blocked, self.res, self.origin)  # for line_of_sight
        if self._blocked is not None and np.array_equal(blocked, self._blocked):
            return
        # the soft clearance is read only when the coarse grid changes
        near = coarsen_cells(obstacle_map.closer_than(self.clearance), factor)
        self._clearance_factor = (1.0 + self.clearance_penalty * near).ravel()
        self._blocked = blocked
        self.shape = blocked.shape
        self._nearest = ndimage.distance_transform_edt(blocked, return_indices=True)[1]
        # km from each cell centre to the nearest blocked cell centre (inf without walls)
        self._wall_distance = (
            ndimage.distance_transform_edt(~blocked) * self.res
            if blocked.any()
            else np.full(blocked.shape, np.inf)
        )
        graphs = self._graphs
        if graphs is None or graphs.shape != blocked.shape or graphs.res != self.res:
            graphs = self._graphs = GridGraphs(blocked.shape, self.res)
            self._graph = None  # another edge structure: the rows cannot be repaired
        # grid_graph's edges, and those it leaves out at infinite length (no path takes them);
        # one edge structure for every grid of this shape
        lengths = graphs.graph(blocked)
        ends = np.repeat(np.arange(blocked.size), np.diff(lengths.indptr)), lengths.indices
        self._lengths = (lengths, ends)
        if self._delay is not None and self._delay.size != blocked.size:
            self._delay = None
        self._reweight()

    def price(self, delay: np.ndarray | None) -> bool:
        """Multiply each cell's cost by ``1 + delay`` (shape (cells,); None or all 0: plain
        costs), a new version of the weights when that changes the graph; returns whether
        it did."""
        if delay is not None and not delay.any():
            delay = None
        current = self._delay
        if (delay is None and current is None) or (
            delay is not None and current is not None and np.array_equal(delay, current)
        ):
            return False
        self._delay = None if delay is None else np.array(delay, dtype=float)
        self._reweight()
        return True

    def _reweight(self) -> None:
        """The graph of the current node factors (soft clearance times priced delay). The
        rows of the graph it replaces are kept (to be repaired) if they were asked for since
        the last change and no edge got cheaper; the others are dropped."""
        lengths, (start, end) = self._lengths
        factor = self._clearance_factor
        if self._delay is not None:
            factor = factor * (1.0 + self._delay)
        weights = lengths.data * (0.5 * (factor[start] + factor[end]))
        old = None if self._graph is None else self._graph.data
        self._graph = sparse.csr_matrix(
            (weights, lengths.indices, lengths.indptr), shape=lengths.shape
        )
        n = self._blocked.size
        repairable = (
            old is not None
            and old.shape == weights.shape
            and self._buffer.shape[1] == n
            and not np.any(weights < old)
        )
        sources = []
        if repairable:
            self._dearer = np.flatnonzero(weights > old)
            sources = [source for source, row in self._row_of.items() if self._current[row]]
        # the kept rows, moved to the front in the order of ``sources``
        order = np.array([self._row_of[source] for source in sources], dtype=np.intp)
        self._buffer = self._buffer[order] if order.size else np.zeros((0, n))
        self._pred_buffer = (
            self._pred_buffer[order] if order.size else np.zeros((0, n), dtype=np.int32)
        )
        self._current = np.zeros(order.size, dtype=bool)
        self._row_of = dict(zip(sources, range(order.size), strict=True))
        self._reused = {}

    def cells(self, points: np.ndarray) -> np.ndarray:
        return flat_cells(points, self.origin, self.res, self.shape)

    def nearest_free(self, cells: np.ndarray) -> np.ndarray:
        """Blocked cells replaced by the nearest free one (a goal next to a wall)."""
        blocked = self._blocked.ravel()[cells]
        if not blocked.any():
            return cells
        rows, cols = self._nearest
        out = cells.copy()
        out[blocked] = rows.ravel()[cells[blocked]] * self.shape[1] + cols.ravel()[cells[blocked]]
        return out

    def rows(self, sources: np.ndarray) -> np.ndarray:
        """The row of ``table`` holding each source cell's distance field on the current
        graph (repairing kept rows of the previous graph in one search, computing the
        others in one multi-source call), shape (len(sources),)."""
        unique = np.unique(sources).tolist()
        search = [source for source in unique if source not in self._row_of]
        held = [self._row_of[source] for source in unique if source in self._row_of]
        kept = [row for row in held if not self._current[row]]  # of the previous graph
        if kept:
            self._repair(np.array(kept, dtype=np.intp), self._dearer)
        if search:
            dist, pred = csgraph.dijkstra(
                self._graph, directed=True, indices=search, return_predecessors=True
            )
            self.n_dijkstra += len(search)
            start = self._add_rows(search)
            self._buffer[start : start + len(search)] = dist
            self._pred_buffer[start : start + len(search)] = pred
        lookup = np.array([self._row_of[source] for source in unique], dtype=np.intp)
        self._current[lookup] = True
        return lookup[np.searchsorted(unique, sources)]

    def reused_sources(self, sources: np.ndarray) -> np.ndarray:
        r"""Each source cell, or, when the table holds no row of it, a cell one move from it
        (an edge of the graph) whose row the table holds: the shortest such move, then the
        lowest cell; the source itself when there is none, shape (len(sources),).

        Such a neighbour's field differs from the source's by at most that move's cost at
        every cell (:math:`|d(a, x) - d(b, x)| \le w(a, b)`, the triangle inequality both
        ways on the symmetric graph; docs/decisions.md, "a component's distance field may be
        a neighbouring cell's").
        """
        sources = np.asarray(sources, dtype=np.intp)
        row_of, chosen = self._row_of, self._reused
        listed = sources.tolist()
        if all(source in row_of or source in chosen for source in listed):
            return np.array([chosen.get(source, source) for source in listed], dtype=np.intp)
        out = sources.copy()
        missing = [i for i, source in enumerate(listed) if source not in row_of]
        at = np.array(missing, dtype=np.intp)
        indptr = self._graph.indptr
        starts = indptr[sources[at]]
        counts = indptr[sources[at] + 1] - starts
        edge = _segment_index(starts, counts)  # the moves out of each, source by source
        owner = np.repeat(np.arange(at.size), counts)
        other = self._graph.indices[edge]
        weight = self._graph.data[edge]
        held = np.fromiter((cell in row_of for cell in other.tolist()), bool, other.size)
        usable = held & np.isfinite(weight)
        owner, other = owner[usable], other[usable]
        length = self._lengths[0].data[edge[usable]]
        best = np.lexsort((other, length, owner))  # per source: shortest, then lowest cell
        first = np.ones(best.size, dtype=bool)
        first[1:] = owner[best[1:]] != owner[best[:-1]]
        out[at[owner[best[first]]]] = other[best[first]]
        # kept until the rows are dropped or a row is added at the cell or beside it
        chosen.update(zip(sources[at].tolist(), out[at].tolist(), strict=True))
        return out

    def fields(self, sources: np.ndarray) -> np.ndarray:
        """Distances from each source cell to every cell, shape (len(sources), cells)."""
        rows = self.rows(sources)  # first: it may add rows to the table
        return self.table[rows]

    def _add_rows(self, sources: list[int]) -> int:
        """Room for the rows of new ``sources`` (capacity doubles: amortised O(1)); returns
        the first new row."""
        start = len(self._row_of)
        if start + len(sources) > self._buffer.shape[0]:
            size = 2 * (start + len(sources))
            n = self._buffer.shape[1]
            for name, shape in (("_buffer", (size, n)), ("_pred_buffer", (size, n))):
                grown = np.empty(shape, dtype=getattr(self, name).dtype)  # rows written next
                grown[:start] = getattr(self, name)[:start]
                setattr(self, name, grown)
            current = np.zeros(size, dtype=bool)
            current[:start] = self._current[:start]
            self._current = current
        self._row_of.update(zip(sources, range(start, start + len(sources)), strict=True))
        if self._reused:  # a choice changes only at a new row's cell or beside it
            cx = self.shape[1]
            near = {
                (r + dr, c + dc)
                for r, c in (divmod(s, cx) for s in sources)
                for dr in (-1, 0, 1)
                for dc in (-1, 0, 1)
            }
            self._reused = {
                cell: to for cell, to in self._reused.items() if divmod(cell, cx) not in near
            }
        return start

    def _repair(self, rows: np.ndarray, dearer: np.ndarray) -> None:
        """Bring ``rows`` (distances and shortest-path trees of the previous weights, in
        which no edge was dearer than now and the edges ``dearer`` were cheaper) to the
        current weights, exactly, all in one search. The cells whose tree path avoids every
        dearer edge keep their distance (their path is still there, at the same sums, and
        no other got shorter); the others ("affected") get theirs from one Dijkstra over
        the affected cells of all rows, from a virtual source per row joined to each of its
        affected cells at the least kept distance of a neighbour outside plus the edge from
        it: the sums a full search makes, along the same paths."""
        dist, pred = self._buffer[rows], self._pred_buffer[rows]
        n_rows, n = dist.shape
        edge_start, edge_end = self._lengths[1]
        start, end = edge_start[dearer], edge_end[dearer]
        tree = pred[:, end] == start[None, :]  # the dearer edges in each row's tree
        head_row, head_at = np.nonzero(tree)
        below = np.zeros(n_rows * n, dtype=bool)  # the rows' cells, flat
        below[head_row * n + end[head_at]] = True
        offset = (np.arange(n_rows) * n)[:, None]
        ancestor = (np.where(pred >= 0, pred, np.arange(n)[None, :]) + offset).ravel()
        while True:  # pointer jumping: each round doubles the ancestors looked at
            below |= below[ancestor]
            up = ancestor[ancestor]
            if np.array_equal(up, ancestor):
                break
            ancestor = up
        row_of, cell = np.divmod(np.flatnonzero(below), n)  # the affected cells, row by row
        if cell.size:
            new_dist, new_pred = self._reroute(dist, row_of, cell)
            dist[row_of, cell] = new_dist
            pred[row_of, cell] = new_pred
            self._buffer[rows] = dist
            self._pred_buffer[rows] = pred
        self.n_repaired += rows.size

    def _reroute(
        self, dist: np.ndarray, row_of: np.ndarray, cell: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """New distances and tree parents of the affected ``(row_of, cell)`` (see _repair;
        ``dist`` holds the kept distances of the rows), shapes (k,)."""
        graph = self._graph
        k, n_rows = cell.size, dist.shape[0]
        local = np.full(dist.shape, -1, dtype=np.intp)
        local[row_of, cell] = np.arange(k)
        starts = graph.indptr[cell]
        counts = graph.indptr[cell + 1] - starts
        edge = _segment_index(starts, counts)  # the edges of the affected cells, cell by cell
        owner = np.repeat(np.arange(k), counts)
        owner_row = row_of[owner]
        other = graph.indices[edge]
        weight = graph.data[edge]
        usable = np.isfinite(weight)
        other_local = local[owner_row, other]
        inside = usable & (other_local >= 0)
        # the graph is symmetric: an edge out of an affected cell is also the edge into it
        entry = np.where(usable & ~inside, dist[owner_row, other] + weight, np.inf)
        best = np.minimum.reduceat(entry, np.cumsum(counts) - counts)
        hit_at = np.flatnonzero((entry == best[owner]) & np.isfinite(entry))
        hit_owner = owner[hit_at]
        first = np.ones(hit_at.size, dtype=bool)
        first[1:] = hit_owner[1:] != hit_owner[:-1]  # owners ascend: the first hit per cell
        via = np.full(k, -1, dtype=np.intp)
        via[hit_owner[first]] = other[hit_at[first]]
        # one graph: the affected cells, then a virtual source per row (rows ascend)
        enter = np.flatnonzero(np.isfinite(best))
        indptr = np.zeros(k + n_rows + 1, dtype=np.intp)
        per_node = np.concatenate(
            [np.bincount(owner[inside], minlength=k), np.bincount(row_of[enter], minlength=n_rows)]
        )
        np.cumsum(per_node, out=indptr[1:])
        sub = sparse.csr_matrix(
            (
                np.concatenate([weight[inside], best[enter]]),
                np.concatenate([other_local[inside], enter]),
                indptr,
            ),
            shape=(k + n_rows, k + n_rows),
        )
        sources = np.unique(row_of)
        sub_dist, sub_pred = csgraph.dijkstra(
            sub, directed=True, indices=k + sources, return_predecessors=True
        )
        at = np.searchsorted(sources, row_of)  # each affected cell's search
        new_dist = sub_dist[at, np.arange(k)]
        parent = sub_pred[at, np.arange(k)]
        new_pred = np.where(parent >= k, via, cell[np.clip(parent, 0, k - 1)])
        return new_dist, np.where(parent < 0, -9999, new_pred)

    def line_of_sight(
        self,
        starts: np.ndarray,
        ends: np.ndarray,
        max_length: float,
        check: np.ndarray | None = None,
        *,
        cells: np.ndarray | None = None,
    ) -> np.ndarray:
        """Whether the first ``max_length`` km of each segment ``start -> end`` are clear of
        the coarse grid's blocked cells (sampled every half cell, samples outside the grid
        counted in the nearest cell), shape (n,); only the segments flagged in ``check``
        (all by default) are examined, the others are reported clear. ``cells``: the
        starts' :meth:`cells`, if known.

        A segment whose reach is shorter than its start cell's distance to the nearest
        blocked cell less 1.5 cells is clear without sampling: every sample's cell centre
        lies within the reach plus half a cell diagonal of the start's cell centre.
        """
        delta = ends - starts
        length = _row_norms(delta)
        reach = np.minimum(length, max_length)
        n_samples = int(np.ceil(reach.max(initial=0.0) / (0.5 * self.res))) + 1
        clear = np.ones(starts.shape[0], dtype=bool)
        cy, cx = self.shape
        col = (starts[:, 0] - self.origin[0]) / self.res
        row = (starts[:, 1] - self.origin[1]) / self.res
        inside = (col >= 0) & (col < cx) & (row >= 0) & (row < cy)
        if cells is None:
            cells = self.cells(starts)
        far = inside & (self._wall_distance.ravel()[cells] > reach + 1.5 * self.res)
        todo = ~far if check is None else check & ~far
        idx = np.flatnonzero(todo)
        if idx.size == 0:
            return clear
        t = self._fractions.get(n_samples)
        if t is None:
            t = self._fractions[n_samples] = np.linspace(0.0, 1.0, n_samples)
        scale = np.where(length[idx] > 0, reach[idx] / np.maximum(length[idx], 1e-300), 0.0)
        clear[idx] = ~self._coarse.segments_blocked(
            starts[idx], delta[idx], fractions=t[None, :] * scale[:, None], outside="nearest"
        )
        return clear

    def waypoints(
        self, positions: np.ndarray, source: np.ndarray, *, cells: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Centre of the neighbouring free cell minimising (hop + remaining distance) for each
        robot on the distance field in row ``source[m]`` of ``table`` (no corner cutting), and
        whether no finite route exists, shapes (n, 2) and (n,). ``cells``: the positions'
        :meth:`cells`, if known."""
        cx = self.shape[1]
        if cells is None:
            cells = self.cells(positions)
        rows, cols = np.divmod(cells, cx)
        nr, nc, valid = free_neighbours(rows, cols, ~self._blocked)
        centres = np.stack(
            [self.origin[0] + (nc + 0.5) * self.res, self.origin[1] + (nr + 0.5) * self.res], -1
        )
        hop = _row_norms(centres - positions[:, None, :])
        remaining = self.table[source[:, None], nr * cx + nc]
        score = np.where(valid, hop + remaining, np.inf)
        best = np.argmin(score, axis=1)
        target = centres[np.arange(positions.shape[0]), best]
        stuck = ~np.isfinite(score[np.arange(positions.shape[0]), best])
        return target, stuck
