"""Table I reproduced side by side: ADOC, PDF-APF, SAPF and SPP on the paper scenario.

    python benchmarks/table1.py --quick --json results/table1.json

Runs ``compare`` on the paper scenario (N = 500; ``--quick``: N = 200, one seed) and prints
the paper's Table I beside ours with the ratios of each method to SPP (paper: ADOC/SPP = 0.50
in T, 0.68 in D(0), 0.67 in E(T)); then the same over ``--seeds`` seeds with medians.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from adoc_cvx.api import compare
from adoc_cvx.config import load_config
from adoc_cvx.io import atomic_write_json

PAPER_TABLE_I = {
    "adoc": {"steps": 701, "solution_time_min": 37.0544, "D": 28.5623, "E": 545.1525},
    "pdf-apf": {"steps": 2000, "solution_time_min": 60.2447, "D": 99.95, "E": 1928.0478},
    "sapf": {"steps": 2000, "solution_time_min": 19.6193, "D": 100.8671, "E": 3747.0543},
    "spp": {"steps": 1414, "solution_time_min": 141.2573, "D": 41.9044, "E": 808.1635},
}
KEYS = (("steps", "steps"), ("mean_distance_km", "D"), ("mean_energy_j_per_kg", "E"))


def _ratios(rows: dict[str, dict], keys) -> dict[str, dict[str, float]]:
    ref = rows["spp"]
    return {m: {k: r[k] / ref[k] for k in keys} for m, r in rows.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json", metavar="PATH")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--robots", type=int, default=None)
    parser.add_argument("--solver", default="CLARABEL")
    args = parser.parse_args(argv)
    robots = args.robots or (200 if args.quick else 500)
    seeds = [0] if args.quick else list(range(args.seeds))
    config = load_config("paper")
    out: dict = {"robots": robots, "seeds": seeds, "solver": args.solver, "runs": {}}
    for seed in seeds:  # a loop over whole comparisons
        t0 = time.perf_counter()
        result = compare(config, robots=robots, seed=seed, solver=args.solver)
        out["runs"][seed] = {m: r.metrics for m, r in result.runs.items()}
        print(f"seed {seed} ({time.perf_counter() - t0:.0f} s wall for four methods)")
        print(result.table_markdown)
    ours = {
        m: {k: float(np.median([out["runs"][s][m][k] for s in seeds])) for k, _ in KEYS}
        | {
            "solution_time_s": float(
                np.median([out["runs"][s][m]["solution_time_s"] for s in seeds])
            ),
            "success_rate": float(np.mean([out["runs"][s][m]["success"] for s in seeds])),
            "collisions": float(
                np.median([out["runs"][s][m]["obstacle_collisions"] for s in seeds])
            ),
        }
        for m in PAPER_TABLE_I
    }
    paper_ratio = _ratios(PAPER_TABLE_I, ("steps", "D", "E"))
    our_ratio = _ratios(ours, [k for k, _ in KEYS])
    print(f"\nmedians over {len(seeds)} seed(s), N = {robots}; paper values in brackets")
    print("| method | T | D(0) km | E(T) J/kg | time s | success | T/SPP | D/SPP | E/SPP |")
    print("|---|---|---|---|---|---|---|---|---|")
    for m, p in PAPER_TABLE_I.items():
        o, r, pr = ours[m], our_ratio[m], paper_ratio[m]
        print(
            f"| {m} | {o['steps']:.0f} [{p['steps']}] | {o['mean_distance_km']:.2f} [{p['D']}] "
            f"| {o['mean_energy_j_per_kg']:.1f} [{p['E']}] | {o['solution_time_s']:.1f} "
            f"[{60 * p['solution_time_min']:.0f}] | {o['success_rate']:.0%} "
            f"| {r['steps']:.2f} [{pr['steps']:.2f}] | {r['mean_distance_km']:.2f} "
            f"[{pr['D']:.2f}] | {r['mean_energy_j_per_kg']:.2f} [{pr['E']:.2f}] |"
        )
    out["medians"] = ours
    out["ratios_to_spp"] = our_ratio
    out["paper"] = PAPER_TABLE_I
    out["paper_ratios_to_spp"] = paper_ratio
    if args.json:
        atomic_write_json(args.json, out, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())
