"""Shortest paths on a coarse grid of an occupancy map (shared by SPP and the APF far field).

An 8-connected grid graph over the free cells of a coarsened map (no corner cutting), with
soft clearance, and one multi-source :func:`scipy.sparse.csgraph.dijkstra` from the goal
cells (the graph is undirected, so distances *to* a goal equal distances *from* it). Each
robot's next waypoint is the neighbouring cell that minimises (hop + remaining distance),
shifted to keep the robot's lane. SPP (:mod:`adoc_cvx.methods.baselines`) follows these waypoints
to per-robot goals; the far-field rule of :mod:`adoc_cvx.control` (decision 10) follows them
to target components, so stragglers go around walls instead of pressing against them.

Decisions (docs/decisions.md, "planning"):

* coarse grid shortest paths
"""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from adoc_cvx.planning.interpolants import _segment_index
from adoc_cvx.world import OccupancyGrid

__all__ = [
    "GridGraphs",
    "GridPathPlanner",
    "coarse_occupancy",
    "coarsen_cells",
    "flat_cells",
    "free_neighbours",
    "grid_graph",
]

_NEIGHBOUR_OFFSETS = np.array(
    [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)], dtype=np.intp
)


def flat_cells(
    points: np.ndarray, origin: tuple[float, float], res: float, shape: tuple[int, int]
) -> np.ndarray:
    """Flat index (row-major) of the cell of a ``shape`` = (cy, cx) grid of side ``res`` from
    ``origin`` that holds each point, shape (n,); points outside are put in the border cell
    they are nearest to along each axis. (``np.minimum``/``np.maximum`` rather than
    ``np.clip``, whose overhead was 13 µs a call here, in a function called some 8 times a
    step.)"""
    cy, cx = shape
    c = ((points[:, 0] - origin[0]) / res).astype(np.intp)
    r = ((points[:, 1] - origin[1]) / res).astype(np.intp)
    return np.minimum(np.maximum(r, 0), cy - 1) * cx + np.minimum(np.maximum(c, 0), cx - 1)


