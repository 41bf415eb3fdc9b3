"""Running a sweep: every cell in a Dask worker (or serially), rows into the results table.

The cells run on Dask distributed through a :class:`distributed.Client`: by default on a
:class:`~distributed.LocalCluster` of worker processes (one thread each, BLAS threads pinned
to one), or on an existing cluster given by its scheduler address — the same code path.
Each cell runs :func:`adoc_cvx.api.run_config` in the worker, writes its run directory
``DIR/runs/<cell_id>/`` there (:meth:`adoc_cvx.api.RunResult.save`, data files all or
none), and sends back only a small row: the cell's keys, every scalar metric, the wall
time, a status and an error message. The scheduler never holds trajectories. With an
existing cluster the workers write the run directories themselves, so ``DIR`` must be on a
file system they share with the client.

A cell's result does not depend on where it runs: its configuration (and hence its seed) is
fixed before it is sent, and BLAS runs single-threaded in every cell (also in serial runs).

Row columns
-----------
The key columns :data:`~adoc_cvx.sweep.cells.KEY_COLUMNS` and one per ``set`` key, then
``status`` (the run's status — ``success``, ``max_steps``, ``unreachable``,
``solver_failed`` — or ``error`` when the cell raised), ``error`` (the exception, else
empty), ``success``, ``wall_time_s`` (the cell in its worker, run and save), ``n_warnings``
and ``warnings`` (the package's log records of level WARNING or above during the cell, the
first few joined by `` | ``), every scalar of the run's ``metrics.json``, and
``environment`` (what the cell ran with, one line of
:func:`~adoc_cvx.sim.environment_summary`: package versions, CPU, numpy's SIMD kernels and
BLAS; a result that does not reproduce elsewhere can be traced by it). The warnings
of cells that ran in workers are logged again in the client (logger ``adoc_cvx.sweep``, one
line per cell), so that the CLI shows them as it shows a single run's.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import time
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from adoc_cvx.config import ScenarioConfig
from adoc_cvx.io import METRICS_FILE, atomic_write
from adoc_cvx.sim import environment_summary

from .cells import Cell, expand_cells
from .spec import SweepSpec, load_sweep, spec_to_dict
from .table import RESULTS_PARQUET, ResultsTable

__all__ = [
    "run_sweep",
    "run_cell",
    "SweepResult",
    "SweepProgress",
    "BLAS_ENV",
    "TIMING_COLUMNS",
    "RUNS_DIR",
]

#: Environment of LocalCluster workers: single-threaded BLAS (one process per core).
BLAS_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: Columns that measure time, hence differ between two runs of the same cell.
TIMING_COLUMNS = ("wall_time_s", "solution_time_s")
#: Sub-directory of the sweep directory holding one run directory per cell.
RUNS_DIR = "runs"
SWEEP_FILE = "sweep.yaml"
_CONNECT_TIMEOUT_S = 30
_MAX_WARNINGS_KEPT = 10
_LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class SweepProgress:
    """What :func:`run_sweep` passes to its ``progress`` callback after each cell.

    Attributes
    ----------
    done, failed, total : int
        Cells finished in this call (``failed``: with status ``error``) out of ``total``
        to run.
    skipped : int
        Cells skipped by ``resume``.
    row : mapping or None
        The row just recorded (None for the first call, before any cell ends).
    """

    done: int
    failed: int
    total: int
    skipped: int
    row: Mapping[str, Any] | None


@dataclass(frozen=True)
class SweepResult:
    """The outcome of :func:`run_sweep`.

    Attributes
    ----------
    out_dir : Path
    table : pandas.DataFrame
        The whole results table (also rows of cells skipped by ``resume``).
    n_cells, n_skipped, n_run, n_errors : int
        Cells of the sweep, skipped (resume), run to their end in this call, and of those
        the ones that raised.
    interrupted : bool
        Ctrl-C stopped the sweep; the rows of the finished cells are kept.
    """

    out_dir: Path
    table: Any
    n_cells: int
    n_skipped: int
    n_run: int
    n_errors: int
    interrupted: bool

    @property
    def results_path(self) -> Path:
        return self.out_dir / RESULTS_PARQUET


def _scalars(metrics: Mapping[str, Any]) -> dict[str, Any]:
    scalar = bool | int | float | str
    return {k: v for k, v in metrics.items() if v is None or isinstance(v, scalar)}


class _WarningCapture(logging.Handler):
    """Collects the package's warnings during one cell."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(" ".join(record.getMessage().split()))

    def columns(self) -> dict[str, Any]:
        kept = self.messages[:_MAX_WARNINGS_KEPT]
        more = len(self.messages) - len(kept)
        text = " | ".join(kept + ([f"... ({more} more)"] if more else []))
        return {"n_warnings": len(self.messages), "warnings": text or None}


