r"""The transport tracking law (``control.law: transport``, ADOC's default; beyond the paper).

Every ``reassign_every`` steps the robots are assigned to the components of the planned PDF
:math:`\hat\wp^*_{k+1}` by an exact capacity-constrained transport (robots × components,
capacities :math:`w_c N` rounded to whole robots by largest remainders, cost the geodesic
distance on :math:`m_k` from the robot to the component's mean plus ``switching_cost`` for
leaving the component followed so far). Each robot then heads at speed :math:`v` for its
own target point :math:`\mu_c + L_c z_i` (:math:`\Sigma_c = L_c L_c^\top`, :math:`z_i` a fixed
per-robot quantile point of the standard normal inside its ``target_quantile`` ellipse), in
a straight line where the way is clear and along the shortest path of a coarse grid of
:math:`m_k` otherwise, and stops within half a step of it (every move is a full step
:math:`v\Delta t`, the paper's constant speed, as for target points in the APF). In
transit the target points are pulled halfway to the means (``TRANSIT_SPREAD``). Steps are
projected against :math:`m_k` dilated by ``clearance_cells`` like the APF's
(:func:`~adoc_cvx.control.project_steps`). There is no robot-robot term: crowding is
resolved by the simulator's safety layer.

Decisions (docs/decisions.md, "control"):

* the transport tracking law (`control.law: transport`, ADOC's default)
* the transport law steers moving robots apart (`control.separation`)
* the transport law's group transport is warm-started from 2000 groups on
* the transport law serves the scouts first, by their nearest robots

Symbols
-------
=======================================  =================================================
paper / issue                            code
=======================================  =================================================
:math:`\hat\wp^*_{k+1}` (target PDF)     ``target_pdf``
robot → component assignment             ``TransportController.assignment``
capacities :math:`w_c N`                 :func:`component_capacities`
per-robot quantile point :math:`z_i`     :func:`quantile_points`
=======================================  =================================================

Large swarms: robots in the same coarse cell that followed the same component have the same
costs, so the transport is solved exactly between such groups and the components (at most
min(N, cells × (C + 1)) rows), then each group's flows are dealt to its robots in index
order. From ``WARM_START_MIN_GROUPS`` groups on, the transport starts from the components'
dual potentials of the last step (:func:`~adoc_cvx.ot.warm_transport_plan`; same optimum).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np
from numpy.typing import ArrayLike
from scipy import ndimage
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from adoc_cvx.control.params import APFParams, ControlStep, _as_positions
from adoc_cvx.control.projection import clearance_map, project_steps
from adoc_cvx.ot import GMM, exact_transport_plan, warm_transport_plan
from adoc_cvx.params import Checks
from adoc_cvx.planning import grid_graph
from adoc_cvx.world import OccupancyGrid

__all__ = [
    "CONTROL_LAWS",
    "TrackingParams",
    "TransportController",
    "component_capacities",
    "quantile_points",
]

ControlLaw = Literal["transport", "apf", "apf-assisted"]
#: The values of ``control.law``.
CONTROL_LAWS: tuple[str, ...] = get_args(ControlLaw)

_NEIGHBOURS = np.array(
    [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)], dtype=np.intp
)
#: a robot goes straight when the segment to its target is clear this far (km) ...
_LINE_OF_SIGHT_KM = 2.0
#: ... and the geodesic to the component is at most this much longer than the straight line
#: (8-connected grid paths exceed the straight line by up to 8.2 %)
_DETOUR_RATIO = 1.1
#: in transit the target points are pulled halfway to the component means
TRANSIT_SPREAD = 0.5
#: from this many robot groups on, the group transport starts from the last step's dual
#: potentials of the components (same optimum; docs/decisions.md, "control")
WARM_START_MIN_GROUPS = 2000


@dataclass(frozen=True)
class TrackingParams:
    """Which law tracks the target PDF, and the parameters of the transport law.

    Parameters
    ----------
    law : {"transport", "apf", "apf-assisted"}
        ``transport``: this module. ``apf``: the paper's APF (53)–(57) with none of the rules
        beyond it (:class:`~adoc_cvx.control.APFController` with the far field and the
        surplus rule off). ``apf-assisted``: the APF with those rules (labelled as such).
    reassign_every : int
        Steps between two transport assignments, >= 1 (in between each robot keeps its
        component unless that component disappears).
    switching_cost : float
        Added to the cost (km) of every component but the one a robot followed, >= 0.
    path_grid : float
        Cell side (km) of the coarse grid of the geodesic costs and paths, > 0.
    target_quantile : float
        The per-robot target points are quantile points of the component inside its
        ellipse of this probability, in (0, 1).
    separation : float
        Weight of the separation steering, >= 0: a moving robot's direction is turned away
        from the robots within ``control.rho_robot`` (each neighbour at distance d adds its
        unit offset times ``1 - d / rho_robot``) before it is normalised to the speed, so
        robots pass each other instead of waiting in the safety layer. 0 disables it.
    """

    law: ControlLaw = "transport"
    reassign_every: int = 1
    switching_cost: float = 0.5
    path_grid: float = 0.25
    target_quantile: float = 0.9
    separation: float = 1.0

    def __post_init__(self) -> None:
        check = Checks(self)
        check.one_of("law", CONTROL_LAWS)
        check.integer("reassign_every", rule="must be >= 1", test=lambda v: v >= 1)
        check.number("switching_cost", rule="must be >= 0", test=lambda v: v >= 0)
        check.number("path_grid", rule="must be > 0", test=lambda v: v > 0)
        check.number("target_quantile", rule="must be in (0, 1)", test=lambda v: 0 < v < 1)
        check.number("separation", rule="must be >= 0", test=lambda v: v >= 0)
        check.done()


def component_capacities(weights: ArrayLike, n_robots: int) -> np.ndarray:
    """Robots per component: ``weights * n_robots`` rounded by largest remainders (sum N).

    Returns
    -------
    ndarray of int, shape (C,)
    """
    w = np.asarray(weights, dtype=float)
    exact = w / w.sum() * n_robots
    counts = np.floor(exact).astype(np.intp)
    short = int(n_robots - counts.sum())
    if short > 0:
        order = np.argsort(-(exact - counts), kind="stable")
        counts[order[:short]] += 1
    return counts


def quantile_points(n: int, probability: float) -> np.ndarray:
    """``n`` fixed, well spread points of the standard normal in 2-D, conditioned on its
    ``probability`` ellipse (radius :math:`\\sqrt{-2\\ln(1 - u\\,p)}`, u and the angle from
    the R2 low-discrepancy sequence), shape (n, 2). Point i depends on i only."""
    i = np.arange(n, dtype=float) + 0.5
    g = 1.32471795724474602596  # plastic number: the R2 sequence
    u = np.mod(i / g, 1.0)
    angle = 2.0 * np.pi * np.mod(i / g**2, 1.0)
    radius = np.sqrt(-2.0 * np.log1p(-u * probability))
    return np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])


class _GeodesicFields:
    """Shortest-path distances on a coarse 8-connected grid of the map (soft clearance as in
    :class:`~adoc_cvx.planning.GridPathPlanner`), one Dijkstra per source cell, kept until
    the coarse grid changes.

    The distance fields live as the rows of one table (``table``, shape (rows, cells)); a
    source cell's row is computed once per coarse grid (:meth:`rows`) and every lookup is a
    fancy index into the table, so a step copies no field. The graph is stored symmetric
    and searched as directed, which gives the same distances as an undirected search of
    the one-sided graph without transposing it at every call.
    """

    def __init__(self, resolution: float, clearance: float, clearance_penalty: float = 4.0):
        self.resolution = resolution
        self.clearance = clearance
        self.clearance_penalty = clearance_penalty
        self._map: OccupancyGrid | None = None
        self._blocked: np.ndarray | None = None
        self._graph = None
        self._row_of: dict[int, int] = {}
        self._buffer = np.zeros((0, 0))  # capacity doubles, so adding rows is amortised O(1)
        self.n_dijkstra = 0

    @property
    def table(self) -> np.ndarray:
        """The distance fields computed on the current coarse grid, shape (rows, cells)."""
        return self._buffer[: len(self._row_of)]

    def update(self, obstacle_map: OccupancyGrid) -> None:
        if obstacle_map is self._map:
            return
        factor = max(1, int(round(self.resolution / obstacle_map.resolution)))
        ny, nx = obstacle_map.shape
        cy, cx = -(-ny // factor), -(-nx // factor)

        def coarsen(fine: np.ndarray) -> np.ndarray:
            padded = np.zeros((cy * factor, cx * factor), dtype=bool)
            padded[:ny, :nx] = fine
            return padded.reshape(cy, factor, cx, factor).any(axis=(1, 3))

        blocked = coarsen(obstacle_map.occupied)
        self._map = obstacle_map
        self.res = factor * obstacle_map.resolution
        self.origin = obstacle_map.origin
        if self._blocked is not None and np.array_equal(blocked, self._blocked):
            return
        # the soft clearance is read only when the coarse grid changes
        near = coarsen(obstacle_map.distance_field < self.clearance)
        self._blocked = blocked
        self.shape = blocked.shape
        self._nearest = ndimage.distance_transform_edt(blocked, return_indices=True)[1]
        # km from each cell centre to the nearest blocked cell centre (inf without walls)
        self._wall_distance = (
            ndimage.distance_transform_edt(~blocked) * self.res
            if blocked.any()
            else np.full(blocked.shape, np.inf)
        )
        factor_field = 1.0 + self.clearance_penalty * near
        self._graph = grid_graph(blocked, self.res, node_factor=factor_field)
        self._row_of.clear()
        self._buffer = np.zeros((0, blocked.size))

    def cells(self, points: np.ndarray) -> np.ndarray:
        cy, cx = self.shape
        c = np.clip(((points[:, 0] - self.origin[0]) / self.res).astype(np.intp), 0, cx - 1)
        r = np.clip(((points[:, 1] - self.origin[1]) / self.res).astype(np.intp), 0, cy - 1)
        return r * cx + c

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
        return self.table[self.rows(sources)]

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
        cy, cx = self.shape
        cells = self.cells(positions)
        rows, cols = np.divmod(cells, cx)
        nr = rows[:, None] + _NEIGHBOURS[None, :, 0]
        nc = cols[:, None] + _NEIGHBOURS[None, :, 1]
        valid = (nr >= 0) & (nr < cy) & (nc >= 0) & (nc < cx)
        nr, nc = np.clip(nr, 0, cy - 1), np.clip(nc, 0, cx - 1)
        free = ~self._blocked
        valid &= free[nr, nc]
        diagonal = (_NEIGHBOURS[:, 0] != 0) & (_NEIGHBOURS[:, 1] != 0)
        corners = (
            free[nr, np.broadcast_to(cols[:, None], nc.shape)]
            & free[np.broadcast_to(rows[:, None], nr.shape), nc]
        )
        valid &= ~diagonal[None, :] | corners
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


class TransportController:
    """The transport tracking law (module notes).

    Parameters
    ----------
    params : APFParams
        Uses ``speed``, ``dt``, ``rho_obstacle`` (the paths' soft clearance) and
        ``clearance_cells`` (the projection).
    tracking : TrackingParams, optional

    Attributes
    ----------
    assignment : ndarray of int, shape (N,) or None
        Each robot's component of the last target PDF.
    n_switches : int
        Robots that changed component (beyond the component's own continuation) at the last
        assignment; ``total_switches`` sums them over the run.
    """

    def __init__(self, params: APFParams, tracking: TrackingParams | None = None) -> None:
        self.params = params
        self.tracking = TrackingParams() if tracking is None else tracking
        self._fields = _GeodesicFields(self.tracking.path_grid, params.rho_obstacle)
        self._clearance_cache: tuple[OccupancyGrid, OccupancyGrid] | None = None
        self._z: np.ndarray | None = None
        self._followed_means: np.ndarray | None = None  # the means of the last target PDF
        self._steps = 0
        self._duals: np.ndarray | None = None  # the components' potentials of the last solve
        self.assignment: np.ndarray | None = None
        self.n_switches = 0
        self.total_switches = 0

    # ------------------------------------------------------------------ assignment
    def _kept_components(self, means: np.ndarray, n: int) -> np.ndarray:
        """For each robot, the current component continuing the one it followed (nearest mean
        within the distance components can move between two assignments), else -1."""
        if self._followed_means is None or self.assignment is None or self.assignment.size != n:
            return np.full(n, -1, dtype=np.intp)
        # robots that followed the same component share its continuation: (C_last, C) work
        d2 = ((self._followed_means[:, None, :] - means[None, :, :]) ** 2).sum(-1)
        successor = np.argmin(d2, axis=1)
        reach = 3.0 * self.params.step_length * self.tracking.reassign_every
        successor[d2[np.arange(successor.size), successor] > reach**2] = -1
        return successor[self.assignment]

    def _assign(
        self, cells: np.ndarray, target: GMM, mean_rows: np.ndarray, scouts: np.ndarray | None
    ) -> np.ndarray:
        """Exact transport of robot groups (same coarse cell ``cells``, same kept component)
        to the components (distance fields in rows ``mean_rows`` of the table), after the
        scout components took their nearest robots; returns each robot's component."""
        n = cells.shape[0]
        kept = self._kept_components(target.means, n)
        due = self._steps % self.tracking.reassign_every == 0
        if not due and self.assignment is not None and np.all(kept >= 0):
            return kept
        capacity = component_capacities(target.weights, n)
        assignment = np.full(n, -1, dtype=np.intp)
        if scouts is not None and np.any(scouts):
            _serve_scouts(assignment, self._fields.table, mean_rows, capacity, cells, scouts)
            capacity = np.where(scouts, 0, capacity)
        rest = np.flatnonzero(assignment < 0)
        assignment[rest] = self._transport(cells[rest], kept[rest], capacity, mean_rows)
        self.n_switches = int(np.count_nonzero((kept >= 0) & (assignment != kept)))
        self.total_switches += self.n_switches
        return assignment

    def _transport(
        self, cells: np.ndarray, kept: np.ndarray, capacity: np.ndarray, mean_rows: np.ndarray
    ) -> np.ndarray:
        """Each robot's component by the exact group transport (module notes)."""
        n, n_comp = cells.shape[0], capacity.size
        key = cells * (n_comp + 1) + (kept + 1)
        # one stable sort gives the groups, their sizes and the robots in group order
        order = np.argsort(key, kind="stable")
        sorted_key = key[order]
        first = np.flatnonzero(np.r_[True, sorted_key[1:] != sorted_key[:-1]])
        groups = sorted_key[first]
        counts = np.diff(np.r_[first, n])
        g_cells, g_kept = np.divmod(groups, n_comp + 1)
        g_kept -= 1
        geodesic = self._fields.table[mean_rows[None, :], g_cells[:, None]]  # (G, C)
        # unreachable components: a finite, large cost, so the capacities stay feasible
        finite = np.isfinite(geodesic)
        big = 10.0 * (float(geodesic[finite].max()) if finite.any() else 1.0) + 1.0
        cost = np.where(finite, geodesic, big) + self.tracking.switching_cost
        has = g_kept >= 0
        cost[np.flatnonzero(has), g_kept[has]] -= self.tracking.switching_cost
        flows = np.rint(self._group_plan(counts, capacity, cost)).astype(np.intp)
        # deal each group's flows to its robots in index order
        comp_sorted = np.repeat(np.tile(np.arange(n_comp), groups.size), flows.ravel())
        if comp_sorted.size != n:  # pragma: no cover - the plan is integral
            raise RuntimeError("the transport plan is not integral")
        assignment = np.empty(n, dtype=np.intp)
        assignment[order] = comp_sorted  # the robots of a group are interchangeable
        return assignment

    def _group_plan(self, counts: np.ndarray, capacity: np.ndarray, cost: np.ndarray):
        """The exact group transport, shape (G, C): cold below ``WARM_START_MIN_GROUPS``
        groups, else started from the last solve's component potentials (when it had as many
        components)."""
        if counts.size < WARM_START_MIN_GROUPS:
            self._duals = None
            return exact_transport_plan(counts, capacity, cost)
        last = self._duals
        solved = warm_transport_plan(
            counts,
            capacity,
            cost,
            last if last is not None and last.size == capacity.size else None,
        )
        self._duals = solved.v
        return solved.plan

    # ------------------------------------------------------------------ the step
    def _clearance(self, obstacle_map: OccupancyGrid) -> OccupancyGrid:
        cache = self._clearance_cache
        if cache is not None and cache[0] is obstacle_map:
            return cache[1]
        inflated = clearance_map(obstacle_map, self.params.clearance_cells)
        self._clearance_cache = (obstacle_map, inflated)
        return inflated

    def target_points(
        self, target: GMM, assignment: np.ndarray, n: int, *, final: bool = True
    ) -> np.ndarray:
        """Each robot's point of its component, ``mu_c + s L_c z_i``, shape (N, 2), with
        ``s = 1`` for the final target and ``TRANSIT_SPREAD`` in transit."""
        if self._z is None or self._z.shape[0] != n:
            self._z = quantile_points(n, self.tracking.target_quantile)
        chol = np.linalg.cholesky(target.covariances)
        spread = 1.0 if final else TRANSIT_SPREAD
        offset = np.einsum("nij,nj->ni", chol[assignment], spread * self._z)
        return target.means[assignment] + offset

    def step(
        self,
        positions: ArrayLike,
        obstacle_map: OccupancyGrid,
        *,
        target_pdf: GMM | None = None,
        target_points: ArrayLike | None = None,
        final_target: bool = False,
        scouts: ArrayLike | None = None,
    ) -> ControlStep:
        """One step toward the planned PDF (``target_points`` are not supported: per-robot
        targets are the APF's). In transit (``final_target`` False) the target points are
        pulled toward the component means by ``TRANSIT_SPREAD``. ``scouts`` (bool, one per
        component of ``target_pdf``) marks the components served first, each by its nearest
        robots (:func:`_serve_scouts`).

        Returns
        -------
        ControlStep
            ``potential_before`` / ``potential_after``: the robots' mean straight-line
            distance (km) to their target points before and after the step.
        """
        if target_points is not None or not isinstance(target_pdf, GMM):
            raise ValueError("the transport law needs target_pdf (a GMM) and no target_points")
        p = _as_positions(positions)
        n = p.shape[0]
        if n == 0:
            empty = np.zeros((0, 2))
            return ControlStep(empty, np.zeros(0, bool), empty, 0, np.zeros(0, bool), 0.0, 0.0)
        self._fields.update(obstacle_map)
        mean_rows = self._fields.rows(
            self._fields.nearest_free(self._fields.cells(target_pdf.means))
        )
        cells = self._fields.nearest_free(self._fields.cells(p))
        scouts = None if scouts is None else np.asarray(scouts, dtype=bool)
        if scouts is not None and scouts.shape != (target_pdf.n_components,):
            raise ValueError(
                f"scouts must have one flag per component ({target_pdf.n_components}), "
                f"got shape {scouts.shape}"
            )
        assignment = self._assign(cells, target_pdf, mean_rows, scouts)
        self.assignment = assignment
        self._followed_means = target_pdf.means
        self._steps += 1
        goal = self.target_points(target_pdf, assignment, n, final=final_target)
        direction, reach = self._directions(p, goal, target_pdf, (mean_rows, cells), assignment)
        direction = self._separated(p, direction, reach > 0.5 * self.params.step_length)
        # the paper's constant speed, as for target points (decision 12): a full step unless
        # the robot is within half a step of its target point
        ell = self.params.step_length
        steps = direction * np.where(reach > 0.5 * ell, ell, 0.0)[:, None]
        new, projected = project_steps(p, steps, self._clearance(obstacle_map))
        velocities = (new - p) / self.params.dt + 0.0
        moving = np.any(new != p, axis=1)
        before = float(np.linalg.norm(goal - p, axis=1).mean())
        after = float(np.linalg.norm(goal - new, axis=1).mean())
        return ControlStep(velocities, moving, new, int(projected.sum()), projected, before, after)

    def _separated(self, p: np.ndarray, direction: np.ndarray, moving: np.ndarray) -> np.ndarray:
        """The moving robots' unit directions turned away from their neighbours within
        ``rho_robot`` (separation steering, :class:`TrackingParams`); shape (N, 2)."""
        weight, radius = self.tracking.separation, self.params.rho_robot
        if weight == 0 or p.shape[0] < 2:
            return direction
        pairs = cKDTree(p).query_pairs(radius, output_type="ndarray")
        if pairs.size == 0:
            return direction
        i, j = pairs[:, 0], pairs[:, 1]
        offset = p[i] - p[j]
        dist = np.linalg.norm(offset, axis=1)
        keep = dist > 0
        i, j, offset, dist = i[keep], j[keep], offset[keep], dist[keep]
        push = offset * ((1.0 - dist / radius) / dist)[:, None]
        n = p.shape[0]
        away = np.stack(
            [
                np.bincount(i, push[:, c], minlength=n) - np.bincount(j, push[:, c], minlength=n)
                for c in range(2)
            ],
            axis=1,
        )
        steered = direction + weight * away
        norm = np.linalg.norm(steered, axis=1)
        unit = np.where(norm[:, None] > 0, steered / np.maximum(norm, 1e-300)[:, None], 0.0)
        return np.where(moving[:, None], unit, direction)

    def _directions(self, p, goal, target, located, assignment):
        """Unit directions and the distance a robot may cover toward its goal this step (its
        straight-line distance to the goal when it goes straight, else unlimited);
        ``located`` = (the components' table rows, the robots' free cells)."""
        mean_rows, cells = located
        delta = goal - p
        length = np.linalg.norm(delta, axis=1)
        # go straight where the next stretch is clear and no wall forces a detour
        robot_rows = mean_rows[assignment]
        geodesic = self._fields.table[robot_rows, cells]
        to_mean = np.linalg.norm(target.means[assignment] - p, axis=1)
        no_detour = geodesic <= _DETOUR_RATIO * to_mean + 2.0 * self._fields.res
        straight = no_detour & self._fields.line_of_sight(
            p, goal, _LINE_OF_SIGHT_KM, check=no_detour
        )
        direction = np.where(length[:, None] > 0, delta / np.maximum(length, 1e-300)[:, None], 0)
        reach = np.where(straight, length, math.inf)
        around = np.flatnonzero(~straight)
        if around.size:
            ways, stuck = self._fields.waypoints(p[around], self._fields.table, robot_rows[around])
            ways[stuck] = goal[around[stuck]]
            d = ways - p[around]
            norm = np.linalg.norm(d, axis=1)
            unit = d / np.maximum(norm, 1e-300)[:, None]
            direction[around] = np.where(norm[:, None] > 0, unit, 0.0)
            reach[around[stuck]] = length[around[stuck]]
        return direction, reach


def _serve_scouts(
    assignment: np.ndarray,
    table: np.ndarray,
    mean_rows: np.ndarray,
    capacity: np.ndarray,
    cells: np.ndarray,
    scouts: np.ndarray,
) -> None:
    """Give each scout component (``scouts``) its ``capacity`` nearest robots by geodesic
    distance (``table[mean_rows[c], cells]``; ties by robot index), writing them into
    ``assignment``.

    A scout is there to look before the swarm arrives: what counts is when the first robot
    gets there, not the sum of the distances the transport minimises. With a sum, the robot
    sent can be a far one (another component's surplus that would otherwise move anyway),
    which reaches the point later (decision "scouts look at the believed obstacles the
    route goes around").
    """
    for c in np.flatnonzero(scouts):  # a handful of scout components
        free = np.flatnonzero(assignment < 0)  # robots no other scout took
        order = np.argsort(table[mean_rows[c], cells[free]], kind="stable")  # inf last
        assignment[free[order[: int(capacity[c])]]] = c
