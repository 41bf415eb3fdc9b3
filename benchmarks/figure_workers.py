"""What the figures add to ``adoc-cvx run`` after the simulation, drawn in the calling process
or by :class:`adoc_cvx.viz.FigureWorkers` (docs/decisions.md, "figures drawn in forked worker
processes").

    python benchmarks/figure_workers.py --scenario paper --repeat 5 --json results/fw.json

The scenario is run once and its result pickled. Then, each round in fresh child processes
(so that matplotlib is imported in every one, as in a CLI run) and alternating the order:
``here`` times ``RunResult.save(out)`` (data files, then the figures drawn in the process);
``workers`` forks the workers, waits ``--sim-s`` seconds (the simulation during which they
import matplotlib) and times ``RunResult.save(out, workers=...)``. Reported: the median wall
of the save and the child's CPU (user + system, its workers included), and whether every file
of the two directories is the same, byte for byte.
"""

from __future__ import annotations

import argparse
import os
import pickle
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from adoc_cvx.api import run
from adoc_cvx.config import load_config
from adoc_cvx.io import atomic_write_json

_CHILD = """
import pickle, sys, time
from adoc_cvx.viz import FigureWorkers
result = pickle.load(open(sys.argv[1], "rb"))
mode, out, sim_s = sys.argv[2], sys.argv[3], float(sys.argv[4])
workers = FigureWorkers(2 if mode == "workers" else 0)
time.sleep(sim_s)
t0 = time.perf_counter()
result.save(out, workers=workers)
print(time.perf_counter() - t0)
workers.close()
"""


def _child(pickled: str, mode: str, out: str, sim_s: float) -> tuple[float, float]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    done = subprocess.run(
        [sys.executable, "-c", _CHILD, pickled, mode, out, str(sim_s)],
        check=True,
        capture_output=True,
        text=True,
        env={**os.environ},
    )
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return float(done.stdout.strip().splitlines()[-1]), cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--sim-s", type=float, default=3.0)
    parser.add_argument("--json", metavar="PATH")
    args = parser.parse_args()
    result = run(load_config(args.scenario))
    times: dict[str, list[float]] = {"here": [], "workers": []}
    cpus: dict[str, list[float]] = {"here": [], "workers": []}
    identical = True
    with tempfile.TemporaryDirectory(prefix="bench-fw-") as tmp:
        pickled = str(Path(tmp) / "result.pkl")
        Path(pickled).write_bytes(pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))
        for k in range(args.repeat):
            order = ("here", "workers") if k % 2 == 0 else ("workers", "here")
            for mode in order:
                out = str(Path(tmp) / f"{mode}{k}")
                wall, cpu = _child(pickled, mode, out, args.sim_s)
                times[mode].append(wall)
                cpus[mode].append(cpu)
            a, b = Path(tmp) / f"here{k}", Path(tmp) / f"workers{k}"
            names = sorted(p.name for p in a.iterdir())
            identical &= names == sorted(p.name for p in b.iterdir())
            identical &= all((a / n).read_bytes() == (b / n).read_bytes() for n in names)
    report = {
        "scenario": args.scenario,
        "repeat": args.repeat,
        "sim_s": args.sim_s,
        "load_average_1min": os.getloadavg()[0],
        "files_identical": bool(identical),
    }
    for mode in times:
        report[mode] = {
            "save_wall_s": statistics.median(times[mode]),
            "save_walls_s": times[mode],
            "child_cpu_s": statistics.median(cpus[mode]),
        }
        print(
            f"{args.scenario} {mode}: save {report[mode]['save_wall_s']:.2f} s wall (median), "
            f"child CPU {report[mode]['child_cpu_s']:.2f} s"
        )
    print(f"files identical: {identical}")
    if args.json:
        atomic_write_json(args.json, report)


if __name__ == "__main__":
    t0 = time.perf_counter()
    main()
    print(f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