@contextlib.contextmanager
def _captured_warnings() -> Iterator[_WarningCapture]:
    logger = logging.getLogger("adoc_cvx")
    capture = _WarningCapture()
    logger.addHandler(capture)
    try:
        yield capture
    finally:
        logger.removeHandler(capture)


def run_cell(config: ScenarioConfig, keys: Mapping[str, Any], run_dir: str) -> dict[str, Any]:
    """Run one cell and write its run directory; runs in a worker.

    Parameters
    ----------
    config : ScenarioConfig
        The cell's validated configuration.
    keys : mapping
        The cell's key columns (:meth:`Cell.keys`).
    run_dir : str
        Where the run is written (``output.figures`` and ``output.animation`` of the config
        say whether figures are drawn).

    Returns
    -------
    dict
        The cell's row (see the module docstring); ``status == "interrupted"`` (nothing
        written) when Ctrl-C stopped the simulation.
    """
    from threadpoolctl import threadpool_limits

    from adoc_cvx.api import run_config

    start = time.perf_counter()
    row = dict(keys)
    with _captured_warnings() as capture:
        try:
            with threadpool_limits(limits=1):
                result = run_config(config)
            if result.status != "interrupted":
                figures, animation = config.output.figures, config.output.animation
                result.save(run_dir, figures=figures, animation=animation)
        except Exception as exc:  # a failing cell is recorded; the sweep goes on
            error = f"{type(exc).__name__}: {exc}"
            return row | _failure("error", error, start) | capture.columns()
    if result.status == "interrupted":
        return row | _failure("interrupted", None, start) | capture.columns()
    head = {
        "status": result.status,
        "error": None,
        "success": bool(result.success),
        "wall_time_s": time.perf_counter() - start,
    } | capture.columns()
    scalars = {k: v for k, v in _scalars(result.metrics).items() if k not in row | head}
    environment = result.metrics.get("environment")
    return row | head | scalars | {"environment": environment_summary(environment)}


def _failure(status: str, error: str | None, start: float | None) -> dict[str, Any]:
    """The columns of a cell without a result; ``start``: its ``perf_counter`` start (None:
    not measured, e.g. the worker died)."""
    return {
        "status": status,
        "error": error,
        "success": False,
        "wall_time_s": math.nan if start is None else time.perf_counter() - start,
    }


def _run_dir(out: Path, cell: Cell) -> Path:
    return out / RUNS_DIR / cell.cell_id


class _Recorder:
    """Adds each finished cell's row to the table and reports progress."""

    def __init__(
        self, table: ResultsTable, progress, total: int, skipped: int, relog: bool
    ) -> None:
        self.table, self.progress, self.relog = table, progress, relog
        self.total, self.skipped = total, skipped
        self.done = self.failed = 0
        self._report(None)

    def _report(self, row: Mapping[str, Any] | None) -> None:
        if self.progress is not None:
            self.progress(SweepProgress(self.done, self.failed, self.total, self.skipped, row))

    def __call__(self, row: Mapping[str, Any]) -> None:
        if row["status"] == "interrupted":  # Ctrl-C inside a serial cell's simulation
            raise KeyboardInterrupt
        if self.relog and row.get("warnings"):
            _LOG.warning("%s: %s", row["cell_id"], row["warnings"])
        self.table.add(row)
        self.done += 1
        self.failed += row["status"] == "error"
        self._report(row)


def _cpu_count() -> int:
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def _warm_up() -> None:
    """Import the simulator in a worker before its first cell."""
    import adoc_cvx.api  # noqa: F401


