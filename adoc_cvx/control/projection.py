"""Projection of the robots' steps onto the free part of the map (decision 7 of
:mod:`adoc_cvx.control`).

Decisions (docs/decisions.md, "control"):

7. projection against the known map
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy import ndimage

from adoc_cvx.control.params import _as_positions
from adoc_cvx.world import OccupancyGrid

__all__ = ["project_steps", "clearance_map"]


def project_steps(
    positions: ArrayLike, steps: ArrayLike, obstacle_map: OccupancyGrid
) -> tuple[np.ndarray, np.ndarray]:
    """Keep steps out of occupied cells and inside the region by sliding.

    Each segment ``x -> x + step`` is sampled every half map cell
    (:meth:`OccupancyGrid.segments_blocked`, one sample count for all robots). A step that
    enters a cell occupied in ``obstacle_map`` or leaves the grid is replaced by its x-only
    or y-only component (the longer one that stays free), else by zero. A robot standing in
    an occupied cell is only kept inside the region.

    Parameters
    ----------
    positions, steps : array_like, shape (N, 2)
        Current positions and intended displacements (km).
    obstacle_map : OccupancyGrid

    Returns
    -------
    new_positions : ndarray, shape (N, 2)
    projected : ndarray of bool, shape (N,)
        Robots whose step was changed.
    """
    p = _as_positions(positions)
    s = _as_positions(steps, "steps")
    if s.shape != p.shape:
        raise ValueError(f"steps has shape {s.shape}, positions {p.shape}")
    n = p.shape[0]
    if n == 0:
        return p.copy(), np.zeros(0, dtype=bool)
    # the full steps and their slides are sampled at the same fractions
    fractions = obstacle_map.segment_fractions(s)
    blocked = np.any(s != 0, axis=1) & obstacle_map.segments_blocked(
        p, s, fractions=fractions, leave_occupied=True
    )
    new = p + s
    if blocked.any():
        b = np.flatnonzero(blocked)
        sx = np.column_stack([s[b, 0], np.zeros(b.size)])
        sy = np.column_stack([np.zeros(b.size), s[b, 1]])
        slide_blocked = obstacle_map.segments_blocked(
            np.vstack([p[b], p[b]]), np.vstack([sx, sy]), fractions=fractions, leave_occupied=True
        )
        ok_x, ok_y = ~slide_blocked[: b.size], ~slide_blocked[b.size :]
        prefer_x = np.abs(s[b, 0]) >= np.abs(s[b, 1])
        use_x = ok_x & (prefer_x | ~ok_y)
        use_y = ok_y & ~use_x
        slide = np.where(use_x[:, None], sx, np.where(use_y[:, None], sy, 0.0))
        new[b] = p[b] + slide
    return new, blocked


def clearance_map(
    obstacle_map: OccupancyGrid,
    cells: int,
    *,
    previous: tuple[OccupancyGrid, OccupancyGrid] | None = None,
) -> OccupancyGrid:
    """``obstacle_map`` with its occupied cells dilated by ``cells`` cells (8-neighbourhood),
    the map steps are projected against (decision 11); ``cells = 0`` returns it unchanged.

    ``previous`` (an earlier map of the same grid and its dilation) makes it incremental:
    only the window of the cells that changed, widened by ``cells``, is dilated again (a
    dilated cell depends on the cells within ``cells`` of it), the same cells as in full.
    """
    if cells == 0:
        return obstacle_map
    occ = obstacle_map.occupied
    if previous is not None and previous[0].same_geometry(obstacle_map):
        changed = previous[0].occupied != occ
        rows = np.flatnonzero(changed.any(axis=1))
        out = previous[1].occupied.copy()
        if rows.size:
            cols = np.flatnonzero(changed.any(axis=0))
            ny, nx = occ.shape
            r0, r1 = max(rows[0] - cells, 0), min(rows[-1] + cells + 1, ny)  # the output
            c0, c1 = max(cols[0] - cells, 0), min(cols[-1] + cells + 1, nx)
            i0, i1 = max(r0 - cells, 0), min(r1 + cells, ny)  # the cells it depends on
            j0, j1 = max(c0 - cells, 0), min(c1 + cells, nx)
            window = _dilated(occ[i0:i1, j0:j1], cells)
            out[r0:r1, c0:c1] = window[r0 - i0 : r1 - i0, c0 - j0 : c1 - j0]
        return OccupancyGrid(out, obstacle_map.resolution, obstacle_map.origin)
    if occ.any():
        occ = _dilated(occ, cells)
    return OccupancyGrid(occ, obstacle_map.resolution, obstacle_map.origin)


def _dilated(occ: np.ndarray, cells: int) -> np.ndarray:
    """``cells`` 3 x 3 dilations of ``occ``, as one by the (2 cells + 1)-square, which is
    separable: a running maximum along the rows, then along the columns (the same cells,
    about 3x faster than iterating binary_dilation); outside the array counts as free."""
    width = 2 * cells + 1
    rows = ndimage.maximum_filter1d(occ.view(np.uint8), width, axis=1, mode="constant")
    return ndimage.maximum_filter1d(rows, width, axis=0, mode="constant").view(bool)
