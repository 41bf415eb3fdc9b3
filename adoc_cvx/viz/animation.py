"""Animated GIF of a run: the robots moving over the (learned) obstacle map.

Applied to results after a run, like :mod:`adoc_cvx.viz.figures`. The figure is built with
the object API (no pyplot state), laid out once and then frozen, so each frame only moves
the robot markers (and swaps the map image when the map changed). The file is written with
:func:`adoc_cvx.io.atomic_save`: an interrupted animation never leaves a truncated GIF under
the final name.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import PathCollection
from matplotlib.figure import Figure
from matplotlib.image import AxesImage
from numpy.typing import ArrayLike

from adoc_cvx.io import atomic_save
from adoc_cvx.world import OccupancyGrid

from ._drawing import check_positions, draw_map, frame_indices, robot_subset, style_axes

__all__ = ["save_animation"]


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
    pos = check_positions(positions)
    if Path(path).suffix.lower() != ".gif":
        raise ValueError(f"save_animation writes GIF files; path {str(path)!r} must end in .gif")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps}")
    frames = frame_indices(pos.shape[0], every)
    frame_maps = _maps_for_frames(maps, frames, pos.shape[0], map_steps)
    from matplotlib.animation import PillowWriter

    robots = robot_subset(pos.shape[1], max_robots)
    canvas = _Canvas.build(pos[frames[0], robots], frame_maps[0], _title(frames[-1], dt))

    def write(tmp: str) -> None:
        writer = PillowWriter(fps=fps)
        with writer.saving(canvas.fig, tmp, dpi):
            for k, grid in zip(frames, frame_maps, strict=True):
                canvas.show(pos[k, robots], grid, _title(k, dt))
                writer.grab_frame()

    return atomic_save(path, write)


def _title(step: int, dt: float | None) -> str | None:
    """The title of the frame of row ``step``: its time, if ``dt`` (hours) is known."""
    return None if dt is None else f"t = {int(step) * float(dt):.2f} h (k = {int(step)})"


@dataclass
class _Canvas:
    """The figure of an animation, laid out once; :meth:`show` turns it into one frame."""

    fig: Figure
    ax: Axes
    image: AxesImage
    dots: PathCollection
    shown: OccupancyGrid

    @classmethod
    def build(cls, points: np.ndarray, grid: OccupancyGrid, title: str | None) -> _Canvas:
        """The figure with ``points`` (shape (n_drawn, 2)) over ``grid``."""
        fig = Figure(figsize=(6.0, 5.0), layout="constrained")
        ax = fig.subplots()
        image = draw_map(ax, grid)
        dots = ax.scatter(points[:, 0], points[:, 1], s=6, c="C0")
        style_axes(ax, grid.extent)
        if title is not None:
            ax.set_title(title)
        # lay out once, then freeze: the axes stay put between frames, each frame drawn once
        fig.draw_without_rendering()
        fig.set_layout_engine("none")
        return cls(fig, ax, image, dots, grid)

    def show(self, points: np.ndarray, grid: OccupancyGrid, title: str | None) -> None:
        """Move the robots to ``points`` (shape (n_drawn, 2)); swap the map if it changed."""
        if grid is not self.shown:
            self.image.set_data(grid.occupied.astype(float))
            self.shown = grid
        self.dots.set_offsets(points)
        if title is not None:
            self.ax.set_title(title)
