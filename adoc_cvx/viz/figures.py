r"""Static figures of a run's results (the paper's Figs. 1–3).

Every function here is applied to results after a run, never inside an algorithm loop. Each
figure function builds a :class:`matplotlib.figure.Figure` directly (object API, no pyplot
state, no global ``rcParams`` changes), so it works headless and nothing leaks between calls;
the caller saves it with :func:`save_figure`. Files are written with
:func:`adoc_cvx.io.atomic_save`: into a temporary file in the destination directory, synced
to disk, then moved over the target with :func:`os.replace`, so an interrupted run never
leaves a truncated PNG under the final name. The GIF animation is in
:mod:`adoc_cvx.viz.animation`.

==================================  ============================================
paper                               function
==================================  ============================================
Fig. 1 (a)–(d)                      :func:`plot_scenario`
Fig. 2 (a)–(d)                      :func:`plot_pdf_snapshots`
Fig. 3, one panel                   :func:`plot_trajectories`
Fig. 3 (a)–(d)                      :func:`plot_method_comparison`
WG distance / arrivals over time    :func:`plot_time_series`
==================================  ============================================

Densities are evaluated with :meth:`adoc_cvx.ot.GMM.pdf` on the pixel centres of a regular
grid over the map's extent (:func:`pdf_grid`), in one vectorised call per mixture. Obstacle
maps are drawn from ``OccupancyGrid.occupied`` with ``origin="lower"`` and the grid's
``extent`` (rows are y), so the image array *is* the occupancy array
(:mod:`adoc_cvx.viz._drawing`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from adoc_cvx.io import atomic_save
from adoc_cvx.ot import GMM
from adoc_cvx.world import OccupancyGrid

from ._drawing import (
    check_positions,
    draw_map,
    fixed_margins,
    frame_indices,
    robot_subset,
    style_axes,
)
from .workers import PLOT_FUNCTIONS

__all__ = ["pdf_grid", *PLOT_FUNCTIONS, "save_figure"]

_DENSITY_CMAP = "viridis"
_PANEL_LETTERS = "abcdefghijklmnopqrstuvwxyz"


def _panel_label(index: int) -> str:
    return f"({_PANEL_LETTERS[index]})" if index < len(_PANEL_LETTERS) else f"({index + 1})"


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
    fig = Figure(figsize=(10.0, 8.0))
    axes = fig.subplots(2, 2).ravel()
    fixed_margins(fig, 2, 2)
    titles = ("initial PDF", "goal PDF", "initial obstacle map", "true obstacle map")
    _draw_density(axes[0], initial, extent, pixels=pixels)
    _draw_density(axes[1], goal, extent, pixels=pixels)
    draw_map(axes[2], prior)
    draw_map(axes[3], truth)
    for k, (ax, title) in enumerate(zip(axes, titles, strict=True)):
        style_axes(ax, extent)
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
    fig = Figure(figsize=(4.0 * ncols, 3.4 * nrows))
    axes = np.atleast_1d(fig.subplots(nrows, ncols)).ravel()
    fixed_margins(fig, nrows, ncols)
    for ax in axes[n:]:
        fig.delaxes(ax)
    for k, (ax, pdf, grid, step) in enumerate(zip(axes, pdfs, maps, steps, strict=False)):
        extent = grid.extent
        _draw_density(ax, pdf, extent, pixels=pixels)
        draw_map(ax, grid, overlay=True)
        style_axes(ax, extent)
        ax.set_title(f"{_panel_label(k)} t = {int(step) * float(dt):.2f} h (k = {int(step)})")
    return fig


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
    pos = check_positions(positions)
    robots = robot_subset(pos.shape[1], max_robots)
    times = frame_indices(pos.shape[0], every)
    if ax is None:
        fig = Figure(figsize=(6.0, 5.0))
        ax = fig.subplots()
        fixed_margins(fig, 1, 1)
    else:
        fig = ax.get_figure(root=True)
    draw_map(ax, obstacle_map)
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
    style_axes(ax, obstacle_map.extent)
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
    fig = Figure(figsize=(7.0, 5.0))
    ax_dist, ax_frac = fig.subplots(2, 1, sharex=True)
    fixed_margins(fig, 2, 1, gap_h_in=0.25)
    ax_dist.plot(t, dist, color="C0")
    ax_dist.set_ylabel("WG distance to goal")
    ax_dist.grid(True, alpha=0.3)
    ax_frac.plot(t, frac, color="C1")
    ax_frac.set_ylim(0.0, 1.05)
    ax_frac.set_ylabel("fraction arrived")
    ax_frac.set_xlabel("t (h)")
    ax_frac.grid(True, alpha=0.3)
    return fig


def save_figure(fig: Figure, path: str | os.PathLike, *, dpi: float = 150) -> Path:
    """Save a figure atomically (:func:`adoc_cvx.io.atomic_save`); the format follows the
    file extension.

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
    return atomic_save(path, lambda tmp: fig.savefig(tmp, format=fmt, dpi=dpi))


def plot_distances(
    robot_km: ArrayLike,
    *,
    dt: float,
    planned_steps: ArrayLike = (),
    planned_km: ArrayLike = (),
    oracle_km: float | None = None,
) -> Figure:
    """The robots' mean distance so far, the planned PDF's path length so far, and the oracle
    distance, against time (hours).

    Parameters
    ----------
    robot_km : array_like, shape (T + 1,)
        The robots' mean distance up to each frame (km).
    dt : float
        Time step in hours.
    planned_steps, planned_km : array_like, shape (S,)
        Steps and the planned path length up to them (km); empty for point-target methods.
    oracle_km : float, optional
        The oracle's mean geodesic distance (a horizontal line).

    Returns
    -------
    Figure
        One axes: the robots' line (data ``(arange(T + 1) * dt, robot_km)``), the planned line
        if given, and the oracle line if given.
    """
    robots = np.asarray(robot_km, dtype=float)
    k_plan = np.asarray(planned_steps, dtype=float)
    plan = np.asarray(planned_km, dtype=float)
    if robots.ndim != 1 or k_plan.shape != plan.shape or plan.ndim != 1:
        raise ValueError(
            "robot_km must be 1-D and planned_steps, planned_km 1-D of equal length, got "
            f"shapes {robots.shape}, {k_plan.shape}, {plan.shape}"
        )
    fig = Figure(figsize=(7.0, 4.0))
    ax = fig.subplots()
    fixed_margins(fig, 1, 1)
    ax.plot(np.arange(robots.size) * float(dt), robots, color="C0", label="robots (mean)")
    if plan.size:
        ax.plot(k_plan * float(dt), plan, color="C2", label="planned PDF")
    if oracle_km is not None and np.isfinite(oracle_km):
        ax.axhline(float(oracle_km), color="0.3", linestyle="--", label="oracle")
    ax.set_xlabel("time (h)")
    ax.set_ylabel("distance so far (km)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right")
    return fig