@contextlib.contextmanager
def _client(scheduler: str | None, workers: int | None) -> Iterator[Any]:
    """A Dask client: of the cluster at ``scheduler``, else of a new LocalCluster."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        with Client(scheduler, timeout=_CONNECT_TIMEOUT_S, set_as_default=False) as client:
            if workers is not None:
                client.wait_for_workers(workers, timeout=_CONNECT_TIMEOUT_S)
            client.run(_warm_up)
            yield client
        return
    with (
        LocalCluster(
            n_workers=workers or _cpu_count(),
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,  # no dashboard; its HTTP server on a free port:
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
            silence_logs=logging.ERROR,
            env=BLAS_ENV,
            preload=["adoc_cvx.sweep._worker"],  # Ctrl-C is the client's to handle
        ) as cluster,
        Client(cluster, set_as_default=False) as client,
    ):
        client.run(_warm_up)
        yield client


def _run_distributed(
    cells: Sequence[Cell], out: Path, record: _Recorder, scheduler: str | None, workers: int | None
) -> None:
    from distributed import as_completed

    if not cells:
        return
    token = uuid.uuid4().hex[:8]
    with _client(scheduler, workers) as client:
        futures = {
            client.submit(
                run_cell,
                cell.config,
                cell.keys(),
                str(_run_dir(out, cell)),
                key=f"adoc-cell-{cell.cell_id}-{token}",
                pure=False,
            ): cell
            for cell in cells
        }
        try:
            for future in as_completed(futures, loop=client.loop):
                cell = futures[future]
                try:
                    row = future.result()
                except Exception as exc:  # the worker died, or the task could not be sent
                    row = cell.keys() | _failure("error", f"{type(exc).__name__}: {exc}", None)
                future.release()
                record(row)
        except BaseException:  # Ctrl-C (or a failing write): stop what is still pending
            client.cancel(list(futures))
            raise


def _run_serially(cells: Sequence[Cell], out: Path, record: _Recorder, *_: Any) -> None:
    for cell in cells:  # whole simulations, one after another
        record(run_cell(cell.config, cell.keys(), str(_run_dir(out, cell))))


def _is_done(cell: Cell, table: ResultsTable, out: Path) -> bool:
    return cell.cell_id in table and (_run_dir(out, cell) / METRICS_FILE).is_file()


def run_sweep(
    sweep: SweepSpec | str | os.PathLike | Mapping[str, Any],
    out_dir: str | os.PathLike,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    serial: bool = False,
    resume: bool = False,
    progress: Callable[[SweepProgress], None] | None = None,
) -> SweepResult:
    """Run every cell of a sweep and write ``DIR/results.parquet`` and ``DIR/results.csv``.

    Parameters
    ----------
    sweep : SweepSpec, path or mapping
        A sweep file (see :mod:`adoc_cvx.sweep.spec`) or its contents.
    out_dir : path
        The sweep directory: ``results.parquet``, ``results.csv``, ``sweep.yaml`` and
        ``runs/<cell_id>/`` per cell.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://HOST:PORT``); default: a new
        LocalCluster on this machine.
    workers : int, optional
        LocalCluster: the number of worker processes (default: the cores available).
        With ``scheduler``: wait until that many workers are connected.
    serial : bool
        Run the cells one after another in this process, without Dask.
    resume : bool
        Skip the cells whose row and run directory exist (cells that raised are run again).
    progress : callable, optional
        Called with a :class:`SweepProgress` before the first cell and after each cell.

    Returns
    -------
    SweepResult
        ``interrupted`` when Ctrl-C stopped the sweep (pending cells are cancelled, the
        finished rows kept).

    Raises
    ------
    ConfigError
        Before any work, for a bad sweep file or any invalid cell (see :func:`expand_cells`).
    FileExistsError
        If ``out_dir`` already holds a results table and ``resume`` is False.
    """
    spec = sweep if isinstance(sweep, SweepSpec) else load_sweep(sweep)
    cells = expand_cells(spec)
    out = Path(out_dir)
    if (out / RESULTS_PARQUET).exists() and not resume:
        raise FileExistsError(
            f"{str(out)!r} already holds a sweep's results; resume it or choose another directory"
        )
    table = ResultsTable(out, order=[cell.cell_id for cell in cells])
    todo = [cell for cell in cells if not (resume and _is_done(cell, table, out))]
    _write_spec(spec, out)
    skipped = len(cells) - len(todo)
    record = _Recorder(table, progress, total=len(todo), skipped=skipped, relog=not serial)
    execute = _run_serially if serial else _run_distributed
    interrupted = False
    try:
        execute(todo, out, record, scheduler, workers)
    except KeyboardInterrupt:
        interrupted = True
    return SweepResult(
        out_dir=out,
        table=table.frame(),
        n_cells=len(cells),
        n_skipped=len(cells) - len(todo),
        n_run=record.done,
        n_errors=record.failed,
        interrupted=interrupted,
    )


def _write_spec(spec: SweepSpec, out: Path) -> None:
    import yaml

    with atomic_write(out / SWEEP_FILE, "w") as handle:
        yaml.safe_dump(spec_to_dict(spec), handle, sort_keys=False)
