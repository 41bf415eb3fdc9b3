"""Tracking laws and baselines against the oracle, across scenarios and seeds.

    python benchmarks/tracking.py --scenarios paper small --seeds 0 1 2 --json out.json

For every scenario, seed and variant (ADOC with ``control.law`` = ``transport``, ``apf``,
``apf-assisted``; PDF-APF, SAPF, SPP), one run in this process; prints T, D̄, Ē,
``distance_ratio``, ``time_ratio``, success, the arrived fraction and the wall time, and
the median of each over the seeds.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from adoc_cvx.api import run_config
from adoc_cvx.config import config_to_dict, load_config
from adoc_cvx.io import atomic_write_json

VARIANTS = {
    "adoc/transport": ("adoc", "transport"),
    "adoc/apf": ("adoc", "apf"),
    "adoc/apf-assisted": ("adoc", "apf-assisted"),
    "pdf-apf": ("pdf-apf", None),
    "sapf": ("sapf", None),
    "spp": ("spp", None),
}
KEYS = (
    "steps",
    "mean_distance_km",
    "mean_energy_j_per_kg",
    "distance_ratio",
    "time_ratio",
    "success",
    "arrived_fraction",
)


def run_one(scenario: str, variant: str, seed: int, robots: int | None) -> dict:
    method, law = VARIANTS[variant]
    data = config_to_dict(load_config(scenario))
    data["seed"] = seed
    data["planner"]["method"] = method
    if law is not None:
        data["control"]["law"] = law
    if robots is not None:
        data["robots"]["count"] = robots
    t0 = time.perf_counter()
    result = run_config(load_config(data))
    m = result.sim.metrics
    row = {k: m[k] for k in KEYS}
    row["wall_s"] = time.perf_counter() - t0
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="+", default=["paper", "small"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--robots", type=int, default=None)
    parser.add_argument("--json", metavar="PATH")
    args = parser.parse_args()
    out: dict = {}
    for scenario in args.scenarios:
        for variant in args.variants:
            rows = [run_one(scenario, variant, s, args.robots) for s in args.seeds]
            med = {k: float(np.median([float(r[k]) for r in rows])) for k in rows[0]}
            out[f"{scenario}:{variant}"] = {"runs": rows, "median": med}
            cells = "  ".join(
                f"T={r['steps']} D={r['mean_distance_km']:.2f} E={r['mean_energy_j_per_kg']:.0f} "
                f"Dr={r['distance_ratio']:.2f} Tr={r['time_ratio']:.2f} "
                f"ok={int(r['success'])} arr={r['arrived_fraction']:.2f} {r['wall_s']:.1f}s"
                for r in rows
            )
            print(f"{scenario:10s} {variant:18s} {cells}", flush=True)
    if args.json:
        atomic_write_json(args.json, out)


if __name__ == "__main__":
    main()
