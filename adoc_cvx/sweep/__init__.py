"""Sweeps: many runs over scenarios × methods × solvers × seeds × overrides, on Dask.

>>> from adoc_cvx.sweep import run_sweep, build_report     # doctest: +SKIP
>>> result = run_sweep("sweep.yaml", "sweeps/table1", workers=2)  # doctest: +SKIP
>>> report = build_report("sweeps/table1")                 # doctest: +SKIP

Modules: :mod:`~adoc_cvx.sweep.overrides` (dotted-key overrides, ``--set``),
:mod:`~adoc_cvx.sweep.spec` (the sweep file), :mod:`~adoc_cvx.sweep.cells` (its product of
validated configurations), :mod:`~adoc_cvx.sweep.runner` (running the cells on Dask),
:mod:`~adoc_cvx.sweep.table` (the results table), :mod:`~adoc_cvx.sweep.report` (statistics,
Markdown and figures of a sweep directory). This layer sits between the API and the CLI.
"""

from .cells import KEY_COLUMNS, Cell, config_hash, expand_cells
from .overrides import apply_overrides, check_dotted_key, parse_override
from .report import REPORT_DIR, SweepReport, build_report, success_rates, sweep_statistics
from .runner import BLAS_ENV, TIMING_COLUMNS, SweepProgress, SweepResult, run_cell, run_sweep
from .spec import SWEEP_KEYS, FamilyScenarios, SweepSpec, load_sweep, spec_to_dict
from .table import RESULTS_CSV, RESULTS_PARQUET, ResultsTable, read_results

__all__ = [
    "apply_overrides",
    "parse_override",
    "check_dotted_key",
    "SweepSpec",
    "FamilyScenarios",
    "load_sweep",
    "spec_to_dict",
    "SWEEP_KEYS",
    "Cell",
    "expand_cells",
    "config_hash",
    "KEY_COLUMNS",
    "run_sweep",
    "run_cell",
    "SweepResult",
    "SweepProgress",
    "BLAS_ENV",
    "TIMING_COLUMNS",
    "ResultsTable",
    "read_results",
    "RESULTS_PARQUET",
    "RESULTS_CSV",
    "build_report",
    "sweep_statistics",
    "success_rates",
    "SweepReport",
    "REPORT_DIR",
]
