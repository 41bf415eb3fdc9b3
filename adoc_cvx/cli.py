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

    run = sub.add_parser("run", help="simulate one method on a scenario and write its results")
    run.add_argument("config", help="a YAML file or a built-in scenario name (e.g. 'paper')")
    _add_run_options(run)
    run.add_argument("--method", help="adoc | pdf-apf | sapf | spp (default: the config's)")
    run.set_defaults(handler=_cmd_run)

    cmp_ = sub.add_parser("compare", help="run several methods side by side (Table I, Fig. 3)")
    cmp_.add_argument("config", help="a YAML file or a built-in scenario name")
    cmp_.add_argument(
        "--methods",
        nargs="+",
        default=["adoc", "pdf-apf", "sapf", "spp"],
        help="methods to compare (default: adoc pdf-apf sapf spp)",
    )
    _add_run_options(cmp_)
    cmp_.set_defaults(handler=_cmd_compare)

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


def _add_run_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--solver", help="CVXPY solver name or 'emd' for the transport LP")
    parser.add_argument("--robots", type=int, help="number of robots N")
    parser.add_argument("--seed", type=int, help="random seed")
    parser.add_argument("--out", help="output directory (default: the config's output.dir)")
    parser.add_argument("--no-figures", action="store_true", help="do not write figures")
    parser.add_argument("--animation", action="store_true", help="also write an animated GIF")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _progress_bar(total: int, *, label: str, quiet: bool):
    """A tqdm bar and the callback that feeds it (a no-op pair when quiet)."""
    if quiet:
        return None, None
    from tqdm import tqdm

    bar = tqdm(total=total, desc=label, unit="step", file=sys.stderr, dynamic_ncols=True)

    def callback(info) -> None:
        bar.update(info.step - bar.n)
        bar.set_postfix(
            arrived=f"{info.arrived_fraction:.0%}",
            replans=info.replans,
            ms_per_step=f"{1e3 * info.step_time_s:.0f}",
            refresh=False,
        )

    return bar, callback


def _resolve_config(args: argparse.Namespace, *, method: str | None = None):
    from adoc_cvx.config import load_config, with_overrides

    config = load_config(args.config)
    return with_overrides(
        config,
        method=method if method is not None else getattr(args, "method", None),
        solver=args.solver,
        robots=args.robots,
        seed=args.seed,
        out=args.out,
    )


def _cmd_run(args: argparse.Namespace) -> int:
    from adoc_cvx.api import run_config, save_result

    config = _resolve_config(args)
    bar, callback = _progress_bar(
        config.time.max_steps, label=config.planner.method, quiet=args.quiet
    )
    try:
        result = run_config(config, progress=callback)
    finally:
        if bar is not None:
            bar.close()
    out = save_result(
        result,
        config,
        config.output.dir,
        figures=config.output.figures and not args.no_figures,
        animation=config.output.animation or args.animation,
    )
    m = result.metrics
    print(
        f"{result.method}: {result.status} — {result.message}\n"
        f"  steps {m['steps']}, solution time {m['solution_time_s']:.1f} s, "
        f"D(0) {m['mean_distance_km']:.2f} km, E(T) {m['mean_energy_j_per_kg']:.1f} J/kg, "
        f"arrived {m['arrived_fraction']:.1%}, collisions {m['obstacle_collisions']}, "
        f"replans {m['replans']}\n  results in {out}"
    )
    if result.status == "interrupted":
        return 130
    return EXIT_OK if result.success else EXIT_FAILURE


def _cmd_compare(args: argparse.Namespace) -> int:
    from adoc_cvx.api import compare
    from adoc_cvx.sim import method_names

    unknown = [m for m in args.methods if m not in method_names()]
    if unknown:
        raise ConfigError(f"--methods: unknown {unknown}; allowed: {method_names()}")
    config = _resolve_config(args, method=args.methods[0])
    bars: dict = {}

    def callback(name, info) -> None:
        if args.quiet:
            return
        if name not in bars:
            for previous, _ in bars.values():
                previous.close()
            bars[name] = _progress_bar(info.max_steps, label=name, quiet=False)
        bar, cb = bars[name]
        cb(info)

    try:
        result = compare(config, methods=tuple(args.methods), progress=callback)
    finally:
        for bar, _ in bars.values():
            bar.close()
    out = result.save(config.output.dir, figures=config.output.figures and not args.no_figures)
    print(result.table_markdown)
    print(f"results in {out}")
    return EXIT_OK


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
