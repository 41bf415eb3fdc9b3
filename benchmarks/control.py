"""Per-step time of the APF controller and of the transport law versus the number of robots.

The paper's region (20 x 16 km) with a 400 x 320 obstacle map (0.05 km cells, a few
rectangular obstacles) and a three-component goal PDF as the target. Robots are spread
uniformly over the free space, so the number of robot pairs closer than the repulsion
radius grows like N^2 / area (about 10 neighbours each at N = 100,000); it is printed. Each
configuration is timed over several consecutive steps in one process; medians are printed
(and written as JSON with ``--json``).

The transport law (``control.law: transport``) is timed on a moving planned PDF of 30
components (the means drift by D = 0.05 km per step, as a planned segment's do), so its
caches of geodesic fields are exercised as in a run; its ``rho_robot`` (separation
steering) is scaled with N as in the ``crowd`` scenarios, 0.1 sqrt(500 / N) km.

Usage::

    python benchmarks/control.py [--quick] [--law apf|transport|both] [--reference REV]
        [--no-paper] [--json PATH]

``--reference REV`` also times the transport law (its module, its distance fields and its
projection) as it was at git revision REV on the same inputs, step by step in the same
process (and checks that both give the same positions). The transport law is also timed on
a real run: the inputs of every step of ``paper`` (seed 0) are recorded and replayed
(``--no-paper`` skips it).
"""

from __future__ import annotations

import argparse
import inspect
import platform
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from adoc_cvx.control import APFController, APFParams, TransportController
from adoc_cvx.io import atomic_write_json
from adoc_cvx.ot import GMM
from adoc_cvx.scenarios import crowd_rho_robot
from adoc_cvx.world import OccupancyGrid


def paper_like_map(resolution: float = 0.05) -> OccupancyGrid:
    """A 400 x 320 map of the 20 x 16 km region with rectangular obstacles."""
    ny, nx = round(16 / resolution), round(20 / resolution)
    occupied = np.zeros((ny, nx), dtype=bool)
    for x0, x1, y0, y1 in [(6, 8, 2, 9), (11, 13, 7, 14), (15, 17, 1, 6), (3, 5, 11, 13)]:
        occupied[
            round(y0 / resolution) : round(y1 / resolution),
            round(x0 / resolution) : round(x1 / resolution),
        ] = True
    return OccupancyGrid(occupied, resolution)


def goal_pdf() -> GMM:
    cov = np.array([[[0.8, 0.2], [0.2, 0.6]], 0.7 * np.eye(2), 0.5 * np.eye(2)])
    return GMM([0.4, 0.35, 0.25], [[17, 12], [14, 3], [9, 13]], cov)


def time_steps(n_robots: int, n_steps: int, seed: int = 0) -> dict:
    grid = paper_like_map()
    rng = np.random.default_rng(seed)
    positions = rng.uniform((0, 0), (20, 16), size=(2 * n_robots, 2))
    positions = positions[~grid.is_occupied(positions)][:n_robots]
    target = goal_pdf()
    pairs = cKDTree(positions).query_pairs(0.1, output_type="ndarray").shape[0]
    controller = APFController(APFParams(), region_grid=grid)
    controller.step(positions, grid, target_pdf=target)  # warm-up (target sampled on grid)
    times, moving, backtracks = [], [], []
    for _ in range(n_steps):
        t0 = time.perf_counter()
        out = controller.step(positions, grid, target_pdf=target)
        times.append(time.perf_counter() - t0)
        moving.append(float(out.moving.mean()))
        backtracks.append(out.n_backtracks)
        positions = out.new_positions
    return {
        "n_robots": int(positions.shape[0]),
        "steps": n_steps,
        "median_step_s": float(np.median(times)),
        "min_step_s": float(np.min(times)),
        "median_moving_fraction": float(np.median(moving)),
        "median_backtracks": float(np.median(backtracks)),
        "pairs_within_rho_robot": int(pairs),
    }


def moving_plan(step: int) -> GMM:
    """A planned PDF of 30 components on a 6 x 5 grid, drifting east by 0.05 km per step."""
    xs, ys = np.meshgrid(np.linspace(2, 12, 6), np.linspace(2, 14, 5))
    means = np.column_stack([xs.ravel() + 0.05 * step, ys.ravel()])
    weights = np.linspace(1.0, 2.0, means.shape[0])
    return GMM(weights / weights.sum(), means, np.repeat(0.5 * np.eye(2)[None], 30, 0))


