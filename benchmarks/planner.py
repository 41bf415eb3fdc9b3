"""Benchmark of the ADOC roadmap and planner at the paper's sizes.

    python benchmarks/planner.py [--quick] [--json PATH] [--profile]

Paper scenario (``load_config("paper")``): 20 x 16 km, K = 320 collocation components,
L = 3 goal components, d_th = 4 km, D = 0.05 km, the prior map at 0.05 km (400 x 320
cells). Timed, medians over repeats in one process:

* ``construct``: building the roadmap (edges, interpolation geometry, graph);
* ``rebuild``: an edge-cost rebuild from scratch (``update_costs(..., full=True)``);
* ``local_update``: edge costs after a local map change (a 0.5 km block toggled);
* ``cost_to_go_<backend>``: all K + L nodes to all L goals (L reversed Dijkstra runs);
* ``replan_<solver>_<backend>``: one full replan (Algorithm 1 lines 4--11) from a PDF on
  roadmap nodes right after a local map change, with its parts as recorded in the
  ``ReplanRecord``;
* ``event_replan_<solver>``: an obstacle event (``obstacles.events``) closes the lower gap of
  the first wall (a 1 x 2.5 km door) under the segment being followed: the first replan that
  sees it (``map_change`` if it raises the segment's cost, else the scheduled one), with its
  parts, on the default shortest-path backend (``scipy``; ``..._networkx`` keys: the
  networkx backend). Target: <= 100 ms with both solvers.

``--profile`` prints a pyinstrument profile of the replans (needs pyinstrument).
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from adoc_cvx.config import load_config
from adoc_cvx.io import atomic_write_json
from adoc_cvx.ot import GMM
from adoc_cvx.planning import ADOCPlanner, Roadmap, collocation_components
from adoc_cvx.world import OccupancyGrid, rasterize


def _median_time(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _toggled(grid: OccupancyGrid, x0: float, y0: float, size: float) -> OccupancyGrid:
    occ = grid.occupied.copy()
    r0, c0 = int(round(y0 / grid.resolution)), int(round(x0 / grid.resolution))
    n = int(round(size / grid.resolution))
    occ[r0 : r0 + n, c0 : c0 + n] ^= True
    return OccupancyGrid(occ, grid.resolution, grid.origin)


def _event_replans(
    cfg, roadmap: Roadmap, start: GMM, prior: OccupancyGrid, repeats: int, results: dict
) -> None:
    """The first replan after a door closes the first wall's lower gap (y = 2.5-5 km)."""
    door = rasterize([*cfg.obstacles.prior, *_door(cfg)], cfg.region, cfg.mapping.resolution)
    for backend, solver in itertools.product(("scipy", "networkx"), ("emd", "CLARABEL")):
        roadmap.shortest_path_backend = backend
        planner = ADOCPlanner(roadmap, cfg.goal, replace(cfg.planner.adoc, solver=solver))
        records = []
        for _ in range(repeats + 1):  # the first one warms up
            planner.reset(start, prior)
            planner.next_target(prior, None)
            roadmap.update_costs(prior)
            n = len(planner.records)
            while len(planner.records) == n:  # the first replan that sees the door
                planner.next_target(door, None)
            records.append(planner.records[-1])
        records = records[1:]
        key = f"event_replan_{solver}" + ("" if backend == "scipy" else f"_{backend}")
        results[f"{key}_reason"] = records[-1].reason
        for part in ("time_total_s", "time_edge_costs_s", "time_shortest_paths_s", "time_lp_s"):
            results[f"{key}_{part}"] = statistics.median(getattr(r, part) for r in records)
    roadmap.shortest_path_backend = cfg.planner.adoc.shortest_path_backend


def _door(cfg):
    from adoc_cvx.world import Rect

    return [Rect(7.0, 2.5, 8.0, 5.0)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    parser.add_argument("--json", metavar="PATH", help="write the medians as JSON")
    parser.add_argument("--profile", action="store_true", help="pyinstrument the replans")
    args = parser.parse_args(argv)
    repeats = 3 if args.quick else 11

    cfg = load_config("paper")
    pc = cfg.planner.adoc
    prior = rasterize(cfg.obstacles.prior, cfg.region, cfg.mapping.resolution)
    changed = _toggled(prior, 9.0, 3.0, 0.5)  # a 0.5 km block near the swarm's way
    means, covs = collocation_components(
        cfg.region.width,
        cfg.region.height,
        spacing=pc.collocation_spacing,
        covariance=pc.collocation_covariance,
    )
    results: dict[str, float | int] = {}

    def build() -> Roadmap:
        return Roadmap(means, covs, cfg.goal, pc)

    results["construct_s"] = _median_time(build, max(1, repeats // 3))
    roadmap = build()
    results.update(
        n_nodes=roadmap.n_nodes,
        n_edges=roadmap.n_edges,
        n_interpolants=roadmap.n_interpolants,
        n_covariance_classes=roadmap.n_covariance_classes,
        covariance_snap_error_km=roadmap.covariance_snap_error,
    )
    roadmap.update_costs(prior)
    results["rebuild_s"] = _median_time(lambda: roadmap.update_costs(prior, full=True), repeats)

    maps = [changed, prior]
    state = {"i": 0}

    def local() -> None:
        state["i"] ^= 1
        roadmap.update_costs(maps[state["i"]])

    results["local_update_s"] = _median_time(local, 2 * repeats)
    for backend in ("networkx", "scipy"):

        def paths(backend: str = backend) -> None:
            roadmap.clear_cost_to_go_cache()  # time the shortest paths, not the cache
            roadmap.cost_to_go(backend=backend)

        results[f"cost_to_go_{backend}_s"] = _median_time(paths, repeats)

    # a PDF on roadmap nodes, as at a scheduled replan: four collocation components
    start_nodes = np.array([2 * 20 + 3, 6 * 20 + 3, 9 * 20 + 3, 12 * 20 + 3])
    start = GMM(
        cfg.initial.weights, roadmap.node_means[start_nodes], roadmap.node_covariances[start_nodes]
    )
    profiler = None
    if args.profile:
        from pyinstrument import Profiler

        profiler = Profiler(interval=0.0005)
    for solver in ("emd", "CLARABEL"):
        for backend in ("networkx", "scipy"):
            roadmap.shortest_path_backend = backend
            planner = ADOCPlanner(roadmap, cfg.goal, replace(pc, solver=solver))
            planner.reset(start, prior)
            planner.next_target(prior, None)  # warm up (CVXPY compiles the LP once)
            records = []
            for rep in range(repeats):
                grid = maps[rep % 2]
                planner.reset(start, grid)
                if profiler is not None:
                    profiler.start()
                planner.next_target(grid, None)
                if profiler is not None:
                    profiler.stop()
                records.append(planner.records[0])
            key = f"replan_{solver}_{backend}"
            for part in (
                "time_total_s",
                "time_edge_costs_s",
                "time_stage_costs_s",
                "time_shortest_paths_s",
                "time_lp_s",
            ):
                results[f"{key}_{part}"] = statistics.median(getattr(r, part) for r in records)
            results[f"{key}_objective"] = records[-1].objective
    _event_replans(cfg, roadmap, start, prior, repeats, results)

    width = max(len(k) for k in results)
    for key, value in results.items():
        if key.endswith("_s"):
            print(f"{key:<{width}}  {value * 1e3:9.2f} ms")
        else:
            print(f"{key:<{width}}  {value}")
    if profiler is not None:
        print(profiler.output_text(unicode=False, color=False))
    if args.json:
        atomic_write_json(args.json, {"benchmark": "planner", "quick": args.quick, **results})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
