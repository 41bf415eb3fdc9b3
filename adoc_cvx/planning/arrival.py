"""The arrival (success) rule, shared by every method and the metrics.

Decisions (docs/decisions.md, "sim and metrics"):

* success rule uses the 99 percent ellipse
* success needs 98 % arrived and every share within 0.02
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from adoc_cvx.ot import GMM
from adoc_cvx.params import Checks


@dataclass(frozen=True)
class SuccessParams:
    """The arrival rule shared by every method and the metrics: a run succeeds when at least
    ``fraction`` of the robots lie within squared Mahalanobis distance ``mahalanobis2`` of
    some goal component and each component's share of the robots is within
    ``weight_tolerance`` of its weight.

    Defaults: 98 % of the robots inside the 99 % ellipses (9.2103, the 0.99 quantile of
    :math:`\\chi^2_2`), shares within 0.02 (``docs/decisions.md``, "sim and metrics").

    Parameters
    ----------
    fraction : float
        Required fraction of arrived robots, in (0, 1].
    mahalanobis2 : float
        Squared Mahalanobis radius of a component's ellipse, > 0 (9.2103: 99 %; 5.991: 95 %).
    weight_tolerance : float
        Allowed ``|share of component l - weight_l|``, in [0, 1].

    Raises
    ------
    ParameterError
        Naming every rejected field.
    """

    fraction: float = 0.98
    mahalanobis2: float = 9.2103
    weight_tolerance: float = 0.02

    def __post_init__(self) -> None:
        check = Checks(self)
        # the wording serves both success_rule's and the configuration's messages
        rule = "must lie in (0, 1] (a fraction must be in (0, 1])"
        check.number("fraction", rule=rule, test=lambda v: 0 < v <= 1)
        check.number("mahalanobis2", rule="must be > 0", test=lambda v: v > 0)
        check.number("weight_tolerance", rule="must be in [0, 1]", test=lambda v: 0 <= v <= 1)
        check.done()


_DEFAULT = SuccessParams()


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
    fraction: float = _DEFAULT.fraction,
    mahalanobis2: float = _DEFAULT.mahalanobis2,
    weight_tolerance: float = _DEFAULT.weight_tolerance,
) -> SuccessCheck:
    """Whether the swarm has reached the goal mixture (module notes, decision 3).

    Parameters
    ----------
    positions : array_like, shape (N, 2)
    goal : GMM
        Two-dimensional goal mixture with L components.
    fraction, mahalanobis2, weight_tolerance : float
        The rule's settings, defaults and checks of :class:`SuccessParams`.

    Returns
    -------
    SuccessCheck
    """
    p = np.asarray(positions, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] == 0:
        raise ValueError(f"positions must have shape (N, 2) with N >= 1, got {p.shape}")
    if goal.dim != 2:
        raise ValueError(f"goal must be two-dimensional, got dim {goal.dim}")
    rule = SuccessParams(fraction, mahalanobis2, weight_tolerance)
    fraction, mahalanobis2 = rule.fraction, rule.mahalanobis2
    weight_tolerance = rule.weight_tolerance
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


def check_success(positions: np.ndarray, goal: GMM, success: SuccessParams) -> SuccessCheck:
    """The success rule of :func:`success_rule` with the settings of a
    :class:`SuccessParams` (a scenario's ``config.success``)."""
    return success_rule(
        positions,
        goal,
        fraction=success.fraction,
        mahalanobis2=success.mahalanobis2,
        weight_tolerance=success.weight_tolerance,
    )
