"""Figures and animations of runs: static figures in :mod:`.figures`, the GIF in
:mod:`.animation`, both written atomically through :mod:`adoc_cvx.io`; figures drawn in worker
processes in :mod:`.workers`.

The names of :mod:`.figures` and :mod:`.animation` are loaded on first use (PEP 562), so
importing this package, e.g. for :class:`FigureWorkers`, does not import matplotlib.
"""

from __future__ import annotations

import importlib
from typing import Any

from .workers import PLOT_FUNCTIONS, FigureJob, FigureWorkers, PendingFigures, render_figure

#: the lazily loaded names and their module
_LAZY = {
    **{name: "figures" for name in ("pdf_grid", *PLOT_FUNCTIONS, "save_figure")},
    "save_animation": "animation",
}

__all__ = [
    *_LAZY,
    "FigureJob",
    "FigureWorkers",
    "PendingFigures",
    "render_figure",
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
