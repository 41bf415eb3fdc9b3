"""Range sensing: the sensed set S(t) on the grid (see :mod:`adoc_cvx.world`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy import ndimage
from scipy.spatial import cKDTree

from adoc_cvx.params import Checks
from adoc_cvx.world.grid import OccupancyGrid
from adoc_cvx.world.shapes import _is_real, _points_array

_SENSE_BATCH_ELEMENTS = 2_000_000  # robot-rows per vectorised batch (memory bound)
_OCCLUSION_BATCH_ELEMENTS = 4_000_000  # robot x cell x sample lookups per batch
_DENSE_FACTOR = 2.0  # intervals per padded cell above which the dense method is used
_TIE_CELLS = 1e-7  # disk ends this close (in cells) to a cell centre are checked exactly


def _disk_intervals(
    grid: OccupancyGrid, positions: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per robot and grid row, the column interval [c_lo, c_hi] of sensed cell centres.

    Returns flat arrays (rows, c_lo, c_hi) over valid (non-empty, in-grid) intervals.
    """
    ny, nx = grid.shape
    res = grid.resolution
    x0, y0 = grid.origin
    r2 = radius * radius
    px = positions[:, 0:1]
    py = positions[:, 1:2]
    half = int(math.ceil(radius / res)) + 1
    offsets = np.arange(-half, half + 1)
    base = np.floor((positions[:, 1] - y0) / res).astype(np.int64)
    rows = base[:, None] + offsets[None, :]
    dy = y0 + (rows + 0.5) * res - py
    dy2 = dy * dy
    rem = r2 - dy2
    valid = (rem >= 0.0) & (rows >= 0) & (rows < ny)
    half_width = np.sqrt(np.where(valid, rem, 0.0))
    # The disk's ends in column units (column c's centre at c): the sensed columns of the
    # row are ceil(lo_f) .. floor(hi_f). Round-off moves lo_f and hi_f by far less than
    # _TIE_CELLS (the square root is ill-conditioned only near the disk's top and bottom,
    # rem < 1e-6 r^2, which are checked too), so ends farther than that from an integer
    # round the same way as the exact rule; the few near a tie are checked against it.
    lo_f = (px - half_width - x0) / res - 0.5
    hi_f = (px + half_width - x0) / res - 0.5
    c_lo = np.ceil(lo_f)
    c_hi = np.floor(hi_f)
    tie = np.abs(lo_f - np.rint(lo_f)) < _TIE_CELLS
    tie |= np.abs(hi_f - np.rint(hi_f)) < _TIE_CELLS
    tie |= rem < 1e-6 * r2
    tie &= valid
    if tie.any():
        _fix_ties(tie, c_lo, c_hi, x0, res, np.broadcast_to(px, tie.shape), dy2, r2)
    c_lo = np.maximum(c_lo, 0.0)
    c_hi = np.minimum(c_hi, nx - 1.0)
    valid &= c_lo <= c_hi
    return rows[valid], c_lo[valid].astype(np.int64), c_hi[valid].astype(np.int64)


def _fix_ties(
    tie: np.ndarray,
    c_lo: np.ndarray,
    c_hi: np.ndarray,
    x0: float,
    res: float,
    px: np.ndarray,
    dy2: np.ndarray,
    r2: float,
) -> None:
    """Set the interval ends ``c_lo``, ``c_hi`` (in place) where ``tie`` holds to the first and
    last column whose centre passes the exact rule ``dx**2 + dy**2 <= r**2``."""
    px_t, dy2_t = px[tie], dy2[tie]

    def inside(cols: np.ndarray) -> np.ndarray:
        dx = x0 + (cols + 0.5) * res - px_t
        return dx * dx + dy2_t <= r2

    lo, hi = c_lo[tie], c_hi[tie]
    lo = np.where(inside(lo - 1.0), lo - 1.0, lo)
    lo = np.where(inside(lo), lo, lo + 1.0)
    hi = np.where(inside(hi + 1.0), hi + 1.0, hi)
    hi = np.where(inside(hi), hi, hi - 1.0)
    c_lo[tie], c_hi[tie] = lo, hi


