"""Is a scenario solvable on its TRUE map? A reachability check on a grid of the true
obstacles, from every start component's mean to every goal component's mean.

The grid is :func:`adoc_cvx.world.rasterize` of ``obstacles.truth`` (a cell is blocked when
its centre lies in an obstacle; the region's boundary bounds it). Robots move between
8-connected free cells without cutting corners: a diagonal step needs both cells beside it
free. Such a diagonal step only joins cells that are already joined through those two free
cells, so the connected components are those of the 4-connected free cells, found with
:func:`scipy.ndimage.label` (one pass, no Python loop over cells). A mean whose own cell is
blocked (it lies within half a cell of an obstacle) is joined to the free cells of its 3 x 3
neighbourhood.

Obstacles thinner than about two cells can fall between cell centres and vanish, and gaps
narrower than a cell close; the default resolution (the finer of the scenario's mapping
resolution and 0.05 km) resolves every family's walls (at least 0.1 km thick) and gaps (at
least 0.5 km wide).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from adoc_cvx.config import ScenarioConfig
from adoc_cvx.world import rasterize

__all__ = ["Solvability", "solvability", "is_solvable"]

_FOUR_CONNECTED = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], dtype=bool)


@dataclass(frozen=True)
class Solvability:
    """Result of :func:`solvability`.

    Attributes
    ----------
    solvable : bool
        Every goal component's mean is reachable from every start component's mean.
    unreachable_goals : tuple of int
        Goal components that some start component cannot reach (indices into ``goal``).
    stranded_starts : tuple of int
        Start components that cannot reach some goal component (indices into ``initial``).
    resolution : float
        Cell side (km) of the grid the check ran on.
    """

    solvable: bool
    unreachable_goals: tuple[int, ...]
    stranded_starts: tuple[int, ...]
    resolution: float

    def __bool__(self) -> bool:
        return self.solvable


def _labels_of(labels: np.ndarray, means: np.ndarray, resolution: float) -> list[set[int]]:
    """For each mean (shape (n, 2)), the labels of the free region(s) it stands in: its own
    cell's, or those of the free cells in its 3 x 3 neighbourhood if its cell is blocked."""
    ny, nx = labels.shape
    cols = np.clip(np.floor(means[:, 0] / resolution).astype(int), 0, nx - 1)
    rows = np.clip(np.floor(means[:, 1] / resolution).astype(int), 0, ny - 1)
    out = []
    for r, c in zip(rows, cols, strict=True):
        if labels[r, c]:
            out.append({int(labels[r, c])})
            continue
        block = labels[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2]
        out.append({int(v) for v in block[block > 0]})
    return out


def solvability(config: ScenarioConfig, *, resolution: float | None = None) -> Solvability:
    """Check that every goal component is reachable from every start component on the true
    map of ``config``.

    Parameters
    ----------
    config : ScenarioConfig
    resolution : float, optional
        Cell side (km) of the check's grid; it must divide the region's width and height.
        Default: the finer of ``config.mapping.resolution`` and 0.05 km.

    Returns
    -------
    Solvability
        With the unreachable goal components and stranded start components named.

    Examples
    --------
    >>> from adoc_cvx.config import load_config
    >>> solvability(load_config("small")).solvable
    True
    """
    res = float(resolution) if resolution is not None else min(config.mapping.resolution, 0.05)
    grid = rasterize(config.obstacles.truth, config.region, res)
    labels, _ = ndimage.label(~grid.occupied, structure=_FOUR_CONNECTED)
    starts = _labels_of(labels, config.initial.means, res)
    goals = _labels_of(labels, config.goal.means, res)
    # reach[q, l]: start q and goal l stand in a common free region
    reach = np.array([[bool(s & g) for g in goals] for s in starts], dtype=bool)
    unreachable = tuple(int(i) for i in np.flatnonzero(~reach.all(axis=0)))
    stranded = tuple(int(i) for i in np.flatnonzero(~reach.all(axis=1)))
    return Solvability(
        solvable=not unreachable,
        unreachable_goals=unreachable,
        stranded_starts=stranded,
        resolution=res,
    )


def is_solvable(config: ScenarioConfig) -> bool:
    """``True`` when every goal component is reachable from every start component on the
    true map (see :func:`solvability`, which also names the unreachable components)."""
    return solvability(config).solvable
