"""Benchmark: range sensing, Hilbert / grid map updates and obstacle_mass on the paper scenario.

Region 20 x 16 km, 0.05 km cells (400 x 320), sensor radius 1 km; truth and prior as in the
paper's Fig. 1 (the prior lacks the wall [12.5, 10, 13.5, 14] and the four circles and has a
spurious block [15.5, 5.5, 16.5, 7]). Robots are spread uniformly over the free space.

* ``first``: one sensing + map update from the prior (fresh mapper each repetition);
* ``steady``: the next updates, each after every robot moved 0.05 km in a random direction;
* ``obstacle_mass``: 600k means sharing Sigma = 0.5 I, and 20k means with 30 covariances.

Usage: ``python benchmarks/mapping.py [--quick] [--json PATH]``; prints medians (ms).
"""

from __future__ import annotations

import argparse
import platform
import time
from collections.abc import Callable

import numpy as np

from adoc_cvx.io import atomic_write_json
from adoc_cvx.mapping import make_mapper
from adoc_cvx.world import (
    OccupancyGrid,
    Region,
    obstacle_mass,
    parse_obstacles,
    rasterize,
    sensed_mask,
)

REGION = Region(20.0, 16.0)
TRUTH_ITEMS = [
    {"rect": [7, 0, 8, 2.5]},
    {"rect": [7, 5, 8, 11]},
    {"rect": [7, 13.5, 8, 16]},
    {"rect": [12.5, 0, 13.5, 4]},
    {"rect": [12.5, 6.5, 13.5, 10]},
    {"rect": [12.5, 10, 13.5, 14]},
    {"rect": [12.5, 14, 13.5, 16]},
    {"circle": [10, 8, 0.8]},
    {"circle": [4.5, 8, 0.6]},
    {"circle": [15.5, 12, 0.7]},
    {"circle": [10.5, 2, 0.5]},
]
PRIOR_ITEMS = [
    item for item in TRUTH_ITEMS if "rect" in item and item["rect"] != [12.5, 10, 13.5, 14]
] + [{"rect": [15.5, 5.5, 16.5, 7]}]

TARGETS_MS = {
    "hilbert_first_n500": 20.0,
    "hilbert_steady_n500": 20.0,
    "hilbert_first_n100000": 200.0,
    "hilbert_steady_n100000": 200.0,
    "grid_first_n500": 5.0,
    "grid_steady_n500": 5.0,
    "obstacle_mass_600k_shared": 50.0,
}


def free_positions(truth, n: int, rng: np.random.Generator) -> np.ndarray:
    free = np.argwhere(~truth.occupied)
    pick = free[rng.integers(0, len(free), n)]
    res = truth.resolution
    return np.column_stack([(pick[:, 1] + rng.random(n)) * res, (pick[:, 0] + rng.random(n)) * res])


def jitter(positions: np.ndarray, step: float, rng: np.random.Generator) -> np.ndarray:
    angle = rng.uniform(0.0, 2.0 * np.pi, len(positions))
    moved = positions + step * np.column_stack([np.cos(angle), np.sin(angle)])
    return np.clip(moved, 1e-6, [REGION.width - 1e-6, REGION.height - 1e-6])


def median_ms(fn: Callable[[], object], repeats: int) -> tuple[float, list[float]]:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(times)), times


