"""Command-line interface: ``adoc-cvx``.

A thin layer over the package's Python API (:mod:`adoc_cvx.api`)::

    adoc-cvx run CONFIG [--method M] [--solver S] [--robots N] [--seed K] [--out DIR]
    adoc-cvx compare CONFIG [--methods M ...] [--out DIR]
    adoc-cvx scenarios [--family F [--seed K] [--param NAME=VALUE ...] [--set KEY=VALUE ...]
                       [--out FILE]]
    adoc-cvx bench solvers [--quick] [--json PATH] [--repeats R]
    adoc-cvx sweep SWEEP.yaml [--scheduler ADDRESS] [--workers N] [--out DIR] [--resume]
    adoc-cvx report DIR [--no-figures]

``CONFIG`` is a YAML file or a built-in scenario name (``adoc-cvx scenarios`` lists them).
``run`` and ``compare`` also take ``--set KEY=VALUE``: ``--set planner.feedback=measured``
sets one key of the configuration by its dotted path (repeatable; the value is read as
YAML; validated like the file, an unknown key is a configuration error); ``--method``,
``--solver``, ``--robots``, ``--seed`` and ``--out`` are applied after it.
``sweep`` runs a sweep file's cells on Dask (see :mod:`adoc_cvx.sweep`): exit code 0 when
every cell ran to its end (success or not), 1 when a cell raised, 130 when interrupted (the
finished rows are kept; ``--resume`` continues). ``report`` summarises a sweep directory.

Exit codes
----------
=====  ==================================================================================
0      the run succeeded (``compare``: every method ran to its end, success or not)
1      the run ended without success (goal unreachable, step budget used up, solver
       failure; ``compare``: a method ended ``unreachable`` or ``solver_failed``), or an
       unexpected error (one line; ``--verbose`` adds the traceback)
2      usage or configuration error: unknown option, scenario, method or solver, missing
       or malformed YAML, unknown key, ``--robots 0``, a negative seed, an output path
       that is a file ...; nothing is run
130    interrupted (Ctrl-C); what was recorded is written with ``"status": "interrupted"``
=====  ==================================================================================

Every error is one message on stderr, never a traceback. Log records of the package (e.g.
the planner's warnings) and Python warnings raised during a command go to stderr one line
each, ``adoc-cvx: warning: ...``, through :mod:`logging`; they are written above the
progress bar, which is shown on an interactive stderr only. ``--quiet`` hides the bar and
the warnings (errors are still shown); ``--verbose`` adds informational records, ``-vv``
debug records. The handler, levels and warning hook are installed for the duration of one
:func:`main` call and restored afterwards, so calling :func:`main` in-process (tests,
notebooks) leaves the logging configuration as it was.

Decisions (docs/decisions.md, "io, api and CLI"):

* exit codes and error reporting
* Ctrl-C keeps what was recorded
* logging through one handler
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import sys
import traceback
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from adoc_cvx import __version__
from adoc_cvx.exceptions import ConfigError

__all__ = ["main", "build_parser", "METHODS", "EXIT_INTERRUPTED"]

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130

#: The methods the CLI accepts (checked against :func:`adoc_cvx.sim.method_names` in the
#: tests; kept literal so that ``--help`` does not import the simulator).
METHODS: tuple[str, ...] = ("adoc", "pdf-apf", "sapf", "spp")

_PROG = "adoc-cvx"
_LOGGER_NAME = "adoc_cvx"


class UsageError(Exception):
    """A bad command line: reported in one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors raise :class:`UsageError` instead of exiting."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(f"{message} (see '{self.prog} --help')")


# --- argument types ----------------------------------------------------------------------


