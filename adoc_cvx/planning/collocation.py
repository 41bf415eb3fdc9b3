"""The collocation Gaussians of eq. (62)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from adoc_cvx.ot import validate_covariances
from adoc_cvx.planning.params import PlannerParams

_DEFAULTS = PlannerParams()  # the collocation grid's defaults are the planner's
# --------------------------------------------------------------------------- collocation


def collocation_components(
    region_width: float | object,
    region_height: float | None = None,
    *,
    spacing: float = _DEFAULTS.collocation_spacing,
    covariance: ArrayLike | float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    r"""The collocation components :math:`G_C` of eq. (62).

    Means :math:`((\xi - 0.5) s, (\zeta - 0.5) s)` for :math:`\xi = 1..n_x`,
    :math:`\zeta = 1..n_y` with :math:`n_x = \lfloor W / s\rfloor`,
    :math:`n_y = \lfloor H / s\rfloor`; all with the same covariance.

    Parameters
    ----------
    region_width : float or Region
        W in km, or an object with ``width`` and ``height`` (then ``region_height`` must be
        omitted).
    region_height : float, optional
        H in km.
    spacing : float, keyword-only
        Grid spacing s in km (1 in the paper).
    covariance : array_like, shape (2, 2), or float, keyword-only
        :math:`\Sigma` (a float means that many times the identity); default
        ``PlannerParams().collocation_covariance`` (0.5 I).

    Returns
    -------
    means : ndarray, shape (K, 2)
        Component ``row * nx + col`` is at column ``col`` (x) and row ``row`` (y).
    covariances : ndarray, shape (K, 2, 2)

    Examples
    --------
    >>> means, covs = collocation_components(20, 16)
    >>> means.shape, means[0].tolist(), means[-1].tolist()
    ((320, 2), [0.5, 0.5], [19.5, 15.5])
    """
    if region_height is None:
        if not (hasattr(region_width, "width") and hasattr(region_width, "height")):
            raise TypeError(
                "collocation_components needs (region_width, region_height) or a Region, "
                f"got {region_width!r} alone"
            )
        width, height = float(region_width.width), float(region_width.height)
    else:
        width, height = float(region_width), float(region_height)
    for name, value in (("region_width", width), ("region_height", height), ("spacing", spacing)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    nx_, ny_ = int(math.floor(width / spacing + 1e-9)), int(math.floor(height / spacing + 1e-9))
    if nx_ < 1 or ny_ < 1:
        raise ValueError(
            f"spacing {spacing:g} km leaves no collocation component in a "
            f"{width:g} x {height:g} km region"
        )
    if covariance is None:
        cov = _DEFAULTS.collocation_covariance
    elif np.ndim(covariance) == 0:
        cov = float(covariance) * np.eye(2)
    else:
        cov = np.asarray(covariance, dtype=float)
        if cov.shape != (2, 2):
            raise ValueError(f"covariance must be a float or a 2 x 2 matrix, got {cov.shape}")
    validate_covariances(cov[None], name="covariance")
    xs = (np.arange(1, nx_ + 1) - 0.5) * spacing
    ys = (np.arange(1, ny_ + 1) - 0.5) * spacing
    means = np.column_stack([np.tile(xs, ny_), np.repeat(ys, nx_)])
    covs = np.broadcast_to(cov, (means.shape[0], 2, 2)).copy()
    return means, covs


# --------------------------------------------------------------------------- covariance classes
