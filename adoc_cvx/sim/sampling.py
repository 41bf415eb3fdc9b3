"""Points drawn from a mixture, re-drawn where they fall in an obstacle of the true map.

Decisions (docs/decisions.md, "sim and metrics"):

* initial positions re-drawn out of obstacles
"""

from __future__ import annotations

import numpy as np

from adoc_cvx.ot import GMM
from adoc_cvx.world import OccupancyGrid

__all__ = ["sample_free_positions"]

MAX_REDRAW_ROUNDS = 100
"""Rounds of re-drawing before :func:`sample_free_positions` gives up."""


def sample_free_positions(
    gmm: GMM, n: int, truth: OccupancyGrid, rng: np.random.Generator
) -> np.ndarray:
    """``n`` points drawn from ``gmm``, none outside the region or in an obstacle.

    Samples that fall in an occupied cell of ``truth`` or outside it are re-drawn
    (vectorised rejection, at most :data:`MAX_REDRAW_ROUNDS` rounds). This is the rule of the
    robots' initial positions (:func:`adoc_cvx.sim.sample_initial_positions`, which draws the
    same numbers from the same generator) and of the oracle's goal samples.

    Parameters
    ----------
    gmm : GMM
    n : int
    truth : OccupancyGrid
        The true obstacle map.
    rng : numpy.random.Generator

    Returns
    -------
    ndarray, shape (n, 2)

    Raises
    ------
    ValueError
        If after the last round some samples still fall in obstacles.
    """
    positions = gmm.sample(n, rng)
    for _ in range(MAX_REDRAW_ROUNDS):
        bad = truth.is_occupied(positions)
        if not bad.any():
            return positions
        positions[bad] = gmm.sample(int(bad.sum()), rng)
    raise ValueError(
        "could not place the samples: the GMM puts almost all its mass outside the region "
        "or inside true obstacles"
    )