def _int_at_least(minimum: int, label: str):
    """An argparse type: an integer >= ``minimum``, with ``label`` in the messages."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a {label}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be a {label}, got {value}")
        return value

    return parse


_positive_int = _int_at_least(1, "positive integer")
_seed = _int_at_least(0, "non-negative integer")


# --- parser ------------------------------------------------------------------------------


def _verbosity_parent() -> argparse.ArgumentParser:
    """``-v/--verbose`` and ``-q/--quiet``, accepted before and after the subcommand.

    The defaults are suppressed so that an option given at one level is not overwritten
    by the other level's default.
    """
    parent = argparse.ArgumentParser(add_help=False)
    group = parent.add_argument_group("output")
    group.add_argument(
        "-v",
        "--verbose",
        action="count",
        default=argparse.SUPPRESS,
        help="more log output (-vv: debug); tracebacks of unexpected errors",
    )
    group.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        default=argparse.SUPPRESS,
        help="no progress bar and no warnings (errors are still shown)",
    )
    return parent


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    verbosity = _verbosity_parent()
    parser = _Parser(
        prog=_PROG,
        description="ADOC: adaptive distributed optimal control of robot swarms.",
        epilog="Exit codes: 0 success, 1 run failed or error, 2 usage/configuration error, "
        "130 interrupted. 'adoc-cvx COMMAND --help' describes a command.",
        parents=[verbosity],
    )
    parser.add_argument("--version", action="version", version=f"{_PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")

    run = sub.add_parser(
        "run",
        help="simulate one method on a scenario and write its results",
        description="Simulate one method on a scenario and write metrics.json, "
        "trajectories.npz, config.yaml, replans.json and figures to the output directory. "
        "Exit code 0 on success, 1 when the run ends without success, 130 when interrupted.",
        parents=[verbosity],
    )
    run.add_argument("config", help="a YAML file or a built-in scenario name (e.g. 'small')")
    run.add_argument(
        "--method", choices=METHODS, help="planning method (default: the config's planner.method)"
    )
    _add_run_options(run)
    run.set_defaults(handler=_cmd_run)

    cmp_ = sub.add_parser(
        "compare",
        help="run several methods side by side (Table I, Fig. 3)",
        description="Run several methods with the same seed (hence the same initial robot "
        "positions); write DIR/<method>/ per method, table1.md, table1.csv and "
        "fig3_trajectories.png.",
        parents=[verbosity],
    )
    cmp_.add_argument("config", help="a YAML file or a built-in scenario name")
    cmp_.add_argument(
        "--methods",
        nargs="+",
        choices=METHODS,
        default=list(METHODS),
        metavar="METHOD",
        help=f"methods to compare, among {', '.join(METHODS)} (default: all)",
    )
    _add_run_options(cmp_)
    cmp_.set_defaults(handler=_cmd_compare)

    scen = sub.add_parser(
        "scenarios",
        help="list the built-in scenarios and families, or generate a scenario",
        description="Without --family: list the built-in scenarios usable as CONFIG and the "
        "scenario families with their parameters. With --family: generate one scenario of "
        "the family and write it as YAML (to edit and 'adoc-cvx run FILE').",
        parents=[verbosity],
    )
    scen.add_argument("--family", metavar="F", help="the family to generate a scenario of")
    scen.add_argument(
        "--seed", type=_seed, default=0, metavar="K", help="generator seed (>= 0, default 0)"
    )
    scen.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a family parameter, e.g. --param n_discs=20 (VALUE is YAML); repeatable",
    )
    scen.add_argument(
        "--set",
        action="append",
        default=[],
        dest="scenario_settings",
        metavar="KEY=VALUE",
        help="set a scenario key in the generated YAML, e.g. --set robots.count=100 "
        "(dotted path, VALUE is YAML); repeatable",
    )
    scen.add_argument("--out", metavar="FILE", help="write the YAML to FILE (default: stdout)")
    scen.set_defaults(handler=_cmd_scenarios)

    bench = sub.add_parser(
        "bench",
        help="run a benchmark (solvers)",
        description="Benchmarks.",
        parents=[verbosity],
    )
    bench_sub = bench.add_subparsers(dest="bench_name", metavar="NAME", title="benchmarks")
    bench.set_defaults(handler=_missing_subcommand(bench))
    solvers = bench_sub.add_parser(
        "solvers",
        help="LP (48) and WG metric across every installed solver and 'emd'",
        description="Time LP (48) and the WG metric (17) across every installed solver and "
        "'emd'; print medians.",
        parents=[verbosity],
    )
    solvers.add_argument("--quick", action="store_true", help="small sizes, under a minute")
    solvers.add_argument("--json", metavar="PATH", help="write the results as JSON")
    solvers.add_argument(
        "--repeats", type=_positive_int, default=None, help="solves per case (>= 1)"
    )
    solvers.set_defaults(handler=_cmd_bench_solvers)
    _add_sweep_commands(sub, verbosity)
    return parser


def _add_sweep_commands(sub: Any, verbosity: argparse.ArgumentParser) -> None:
    sweep = sub.add_parser(
        "sweep",
        help="run a sweep (scenarios x methods x seeds x overrides) on Dask",
        description="Run every cell of a sweep file on Dask distributed: a local cluster of "
        "worker processes, or the cluster of --scheduler. Writes DIR/results.parquet and "
        "DIR/results.csv (one row per cell, rewritten as cells finish) and DIR/runs/<cell>/. "
        "Exit code 0 when every cell ran (success or not), 1 when a cell raised, 130 when "
        "interrupted.",
        parents=[verbosity],
    )
    sweep.add_argument("sweep_file", metavar="SWEEP.yaml", help="the sweep file")
    sweep.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="address of a running Dask scheduler, e.g. tcp://127.0.0.1:8786 (default: a "
        "local cluster; its workers must share DIR's file system)",
    )
    sweep.add_argument(
        "--workers",
        type=_positive_int,
        metavar="N",
        help="local worker processes (default: the cores); with --scheduler, wait for N",
    )
    sweep.add_argument(
        "--out", metavar="DIR", help="sweep directory (default: sweeps/<SWEEP file's stem>)"
    )
    sweep.add_argument(
        "--resume", action="store_true", help="skip cells whose row and run directory exist"
    )
    sweep.set_defaults(handler=_cmd_sweep)

    report = sub.add_parser(
        "report",
        help="summarise a sweep directory (Markdown table, box plots, success heat map)",
        description="Success rate and median [IQR] of T, D, E, the oracle ratios, minimum "
        "separation and collisions per method and scenario family, over successes and "
        "failures separately; written to DIR/report/.",
        parents=[verbosity],
    )
    report.add_argument("sweep_dir", metavar="DIR", help="a directory written by 'sweep'")
    report.add_argument("--no-figures", action="store_true", help="only report.md")
    report.set_defaults(handler=_cmd_report)


def _override_arg(text: str) -> tuple[str, Any]:
    """An argparse type: ``KEY=VALUE`` with the value read as YAML."""
    from adoc_cvx.sweep import parse_override

    try:
        return parse_override(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _add_run_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--solver", help="CVXPY solver name or 'emd' for the transport LP")
    parser.add_argument("--robots", type=_positive_int, metavar="N", help="number of robots")
    parser.add_argument("--seed", type=_seed, metavar="K", help="random seed (>= 0)")
    parser.add_argument("--out", metavar="DIR", help="output directory (default: output.dir)")
    parser.add_argument("--no-figures", action="store_true", help="do not write figures")
    parser.add_argument("--animation", action="store_true", help="also write an animated GIF")
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        type=_override_arg,
        default=[],
        metavar="KEY=VALUE",
        help="set a config key by its dotted path, e.g. planner.feedback=measured "
        "(repeatable; the value is YAML)",
    )


def _missing_subcommand(parser: argparse.ArgumentParser) -> Callable[[argparse.Namespace], int]:
    def handler(args: argparse.Namespace) -> int:
        raise UsageError(f"missing NAME (see '{parser.prog} --help')")

    return handler


# --- logging -----------------------------------------------------------------------------


class _OneLineFormatter(logging.Formatter):
    """``adoc-cvx: warning: message`` with any line breaks of the message folded."""

    def format(self, record: logging.LogRecord) -> str:
        message = " ".join(line.strip() for line in record.getMessage().splitlines())
        return f"{_PROG}: {record.levelname.lower()}: {message}"


class _StderrHandler(logging.Handler):
    """Writes to the *current* ``sys.stderr`` through ``tqdm.write`` (above any bar)."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            line = self.format(record)
            from tqdm import tqdm

            tqdm.write(line, file=sys.stderr)
        except Exception:  # pragma: no cover - logging must never raise
            self.handleError(record)


