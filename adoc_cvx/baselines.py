"""The paper's baselines (Section VIII-A), as methods of the shared simulator.

Every baseline uses the same sensing, online map, APF repulsion (56), speed rule and success
rule as ADOC; only the attraction differs:

* **PDF-APF** — the attractive potential (53) with the planned PDF replaced by the goal PDF.
* **SAPF** — N goal positions sampled from the goal PDF and assigned to the robots
  (interchangeable robots: an optimal assignment on Euclidean distances,
  :func:`scipy.optimize.linear_sum_assignment`); each robot is attracted to its own position.
* **SPP** — the same sampled and assigned goal positions; at every step each robot follows a
  shortest path to its goal on a grid graph of the latest map m_k, with the repulsion of (56).

Decisions
---------
* SAPF and SPP share one assignment: the paper pairs SPP's goals "based on the shortest
  relative distance", which we read as the minimum-total-distance assignment (the SAPF
  assignment). Above ``assignment_exact_max`` robots (default 4000) the dense assignment
  would be quadratic in memory, so robots and goals are both sorted along y and the
  assignment is solved exactly within consecutive blocks of that size (documented
  approximation; at the paper's N = 500 it is exact).
* SPP plans on a coarser grid than the map (``spp_resolution``, default 0.25 km): a coarse
  cell is blocked when any map cell inside it is occupied. Paths are 8-connected with no
  corner cutting (a diagonal step needs both orthogonal cells free, for the waypoints as for
  the graph, so the segment to the next waypoint stays inside free coarse cells). Shortest
  paths come from one multi-source call of :func:`scipy.sparse.csgraph.dijkstra` over the
  distinct goal cells (the graph is undirected, so distances *to* a goal equal distances
  *from* it), recomputed only when the coarse grid changes — exactly the paths a per-step
  replanning would find, at a fraction of the cost. Each robot's target is the centre of the
  neighbouring cell that minimises (distance to that centre + shortest-path distance from it
  to the goal cell), shifted to keep the robot's lane: the target is the robot's position plus
  the offset from its cell's centre to that neighbour's centre (heading for the centres
  themselves made robots on one path file into a single line and jam); inside its goal cell,
  the goal point itself. Moves through coarse cells
  within the obstacle influence distance ϱ of an obstacle cost 5× their length (soft
  clearance): shortest paths that hug walls run through the repulsion zone, where the robots'
  APF pushes back and the robots jam at the corners of the gaps (measured on the paper
  scenario: 10 % arrived without the clearance).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import sparse
from scipy.optimize import linear_sum_assignment
from scipy.sparse import csgraph

from adoc_cvx.mapping import MapUpdate
from adoc_cvx.sim import MethodTarget, register_method
from adoc_cvx.world import OccupancyGrid

__all__ = [
    "PDFAPFMethod",
    "SAPFMethod",
    "SPPMethod",
    "assign_goals",
    "GridPathPlanner",
    "SPPReplanRecord",
]

_NEIGHBOUR_OFFSETS = np.array(
    [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)], dtype=np.intp
)


def assign_goals(starts: np.ndarray, goals: np.ndarray, *, exact_max: int = 4000) -> np.ndarray:
    """Assign one goal to each start minimising the total Euclidean distance.

    Parameters
    ----------
    starts, goals : ndarray, shape (N, 2)
    exact_max : int
        Largest N solved as one dense assignment; above it, blocks of this size after sorting
        both sets along y.

    Returns
    -------
    ndarray of int, shape (N,)
        A permutation: robot i goes to ``goals[perm[i]]``.
    """
    n = starts.shape[0]
    if goals.shape[0] != n:
        raise ValueError(f"{n} starts but {goals.shape[0]} goals")
    if n <= exact_max:
        cost = np.linalg.norm(starts[:, None, :] - goals[None, :, :], axis=-1)
        rows, cols = linear_sum_assignment(cost)
        perm = np.empty(n, dtype=np.intp)
        perm[rows] = cols
        return perm
    order_s = np.argsort(starts[:, 1], kind="stable")
    order_g = np.argsort(goals[:, 1], kind="stable")
    perm = np.empty(n, dtype=np.intp)
    for lo in range(0, n, exact_max):  # a loop over blocks, not robots
        s_idx = order_s[lo : lo + exact_max]
        g_idx = order_g[lo : lo + exact_max]
        cost = np.linalg.norm(starts[s_idx, None, :] - goals[None, g_idx, :], axis=-1)
        rows, cols = linear_sum_assignment(cost)
        perm[s_idx[rows]] = g_idx[cols]
    return perm


class PDFAPFMethod:
    """PDF-APF: attraction (53) toward the goal PDF itself."""

    name = "pdf-apf"

    def __init__(self, config: Any, *, rng: np.random.Generator | None = None) -> None:
        self._goal = config.goal

    @property
    def replan_records(self) -> list:
        return []

    def reset(self, positions: np.ndarray, obstacle_map: OccupancyGrid) -> None:
        return None

    def target(
        self, step: int, positions: np.ndarray, obstacle_map: OccupancyGrid, map_update: MapUpdate
    ) -> MethodTarget:
        return MethodTarget(pdf=self._goal)


class SAPFMethod:
    """SAPF: each robot attracted to its own goal position sampled from the goal PDF."""

    name = "sapf"

    def __init__(self, config: Any, *, rng: np.random.Generator) -> None:
        self._goal = config.goal
        self._rng = rng
        self._exact_max = int(getattr(config.planner, "assignment_exact_max", 4000))
        self.goal_points: np.ndarray | None = None

    @property
    def replan_records(self) -> list:
        return []

    def reset(self, positions: np.ndarray, obstacle_map: OccupancyGrid) -> None:
        samples = _sample_free(self._goal, positions.shape[0], obstacle_map, self._rng)
        perm = assign_goals(positions, samples, exact_max=self._exact_max)
        self.goal_points = samples[perm]

    def target(
        self, step: int, positions: np.ndarray, obstacle_map: OccupancyGrid, map_update: MapUpdate
    ) -> MethodTarget:
        return MethodTarget(points=self.goal_points)


def _sample_free(gmm: Any, n: int, grid: OccupancyGrid, rng: np.random.Generator) -> np.ndarray:
    """Samples of ``gmm`` re-drawn (vectorised, bounded rounds) where they fall in obstacles."""
    pts = gmm.sample(n, rng)
    for _ in range(100):
        bad = grid.is_occupied(pts)
        if not bad.any():
            break
        pts[bad] = gmm.sample(int(bad.sum()), rng)
    return pts


@dataclass(frozen=True)
class SPPReplanRecord:
    """One recomputation of SPP's shortest paths (the coarse grid changed)."""

    step: int
    n_sources: int
    n_nodes: int
    time_total_s: float
    reason: str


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
        self._shape: tuple[int, int] = (0, 0)
        self._res = self.resolution
        self._origin = (0.0, 0.0)

    def coarse_blocked(self, obstacle_map: OccupancyGrid) -> np.ndarray:
        """Blocked coarse cells, shape (cy, cx): any occupied map cell inside blocks a cell."""
        factor = max(1, int(round(self.resolution / obstacle_map.resolution)))
        occ = obstacle_map.occupied
        ny, nx = occ.shape
        cy, cx = -(-ny // factor), -(-nx // factor)
        padded = np.zeros((cy * factor, cx * factor), dtype=bool)
        padded[:ny, :nx] = occ
        self._res = factor * obstacle_map.resolution
        self._origin = obstacle_map.origin
        return padded.reshape(cy, factor, cx, factor).any(axis=(1, 3))

    def _coarse_near(self, obstacle_map: OccupancyGrid, shape: tuple[int, int]) -> np.ndarray:
        """Coarse cells holding a map cell closer than ``clearance`` to an obstacle."""
        if self.clearance <= 0:
            return np.zeros(shape, dtype=bool)
        factor = max(1, int(round(self.resolution / obstacle_map.resolution)))
        close = obstacle_map.distance_field < self.clearance
        ny, nx = close.shape
        cy, cx = shape
        padded = np.zeros((cy * factor, cx * factor), dtype=bool)
        padded[:ny, :nx] = close
        return padded.reshape(cy, factor, cx, factor).any(axis=(1, 3))

    def _cells(self, points: np.ndarray) -> np.ndarray:
        cy, cx = self._shape
        c = np.clip(((points[:, 0] - self._origin[0]) / self._res).astype(np.intp), 0, cx - 1)
        r = np.clip(((points[:, 1] - self._origin[1]) / self._res).astype(np.intp), 0, cy - 1)
        return r * cx + c

    def update(self, obstacle_map: OccupancyGrid) -> bool:
        """Recompute the shortest paths if the coarse grid changed; returns whether it did."""
        blocked = self.coarse_blocked(obstacle_map)
        near = self._coarse_near(obstacle_map, blocked.shape)
        if (
            self._blocked is not None
            and np.array_equal(blocked, self._blocked)
            and np.array_equal(near, self._near)
        ):
            return False
        self._near = near
        self._shape = blocked.shape
        goal_cells = self._cells(self.goal_points)
        # a goal point is in free space, but its coarse cell may touch an obstacle: keep it open
        routable = blocked.copy()
        routable.flat[goal_cells] = False
        self._blocked = blocked
        self._routable = routable
        factor = 1.0 + self.clearance_penalty * near
        graph = _grid_graph(routable, self._res, node_factor=factor)
        sources, inverse = np.unique(goal_cells, return_inverse=True)
        self._dist = csgraph.dijkstra(graph, directed=False, indices=sources)
        self._goal_cell_source = inverse
        self._goal_cells = goal_cells
        return True

    @property
    def n_sources(self) -> int:
        return 0 if self._dist is None else int(self._dist.shape[0])

    def waypoints(self, positions: np.ndarray) -> np.ndarray:
        """The next waypoint of each robot, shape (N, 2)."""
        if self._dist is None or self._blocked is None:
            raise RuntimeError("call update(obstacle_map) first")
        cy, cx = self._shape
        cells = self._cells(positions)
        rows, cols = np.divmod(cells, cx)
        nr = rows[:, None] + _NEIGHBOUR_OFFSETS[None, :, 0]
        nc = cols[:, None] + _NEIGHBOUR_OFFSETS[None, :, 1]
        valid = (nr >= 0) & (nr < cy) & (nc >= 0) & (nc < cx)
        nr_c, nc_c = np.clip(nr, 0, cy - 1), np.clip(nc, 0, cx - 1)
        free = ~self._routable
        valid &= free[nr_c, nc_c]
        # no corner cutting, as in the graph: a diagonal move needs both orthogonal cells free
        diagonal = (_NEIGHBOUR_OFFSETS[:, 0] != 0) & (_NEIGHBOUR_OFFSETS[:, 1] != 0)
        r_side = np.clip(nr, 0, cy - 1)
        c_side = np.clip(nc, 0, cx - 1)
        rows_b = np.broadcast_to(rows[:, None], nr.shape)
        cols_b = np.broadcast_to(cols[:, None], nc.shape)
        corners_free = free[r_side, cols_b] & free[rows_b, c_side]
        valid &= ~diagonal[None, :] | corners_free
        nbr = nr_c * cx + nc_c
        centres = np.stack(
            [
                self._origin[0] + (nc_c + 0.5) * self._res,
                self._origin[1] + (nr_c + 0.5) * self._res,
            ],
            axis=-1,
        )
        hop = np.linalg.norm(centres - positions[:, None, :], axis=-1)
        src = self._goal_cell_source
        remaining = self._dist[src[:, None], nbr]
        score = np.where(valid, hop + remaining, np.inf)
        best = np.argmin(score, axis=1)
        idx = np.arange(positions.shape[0])
        # keep lanes: move by the path's cell-to-cell offset from where the robot is, rather
        # than to the next cell's centre, so robots sharing a path do not file into one line
        x0, y0 = self._origin
        own_centre = np.column_stack([x0 + (cols + 0.5) * self._res, y0 + (rows + 0.5) * self._res])
        target = positions + (centres[idx, best] - own_centre)
        # inside the goal cell, or with no finite route (goal walled off): head for the goal
        here = cells == self._goal_cells
        stuck = ~np.isfinite(score[idx, best])
        direct = here | stuck
        target[direct] = self.goal_points[direct]
        return target


def _grid_graph(
    blocked: np.ndarray, res: float, *, node_factor: np.ndarray | None = None
) -> sparse.csr_matrix:
    """8-connected graph over free cells (no corner cutting); edge weight = centre distance
    times the mean of its end cells' ``node_factor`` (1 when not given)."""
    cy, cx = blocked.shape
    free = ~blocked
    rows_i, cols_i = np.nonzero(free)
    src_list, dst_list, w_list = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):  # four directions; symmetric graph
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
    return sparse.csr_matrix((w, (src, dst)), shape=(n, n))