#: the modules of the transport law loaded at ``--reference REV`` (in import order), so a
#: reference whose law used another API of its fields or projection still runs
REFERENCE_MODULES = (
    "adoc_cvx/control/geodesic_fields.py",
    "adoc_cvx/control/projection.py",
    "adoc_cvx/control/transport_law.py",
)


def reference_law(rev: str):
    """``TransportController`` as the law's modules (:data:`REFERENCE_MODULES`) were at git
    revision ``rev``, loaded from ``git show``: while each is executed, the ones loaded
    before it stand in for the current package's in ``sys.modules``; everything else
    resolves against the current package."""
    root = Path(__file__).resolve().parents[1]
    loaded: dict[str, types.ModuleType] = {}
    saved = {name: sys.modules.get(name) for name in _module_names()}
    try:
        for path in REFERENCE_MODULES:
            shown = subprocess.run(
                ["git", "-C", str(root), "show", f"{rev}:{path}"], capture_output=True, text=True
            )
            if shown.returncode != 0:  # not in that revision: the current module stands
                continue
            name = path[: -len(".py")].replace("/", ".")
            module = types.ModuleType(name)
            module.__file__ = f"{rev}:{path}"
            sys.modules[name] = module  # dataclasses look their module up
            exec(compile(shown.stdout, module.__file__, "exec"), module.__dict__)  # noqa: S102
            loaded[name] = module
    finally:
        for name, module in saved.items():
            if module is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = module
    return loaded["adoc_cvx.control.transport_law"].TransportController


def _module_names() -> list[str]:
    return [path[: -len(".py")].replace("/", ".") for path in REFERENCE_MODULES]


def time_transport_steps(
    n_robots: int, n_steps: int, seed: int = 0, reference: str | None = None
) -> dict:
    """The transport law on ``moving_plan`` (and, with ``reference``, the law at that git
    revision on the same inputs, step by step in the same process, alternating which runs
    first); ``rho_robot`` scaled with N as in the ``crowd`` scenarios."""
    grid = paper_like_map()
    rng = np.random.default_rng(seed)
    positions = rng.uniform((0, 0), (20, 16), size=(2 * n_robots, 2))
    positions = positions[~grid.is_occupied(positions)][:n_robots]
    params = APFParams(rho_robot=crowd_rho_robot(n_robots))
    laws = {"new": TransportController(params)}
    if reference is not None:
        laws["reference"] = reference_law(reference)(params)
    for law in laws.values():  # warm-up (first fields)
        law.step(positions, grid, target_pdf=moving_plan(0))
    times: dict[str, list[float]] = {name: [] for name in laws}
    switches, identical = [], True
    for k in range(1, n_steps + 1):
        target = moving_plan(k)
        outs = {}
        for name in list(laws)[:: 1 if k % 2 else -1]:
            t0 = time.perf_counter()
            outs[name] = laws[name].step(positions, grid, target_pdf=target)
            times[name].append(time.perf_counter() - t0)
        switches.append(laws["new"].n_switches)
        if "reference" in outs:
            identical &= bool(
                np.array_equal(outs["new"].new_positions, outs["reference"].new_positions)
            )
        positions = outs["new"].new_positions
    row = {
        "law": "transport",
        "n_robots": int(positions.shape[0]),
        "steps": n_steps,
        "rho_robot": params.rho_robot,
        "median_step_s": float(np.median(times["new"])),
        "min_step_s": float(np.min(times["new"])),
        "median_switches": float(np.median(switches)),
        "dijkstra_runs": laws["new"]._fields.n_dijkstra,
    }
    if reference is not None:
        row["reference"] = reference
        row["reference_median_step_s"] = float(np.median(times["reference"]))
        row["same_positions_as_reference"] = identical
    return row


