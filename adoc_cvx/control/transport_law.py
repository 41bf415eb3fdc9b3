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
resolved by the simulator's safety layer; once it holds back a large share of the swarm for
long (``delay_trigger``: a queue, not a passing crowd) the geodesic costs and paths also price
the delays it causes (:mod:`adoc_cvx.control.delays`), so robots route around queues.

Decisions (docs/decisions.md, "control"):

* the transport tracking law (`control.law: transport`, ADOC's default)
* the transport law steers moving robots apart (`control.separation`)
* the transport law's group transport is warm-started from 2000 groups on
* the transport law serves the scouts first, by their nearest robots
* the transport law's fields price the delays its robots meet (`control.delay_levels`)
* delay pricing starts when the swarm queues (`control.delay_trigger`)
* a component's distance field may be a neighbouring cell's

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
from scipy.spatial import cKDTree

from adoc_cvx.control.delays import DelayMap, QueueWatch, achieved_fractions
from adoc_cvx.control.geodesic_fields import GeodesicFields
from adoc_cvx.control.params import (
    APFParams,
    ControlStep,
    _as_positions,
    _row_dots,
    _row_norms,
)
from adoc_cvx.control.projection import clearance_map, project_steps
from adoc_cvx.ot import GMM, exact_transport_plan, warm_transport_plan
from adoc_cvx.params import Checks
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

#: a robot goes straight when the segment to its target is clear this far (km) ...
_LINE_OF_SIGHT_KM = 2.0
#: ... and the geodesic to the component is at most this much longer than the straight line
#: (8-connected grid paths exceed the straight line by up to 8.2 %)
_DETOUR_RATIO = 1.1
#: a robot farther than this (km) from where the last step sent it was held back by the
#: safety layer (whose shortest shortened step is far longer; round-off is far shorter)
_HELD_BACK_KM = 1e-9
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
        Weight of the separation steering, >= 0: before a moving robot's direction is
        normalised to the speed it is turned away from the robots within
        ``control.rho_robot`` (each neighbour at distance d adds its unit offset times
        ``1 - d / rho_robot``): fully where the safety layer held the robot back at the
        last step, else only sideways and in proportion to the speed at which the two
        close in (:meth:`TransportController._separated`), so robots pass each other
        instead of waiting in the safety layer. 0 disables it.
    delay_levels : float
        Delay pricing, >= 0 (:mod:`adoc_cvx.control.delays`): once ``delay_trigger`` is met
        the geodesic fields multiply each coarse cell's cost by ``1 + level``, its measured
        delay (extra crossing times the robots the law sent through it needed, from the
        steps the safety layer shortened) rounded down to a multiple of ``delay_levels``, so
        the fields give travel times and new robots route around queues. 0 disables it; 0.5
        (the default) is the measured setting for swarms that queue at passages
        (docs/decisions.md).
    field_reuse : bool
        Where the table holds no distance field of a component mean's coarse cell but holds
        one of a cell a move away, the component uses that field (it differs by at most the
        move's cost: :meth:`~adoc_cvx.control.geodesic_fields.GeodesicFields.reused_sources`),
        so a mean moving across the grid needs a new field every second cell. False: always
        the mean cell's own field (docs/decisions.md, "a component's distance field may be
        a neighbouring cell's").
    delay_trigger : float
        In [0, 1]: delay pricing starts (and stays on) at the first step where the share of
        robots the safety layer held back, averaged over the last
        :data:`~adoc_cvx.control.delays.QUEUE_WINDOW` steps,
        reaches this; 0 starts it at the first step. The default 0.45 lies between the
        largest such average of the efficiency suite's ADOC runs (N <= 3,000), where pricing
        lengthened the routes, and the smallest of the N = 10,000 runs where it shortened
        the times (docs/decisions.md, "delay pricing starts when the swarm queues").
    """

    law: ControlLaw = "transport"
    reassign_every: int = 1
    switching_cost: float = 0.5
    path_grid: float = 0.25
    target_quantile: float = 0.9
    separation: float = 1.0
    delay_levels: float = 0.5
    delay_trigger: float = 0.45
    field_reuse: bool = True

    def __post_init__(self) -> None:
        check = Checks(self)
        check.one_of("law", CONTROL_LAWS)
        check.integer("reassign_every", rule="must be >= 1", test=lambda v: v >= 1)
        check.number("switching_cost", rule="must be >= 0", test=lambda v: v >= 0)
        check.number("path_grid", rule="must be > 0", test=lambda v: v > 0)
        check.number("target_quantile", rule="must be in (0, 1)", test=lambda v: 0 < v < 1)
        check.number("separation", rule="must be >= 0", test=lambda v: v >= 0)
        check.number("delay_levels", rule="must be >= 0", test=lambda v: v >= 0)
        check.number("delay_trigger", rule="must be in [0, 1]", test=lambda v: 0 <= v <= 1)
        check.flag("field_reuse")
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
        self._fields = GeodesicFields(self.tracking.path_grid, params.rho_obstacle)
        self._clearance_cache: tuple[OccupancyGrid, OccupancyGrid] | None = None
        self._capacity_cache: tuple[np.ndarray, int, np.ndarray] | None = None
        self._z: np.ndarray | None = None
        self._followed_means: np.ndarray | None = None  # the means of the last target PDF
        self._steps = 0
        self._duals: np.ndarray | None = None  # the components' potentials of the last solve
        self._sent: np.ndarray | None = None  # where the last step sent the robots
        self._start: np.ndarray | None = None  # where the last step started
        self._delays = (
            DelayMap(
                self.tracking.delay_levels, min(1.0, params.step_length / self._fields.resolution)
            )
            if self.tracking.delay_levels > 0
            else None
        )
        #: the held-back shares, when delay pricing starts and their peak
        self.queue = QueueWatch(self.tracking.delay_trigger if self._delays is not None else None)
        self.assignment: np.ndarray | None = None
        self.n_switches = 0
        self.total_switches = 0
        self.n_repricings = 0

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
        capacity = self._capacities(target.weights, n)
        assignment = np.full(n, -1, dtype=np.intp)
        if scouts is not None and np.any(scouts):
            _serve_scouts(assignment, self._fields.table, mean_rows, capacity, cells, scouts)
            capacity = np.where(scouts, 0, capacity)
        rest = np.flatnonzero(assignment < 0)
        assignment[rest] = self._transport(cells[rest], kept[rest], capacity, mean_rows)
        self.n_switches = int(np.count_nonzero((kept >= 0) & (assignment != kept)))
        self.total_switches += self.n_switches
        return assignment

    def _capacities(self, weights: np.ndarray, n: int) -> np.ndarray:
        """:func:`component_capacities`, kept while the weights and N stay the same (most
        steps of a planned segment), read-only."""
        cached = self._capacity_cache
        if cached is not None and cached[1] == n and np.array_equal(cached[0], weights):
            return cached[2]
        capacity = component_capacities(weights, n)
        capacity.setflags(write=False)
        self._capacity_cache = (np.array(weights), n, capacity)
        return capacity

    def _transport(
        self, cells: np.ndarray, kept: np.ndarray, capacity: np.ndarray, mean_rows: np.ndarray
    ) -> np.ndarray:
        """Each robot's component by the exact group transport (module notes)."""
        n, n_comp = cells.shape[0], capacity.size
        key = cells * (n_comp + 1) + (kept + 1)
        # one stable sort gives the groups, their sizes and the robots in group order
        order = np.argsort(key, kind="stable")
        sorted_key = key[order]
        starts_group = np.ones(n, dtype=bool)
        np.not_equal(sorted_key[1:], sorted_key[:-1], out=starts_group[1:])
        first = np.flatnonzero(starts_group)
        groups = sorted_key[first]
        counts = np.empty_like(first)
        np.subtract(first[1:], first[:-1], out=counts[:-1])
        counts[-1] = n - first[-1]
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
        flat = flows.ravel()
        filled = np.flatnonzero(flat)  # (group, component) pairs with robots, in order
        comp_sorted = np.repeat(filled % n_comp, flat[filled])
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
            # a component of no capacity takes no robot: the transport without its column
            # has the same optima (and a smaller network for the simplex)
            filled = np.flatnonzero(capacity > 0)
            plan = np.zeros(cost.shape)
            plan[:, filled] = exact_transport_plan(
                counts, capacity[filled], cost[:, filled], equal_sums=True
            )
            return plan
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
        inflated = clearance_map(obstacle_map, self.params.clearance_cells, previous=cache)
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
        offset = np.einsum("nij,nj->ni", np.take(chol, assignment, axis=0), spread * self._z)
        return np.take(target.means, assignment, axis=0) + offset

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
        raw_cells = self._fields.cells(p)
        cells = self._fields.nearest_free(raw_cells)
        held = self._held_back(p)
        self.queue.record(held)
        self._price_delays(p, cells)
        mean_cells = self._fields.nearest_free(self._fields.cells(target_pdf.means))
        if self.tracking.field_reuse:
            mean_cells = self._fields.reused_sources(mean_cells)
        mean_rows = self._fields.rows(mean_cells)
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
        direction, reach, to_goal = self._directions(
            p, goal, target_pdf, (mean_rows, cells, raw_cells), assignment
        )
        direction = self._separated(p, direction, reach > 0.5 * self.params.step_length, held)
        # the paper's constant speed, as for target points (decision 12): a full step unless
        # the robot is within half a step of its target point
        ell = self.params.step_length
        steps = direction * np.where(reach > 0.5 * ell, ell, 0.0)[:, None]
        new, projected = project_steps(p, steps, self._clearance(obstacle_map))
        self._sent, self._start = new, p
        velocities = (new - p) / self.params.dt + 0.0
        moving = np.any(new != p, axis=1)
        before = float(to_goal.mean())
        after = float(_row_norms(goal - new).mean())
        return ControlStep(velocities, moving, new, int(projected.sum()), projected, before, after)

    def _separated(
        self, p: np.ndarray, direction: np.ndarray, moving: np.ndarray, held: np.ndarray
    ) -> np.ndarray:
        """The moving robots' unit directions turned away from their neighbours within
        ``rho_robot`` (separation steering, :class:`TrackingParams`); shape (N, 2).

        Each neighbour at distance d pushes with its unit offset times ``1 - d / rho_robot``.
        A robot the safety layer held back at the last step (it is not where this law sent
        it) takes the whole push of every neighbour. Any other robot takes a neighbour's
        push only while the two close in, weighted by the closing speed
        (``-(p_i - p_j) . (u_i - u_j) / d``, u the unit direction of a moving robot and 0 for
        one that stays, capped at 1), and only its part across the robot's own heading, so
        robots moving along together are not jostled (docs/decisions.md, "the transport
        law steers moving robots apart").
        """
        weight, radius = self.tracking.separation, self.params.rho_robot
        if weight == 0 or p.shape[0] < 2:
            return direction
        pairs = cKDTree(p).query_pairs(radius, output_type="ndarray")
        if pairs.size == 0:
            return direction
        i, j = pairs[:, 0], pairs[:, 1]
        offset = np.take(p, i, axis=0) - np.take(p, j, axis=0)  # (take: a fast gather)
        dist = _row_norms(offset)
        keep = dist > 0
        if not keep.all():  # robots at one point push each other nowhere
            i, j, offset, dist = i[keep], j[keep], offset[keep], dist[keep]
        push = offset * ((1.0 - dist / radius) / dist)[:, None]
        velocity = direction * moving[:, None]
        closing = -_row_dots(offset, np.take(velocity, i, axis=0) - np.take(velocity, j, axis=0))
        closing /= dist
        n = p.shape[0]
        # each pair's push summed per robot, both coordinates in one bincount (the same
        # sums, in the same order, as one bincount per coordinate)
        at_i = (2 * i[:, None] + _COORDINATES).ravel()
        at_j = (2 * j[:, None] + _COORDINATES).ravel()

        def summed(pair_push: np.ndarray) -> np.ndarray:
            flat = pair_push.ravel()
            added = np.bincount(at_i, flat, minlength=2 * n)
            added -= np.bincount(at_j, flat, minlength=2 * n)
            return added.reshape(n, 2)

        closing_push = summed(push * np.clip(closing, 0.0, 1.0)[:, None])
        across = closing_push - _row_dots(closing_push, direction)[:, None] * direction
        away = np.where(held[:, None], summed(push), across) if held.any() else across
        steered = direction + weight * away
        norm = _row_norms(steered)
        unit = np.where(norm[:, None] > 0, steered / np.maximum(norm, 1e-300)[:, None], 0.0)
        return np.where(moving[:, None], unit, direction)

    @property
    def pricing_from(self) -> int | None:
        """The step from which delay pricing runs (``delay_trigger``; None: not yet, or
        never)."""
        return self.queue.started

    def _price_delays(self, p: np.ndarray, cells: np.ndarray) -> None:
        """Fold the last step's achieved fractions into the delay map and let the fields
        price it (delay pricing, :mod:`adoc_cvx.control.delays`); nothing before
        ``delay_trigger`` is met, on the first step, when N changed or with ``delay_levels``
        0."""
        if self._delays is None or self.pricing_from is None:
            return
        start, sent = self._start, self._sent
        if start is None or start.shape != p.shape:
            moved, fraction = np.zeros(p.shape[0], dtype=bool), np.zeros(0)
        else:
            moved, fraction = achieved_fractions(start, sent, p)
        levels = self._delays.observe(cells[moved], fraction, self._fields.n_cells)
        self.n_repricings += self._fields.price(levels)

    def _held_back(self, p: np.ndarray) -> np.ndarray:
        """Robots more than ``_HELD_BACK_KM`` from where the last step sent them (the safety
        layer shortened their step), shape (N,); none on the first step or when N changed."""
        sent = self._sent
        if sent is None or sent.shape != p.shape:
            return np.zeros(p.shape[0], dtype=bool)
        return np.any(np.abs(p - sent) > _HELD_BACK_KM, axis=1)

    def _directions(self, p, goal, target, located, assignment):
        """Unit directions, the distance a robot may cover toward its goal this step (its
        straight-line distance to the goal when it goes straight, else unlimited) and that
        straight-line distance; ``located`` = (the components' table rows, the robots' free
        cells, the robots' cells)."""
        mean_rows, cells, raw_cells = located
        delta = goal - p
        length = _row_norms(delta)
        # go straight where the next stretch is clear and no wall forces a detour
        robot_rows = mean_rows[assignment]
        geodesic = self._fields.table[robot_rows, cells]
        to_mean = _row_norms(np.take(target.means, assignment, axis=0) - p)
        no_detour = geodesic <= _DETOUR_RATIO * to_mean + 2.0 * self._fields.res
        straight = no_detour & self._fields.line_of_sight(
            p, goal, _LINE_OF_SIGHT_KM, check=no_detour, cells=raw_cells
        )
        direction = np.where(length[:, None] > 0, delta / np.maximum(length, 1e-300)[:, None], 0)
        reach = np.where(straight, length, math.inf)
        around = np.flatnonzero(~straight)
        if around.size:
            p_around = np.take(p, around, axis=0)
            ways, stuck = self._fields.waypoints(
                p_around, robot_rows[around], cells=raw_cells[around]
            )
            ways[stuck] = goal[around[stuck]]
            d = ways - p_around
            norm = _row_norms(d)
            unit = d / np.maximum(norm, 1e-300)[:, None]
            direction[around] = np.where(norm[:, None] > 0, unit, 0.0)
            reach[around[stuck]] = length[around[stuck]]
        return direction, reach, length


_COORDINATES = np.array([0, 1])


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
    scout = np.flatnonzero(scouts)  # a handful of scout components
    # every scout's robots by distance (inf last; ties by index), sorted in one call: the
    # free robots in that order are those a sort of the free robots alone gives
    distances = table[mean_rows[scout][:, None], cells[None, :]]
    orders = np.argsort(distances, axis=1, kind="stable")
    for c, order in zip(scout, orders, strict=True):
        if capacity[c] > 0:
            free = order[assignment[order] < 0]  # robots no other scout took
            assignment[free[: int(capacity[c])]] = c
