"""Sweep speed: the same cells serially in one process and on a local Dask cluster.

    python benchmarks/sweep_speed.py --json results/sweep_speed.json

16 small cells (the ``small`` scenario, 4 methods x 4 seeds, ``--max-steps`` steps each,
no figures) run serially in this process (:func:`adoc_cvx.sweep.run_sweep` with
``serial=True``) and on a LocalCluster of ``--workers`` processes (one thread each), both
writing their sweep directories. The cluster is started and its workers have imported the
simulator before the clock starts (that time is reported separately, as is the end-to-end
time of ``run_sweep`` creating its own cluster). Reported, as medians over ``--repeats``:

* speed-up = serial time / distributed time (target >= 1.7 on 2 workers);
* scheduling overhead per cell = (workers x distributed time - the cells' own wall times in
  the workers) / cells: the worker-seconds per cell not spent running a cell (sending,
  scheduling, collecting, writing the table, idle workers at the end); target <= 0.3 s;
* the machine's ceiling: the same cells on a plain ``multiprocessing`` pool of as many
  processes (no Dask, no table): serial time / pool time. On a machine whose cores are
  shared (or busy with other work) each cell runs slower when the cores run in parallel,
  and no scheduler beats this ceiling; ``distributed / pool`` is what Dask itself costs.

Both runs give equal metrics cell by cell (checked).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from adoc_cvx.io import atomic_write
from adoc_cvx.sweep import BLAS_ENV, TIMING_COLUMNS, run_sweep


def _sweep(max_steps: int, seeds: int) -> dict:
    return {
        "scenarios": ["small"],
        "methods": ["adoc", "pdf-apf", "sapf", "spp"],
        "seeds": list(range(seeds)),
        "set": {"time.max_steps": [max_steps], "output.figures": [False]},
    }


def _comparable(table):
    return table.drop(columns=list(TIMING_COLUMNS)).sort_values("cell_id").reset_index(drop=True)


def _import_simulator() -> None:
    import adoc_cvx.api  # noqa: F401


def _settle(seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


def _pool_cell(args: tuple) -> float:
    from adoc_cvx.sweep import run_cell

    config, keys, run_dir = args
    return run_cell(config, keys, run_dir)["wall_time_s"]


def _pool_time(sweep: dict, workers: int, root: Path) -> float:
    """The cells on a plain process pool (spawned, simulator imported before the clock)."""
    import multiprocessing

    from adoc_cvx.sweep import expand_cells, load_sweep

    cells = expand_cells(load_sweep(sweep))
    jobs = [(c.config, c.keys(), str(root / "pool" / c.cell_id)) for c in cells]
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(workers, initializer=_import_simulator) as pool:
        pool.map(_settle, [0.5] * (2 * workers), chunksize=1)
        t0 = time.perf_counter()
        list(pool.imap_unordered(_pool_cell, jobs, chunksize=1))
        return time.perf_counter() - t0


def _one_repeat(sweep: dict, address: str, workers: int, root: Path, k: int) -> dict:
    import pandas as pd

    t0 = time.perf_counter()
    serial = run_sweep(sweep, root / f"serial{k}", serial=True)
    t_serial = time.perf_counter() - t0
    t0 = time.perf_counter()
    dist = run_sweep(sweep, root / f"dist{k}", scheduler=address)
    t_dist = time.perf_counter() - t0
    pd.testing.assert_frame_equal(_comparable(serial.table), _comparable(dist.table))
    t_pool = _pool_time(sweep, workers, root / f"pool{k}")
    n = len(dist.table)
    busy = float(dist.table["wall_time_s"].sum())
    return {
        "serial_s": t_serial,
        "distributed_s": t_dist,
        "pool_s": t_pool,
        "speedup": t_serial / t_dist,
        "ceiling_speedup": t_serial / t_pool,
        "distributed_over_pool": t_dist / t_pool,
        "serial_cell_s_sum": float(serial.table["wall_time_s"].sum()),
        "distributed_cell_s_sum": busy,
        "overhead_per_cell_s": (workers * t_dist - busy) / n,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--max-steps", type=int, default=150)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--json", metavar="PATH")
    args = parser.parse_args(argv)
    from distributed import Client, LocalCluster

    import adoc_cvx.api  # noqa: F401  (the serial side imports the simulator up front too)

    sweep = _sweep(args.max_steps, args.seeds)
    runs = []
    with tempfile.TemporaryDirectory(prefix="sweep-speed-") as tmp:
        root = Path(tmp)
        t0 = time.perf_counter()
        end_to_end = run_sweep(sweep, root / "e2e", workers=args.workers)
        t_e2e = time.perf_counter() - t0
        t0 = time.perf_counter()
        with (
            LocalCluster(
                n_workers=args.workers,
                threads_per_worker=1,
                host="127.0.0.1",
                dashboard_address=None,
                scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                silence_logs=logging.ERROR,
                env=BLAS_ENV,
            ) as cluster,
            Client(cluster) as client,
        ):
            client.run(lambda: __import__("adoc_cvx.api"))
            t_start = time.perf_counter() - t0
            for k in range(args.repeats):  # a few whole sweeps
                runs.append(_one_repeat(sweep, cluster.scheduler_address, args.workers, root, k))
    med = {key: float(np.median([r[key] for r in runs])) for key in runs[0]}
    n = end_to_end.n_cells
    print(
        f"{n} cells ({args.max_steps} steps each), {args.workers} workers, os.cpu_count()="
        f"{os.cpu_count()}, median of {args.repeats}"
    )
    print(
        f"  serial in one process     {med['serial_s']:6.2f} s "
        f"(cells {med['serial_cell_s_sum']:.2f} s)"
    )
    print(
        f"  on {args.workers} workers (ready)      {med['distributed_s']:6.2f} s "
        f"(cells {med['distributed_cell_s_sum']:.2f} s)"
    )
    print(f"  speed-up                  {med['speedup']:6.2f} x   (target >= 1.7)")
    print(
        f"  machine ceiling (pool)    {med['ceiling_speedup']:6.2f} x   "
        f"(Dask / pool time {med['distributed_over_pool']:.2f})"
    )
    print(f"  overhead per cell         {med['overhead_per_cell_s']:6.3f} s (target <= 0.3)")
    print(f"  cluster start + imports   {t_start:6.2f} s")
    print(f"  end to end (own cluster)  {t_e2e:6.2f} s")
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        out = {
            "sweep": sweep,
            "workers": args.workers,
            "cells": n,
            "repeats": runs,
            "medians": med,
            "cluster_start_s": t_start,
            "end_to_end_s": t_e2e,
        }
        with atomic_write(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
