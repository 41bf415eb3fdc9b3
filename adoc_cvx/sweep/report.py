r"""The report of a sweep directory: success rates and medians per method and family.

For each scenario family (the ``family`` column: a generated scenario's family, else the
scenario's name) and method: the success rate over the runs, and the median with its
interquartile range :math:`[Q_1, Q_3]` of :math:`T` (``steps``), :math:`\bar D`
(``mean_distance_km``), :math:`\bar E` (``mean_energy_j_per_kg``), the oracle ratios
(``distance_ratio``, ``time_ratio``, when the table has them), the minimum separation and
the collisions — over the successes and over the failures separately (a failed run stops at
``max_steps`` or earlier, so mixing both would mean little). Cells that raised (status
``error``) are counted, and listed, but enter no statistic. Quantiles are numpy's default
(linear interpolation).

:func:`build_report` writes ``DIR/report/report.md``, ``DIR/report/box_<family>.png`` and
``DIR/report/success_heatmap.png``. The report says what the cells were computed with (the
``environment`` column: package versions, CPU, numpy's and BLAS's kernels), listing each
environment with its cell count when they differ.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from adoc_cvx.io import atomic_write

from .table import read_results

__all__ = ["build_report", "sweep_statistics", "success_rates", "SweepReport", "REPORT_DIR"]

REPORT_DIR = "report"
#: Metric columns of the report and their labels, in order; absent columns are left out.
REPORT_METRICS: tuple[tuple[str, str], ...] = (
    ("steps", "T"),
    ("mean_distance_km", "D̄ (km)"),
    ("mean_energy_j_per_kg", "Ē (J/kg)"),
    ("distance_ratio", "D̄ / oracle"),
    ("time_ratio", "T / oracle"),
    ("min_separation_km", "min separation (km)"),
    ("obstacle_collisions", "collisions"),
    ("swept_collisions", "swept collisions"),
)
#: The metrics drawn in the box plots (when present).
BOX_METRICS = ("steps", "mean_distance_km", "mean_energy_j_per_kg", "distance_ratio", "time_ratio")
OUTCOMES = ("successes", "failures")
_MAX_ERRORS_LISTED = 20


@dataclass(frozen=True)
class SweepReport:
    """A sweep's report.

    Attributes
    ----------
    statistics : pandas.DataFrame
        :func:`sweep_statistics` of the table.
    success_rates : pandas.DataFrame
        :func:`success_rates` of the table.
    markdown : str
        The text of ``report.md``.
    files : tuple of Path
        The files written.
    """

    statistics: Any
    success_rates: Any
    markdown: str
    files: tuple[Path, ...]


def _group_column(table) -> str:
    return "family" if "family" in table.columns else "scenario"


def _metrics(table) -> list[tuple[str, str]]:
    return [(c, label) for c, label in REPORT_METRICS if c in table.columns]


def _runs(table):
    """The rows that ran to their end, with an ``outcome`` column."""
    runs = table[table["status"] != "error"].copy()
    success = runs["success"].astype("boolean").fillna(False).to_numpy(dtype=bool)
    runs["outcome"] = np.where(success, OUTCOMES[0], OUTCOMES[1])
    return runs


def sweep_statistics(table):
    """Median and quartiles of each metric per family, method and outcome.

    Parameters
    ----------
    table : pandas.DataFrame
        A results table (:func:`~adoc_cvx.sweep.read_results`).

    Returns
    -------
    pandas.DataFrame
        Columns ``family`` (or ``scenario``), ``method``, ``outcome`` (``successes`` /
        ``failures``), ``metric``, ``n`` (runs with a value), ``median``, ``q1``, ``q3``;
        a group without runs has no row.
    """
    import pandas as pd

    group = _group_column(table)
    columns = [c for c, _ in _metrics(table)]
    runs = _runs(table)
    values = runs[columns].astype("float64")
    long = pd.concat([runs[[group, "method", "outcome"]], values], axis=1).melt(
        id_vars=[group, "method", "outcome"], var_name="metric", value_name="value"
    )
    grouped = long.dropna(subset=["value"]).groupby(
        [group, "method", "outcome", "metric"], sort=False
    )["value"]
    stats = grouped.agg(
        n="count",
        median="median",
        q1=lambda s: float(np.quantile(s, 0.25)),
        q3=lambda s: float(np.quantile(s, 0.75)),
    )
    return stats.reset_index()


def success_rates(table):
    """Runs, errors, successes and the success rate per family and method.

    Returns
    -------
    pandas.DataFrame
        Columns ``family`` (or ``scenario``), ``method``, ``runs`` (cells that ran to their
        end), ``errors`` (cells that raised), ``successes``, ``success_rate`` (successes /
        runs; NaN without runs).
    """
    group = _group_column(table)
    frame = table[[group, "method"]].copy()
    frame["ran"] = (table["status"] != "error").to_numpy()
    frame["errors"] = ~frame["ran"]
    ok = table["success"].astype("boolean").fillna(False).to_numpy(dtype=bool)
    frame["successes"] = ok & frame["ran"].to_numpy()
    counts = frame.groupby([group, "method"], sort=False)[["ran", "errors", "successes"]].sum()
    counts = counts.rename(columns={"ran": "runs"}).astype(int).reset_index()
    with np.errstate(invalid="ignore", divide="ignore"):
        counts["success_rate"] = counts["successes"] / counts["runs"].replace(0, np.nan)
    return counts


def _fmt(value: float) -> str:
    if value is None or not np.isfinite(value):
        return "–"
    if float(value).is_integer() and abs(value) < 1e6:
        return f"{value:.0f}"
    if abs(value) >= 100:
        return f"{value:.0f}"
    if abs(value) >= 1:
        return f"{value:.2f}"
    return f"{value:.3g}"


def _median_iqr(s: dict[str, Any]) -> str:
    return f"{_fmt(s['median'])} [{_fmt(s['q1'])}, {_fmt(s['q3'])}]"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(r) + " |" for r in rows]


def _rates_section(rates, group: str) -> list[str]:
    families = list(dict.fromkeys(rates[group]))
    methods = list(dict.fromkeys(rates["method"]))
    index = {(r[group], r["method"]): r for r in rates.to_dict("records")}
    rows = []
    for method in methods:
        cells = []
        for family in families:
            r = index.get((family, method))
            if r is None:
                cells.append("–")
                continue
            rate = "–" if r["runs"] == 0 else f"{r['success_rate']:.0%}"
            errors = f", {r['errors']} raised" if r["errors"] else ""
            cells.append(f"{rate} ({r['successes']}/{r['runs']}{errors})")
        rows.append([method, *cells])
    return ["## Success rate", "", *_table(["method", *map(str, families)], rows), ""]


def _family_section(family, stats, rates, group: str, metrics) -> list[str]:
    mine = stats[stats[group] == family]
    index = {(r["method"], r["outcome"], r["metric"]): r for r in mine.to_dict("records")}
    fam_rates = rates[rates[group] == family]
    rows = []
    for r in fam_rates.to_dict("records"):
        for outcome in OUTCOMES:
            n = r["successes"] if outcome == OUTCOMES[0] else r["runs"] - r["successes"]
            cells = []
            for column, _ in metrics:
                s = index.get((r["method"], outcome, column))
                cells.append("–" if s is None else _median_iqr(s))
            rows.append([str(r["method"]), outcome, str(n), *cells])
    header = ["method", "outcome", "runs", *[label for _, label in metrics]]
    return [f"## {family}", "", *_table(header, rows), ""]


def _errors_section(table) -> list[str]:
    errors = table[table["status"] == "error"]
    if errors.empty:
        return []
    lines = ["## Cells that raised", ""]
    for r in errors.head(_MAX_ERRORS_LISTED).to_dict("records"):
        message = " ".join(str(r.get("error") or "").split())
        lines.append(f"- `{r['cell_id']}`: {message}")
    if len(errors) > _MAX_ERRORS_LISTED:
        lines.append(f"- ... and {len(errors) - _MAX_ERRORS_LISTED} more")
    return [*lines, ""]


def _environment_section(table) -> list[str]:
    """What the cells ran with (their ``environment`` column): one line, or each distinct
    environment with its cell count when they differ (cells of older tables have none)."""
    if "environment" not in table.columns:
        return []
    counts = table["environment"].dropna().value_counts(sort=False)
    if counts.empty:
        return []
    if len(counts) == 1:
        return [f"Computed with: {counts.index[0]}.", ""]
    lines = [f"Computed in {len(counts)} environments (cells):", ""]
    lines += [f"- {count}: {env}" for env, count in counts.items()]
    return [*lines, ""]


def report_markdown(table, stats, rates, title: str) -> str:
    """The Markdown text of a report (see :func:`build_report`)."""
    group = _group_column(table)
    n_errors = int((table["status"] == "error").sum())
    lines = [
        f"# Sweep report: {title}",
        "",
        f"{len(table)} cells: {len(table) - n_errors} ran to their end, {n_errors} raised. "
        "Each entry is the median [Q1, Q3] over the successes or over the failures of a "
        "method; cells that raised enter no statistic.",
        "",
        *_environment_section(table),
        *_rates_section(rates, group),
    ]
    metrics = _metrics(table)
    for family in dict.fromkeys(rates[group]):
        lines += _family_section(family, stats, rates, group, metrics)
    lines += _errors_section(table)
    return "\n".join(lines)


def _slug(name: Any) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", str(name)).strip("._") or "family"


def _write_figures(table, rates, group: str, out: Path) -> list[Path]:
    # matplotlib only when figures are drawn (``adoc-cvx run`` imports this package)
    from adoc_cvx.viz import save_figure

    from ._figures import plot_family_boxes, plot_success_heatmap

    runs = _runs(table)
    metrics = [(c, label) for c, label in _metrics(table) if c in BOX_METRICS]
    methods = list(dict.fromkeys(table["method"]))
    written = []
    for family in dict.fromkeys(rates[group]):  # one figure per family
        fam_runs = runs[runs[group] == family]
        if fam_runs.empty or not metrics:
            continue
        fig = plot_family_boxes(fam_runs, str(family), metrics, methods)
        written.append(save_figure(fig, out / f"box_{_slug(family)}.png"))
    grid = rates.pivot(index="method", columns=group, values="success_rate")
    grid = grid.reindex(index=methods, columns=list(dict.fromkeys(rates[group])))
    written.append(save_figure(plot_success_heatmap(grid), out / "success_heatmap.png"))
    return written


def build_report(sweep_dir: str | os.PathLike, *, figures: bool = True) -> SweepReport:
    """Write the report of a sweep directory into ``DIR/report/``.

    Parameters
    ----------
    sweep_dir : path
        A directory written by :func:`~adoc_cvx.sweep.run_sweep`.
    figures : bool
        Also draw ``box_<family>.png`` per family and ``success_heatmap.png``.

    Returns
    -------
    SweepReport

    Raises
    ------
    FileNotFoundError
        If ``sweep_dir`` holds no results table.
    """
    out_dir = Path(sweep_dir)
    table = read_results(out_dir)
    stats = sweep_statistics(table)
    rates = success_rates(table)
    markdown = report_markdown(table, stats, rates, title=str(out_dir))
    out = out_dir / REPORT_DIR
    with atomic_write(out / "report.md", "w") as handle:
        handle.write(markdown)
    files = [out / "report.md"]
    if figures and len(table):
        files += _write_figures(table, rates, _group_column(table), out)
    return SweepReport(stats, rates, markdown, tuple(files))
