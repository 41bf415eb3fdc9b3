"""The Python API used by notebooks and by the CLI (which is a thin layer over it).

>>> from adoc_cvx import load_config, run
>>> config = load_config("small")                        # doctest: +SKIP
>>> result = run(config, method="adoc", solver="emd")    # doctest: +SKIP
>>> result.metrics["success"], result.plot_trajectories()  # doctest: +SKIP
>>> result.save("results/small")                         # doctest: +SKIP
"""

from __future__ import annotations

import contextlib
import io
import os
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from adoc_cvx.exceptions import ConfigError
from adoc_cvx.io import atomic_write, load_run, save_run
from adoc_cvx.methods import method_factory
from adoc_cvx.sim import SimulationResult, StepInfo, initial_grids
from adoc_cvx.sim import simulate as simulate_with
from adoc_cvx.viz import FigureJob, FigureWorkers, PendingFigures

__all__ = [
    "RunResult",
    "ComparisonResult",
    "run",
    "run_config",
    "simulate",
    "compare",
    "comparison_table",
    "save_result",
    "load_result",
    "scenario_figure_job",
    "figures_before_metrics",
]


@dataclass(frozen=True)
class RunResult:
    """One run: its simulation result and the resolved configuration.

    Attributes
    ----------
    config : ScenarioConfig or None
        None for a result loaded from disk (``config_yaml`` holds the text).
    config_yaml : str
    sim : SimulationResult
    """

    config: Any
    config_yaml: str
    sim: SimulationResult

    # --- the fields most used, delegated ---------------------------------------------
    @property
    def method(self) -> str:
        return self.sim.method

    @property
    def status(self) -> str:
        return self.sim.status

    @property
    def message(self) -> str:
        return self.sim.message

    @property
    def success(self) -> bool:
        return self.sim.success

    @property
    def metrics(self) -> dict:
        return self.sim.metrics

    @property
    def positions(self) -> np.ndarray:
        """Robot positions, shape (T + 1, N, 2), km."""
        return self.sim.positions

    @property
    def replan_records(self) -> list:
        return self.sim.replan_records

    # --- figures ----------------------------------------------------------------------
    # each figure is a FigureJob (a plotting function of adoc_cvx.viz and its arguments), so
    # that the CLI can have it drawn in a worker process; ``cost`` is the drawing time in
    # seconds measured on the paper scenario (it only shares the jobs between workers)
    def plot_scenario(self):
        """Fig. 1: initial and goal PDFs, prior and true maps."""
        return self._scenario_job().draw()

    def _scenario_job(self) -> FigureJob:
        if self.config is None:
            raise ValueError("plot_scenario needs the configuration (not stored on disk)")
        return scenario_figure_job(self.config, self.sim.truth, self.sim.prior)

    def plot_snapshots(self, n: int = 4):
        """Fig. 2: the planned PDF over the learned map at ``n`` moments."""
        return self._snapshots_job(n).draw()

    def _snapshots_job(self, n: int = 4) -> FigureJob:
        pdfs = self.sim.planned_pdfs
        if not pdfs:
            raise ValueError(f"method {self.method!r} plans no PDF (it targets points)")
        picks = np.unique(np.linspace(0, len(pdfs) - 1, n).round().astype(int))
        snaps = self.sim.map_snapshots
        snap_steps = np.array([s for s, _ in snaps])
        steps, gmms, maps = [], [], []
        for i in picks:
            step, gmm = pdfs[i]
            j = max(int(np.searchsorted(snap_steps, step, side="right")) - 1, 0)
            steps.append(step)
            gmms.append(gmm)
            maps.append(snaps[j][1])
        return FigureJob("plot_pdf_snapshots", (gmms, maps, steps), {"dt": self._dt()}, cost=0.32)

    def plot_trajectories(self, **kwargs: Any):
        """Robot trajectories over the final learned map (start circles, end diamonds)."""
        return self._trajectories_job(**kwargs).draw()

    def _trajectories_job(self, **kwargs: Any) -> FigureJob:
        kwargs.setdefault("title", self.method)
        args = (self.positions, self.sim.map_snapshots[-1][1])
        return FigureJob("plot_trajectories", args, kwargs, cost=0.22)

    def plot_time_series(self):
        """WG distance to the goal and fraction of robots arrived over time."""
        return self._time_series_job().draw()

    def _time_series_job(self) -> FigureJob:
        args = (self.sim.series_steps, self.sim.wg_distance_series, self.sim.arrived_series)
        return FigureJob("plot_time_series", args, {"dt": self._dt()}, cost=0.08)

    def plot_distances(self):
        """The robots' mean distance so far, the planned PDF's path length so far and the
        oracle distance, against time: how much the plan loses, and how much the tracking."""
        return self._distances_job().draw()

    def _distances_job(self) -> FigureJob:
        from adoc_cvx.sim import cumulative_mean_distance_km

        kwargs = {
            "dt": self._dt(),
            "planned_steps": self.sim.series_steps[: self.sim.planned_distance_series.size],
            "planned_km": self.sim.planned_distance_series,
            "oracle_km": self.metrics.get("oracle_distance_km"),
        }
        args = (cumulative_mean_distance_km(self.positions),)
        return FigureJob("plot_distances", args, kwargs, cost=0.07)

    def _dt(self) -> float:
        if self.config is not None:
            return float(self.config.time.dt)
        import yaml

        return float(yaml.safe_load(self.config_yaml)["time"]["dt"])

    # --- disk -------------------------------------------------------------------------
    def save(
        self,
        out_dir: str | os.PathLike,
        *,
        figures: bool = True,
        animation: bool = False,
        workers: FigureWorkers | None = None,
        drawn: tuple[PendingFigures, ...] = (),
    ) -> Path:
        """Write the run as the CLI does; returns the directory.

        The data files (see :mod:`adoc_cvx.io.results`) are written first, all or none; then
        the figures, each atomically. Figures of an earlier run in the same directory that
        this run does not draw are removed, so the directory describes one run. With
        ``workers`` (:class:`adoc_cvx.viz.FigureWorkers`), the figures are drawn in their
        processes while the data files are written; the files are the same. ``drawn``:
        figures of this run already submitted to ``workers`` (in the order submitted, e.g.
        by :func:`figures_before_metrics`), which are collected instead of drawn again.
        """
        out = Path(out_dir)
        pending = None
        if figures:
            pending = (*drawn, _submit_figures(self, workers, skip=_names(drawn)))
        save_run(self.sim, self.config_yaml, out)
        written = _write_figures(self, pending, out, animation=animation) if figures else set()
        for name in FIGURE_FILES:
            if name not in written:
                with contextlib.suppress(FileNotFoundError):
                    (out / name).unlink()
        return out

    @classmethod
    def load(cls, out_dir: str | os.PathLike) -> RunResult:
        """Read a directory written by :meth:`save` or ``adoc-cvx run``."""
        data = load_run(out_dir)
        m = data["metrics"]
        sim = SimulationResult(
            method=m["method"],
            status=m.get("status", "success" if m["success"] else "max_steps"),
            message=m.get("message", ""),
            positions=data["positions"],
            metrics=m,
            series_steps=data["series_steps"],
            wg_distance_series=data["wg_distance"],
            arrived_series=data["arrived"],
            planned_pdfs=data["planned_pdfs"],
            planned_distance_series=data.get("planned_distance_km", np.zeros(0)),
            map_snapshots=data["map_snapshots"],
            replan_records=data["replans"],
            timings=m.get("timings_s", {}),
            truth=data["truth"],
            prior=data["prior"],
        )
        return cls(config=None, config_yaml=data["config_yaml"], sim=sim)


