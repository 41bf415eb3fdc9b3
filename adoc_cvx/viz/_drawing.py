"""Drawing helpers shared by the static figures and the animation of :mod:`adoc_cvx.viz`.

Obstacle maps are drawn from ``OccupancyGrid.occupied`` with ``origin="lower"`` and the
grid's ``extent`` (rows are y), so the image array *is* the occupancy array.
"""

from __future__ import annotations

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from adoc_cvx.world import OccupancyGrid

__all__ = [
    "obstacle_cmap",
    "style_axes",
    "draw_map",
    "check_positions",
    "robot_subset",
    "frame_indices",
    "fixed_margins",
]

_OBSTACLE_GREY = "0.55"
# margins in inches around a grid of axes: room for tick labels, axis labels and a title
_LEFT_IN, _RIGHT_IN, _BOTTOM_IN, _TOP_IN = 0.7, 0.2, 0.6, 0.4
_GAP_W_IN, _GAP_H_IN = 0.8, 0.85


def fixed_margins(fig: Figure, nrows: int, ncols: int, *, gap_h_in: float = _GAP_H_IN) -> None:
    """Place a grid of axes with fixed margins in inches (tick labels, labels, a title per
    axes) instead of a layout engine: constrained layout measured every text twice per
    save, 30-40 % of the save time of these figures (``benchmarks/run.py --figures``)."""
    width, height = fig.get_size_inches()
    axes_w = (width - _LEFT_IN - _RIGHT_IN - (ncols - 1) * _GAP_W_IN) / ncols
    axes_h = (height - _BOTTOM_IN - _TOP_IN - (nrows - 1) * gap_h_in) / nrows
    fig.subplots_adjust(
        left=_LEFT_IN / width,
        right=1.0 - _RIGHT_IN / width,
        bottom=_BOTTOM_IN / height,
        top=1.0 - _TOP_IN / height,
        wspace=_GAP_W_IN / axes_w,
        hspace=gap_h_in / axes_h,
    )


def obstacle_cmap() -> ListedColormap:
    """White free cells, grey obstacles."""
    # a fresh colormap per image: colormaps are mutable, so no shared module-level instance
    return ListedColormap(["white", _OBSTACLE_GREY])


def style_axes(ax: Axes, extent: tuple[float, float, float, float]) -> None:
    """Limits ``extent = (x_min, x_max, y_min, y_max)`` in km, equal aspect, axis labels."""
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (km)")
    ax.set_ylabel("y (km)")


def draw_map(ax: Axes, grid: OccupancyGrid, *, overlay: bool = False):
    """Draw an occupancy grid: grey obstacles on white, or (``overlay``) grey obstacles on top
    of whatever is already drawn (free cells masked out)."""
    occupied = grid.occupied
    if overlay:
        data = np.ma.masked_array(occupied.astype(float), mask=~occupied)
        return ax.imshow(
            data,
            origin="lower",
            extent=grid.extent,
            cmap=ListedColormap([_OBSTACLE_GREY]),
            vmin=0.0,
            vmax=1.0,
            interpolation="nearest",
            alpha=0.9,
        )
    return ax.imshow(
        occupied.astype(float),
        origin="lower",
        extent=grid.extent,
        cmap=obstacle_cmap(),
        vmin=0.0,
        vmax=1.0,
        interpolation="nearest",
    )


def check_positions(positions: ArrayLike, name: str = "positions") -> np.ndarray:
    """``positions`` as a float array of shape (T, N, 2) with T, N >= 1, or ValueError."""
    pos = np.asarray(positions, dtype=float)
    if pos.ndim != 3 or pos.shape[2] != 2 or pos.shape[0] == 0 or pos.shape[1] == 0:
        raise ValueError(f"{name} must have shape (T, N, 2) with T, N >= 1, got {pos.shape}")
    return pos


def robot_subset(n_robots: int, max_robots: int | None) -> np.ndarray:
    """Indices of the robots drawn, shape (n_drawn,): all, or ``max_robots`` evenly spaced."""
    if max_robots is None or n_robots <= max_robots:
        return np.arange(n_robots)
    if max_robots < 1:
        raise ValueError(f"max_robots must be positive or None, got {max_robots}")
    # evenly spaced indices: deterministic and spread over the whole swarm
    return np.unique(np.linspace(0, n_robots - 1, int(max_robots)).round().astype(np.intp))


def frame_indices(n_steps: int, every: int) -> np.ndarray:
    """Rows ``0, every, 2 every, ...`` and the last one ``n_steps - 1``, shape (n_frames,)."""
    if int(every) < 1:
        raise ValueError(f"every must be a positive integer, got {every}")
    return np.unique(np.r_[np.arange(0, n_steps, int(every)), n_steps - 1])
