"""Points drawn from a mixture, re-drawn where they fall in an obstacle of the true map or,
for robot bodies, closer than a separation to an earlier point.

Decisions (docs/decisions.md, "sim and metrics"):

* initial positions re-drawn out of obstacles
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from adoc_cvx.ot import GMM
from adoc_cvx.world import OccupancyGrid

__all__ = ["sample_free_positions", "CrowdedSamplesError"]

MAX_REDRAW_ROUNDS = 100
"""Rounds of re-drawing before :func:`sample_free_positions` gives up."""


class CrowdedSamplesError(ValueError):
    """The mixture could not hold the points at the requested separation."""


def sample_free_positions(
    gmm: GMM,
    n: int,
    truth: OccupancyGrid,
    rng: np.random.Generator,
    *,
    separation: float = 0.0,
) -> np.ndarray:
    """``n`` points drawn from ``gmm``, none outside the region or in an obstacle, and with
    ``separation > 0`` no two closer than ``separation``.

    Samples that fall in an occupied cell of ``truth`` or outside it, and samples within
    ``separation`` of an earlier sample (the later of each close pair, one
    ``cKDTree.query_pairs`` per round), are re-drawn (vectorised rejection, at most
    :data:`MAX_REDRAW_ROUNDS` rounds). This is the rule of the robots' initial positions
    (:func:`adoc_cvx.sim.sample_initial_positions`, which draws the same numbers from the
    same generator) and of the oracle's goal samples (``separation = 0``: the same draws as
    without bodies).

    Parameters
    ----------
    gmm : GMM
    n : int
    truth : OccupancyGrid
        The true obstacle map.
    rng : numpy.random.Generator
    separation : float, keyword-only
        Smallest allowed distance between two points (km); 0 for none.

    Returns
    -------
    ndarray, shape (n, 2)

    Raises
    ------
    CrowdedSamplesError
        If after the last round some samples are still too close to another one.
    ValueError
        If after the last round some samples still fall in obstacles.
    """
    positions = gmm.sample(n, rng)
    crowded = 0
    for _ in range(MAX_REDRAW_ROUNDS):
        bad = truth.is_occupied(positions)
        crowded = 0
        if separation > 0 and n > 1:
            pairs = cKDTree(positions).query_pairs(separation, output_type="ndarray")
            too_close = np.zeros(n, dtype=bool)
            too_close[pairs[:, 1]] = True  # query_pairs gives i < j: re-draw the later one
            crowded = int((too_close & ~bad).sum())
            bad |= too_close
        if not bad.any():
            return positions
        positions[bad] = gmm.sample(int(bad.sum()), rng)
    if crowded:
        raise CrowdedSamplesError(
            f"could not place {n} samples at least {separation:g} km apart: after "
            f"{MAX_REDRAW_ROUNDS} rounds of re-drawing {crowded} were still too close to another"
        )
    raise ValueError(
        "could not place the samples: the GMM puts almost all its mass outside the region "
        "or inside true obstacles"
    )