#: Figure files :meth:`RunResult.save` may write.
FIGURE_FILES = (
    "trajectories.png",
    "time_series.png",
    "distances.png",
    "fig1_scenario.png",
    "fig2_snapshots.png",
    "animation.gif",
)


def _figure_jobs(result: RunResult, *, metrics: bool = True) -> dict[str, Callable[[], FigureJob]]:
    """The figures of ``result`` by file name (``metrics`` False: only those that need no
    metric, which :func:`figures_before_metrics` draws while the metrics are computed)."""
    jobs = {"trajectories.png": result._trajectories_job}
    if result.sim.series_steps.size:  # empty when interrupted before the first step
        jobs["time_series.png"] = result._time_series_job
        if metrics:
            jobs["distances.png"] = result._distances_job
    if result.config is not None:
        jobs["fig1_scenario.png"] = result._scenario_job
    if result.sim.planned_pdfs:
        jobs["fig2_snapshots.png"] = result._snapshots_job
    return jobs


def _submit_figures(
    result: RunResult, workers: FigureWorkers | None, *, skip: set[str] = frozenset()
) -> PendingFigures:
    """Start drawing the run's figures not in ``skip`` (in ``workers``, or here when they
    are collected)."""
    jobs = {name: job() for name, job in _figure_jobs(result).items() if name not in skip}
    return (workers or FigureWorkers(0)).submit(jobs)


