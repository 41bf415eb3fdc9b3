r"""The ``"grid"`` mapper: a Bayesian log-odds occupancy grid (the fast alternative to the
Hilbert map).

The prior sets :math:`\pm` ``prior_confidence * prior_logit``, each sensing adds
``hit_logit`` (occupied) or ``miss_logit`` (free) to every sensed cell, clamped to
:math:`\pm` ``clamp_logit``; the obstacle map is :math:`m = (\text{log-odds} > 0)`.

Decisions (docs/decisions.md, "mapping"):

* labels are the true occupancy
"""

from __future__ import annotations

import numpy as np
from scipy.special import expit

from adoc_cvx.mapping.base import _BaseMapper
from adoc_cvx.mapping.params import GridMapperParams
from adoc_cvx.world import OccupancyGrid

__all__ = ["GridMapper"]


_GRID = GridMapperParams()  # the defaults of GridMapper's options


class GridMapper(_BaseMapper):
    """Bayesian log-odds occupancy grid (the fast alternative to the Hilbert map).

    Parameters
    ----------
    truth, prior : OccupancyGrid
    sensor_radius : float
    occlusion : bool
    prior_logit, prior_confidence, hit_logit, miss_logit, clamp_logit : float
        Log-odds of a prior cell (+- ``prior_confidence * prior_logit``), increments per
        observation, clamp
        (defaults and checks: :class:`~adoc_cvx.mapping.GridMapperParams`, kept as
        ``params``).
    """

    kind = "grid"

    def __init__(
        self,
        truth: OccupancyGrid,
        prior: OccupancyGrid,
        sensor_radius: float,
        occlusion: bool = False,
        *,
        prior_logit: float = _GRID.prior_logit,
        prior_confidence: float = _GRID.prior_confidence,
        hit_logit: float = _GRID.hit_logit,
        miss_logit: float = _GRID.miss_logit,
        clamp_logit: float = _GRID.clamp_logit,
    ) -> None:
        super().__init__(truth, prior, sensor_radius, occlusion)
        self.params = p = GridMapperParams(
            prior_logit=prior_logit,
            prior_confidence=prior_confidence,
            hit_logit=hit_logit,
            miss_logit=miss_logit,
            clamp_logit=clamp_logit,
        )
        self.clamp_logit = p.clamp_logit
        self.prior_confidence = p.prior_confidence
        start = p.prior_confidence * p.prior_logit
        self._logodds = np.where(prior.occupied, start, -start)
        self._increment = np.where(truth.occupied, p.hit_logit, p.miss_logit)

    def _truth_changed(self, changed: np.ndarray) -> None:
        p = self.params
        self._increment = np.where(self.truth.occupied, p.hit_logit, p.miss_logit)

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
