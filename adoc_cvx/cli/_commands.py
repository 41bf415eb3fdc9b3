"""The subcommands of ``adoc-cvx``: each takes the parsed arguments and returns the exit
code."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from adoc_cvx.cli._common import (
    EXIT_FAILURE,
    EXIT_INTERRUPTED,
    EXIT_OK,
    PROG,
    UsageError,
    collection_paused,
    print_error,
)
from adoc_cvx.cli._output import progress_bar
from adoc_cvx.exceptions import ConfigError


def _check_solver(name: str | None) -> None:
    if name is None:
        return
    from adoc_cvx.ot import check_solver

    try:
        check_solver(name)
    except ValueError as exc:
        raise UsageError(f"argument --solver: {exc}") from None


def _check_out_dir(path: str | os.PathLike) -> Path:
    """Fail before any work if results could not be written under ``path``."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise UsageError(f"output directory {str(out)!r} exists and is not a directory")
    parent = out
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise UsageError(f"cannot create output directory {str(out)!r}: {str(parent)!r} is a file")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"output directory {str(out)!r}: {str(parent)!r} is not writable")
    return out


def _resolve_config(args: argparse.Namespace, *, method: str | None = None):
    from adoc_cvx.config import load_config, with_overrides
    from adoc_cvx.sweep import apply_overrides

    _check_solver(args.solver)
    keys = [key for key, _ in args.overrides]
    repeated = sorted({key for key in keys if keys.count(key) > 1})
    if repeated:
        raise UsageError(f"argument --set: {', '.join(repeated)} given more than once")
    config = apply_overrides(load_config(args.config), dict(args.overrides))
    return with_overrides(
        config,
        method=method if method is not None else getattr(args, "method", None),
        solver=args.solver,
        robots=args.robots,
        seed=args.seed,
        out=args.out,
    )


def _summary(result: Any, out: Path | None) -> str:
    m = result.metrics
    lines = [
        f"{result.method}: {result.status} - {result.message}",
        f"  steps {m['steps']}, solution time {m['solution_time_s']:.1f} s, "
        f"D(0) {m['mean_distance_km']:.2f} km, E(T) {m['mean_energy_j_per_kg']:.1f} J/kg, "
        f"arrived {m['arrived_fraction']:.1%}, collisions {m['obstacle_collisions']}, "
        f"replans {m['replans']}",
    ]
    if out is not None:
        lines.append(f"  results in {out}")
    return "\n".join(lines)


# --- commands ----------------------------------------------------------------------------


#: Worker processes drawing the figures of ``adoc-cvx run`` (the machine's second core).
FIGURE_PROCESSES = 2


def cmd_run(args: argparse.Namespace) -> int:
    with collection_paused():  # the package's heavy part loads here
        from adoc_cvx.api import (
            figures_before_metrics,
            run_config,
            save_result,
            scenario_figure_job,
        )
        from adoc_cvx.sim.background import forked_executor
        from adoc_cvx.viz import FigureWorkers

        config = _resolve_config(args)
    out = _check_out_dir(config.output.dir)
    figures = config.output.figures and not args.no_figures
    # the metric parts that feed nothing back are computed in a process forked now (before
    # the figure workers' threads exist), on the core the simulation leaves idle
    # (docs/decisions.md, "metric parts computed beside the run"); the figures are drawn by
    # two processes forked next, which load matplotlib on that core: the scenario's at once,
    # those needing no metric while the metrics are computed, the rest while the data files
    # are written ("figures drawn in forked worker processes")
    with (
        forked_executor() as executor,
        FigureWorkers(FIGURE_PROCESSES if figures else 0) as workers,
    ):
        drawn = []
        if figures and workers.processes:
            job = scenario_figure_job(config)
            drawn.append(workers.submit({"fig1_scenario.png": job}))
        bar, callback = progress_bar(
            config.time.max_steps, label=config.planner.method, quiet=args.quiet
        )
        try:
            result = run_config(
                config,
                progress=callback,
                executor=executor,
                on_steps_done=(
                    figures_before_metrics(config, workers, drawn)
                    if figures and workers.processes
                    else None
                ),
            )
        finally:
            if bar is not None:
                bar.close()
        save_result(
            result,
            config,
            out,
            figures=figures,
            animation=config.output.animation or args.animation,
            workers=workers,
            drawn=tuple(drawn),
        )
    print(_summary(result, out))
    if result.status == "interrupted":
        print(f"{PROG}: interrupted; partial results written to {out}", file=sys.stderr)
        return EXIT_INTERRUPTED
    if not result.success:
        print(
            f"{PROG}: {result.method} did not reach the goal ({result.status}): {result.message}",
            file=sys.stderr,
        )
        return EXIT_FAILURE
    return EXIT_OK


