r"""Exploration through obstacles known only from the prior (frontier exploration, Yamauchi
1997, on the roadmap).

An obstacle of :math:`m_k` that is occupied in the prior map and was never sensed is a
*belief* (:meth:`adoc_cvx.mapping.Mapper.belief_only_mask`), not an observation. When a
goal component is cut off in :math:`m_k`, the planner plans again on the **exploration
costs**: the roadmap's edges are priced and hard-blocked on the *sensed* map
:math:`m_k^s = m_k \setminus B` (:func:`sensed_map`, :math:`B` the belief-only cells), and
every edge and stage cost gains the belief term

.. math::

    c\,\Bigl(\langle g^j, B\rangle + \sum_n \langle g^n_{\iota j}, B\rangle\Bigr),

:math:`c` = ``prior_confidence`` of the mapper (:func:`belief_masses`). So a belief-only
wall is passable at a price that grows with the confidence in it and with how much of it a
move crosses; the swarm goes to look, and sensing turns it free or into a sensed (hard)
obstacle. The goal is reported unreachable only when the sensed obstacles and the region's
boundary enclose it at cell level (:func:`enclosed_goals`, a flood fill of the cells that are
not sensed obstacles; :func:`enclosed_error`). When the roadmap cuts a goal off but the
cells do not, the gap is finer than the roadmap: the planner *probes*, planning on the sensed
map with the hard-wall rule off (a move through a sensed wall costs its obstacle masses), so
the swarm goes to look at the gap until sensing opens it or closes the enclosure.

Decisions (docs/decisions.md, "planning"):

* prior obstacles are beliefs; explore before "unreachable"
* "unreachable" is decided on the cells of the sensed obstacles
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from adoc_cvx.exceptions import UnreachableGoalError
from adoc_cvx.ot import GMM
from adoc_cvx.planning.cost_to_go import goal_list
from adoc_cvx.planning.edge_costs import _ClassFields, _EdgeCosts
from adoc_cvx.world import OccupancyGrid

__all__ = ["sensed_map", "belief_masses", "enclosed_goals", "enclosed_error"]


def sensed_map(obstacle_map: OccupancyGrid, belief_only: OccupancyGrid) -> OccupancyGrid:
    r""":math:`m_k^s`: the obstacles of ``obstacle_map`` that are not belief-only.

    Parameters
    ----------
    obstacle_map, belief_only : OccupancyGrid
        :math:`m_k` and the belief-only cells, same geometry.

    Returns
    -------
    OccupancyGrid
    """
    if belief_only.shape != obstacle_map.shape:
        raise ValueError(
            f"belief_only has shape {belief_only.shape}, the obstacle map {obstacle_map.shape}"
        )
    occupied = obstacle_map.occupied & ~belief_only.occupied
    return OccupancyGrid(occupied, obstacle_map.resolution, obstacle_map.origin)


def belief_masses(
    costs: _EdgeCosts, belief_only: OccupancyGrid
) -> tuple[np.ndarray, np.ndarray, _ClassFields]:
    r"""Obstacle masses of the roadmap's nodes and edges on the belief-only cells.

    Parameters
    ----------
    costs : _EdgeCosts
        The roadmap's cost state (its nodes, interpolants and covariance classes).
    belief_only : OccupancyGrid
        :math:`B`.

    Returns
    -------
    node_mass : ndarray, shape (K + L,)
        :math:`\langle g^j, B\rangle`.
    edge_mass : ndarray, shape (E,)
        :math:`\langle g^j, B\rangle + \sum_n \langle g^n_{\iota j}, B\rangle` of each edge
        (its destination node and its interpolants).
    fields : _ClassFields
        The smoothed fields of :math:`B`, for the stage costs of off-roadmap Gaussians.
    """
    fields = _ClassFields(costs.classes, costs.store.n_classes)
    fields.change_map(belief_only, None)
    store = costs.store
    mass = np.zeros(len(store))
    for c in range(store.n_classes):  # a handful of classes; every interpolant at once
        found = store.select(c, None, 0.0, belief_only.resolution)
        if found is not None:
            idx, pts, _ = found
            mass[idx] = fields.field(c).mass(pts)
    node_mass = fields.masses(costs.node_means, costs.node_class)
    n_edges = costs.src.shape[0]
    counts, index = store.edge_index(np.arange(n_edges))
    sums = np.zeros(n_edges)
    nonempty = counts > 0
    if index.size:
        sums[nonempty] = np.add.reduceat(mass[index], (np.cumsum(counts) - counts)[nonempty])
    return node_mass, node_mass[costs.dst] + sums, fields


def enclosed_goals(
    sensed_occupied: OccupancyGrid, start: GMM | np.ndarray, goal: GMM
) -> tuple[int, ...]:
    r"""Goal components that the sensed obstacles and the region's boundary enclose.

    The free cells of ``sensed_occupied`` (everything but the sensed obstacles: unsensed and
    belief-only cells count as passable) are split into 8-connected components
    (``scipy.ndimage.label``); a goal component is enclosed when the cell of its mean lies in
    no component holding the cell of the mean of a weighted component of ``start`` (or of a
    point of ``start``). A point in a sensed obstacle (or outside the grid) stands for the
    nearest free cell.

    Parameters
    ----------
    sensed_occupied : OccupancyGrid
        The obstacles known from a sensor.
    start : GMM or ndarray, shape (n, 2)
        :math:`\varphi_k`, or the points the robots are at.
    goal : GMM
        :math:`\varphi_f`.

    Returns
    -------
    tuple of int
        Indices of the enclosed goal components with positive weight, in order.
    """
    free = ~sensed_occupied.occupied
    if not free.any():
        return tuple(int(i) for i in np.flatnonzero(goal.weights > 0))
    labels, _ = ndimage.label(free, structure=np.ones((3, 3), dtype=bool))
    points = start.means[start.weights > 0] if isinstance(start, GMM) else np.asarray(start)
    starts = _labels_at(labels, sensed_occupied, points)
    goals = _labels_at(labels, sensed_occupied, goal.means)
    enclosed = ~np.isin(goals, starts) & (goal.weights > 0)
    return tuple(int(i) for i in np.flatnonzero(enclosed))


def _labels_at(labels: np.ndarray, grid: OccupancyGrid, points: np.ndarray) -> np.ndarray:
    """The component label of the cell of each point; the nearest free cell's if the point's
    cell is occupied or outside the grid."""
    ny, nx = grid.shape
    col = np.floor((points[:, 0] - grid.origin[0]) / grid.resolution).astype(np.intp)
    row = np.floor((points[:, 1] - grid.origin[1]) / grid.resolution).astype(np.intp)
    row, col = np.clip(row, 0, ny - 1), np.clip(col, 0, nx - 1)
    found = labels[row, col]
    if np.all(found > 0):
        return found
    _, (near_row, near_col) = ndimage.distance_transform_edt(labels == 0, return_indices=True)
    return labels[near_row[row, col], near_col[row, col]]


def enclosed_error(
    exc: UnreachableGoalError, goal: GMM, explored: bool, indices: tuple[int, ...] = ()
) -> UnreachableGoalError:
    """The error of a goal cut off on the sensed map, naming how that was established.

    Parameters
    ----------
    exc : UnreachableGoalError
        The error raised on the roadmap.
    goal : GMM
    explored : bool
        Whether belief-only cells existed and were counted as passable.
    indices : tuple of int
        The enclosed goal components (:func:`enclosed_goals`); default: the error's.
    """
    indices = indices or tuple(exc.goal_indices) or tuple(range(goal.n_components))
    how = (
        "with obstacles known only from the prior counted as passable"
        if explored
        else "no obstacle of the map is known only from the prior"
    )
    # the roadmap's own error (which may name every goal, e.g. an infeasible LP) stays the
    # cause of this one (``raise ... from``), not part of the message
    return UnreachableGoalError(
        f"goal component(s) {goal_list(goal, indices)} enclosed by sensed obstacles, so they "
        "cannot be reached: the sensed obstacles and the region's boundary separate their "
        f"cells from every robot's component (8-connected flood fill; {how})",
        goal_indices=indices,
    )
