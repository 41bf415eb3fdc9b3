"""Solver-swap benchmark: LP (48) and the WG metric (17) for every installed solver.

Usage::

    python benchmarks/solver_swap.py --quick --json results/solver_swap.json

Prints median build / CVXPY compile / solve times, the objective gap to the exact "emd"
method and each solver's status; the same as ``adoc-cvx bench solvers``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from adoc_cvx.bench import run_solver_benchmark


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, under a minute")
    parser.add_argument("--json", metavar="PATH", help="write the results as JSON")
    parser.add_argument("--repeats", type=int, default=None, help="solves per case")
    args = parser.parse_args(argv)
    if args.repeats is not None and args.repeats < 1:
        parser.error(f"--repeats must be at least 1, got {args.repeats}")
    run_solver_benchmark(quick=args.quick, json_path=args.json, repeats=args.repeats, echo=print)
    return 0


if __name__ == "__main__":
    sys.exit(main())
