r"""The ``"grid"`` mapper: a Bayesian log-odds occupancy grid (the fast alternative to the
Hilbert map).

The prior sets :math:`\pm` ``prior_logit``, each sensing adds ``hit_logit`` (occupied) or
``miss_logit`` (free) to every sensed cell, clamped to :math:`\pm` ``clamp_logit``; the
obstacle map is :math:`m = (\text{log-odds} > 0)`.
"""

from __future__ import annotations

import numpy as np
from scipy.special import expit

from adoc_cvx.mapping.base import _BaseMapper, _positive
from adoc_cvx.world import OccupancyGrid

__all__ = ["GridMapper"]


class GridMapper(_BaseMapper):
    """Bayesian log-odds occupancy grid (the fast alternative to the Hilbert map).

    Parameters
    ----------
    truth, prior : OccupancyGrid
    sensor_radius : float
    occlusion : bool
    prior_logit, hit_logit, miss_logit, clamp_logit : float
        Log-odds of a prior cell (+ occupied, - free), increments per observation, clamp.
    """

    kind = "grid"

    def __init__(
        self,
        truth: OccupancyGrid,
        prior: OccupancyGrid,
        sensor_radius: float,
        occlusion: bool = False,
        *,
        prior_logit: float = 2.0,
        hit_logit: float = 2.5,
        miss_logit: float = -2.5,
        clamp_logit: float = 5.0,
    ) -> None:
        super().__init__(truth, prior, sensor_radius, occlusion)
        _positive("prior_logit", prior_logit)
        _positive("hit_logit", hit_logit)
        _positive("-miss_logit", -miss_logit)
        _positive("clamp_logit", clamp_logit)
        if prior_logit > clamp_logit:
            raise ValueError(
                f"prior_logit {prior_logit:g} must not exceed clamp_logit {clamp_logit:g}"
            )
        self.clamp_logit = float(clamp_logit)
        self._logodds = np.where(prior.occupied, float(prior_logit), -float(prior_logit))
        self._increment = np.where(truth.occupied, float(hit_logit), float(miss_logit))

    def occupancy_probability(self) -> np.ndarray:
        """h = sigmoid(log-odds) on the grid, shape (ny, nx)."""
        return expit(self._logodds)

    def _incorporate(
        self, sensed: np.ndarray, new: np.ndarray
    ) -> tuple[np.ndarray, tuple[int, int, int, int]] | None:
        if not sensed.any():
            return None
        before = self._map.copy()
        lo = self._logodds
        np.add(lo, self._increment, out=lo, where=sensed)
        np.clip(lo, -self.clamp_logit, self.clamp_logit, out=lo)
        np.greater(lo, 0.0, out=self._map)
        ny, nx = self._map.shape
        return before, (0, ny, 0, nx)
