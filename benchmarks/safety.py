"""The safety layer (adoc_cvx.control.safety): its cost per step against N, the fraction of
robots it slows, and what bodies cost the paper run.

    python benchmarks/safety.py --quick --json results/bench_safety.json

Per-step cost: short ADOC runs on the paper scenario at N = 500, 10,000 and 100,000 (``--quick``:
500, 2,000, 8,000) with the body radius and the APF's phi scaled like ``benchmarks/run.py``
(r = 0.01 sqrt(500 / N), phi = 0.1 sqrt(500 / N) km); every call of the layer inside the
simulator loop is timed (median over the run's steps, one process). Paper run: N = 500, seeds
0-2 (``--quick``: seed 0, 300 steps), with bodies (r = 0.01 km) and without (r = 0: only the
obstacle part of the layer acts), side by side.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

import adoc_cvx.sim.loop as sim_loop
from adoc_cvx.api import run
from adoc_cvx.config import config_to_dict, load_config
from adoc_cvx.io import atomic_write_json

PAPER_RADIUS_KM = 0.01
PAPER_PHI_KM = 0.1


def sized(robots: int, *, radius: float | None = None, max_steps: int | None = None, seed=0):
    """The paper scenario with ``robots`` robots, r and phi scaled by sqrt(500 / N)."""
    data = config_to_dict(load_config("paper"))
    scale = math.sqrt(500.0 / robots) if robots > 500 else 1.0
    data["robots"]["count"] = robots
    data["robots"]["radius"] = PAPER_RADIUS_KM * scale if radius is None else radius
    data["control"]["rho_robot"] = PAPER_PHI_KM * scale
    data["seed"] = seed
    data["output"]["figures"] = False
    if max_steps is not None:
        data["time"]["max_steps"] = max_steps
    return load_config(data)


class _TimedLayer:
    """Wraps the loop's ``enforce_safety`` to time every call (one process, no threads)."""

    def __init__(self) -> None:
        self.inner = sim_loop.enforce_safety
        self.times: list[float] = []
        self.slowed: list[float] = []

    def __call__(self, *args, **kwargs):
        t0 = time.perf_counter()
        out = self.inner(*args, **kwargs)
        self.times.append(time.perf_counter() - t0)
        self.slowed.append(out.slowed_fraction)
        return out

    def __enter__(self):
        sim_loop.enforce_safety = self
        return self

    def __exit__(self, *exc) -> None:
        sim_loop.enforce_safety = self.inner


def per_step(robots: int, steps: int) -> dict:
    cfg = sized(robots, max_steps=steps)
    with _TimedLayer() as layer:
        result = run(cfg, solver="emd")
    times = np.asarray(layer.times)
    return {
        "robots": robots,
        "radius_km": cfg.robots.radius,
        "rho_robot_km": cfg.control.rho_robot,
        "steps": int(times.size),
        "median_layer_ms": 1e3 * float(np.median(times)),
        "median_layer_us_per_robot": 1e6 * float(np.median(times)) / robots,
        "mean_slowed_fraction": float(np.mean(layer.slowed)),
        "separation_violations": result.metrics["separation_violations"],
        "swept_collisions": result.metrics["swept_collisions"],
    }


def paper_runs(seeds: list[int], max_steps: int | None) -> list[dict]:
    keys = (
        "status",
        "steps",
        "mean_distance_km",
        "mean_energy_j_per_kg",
        "arrived_fraction",
        "arrived_fraction_95",
        "arrived_fraction_99",
        "min_separation_km",
        "separation_violations",
        "swept_collisions",
        "robots_slowed_fraction",
    )
    rows = []
    for seed in seeds:
        for radius in (PAPER_RADIUS_KM, 0.0):
            cfg = sized(500, radius=radius, max_steps=max_steps, seed=seed)
            t0 = time.perf_counter()
            m = run(cfg).metrics
            rows.append(
                {"seed": seed, "radius_km": radius, "wall_s": time.perf_counter() - t0}
                | {k: m[k] for k in keys}
            )
            print(
                f"paper seed {seed} r={1e3 * radius:.0f} m: {m['status']} T={m['steps']} "
                f"D={m['mean_distance_km']:.2f} km E={m['mean_energy_j_per_kg']:.0f} J/kg "
                f"slowed={m['robots_slowed_fraction']:.3f} "
                f"min sep={1e3 * m['min_separation_km']:.2f} m"
            )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json", metavar="PATH")
    parser.add_argument("--skip-paper", action="store_true", help="only the per-step cost")
    args = parser.parse_args(argv)
    sizes = (
        [(500, 40), (2000, 20), (8000, 10)]
        if args.quick
        else [
            (500, 100),
            (10_000, 30),
            (100_000, 8),
        ]
    )
    out: dict = {"quick": args.quick, "per_step": []}
    for robots, steps in sizes:
        probe = per_step(robots, steps)
        out["per_step"].append(probe)
        print(
            f"N={robots:>7} r={1e3 * probe['radius_km']:.2f} m: layer "
            f"{probe['median_layer_ms']:.3f} ms/step "
            f"({probe['median_layer_us_per_robot']:.2f} us/robot), "
            f"slowed {probe['mean_slowed_fraction']:.3f}"
        )
    if not args.skip_paper:
        seeds, max_steps = ([0], 300) if args.quick else ([0, 1, 2], None)
        out["paper_n500"] = paper_runs(seeds, max_steps)
    if args.json:
        atomic_write_json(args.json, out, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())