def scenario_figure_job(config: Any, truth: Any = None, prior: Any = None) -> FigureJob:
    """Fig. 1 (:meth:`RunResult.plot_scenario`) of ``config`` with its step-0 ``truth`` and
    ``prior`` grids (by default :func:`adoc_cvx.sim.initial_grids`, those a run makes): it
    needs no run, so the CLI has it drawn while the run goes on."""
    if truth is None or prior is None:
        truth, prior = initial_grids(config)
    args = (config.initial, config.goal, prior, truth)
    return FigureJob("plot_scenario", args, cost=0.36)


def figures_before_metrics(
    config: Any, workers: FigureWorkers, drawn: list[PendingFigures]
) -> Callable[[SimulationResult], None]:
    """An ``on_steps_done`` callback for :func:`adoc_cvx.sim.simulate` that submits to
    ``workers`` the figures needing no metric (appending their :class:`PendingFigures`
    to ``drawn``, for :meth:`RunResult.save`), skipping those already in ``drawn``."""

    def submit(sim: SimulationResult) -> None:
        given = _names(drawn)
        partial = RunResult(config=config, config_yaml="", sim=sim)
        jobs = _figure_jobs(partial, metrics=False)
        drawn.append(workers.submit({n: job() for n, job in jobs.items() if n not in given}))

    return submit


def _names(drawn: Sequence[PendingFigures]) -> set[str]:
    """The figure names already submitted in ``drawn``."""
    return {name for pending in drawn for name in pending.names}


def _write_figures(
    result: RunResult, pending: tuple[PendingFigures, ...], out: Path, *, animation: bool
) -> set[str]:
    """Write the figures of ``result`` that ``pending`` draws (and the GIF); returns the
    names written."""
    # the figures are plain matplotlib Figures (no pyplot state): nothing to close, and
    # importing pyplot (its backend machinery) cost more than drawing the time series
    written = set()
    images = {}
    for part in pending:  # in the order submitted: each worker answers its jobs in order
        images.update(part.result())
    for name, image in images.items():
        with atomic_write(out / name, "wb") as handle:
            handle.write(image)
        written.add(name)
    if animation:
        from adoc_cvx.viz import save_animation

        save_animation(
            result.positions,
            [m for _, m in result.sim.map_snapshots],
            out / "animation.gif",
            map_steps=[s for s, _ in result.sim.map_snapshots],
        )
        written.add("animation.gif")
    return written


def simulate(
    config: Any,
    *,
    progress: Callable[[StepInfo], None] | None = None,
    on_steps_done: Callable[[SimulationResult], None] | None = None,
    executor: Executor | None = None,
) -> SimulationResult:
    """Simulate the method named by ``config.planner.method`` (from the registry of
    :mod:`adoc_cvx.methods`) on a validated scenario; see :func:`adoc_cvx.sim.simulate`."""
    factory = method_factory(config.planner.method)
    return simulate_with(
        config, factory, progress=progress, on_steps_done=on_steps_done, executor=executor
    )


