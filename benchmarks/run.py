"""End-to-end benchmark: the paper scenario with ADOC, and per-step cost against N.

    python benchmarks/run.py --quick --json results/bench_run.json

Full mode: the paper scenario at N = 500 (target: success, zero true-obstacle collisions,
T <= 800, <= 60 s wall), N = 10,000 (<= 10 min), and the per-step time at N = 100,000
(a limited number of steps). ``--quick`` runs N = 500 for at most 300 steps and a per-step
scaling probe at N = 500 / 2,000 / 8,000.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from adoc_cvx.api import run
from adoc_cvx.config import load_config, with_overrides
from adoc_cvx.results import atomic_write


def _scaling_probe(config, robots: int, steps: int, solver: str) -> dict:
    cfg = with_overrides(config, robots=robots, solver=solver)
    cfg = _with_max_steps(cfg, steps)
    t0 = time.perf_counter()
    times: list[float] = []
    result = run(cfg, progress=lambda info: times.append(info.step_time_s))
    wall = time.perf_counter() - t0
    return {
        "robots": robots,
        "steps": len(times),
        "median_step_s": float(np.median(times)),
        "median_step_after_first_s": float(np.median(times[1:])) if len(times) > 1 else None,
        "wall_s": wall,
        "timings_s": result.metrics["timings_s"],
    }


def _with_max_steps(cfg, steps: int):
    from dataclasses import replace

    return replace(cfg, time=replace(cfg.time, max_steps=steps))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json", metavar="PATH")
    parser.add_argument("--solver", default="CLARABEL")
    parser.add_argument("--scenario", default="paper")
    args = parser.parse_args(argv)
    config = load_config(args.scenario)
    out: dict = {"scenario": args.scenario, "solver": args.solver, "quick": args.quick}

    cfg = with_overrides(config, robots=500, solver=args.solver)
    if args.quick:
        cfg = _with_max_steps(cfg, 300)
    t0 = time.perf_counter()
    result = run(cfg)
    out["paper_n500"] = {**result.metrics, "wall_s": time.perf_counter() - t0}
    m = result.metrics
    print(
        f"paper N=500 {args.solver}: {result.status} T={m['steps']} "
        f"wall={out['paper_n500']['wall_s']:.1f}s D={m['mean_distance_km']:.2f} km "
        f"E={m['mean_energy_j_per_kg']:.1f} J/kg collisions={m['obstacle_collisions']} "
        f"replans={m['replans']}"
    )
    sizes = (
        [(500, 30), (2000, 30), (8000, 30)]
        if args.quick
        else [(500, 50), (10_000, 50), (100_000, 20)]
    )
    out["scaling"] = []
    for n, steps in sizes:
        probe = _scaling_probe(config, n, steps, args.solver)
        out["scaling"].append(probe)
        print(
            f"N={n:>7}: median step {1e3 * probe['median_step_s']:.1f} ms "
            f"(after first {1e3 * (probe['median_step_after_first_s'] or 0):.1f} ms)"
        )
    if not args.quick:
        cfg = with_overrides(config, robots=10_000, solver=args.solver)
        t0 = time.perf_counter()
        big = run(cfg)
        out["paper_n10000"] = {**big.metrics, "wall_s": time.perf_counter() - t0}
        print(
            f"paper N=10000: {big.status} T={big.metrics['steps']} "
            f"wall={out['paper_n10000']['wall_s']:.1f}s"
        )
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with atomic_write(args.json, "w") as fh:
            json.dump(out, fh, indent=2, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())
