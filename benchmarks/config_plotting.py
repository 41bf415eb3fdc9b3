"""Benchmark of configuration loading and of the figures, on the paper scenario.

    python benchmarks/config_plotting.py --quick --json results/config_plotting.json

Times (medians over repeats): ``load_config("paper")``, a ``config_to_dict`` round trip,
``plot_scenario`` + PNG save on the paper's 400 x 320 grids, ``plot_trajectories`` + PNG
save for N robots over T steps (random walks), and a GIF of ``--frames`` frames.
``--quick`` uses fewer repeats, robots and frames.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from adoc_cvx.config import config_to_dict, load_config
from adoc_cvx.io import atomic_write_json
from adoc_cvx.viz import plot_scenario, plot_trajectories, save_animation, save_figure
from adoc_cvx.world import rasterize


def _median_time(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats and robots")
    parser.add_argument("--json", metavar="PATH", help="write the medians as JSON")
    parser.add_argument("--robots", type=int, default=None)
    parser.add_argument("--steps", type=int, default=None)
    parser.add_argument("--frames", type=int, default=None)
    args = parser.parse_args(argv)
    repeats = 3 if args.quick else 7
    robots = args.robots or (200 if args.quick else 500)
    steps = args.steps or (500 if args.quick else 2001)
    frames = args.frames or (10 if args.quick else 50)

    cfg = load_config("paper")
    truth = rasterize(cfg.obstacles.truth, cfg.region, cfg.mapping.resolution)
    prior = rasterize(cfg.obstacles.prior, cfg.region, cfg.mapping.resolution)
    rng = np.random.default_rng(0)
    start = cfg.initial.sample(robots, rng)
    walk = start[None] + np.cumsum(rng.normal(scale=0.05, size=(steps, robots, 2)), axis=0)

    results: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        results["load_config_paper_s"] = _median_time(lambda: load_config("paper"), repeats)
        results["config_round_trip_s"] = _median_time(
            lambda: load_config(config_to_dict(cfg)), repeats
        )
        results["plot_scenario_png_s"] = _median_time(
            lambda: save_figure(
                plot_scenario(cfg.initial, cfg.goal, prior, truth), out / "fig1.png"
            ),
            repeats,
        )
        results["plot_trajectories_png_s"] = _median_time(
            lambda: save_figure(plot_trajectories(walk, truth), out / "fig3.png"), repeats
        )
        every = max(1, steps // frames)
        results["animation_gif_s"] = _median_time(
            lambda: save_animation(walk, truth, out / "run.gif", every=every, dpi=60),
            max(1, repeats // 2),
        )
    meta = {"robots": robots, "steps": steps, "frames": frames, "repeats": repeats}
    print(f"config/plotting benchmark ({meta}); medians:")
    for key, value in results.items():
        print(f"  {key:28s} {value * 1e3:9.1f} ms")
    if args.json:
        atomic_write_json(args.json, {"meta": meta, "medians_s": results})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