def run_config(
    config: Any,
    *,
    progress: Callable[[StepInfo], None] | None = None,
    on_steps_done: Callable[[SimulationResult], None] | None = None,
    executor: Executor | None = None,
) -> RunResult:
    """Simulate a validated :class:`~adoc_cvx.config.ScenarioConfig` (``on_steps_done``,
    ``executor``: see :func:`adoc_cvx.sim.simulate`)."""
    from adoc_cvx.config import dump_config

    sim = simulate(config, progress=progress, on_steps_done=on_steps_done, executor=executor)
    return RunResult(config=config, config_yaml=dump_config(config), sim=sim)


def run(
    config: Any,
    *,
    method: str | None = None,
    solver: str | None = None,
    robots: int | None = None,
    seed: int | None = None,
    progress: Callable[[StepInfo], None] | bool | None = None,
) -> RunResult:
    """Run one method on a scenario.

    Parameters
    ----------
    config : ScenarioConfig, str, path or dict
        A config object, a built-in scenario name, a YAML path or a parsed dict.
    method, solver, robots, seed : optional overrides
    progress : callable, True or None
        A callback receiving :class:`~adoc_cvx.sim.StepInfo`; ``True`` shows a tqdm bar.

    Returns
    -------
    RunResult
    """
    from adoc_cvx.config import ScenarioConfig, load_config, with_overrides

    cfg = config if isinstance(config, ScenarioConfig) else load_config(config)
    cfg = with_overrides(cfg, method=method, solver=solver, robots=robots, seed=seed)
    if progress is True:
        from tqdm.auto import tqdm

        bar = tqdm(total=cfg.time.max_steps, desc=cfg.planner.method, unit="step")

        def _cb(info: StepInfo) -> None:
            bar.update(info.step - bar.n)

        try:
            return run_config(cfg, progress=_cb)
        finally:
            bar.close()
    return run_config(cfg, progress=progress or None)


def save_result(
    result: RunResult,
    config: Any,
    out_dir: str | os.PathLike,
    *,
    figures: bool = True,
    animation: bool = False,
    workers: FigureWorkers | None = None,
    drawn: tuple[PendingFigures, ...] = (),
) -> Path:
    """Write ``result`` to ``out_dir`` (what ``adoc-cvx run`` writes); ``workers`` draw the
    figures, ``drawn`` are those already submitted (see :meth:`RunResult.save`)."""
    if result.config is None:
        result = replace(result, config=config)
    return result.save(out_dir, figures=figures, animation=animation, workers=workers, drawn=drawn)


def load_result(out_dir: str | os.PathLike) -> RunResult:
    """Read a result directory."""
    return RunResult.load(out_dir)


TABLE_COLUMNS = (
    ("method", "Approach"),
    ("steps", "T"),
    ("solution_time_s", "Solution time (s)"),
    ("mean_distance_km", "D(0) (km)"),
    ("mean_energy_j_per_kg", "E(T) (J/kg)"),
    ("success", "Success"),
    ("status", "Status"),
    ("arrived_fraction", "Arrived"),
    ("obstacle_collisions", "Collisions"),
    ("min_separation_km", "Min separation (km)"),
    ("separation_violations", "Separation violations"),
    ("swept_collisions", "Swept collisions"),
    ("robots_slowed_fraction", "Slowed"),
    ("oracle_distance_km", "Oracle D (km)"),
    ("distance_ratio", "D / oracle"),
    ("oracle_steps", "Oracle T"),
    ("time_ratio", "T / oracle"),
)

ALL_METHODS = ("adoc", "pdf-apf", "sapf", "spp")


@dataclass(frozen=True)
class ComparisonResult:
    """Several methods run on the same scenario, seed and initial robot positions.

    Attributes
    ----------
    runs : dict of str to RunResult
        In the order run; when ``interrupted``, only the methods started before Ctrl-C
        (the last one possibly with ``status == "interrupted"``).
    table_markdown, table_csv : str
        Table I of the runs.
    interrupted : bool
        Whether Ctrl-C stopped the comparison before every method had run.
    """

    runs: dict
    table_markdown: str
    table_csv: str
    interrupted: bool = False

    def plot_trajectories(self):
        """Fig. 3: trajectories of every method side by side."""
        from adoc_cvx.viz import plot_method_comparison

        first = next(iter(self.runs.values()))
        return plot_method_comparison(
            {name: r.positions for name, r in self.runs.items()},
            first.sim.map_snapshots[-1][1],
        )

    def save(self, out_dir: str | os.PathLike, *, figures: bool = True) -> Path:
        """Write ``DIR/<method>/`` per method, ``table1.md``, ``table1.csv`` and Fig. 3."""
        from adoc_cvx.io import atomic_write

        out = Path(out_dir)
        for name, r in self.runs.items():  # a handful of methods
            r.save(out / name, figures=figures)
        with atomic_write(out / "table1.md", "w") as fh:
            fh.write(self.table_markdown)
        with atomic_write(out / "table1.csv", "w") as fh:
            fh.write(self.table_csv)
        if figures and self.runs:
            from adoc_cvx.viz import save_figure

            save_figure(self.plot_trajectories(), out / "fig3_trajectories.png")
        return out


