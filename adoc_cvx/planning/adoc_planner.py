r"""The ADOC macroscopic planner: Algorithm 1, lines 3--14.

At a replan (step k) the planner

1. brings the roadmap's edge costs up to the map :math:`m_k` (only near the change);
2. computes the stage costs :math:`\mathcal{L}_k^{\iota, j}` (37) from every component of
   the current PDF :math:`\varphi_k` to the components :math:`j \in \mathcal{I}_k^\iota`
   (47), ``inf`` elsewhere;
3. takes the cost to go :math:`\tilde{\mathcal{L}}_k^{j, \jmath}` (30) from the roadmap's
   shortest paths;
4. solves the LP (48) with :func:`adoc_cvx.ot.solve_transport_lp`;
5. forms :math:`\hat\varphi^*_{k+T_k}` by (44) from the LP's coupling, pruned;
6. sets :math:`T_k = \lceil d(\varphi_k, \hat\varphi^*_{k+T_k}) / D\rceil` and returns, one
   step at a time, the displacement interpolants
   :math:`\varphi_{k+l} = \sum_{\iota, j} \pi(\iota, j)\, g_{\iota j}(l / T_k)` (52), a
   mixture with one component per coupled pair; at :math:`l = T_k` the pairs that share a
   target are merged back into :math:`\hat\varphi^*_{k+T_k}` of (44).

A replan happens at the first step, when the segment is used up (:math:`l = T_k`), and --
with ``replan_on_map_change`` -- as soon as a map change raises the obstacle cost of the
rest of the segment being followed. Once the planned PDF has reached :math:`\varphi_f`
(all mass on goal components, WG distance at most ``goal_tolerance``) the planner returns
:math:`\varphi_f` for ever (the absorbing state :math:`\varphi_T` of Section III).

Symbols
-------
=============================================  ===========================================
paper                                          code
=============================================  ===========================================
:math:`\varphi_k`, :math:`N_k`                 the current planned (or measured) PDF
:math:`\mathcal{I}_k^\iota`, (47)              ``TransportCosts.active`` rows
:math:`\mathcal{I}_k`, (51)                    columns of the LP; ``n_active_nodes``
:math:`\mathcal{L}_k^{\iota, j}`, (37)         ``stage_cost`` (from ``Roadmap.transport_costs``)
:math:`\tilde{\mathcal{L}}_k^{j, \jmath}`, (30)  ``Roadmap.cost_to_go``
:math:`\hat\pi_k^*`, (48)                      ``StepLPResult.plan``
:math:`\tilde{\mathcal{V}}_k`, (31)            ``ReplanRecord.value_bound``
:math:`\hat\varphi^*_{k+T_k}`, (44)            the segment's target
:math:`T_k`, :math:`D`, (52)                   ``ReplanRecord.n_steps``, ``step_length``
=============================================  ===========================================

Decisions (docs/decisions.md, "planning"):

* stage costs follow the edge-cost rule
* staying costs one step
* pruning keeps the source marginal exact
* T_k from the LP coupling
* obstacle bound warns once per run
* replan when a map change raises the cost
* unreachable goals raise
* prior obstacles are beliefs; explore before "unreachable"
* "unreachable" is decided on the cells of the sensed obstacles
* finishing and the absorbing state
* checked part of Corollary 2.1
* an inexact LP solve is re-solved exactly
"""

from __future__ import annotations

import logging
import time

import numpy as np

from adoc_cvx.exceptions import SolverError, UnreachableGoalError
from adoc_cvx.mapping import MapUpdate
from adoc_cvx.ot import EMD, GMM, StepLPResult, solve_transport_lp, wg_distance
from adoc_cvx.planning.cost_to_go import check_reachable, goal_list
from adoc_cvx.planning.edge_costs import TransportCosts
from adoc_cvx.planning.pacing import coupling_distance, segment_length, segment_steps
from adoc_cvx.planning.params import PlannerParams
from adoc_cvx.planning.pruning import plan_stalls, prune_coupling
from adoc_cvx.planning.records import ReplanRecord, flag_obstacle_mass, lp_cost_terms
from adoc_cvx.planning.replanning import _Replanning
from adoc_cvx.planning.roadmap import Roadmap
from adoc_cvx.planning.segments import _Segment, goal_pairs, interpolate_pairs, merged_target
from adoc_cvx.world import OccupancyGrid

__all__ = ["ADOCPlanner"]

logger = logging.getLogger("adoc_cvx.planning")