def _log_level(verbose: int, quiet: bool) -> int:
    if quiet:
        return logging.ERROR
    if verbose >= 2:
        return logging.DEBUG
    if verbose == 1:
        return logging.INFO
    return logging.WARNING


@contextlib.contextmanager
def _cli_logging(level: int) -> Iterator[logging.Logger]:
    """Route the package's log records and Python warnings to stderr for one command."""
    logger = logging.getLogger(_LOGGER_NAME)
    saved = (logger.level, logger.propagate, list(logger.handlers))
    handler = _StderrHandler()
    handler.setFormatter(_OneLineFormatter())
    logger.handlers = [handler]
    logger.setLevel(level)
    logger.propagate = False

    def show_warning(message, category, filename, lineno, file=None, line=None) -> None:
        logger.warning("%s: %s", category.__name__, message)

    try:
        with warnings.catch_warnings():
            warnings.showwarning = show_warning
            yield logger
    finally:
        logger.setLevel(saved[0])
        logger.propagate = saved[1]
        logger.handlers = saved[2]


# --- helpers -----------------------------------------------------------------------------


def _progress_bar(total: int, *, label: str, quiet: bool):
    """A tqdm bar on stderr (hidden when quiet or stderr is not a terminal) and the
    callback that feeds it; ``(None, None)`` when quiet."""
    if quiet:
        return None, None
    from tqdm import tqdm

    bar = tqdm(
        total=total,
        desc=label,
        unit="step",
        file=sys.stderr,
        dynamic_ncols=True,
        disable=None,  # off when stderr is not a TTY
        leave=False,
    )

    def callback(info) -> None:
        bar.update(info.step - bar.n)
        bar.set_postfix(
            arrived=f"{info.arrived_fraction:.0%}",
            replans=info.replans,
            ms_per_step=f"{1e3 * info.step_time_s:.0f}",
            refresh=False,
        )

    return bar, callback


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


