"""Command-line interface: ``adoc-cvx``.

A thin layer over the package's Python API. Every subcommand validates its input at the
edge; bad input prints one clear message and exits with code 2 (never a traceback).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from adoc_cvx import __version__
from adoc_cvx.exceptions import ConfigError

__all__ = ["main", "build_parser"]

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand that exists."""
    parser = argparse.ArgumentParser(
        prog="adoc-cvx",
        description="ADOC: adaptive distributed optimal control of robot swarms.",
    )
    parser.add_argument("--version", action="version", version=f"adoc-cvx {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    bench = sub.add_parser("bench", help="run a benchmark (solvers)")
    bench_sub = bench.add_subparsers(dest="bench_name", metavar="NAME")
    solvers = bench_sub.add_parser(
        "solvers", help="LP (48) and WG metric across every installed solver and 'emd'"
    )
    solvers.add_argument("--quick", action="store_true", help="small sizes, under a minute")
    solvers.add_argument("--json", metavar="PATH", help="write the results as JSON")
    solvers.add_argument("--repeats", type=int, default=None, help="solves per case")
    solvers.set_defaults(handler=_cmd_bench_solvers)
    return parser


def _cmd_bench_solvers(args: argparse.Namespace) -> int:
    from adoc_cvx.benchmarking import run_solver_benchmark

    run_solver_benchmark(quick=args.quick, json_path=args.json, repeats=args.repeats, echo=print)
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``adoc-cvx`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return EXIT_USAGE
    try:
        return int(handler(args))
    except ConfigError as exc:
        print(f"adoc-cvx: configuration error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("adoc-cvx: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
