r"""Figures and animations of a run's results (the paper's Figs. 1–3).

Every function here is applied to results after a run, never inside an algorithm loop. Each
figure function builds a :class:`matplotlib.figure.Figure` directly (object API, no pyplot
state, no global ``rcParams`` changes), so it works headless and nothing leaks between calls;
the caller saves it with :func:`save_figure`. Files are written atomically: into a temporary
file in the destination directory, then moved over the target with :func:`os.replace`, so an
interrupted run never leaves a truncated PNG or GIF under the final name.

==================================  ============================================
paper                               function
==================================  ============================================
Fig. 1 (a)–(d)                      :func:`plot_scenario`
Fig. 2 (a)–(d)                      :func:`plot_pdf_snapshots`
Fig. 3, one panel                   :func:`plot_trajectories`
Fig. 3 (a)–(d)                      :func:`plot_method_comparison`
WG distance / arrivals over time    :func:`plot_time_series`
==================================  ============================================

Densities are evaluated with :meth:`adoc_cvx.gmm.GMM.pdf` on the pixel centres of a regular
grid over the map's extent (:func:`pdf_grid`), in one vectorised call per mixture. Obstacle
maps are drawn from ``OccupancyGrid.occupied`` with ``origin="lower"`` and the grid's
``extent`` (rows are y), so the image array *is* the occupancy array.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Mapping, Sequence
from contextlib import suppress
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from adoc_cvx.ot import GMM
from adoc_cvx.world import OccupancyGrid

__all__ = [
    "pdf_grid",
    "plot_scenario",
    "plot_pdf_snapshots",
    "plot_trajectories",
    "plot_method_comparison",
    "plot_time_series",
    "save_figure",
    "save_animation",
]

_OBSTACLE_GREY = "0.55"
_DENSITY_CMAP = "viridis"
_PANEL_LETTERS = "abcdefghijklmnopqrstuvwxyz"


def _panel_label(index: int) -> str:
    return f"({_PANEL_LETTERS[index]})" if index < len(_PANEL_LETTERS) else f"({index + 1})"


def _obstacle_cmap() -> ListedColormap:
    # a fresh colormap per image: colormaps are mutable, so no shared module-level instance
    return ListedColormap(["white", _OBSTACLE_GREY])


def pdf_grid(
    gmm: GMM, extent: tuple[float, float, float, float], *, pixels: int = 200
) -> np.ndarray:
    """The mixture density on the pixel centres of a regular grid over ``extent``.

    Parameters
    ----------
    gmm : GMM
        A two-dimensional mixture.
    extent : tuple of float
        ``(x_min, x_max, y_min, y_max)`` in km, as ``OccupancyGrid.extent``.
    pixels : int
        Number of pixels along the longer side; the shorter side gets proportionally fewer
        (at least one). Pixel ``(r, c)`` is centred at
        ``(x_min + (c + 0.5) * (x_max - x_min) / nx, y_min + (r + 0.5) * (y_max - y_min) / ny)``.

    Returns
    -------
    ndarray, shape (ny, nx)
        Rows are y, for ``imshow(..., origin="lower", extent=extent)``.
    """
    if gmm.dim != 2:
        raise ValueError(f"gmm must be two-dimensional, got dim {gmm.dim}")
    if int(pixels) < 1:
        raise ValueError(f"pixels must be a positive integer, got {pixels}")
    x0, x1, y0, y1 = (float(v) for v in extent)
    width, height = x1 - x0, y1 - y0
    if not (width > 0 and height > 0):
        raise ValueError(f"extent {extent} must have x_max > x_min and y_max > y_min")
    step = max(width, height) / int(pixels)
    nx = max(1, round(width / step))
    ny = max(1, round(height / step))
    xs = x0 + (np.arange(nx) + 0.5) * (width / nx)
    ys = y0 + (np.arange(ny) + 0.5) * (height / ny)
    gx, gy = np.meshgrid(xs, ys)
    return gmm.pdf(np.column_stack([gx.ravel(), gy.ravel()])).reshape(ny, nx)


def _style_axes(ax: Axes, extent: tuple[float, float, float, float]) -> None:
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (km)")
    ax.set_ylabel("y (km)")


def _draw_map(ax: Axes, grid: OccupancyGrid, *, overlay: bool = False):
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
        cmap=_obstacle_cmap(),
        vmin=0.0,
        vmax=1.0,
        interpolation="nearest",
    )


def _draw_density(ax: Axes, gmm: GMM, extent, *, pixels: int):
    density = pdf_grid(gmm, extent, pixels=pixels)
    return ax.imshow(
        density,
        origin="lower",
        extent=extent,
        cmap=_DENSITY_CMAP,
        interpolation="bilinear",
    )


def plot_scenario(
    initial: GMM,
    goal: GMM,
    prior: OccupancyGrid,
    truth: OccupancyGrid,
    *,
    pixels: int = 200,
) -> Figure:
    """The scenario as in the paper's Fig. 1: initial PDF, goal PDF, prior and true maps.

    Parameters
    ----------
    initial, goal : GMM
        Initial robot PDF :math:`\\wp_0` and goal PDF :math:`\\wp_f`.
    prior : OccupancyGrid
        The obstacle map known at the start (:math:`m_0`).
    truth : OccupancyGrid
        The actual obstacles; its extent is also used for the density panels.
    pixels : int
        Density pixels along the longer side.

    Returns
    -------
    Figure
        Four axes in a 2 x 2 layout, in the order (a) initial, (b) goal, (c) prior, (d) truth.
    """
    extent = truth.extent
    fig = Figure(figsize=(10.0, 8.0), layout="constrained")
    axes = fig.subplots(2, 2).ravel()
    titles = ("initial PDF", "goal PDF", "initial obstacle map", "true obstacle map")
    _draw_density(axes[0], initial, extent, pixels=pixels)
    _draw_density(axes[1], goal, extent, pixels=pixels)
    _draw_map(axes[2], prior)
    _draw_map(axes[3], truth)
    for k, (ax, title) in enumerate(zip(axes, titles, strict=True)):
        _style_axes(ax, extent)
        ax.set_title(f"{_panel_label(k)} {title}")
    return fig


def plot_pdf_snapshots(
    pdfs: Sequence[GMM],
    maps: Sequence[OccupancyGrid],
    steps: Sequence[int],
    *,
    dt: float,
    pixels: int = 200,
) -> Figure:
    """Planned PDFs over the learned obstacle map at several moments (the paper's Fig. 2).

    Parameters
    ----------
    pdfs : sequence of GMM
        The planned PDF at each moment.
    maps : sequence of OccupancyGrid
        The obstacle map learned by then, drawn in grey over the density.
    steps : sequence of int
        Time step of each snapshot; the title shows ``step * dt`` in hours.
    dt : float
        Time step in hours.
    pixels : int
        Density pixels along the longer side.

    Returns
    -------
    Figure
        One axes per snapshot (up to four per row); each holds the density image first and
        the obstacle overlay second.
    """
    n = len(pdfs)
    if n == 0:
        raise ValueError("pdfs is empty; need at least one snapshot")
    if len(maps) != n or len(steps) != n:
        raise ValueError(
            f"pdfs, maps and steps must have equal lengths, got {n}, {len(maps)}, {len(steps)}"
        )
    ncols = min(n, 4)
    nrows = -(-n // ncols)
    fig = Figure(figsize=(4.0 * ncols, 3.4 * nrows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, ncols)).ravel()
    for ax in axes[n:]:
        fig.delaxes(ax)
    for k, (ax, pdf, grid, step) in enumerate(zip(axes, pdfs, maps, steps, strict=False)):
        extent = grid.extent
        _draw_density(ax, pdf, extent, pixels=pixels)
        _draw_map(ax, grid, overlay=True)
        _style_axes(ax, extent)
        ax.set_title(f"{_panel_label(k)} t = {int(step) * float(dt):.2f} h (k = {int(step)})")
    return fig


def _check_positions(positions: ArrayLike, name: str = "positions") -> np.ndarray:
    pos = np.asarray(positions, dtype=float)
    if pos.ndim != 3 or pos.shape[2] != 2 or pos.shape[0] == 0 or pos.shape[1] == 0:
        raise ValueError(f"{name} must have shape (T, N, 2) with T, N >= 1, got {pos.shape}")
    return pos


def _robot_subset(n_robots: int, max_robots: int | None) -> np.ndarray:
    if max_robots is None or n_robots <= max_robots:
        return np.arange(n_robots)
    if max_robots < 1:
        raise ValueError(f"max_robots must be positive or None, got {max_robots}")
    # evenly spaced indices: deterministic and spread over the whole swarm
    return np.unique(np.linspace(0, n_robots - 1, int(max_robots)).round().astype(np.intp))


def _frame_indices(n_steps: int, every: int) -> np.ndarray:
    if int(every) < 1:
        raise ValueError(f"every must be a positive integer, got {every}")
    return np.unique(np.r_[np.arange(0, n_steps, int(every)), n_steps - 1])


def plot_trajectories(
    positions: ArrayLike,
    obstacle_map: OccupancyGrid,
    *,
    ax: Axes | None = None,
    title: str | None = None,
    max_robots: int | None = 500,
    every: int = 1,
) -> Figure:
    """Robot trajectories over an obstacle map: start circles, end diamonds (Fig. 3).

    Parameters
    ----------
    positions : array_like, shape (T, N, 2)
        Robot positions at every step.
    obstacle_map : OccupancyGrid
        Drawn in grey underneath.
    ax : Axes, optional
        Draw into this axes (e.g. a panel of :func:`plot_method_comparison`); a new figure
        with one axes is made otherwise.
    title : str, optional
    max_robots : int or None
        Draw at most this many robots (evenly spaced indices); ``None`` draws all.
    every : int
        Keep every ``every``-th time step of the lines (the last step is always kept).

    Returns
    -------
    Figure
        The figure holding ``ax``. The axes holds one image (the map), one
        :class:`~matplotlib.collections.LineCollection` whose segment ``i`` is robot
        ``robots[i]``'s path, and two scatter collections (starts ``o``, ends ``D``).
    """
    pos = _check_positions(positions)
    robots = _robot_subset(pos.shape[1], max_robots)
    times = _frame_indices(pos.shape[0], every)
    if ax is None:
        fig = Figure(figsize=(6.0, 5.0), layout="constrained")
        ax = fig.subplots()
    else:
        fig = ax.get_figure(root=True)
    _draw_map(ax, obstacle_map)
    colors = _robot_colors(robots.size)
    paths = np.swapaxes(pos[np.ix_(times, robots)], 0, 1)  # (n_drawn, T', 2)
    lines = LineCollection(paths, colors=colors, linewidths=0.6, alpha=0.7, zorder=2)
    ax.add_collection(lines, autolim=False)
    ax.scatter(
        pos[0, robots, 0],
        pos[0, robots, 1],
        marker="o",
        s=14,
        facecolors="none",
        edgecolors=colors,
        linewidths=0.7,
        zorder=3,
        label="start",
    )
    ax.scatter(
        pos[-1, robots, 0],
        pos[-1, robots, 1],
        marker="D",
        s=12,
        c=colors,
        edgecolors="black",
        linewidths=0.3,
        zorder=4,
        label="end",
    )
    _style_axes(ax, obstacle_map.extent)
    if title is not None:
        ax.set_title(title)
    return fig


def _robot_colors(n: int) -> np.ndarray:
    return colormaps["turbo"](np.linspace(0.05, 0.95, max(n, 1)))[:n]


def plot_method_comparison(
    trajectories: Mapping[str, ArrayLike],
    obstacle_map: OccupancyGrid | Mapping[str, OccupancyGrid],
    *,
    max_robots: int | None = 500,
    every: int = 1,
) -> Figure:
    """Trajectories of several methods side by side (the paper's Fig. 3 (a)–(d)).

    Parameters
    ----------
    trajectories : mapping of str to array_like, shape (T, N, 2)
        Method name to its positions, drawn in the mapping's order.
    obstacle_map : OccupancyGrid or mapping of str to OccupancyGrid
        One map for all panels, or one per method (each method learns its own map).
    max_robots, every
        As in :func:`plot_trajectories`.

    Returns
    -------
    Figure
        One axes per method, titled ``"(a) <name>"`` and so on.
    """
    names = list(trajectories)
    if not names:
        raise ValueError("trajectories is empty; need at least one method")
    if isinstance(obstacle_map, Mapping):
        missing = [name for name in names if name not in obstacle_map]
        if missing:
            raise ValueError(f"obstacle_map has no map for methods {missing}")
        maps = [obstacle_map[name] for name in names]
    else:
        maps = [obstacle_map] * len(names)
    fig = Figure(figsize=(4.2 * len(names), 4.0), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(names)))
    for k, (ax, name, grid) in enumerate(zip(axes, names, maps, strict=True)):
        plot_trajectories(
            trajectories[name],
            grid,
            ax=ax,
            title=f"{_panel_label(k)} {name}",
            max_robots=max_robots,
            every=every,
        )
    return fig


def plot_time_series(
    steps: ArrayLike,
    wg_distance: ArrayLike,
    arrived_fraction: ArrayLike,
    *,
    dt: float,
) -> Figure:
    """WG distance to the goal and fraction of robots arrived, against time.

    Parameters
    ----------
    steps : array_like of int, shape (n,)
        Time steps; plotted as ``steps * dt`` hours.
    wg_distance : array_like, shape (n,)
        Distance between the robots' PDF and the goal PDF (NaN leaves a gap).
    arrived_fraction : array_like, shape (n,)
        In [0, 1].
    dt : float
        Time step in hours.

    Returns
    -------
    Figure
        Two axes sharing x: the distance on top, the arrived fraction below; each holds one
        line whose data are ``(steps * dt, values)``.
    """
    k = np.asarray(steps, dtype=float)
    dist = np.asarray(wg_distance, dtype=float)
    frac = np.asarray(arrived_fraction, dtype=float)
    if k.ndim != 1 or dist.shape != k.shape or frac.shape != k.shape:
        raise ValueError(
            "steps, wg_distance and arrived_fraction must be 1-D of equal length, got shapes "
            f"{k.shape}, {dist.shape}, {frac.shape}"
        )
    t = k * float(dt)
    fig = Figure(figsize=(7.0, 5.0), layout="constrained")
    ax_dist, ax_frac = fig.subplots(2, 1, sharex=True)
    ax_dist.plot(t, dist, color="C0")
    ax_dist.set_ylabel("WG distance to goal")
    ax_dist.grid(True, alpha=0.3)
    ax_frac.plot(t, frac, color="C1")
    ax_frac.set_ylim(0.0, 1.05)
    ax_frac.set_ylabel("fraction arrived")
    ax_frac.set_xlabel("t (h)")
    ax_frac.grid(True, alpha=0.3)
    return fig


def _atomic_write(path: str | os.PathLike, write: Callable[[str], None]) -> Path:
    """Call ``write(tmp)`` on a temporary file next to ``path``, then move it into place."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=target.suffix)
    os.close(fd)
    try:
        write(tmp)
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)  # mkstemp creates 0600; give files the usual mode
        os.replace(tmp, target)
    except BaseException:
        with suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return target


def save_figure(fig: Figure, path: str | os.PathLike, *, dpi: float = 150) -> Path:
    """Save a figure atomically; the format follows the file extension.

    Parameters
    ----------
    fig : Figure
    path : str or PathLike
        Destination, e.g. ``"run/fig1.png"``; missing parent directories are created.
    dpi : float

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    ValueError
        If the extension is missing or not a format matplotlib can write.
    """
    fmt = Path(path).suffix.lstrip(".").lower()
    supported = fig.canvas.get_supported_filetypes()
    if fmt not in supported:
        raise ValueError(
            f"cannot save a figure as {str(path)!r}: extension {fmt!r} is not one of "
            f"{sorted(supported)}"
        )
    return _atomic_write(path, lambda tmp: fig.savefig(tmp, format=fmt, dpi=dpi))


def _maps_for_frames(
    maps: OccupancyGrid | Sequence[OccupancyGrid],
    frames: np.ndarray,
    n_steps: int,
    map_steps: Sequence[int] | None,
) -> list[OccupancyGrid]:
    """The map drawn in each frame."""
    if isinstance(maps, OccupancyGrid):
        if map_steps is not None:
            raise ValueError("map_steps needs a sequence of maps, got a single OccupancyGrid")
        return [maps] * len(frames)
    if len(maps) == 0:
        raise ValueError("maps is empty; pass one map or a sequence of maps")
    if map_steps is None:
        if len(maps) != n_steps:
            raise ValueError(
                f"maps has {len(maps)} entries but positions has {n_steps} steps; pass one "
                "map, one per step, or map snapshots with map_steps"
            )
        return [maps[int(k)] for k in frames]
    starts = np.asarray(map_steps)
    if starts.shape != (len(maps),):
        raise ValueError(
            f"map_steps has shape {starts.shape} but maps has {len(maps)} entries; "
            "give one step per map"
        )
    if np.any(np.diff(starts) < 0):
        raise ValueError(f"map_steps must be non-decreasing, got {starts.tolist()}")
    index = np.clip(np.searchsorted(starts, frames, side="right") - 1, 0, len(maps) - 1)
    return [maps[int(i)] for i in index]


def save_animation(
    positions: ArrayLike,
    maps: OccupancyGrid | Sequence[OccupancyGrid],
    path: str | os.PathLike,
    *,
    fps: float = 10.0,
    every: int = 10,
    dt: float | None = None,
    max_robots: int | None = None,
    dpi: float = 80,
    map_steps: Sequence[int] | None = None,
) -> Path:
    """Write an animated GIF of the robots moving over the (learned) obstacle map.

    Parameters
    ----------
    positions : array_like, shape (T, N, 2)
    maps : OccupancyGrid or sequence of OccupancyGrid
        One map for the whole run; or one per row of ``positions`` (the map learned by
        then); or, with ``map_steps``, the map snapshots taken when the map changed.
    path : str or PathLike
        Must end in ``.gif``; written atomically.
    fps : float
        Frames per second of the GIF.
    every : int
        Draw every ``every``-th step (the last step is always drawn).
    dt : float, optional
        Time step in hours; if given, frames are titled with the time.
    max_robots : int or None
        Draw at most this many robots (evenly spaced indices).
    dpi : float
    map_steps : sequence of int, optional
        Non-decreasing row indices of ``positions`` from which each entry of ``maps`` holds
        (``maps[i]`` is drawn for rows ``map_steps[i] <= k < map_steps[i + 1]``; rows before
        ``map_steps[0]`` use ``maps[0]``).

    Returns
    -------
    Path
        The written file. Frames are rows ``0, every, 2 every, ...`` and the last row
        ``T - 1`` (Pillow merges identical consecutive frames into one longer frame).

    Notes
    -----
    Pillow keeps every frame in memory until the file is written, so choose ``every`` so
    that the number of frames stays in the hundreds.
    """
    pos = _check_positions(positions)
    if Path(path).suffix.lower() != ".gif":
        raise ValueError(f"save_animation writes GIF files; path {str(path)!r} must end in .gif")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps}")
    frames = _frame_indices(pos.shape[0], every)
    frame_maps = _maps_for_frames(maps, frames, pos.shape[0], map_steps)
    from matplotlib.animation import PillowWriter

    robots = _robot_subset(pos.shape[1], max_robots)
    fig = Figure(figsize=(6.0, 5.0), layout="constrained")
    ax = fig.subplots()
    first_map = frame_maps[0]
    image = _draw_map(ax, first_map)
    dots = ax.scatter(pos[frames[0], robots, 0], pos[frames[0], robots, 1], s=6, c="C0")
    _style_axes(ax, first_map.extent)
    if dt is not None:
        ax.set_title(f"t = {int(frames[-1]) * float(dt):.2f} h (k = {int(frames[-1])})")
    # lay out once, then freeze: the axes stay put between frames and each frame is drawn once
    fig.draw_without_rendering()
    fig.set_layout_engine("none")

    def write(tmp: str) -> None:
        writer = PillowWriter(fps=fps)
        shown = first_map
        with writer.saving(fig, tmp, dpi):
            for k, grid in zip(frames, frame_maps, strict=True):
                if grid is not shown:
                    image.set_data(grid.occupied.astype(float))
                    shown = grid
                dots.set_offsets(pos[k, robots])
                if dt is not None:
                    ax.set_title(f"t = {int(k) * float(dt):.2f} h (k = {int(k)})")
                writer.grab_frame()

    return _atomic_write(path, write)
