r"""The segment an :class:`~adoc_cvx.planning.ADOCPlanner` follows between two replans.

A segment interpolates every coupled pair (source component :math:`\iota` of
:math:`\varphi_k`, target node :math:`j`) of the pruned LP coupling by McCann interpolation,
:math:`\varphi_{k+l} = \sum_{\iota, j} \pi(\iota, j)\, g_{\iota j}(l / T_k)` (52), with
the obstacle mass of every planned Gaussian under the map of the plan. A map change "raises
the cost of the segment" when the summed obstacle mass of the remaining planned PDFs under
the new map exceeds that under the map of the plan by more than ``replan_tolerance``, or (with
``block_occupied_paths``) a remaining planned mean now lies in an occupied cell
(:func:`remaining_cost_raised`). A map change that frees cells "lowers the cost of the
segment" when the cost to go (30) of the segment's target nodes to the goal components,
under the LP's own coupling :math:`\tilde\pi_k` and the roadmap's costs on the new map,
drops by more than ``replan_gain`` times the predicted :math:`\tilde{\mathcal{V}}_k`
(:func:`cost_to_go_drop`).

Decisions (docs/decisions.md, "planning"):

* replan when a map change raises the cost
* replan when a map change lowers the cost to go
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adoc_cvx.ot import GMM, interpolate
from adoc_cvx.planning.edge_costs import _PAD_CELLS, changed_bbox
from adoc_cvx.planning.interpolants import _within
from adoc_cvx.planning.roadmap import Roadmap
from adoc_cvx.world import OccupancyGrid

__all__ = [
    "interpolate_pairs",
    "merged_target",
    "remaining_cost_raised",
    "goal_pairs",
    "cost_to_go_drop",
]


@dataclass
class _Segment:
    """The plan being followed: pairs (source component, target node) interpolated."""

    start_step: int
    n_steps: int
    weights: np.ndarray  # (P,)
    nodes: np.ndarray  # (P,) target node of each pair
    means: np.ndarray  # (T, P, 2) planned means at l = 1..T
    covariances: np.ndarray  # (T, P, 2, 2)
    masses: np.ndarray  # (T, P) obstacle masses under obstacle_map
    target: GMM
    reaches_goal: bool
    obstacle_map: OccupancyGrid


def interpolate_pairs(
    start: GMM, rows: np.ndarray, nodes: np.ndarray, n_steps: int, roadmap: Roadmap
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Planned Gaussians of every pair (component ``rows[p]`` of ``start`` -> node
    ``nodes[p]``) at l = 1..T, ending exactly on the nodes, and their obstacle masses under
    the roadmap's current map.

    Parameters
    ----------
    start : GMM
        :math:`\varphi_k`.
    rows, nodes : ndarray of int, shape (P,)
    n_steps : int
        :math:`T_k`.
    roadmap : Roadmap

    Returns
    -------
    means : ndarray, shape (T, P, 2)
    covariances : ndarray, shape (T, P, 2, 2)
    masses : ndarray, shape (T, P)
    """
    times = np.arange(1, n_steps + 1) / n_steps
    means, covs = interpolate(
        start.means[rows],
        start.covariances[rows],
        roadmap.node_means[nodes],
        roadmap.node_covariances[nodes],
        times,
    )
    means[-1] = roadmap.node_means[nodes]
    covs[-1] = roadmap.node_covariances[nodes]
    masses = roadmap.obstacle_masses(means.reshape(-1, 2), covs.reshape(-1, 2, 2))
    masses = masses.reshape(n_steps, -1)
    return means, covs, masses