def free_neighbours(
    rows: np.ndarray, cols: np.ndarray, free: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 8 neighbours of each cell ``(rows, cols)`` of the grid ``free`` (bool, shape
    (cy, cx)): their rows and columns clipped to the grid, each shape (n, 8), and whether
    the move there is allowed (inside the grid, onto a free cell, and, as in the graph, no
    corner cutting: a diagonal move needs both orthogonal cells free), shape (n, 8)."""
    cy, cx = free.shape
    nr = rows[:, None] + _NEIGHBOUR_OFFSETS[None, :, 0]
    nc = cols[:, None] + _NEIGHBOUR_OFFSETS[None, :, 1]
    valid = (nr >= 0) & (nr < cy) & (nc >= 0) & (nc < cx)
    nr, nc = np.minimum(np.maximum(nr, 0), cy - 1), np.minimum(np.maximum(nc, 0), cx - 1)
    valid &= free[nr, nc]
    diagonal = (_NEIGHBOUR_OFFSETS[:, 0] != 0) & (_NEIGHBOUR_OFFSETS[:, 1] != 0)
    corners_free = (
        free[nr, np.broadcast_to(cols[:, None], nc.shape)]
        & free[np.broadcast_to(rows[:, None], nr.shape), nc]
    )
    valid &= ~diagonal[None, :] | corners_free
    return nr, nc, valid


def coarse_occupancy(obstacle_map: OccupancyGrid, resolution: float) -> tuple[np.ndarray, float]:
    """The map on cells of about ``resolution`` km (a whole number of map cells): a coarse
    cell is blocked when any map cell inside it is occupied.

    Returns
    -------
    blocked : ndarray of bool, shape (cy, cx)
    cell : float
        The coarse cell side (km).
    """
    factor = max(1, int(round(resolution / obstacle_map.resolution)))
    return coarsen_cells(obstacle_map.occupied, factor), factor * obstacle_map.resolution


def coarsen_cells(cells: np.ndarray, factor: int) -> np.ndarray:
    """Blocks of ``factor`` x ``factor`` cells (the last ones padded with False) joined by
    OR: shape (ceil(ny / factor), ceil(nx / factor)) for ``cells`` of shape (ny, nx)."""
    ny, nx = cells.shape
    cy, cx = -(-ny // factor), -(-nx // factor)
    padded = np.zeros((cy * factor, cx * factor), dtype=bool)
    padded[:ny, :nx] = cells
    # OR of the factor x factor strided views (a handful): 30x faster than a 4-d any()
    rows = np.logical_or.reduce([padded[i::factor] for i in range(factor)])
    return np.logical_or.reduce([rows[:, j::factor] for j in range(factor)])


class GridPathPlanner:
    """Shortest paths to many goal points on an 8-connected coarse grid of a map.

    Parameters
    ----------
    goal_points : ndarray, shape (N, 2)
        One goal per robot.
    resolution : float
        Coarse cell side (km), rounded to a whole number of map cells.
    clearance : float
        Coarse cells with a map point closer than this (km) to an obstacle are "near": moves
        touching them cost ``1 + clearance_penalty`` times their length (soft, so a robot
        already near a wall can still leave). SPP uses the obstacle influence distance ϱ,
        so paths keep out of the repulsion zone where they can.
    clearance_penalty : float
    """

    def __init__(
        self,
        goal_points: np.ndarray,
        *,
        resolution: float = 0.25,
        clearance: float = 0.0,
        clearance_penalty: float = 4.0,
    ) -> None:
        self.goal_points = np.asarray(goal_points, dtype=float)
        self.resolution = float(resolution)
        self.clearance = float(clearance)
        self.clearance_penalty = float(clearance_penalty)
        self._blocked: np.ndarray | None = None
        self._dist: np.ndarray | None = None
        self._goal_cell_source: np.ndarray | None = None
        self._goal_cells: np.ndarray | None = None
        self._map: OccupancyGrid | None = None
        self._shape: tuple[int, int] = (0, 0)
        self._res = self.resolution
        self._origin = (0.0, 0.0)

    def coarse_blocked(self, obstacle_map: OccupancyGrid) -> np.ndarray:
        """Blocked coarse cells, shape (cy, cx): any occupied map cell inside blocks a cell."""
        blocked, self._res = coarse_occupancy(obstacle_map, self.resolution)
        self._origin = obstacle_map.origin
        return blocked

    def _coarse_near(self, obstacle_map: OccupancyGrid, shape: tuple[int, int]) -> np.ndarray:
        """Coarse cells holding a map cell closer than ``clearance`` to an obstacle."""
        if self.clearance <= 0:
            return np.zeros(shape, dtype=bool)
        factor = max(1, int(round(self.resolution / obstacle_map.resolution)))
        close = obstacle_map.closer_than(self.clearance)
        ny, nx = close.shape
        cy, cx = shape
        padded = np.zeros((cy * factor, cx * factor), dtype=bool)
        padded[:ny, :nx] = close
        return padded.reshape(cy, factor, cx, factor).any(axis=(1, 3))

    def _cells(self, points: np.ndarray) -> np.ndarray:
        return flat_cells(points, self._origin, self._res, self._shape)

    def set_goals(self, goal_points: np.ndarray) -> None:
        """Replace the goal points; the next :meth:`update` recomputes the shortest paths if
        their coarse cells changed."""
        self.goal_points = np.asarray(goal_points, dtype=float)

    def update(self, obstacle_map: OccupancyGrid) -> bool:
        """Recompute the shortest paths if the coarse grid or the goal cells changed;
        returns whether it did. The same map object passed again (maps are not modified in
        place) skips the coarsening; only the goal cells are compared."""
        if obstacle_map is self._map and self._goal_cells is not None:
            goal_cells = self._cells(self.goal_points)
            if np.array_equal(goal_cells, self._goal_cells):
                return False
        self._map = obstacle_map
        blocked = self.coarse_blocked(obstacle_map)
        near = self._coarse_near(obstacle_map, blocked.shape)
        self._shape = blocked.shape
        goal_cells = self._cells(self.goal_points)
        if (
            self._blocked is not None
            and np.array_equal(blocked, self._blocked)
            and np.array_equal(near, self._near)
            and np.array_equal(goal_cells, self._goal_cells)
        ):
            return False
        self._near = near
        # a goal point is in free space, but its coarse cell may touch an obstacle: keep it open
        routable = blocked.copy()
        routable.flat[goal_cells] = False
        self._blocked = blocked
        self._routable = routable
        factor = 1.0 + self.clearance_penalty * near
        graph = grid_graph(routable, self._res, node_factor=factor)
        sources, inverse = np.unique(goal_cells, return_inverse=True)
        self._dist = csgraph.dijkstra(graph, directed=True, indices=sources)
        self._goal_cell_source = inverse
        self._goal_cells = goal_cells
        return True

    def line_of_sight(
        self, starts: np.ndarray, ends: np.ndarray, *, max_length: float = np.inf
    ) -> np.ndarray:
        """Whether the straight segment from each start toward its end, cut at
        ``max_length`` (km), crosses no blocked coarse cell (sampled every half cell).

        Parameters
        ----------
        starts, ends : ndarray, shape (N, 2)
        max_length : float, keyword-only

        Returns
        -------
        ndarray of bool, shape (N,)
        """
        if self._blocked is None:
            raise RuntimeError("call update(obstacle_map) first")
        delta = ends - starts
        length = np.linalg.norm(delta, axis=1)
        reach = np.minimum(length, max_length)
        n_samples = int(np.ceil(reach.max(initial=0.0) / (0.5 * self._res))) + 1
        t = np.linspace(0.0, 1.0, n_samples)
        scale = np.where(length > 0, reach / np.maximum(length, 1e-300), 0.0)
        coarse = OccupancyGrid(self._blocked, self._res, self._origin)
        return ~coarse.segments_blocked(
            starts, delta, fractions=t[None, :] * scale[:, None], outside="nearest"
        )

    @property
    def n_sources(self) -> int:
        return 0 if self._dist is None else int(self._dist.shape[0])

    def waypoints(
        self,
        positions: np.ndarray,
        goal_index: np.ndarray | None = None,
        *,
        keep_lanes: bool = True,
    ) -> np.ndarray:
        """The next waypoint of each robot, shape (N, 2).

        Parameters
        ----------
        positions : ndarray, shape (N, 2)
        goal_index : ndarray of int, shape (N,), optional
            Which goal point each robot heads for; by default robot i heads for goal i.
        keep_lanes : bool, keyword-only
            Move by the path's cell-to-cell offset from where the robot is (robots sharing a
            path keep their lanes), rather than to the next cell's centre. Single robots
            should use the centres: a lane that hugs a gap's edge can be closed by the
            clearance of the step projection.
        """
        if self._dist is None or self._blocked is None:
            raise RuntimeError("call update(obstacle_map) first")
        goals = np.arange(positions.shape[0]) if goal_index is None else np.asarray(goal_index)
        if goals.shape != (positions.shape[0],):
            raise ValueError(
                f"goal_index must have shape ({positions.shape[0]},), got {goals.shape}"
            )
        cx = self._shape[1]
        cells = self._cells(positions)
        rows, cols = np.divmod(cells, cx)
        nr_c, nc_c, valid = free_neighbours(rows, cols, ~self._routable)
        nbr = nr_c * cx + nc_c
        centres = np.stack(
            [
                self._origin[0] + (nc_c + 0.5) * self._res,
                self._origin[1] + (nr_c + 0.5) * self._res,
            ],
            axis=-1,
        )
        hop = np.linalg.norm(centres - positions[:, None, :], axis=-1)
        src = self._goal_cell_source[goals]
        remaining = self._dist[src[:, None], nbr]
        score = np.where(valid, hop + remaining, np.inf)
        best = np.argmin(score, axis=1)
        idx = np.arange(positions.shape[0])
        # keep lanes: move by the path's cell-to-cell offset from where the robot is, rather
        # than to the next cell's centre, so robots sharing a path do not file into one line
        x0, y0 = self._origin
        own_centre = np.column_stack([x0 + (cols + 0.5) * self._res, y0 + (rows + 0.5) * self._res])
        target = centres[idx, best].copy()
        if keep_lanes:
            target = positions + (target - own_centre)
        # inside the goal cell, or with no finite route (goal walled off): head for the goal
        here = cells == self._goal_cells[goals]
        stuck = ~np.isfinite(score[idx, best])
        direct = here | stuck
        target[direct] = self.goal_points[goals[direct]]
        return target


def grid_graph(
    blocked: np.ndarray, res: float, *, node_factor: np.ndarray | None = None
) -> sparse.csr_matrix:
    """8-connected graph over free cells (no corner cutting); edge weight = centre distance
    times the mean of its end cells' ``node_factor`` (1 when not given).

    The matrix holds both directions of every edge (it is symmetric), so shortest paths are
    a directed :func:`scipy.sparse.csgraph.dijkstra`, with the same distances and
    predecessors as scipy's undirected mode on one direction (the callers used to
    symmetrise it each on their own)."""
    cy, cx = blocked.shape
    free = ~blocked
    rows_i, cols_i = np.nonzero(free)
    src_list, dst_list, w_list = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):  # four directions, then both ways
        r2, c2 = rows_i + dr, cols_i + dc
        ok = (r2 >= 0) & (r2 < cy) & (c2 >= 0) & (c2 < cx)
        r1, c1, r2, c2 = rows_i[ok], cols_i[ok], r2[ok], c2[ok]
        ok = free[r2, c2]
        if dr and dc:  # diagonal: both orthogonal neighbours must be free
            ok &= free[r1 + dr, c1] & free[r1, c1 + dc]
        r1, c1, r2, c2 = r1[ok], c1[ok], r2[ok], c2[ok]
        src_list.append(r1 * cx + c1)
        dst_list.append(r2 * cx + c2)
        length = np.full(r1.shape[0], res * np.hypot(dr, dc))
        if node_factor is not None:
            length *= 0.5 * (node_factor[r1, c1] + node_factor[r2, c2])
        w_list.append(length)
    src = np.concatenate(src_list)
    dst = np.concatenate(dst_list)
    w = np.concatenate(w_list)
    n = cy * cx
    one_way = sparse.csr_matrix((w, (src, dst)), shape=(n, n))
    return (one_way + one_way.T).tocsr()


class GridGraphs:
    """The :func:`grid_graph` of many maps of one grid shape, built fast.

    The candidate edges of the free grid are computed once; each map's graph keeps their
    structure and gives the edges that :func:`grid_graph` leaves out (a blocked end, or a
    blocked corner of a diagonal) an infinite weight, which no shortest path relaxes: a
    directed :func:`scipy.sparse.csgraph.dijkstra` gives the same distances and predecessors
    as on :func:`grid_graph` of the map (the neighbours are visited in the same order), in
    about a third of the building time.

    The weights of the last few maps are kept: a map that differs from one of them in a few
    cells (a map sensed a little more) gets that one's weights with only the edges at the
    changed cells (as an end or a corner) re-evaluated, the same weights as a full build.

    Parameters
    ----------
    shape : tuple of int
        (rows, columns) of the grids.
    res : float
        Cell size (km).
    """

    #: maps whose weights are kept for incremental builds
    KEPT_MAPS = 3
    #: above this share of changed cells a graph is built in full
    INCREMENTAL_SHARE = 0.05

    def __init__(self, shape: tuple[int, int], res: float) -> None:
        self.shape = (int(shape[0]), int(shape[1]))
        self.res = float(res)
        full = grid_graph(np.zeros(self.shape, dtype=bool), res)
        self._indptr, self._indices, self._lengths = full.indptr, full.indices, full.data
        cx = self.shape[1]
        n_edges = self._indices.size
        self._src = np.repeat(np.arange(full.shape[0]), np.diff(full.indptr))
        self._dst = full.indices
        r1, c1 = np.divmod(self._src, cx)
        r2, c2 = np.divmod(self._dst, cx)
        diagonal = (r1 != r2) & (c1 != c2)
        # the corners a diagonal must keep free; an orthogonal edge's "corners" are its start
        self._corner0 = np.where(diagonal, r2 * cx + c1, self._src)
        self._corner1 = np.where(diagonal, r1 * cx + c2, self._src)
        # the edges of each cell (as an end or a corner), CSR over the cells
        cells = np.concatenate([self._src, self._dst, self._corner0, self._corner1])
        edges = np.tile(np.arange(n_edges), 4)
        order = np.argsort(cells, kind="stable")
        self._cell_edges = edges[order]
        self._cell_ptr = np.searchsorted(cells[order], np.arange(full.shape[0] + 1))
        self._kept: list[tuple[np.ndarray, np.ndarray]] = []  # (free cells, weights)

    @property
    def edge_starts(self) -> np.ndarray:
        """The start cell of each edge of the graphs, shape (edges,) (CSR order)."""
        return self._src

    def _weights(self, free: np.ndarray, edges: np.ndarray | slice = slice(None)) -> np.ndarray:
        ok = free[self._src[edges]] & free[self._dst[edges]]
        ok &= free[self._corner0[edges]] & free[self._corner1[edges]]
        return np.where(ok, self._lengths[edges], np.inf)

    def graph(self, blocked: np.ndarray) -> sparse.csr_matrix:
        """The graph of ``blocked`` (shape ``shape``), left-out edges at infinite weight.
        Its weights may be shared with later graphs: do not modify it."""
        if blocked.shape != self.shape:
            raise ValueError(f"blocked has shape {blocked.shape}, the graphs {self.shape}")
        free = ~blocked.ravel()
        nearest, changed = None, None
        for k, (kept_free, _) in enumerate(self._kept):  # a few maps
            diff = np.flatnonzero(kept_free != free)
            if changed is None or diff.size < changed.size:
                nearest, changed = k, diff
        if changed is None or changed.size > self.INCREMENTAL_SHARE * free.size:
            weights = self._weights(free)
        else:
            weights = self._kept.pop(nearest)[1]
            if changed.size:
                starts = self._cell_ptr[changed]
                counts = self._cell_ptr[changed + 1] - starts
                edges = np.unique(self._cell_edges[_segment_index(starts, counts)])
                weights = weights.copy()
                weights[edges] = self._weights(free, edges)
        self._kept.append((free, weights))
        del self._kept[: -self.KEPT_MAPS]
        n = free.size
        return sparse.csr_matrix((weights, self._indices, self._indptr), shape=(n, n))