def cmd_compare(args: argparse.Namespace) -> int:
    from adoc_cvx.api import compare

    methods = list(args.methods)
    duplicates = sorted({m for m in methods if methods.count(m) > 1})
    if duplicates:
        raise UsageError(f"argument --methods: {', '.join(duplicates)} given more than once")
    config = _resolve_config(args, method=methods[0])
    out = _check_out_dir(config.output.dir)
    bars: dict[str, Any] = {}

    def callback(name: str, info: Any) -> None:
        if args.quiet:
            return
        if name not in bars:
            for previous, _ in bars.values():
                if previous is not None:
                    previous.close()
            bars[name] = progress_bar(info.max_steps, label=name, quiet=False)
        bars[name][1](info)

    try:
        result = compare(config, methods=tuple(methods), progress=callback)
    finally:
        for bar, _ in bars.values():
            if bar is not None:
                bar.close()
    result.save(out, figures=config.output.figures and not args.no_figures)
    print(result.table_markdown, end="")
    print(f"results in {out}")
    if result.interrupted:
        done = ", ".join(result.runs) or "none"
        print(f"{PROG}: interrupted; results written for: {done}", file=sys.stderr)
        return EXIT_INTERRUPTED
    failed = {n: r for n, r in result.runs.items() if r.status in ("unreachable", "solver_failed")}
    for name, r in failed.items():
        print(f"{PROG}: {name} failed ({r.status}): {r.message}", file=sys.stderr)
    return EXIT_FAILURE if failed else EXIT_OK


def _scenarios_assignment(text: str, option: str) -> tuple[str, Any]:
    """``NAME=VALUE`` of ``--param``/``--set``, VALUE read as YAML (the parser of ``--set``)."""
    from adoc_cvx.sweep import parse_override

    if "=" not in text:
        raise UsageError(f"argument {option}: expected NAME=VALUE, got {text!r}")
    try:
        return parse_override(text)
    except ConfigError as exc:
        raise UsageError(f"argument {option}: {exc}") from None


def _scenarios_list() -> None:
    from importlib import resources

    from adoc_cvx.config import builtin_scenarios, load_config
    from adoc_cvx.scenarios import FAMILIES, family_parameters

    for name in builtin_scenarios():
        cfg = load_config(name)
        text = resources.files("adoc_cvx").joinpath("scenarios", f"{name}.yaml").read_text()
        first = next((ln for ln in text.splitlines() if ln.startswith("#")), "")
        description = first.lstrip("#").strip()
        print(
            f"{name:<10} {cfg.region.width:g} x {cfg.region.height:g} km, "
            f"{cfg.robots.count} robots, {cfg.goal.n_components} goal components, "
            f"{len(cfg.obstacles.truth)} obstacles, max {cfg.time.max_steps} steps"
            + (f"  - {description}" if description else "")
        )
    print()
    print("families (adoc-cvx scenarios --family F [--seed K] [--param NAME=VALUE ...]):")
    for family in FAMILIES.values():
        print(f"  {family.name:<9} {family.summary}")
        for p in family_parameters(family.name):
            default = "null" if p.default is None else repr(p.default)
            if isinstance(p.default, bool):
                default = default.lower()
            print(f"      {p.name + ' = ' + default:<28} {p.doc}")