def time_paper_run(reference: str | None = None) -> dict:
    """The transport law's per-step time on the inputs of a real run: ``paper`` (seed 0,
    N = 500) is simulated once, recording what the controller is given at every step, and
    the steps are replayed through the law (and the reference) in this process."""
    from adoc_cvx.api import run_config
    from adoc_cvx.config import config_to_dict, load_config

    recorded = []
    original = TransportController.step

    def recording(self, positions, obstacle_map, **kw):
        recorded.append((np.array(positions), obstacle_map, kw))
        return original(self, positions, obstacle_map, **kw)

    data = config_to_dict(load_config("paper"))
    data["output"]["figures"] = False
    TransportController.step = recording
    try:
        t0 = time.perf_counter()
        run_config(load_config(data))
        wall = time.perf_counter() - t0
    finally:
        TransportController.step = original
    cfg = load_config(data)
    params = APFParams(speed=cfg.robots.speed, dt=cfg.time.dt, rho_robot=cfg.control.rho_robot)
    laws = {"new": TransportController(params)}
    if reference is not None:
        laws["reference"] = reference_law(reference)(params)
    times: dict[str, list[float]] = {name: [] for name in laws}
    # a reference older than the scouts' flags takes the same step without them
    accepts = {
        name: set(inspect.signature(type(law).step).parameters) for name, law in laws.items()
    }
    identical = True
    for k, (positions, obstacle_map, kw) in enumerate(recorded):
        outs = {}
        for name in list(laws)[:: 1 if k % 2 else -1]:
            args = {key: value for key, value in kw.items() if key in accepts[name]}
            t0 = time.perf_counter()
            outs[name] = laws[name].step(positions, obstacle_map, **args)
            times[name].append(time.perf_counter() - t0)
        if "reference" in outs:
            identical &= bool(
                np.array_equal(outs["new"].new_positions, outs["reference"].new_positions)
            )
    row = {
        "scenario": "paper",
        "n_robots": int(recorded[0][0].shape[0]),
        "steps": len(recorded),
        "run_wall_s": wall,
        "median_step_s": float(np.median(times["new"])),
        "mean_step_s": float(np.mean(times["new"])),
        "dijkstra_runs": laws["new"]._fields.n_dijkstra,
    }
    if reference is not None:
        row["reference"] = reference
        row["reference_median_step_s"] = float(np.median(times["reference"]))
        row["reference_mean_step_s"] = float(np.mean(times["reference"]))
        row["same_positions_as_reference"] = identical
    return row


def print_transport(rows: list[dict]) -> None:
    print(f"{'N':>8} {'median step (s)':>16} {'per robot (us)':>15} {'reference (s)':>14}")
    for row in rows:
        ref = row.get("reference_median_step_s", float("nan"))
        print(
            f"{row['n_robots']:>8} {row['median_step_s']:>16.4f} "
            f"{1e6 * row['median_step_s'] / row['n_robots']:>15.2f} {ref:>14.4f}"
            + ("" if "reference" not in row else f"  same: {row['same_positions_as_reference']}")
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer robots and steps")
    parser.add_argument("--json", metavar="PATH", help="write the results as JSON")
    parser.add_argument("--law", choices=["apf", "transport", "both"], default="both")
    parser.add_argument(
        "--reference",
        metavar="REV",
        help="also time the transport law at this git revision, side by side",
    )
    parser.add_argument(
        "--no-paper", action="store_true", help="skip the replay of the paper run's steps"
    )
    args = parser.parse_args()
    sizes = [500, 10_000, 100_000]
    n_steps = 3 if args.quick else 10
    if args.quick:
        sizes = [500, 10_000]
    transport, paper = [], None
    if args.law in ("transport", "both"):
        transport = [time_transport_steps(n, n_steps, reference=args.reference) for n in sizes]
        print_transport(transport)
        if not args.no_paper:
            paper = time_paper_run(args.reference)
            print("paper run, replayed:", paper)
    if args.law == "transport":
        if args.json:
            atomic_write_json(
                args.json,
                {"machine": platform.platform(), "transport": transport, "paper_run": paper},
            )
        return
    rows = [time_steps(n, n_steps) for n in sizes]
    base = rows[0]
    print(
        f"{'N':>8} {'pairs':>8} {'median step (s)':>16} {'per robot (us)':>15} "
        f"{'us/(robot+pair)':>15} {'moving':>7} {'backtracks':>10}"
    )
    for row in rows:
        per_robot = 1e6 * row["median_step_s"] / row["n_robots"]
        per_item = 1e6 * row["median_step_s"] / (row["n_robots"] + row["pairs_within_rho_robot"])
        print(
            f"{row['n_robots']:>8} {row['pairs_within_rho_robot']:>8} "
            f"{row['median_step_s']:>16.4f} {per_robot:>15.2f} {per_item:>15.2f} "
            f"{row['median_moving_fraction']:>7.2f} {row['median_backtracks']:>10.1f}"
        )
    if len(rows) > 1:
        last = rows[-1]
        ratio = (last["median_step_s"] - base["median_step_s"]) / (
            last["n_robots"] - base["n_robots"]
        )
        print(f"marginal cost {1e6 * ratio:.2f} us per robot per step")
    if args.json:
        atomic_write_json(
            args.json,
            {
                "machine": platform.platform(),
                "results": rows,
                "transport": transport,
                "paper_run": paper,
            },
        )


if __name__ == "__main__":
    main()
