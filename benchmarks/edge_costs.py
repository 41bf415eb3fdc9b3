"""Replay of the edge-cost updates of a run: the roadmap's construction and every
``Roadmap.update_costs`` the planner made, timed in one process, with a digest of the costs.

    python benchmarks/edge_costs.py --record /tmp/paper-maps.npz            # run paper once
    python benchmarks/edge_costs.py --replay /tmp/paper-maps.npz --repeat 5
    python benchmarks/edge_costs.py --replay /tmp/paper-maps.npz --compare . /tmp/base-src \\
        --repeat 5 --json docs/benchmarks/edge_costs.json

``--record`` runs the scenario (``--scenario``, default ``paper``) with ADOC and stores every
map the roadmap's costs were brought up to, in order. ``--replay`` builds the roadmap afresh
and brings it through the same maps: medians of the construction and of the sum of the
updates over ``--repeat`` rounds, and a SHA-1 of the edge costs after every update (equal
digests across source trees: the updates give the same costs bit for bit). ``--compare
SRC ...`` replays in a child process per source tree (first on ``PYTHONPATH``), interleaved
round by round so that the trees share the machine's load.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def _roadmap(config):
    from adoc_cvx.planning import Roadmap, collocation_components

    params = config.planner.adoc
    means, covs = collocation_components(
        config.region.width,
        config.region.height,
        spacing=params.collocation_spacing,
        covariance=params.collocation_covariance,
    )
    return Roadmap(means, covs, config.goal, params)


def record(scenario: str, path: str) -> int:
    """Run ``scenario`` and store the maps of its ``update_costs`` calls."""
    from adoc_cvx.api import simulate
    from adoc_cvx.config import load_config
    from adoc_cvx.planning import Roadmap

    maps: list[np.ndarray] = []
    geometry: dict = {}
    original = Roadmap.update_costs

    def recording(self, obstacle_map, bbox=None, *, full=False):
        maps.append(obstacle_map.occupied.copy())
        geometry.update(resolution=obstacle_map.resolution, origin=obstacle_map.origin)
        return original(self, obstacle_map, bbox, full=full)

    Roadmap.update_costs = recording
    try:
        simulate(load_config(scenario))
    finally:
        Roadmap.update_costs = original
    np.savez_compressed(
        path,
        maps=np.array(maps),
        resolution=geometry["resolution"],
        origin=np.array(geometry["origin"]),
        scenario=scenario,
    )
    print(f"recorded {len(maps)} updates of {scenario} in {path}")
    return 0


def replay(path: str, repeat: int) -> dict:
    """Median construction and update times, and the digest of the costs."""
    from adoc_cvx.config import load_config
    from adoc_cvx.world import OccupancyGrid

    data = np.load(path)
    config = load_config(str(data["scenario"]))
    res, origin = float(data["resolution"]), tuple(float(v) for v in data["origin"])
    grids = [OccupancyGrid(m, res, origin) for m in data["maps"]]
    build, update, digests = [], [], set()
    for _ in range(repeat):
        t0 = time.process_time()
        roadmap = _roadmap(config)
        t1 = time.process_time()
        digest = hashlib.sha1()
        elapsed = 0.0
        for grid in grids:
            t2 = time.process_time()
            roadmap.update_costs(grid)
            elapsed += time.process_time() - t2
            digest.update(np.ascontiguousarray(roadmap.edge_costs).tobytes())
        build.append(t1 - t0)
        update.append(elapsed)
        digests.add(digest.hexdigest())
    return {
        "updates": len(grids),
        "construct_s": statistics.median(build),
        "updates_s": statistics.median(update),
        "constructs_s": build,
        "updates_all_s": update,
        "digest": sorted(digests),
    }


def compare(path: str, sources: list[str], repeat: int) -> dict:
    runs: dict[str, list[dict]] = {src: [] for src in sources}
    for _ in range(repeat):
        for src in sources:
            env = {**os.environ, "PYTHONPATH": os.path.abspath(src)}
            cmd = [sys.executable, __file__, "--replay", path, "--repeat", "1", "--raw"]
            done = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
            runs[src].append(json.loads(done.stdout.strip().splitlines()[-1]))
    out: dict = {"replay": path, "repeat": repeat, "sources": {}}
    for src, got in runs.items():
        entry = {
            "construct_s": statistics.median(g["construct_s"] for g in got),
            "updates_s": statistics.median(g["updates_s"] for g in got),
            "updates_all_s": [g["updates_s"] for g in got],
            "updates": got[0]["updates"],
            "digest": got[0]["digest"],
        }
        out["sources"][src] = entry
        print(
            f"{src}: construct {entry['construct_s']:.3f} s, {entry['updates']} updates "
            f"{entry['updates_s']:.3f} s, digest {entry['digest'][0][:12]}"
        )
    digests = {tuple(g["digest"]) for got in runs.values() for g in got}
    out["costs_identical"] = len(digests) == 1
    print(f"edge costs identical across trees: {out['costs_identical']}")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--record", metavar="NPZ")
    parser.add_argument("--replay", metavar="NPZ")
    parser.add_argument("--compare", nargs="+", metavar="SRC")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json", metavar="PATH")
    parser.add_argument("--raw", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.record:
        return record(args.scenario, args.record)
    if not args.replay:
        parser.error("give --record NPZ or --replay NPZ")
    if args.compare:
        result = compare(args.replay, args.compare, args.repeat)
    else:
        result = replay(args.replay, args.repeat)
        if args.raw:
            print(json.dumps(result))
            return 0
        print(
            f"construct {result['construct_s']:.3f} s, {result['updates']} updates "
            f"{result['updates_s']:.3f} s, digest {result['digest'][0][:12]}"
        )
    if args.json:
        from adoc_cvx.io import atomic_write_json

        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        atomic_write_json(args.json, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
