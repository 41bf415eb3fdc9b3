"""The arrival (success) rule, shared by every method and the metrics."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from adoc_cvx.ot import GMM
from adoc_cvx.ot.gaussian import CHI2_2DOF_99


@dataclass(frozen=True)
class SuccessCheck:
    """Outcome of :func:`success_rule`.

    Attributes
    ----------
    success : bool
    arrived_fraction : float
        Fraction of robots inside some goal component's ellipse.
    fraction_per_component : ndarray, shape (L,)
        Fraction of all robots assigned to each goal component.
    weight_error : float
        Largest ``|fraction_per_component - goal.weights|``.
    status : str
        ``"success"``, ``"too_few_arrived"`` or ``"weights_mismatch"``.

    Unpacking gives ``(success, arrived_fraction)``, the pair the architecture notes name.
    """

    success: bool
    arrived_fraction: float
    fraction_per_component: np.ndarray
    weight_error: float
    status: str

    def __iter__(self):
        return iter((self.success, self.arrived_fraction))


def success_rule(
    positions: ArrayLike,
    goal: GMM,
    *,
    fraction: float = 0.95,
    mahalanobis2: float = CHI2_2DOF_99,
    weight_tolerance: float = 0.05,
) -> SuccessCheck:
    """Whether the swarm has reached the goal mixture (module notes, decision 3).

    Parameters
    ----------
    positions : array_like, shape (N, 2)
    goal : GMM
        Two-dimensional goal mixture with L components.
    fraction : float
        Required fraction of arrived robots, in (0, 1].
    mahalanobis2 : float
        Squared Mahalanobis radius of a component's ellipse (9.2103: 99 %; 5.991: 95 %).
    weight_tolerance : float
        Allowed ``|fraction assigned to component l - weight_l|``, >= 0.

    Returns
    -------
    SuccessCheck
    """
    p = np.asarray(positions, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] == 0:
        raise ValueError(f"positions must have shape (N, 2) with N >= 1, got {p.shape}")
    if goal.dim != 2:
        raise ValueError(f"goal must be two-dimensional, got dim {goal.dim}")
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"fraction must lie in (0, 1], got {fraction!r}")
    if not (math.isfinite(mahalanobis2) and mahalanobis2 > 0):
        raise ValueError(f"mahalanobis2 must be positive, got {mahalanobis2!r}")
    if not (math.isfinite(weight_tolerance) and weight_tolerance >= 0):
        raise ValueError(f"weight_tolerance must be >= 0, got {weight_tolerance!r}")
    n = p.shape[0]
    maha = goal.mahalanobis_squared(p)
    nearest = np.argmin(maha, axis=1)
    arrived = maha[np.arange(n), nearest] <= mahalanobis2
    counts = np.bincount(nearest[arrived], minlength=goal.n_components)
    per_component = counts / n
    arrived_fraction = float(arrived.mean())
    weight_error = float(np.abs(per_component - goal.weights).max())
    if arrived_fraction < fraction:
        status = "too_few_arrived"
    elif weight_error > weight_tolerance + 1e-12:  # shares are counts / N: allow round-off
        status = "weights_mismatch"
    else:
        status = "success"
    per_component.setflags(write=False)
    return SuccessCheck(status == "success", arrived_fraction, per_component, weight_error, status)


def check_success(positions: np.ndarray, goal: GMM, success: Any) -> SuccessCheck:
    """The success rule of :func:`adoc_cvx.metrics.success_rule` with the settings of a
    ``SuccessConfig`` (``fraction``, ``mahalanobis2``, ``weight_tolerance``)."""
    return success_rule(
        positions,
        goal,
        fraction=success.fraction,
        mahalanobis2=success.mahalanobis2,
        weight_tolerance=success.weight_tolerance,
    )
