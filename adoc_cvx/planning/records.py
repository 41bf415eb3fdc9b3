r"""What one replan of :class:`~adoc_cvx.planning.ADOCPlanner` did: :class:`ReplanRecord`."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from adoc_cvx.ot import StepLPResult

__all__ = ["ReplanRecord", "REPLAN_REASONS", "lp_cost_terms"]

REPLAN_REASONS = ("initial", "scheduled", "map_change", "map_cheaper", "restart")


@dataclass(frozen=True)
class ReplanRecord:
    r"""One replan of :class:`ADOCPlanner` (Algorithm 1, lines 4--11).

    Attributes
    ----------
    step : int
        k at which the plan was made.
    reason : {"initial", "scheduled", "map_change", "map_cheaper", "restart"}
    n_active_nodes : int
        :math:`|\mathcal{I}_k|` of (51).
    n_components : int
        :math:`N_k`, components of the PDF planned from.
    n_target_components : int
        Components of :math:`\hat\varphi^*_{k+T_k}` after pruning.
    n_steps : int
        :math:`T_k`.
    distance : float
        :math:`\tilde d(\varphi_k, \hat\varphi^*_{k+T_k})` from the pruned coupling, km.
    objective : float
        Optimal value of LP (48): stage cost plus :math:`\tilde{\mathcal{V}}_k`.
    stage_cost : float
        :math:`\sum \mathcal{L}_k^{\iota j} \hat\pi_k(\iota, j)`.
    value_bound : float
        :math:`\tilde{\mathcal{V}}_k = \sum \tilde{\mathcal{L}}^{j\jmath}\tilde\pi_k(j,
        \jmath)`, the upper bound (31) of Theorem 1 (the predicted cost to go).
    solver, status : str
        As reported by :func:`~adoc_cvx.transport.solve_transport_lp`.
    obstacle_mass : float
        :math:`\langle \hat\varphi^*_{k+T_k}, m_k\rangle`.
    max_obstacle_mass : float
        Largest :math:`\langle \varphi_{k+l}, m_k\rangle` over the planned steps.
    obstacle_bound_exceeded : bool
        ``max_obstacle_mass > obstacle_mass_bound``: the plan could not avoid known
        obstacles (also logged as a warning).
    pruned_mass : float
        Coupling mass moved by pruning.
    reaches_goal : bool
        The target is :math:`\varphi_f` within ``goal_tolerance``.
    time_edge_costs_s, time_stage_costs_s, time_shortest_paths_s, time_lp_s, time_total_s : float
        Wall times: roadmap cost update, stage costs (37), cost to go (30), LP (48), all.
    exploring : bool
        Planned on the exploration costs (:mod:`adoc_cvx.planning.exploration`): the goal was
        cut off in :math:`m_k`, and obstacles known only from the prior were passable.
    """

    step: int
    reason: str
    n_active_nodes: int
    n_components: int
    n_target_components: int
    n_steps: int
    distance: float
    objective: float
    stage_cost: float
    value_bound: float
    solver: str
    status: str
    obstacle_mass: float
    max_obstacle_mass: float
    obstacle_bound_exceeded: bool
    pruned_mass: float
    reaches_goal: bool
    time_edge_costs_s: float
    time_stage_costs_s: float
    time_shortest_paths_s: float
    time_lp_s: float
    time_total_s: float
    exploring: bool = False


def lp_cost_terms(result: StepLPResult, stage: np.ndarray, ctg: np.ndarray) -> tuple[float, float]:
    r"""The two terms of LP (48)'s objective, as recorded in :class:`ReplanRecord`.

    Parameters
    ----------
    result : StepLPResult
    stage : ndarray, shape (N_k, J)
        The stage costs the LP was solved with.
    ctg : ndarray, shape (J, L)
        The cost to go the LP was solved with.

    Returns
    -------
    stage_cost : float
        :math:`\sum \mathcal{L}\hat\pi_k`.
    value_bound : float
        :math:`\tilde{\mathcal{V}}_k = \sum \tilde{\mathcal{L}}\tilde\pi_k` (31).
    """
    stage_cost = float(np.sum(result.plan[result.plan > 0] * stage[result.plan > 0]))
    to_goal = result.plan_to_goal > 0
    value_bound = float(np.sum(result.plan_to_goal[to_goal] * ctg[to_goal]))
    return stage_cost, value_bound


def flag_obstacle_mass(step_mass: np.ndarray, bound: float, step: int, *, warned: bool) -> bool:
    """Whether a planned PDF's obstacle mass exceeds ``bound``; logged on
    ``"adoc_cvx.planning"`` as a warning unless ``warned``, else at INFO.

    The bound is a report, not a constraint of LP (48): the edge costs price obstacle mass
    against distance (``planner.obstacle_weight``), so plans through narrow gaps exceed it,
    and every record carries the flag anyway.
    """
    max_mass = float(step_mass.max())
    exceeded = max_mass > bound
    if exceeded:
        logging.getLogger("adoc_cvx.planning").log(
            logging.INFO if warned else logging.WARNING,
            "step %d: the plan puts obstacle mass %.3g on known obstacles, above "
            "planner.obstacle_mass_bound = %.3g (at planned step %d of %d; the edge costs "
            "trade it against distance); later violations are logged at INFO and flagged "
            "in the replan records",
            step,
            max_mass,
            bound,
            int(step_mass.argmax()) + 1,
            step_mass.shape[0],
        )
    return exceeded
