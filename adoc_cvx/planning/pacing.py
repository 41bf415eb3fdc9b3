r"""Pacing of a planned segment: the number of steps :math:`T_k` of (52).

The planner interpolates every coupled pair (source component :math:`\iota`, target node
:math:`j`) of the pruned LP coupling from :math:`l = 1` to :math:`T_k`, and
:math:`T_k = \lceil \ell / D \rceil` for a segment length :math:`\ell` given by the ``pace``
rule (:func:`segment_length`):

``"wg"`` (the paper)
    :math:`\ell = \tilde d(\varphi_k, \hat\varphi^*_{k+T_k})`, with
    :math:`\tilde d^2 = \sum \pi(\iota, j) W_2^2(g^\iota_k, g^j)` from the pruned coupling
    (the :math:`\tilde d` of (22), which (38) equates with the WG metric): the distance the
    interpolated PDFs actually travel.
``"max_pair"``
    :math:`\ell` is the longest pair's :math:`W_2`, so that no component moves more than
    :math:`D` per step.
``"mass_quantile"`` (the scenario default)
    :math:`\ell` is the mass-weighted ``pace_quantile`` of the moving pairs' distances, but
    at least the longest pair's over ``pace_max_speedup`` (:func:`mass_quantile_length`).

Decisions (docs/decisions.md, "planning"):

* T_k from the LP coupling
* pace by the longest pair
* pace by the bulk of the moving mass
"""

from __future__ import annotations

import math

import numpy as np

from adoc_cvx.planning.params import PACE_RULES

__all__ = [
    "PACE_RULES",
    "mass_quantile_length",
    "coupling_distance",
    "segment_length",
    "segment_steps",
]

_STEP_MARGIN = 1e-9  # ceil(length / D - margin): exact multiples of D are not rounded up


def coupling_distance(weights: np.ndarray, w2sq: np.ndarray) -> float:
    r""":math:`\tilde d = (\sum_p w_p W_2^2(p))^{1/2}` of (22) over the coupled pairs, km.

    Parameters
    ----------
    weights : ndarray, shape (P,)
        Mass of each pair.
    w2sq : ndarray, shape (P,)
        :math:`W_2^2` of each pair.

    Returns
    -------
    float
    """
    return math.sqrt(float(np.dot(weights, w2sq)))


def segment_length(
    pace: str,
    weights: np.ndarray,
    w2sq: np.ndarray,
    distance: float,
    *,
    quantile: float,
    max_speedup: float,
) -> float:
    """The length (km) that ``T_k = ceil(length / D)`` is computed from, by the ``pace`` rule.

    Parameters
    ----------
    pace : {"wg", "max_pair", "mass_quantile"}
    weights : ndarray, shape (P,)
        Mass of each coupled pair.
    w2sq : ndarray, shape (P,)
        :math:`W_2^2` of each pair.
    distance : float
        :func:`coupling_distance` of the pairs (the ``"wg"`` length).
    quantile, max_speedup : float, keyword-only
        Of :func:`mass_quantile_length`.

    Returns
    -------
    float
    """
    if pace == "wg":
        return distance
    if pace == "max_pair":
        return math.sqrt(float(w2sq.max()))
    return mass_quantile_length(
        np.sqrt(w2sq),
        weights,
        quantile=quantile,
        max_speedup=max_speedup,
    )


def segment_steps(length: float, step_length: float) -> int:
    r""":math:`T_k = \lceil \ell / D \rceil`, at least 1 (``length`` and ``step_length`` in km)."""
    return max(1, math.ceil(length / step_length - _STEP_MARGIN))


def mass_quantile_length(
    pair_distances: np.ndarray, weights: np.ndarray, *, quantile: float, max_speedup: float
) -> float:
    """Segment length for ``pace="mass_quantile"``: the ``quantile`` of the moving pairs'
    distances weighted by their mass (the smallest distance with at least that share of
    the moving mass at or below it), but at least the longest pair's distance over
    ``max_speedup``.

    Parameters
    ----------
    pair_distances : ndarray, shape (P,)
        :math:`W_2` distance of each coupled pair (0 for a component that stays).
    weights : ndarray, shape (P,)
        Mass of each pair.
    quantile : float, keyword-only
        In (0, 1].
    max_speedup : float, keyword-only
        >= 1: no pair moves faster than ``max_speedup * D`` per step.

    Returns
    -------
    float
        The length (km) that ``T_k = ceil(length / D)`` is computed from; 0 when
        nothing moves.
    """
    moving = pair_distances > 0
    if not moving.any():
        return 0.0
    d, w = pair_distances[moving], weights[moving]
    order = np.argsort(d, kind="stable")
    cumulative = np.cumsum(w[order])
    k = int(np.searchsorted(cumulative, quantile * cumulative[-1] - 1e-12))
    length = float(d[order][min(k, d.size - 1)])
    return max(length, float(d.max()) / max_speedup)
