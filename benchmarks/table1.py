"""Table I as a sweep: the paper scenario x ADOC, PDF-APF, SAPF, SPP x seeds, with its report.

    python benchmarks/table1.py --quick --json results/table1.json

Runs the cells on a local Dask cluster (``--workers``, default: the cores) or on the cluster
of ``--scheduler``; writes the sweep directory (``--out``, default ``sweeps/table1``;
``--resume`` continues an interrupted one) and its report (``DIR/report/``), then prints
Table I: per method the success rate and the medians of T, D(0) and E(T) over the successes
and over the failures separately, beside the paper's values, and the ratios of the medians
over successes to SPP's (paper: ADOC/SPP = 0.50 in T, 0.68 in D(0), 0.67 in E(T)).
``--quick``: N = 200, one seed. ``--scenario``/``--max-steps`` run the same on another
scenario (e.g. ``small`` for a smoke test).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from adoc_cvx.io import atomic_write
from adoc_cvx.sweep import build_report, run_sweep

METHODS = ("adoc", "pdf-apf", "sapf", "spp")
#: Table I of the paper: T (steps), solution time (min), D(0) (km), E(T) (J/kg).
PAPER_TABLE_I = {
    "adoc": {"steps": 701, "solution_time_min": 37.0544, "D": 28.5623, "E": 545.1525},
    "pdf-apf": {"steps": 2000, "solution_time_min": 60.2447, "D": 99.95, "E": 1928.0478},
    "sapf": {"steps": 2000, "solution_time_min": 19.6193, "D": 100.8671, "E": 3747.0543},
    "spp": {"steps": 1414, "solution_time_min": 141.2573, "D": 41.9044, "E": 808.1635},
}
#: (results column, paper key, label)
COLUMNS = (
    ("steps", "steps", "T"),
    ("mean_distance_km", "D", "D(0) km"),
    ("mean_energy_j_per_kg", "E", "E(T) J/kg"),
)


def _sweep(args: argparse.Namespace) -> dict:
    robots = args.robots or (200 if args.quick else 500)
    seeds = [0] if args.quick else list(range(args.seeds))
    settings: dict = {"output.figures": [False]}
    if args.max_steps is not None:
        settings["time.max_steps"] = [args.max_steps]
    return {
        "scenarios": [args.scenario],
        "methods": list(METHODS),
        "solvers": [args.solver],
        "seeds": seeds,
        "robots": [robots],
        "set": settings,
    }


def _medians(stats, rates) -> dict[str, dict]:
    """Per method: success rate, runs, and per metric the median over successes/failures."""
    out: dict[str, dict] = {}
    index = stats.set_index(["method", "outcome", "metric"])["median"].to_dict()
    for r in rates.to_dict("records"):
        m = r["method"]
        entry = {"runs": int(r["runs"]), "errors": int(r["errors"]), "success_rate": None}
        if r["runs"]:
            entry["success_rate"] = float(r["success_rate"])
        for column, _, _ in COLUMNS:
            for outcome in ("successes", "failures"):
                value = index.get((m, outcome, column))
                entry[f"{column}_{outcome}"] = None if value is None else float(value)
        out[m] = entry
    return out


def _ratios(medians: dict[str, dict]) -> dict[str, dict]:
    """Medians over successes divided by SPP's (None when either has no success)."""
    ref = medians.get("spp", {})
    out = {}
    for m, entry in medians.items():
        out[m] = {}
        for column, _, _ in COLUMNS:
            a, b = entry.get(f"{column}_successes"), ref.get(f"{column}_successes")
            out[m][column] = None if a is None or not b else a / b
    return out


def _fmt(value: float | None, digits: int = 1) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _print_table(medians: dict[str, dict], ratios: dict[str, dict]) -> None:
    print("medians over successes / over failures; paper values in brackets")
    head = " | ".join(f"{label} succ. / fail. [paper]" for _, _, label in COLUMNS)
    print(f"| method | success | {head} | T/SPP | D/SPP | E/SPP |")
    print("|---|---|" + "---|" * (len(COLUMNS) + 3))
    for m in METHODS:
        e, paper = medians.get(m), PAPER_TABLE_I[m]
        if e is None:
            continue
        rate = "-" if e["success_rate"] is None else f"{e['success_rate']:.0%} of {e['runs']}"
        cells = [
            f"{_fmt(e[f'{c}_successes'])} / {_fmt(e[f'{c}_failures'])} [{paper[key]}]"
            for c, key, _ in COLUMNS
        ]
        r = [_fmt(ratios[m][c], 2) for c, _, _ in COLUMNS]
        print(f"| {m} | {rate} | " + " | ".join(cells + r) + " |")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="N = 200, one seed")
    parser.add_argument("--json", metavar="PATH")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--robots", type=int, default=None)
    parser.add_argument("--solver", default="CLARABEL")
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--max-steps", type=int, default=None)
    parser.add_argument("--out", default="sweeps/table1")
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--scheduler", default=None)
    parser.add_argument("--resume", action="store_true")
    args = parser.parse_args(argv)
    sweep = _sweep(args)
    t0 = time.perf_counter()
    result = run_sweep(
        sweep, args.out, scheduler=args.scheduler, workers=args.workers, resume=args.resume
    )
    wall = time.perf_counter() - t0
    report = build_report(args.out)
    print(f"{result.n_cells} cells ({result.n_run} run, {result.n_errors} raised) in {wall:.0f} s")
    print(report.markdown)
    medians = _medians(report.statistics, report.success_rates)
    ratios = _ratios(medians)
    _print_table(medians, ratios)
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        out = {
            "sweep": sweep,
            "wall_time_s": wall,
            "interrupted": result.interrupted,
            "medians": medians,
            "ratios_to_spp": ratios,
            "statistics": report.statistics.to_dict("records"),
            "paper": PAPER_TABLE_I,
        }
        with atomic_write(args.json, "w") as fh:
            json.dump(out, fh, indent=2, default=float)
    return 130 if result.interrupted else 0


if __name__ == "__main__":
    sys.exit(main())