class ADOCPlanner(_Replanning):
    r"""ADOC's macroscopic planner (Algorithm 1, lines 3--14) over a :class:`Roadmap`.

    Parameters
    ----------
    roadmap : Roadmap
    goal : GMM
        :math:`\varphi_f`; its components must be the roadmap's goal components (its
        weights are the ones planned for).
    params : PlannerParams, optional
        The planner's options (default: the roadmap's ``params``); its ``d_th`` and
        ``step_length`` must be the roadmap's. The planner reads ``step_length`` (D of (52),
        km), ``d_th`` (threshold of the active sets (47)), ``prune`` (weights below this are
        dropped, Section VI after (44); 0 drops only zeros), ``solver``, ``solver_options``
        and ``fallback_solvers`` (the LP (48), see :func:`adoc_cvx.ot.available_solvers`),
        ``replan_on_map_change``, ``obstacle_mass_bound`` (bound on
        :math:`\langle\varphi_{k+l}, m_k\rangle` of the planned PDFs; exceeding it is
        flagged and logged), ``goal_tolerance`` (WG distance, km, under which a target on the
        goal components counts as :math:`\varphi_f`; None: ``step_length``),
        ``stay_penalty`` (extra cost of staying on a node; None: the transport term of a
        step of ``step_length``), ``replan_tolerance`` (increase of the remaining segment's
        summed obstacle mass that triggers a ``"map_change"`` replan) and ``pace``,
        ``pace_quantile``, ``pace_max_speedup`` (the rule for :math:`T_k`, module notes).

    Attributes
    ----------
    records : list of ReplanRecord
    finished : bool
        The planned PDF has reached :math:`\varphi_f`.
    step : int
        k, the number of targets returned since :meth:`reset`.
    """

    def __init__(
        self,
        roadmap: Roadmap,
        goal: GMM,
        params: PlannerParams | None = None,
    ) -> None:
        if not isinstance(roadmap, Roadmap):
            raise TypeError(f"roadmap must be a Roadmap, got {type(roadmap).__name__}")
        if not isinstance(goal, GMM):
            raise TypeError(f"goal must be a GMM, got {type(goal).__name__}")
        if (
            goal.n_components != roadmap.n_goal
            or not np.allclose(goal.means, roadmap.goal.means, rtol=0, atol=1e-12)
            or not np.allclose(goal.covariances, roadmap.goal.covariances, rtol=0, atol=1e-12)
        ):
            raise ValueError(
                "goal components differ from the roadmap's goal components "
                f"({goal.n_components} vs {roadmap.n_goal}); build the roadmap with this goal"
            )
        params = roadmap.params if params is None else params
        if not isinstance(params, PlannerParams):
            raise TypeError(f"params must be a PlannerParams, got {type(params).__name__}")
        if (params.d_th, params.step_length) != (roadmap.d_th, roadmap.step_length):
            raise ValueError(
                f"params.d_th = {params.d_th} and params.step_length = {params.step_length} "
                f"must be the roadmap's ({roadmap.d_th}, {roadmap.step_length}): build the "
                "roadmap with the same PlannerParams"
            )
        self.params = params
        self.solver = params.solver
        # the exact network simplex ends the chain: LP (48) is a transport problem, so an
        # interior-point solve that ends inexact is re-solved exactly (module notes)
        chain = params.fallback_solvers
        if params.solver != EMD and EMD not in chain:
            chain = (*chain, EMD)
        self.fallback_solvers = chain
        self.solver_options = dict(params.solver_options)
        self.roadmap = roadmap
        self.goal = goal
        self.step_length = params.step_length
        self.d_th = params.d_th
        self.prune = params.prune
        self.replan_on_map_change = params.replan_on_map_change
        self.obstacle_mass_bound = params.obstacle_mass_bound
        tolerance, penalty = params.goal_tolerance, params.stay_penalty
        self.goal_tolerance = self.step_length if tolerance is None else tolerance
        if penalty is None:  # the transport term of one step
            penalty = float(roadmap.transport_term(np.array(self.step_length**2)))
        self.stay_penalty = penalty
        self.replan_tolerance = params.replan_tolerance
        self.pace = params.pace
        self.pace_quantile = params.pace_quantile
        self.pace_max_speedup = params.pace_max_speedup
        self.records: list[ReplanRecord] = []
        self._bound_warned = False
        self.finished = False
        self.step = 0
        self._initial: GMM | None = None
        self._current: GMM | None = None
        self._segment: _Segment | None = None
        self._offset = 0  # l of Algorithm 1
        self._check: tuple[OccupancyGrid, int, bool] | None = None
        self._exploring = False  # the segment was planned on the exploration costs
        self._probing = False  # ... on the sensed obstacles with soft walls (the probe)
        self._sensed: tuple[OccupancyGrid, OccupancyGrid, OccupancyGrid] | None = None
        self._goal_pairs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._lowered: tuple[OccupancyGrid, bool] | None = None
        self._belief_term: tuple[OccupancyGrid, float] | None = None
        #: the map the last segment is followed on (:math:`m_k` without the belief-only or
        #: doubted cells, module notes of :mod:`adoc_cvx.planning.exploration`)
        self.route_map: OccupancyGrid | None = None

    # ------------------------------------------------------------------ public API

    def reset(self, initial: GMM, obstacle_map: OccupancyGrid) -> None:
        """Start a new run from :math:`\\varphi_0` = ``initial`` (k = 0).

        Parameters
        ----------
        initial : GMM
        obstacle_map : OccupancyGrid
            :math:`m_0` (the costs are brought up to it at the first replan).
        """
        if not isinstance(initial, GMM) or initial.dim != 2:
            raise TypeError("initial must be a two-dimensional GMM")
        if not isinstance(obstacle_map, OccupancyGrid):
            raise TypeError(
                f"obstacle_map must be an OccupancyGrid, got {type(obstacle_map).__name__}"
            )
        self._initial = initial
        self._current = initial
        self._segment = None
        self._offset = 0
        self._check = None
        self.records = []
        self.finished = False
        self.step = 0
        self._bound_warned = False
        self._exploring = self._probing = False
        self._goal_pairs = self._lowered = self._belief_term = None
        self.roadmap.set_belief(None)
        self.roadmap.set_hard_walls(True)

    def restart(self, start: GMM) -> None:
        """Plan again from ``start`` (e.g. the measured robot PDF) at the next
        :meth:`next_target` call, keeping the step count and the records.

        Used by the simulator when the planned PDF has reached :math:`\varphi_f` but the
        robots have not (Algorithm 1 loops while :math:`\varphi_k \ne \varphi_f`).
        """
        if self._initial is None:
            raise RuntimeError("call reset(initial, obstacle_map) before restart")
        if not isinstance(start, GMM) or start.dim != 2:
            raise TypeError("start must be a two-dimensional GMM")
        self._current = start
        self._segment = None
        self._offset = 0
        self._check = None
        self.finished = False
        self._restarted = True

    @property
    def current(self) -> GMM | None:
        """:math:`\\varphi_k`: the PDF last returned (the initial one before the first step)."""
        return self._current

    @property
    def segment_steps(self) -> int:
        """:math:`T_k` of the segment being followed (0 before the first plan)."""
        return 0 if self._segment is None else self._segment.n_steps

    @property
    def target(self) -> GMM | None:
        """:math:`\\hat\\varphi^*_{k+T_k}` of the segment being followed."""
        return None if self._segment is None else self._segment.target

    def replan_due(self, obstacle_map: OccupancyGrid, map_update: MapUpdate | None = None) -> bool:
        """Whether the next :meth:`next_target` call with these arguments replans.

        Lets a caller build a measured PDF only when it will be used.
        """
        return self._replan_reason(self._plan_map(obstacle_map, map_update), map_update) is not None

    def next_target(
        self,
        obstacle_map: OccupancyGrid,
        map_update: MapUpdate | None = None,
        measured: GMM | None = None,
    ) -> GMM:
        r"""The planned PDF :math:`\hat\varphi^*_{k+1}` for the current step k (then k += 1).

        Parameters
        ----------
        obstacle_map : OccupancyGrid
            :math:`m_k`.
        map_update : MapUpdate, optional
            What the last sensing step changed. The planner compares grids itself (changes
            made between replans accumulate correctly); it reads the update's
            ``belief_only`` cells and ``prior_confidence`` to explore (module notes).
        measured : GMM, optional
            The robots' actual distribution; used instead of the planned :math:`\varphi_k`
            if this call replans.

        Returns
        -------
        GMM

        Raises
        ------
        UnreachableGoalError
            If goal components cannot be reached (named in the message).
        SolverError
            If LP (48) fails for another reason.
        """
        if self._initial is None:
            raise RuntimeError("call reset(initial, obstacle_map) before next_target")
        if measured is not None and not isinstance(measured, GMM):
            raise TypeError(f"measured must be a GMM or None, got {type(measured).__name__}")
        if not self.finished:
            reason = self._replan_reason(self._plan_map(obstacle_map, map_update), map_update)
            if reason is not None:
                start = measured if measured is not None else self._current
                self._replan(start, obstacle_map, reason, map_update)
        self.route_map = self._plan_map(obstacle_map, map_update)
        self.step += 1
        self._check = None
        if self.finished:
            self._current = self.goal
            return self.goal
        seg = self._segment
        self._offset += 1
        if self._offset >= seg.n_steps:
            pdf = seg.target
            if seg.reaches_goal:
                self.finished = True
                pdf = self.goal
        else:
            i = self._offset - 1
            pdf = GMM(seg.weights, seg.means[i], seg.covariances[i], normalize=True)
        self._current = pdf
        return pdf

    # ------------------------------------------------------------------ replanning

    def _plan(
        self, start: GMM, obstacle_map: OccupancyGrid, reason: str, *, exploring: bool
    ) -> None:
        """Algorithm 1, lines 4--11: plan a new segment from ``start`` under ``obstacle_map``."""
        t_start = time.perf_counter()
        self.roadmap.update_costs(obstacle_map)  # edge costs (42)/(52) under m_k
        t_edges = time.perf_counter()

        if self._at_goal(start):
            self.finished = True
            return

        costs, cols = self._stage_costs(start)
        t_stage = time.perf_counter()

        ctg = self.roadmap.cost_to_go(cols)  # (30)
        t_paths = time.perf_counter()

        result, stage, ctg, cols = self._solve_lp(start, costs.cost, ctg, cols)
        t_lp = time.perf_counter()

        plan, pruned_mass = self._pruned_coupling(result, start, costs.node_match, cols)
        segment, distance, step_mass, exceeded = self._new_segment(
            start, plan, cols, costs.w2_squared, obstacle_map
        )
        self._segment = segment
        self._offset = 0
        self._goal_pairs = goal_pairs(result.plan_to_goal, cols, ctg)
        self._lowered = None
        stage_cost, value_bound = lp_cost_terms(result, stage, ctg)
        t_end = time.perf_counter()
        record = ReplanRecord(
            step=self.step,
            reason=reason,
            n_active_nodes=int(costs.active.any(axis=0).sum()),
            n_components=start.n_components,
            n_target_components=segment.target.n_components,
            n_steps=segment.n_steps,
            distance=distance,
            objective=float(result.objective),
            stage_cost=stage_cost,
            value_bound=value_bound,
            solver=result.solver,
            status=result.status,
            obstacle_mass=float(step_mass[-1]),
            max_obstacle_mass=float(step_mass.max()),
            obstacle_bound_exceeded=bool(exceeded),
            pruned_mass=pruned_mass,
            reaches_goal=segment.reaches_goal,
            time_edge_costs_s=t_edges - t_start,
            time_stage_costs_s=t_stage - t_edges,
            time_shortest_paths_s=t_paths - t_stage,
            time_lp_s=t_lp - t_paths,
            time_total_s=t_end - t_start,
            exploring=exploring,
        )
        self.records.append(record)
        logger.debug("replan %s", record)

    def _stage_costs(self, start: GMM) -> tuple[TransportCosts, np.ndarray]:
        """Stage costs (37) from every component of ``start`` on the active sets (47), a stay
        on a node (collocation or goal), or a move to a node shorter than half a step,
        charged ``stay_penalty``; and the columns J that some component may move to."""
        roadmap = self.roadmap
        costs = roadmap.transport_costs(start.means, start.covariances, d_th=self.d_th)
        stage = costs.cost
        match = costs.node_match
        stays = np.flatnonzero(match >= 0)
        stage[stays, match[stays]] += self.stay_penalty
        # a move shorter than half a step is a stay too (it takes a step and the robots do not
        # move: the tracking law holds a target within half a step); without the charge a
        # component just off a node "moves onto it" for ever (decision "staying costs one step")
        # (an exact stay has W2 = 0 and is charged above)
        near = (costs.w2_squared > 0) & (costs.w2_squared < (0.5 * self.roadmap.step_length) ** 2)
        stage[near] += self.stay_penalty
        cols = np.flatnonzero(np.isfinite(stage).any(axis=0))
        return costs, cols

    def _solve_lp(
        self, start: GMM, stage: np.ndarray, ctg: np.ndarray, cols: np.ndarray
    ) -> tuple[StepLPResult, np.ndarray, np.ndarray, np.ndarray]:
        """LP (48) over the columns ``cols`` that lead to some goal; returns the result and
        the stage costs, cost to go and columns it was solved on.

        Raises
        ------
        UnreachableGoalError
            Some goal (or some source) has no admissible route, or the LP is infeasible.
        """
        check_reachable(start, self.goal, stage[:, cols], ctg)
        useful = np.isfinite(ctg).any(axis=1)
        cols, ctg = cols[useful], ctg[useful]
        stage = stage[:, cols]
        try:
            result = solve_transport_lp(
                start.weights,
                self.goal.weights,
                stage,
                ctg,
                solver=self.solver,
                solver_options=self.solver_options,
                fallback_solvers=self.fallback_solvers,
            )
        except SolverError as exc:
            if exc.status == "infeasible":
                everything = range(self.goal.n_components)
                raise UnreachableGoalError(
                    "the goal mixture cannot be reached from the current PDF: LP (48) is "
                    f"infeasible ({exc}); goal components {goal_list(self.goal, everything)}",
                    goal_indices=tuple(everything),
                ) from exc
            raise
        return result, stage, ctg, cols

    def _pruned_coupling(
        self, result: StepLPResult, start: GMM, match: np.ndarray, cols: np.ndarray
    ) -> tuple[np.ndarray, float]:
        """The LP's coupling pruned (module notes), again at ``prune * 1e-3`` if pruning undid
        every move; raises SolverError (``status="stalled"``) if the plan still stands still."""
        plan, pruned_mass = prune_coupling(result.plan, start.weights, self.prune)
        if plan_stalls(plan, match, cols):
            # pruning undid every move the LP made; keep the small moves this time
            plan, pruned_mass = prune_coupling(result.plan, start.weights, self.prune * 1e-3)
            if plan_stalls(plan, match, cols):
                raise SolverError(
                    f"step {self.step}: the planned PDF does not move (LP objective "
                    f"{result.objective:.6g}) and is not the goal PDF; the plan stalls",
                    status="stalled",
                    solver=result.solver,
                )
        return plan, pruned_mass

    def _new_segment(
        self,
        start: GMM,
        plan: np.ndarray,
        cols: np.ndarray,
        w2sq_all: np.ndarray,
        obstacle_map: OccupancyGrid,
    ) -> tuple[_Segment, float, np.ndarray, bool]:
        """The segment of the pruned coupling ``plan`` (N_k, |cols|): its pairs, T_k by the
        pace rule, the interpolated PDFs (52) and the merged target (44).

        Returns
        -------
        segment : _Segment
        distance : float
            :math:`\\tilde d` of the coupling, km.
        step_mass : ndarray, shape (T_k,)
            :math:`\\langle \\varphi_{k+l}, m_k\\rangle` of the planned PDFs.
        exceeded : bool
            ``max(step_mass) > obstacle_mass_bound`` (logged).
        """
        rows, pick = np.nonzero(plan)
        weights = plan[rows, pick]
        nodes = cols[pick]
        w2sq = w2sq_all[rows, nodes]
        distance = coupling_distance(weights, w2sq)
        length = segment_length(
            self.pace,
            weights,
            w2sq,
            distance,
            quantile=self.pace_quantile,
            max_speedup=self.pace_max_speedup,
        )
        n_steps = segment_steps(length, self.step_length)
        means, covs, masses = interpolate_pairs(start, rows, nodes, n_steps, self.roadmap)
        target = merged_target(nodes, weights, self.roadmap)
        step_mass = masses @ weights
        exceeded = self._flag_obstacle_mass(step_mass)
        segment = _Segment(
            start_step=self.step,
            n_steps=n_steps,
            weights=weights,
            nodes=nodes,
            means=means,
            covariances=covs,
            masses=masses,
            target=target,
            reaches_goal=self._at_goal(target),
            obstacle_map=obstacle_map,
        )
        return segment, distance, step_mass, exceeded

    def _flag_obstacle_mass(self, step_mass: np.ndarray) -> bool:
        """Whether a planned PDF exceeds ``obstacle_mass_bound`` (logged: module notes)."""
        exceeded = flag_obstacle_mass(
            step_mass, self.obstacle_mass_bound, self.step, warned=self._bound_warned
        )
        self._bound_warned |= exceeded
        return exceeded

    def _at_goal(self, pdf: GMM) -> bool:
        """All components are goal components, and d(pdf, goal) <= goal_tolerance or every
        goal weight is within ``prune`` of its target."""
        match = self.roadmap.match_nodes(pdf.means, pdf.covariances)
        if np.any(match < 0) or not self.roadmap.node_is_goal[match].all():
            return False
        weights = np.bincount(
            match - self.roadmap.n_collocation,
            weights=pdf.weights,
            minlength=self.goal.n_components,
        )
        if np.abs(weights - self.goal.weights).max() <= self.prune:
            return True  # within the pruning tolerance: a correction would be pruned away
        return wg_distance(pdf, self.goal, solver=EMD).distance <= self.goal_tolerance
