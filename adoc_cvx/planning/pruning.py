r"""Pruning of the LP (48) coupling before it is interpolated (Section VI, after (44)).

Entries and target components below ``prune`` are dropped and each source row is rescaled
over what remains (``pruned_mass`` records the mass this moved); a plan that pruning leaves
standing still raises :class:`~adoc_cvx.exceptions.SolverError` (``status="stalled"``).

Decisions (docs/decisions.md, "planning"):

* pruning keeps the source marginal exact
"""

from __future__ import annotations

import numpy as np

__all__ = ["prune_coupling", "plan_stalls"]


def plan_stalls(plan: np.ndarray, match: np.ndarray, cols: np.ndarray) -> bool:
    """Whether every kept pair is a stay (source identical to its target node).

    Parameters
    ----------
    plan : ndarray, shape (N_k, J)
        Pruned coupling over the columns ``cols``.
    match : ndarray of int, shape (N_k,)
        The node each source component is identical to, or -1.
    cols : ndarray of int, shape (J,)
        Node of each column of ``plan``.

    Returns
    -------
    bool
    """
    rows, pick = np.nonzero(plan)
    return bool(np.all(match[rows] == cols[pick]))


def prune_coupling(
    plan: np.ndarray, source_weights: np.ndarray, threshold: float
) -> tuple[np.ndarray, float]:
    r"""Drop small entries and small targets; rescale rows to the source weights.

    Parameters
    ----------
    plan : ndarray, shape (N_k, J)
        The LP's coupling :math:`\hat\pi_k`.
    source_weights : ndarray, shape (N_k,)
        :math:`\omega_k`, the row sums the pruned coupling keeps.
    threshold : float
        Entries and column sums below this are dropped (0: only zeros).

    Returns
    -------
    pruned : ndarray, shape (N_k, J)
    pruned_mass : float
        Coupling mass dropped.
    """
    keep = plan > 0
    if threshold > 0:
        keep &= plan >= threshold
        column = np.where(keep, plan, 0.0).sum(axis=0)
        keep &= (column >= threshold)[None, :]
    empty = np.flatnonzero(~keep.any(axis=1))
    keep[empty, np.argmax(plan[empty], axis=1)] = True
    kept = np.where(keep, plan, 0.0)
    row = kept.sum(axis=1)
    scale = np.divide(source_weights, row, out=np.zeros_like(row), where=row > 0)
    pruned = kept * scale[:, None]
    return pruned, float(plan.sum() - kept.sum())