def _format_cell(key: str, value: Any) -> str:
    if value is None:  # a non-finite value read back from metrics.json
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if key in ("arrived_fraction", "robots_slowed_fraction"):
        return f"{value:.1%}"
    if isinstance(value, float):
        return f"{value:.4g}" if key == "min_separation_km" else f"{value:.2f}"
    return str(value)


def comparison_table(metrics: dict[str, dict]) -> tuple[str, str]:
    """Table I from each method's metrics: (Markdown, CSV)."""
    import csv

    header = [title for _, title in TABLE_COLUMNS]
    rows = [[_format_cell(k, m.get(k)) for k, _ in TABLE_COLUMNS] for m in metrics.values()]
    md = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    md += ["| " + " | ".join(r) + " |" for r in rows]
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow([k for k, _ in TABLE_COLUMNS])
    for m in metrics.values():
        writer.writerow(["" if m.get(k) is None else m[k] for k, _ in TABLE_COLUMNS])
    return "\n".join(md) + "\n", buffer.getvalue()


def compare(
    config: Any,
    *,
    methods: tuple[str, ...] | list[str] = ALL_METHODS,
    solver: str | None = None,
    robots: int | None = None,
    seed: int | None = None,
    progress: Callable[[str, StepInfo], None] | None = None,
) -> ComparisonResult:
    """Run several methods with the same seed (hence the same initial robot positions).

    Parameters
    ----------
    config : ScenarioConfig, str, path or dict
    methods : sequence of str
        Any of ``adoc``, ``pdf-apf``, ``sapf``, ``spp``.
    progress : callable, optional
        ``progress(method, StepInfo)`` after every step.

    Returns
    -------
    ComparisonResult
        ``interrupted`` is True when Ctrl-C stopped it (the runs done so far are kept).

    Raises
    ------
    ConfigError
        For an empty, unknown or repeated method name, or an invalid override.
    """
    from adoc_cvx.config import ScenarioConfig, load_config, with_overrides
    from adoc_cvx.methods import method_names

    base = config if isinstance(config, ScenarioConfig) else load_config(config)
    methods = tuple(methods)
    allowed = method_names()
    if not methods:
        raise ConfigError(f"methods: give at least one method; allowed: {allowed}")
    unknown = [m for m in methods if m not in allowed]
    if unknown:
        raise ConfigError(f"methods: unknown {unknown}; allowed: {allowed}")
    duplicates = sorted({m for m in methods if methods.count(m) > 1})
    if duplicates:
        raise ConfigError(f"methods: {duplicates} given more than once")
    configs = {
        name: with_overrides(base, method=name, solver=solver, robots=robots, seed=seed)
        for name in methods
    }
    runs: dict[str, RunResult] = {}
    interrupted = False
    for name, cfg in configs.items():  # a handful of methods, each a whole simulation
        cb = None if progress is None else (lambda info, _n=name: progress(_n, info))
        try:
            runs[name] = run_config(cfg, progress=cb)
        except KeyboardInterrupt:  # Ctrl-C outside a simulation's step loop
            interrupted = True
            break
        if runs[name].status == "interrupted":  # Ctrl-C inside the loop: stop here too
            interrupted = True
            break
    md, csv = comparison_table({n: r.metrics for n, r in runs.items()})
    return ComparisonResult(runs=runs, table_markdown=md, table_csv=csv, interrupted=interrupted)
