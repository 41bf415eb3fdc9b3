"""The safety layer (adoc_cvx.control.safety): its cost per step against N, the fraction of
robots it slows, and what bodies cost the paper run.

    python benchmarks/safety.py --quick --json results/bench_safety.json

Per-step cost on realistic inputs: a short ADOC run of the ``crowd`` family (seed 1, the
built-in ``crowd``'s) at N = 500, 10,000 and 100,000 (``--quick``: 500, 2,000, 8,000), whose
layer inputs (positions separated by >= 2r as the simulator keeps them, the APF's proposals,
the known map) are recorded; the family scales the body radius and phi as sqrt(500 / N) in a
fixed region, so the density grows with N. Each recorded step is then timed ``--repeats``
times in this one process: the median over steps of the per-step median, per robot, the
fraction of robots slowed, the candidate pairs per robot and the rounds. Fixed density: the
largest-but-one N's recorded steps side by side with 10 copies of them placed next to each
other (the map tiled alike), N and 10 N robots at the same density. Paper run: N = 500, seeds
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
from adoc_cvx.control import enforce_safety
from adoc_cvx.control.safety import SEPARATION_MARGIN, _candidate_pairs  # diagnostics only
from adoc_cvx.io import atomic_write_json
from adoc_cvx.scenarios import generate
from adoc_cvx.world import OccupancyGrid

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


class _RecordedLayer:
    """Wraps the loop's ``enforce_safety`` to record every call's inputs."""

    def __init__(self) -> None:
        self.inner = sim_loop.enforce_safety
        self.calls: list[tuple] = []

    def __call__(self, positions, proposed, obstacle_map, params):
        self.calls.append((np.array(positions), np.array(proposed), obstacle_map, params))
        return self.inner(positions, proposed, obstacle_map, params)

    def __enter__(self):
        sim_loop.enforce_safety = self
        return self

    def __exit__(self, *exc) -> None:
        sim_loop.enforce_safety = self.inner


def crowd_calls(robots: int, steps: int) -> tuple[list[tuple], float]:
    """The layer's inputs over ``steps`` steps of ADOC on ``crowd`` (seed 1) with ``robots``
    robots, and the region width (km)."""
    data = config_to_dict(generate("crowd", 1, robots=robots))
    data["time"]["max_steps"] = steps
    data["output"]["figures"] = False
    cfg = load_config(data)
    with _RecordedLayer() as layer:
        run(cfg, solver="emd")
    return layer.calls, cfg.region.width


def time_calls(sets: dict[str, list[tuple]], repeats: int) -> dict[str, dict]:
    """For each set of recorded steps: the median (over steps) of the per-step median time of
    ``enforce_safety``, and what it did. The sets are timed in turn, repeat after repeat, so
    that the load of a shared machine falls on all of them alike."""
    times: dict[str, list[list[float]]] = {k: [[] for _ in calls] for k, calls in sets.items()}
    for _ in range(repeats):
        for name, calls in sets.items():
            for step, (positions, proposed, obstacle_map, params) in enumerate(calls):
                t0 = time.perf_counter()
                enforce_safety(positions, proposed, obstacle_map, params)
                times[name][step].append(time.perf_counter() - t0)
    rows = {}
    for name, calls in sets.items():
        outs = [enforce_safety(*call) for call in calls]
        pairs = [
            _candidate_pairs(p, q - p, prm.separation * (1.0 + SEPARATION_MARGIN)).i.size
            for p, q, _, prm in calls
        ]
        robots = calls[0][0].shape[0]
        median = float(np.median([np.median(t) for t in times[name]]))
        rows[name] = {
            "robots": robots,
            "radius_km": calls[0][3].radius,
            "steps": len(calls),
            "repeats": repeats,
            "median_layer_ms": 1e3 * median,
            "median_layer_us_per_robot": 1e6 * median / robots,
            "mean_slowed_fraction": float(np.mean([o.slowed_fraction for o in outs])),
            "mean_rounds": float(np.mean([o.rounds for o in outs])),
            "mean_candidate_pairs_per_robot": float(np.mean(pairs)) / robots,
        }
    return rows


def tiled(calls: list[tuple], copies: int, width: float) -> list[tuple]:
    """``copies`` copies of each recorded step side by side, ``width`` km apart, on the map
    tiled alike: the same density, ``copies`` times the robots."""
    out = []
    for positions, proposed, grid, params in calls:
        shift = (np.arange(copies) * width)[:, None, None] * np.array([1.0, 0.0])
        big = OccupancyGrid(np.tile(grid.occupied, (1, copies)), grid.resolution, grid.origin)
        out.append(
            (
                (positions[None] + shift).reshape(-1, 2),
                (proposed[None] + shift).reshape(-1, 2),
                big,
                params,
            )
        )
    return out


def per_step(sizes: list[tuple[int, int]], repeats: int) -> tuple[list[dict], dict]:
    """The per-step rows for each (robots, steps), and the fixed-density comparison."""
    recorded = {robots: crowd_calls(robots, steps) for robots, steps in sizes}
    rows = list(time_calls({str(n): calls for n, (calls, _) in recorded.items()}, repeats).values())
    for row in rows:
        print(
            f"crowd N={row['robots']:>7} r={1e3 * row['radius_km']:.2f} m: layer "
            f"{row['median_layer_ms']:.2f} ms/step ({row['median_layer_us_per_robot']:.2f} "
            f"us/robot), slowed {row['mean_slowed_fraction']:.3f}, "
            f"{row['mean_candidate_pairs_per_robot']:.2f} pairs/robot, "
            f"{row['mean_rounds']:.1f} rounds"
        )
    base = sizes[-2][0]
    calls, width = recorded[base]
    copies = {"1": tiled(calls, 1, width), "10": tiled(calls, 10, width)}
    fixed = {"base_robots": base, "rows": []}
    for n_copies, row in time_calls(copies, repeats).items():
        fixed["rows"].append(row | {"copies": int(n_copies)})
        print(
            f"fixed density, {n_copies:>2} x N={base}: {row['median_layer_ms']:.2f} ms/step "
            f"({row['median_layer_us_per_robot']:.2f} us/robot), "
            f"{row['mean_candidate_pairs_per_robot']:.2f} pairs/robot"
        )
    return rows, fixed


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
    parser.add_argument("--repeats", type=int, default=5, help="timings of each step")
    parser.add_argument("--skip-paper", action="store_true", help="only the per-step cost")
    args = parser.parse_args(argv)
    sizes = (
        [(500, 40), (2000, 20), (8000, 10)]
        if args.quick
        else [(500, 100), (10_000, 30), (100_000, 8)]
    )
    out: dict = {"quick": args.quick}
    out["per_step"], out["fixed_density"] = per_step(sizes, args.repeats)
    if not args.skip_paper:
        seeds, max_steps = ([0], 300) if args.quick else ([0, 1, 2], None)
        out["paper_n500"] = paper_runs(seeds, max_steps)
    if args.json:
        atomic_write_json(args.json, out, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())
