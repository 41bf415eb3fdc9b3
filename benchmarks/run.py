"""End-to-end benchmark: the paper scenario with ADOC, and per-step cost against N.

    python benchmarks/run.py --quick --json results/bench_run.json

Full mode: the paper scenario at N = 500 (target: success, zero true-obstacle collisions,
T <= 800, <= 60 s wall), N = 10,000 (<= 10 min), and the per-step time at N = 100,000
(a limited number of steps). ``--quick`` runs N = 500 for at most 300 steps and a per-step
scaling probe at N = 500 / 2,000 / 8,000.

Parts of ``adoc-cvx run`` (issue 13: <= 10 s wall on 2 cores), each written to ``--json``:

    python benchmarks/run.py --cli . /tmp/base-src --repeat 3 --json docs/benchmarks/run_cli.json
    python benchmarks/run.py --against b14bcb6 --repeat 3 --json docs/benchmarks/run_against.json
    python benchmarks/run.py --oracle --json docs/benchmarks/run_oracle.json
    python benchmarks/run.py --figures --json docs/benchmarks/run_figures.json

``--cli SRC ...`` times ``python -m adoc_cvx.cli run <scenario>`` (with and without figures)
with each source tree first on ``PYTHONPATH``, interleaved round by round so that the trees
share the machine's load; wall and CPU (user + system of the child) medians, and whether the
metrics T, D, E and arrived agree across the trees. ``--against REV ...`` runs the scenario
in-process (figures off) with this tree and with the package's files at each git revision,
interleaved, and times the whole run and the controller's ``step`` (how issue 13 measured
"17 ms per step, 11.7 s of a 20 s paper run"), with paired ratios. ``--oracle`` times the
oracle's geodesic table direct (a Dijkstra per distinct cell) and through a separator, on
several scenarios.
``--figures`` times saving each figure of a paper run with constrained layout and with the
fixed margins the figures use.

Delay pricing at scale (``control.delay_levels``, ``control.delay_trigger``, decisions "the
transport law's fields price the delays its robots meet" and "delay pricing starts when the
swarm queues"), written to ``docs/benchmarks/delay_pricing.json``::

    python benchmarks/run.py --queues paper narrow serpentine goals clutter --robots 10000 \
        --json docs/benchmarks/delay_pricing.json

runs each scenario, sized to ``--robots`` (``--robot-radius``), for each ``--seeds``, with
delay pricing off (``delay_levels`` 0), on from the first step (``delay_trigger`` 0) and as
configured (the trigger), two runs at a time in worker processes, and gives per run T,
D/oracle, T/oracle, the share of robots the safety layer slowed, the step pricing started at,
the largest 100-step mean of the held-back share (``metrics.json``'s
``held_back_peak_share``, which the trigger is compared with) and the transport law's time
per step.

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
import compileall
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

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


def _queue_run(job: tuple) -> dict:
    """One delay-pricing run (``--queues``): (scenario, robots, seed, mode, solver, rule,
    max_steps), mode one of :data:`QUEUE_MODES`."""
    from dataclasses import replace

    scenario, robots, seed, mode, solver, rule, max_steps = job
    cfg = with_overrides(_sized(load_config(scenario), robots, solver, rule), seed=seed)
    if mode == "off":
        cfg = replace(cfg, control=replace(cfg.control, delay_levels=0.0))
    elif mode == "from the first step":
        cfg = replace(cfg, control=replace(cfg.control, delay_trigger=0.0))
    if max_steps:
        cfg = _with_max_steps(cfg, max_steps)
    t0 = time.perf_counter()
    result = run(cfg)
    m = result.metrics
    keys = (
        "status",
        "steps",
        "mean_distance_km",
        "distance_ratio",
        "time_ratio",
        "robots_slowed_fraction",
        "arrived_fraction_99",
        "swept_collisions",
        "separation_violations",
    )
    return {
        "scenario": scenario,
        "robots": robots,
        "seed": seed,
        "mode": mode,
        "delay_levels": cfg.control.delay_levels,
        "delay_trigger": cfg.control.delay_trigger,
        "pricing_from_step": m["delay_pricing_from_step"],
        "held_back_peak_share": m["held_back_peak_share"],
        **{k: m.get(k) for k in keys},
        "control_ms_per_step": 1e3 * m["timings_s"]["control_s"] / max(m["steps"], 1),
        "wall_s": time.perf_counter() - t0,
    }


#: the delay-pricing settings ``--queues`` compares: off, from the first step, as configured
QUEUE_MODES = ("off", "from the first step", "triggered")


def queue_runs(
    scenarios: list[str],
    robots: int,
    seeds: list[int],
    *,
    solver: str = "CLARABEL",
    rule: str = "density",
    max_steps: int | None = None,
    workers: int = 2,
) -> list[dict]:
    """Each scenario x seed x :data:`QUEUE_MODES` (``--queues``), in ``workers`` processes;
    the rows in that order."""
    from concurrent.futures import ProcessPoolExecutor

    jobs = [
        (s, robots, seed, mode, solver, rule, max_steps)
        for s in scenarios
        for seed in seeds
        for mode in QUEUE_MODES
    ]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        rows = list(pool.map(_queue_run, jobs))
    for r in rows:
        print(
            f"{r['scenario']} N={r['robots']} seed {r['seed']} {r['mode']} "
            f"(from step {r['pricing_from_step']}): "
            f"{r['status']} T={r['steps']} T/or={r['time_ratio'] or float('nan'):.2f} "
            f"D/or={r['distance_ratio'] or float('nan'):.2f} "
            f"slowed={r['robots_slowed_fraction']:.2f} peak held={r['held_back_peak_share']} "
            f"control {r['control_ms_per_step']:.1f} ms"
        )
    return rows


def _with_max_steps(cfg, steps: int):
    from dataclasses import replace

    return replace(cfg, time=replace(cfg.time, max_steps=steps))


_ORACLE_SCENARIOS = ("paper", "narrow", "prior-closed", "clutter", "serpentine", "crossing")


def _cli_once(src: str, scenario: str, figures: bool) -> dict:
    """One ``adoc-cvx run`` in a child process with ``src`` first on PYTHONPATH."""
    env = {**os.environ, "PYTHONPATH": os.path.abspath(src)}
    with tempfile.TemporaryDirectory(prefix="bench-cli-") as tmp:
        cmd = [sys.executable, "-m", "adoc_cvx.cli", "run", scenario, "--out", tmp, "-q"]
        if not figures:
            cmd += ["--set", "output.figures=false"]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(cmd, env=env, check=True, capture_output=True, cwd=tmp)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        metrics = json.loads((Path(tmp) / "metrics.json").read_text())
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    keys = ("steps", "mean_distance_km", "mean_energy_j_per_kg", "arrived_fraction")
    return {"wall_s": wall, "cpu_s": cpu, "metrics": {k: metrics[k] for k in keys}}


_PROBE = (
    "import time\nt = time.perf_counter()\ns = 0\n"
    "for i in range(10**7):\n    s += i\nprint(time.perf_counter() - t)"
)


def machine_probe() -> float:
    """Seconds of a fixed CPU-bound workload (10^7 additions in a Python loop) in a child
    process: how fast the machine runs Python right now (shared machines drift by 2x)."""
    run = subprocess.run([sys.executable, "-c", _PROBE], check=True, capture_output=True)
    return float(run.stdout.decode().strip())


def cli_timings(sources: list[str], scenario: str, repeat: int) -> dict:
    """Median wall and CPU of ``adoc-cvx run`` per source tree, with and without figures;
    each round also times :func:`machine_probe`, and each tree's wall is divided by the
    first tree's of the same round (the paired ratio, robust to the machine's drift). The
    trees are byte-compiled first (``__pycache__``, as an installed package is), and the
    order of the trees is reversed every other round."""
    out: dict = {"scenario": scenario, "repeat": repeat, "sources": {}, "probe_s": []}
    runs: dict = {(src, fig): [] for src in sources for fig in (True, False)}
    for src in sources:  # as an installed package is: no run compiles the sources
        compileall.compile_dir(os.path.join(src, "adoc_cvx"), quiet=1)
    for k in range(repeat):  # interleaved, in turns reversed: every tree sees the same load
        out["probe_s"].append(machine_probe())
        for src in sources if k % 2 == 0 else sources[::-1]:
            for fig in (True, False):
                runs[(src, fig)].append(_cli_once(src, scenario, fig))
    for src in sources:
        entry = {}
        for fig in (True, False):
            got = runs[(src, fig)]
            part = {
                "wall_s": float(np.median([g["wall_s"] for g in got])),
                "cpu_s": float(np.median([g["cpu_s"] for g in got])),
                "walls_s": [g["wall_s"] for g in got],
                "cpus_s": [g["cpu_s"] for g in got],
                "metrics": got[0]["metrics"],
            }
            first = runs[(sources[0], fig)]
            part["paired_ratio"] = float(
                np.median([g["wall_s"] / f["wall_s"] for g, f in zip(got, first, strict=True)])
            )
            entry["figures" if fig else "no_figures"] = part
            print(
                f"{src} figures={fig}: wall {part['wall_s']:.1f} s cpu {part['cpu_s']:.1f} s "
                f"(x{part['paired_ratio']:.3f} of {sources[0]}, paired) {part['metrics']}"
            )
        out["sources"][src] = entry
    all_metrics = [g["metrics"] for got in runs.values() for g in got]
    out["metrics_identical"] = all(m == all_metrics[0] for m in all_metrics)
    print(f"metrics identical across trees and repeats: {out['metrics_identical']}")
    print(f"machine probe (10^7 Python additions): {np.round(out['probe_s'], 2).tolist()} s")
    return out


#: One run of a scenario in this process, figures off, with the time spent in the controller's
#: ``step`` (issue 13's "17 ms per step, 11.7 s of a 20 s paper run" measured this way):
#: ``python -c _INPROCESS SCENARIO [MAX_STEPS]`` prints one JSON line. It uses only the API
#: that every release since the issue has (``load_config``, ``config_to_dict``,
#: ``run_config`` and the controller classes), so old trees run it too.
_INPROCESS = """
import json, sys, time
import adoc_cvx.control as control
from adoc_cvx.api import run_config
from adoc_cvx.config import config_to_dict, load_config
try:  # older trees import POT with the package, newer ones on the first exact transport:
    import ot  # imported here, outside the timed run, in every tree