def _cmd_run(args: argparse.Namespace) -> int:
    from adoc_cvx.api import run_config, save_result

    config = _resolve_config(args)
    out = _check_out_dir(config.output.dir)
    bar, callback = _progress_bar(
        config.time.max_steps, label=config.planner.method, quiet=args.quiet
    )
    try:
        result = run_config(config, progress=callback)
    finally:
        if bar is not None:
            bar.close()
    save_result(
        result,
        config,
        out,
        figures=config.output.figures and not args.no_figures,
        animation=config.output.animation or args.animation,
    )
    print(_summary(result, out))
    if result.status == "interrupted":
        print(f"{_PROG}: interrupted; partial results written to {out}", file=sys.stderr)
        return EXIT_INTERRUPTED
    if not result.success:
        print(
            f"{_PROG}: {result.method} did not reach the goal ({result.status}): {result.message}",
            file=sys.stderr,
        )
        return EXIT_FAILURE
    return EXIT_OK


def _cmd_compare(args: argparse.Namespace) -> int:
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
            bars[name] = _progress_bar(info.max_steps, label=name, quiet=False)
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
        print(f"{_PROG}: interrupted; results written for: {done}", file=sys.stderr)
        return EXIT_INTERRUPTED
    failed = {n: r for n, r in result.runs.items() if r.status in ("unreachable", "solver_failed")}
    for name, r in failed.items():
        print(f"{_PROG}: {name} failed ({r.status}): {r.message}", file=sys.stderr)
    return EXIT_FAILURE if failed else EXIT_OK