def remaining_cost_raised(
    seg: _Segment,
    offset: int,
    obstacle_map: OccupancyGrid,
    roadmap: Roadmap,
    replan_tolerance: float,
) -> bool:
    """Does ``obstacle_map`` (same geometry as ``seg.obstacle_map``) raise the obstacle cost
    of the segment after its first ``offset`` steps?

    Only the planned Gaussians within ``support_sigmas`` standard deviations plus three cells
    of the changed box are re-evaluated.
    """
    bbox = changed_bbox(seg.obstacle_map, obstacle_map)
    if bbox is None:
        return False
    rest = slice(offset, seg.n_steps)
    means = seg.means[rest].reshape(-1, 2)
    covs = seg.covariances[rest].reshape(-1, 2, 2)
    weights = np.tile(seg.weights, seg.n_steps - offset)
    reach = (
        roadmap.support_sigmas * np.sqrt(np.linalg.eigvalsh(covs)[:, -1])
        + _PAD_CELLS * obstacle_map.resolution
    )
    near = _within(means, bbox, reach)
    if not near.any():
        return False
    if roadmap.block_occupied_paths:
        now = obstacle_map.is_occupied(means[near])
        before = seg.obstacle_map.is_occupied(means[near])
        if np.any(now & ~before):
            return True
    # <g, m_new - m_old> from the changed window: the masses are linear in the map
    change = roadmap.obstacle_mass_change(
        means[near], covs[near], seg.obstacle_map, obstacle_map, bbox
    )
    increase = float(np.dot(weights[near], change))
    return increase > replan_tolerance


def goal_pairs(
    plan_to_goal: np.ndarray, cols: np.ndarray, ctg: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    r"""The LP's coupling :math:`\tilde\pi_k` of target nodes to goal components, as pairs.

    Parameters
    ----------
    plan_to_goal : ndarray, shape (J, L)
        :math:`\tilde\pi_k` of :class:`~adoc_cvx.ot.StepLPResult`.
    cols : ndarray of int, shape (J,)
        The roadmap node of each row.
    ctg : ndarray, shape (J, L)
        The cost to go (30) the LP was solved with.

    Returns
    -------
    nodes, goals : ndarray of int, shape (P,)
        Node and goal-component index of every pair with positive weight.
    weights, cost_to_go : ndarray, shape (P,)
        :math:`\tilde\pi_k` and :math:`\tilde{\mathcal{L}}^{j, \jmath}` of each pair; their dot
        product is :math:`\tilde{\mathcal{V}}_k` (31).
    """
    rows, goals = np.nonzero(plan_to_goal > 0)
    return cols[rows], goals, plan_to_goal[rows, goals], ctg[rows, goals]


def cost_to_go_drop(
    roadmap: Roadmap,
    pairs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    obstacle_map: OccupancyGrid,
) -> tuple[float, float]:
    r"""How much the segment's predicted cost to go drops on ``obstacle_map``.

    The roadmap's edge costs are brought up to ``obstacle_map`` (incrementally, as a replan
    would) and the cost to go of the same pairs is read from the new shortest paths. Keeping
    the coupling makes the drop a lower bound on what a replan could save on the cost to go
    (the LP may also re-couple).

    Parameters
    ----------
    roadmap : Roadmap
    pairs : tuple
        :func:`goal_pairs` of the segment.
    obstacle_map : OccupancyGrid

    Returns
    -------
    drop, predicted : float
        :math:`\sum \tilde\pi (\tilde{\mathcal{L}}_{old} - \tilde{\mathcal{L}}_{new})` and
        :math:`\tilde{\mathcal{V}}_k` (31), both in the units of the edge costs.
    """
    nodes, goals, weights, old = pairs
    roadmap.update_costs(obstacle_map)
    table = roadmap.cost_to_go()
    new = table[nodes, goals]
    predicted = float(weights @ old)
    return predicted - float(weights @ new), predicted


def merged_target(nodes: np.ndarray, weights: np.ndarray, roadmap: Roadmap) -> GMM:
    r""":math:`\hat\varphi^*_{k+T_k}` of (44): the pairs' target nodes, the pairs that share a
    node merged (their weights summed).

    Parameters
    ----------
    nodes : ndarray of int, shape (P,)
        Target node of each pair.
    weights : ndarray, shape (P,)
    roadmap : Roadmap

    Returns
    -------
    GMM
        One component per distinct node, in node order; weights normalised.
    """
    target_nodes, inverse = np.unique(nodes, return_inverse=True)
    target_weights = np.bincount(inverse.reshape(-1), weights=weights)
    return GMM(
        target_weights,
        roadmap.node_means[target_nodes],
        roadmap.node_covariances[target_nodes],
        normalize=True,
    )