def _disk_union(grid: OccupancyGrid, positions: np.ndarray, radius: float) -> np.ndarray:
    ny, nx = grid.shape
    half = int(math.ceil(radius / grid.resolution)) + 1
    n_intervals = positions.shape[0] * (2 * half + 1)
    if n_intervals > _DENSE_FACTOR * (ny + 2 * half) * (nx + 2 * half):
        return _disk_union_dense(grid, positions, radius)
    return _disk_union_intervals(grid, positions, radius)


def _disk_union_dense(grid: OccupancyGrid, positions: np.ndarray, radius: float) -> np.ndarray:
    """Exact disk union for dense swarms: distance transform of the robots' cells, then an
    exact nearest-robot test (k-d tree) on the thin band where the cell level is ambiguous.

    A robot lies within resolution / sqrt(2) of its cell centre, so a cell centre within
    r - resolution / sqrt(2) of an occupied robot cell's centre is certainly sensed and one
    farther than r + resolution / sqrt(2) from all of them certainly is not.
    """
    ny, nx = grid.shape
    res = grid.resolution
    x0, y0 = grid.origin
    pad = int(math.ceil(radius / res)) + 2
    cols = np.floor((positions[:, 0] - x0) / res).astype(np.int64) + pad
    rows = np.floor((positions[:, 1] - y0) / res).astype(np.int64) + pad
    keep = (rows >= 0) & (rows < ny + 2 * pad) & (cols >= 0) & (cols < nx + 2 * pad)
    if not keep.any():
        return np.zeros((ny, nx), dtype=bool)
    holds_robot = np.zeros((ny + 2 * pad, nx + 2 * pad), dtype=bool)
    holds_robot[rows[keep], cols[keep]] = True
    cell_dist = ndimage.distance_transform_edt(~holds_robot)[pad:-pad, pad:-pad] * res
    slack = res / math.sqrt(2.0) + 1e-9 * max(1.0, radius)
    mask = cell_dist <= radius - slack
    band_r, band_c = np.nonzero((cell_dist > radius - slack) & (cell_dist <= radius + slack))
    if band_r.size:
        near = positions[keep]
        tree = cKDTree(near)
        centres = np.column_stack([x0 + (band_c + 0.5) * res, y0 + (band_r + 0.5) * res])
        _, idx = tree.query(centres, k=1, distance_upper_bound=radius + slack)
        found = idx < near.shape[0]
        idx = np.where(found, idx, 0)
        dx = centres[:, 0] - near[idx, 0]
        dy = centres[:, 1] - near[idx, 1]
        mask[band_r, band_c] = found & (dx * dx + dy * dy <= radius * radius)
    return mask


def _disk_window(
    grid: OccupancyGrid, positions: np.ndarray, radius: float
) -> tuple[int, int, int, int]:
    """Cell window (r0, r1, c0, c1) holding every cell centre within ``radius`` of a robot.

    The bounding box of the robots padded by ``ceil(radius / resolution) + 1`` cells (the
    rows :func:`_disk_intervals` visits) and clipped to the grid; empty (r0 >= r1 or
    c0 >= c1) when no disk reaches the grid.
    """
    ny, nx = grid.shape
    res = grid.resolution
    x0, y0 = grid.origin
    half = int(math.ceil(radius / res)) + 1
    lo = positions.min(axis=0)
    hi = positions.max(axis=0)
    r0 = max(int(math.floor((lo[1] - y0) / res)) - half, 0)
    r1 = min(int(math.floor((hi[1] - y0) / res)) + half + 1, ny)
    c0 = max(int(math.floor((lo[0] - x0) / res)) - half, 0)
    c1 = min(int(math.floor((hi[0] - x0) / res)) + half + 1, nx)
    return r0, r1, c0, c1