def cmd_scenarios(args: argparse.Namespace) -> int:
    if args.family is None:
        given = [
            o
            for o, v in (
                ("--param", args.param),
                ("--set", args.scenario_settings),
                ("--out", args.out),
            )
            if v
        ]
        if given:
            raise UsageError(f"{', '.join(given)} need(s) --family")
        _scenarios_list()
        return EXIT_OK

    from adoc_cvx.config import dump_config, load_config
    from adoc_cvx.io import atomic_write
    from adoc_cvx.scenarios import scenario_document

    params = dict(_scenarios_assignment(text, "--param") for text in args.param)
    document = scenario_document(args.family, args.seed, **params)
    for text in args.scenario_settings:
        key, value = _scenarios_assignment(text, "--set")
        *parents, leaf = key.split(".")
        node = document
        for i, part in enumerate(parents):
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                where = ".".join(parents[: i + 1])
                raise UsageError(f"argument --set: {key}: {where} is not a mapping")
        node[leaf] = value
    text = dump_config(load_config(document))
    if args.out is None:
        print(text, end="")
        return EXIT_OK
    out = Path(args.out)
    if out.is_dir():
        raise UsageError(f"argument --out: {str(out)!r} is a directory; give a file name")
    with atomic_write(out, "w") as handle:
        handle.write(text)
    print(f"wrote {out}", file=sys.stderr)
    return EXIT_OK


def cmd_bench_solvers(args: argparse.Namespace) -> int:
    from adoc_cvx.bench import run_solver_benchmark

    run_solver_benchmark(quick=args.quick, json_path=args.json, repeats=args.repeats, echo=print)
    return EXIT_OK


def sweep_progress(quiet: bool):
    """A tqdm bar of cells (done, failed, ETA) and the callback feeding it."""
    state: dict[str, Any] = {"bar": None}

    def callback(info: Any) -> None:
        if quiet:
            return
        from tqdm import tqdm

        if state["bar"] is None:
            state["bar"] = tqdm(
                total=info.total,
                desc="sweep",
                unit="cell",
                file=sys.stderr,
                dynamic_ncols=True,
                disable=None,  # off when stderr is not a TTY
                leave=False,
            )
        bar = state["bar"]
        bar.set_postfix(failed=info.failed, skipped=info.skipped, refresh=False)
        bar.update(info.done - bar.n)

    return state, callback


def cmd_sweep(args: argparse.Namespace) -> int:
    from adoc_cvx.sweep import RESULTS_PARQUET, run_sweep

    out = _check_out_dir(args.out or Path("sweeps") / Path(args.sweep_file).stem)
    if (out / RESULTS_PARQUET).exists() and not args.resume:
        raise UsageError(
            f"{str(out)!r} already holds a sweep's results; pass --resume to continue it or "
            "--out for another directory"
        )
    state, callback = sweep_progress(args.quiet)
    try:
        result = run_sweep(
            args.sweep_file,
            out,
            scheduler=args.scheduler,
            workers=args.workers,
            resume=args.resume,
            progress=callback,
        )
    finally:
        if state["bar"] is not None:
            state["bar"].close()
    table = result.table
    successes = int(table["success"].fillna(False).sum()) if len(table) else 0
    print(
        f"{result.n_cells} cells: {result.n_run} run ({result.n_errors} raised), "
        f"{result.n_skipped} skipped; {successes} successes in the table"
    )
    if len(table):
        print(f"results in {result.results_path} (and results.csv); 'adoc-cvx report {out}'")
    if result.interrupted:
        print_error(f"interrupted; the rows of the {result.n_run} finished cells are kept")
        return EXIT_INTERRUPTED
    if result.n_errors:
        print_error(f"{result.n_errors} cell(s) raised; see the 'error' column")
        return EXIT_FAILURE
    return EXIT_OK


def cmd_report(args: argparse.Namespace) -> int:
    from adoc_cvx.sweep import RESULTS_PARQUET, build_report

    sweep_dir = Path(args.sweep_dir)
    if not (sweep_dir / RESULTS_PARQUET).is_file():
        raise UsageError(
            f"{str(sweep_dir)!r} holds no sweep results ({RESULTS_PARQUET}); run "
            "'adoc-cvx sweep' first"
        )
    report = build_report(sweep_dir, figures=not args.no_figures)
    print(report.markdown, end="")
    print(f"report in {sweep_dir / 'report'}")
    return EXIT_OK


# --- entry point -------------------------------------------------------------------------
