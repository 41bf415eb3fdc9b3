r"""The length of a planned sequence of PDFs, to compare with the distance the robots drove.

Between two consecutive planned mixtures :math:`\varphi_k` and :math:`\varphi_{k+1}` the
mass moves along the optimal coupling :math:`\pi` of the WG metric (17) (pairwise cost
:math:`W_2^2` of (16)); the planned PDF's own displacement in that step is the mean
distance between the coupled means, :math:`\sum_{ij}\pi_{ij}\|m_i - m_j\|` (km per unit
mass), and the plan's length is the sum over its steps.

Symbols
-------
=====================================  =================================================
paper                                  code
=====================================  =================================================
:math:`\pi` (17)                       ``wg_distance(a, b, solver="emd").plan``
:math:`m_i`, :math:`m_j`               ``a.means[i]``, ``b.means[j]``
=====================================  =================================================
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from adoc_cvx.ot import GMM, wg_distance

__all__ = ["planned_distance_km", "planned_step_km", "planned_step_lengths"]


def planned_distance_km(pdfs: Sequence[GMM]) -> float:
    r"""Path length of a planned sequence of PDFs, km.

    :math:`\sum_k \sum_{ij} \pi^k_{ij} \|m^k_i - m^{k+1}_j\|` with :math:`\pi^k` the optimal
    (W2 / WG (17)) coupling of :math:`\varphi_k` and :math:`\varphi_{k+1}`, solved exactly
    (``solver="emd"``).

    Parameters
    ----------
    pdfs : sequence of GMM
        The planned mixtures in order, each of dimension 2 (weights summing to 1).

    Returns
    -------
    float
        km; 0 for fewer than two PDFs.

    Raises
    ------
    TypeError
        If an item is not a :class:`~adoc_cvx.ot.GMM`.
    SolverError
        If a coupling is not solved to optimality.

    Examples
    --------
    >>> import numpy as np
    >>> steps = [GMM([1.0], [[0.5 * k, 0.0]], [np.eye(2)]) for k in range(5)]
    >>> round(planned_distance_km(steps), 12)
    2.0
    """
    items = list(pdfs)
    for k, pdf in enumerate(items):
        if not isinstance(pdf, GMM):
            raise TypeError(f"pdfs[{k}] must be a GMM, got {type(pdf).__name__}")
    total = 0.0
    for a, b in zip(items[:-1], items[1:], strict=True):  # one small OT per planned step
        total += planned_step_km(a, b)
    return total


def planned_step_km(a: GMM, b: GMM) -> float:
    r"""The planned PDF's displacement from ``a`` to ``b``, :math:`\sum_{ij} \pi_{ij}
    \|m_i - m_j\|` (km), with :math:`\pi` their exact WG (17) coupling."""
    plan = wg_distance(a, b, solver="emd").plan
    gap = np.linalg.norm(a.means[:, None, :] - b.means[None, :, :], axis=-1)
    return float(np.sum(plan * gap))


def planned_step_lengths(pairs: Sequence[tuple[GMM, GMM]]) -> list[float]:
    """:func:`planned_step_km` of each ``(a, b)`` of ``pairs``, in order (one executor job
    of :mod:`adoc_cvx.sim.background`)."""
    return [planned_step_km(a, b) for a, b in pairs]