def _disk_union_intervals(grid: OccupancyGrid, positions: np.ndarray, radius: float) -> np.ndarray:
    ny, nx = grid.shape
    mask = np.zeros((ny, nx), dtype=bool)
    r0, r1, c0, c1 = _disk_window(grid, positions, radius)
    if r0 >= r1 or c0 >= c1:
        return mask
    # Every interval lies in the window, so the difference array and its running sum
    # cover the window only.
    height, width = r1 - r0, c1 - c0
    stride = width + 1
    # Per-row difference array: +1 where an interval starts, -1 one past its end. Counts
    # stay below 2**53, so float64 weights (one bincount) sum exactly.
    diff = np.zeros(height * stride)
    rows_per_robot = 2 * (int(math.ceil(radius / grid.resolution)) + 1) + 1
    batch = max(1, _SENSE_BATCH_ELEMENTS // rows_per_robot)
    for lo in range(0, positions.shape[0], batch):
        rows, c_lo, c_hi = _disk_intervals(grid, positions[lo : lo + batch], radius)
        flat = (rows - r0) * stride - c0
        marks = np.concatenate([flat + c_lo, flat + c_hi + 1])
        signs = np.concatenate([np.ones(flat.size), -np.ones(flat.size)])
        diff += np.bincount(marks, weights=signs, minlength=height * stride)
    coverage = np.cumsum(diff.reshape(height, stride), axis=1)
    mask[r0:r1, c0:c1] = coverage[:, :width] > 0.5
    return mask


def _visible_cells(
    occluders: np.ndarray,
    grid: OccupancyGrid,
    positions: np.ndarray,
    radius: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the cells in line of sight within the disk of each robot.

    A segment can only meet cells inside the bounding box of its two end cells, so a
    summed-area table first clears every candidate whose box holds no occluder other than
    the target and robot cells; only the rest are sampled.
    """
    ny, nx = grid.shape
    res = grid.resolution
    x0, y0 = grid.origin
    half = int(math.ceil(radius / res)) + 1
    # Pad so that every cell a robot's disk can reach has an index (padding is free space).
    pad = half + 1
    occ = np.zeros((ny + 2 * pad, nx + 2 * pad), dtype=bool)
    occ[pad:-pad, pad:-pad] = occluders
    width = occ.shape[1]
    occ_flat = occ.ravel()
    table = np.zeros((occ.shape[0] + 1, width + 1), dtype=np.int64)
    table[1:, 1:] = np.cumsum(np.cumsum(occ, axis=0), axis=1)
    off = np.arange(-half, half + 1)
    d_rows, d_cols = (a.ravel() for a in np.meshgrid(off, off, indexing="ij"))
    n_samples = int(math.ceil(3.0 * radius / res)) + 1
    occluder_grid = OccupancyGrid(occluders, res, grid.origin)
    t = np.arange(1, n_samples) / n_samples  # interior points of each segment
    batch = max(1, _OCCLUSION_BATCH_ELEMENTS // (d_rows.size * 8))
    out_rows, out_cols = [], []
    for lo in range(0, positions.shape[0], batch):
        p = positions[lo : lo + batch]
        r_cell = np.floor((p[:, 1] - y0) / res).astype(np.int64)
        c_cell = np.floor((p[:, 0] - x0) / res).astype(np.int64)
        rows = r_cell[:, None] + d_rows[None, :]
        cols = c_cell[:, None] + d_cols[None, :]
        dx = x0 + (cols + 0.5) * res - p[:, 0:1]
        dy = y0 + (rows + 0.5) * res - p[:, 1:2]
        keep = (dx * dx + dy * dy <= radius * radius) & (rows >= 0) & (rows < ny)
        keep &= (cols >= 0) & (cols < nx)
        robot, cand = np.nonzero(keep)
        rows_k, cols_k = rows[robot, cand], cols[robot, cand]
        dx_k, dy_k = dx[robot, cand], dy[robot, cand]
        # Occluders in the bounding box of (robot cell, target cell), padded coordinates.
        rr, rc = r_cell[robot] + pad, c_cell[robot] + pad
        tr, tc = rows_k + pad, cols_k + pad
        r_lo, r_hi = np.minimum(rr, tr), np.maximum(rr, tr) + 1
        c_lo, c_hi = np.minimum(rc, tc), np.maximum(rc, tc) + 1
        in_box = table[r_hi, c_hi] - table[r_lo, c_hi] - table[r_hi, c_lo] + table[r_lo, c_lo]
        target_flat = tr * width + tc
        robot_flat = rr * width + rc
        in_box -= occ_flat[target_flat]
        in_box -= occ_flat[robot_flat] & (robot_flat != target_flat)
        seen = in_box == 0
        check = np.flatnonzero(~seen)
        if check.size:
            seen[check] = ~occluder_grid.segments_blocked(
                p[robot[check]],
                np.column_stack([dx_k[check], dy_k[check]]),
                fractions=t,
                outside="free",  # the padding: free space
                skip_end_cells=True,
            )
        out_rows.append(rows_k[seen])
        out_cols.append(cols_k[seen])
    if not out_rows:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(out_rows), np.concatenate(out_cols)


def sensed_mask(
    grid: OccupancyGrid,
    positions: ArrayLike,
    radius: float,
    *,
    occlusion: bool = False,
    truth: OccupancyGrid | None = None,
) -> np.ndarray:
    """Cells covered by the robots' range sensors, S(t) of the paper (Section II).

    A cell is sensed when its centre lies within ``radius`` of some robot (closed disk);
    see the module docstring for the exact, vectorised method.

    Parameters
    ----------
    grid : OccupancyGrid
        Supplies the geometry (shape, resolution, origin); its occupancy is not used unless
        it is also the occluder (``occlusion=True`` and ``truth=None``).
    positions : array_like, shape (n, 2)
        Robot positions (km); robots outside the grid still sense the cells within reach.
    radius : float
        Sensor range r (km), > 0.
    occlusion : bool, keyword-only
        If True, cells hidden behind occupied ``truth`` cells are not sensed (line of sight).
        Off by default, as in the paper.
    truth : OccupancyGrid or None, keyword-only
        The occluding obstacles (same geometry as ``grid``); defaults to ``grid``.

    Returns
    -------
    ndarray of bool, shape (ny, nx)
    """
    p = _points_array(positions, "positions")
    if not np.all(np.isfinite(p)):
        raise ValueError("positions contain non-finite values (NaN or inf)")
    if not (_is_real(radius) and math.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be a positive finite number, got {radius!r}")
    radius = float(radius)
    if p.shape[0] == 0:
        return np.zeros(grid.shape, dtype=bool)
    if not occlusion:
        return _disk_union(grid, p, radius)
    occ_grid = grid if truth is None else truth
    if not occ_grid.same_geometry(grid):
        raise ValueError(
            f"truth must have the geometry of grid (shape {grid.shape}, resolution "
            f"{grid.resolution}, origin {grid.origin}); got shape {occ_grid.shape}, "
            f"resolution {occ_grid.resolution}, origin {occ_grid.origin}"
        )
    occluders = occ_grid.occupied
    # Distance from each cell centre to the nearest occupied cell centre, km (inf if none).
    if occluders.any():
        clearance = ndimage.distance_transform_edt(~occluders) * grid.resolution
    else:
        clearance = np.full(grid.shape, np.inf)
    rows, cols, inside = grid.cell_index(p)
    # A robot lies within resolution / sqrt(2) of its cell centre; samples lie within the
    # disk, and a sample can sit in an occupied cell only if that cell's centre is within
    # radius + resolution / sqrt(2) of the robot.
    free_view = inside & (clearance[rows, cols] > radius + math.sqrt(2.0) * grid.resolution)
    mask = (
        _disk_union(grid, p[free_view], radius) if free_view.any() else np.zeros(grid.shape, bool)
    )
    shadowed = p[~free_view]
    if shadowed.shape[0]:
        vis_rows, vis_cols = _visible_cells(occluders, grid, shadowed, radius)
        mask[vis_rows, vis_cols] = True
    return mask


@dataclass(frozen=True)
class SensorParams:
    """The robots' range sensor (paper Section II).

    Parameters
    ----------
    radius : float
        Field-of-view radius :math:`r` (km), > 0.
    occlusion : bool
        Line-of-sight sensing: obstacles hide what lies behind them (see
        :func:`sensed_mask`).

    Raises
    ------
    ParameterError
        Naming each rejected field.
    """

    radius: float = 1.0
    occlusion: bool = False

    def __post_init__(self) -> None:
        check = Checks(self)
        check.number("radius", rule="must be > 0", test=lambda v: v > 0)
        check.flag("occlusion")
        check.done()
