"""The argument parser of ``adoc-cvx``: every subcommand and its options."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from adoc_cvx import __version__
from adoc_cvx.cli._commands import (
    cmd_bench_solvers,
    cmd_compare,
    cmd_report,
    cmd_run,
    cmd_scenarios,
    cmd_sweep,
)
from adoc_cvx.cli._common import METHODS, PROG, UsageError
from adoc_cvx.exceptions import ConfigError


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
        prog=PROG,
        description="ADOC: adaptive distributed optimal control of robot swarms.",
        epilog="Exit codes: 0 success, 1 run failed or error, 2 usage/configuration error, "
        "130 interrupted. 'adoc-cvx COMMAND --help' describes a command.",
        parents=[verbosity],
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    _add_run_command(sub, verbosity)
    _add_compare_command(sub, verbosity)
    _add_scenarios_command(sub, verbosity)
    _add_bench_commands(sub, verbosity)
    _add_sweep_commands(sub, verbosity)
    return parser


def _add_run_command(sub: Any, verbosity: argparse.ArgumentParser) -> None:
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
    run.set_defaults(handler=cmd_run)


def _add_compare_command(sub: Any, verbosity: argparse.ArgumentParser) -> None:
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
    cmp_.set_defaults(handler=cmd_compare)


def _add_scenarios_command(sub: Any, verbosity: argparse.ArgumentParser) -> None:
    scen = sub.add_parser(
        "scenarios",
        help="list the built-in scenarios and families, or generate a scenario",
        description="Without --family: list the built-in scenarios usable as CONFIG (or as "
        "the 'base' of a YAML file that holds only its changes) and the scenario families "
        "with their parameters. With --family: generate one scenario of the family and "
        "write it as YAML (to edit and 'adoc-cvx run FILE').",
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
    scen.set_defaults(handler=cmd_scenarios)


def _add_bench_commands(sub: Any, verbosity: argparse.ArgumentParser) -> None:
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
    solvers.set_defaults(handler=cmd_bench_solvers)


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
    sweep.set_defaults(handler=cmd_sweep)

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
    report.set_defaults(handler=cmd_report)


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
