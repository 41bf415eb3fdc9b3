"""Figures of a sweep report: box plots per scenario family and the success heat map.

They are drawn on :class:`matplotlib.figure.Figure` objects (no pyplot state) from the
results table; :func:`adoc_cvx.sweep.build_report` saves them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_family_boxes", "plot_success_heatmap"]

_OUTCOME_COLOURS = {"successes": "#4c9a2a", "failures": "#c0392b"}


def plot_family_boxes(
    runs, family: str, metrics: Sequence[tuple[str, str]], methods: Sequence[str]
) -> Figure:
    """Box plots of a family's runs: one panel per metric, per method a box over its
    successes and one over its failures.

    Parameters
    ----------
    runs : pandas.DataFrame
        The family's rows that ran (no ``error`` rows), with an ``outcome`` column
        (``successes`` / ``failures``) and the metric columns.
    family : str
    metrics : sequence of (column, label)
    methods : sequence of str
        The methods on the horizontal axis, in order.

    Returns
    -------
    Figure
    """
    fig = Figure(figsize=(3.2 * len(metrics), 3.4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(metrics)))
    centres = np.arange(len(methods), dtype=float)
    for ax, (column, label) in zip(axes, metrics, strict=True):
        for shift, (outcome, colour) in zip((-0.18, 0.18), _OUTCOME_COLOURS.items(), strict=True):
            chosen = runs[runs["outcome"] == outcome]
            data, where = [], []
            for i, method in enumerate(methods):  # a handful of methods
                values = chosen.loc[chosen["method"] == method, column].astype(float).dropna()
                if len(values):
                    data.append(values.to_numpy())
                    where.append(centres[i] + shift)
            if data:
                parts = ax.boxplot(data, positions=where, widths=0.3, patch_artist=True)
                for box in parts["boxes"]:
                    box.set(facecolor=colour, alpha=0.5)
        ax.set_xticks(centres, methods, rotation=30)
        ax.set_title(label, fontsize=10)
        ax.set_xlim(-0.6, len(methods) - 0.4)
    handles = [
        axes[0].scatter([], [], marker="s", color=c, alpha=0.5, label=o)
        for o, c in _OUTCOME_COLOURS.items()
    ]
    fig.legend(handles=handles, loc="outside upper right", fontsize=8)
    fig.suptitle(family)
    return fig


def plot_success_heatmap(rates) -> Figure:
    """Success rate of each method (rows) on each family (columns), annotated.

    Parameters
    ----------
    rates : pandas.DataFrame
        Index the methods, columns the families, values in [0, 1] (NaN: no run).

    Returns
    -------
    Figure
    """
    values = rates.to_numpy(dtype=float)
    n_methods, n_families = values.shape
    fig = Figure(figsize=(1.4 + 1.1 * n_families, 1.2 + 0.5 * n_methods), layout="constrained")
    ax = fig.subplots()
    image = ax.imshow(
        np.ma.masked_invalid(values), cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto"
    )
    ax.set_xticks(np.arange(n_families), [str(c) for c in rates.columns], rotation=30)
    ax.set_yticks(np.arange(n_methods), [str(i) for i in rates.index])
    for (i, j), value in np.ndenumerate(values):
        text = "–" if np.isnan(value) else f"{value:.0%}"
        ax.text(j, i, text, ha="center", va="center", fontsize=9)
    fig.colorbar(image, ax=ax, label="success rate")
    ax.set_title("success rate")
    return fig