except ImportError:
    pass
spent = {"control_s": 0.0, "control_steps": 0}
def timed(cls):
    original = cls.step
    def step(self, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return original(self, *args, **kwargs)
        finally:
            spent["control_s"] += time.perf_counter() - t0
            spent["control_steps"] += 1
    cls.step = step
for name in ("TransportController", "APFController"):
    if hasattr(control, name):
        timed(getattr(control, name))
data = config_to_dict(load_config(sys.argv[1]))
data["output"]["figures"] = False
if len(sys.argv) > 2:
    data["time"]["max_steps"] = int(sys.argv[2])
config = load_config(data)
t0 = time.perf_counter()
result = run_config(config)
wall = time.perf_counter() - t0
m = result.sim.metrics
keys = ("steps", "mean_distance_km", "arrived_fraction")
print(json.dumps({"wall_s": wall, **spent, "metrics": {k: m[k] for k in keys}}))
"""


def _inprocess_once(src: str, scenario: str, max_steps: int | None) -> dict:
    env = {**os.environ, "PYTHONPATH": os.path.abspath(src)}
    cmd = [sys.executable, "-c", _INPROCESS, scenario]
    if max_steps is not None:
        cmd.append(str(max_steps))
    with tempfile.TemporaryDirectory(prefix="bench-run-") as tmp:
        done = subprocess.run(cmd, env=env, check=True, capture_output=True, cwd=tmp)
    return json.loads(done.stdout.decode().strip().splitlines()[-1])


def _tree_at(rev: str, into: str) -> str:
    """The package's files at git revision ``rev`` (``git archive``), unpacked in ``into``."""
    root = Path(__file__).resolve().parents[1]
    out = os.path.join(into, rev)
    os.makedirs(out)
    done = subprocess.run(["git", "-C", str(root), "archive", rev, "adoc_cvx"], capture_output=True)
    if done.returncode != 0:
        raise ValueError(f"--against: no package at git revision {rev!r}: {done.stderr.decode()}")
    subprocess.run(["tar", "-x", "-C", out], input=done.stdout, check=True)
    return out


def inprocess_timings(
    revisions: list[str], scenario: str, repeat: int, *, max_steps: int | None = None
) -> dict:
    """Paired in-process runs of this tree and of each git revision in ``revisions``: per
    tree the median wall of the run and of the controller's step per step, and their
    ratios to this tree's in the same round (interleaved, the order reversed every other
    round, each round with :func:`machine_probe`; the trees byte-compiled first)."""
    root = str(Path(__file__).resolve().parents[1])
    with tempfile.TemporaryDirectory(prefix="bench-trees-") as tmp:
        trees = {"this tree": root, **{rev: _tree_at(rev, tmp) for rev in revisions}}
        for src in trees.values():
            compileall.compile_dir(os.path.join(src, "adoc_cvx"), quiet=1)
        runs: dict = {name: [] for name in trees}
        probes = []
        for k in range(repeat):
            probes.append(machine_probe())
            for name in list(trees) if k % 2 == 0 else list(trees)[::-1]:
                runs[name].append(_inprocess_once(trees[name], scenario, max_steps))

    def per_step(got: list[dict]) -> list[float]:
        return [g["control_s"] / max(g["control_steps"], 1) for g in got]

    def paired(values: list[float], base: list[float]) -> float:
        return float(np.median([v / b for v, b in zip(values, base, strict=True)]))

    first = runs["this tree"]
    base_walls, base_steps = [f["wall_s"] for f in first], per_step(first)
    out: dict = {"scenario": scenario, "repeat": repeat, "probe_s": probes, "trees": {}}
    for name, got in runs.items():
        walls, steps = [g["wall_s"] for g in got], per_step(got)
        entry = {
            "wall_s": float(np.median(walls)),
            "walls_s": walls,
            "control_ms_per_step": 1e3 * float(np.median(steps)),
            "control_ms_per_step_runs": [1e3 * v for v in steps],
            "control_s": float(np.median([g["control_s"] for g in got])),
            "metrics": got[0]["metrics"],
            "wall_ratio_to_this_tree": paired(walls, base_walls),
            "control_per_step_ratio_to_this_tree": paired(steps, base_steps),
        }
        out["trees"][name] = entry
        print(
            f"{name}: run {entry['wall_s']:.1f} s (x{entry['wall_ratio_to_this_tree']:.2f} "
            f"of this tree, paired), controller {entry['control_ms_per_step']:.2f} ms a step "
            f"(x{entry['control_per_step_ratio_to_this_tree']:.2f}), {entry['metrics']}"
        )
    print(f"machine probe (10^7 Python additions): {np.round(probes, 2).tolist()} s")
    return out


def oracle_timings(scenarios=_ORACLE_SCENARIOS) -> dict:
    """CPU s of the oracle's geodesic table, direct and through a separator (seed 0)."""
    from adoc_cvx.planning import grid_graph
    from adoc_cvx.sim import oracle, sample_free_positions
    from adoc_cvx.world import ChangingWorld

    out = {}
    for name in scenarios:
        cfg = load_config(name)
        world = ChangingWorld(
            cfg.obstacles.truth, cfg.obstacles.events, cfg.region, cfg.mapping.resolution
        )
        rng = np.random.default_rng(0)
        starts = sample_free_positions(cfg.initial, cfg.robots.count, world.grid, rng)
        goals = sample_free_positions(cfg.goal, cfg.robots.count, world.grid, rng)
        blocked, res = oracle._oracle_grid(world.grid, oracle.ORACLE_RESOLUTION_KM)
        graph = grid_graph(blocked, res)
        rows = oracle._free_cells(starts, blocked, res, world.grid.origin)
        cols = oracle._free_cells(goals, blocked, res, world.grid.origin)
        sep = oracle._separator(blocked, np.unique(rows), np.unique(cols))
        t0 = time.process_time()
        direct = oracle._geodesics(graph, rows, cols, blocked, separate=False)
        t1 = time.process_time()
        through = oracle._geodesics(graph, rows, cols, blocked)
        t2 = time.process_time()
        ok = np.isfinite(direct)
        out[name] = {
            "direct_dijkstras": int(min(np.unique(rows).size, np.unique(cols).size)),
            "separator_cells": int(sep.size) if sep.size < blocked.size else None,
            "direct_cpu_s": t1 - t0,
            "separator_cpu_s": t2 - t1,
            "max_abs_difference_km": float(np.abs(through[ok] - direct[ok]).max()),
        }
        print(name, out[name])
    return out


def figure_timings(repeat: int = 3) -> dict:
    """CPU s of saving each figure of a paper run: constrained layout against fixed margins."""
    import io

    from adoc_cvx.api import run as run_api

    cfg = with_overrides(load_config("paper"), robots=500)
    result = run_api(cfg)
    makers = ("plot_scenario", "plot_snapshots", "plot_trajectories", "plot_time_series")
    makers += ("plot_distances",)
    getattr(result, makers[-1])().savefig(io.BytesIO(), format="png")  # warm the fonts
    out = {}
    for name in makers:
        times: dict = {"constrained": [], "fixed": []}
        for _ in range(repeat):
            for how in times:
                fig = getattr(result, name)()
                if how == "constrained":
                    fig.set_layout_engine("constrained")
                t0 = time.process_time()
                fig.savefig(io.BytesIO(), format="png", dpi=150)
                times[how].append(time.process_time() - t0)
        out[name] = {f"{k}_cpu_s": float(np.median(v)) for k, v in times.items()}
        print(name, out[name])
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json", metavar="PATH")
    parser.add_argument("--solver", default="CLARABEL")
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--robot-radius", choices=("density", "paper"), default="density")
    parser.add_argument("--cli", nargs="+", metavar="SRC", help="time adoc-cvx run per tree")
    parser.add_argument(
        "--against",
        nargs="+",
        metavar="REV",
        help="in-process runs of this tree and of these git revisions, paired",
    )
    parser.add_argument("--max-steps", type=int, help="with --against, --queues: stop there")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--oracle", action="store_true")
    parser.add_argument("--figures", action="store_true")
    parser.add_argument("--queues", nargs="+", metavar="SCENARIO", help="delay pricing at scale")
    parser.add_argument("--robots", type=int, default=10_000, help="with --queues")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="with --queues")
    args = parser.parse_args(argv)
    parts = {}
    if args.cli:
        parts["cli"] = cli_timings(args.cli, args.scenario, args.repeat)
    if args.against:
        parts["against"] = inprocess_timings(
            args.against, args.scenario, args.repeat, max_steps=args.max_steps
        )
    if args.oracle:
        parts["oracle"] = oracle_timings()
    if args.figures:
        parts["figures"] = figure_timings(args.repeat)
    if args.queues:
        parts["queues"] = queue_runs(
            args.queues,
            args.robots,
            args.seeds,
            solver=args.solver,
            rule=args.robot_radius,
            max_steps=args.max_steps,
        )
    if parts:
        if args.json:
            atomic_write_json(args.json, parts, default=float)
        return 0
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
