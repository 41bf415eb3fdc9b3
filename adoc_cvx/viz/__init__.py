"""Figures and animations of runs: static figures in :mod:`.figures`, the GIF in
:mod:`.animation`, both written atomically through :mod:`adoc_cvx.io`."""

from .animation import save_animation
from .figures import (
    pdf_grid,
    plot_distances,
    plot_method_comparison,
    plot_pdf_snapshots,
    plot_scenario,
    plot_time_series,
    plot_trajectories,
    save_figure,
)

__all__ = [
    "pdf_grid",
    "plot_scenario",
    "plot_pdf_snapshots",
    "plot_trajectories",
    "plot_method_comparison",
    "plot_time_series",
    "plot_distances",
    "save_figure",
    "save_animation",
]