class SPPMethod:
    """SPP: per-robot shortest paths on the latest map toward assigned goal positions."""

    name = "spp"

    def __init__(self, config: Any, *, rng: np.random.Generator) -> None:
        self._goal = config.goal
        self._rng = rng
        self._resolution = float(getattr(config.planner, "spp_resolution", 0.25))
        self._exact_max = int(getattr(config.planner, "assignment_exact_max", 4000))
        self._clearance = float(config.control.rho_obstacle)
        self._records: list[SPPReplanRecord] = []
        self.paths: GridPathPlanner | None = None

    @property
    def replan_records(self) -> list:
        return self._records

    def reset(self, positions: np.ndarray, obstacle_map: OccupancyGrid) -> None:
        samples = _sample_free(self._goal, positions.shape[0], obstacle_map, self._rng)
        perm = assign_goals(positions, samples, exact_max=self._exact_max)
        self.paths = GridPathPlanner(
            samples[perm], resolution=self._resolution, clearance=self._clearance
        )
        self._records.clear()

    def target(
        self, step: int, positions: np.ndarray, obstacle_map: OccupancyGrid, map_update: MapUpdate
    ) -> MethodTarget:
        if self.paths is None:
            raise RuntimeError("reset() must be called before target()")
        t0 = time.perf_counter()
        if self.paths.update(obstacle_map):
            self._records.append(
                SPPReplanRecord(
                    step=step,
                    n_sources=self.paths.n_sources,
                    n_nodes=int(np.prod(self.paths._shape)),
                    time_total_s=time.perf_counter() - t0,
                    reason="initial" if step == 0 else "map_change",
                )
            )
        return MethodTarget(points=self.paths.waypoints(positions))


register_method("pdf-apf", PDFAPFMethod)
register_method("sapf", SAPFMethod)
register_method("spp", SPPMethod)