def _scenarios_assignment(text: str, option: str) -> tuple[str, Any]:
    """``NAME=VALUE`` of ``--param``/``--set``, VALUE parsed as YAML (with YAML 1.2 floats
    such as ``1e-3``)."""
    import re

    import yaml

    name, sep, raw = text.partition("=")
    if not sep or not name.strip():
        raise UsageError(f"argument {option}: expected NAME=VALUE, got {text!r}")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError as exc:
        raise UsageError(f"argument {option}: {name}: VALUE is not YAML ({exc})") from None
    if isinstance(value, str) and re.fullmatch(
        r"[-+]?[0-9][0-9_]*(\.[0-9_]*)?[eE][-+]?[0-9]+", value
    ):
        value = float(value)
    return name.strip(), value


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


def _cmd_scenarios(args: argparse.Namespace) -> int:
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


def _cmd_bench_solvers(args: argparse.Namespace) -> int:
    from adoc_cvx.bench import run_solver_benchmark

    run_solver_benchmark(quick=args.quick, json_path=args.json, repeats=args.repeats, echo=print)
    return EXIT_OK


def _sweep_progress(quiet: bool):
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


def _cmd_sweep(args: argparse.Namespace) -> int:
    from adoc_cvx.sweep import RESULTS_PARQUET, run_sweep

    out = _check_out_dir(args.out or Path("sweeps") / Path(args.sweep_file).stem)
    if (out / RESULTS_PARQUET).exists() and not args.resume:
        raise UsageError(
            f"{str(out)!r} already holds a sweep's results; pass --resume to continue it or "
            "--out for another directory"
        )
    state, callback = _sweep_progress(args.quiet)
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
        _error(f"interrupted; the rows of the {result.n_run} finished cells are kept")
        return EXIT_INTERRUPTED
    if result.n_errors:
        _error(f"{result.n_errors} cell(s) raised; see the 'error' column")
        return EXIT_FAILURE
    return EXIT_OK


def _cmd_report(args: argparse.Namespace) -> int:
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


def _error(message: str) -> None:
    print(f"{_PROG}: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``adoc-cvx`` console script; returns the exit code.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0, 1, 2 or 130 (see the module docstring).
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as exc:
        _error(f"error: {exc}")
        return EXIT_USAGE
    except SystemExit as exc:  # --help and --version print and exit 0
        return int(exc.code or 0)
    verbose = int(getattr(args, "verbose", 0) or 0)
    args.quiet = bool(getattr(args, "quiet", False))
    args.verbose = verbose
    if args.quiet and verbose:
        _error("error: --quiet and --verbose exclude each other (see 'adoc-cvx --help')")
        return EXIT_USAGE
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    with _cli_logging(_log_level(verbose, args.quiet)):
        try:
            return int(handler(args))
        except UsageError as exc:
            _error(f"error: {exc}")
            return EXIT_USAGE
        except ConfigError as exc:
            _error(f"configuration error: {exc}")
            return EXIT_USAGE
        except KeyboardInterrupt:
            _error("interrupted")
            return EXIT_INTERRUPTED
        except OSError as exc:
            where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
            _error(f"error: {exc.strerror or exc}{where}")
            if verbose:
                traceback.print_exc(file=sys.stderr)
            return EXIT_FAILURE
        except Exception as exc:  # the last line of defence: one line, no traceback
            hint = "" if verbose else " (run with --verbose for the traceback)"
            _error(f"error: {type(exc).__name__}: {exc}{hint}")
            if verbose:
                traceback.print_exc(file=sys.stderr)
            return EXIT_FAILURE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