def bench_mapper(kind: str, truth, prior, n: int, repeats: int, seed: int) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    positions = free_positions(truth, n, rng)
    first = []
    for _ in range(repeats):
        mapper = make_mapper(kind, truth=truth, prior=prior, sensor_radius=1.0)
        t0 = time.perf_counter()
        update = mapper.update(positions)
        first.append((time.perf_counter() - t0) * 1e3)
    steady = []
    pos = positions
    n_changed = 0
    for _ in range(repeats):
        pos = jitter(pos, 0.05, rng)
        t0 = time.perf_counter()
        n_changed += mapper.update(pos).n_changed_cells
        steady.append((time.perf_counter() - t0) * 1e3)
    return {
        f"{kind}_first_n{n}": float(np.median(first)),
        f"{kind}_steady_n{n}": float(np.median(steady)),
        f"{kind}_first_n{n}_changed_cells": float(update.n_changed_cells),
        f"{kind}_steady_n{n}_changed_cells_total": float(n_changed),
    }


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    parser.add_argument("--json", metavar="PATH", help="write the medians as JSON")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    repeats = 3 if args.quick else 11

    truth = rasterize(parse_obstacles(TRUTH_ITEMS, REGION), REGION, 0.05)
    prior = rasterize(parse_obstacles(PRIOR_ITEMS, REGION), REGION, 0.05)
    rng = np.random.default_rng(args.seed)
    results: dict[str, float] = {}

    for n in (500, 100_000):
        pos = free_positions(truth, n, rng)
        results[f"sensing_n{n}"], _ = median_ms(lambda p=pos: sensed_mask(truth, p, 1.0), repeats)
    pos = free_positions(truth, 500, rng)
    results["sensing_occlusion_n500"], _ = median_ms(
        lambda: sensed_mask(truth, pos, 1.0, occlusion=True), max(1, repeats // 3)
    )
    results.update(bench_mapper("hilbert", truth, prior, 500, repeats, args.seed))
    results.update(bench_mapper("hilbert", truth, prior, 100_000, repeats, args.seed))
    results.update(bench_mapper("grid", truth, prior, 500, repeats, args.seed))
    results.update(bench_mapper("grid", truth, prior, 100_000, repeats, args.seed))

    # the distance field of a map that changed in a 0.5 km block: from scratch, and updated
    # from the previous map's (OccupancyGrid.with_occupied), side by side; a block added,
    # then a 0.5 km block of a wall removed (the wall x 7-8 km, y 7-7.5 km)
    base_distance = OccupancyGrid(prior.occupied, prior.resolution)._centre_distance
    added = prior.occupied.copy()
    added[150:160, 300:310] = True
    removed = prior.occupied.copy()
    removed[140:150, 140:150] = False
    for key, changed in (("distance_field", added), ("distance_field_removed", removed)):

        def field_full(changed=changed) -> object:
            return OccupancyGrid(changed, prior.resolution, prior.origin).distance_field

        def field_updated(changed=changed) -> object:
            base = OccupancyGrid(prior.occupied, prior.resolution, prior.origin)
            base.__dict__["_centre_distance"] = base_distance  # as if computed at the last step
            return base.with_occupied(changed).distance_field

        results[f"{key}_full"], _ = median_ms(field_full, repeats)
        results[f"{key}_updated"], _ = median_ms(field_updated, repeats)

    means = rng.uniform([0.0, 0.0], [20.0, 16.0], size=(600_000, 2))
    cov = 0.5 * np.eye(2)
    results["obstacle_mass_600k_shared"], _ = median_ms(
        lambda: obstacle_mass(truth, means, cov), repeats
    )
    k = 30
    var = rng.uniform(0.1, 0.6, size=(k, 2))
    rho = rng.uniform(-0.5, 0.5, size=k)
    covs = np.zeros((k, 2, 2))
    covs[:, 0, 0], covs[:, 1, 1] = var[:, 0], var[:, 1]
    covs[:, 0, 1] = covs[:, 1, 0] = rho * np.sqrt(var[:, 0] * var[:, 1])
    labels = rng.integers(0, k, 20_000)
    means20 = rng.uniform([0.0, 0.0], [20.0, 16.0], size=(20_000, 2))
    results["obstacle_mass_20k_30covs"], _ = median_ms(
        lambda: obstacle_mass(truth, means20, covs[labels]), repeats
    )

    print(f"adoc_cvx mapping benchmark ({'quick' if args.quick else 'full'}, {repeats} repeats)")
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()}")
    for name, value in results.items():
        if "changed_cells" in name:
            print(f"  {name:42s} {value:10.0f} cells")
            continue
        target = TARGETS_MS.get(name)
        note = f"(target <= {target:g} ms)" if target is not None else ""
        print(f"  {name:42s} {value:10.2f} ms  {note}")
    if args.json:
        timings = {k: v for k, v in results.items() if "changed_cells" not in k}
        counts = {k: int(v) for k, v in results.items() if "changed_cells" in k}
        payload = {"benchmark": "mapping", "quick": args.quick, "repeats": repeats}
        payload.update({"median_ms": timings, "changed_cells": counts})
        atomic_write_json(args.json, payload)
    return results


if __name__ == "__main__":
    main()
