r"""Shortest-path distance fields on a coarse grid of the map, for the transport law
(:mod:`adoc_cvx.control.transport_law`): the geodesic costs of its assignment, the
straight-line test and the next cell of a robot's path around obstacles.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from adoc_cvx.planning.grid_paths import GridGraphs, coarsen_cells, flat_cells, free_neighbours
from adoc_cvx.world import OccupancyGrid

__all__ = ["GeodesicFields"]


class GeodesicFields:
    """Shortest-path distances on a coarse 8-connected grid of the map (soft clearance as in
    :class:`~adoc_cvx.planning.GridPathPlanner`), one Dijkstra per source cell, kept until
    the coarse grid changes.

    The distance fields live as the rows of one table (``table``, shape (rows, cells)); a
    source cell's row is computed once per coarse grid (:meth:`rows`) and every lookup is a
    fancy index into the table, so a step copies no field. The graph is stored symmetric
    and searched as directed, which gives the same distances as an undirected search of
    the one-sided graph without transposing it at every call.

    :meth:`price` multiplies each cell's cost by ``1 + delay`` (delay pricing,
    :mod:`adoc_cvx.control.delays`): the edges are re-weighted on the coarse grid's
    unweighted graph (the weights :func:`~adoc_cvx.planning.grid_graph` gives with the
    product as node factor) and every row is dropped. The unweighted graphs of successive
    coarse grids come from one :class:`~adoc_cvx.planning.grid_paths.GridGraphs` (edges a
    grid leaves out kept at infinite length, a grid sensed a little more built from the last
    one), whose Dijkstras give the same distances as on ``grid_graph``.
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
        self._buffer = np.zeros((0, 0))  # capacity doubles, so adding rows is amortised O(1)
        self.n_dijkstra = 0

    @property
    def table(self) -> np.ndarray:
        """The distance fields computed on the current coarse grid, shape (rows, cells)."""
        return self._buffer[: len(self._row_of)]

    @property
    def n_cells(self) -> int:
        """Cells of the current coarse grid."""
        return int(self._blocked.size)

    def update(self, obstacle_map: OccupancyGrid) -> None:
        """Move to the coarse grid of ``obstacle_map`` (nothing when it is the same); a new
        coarse grid drops every row."""
        if obstacle_map is self._map:
            return
        factor = max(1, int(round(self.resolution / obstacle_map.resolution)))
        blocked = coarsen_cells(obstacle_map.occupied, factor)
        self._map = obstacle_map
        self.res = factor * obstacle_map.resolution
        self.origin = obstacle_map.origin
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
        # grid_graph's edges, and those it leaves out at infinite length (no path takes them)
        lengths = graphs.graph(blocked)
        ends = np.repeat(np.arange(blocked.size), np.diff(lengths.indptr)), lengths.indices
        self._lengths = (lengths, ends)
        if self._delay is not None and self._delay.size != blocked.size:
            self._delay = None
        self._reweight()

    def price(self, delay: np.ndarray | None) -> bool:
        """Multiply each cell's cost by ``1 + delay`` (shape (cells,); None or all 0: plain
        costs) and drop every row when that changes the graph; returns whether it did."""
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
        """The graph of the current node factors (soft clearance times priced delay); drops
        every row."""
        lengths, (start, end) = self._lengths
        factor = self._clearance_factor
        if self._delay is not None:
            factor = factor * (1.0 + self._delay)
        weights = lengths.data * (0.5 * (factor[start] + factor[end]))
        self._graph = sparse.csr_matrix(
            (weights, lengths.indices, lengths.indptr), shape=lengths.shape
        )
        self._row_of.clear()
        self._buffer = np.zeros((0, self._blocked.size))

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
        """The row of ``table`` holding each source cell's distance field (computing the
        missing ones in one multi-source call), shape (len(sources),)."""
        unique = np.unique(sources)
        missing = [int(s) for s in unique if int(s) not in self._row_of]
        if missing:
            dist = csgraph.dijkstra(self._graph, directed=True, indices=missing)
            self.n_dijkstra += len(missing)
            start = len(self._row_of)
            if start + len(missing) > self._buffer.shape[0]:
                grown = np.empty((2 * (start + len(missing)), self._buffer.shape[1]))
                grown[:start] = self._buffer[:start]
                self._buffer = grown
            self._buffer[start : start + len(missing)] = dist
            self._row_of.update(zip(missing, range(start, start + len(missing)), strict=True))
        lookup = np.array([self._row_of[int(s)] for s in unique], dtype=np.intp)
        return lookup[np.searchsorted(unique, sources)]

    def fields(self, sources: np.ndarray) -> np.ndarray:
        """Distances from each source cell to every cell, shape (len(sources), cells)."""
        rows = self.rows(sources)  # first: it may add rows to the table
        return self.table[rows]

    def line_of_sight(self, starts: np.ndarray, ends: np.ndarray, max_length: float, check=None):
        """Whether the first ``max_length`` km of each segment ``start -> end`` are clear of
        the coarse grid's blocked cells (sampled every half cell, samples outside the grid
        counted in the nearest cell), shape (n,); only the segments flagged in ``check``
        (all by default) are examined, the others are reported clear.

        A segment whose reach is shorter than its start cell's distance to the nearest
        blocked cell less 1.5 cells is clear without sampling: every sample's cell centre
        lies within the reach plus half a cell diagonal of the start's cell centre.
        """
        delta = ends - starts
        length = np.linalg.norm(delta, axis=1)
        reach = np.minimum(length, max_length)
        n_samples = int(np.ceil(reach.max(initial=0.0) / (0.5 * self.res))) + 1
        clear = np.ones(starts.shape[0], dtype=bool)
        cy, cx = self.shape
        col = (starts[:, 0] - self.origin[0]) / self.res
        row = (starts[:, 1] - self.origin[1]) / self.res
        inside = (col >= 0) & (col < cx) & (row >= 0) & (row < cy)
        far = inside & (self._wall_distance.ravel()[self.cells(starts)] > reach + 1.5 * self.res)
        todo = ~far if check is None else check & ~far
        idx = np.flatnonzero(todo)
        if idx.size == 0:
            return clear
        t = np.linspace(0.0, 1.0, n_samples)
        scale = np.where(length[idx] > 0, reach[idx] / np.maximum(length[idx], 1e-300), 0.0)
        coarse = OccupancyGrid(self._blocked, self.res, self.origin)
        clear[idx] = ~coarse.segments_blocked(
            starts[idx], delta[idx], fractions=t[None, :] * scale[:, None], outside="nearest"
        )
        return clear

    def waypoints(
        self, positions: np.ndarray, fields: np.ndarray, source: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Centre of the neighbouring free cell minimising (hop + remaining distance) for each
        robot on the distance field ``fields[source[m]]`` (no corner cutting), and whether no
        finite route exists, shapes (n, 2) and (n,)."""
        cx = self.shape[1]
        cells = self.cells(positions)
        rows, cols = np.divmod(cells, cx)
        nr, nc, valid = free_neighbours(rows, cols, ~self._blocked)
        centres = np.stack(
            [self.origin[0] + (nc + 0.5) * self.res, self.origin[1] + (nr + 0.5) * self.res], -1
        )
        hop = np.linalg.norm(centres - positions[:, None, :], axis=-1)
        remaining = fields[source[:, None], nr * cx + nc]
        score = np.where(valid, hop + remaining, np.inf)
        best = np.argmin(score, axis=1)
        target = centres[np.arange(positions.shape[0]), best]
        stuck = ~np.isfinite(score[np.arange(positions.shape[0]), best])
        return target, stuck
