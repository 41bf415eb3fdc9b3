"""End-to-end benchmark: the paper scenario with ADOC, and per-step cost against N.

    python benchmarks/run.py --quick --json results/bench_run.json

Full mode: the paper scenario at N = 500 (target: success, zero true-obstacle collisions,
T <= 800, <= 60 s wall), N = 10,000 (<= 10 min), and the per-step time at N = 100,000
(a limited number of steps). ``--quick`` runs N = 500 for at most 300 steps and a per-step
scaling probe at N = 500 / 2,000 / 8,000.

Robot radius at scale (``--robot-radius``, default ``density``): the paper's repulsion
threshold phi = 0.1 km is set for N = 500. In the same region, at fixed phi the number of
neighbours within phi of a robot grows like N (at N = 100,000 the paper's phi_0 would put
hundreds of robots within 0.1 km of each other), so no implementation can cost O(N) per step,
and such a swarm cannot even fit into the goal ellipses without touching. ``density`` scales
phi = 0.1 sqrt(500 / N) km, which keeps the expected neighbour count per robot at the
N = 500 level; ``paper`` keeps 0.1 km (the full run also probes it for a few steps at
N = 10,000 for comparison). The body radius ``robots.radius`` (0.01 km at N = 500) is scaled
the same way, r = 0.01 sqrt(500 / N) km, so 2r stays a fifth of phi.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from adoc_cvx.api import run
from adoc_cvx.config import load_config, with_overrides
from adoc_cvx.io import atomic_write_json


def robot_radius(robots: int, rule: str, paper_radius: float) -> float:
    """phi (km) for a swarm of ``robots``: the paper's value, or scaled by sqrt(500 / N)."""
    if rule == "paper" or robots <= 500:
        return paper_radius
    return paper_radius * math.sqrt(500.0 / robots)


def _sized(config, robots: int, solver: str, rule: str):
    """The scenario at ``robots`` robots; under ``density`` both phi and the body radius
    (``robots.radius``) shrink by sqrt(500 / N), so 2r stays below phi."""
    from dataclasses import replace

    cfg = with_overrides(config, robots=robots, solver=solver)
    radius = robot_radius(robots, rule, config.control.rho_robot)
    body = robot_radius(robots, rule, config.robots.radius)
    robots_cfg = replace(cfg.robots, safety=replace(cfg.robots.safety, radius=body))
    return replace(cfg, control=replace(cfg.control, rho_robot=radius), robots=robots_cfg)


def _scaling_probe(config, robots: int, steps: int, solver: str, rule: str) -> dict:
    cfg = _with_max_steps(_sized(config, robots, solver, rule), steps)
    t0 = time.perf_counter()
    times: list[float] = []
    result = run(cfg, progress=lambda info: times.append(info.step_time_s))
    wall = time.perf_counter() - t0
    return {
        "robots": robots,
        "rho_robot_km": cfg.control.rho_robot,
        "radius_km": cfg.robots.radius,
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
    parser.add_argument("--robot-radius", choices=("density", "paper"), default="density")
    args = parser.parse_args(argv)
    config = load_config(args.scenario)
    out: dict = {
        "scenario": args.scenario,
        "solver": args.solver,
        "quick": args.quick,
        "robot_radius_rule": args.robot_radius,
    }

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
        probe = _scaling_probe(config, n, steps, args.solver, args.robot_radius)
        out["scaling"].append(probe)
        print(
            f"N={n:>7} (phi {1e3 * probe['rho_robot_km']:.0f} m): median step "
            f"{1e3 * probe['median_step_s']:.1f} ms "
            f"(after first {1e3 * (probe['median_step_after_first_s'] or 0):.1f} ms)"
        )
    if not args.quick:
        if args.robot_radius == "density":  # the paper's phi at N = 10,000, for comparison
            probe = _scaling_probe(config, 10_000, 50, args.solver, "paper")
            out["scaling_paper_radius_n10000"] = probe
            print(f"N=  10000 (phi 100 m): median step {1e3 * probe['median_step_s']:.1f} ms")
        cfg = _sized(config, 10_000, args.solver, args.robot_radius)
        t0 = time.perf_counter()
        big = run(cfg)
        out["paper_n10000"] = {
            **big.metrics,
            "wall_s": time.perf_counter() - t0,
            "rho_robot_km": cfg.control.rho_robot,
        }
        print(
            f"paper N=10000 (phi {1e3 * cfg.control.rho_robot:.0f} m): {big.status} "
            f"T={big.metrics['steps']} wall={out['paper_n10000']['wall_s']:.1f}s "
            f"arrived={big.metrics['arrived_fraction']:.3f} "
            f"collisions={big.metrics['obstacle_collisions']}"
        )
    if args.json:
        atomic_write_json(args.json, out, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())
