"""Where a run's time goes: the simulation loop's parts, timed inside in-process runs.

    python benchmarks/parts.py --scenario paper --repeat 3 --json docs/benchmarks/run_parts.json

Each run is ``run_config`` of the scenario (figures off, no executor: the metric parts are
computed at the end, ``metrics``), with a wall-clock timer around each part below (the
functions are wrapped for the run and restored after it; a part's time includes the parts
nested in it, e.g. ``replans`` is inside ``planner`` and ``lp`` inside ``replans``). Per
part: the median over the runs of its total seconds, its calls, and its share of the run.
The runs are the same run (same positions, checked), so the spread is the machine's.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import importlib
import time
from collections.abc import Iterator

import numpy as np

from adoc_cvx.api import run_config
from adoc_cvx.config import config_to_dict, load_config
from adoc_cvx.io import atomic_write_json

#: (name, module, attribute path) of the timed parts, outermost first
PARTS = (
    ("set_up", "adoc_cvx.sim.loop", "_set_up"),
    ("target", "adoc_cvx.methods.adoc", "ADOCMethod.target"),
    ("planner", "adoc_cvx.planning.feedback", "SwarmFeedback.next_target"),
    ("replan_checks", "adoc_cvx.planning.adoc_planner", "ADOCPlanner.replan_due"),
    ("replans", "adoc_cvx.planning.adoc_planner", "ADOCPlanner._plan"),
    ("lp", "adoc_cvx.planning.adoc_planner", "ADOCPlanner._solve_lp"),
    ("edge_cost_updates", "adoc_cvx.planning.roadmap", "Roadmap.update_costs"),
    ("scouts", "adoc_cvx.planning.scouting", "ScoutPlan.augment"),
    ("control", "adoc_cvx.control.transport_law", "TransportController.step"),
    ("control_dijkstra_rows", "adoc_cvx.control.geodesic_fields", "GeodesicFields.rows"),
    ("control_assignment", "adoc_cvx.control.transport_law", "TransportController._assign"),
    ("mapping", "adoc_cvx.mapping.base", "_BaseMapper.update"),
    ("sensing", "adoc_cvx.mapping.base", "sensed_mask"),
    ("safety", "adoc_cvx.sim.loop", "enforce_safety"),
    ("arrival", "adoc_cvx.sim.loop", "check_success"),
    ("metrics", "adoc_cvx.sim.loop", "_metrics"),
)


@contextlib.contextmanager
def timed_parts(totals: dict[str, float], calls: dict[str, int]) -> Iterator[None]:
    """Wrap every part of :data:`PARTS` with a timer adding to ``totals`` and ``calls``."""
    restore = []
    for name, module_name, path in PARTS:
        owner = importlib.import_module(module_name)
        *outer, attribute = path.split(".")
        for step in outer:
            owner = getattr(owner, step)
        original = getattr(owner, attribute)

        def wrapped(*args, _f=original, _name=name, **kwargs):
            start = time.perf_counter()
            try:
                return _f(*args, **kwargs)
            finally:
                totals[_name] += time.perf_counter() - start
                calls[_name] += 1

        setattr(owner, attribute, wrapped)
        restore.append((owner, attribute, original))
    try:
        yield
    finally:
        for owner, attribute, original in reversed(restore):
            setattr(owner, attribute, original)


def part_timings(scenario: str, repeat: int, *, max_steps: int | None = None) -> dict:
    """Median seconds, calls and share of the run of every part over ``repeat`` runs."""
    data = config_to_dict(load_config(scenario))
    data["output"]["figures"] = False
    if max_steps is not None:
        data["time"]["max_steps"] = max_steps
    config = load_config(data)
    import ot  # noqa: F401 - imported before the timers, as every run after the first has it

    runs, hashes, steps = [], set(), None
    for _ in range(repeat):
        totals = dict.fromkeys((p[0] for p in PARTS), 0.0)
        calls = dict.fromkeys((p[0] for p in PARTS), 0)
        with timed_parts(totals, calls):
            start = time.perf_counter()
            result = run_config(config)
            wall = time.perf_counter() - start
        hashes.add(hashlib.sha1(result.positions.tobytes()).hexdigest()[:12])
        steps = int(result.metrics["steps"])
        runs.append((wall, totals, calls))
    wall = float(np.median([w for w, _, _ in runs]))
    parts = {}
    for name, *_ in PARTS:
        seconds = float(np.median([t[name] for _, t, _ in runs]))
        parts[name] = {
            "seconds": seconds,
            "calls": runs[0][2][name],
            "share_of_run": seconds / wall,
            "ms_per_step": 1e3 * seconds / steps,
        }
    return {
        "scenario": scenario,
        "repeat": repeat,
        "steps": steps,
        "run_s": wall,
        "runs_s": [w for w, _, _ in runs],
        "same_positions": len(hashes) == 1,
        "parts": parts,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--max-steps", type=int)
    parser.add_argument("--json", metavar="PATH")
    args = parser.parse_args(argv)
    out = part_timings(args.scenario, args.repeat, max_steps=args.max_steps)
    print(f"{args.scenario}: {out['steps']} steps, run {out['run_s']:.2f} s (median)")
    for name, part in out["parts"].items():
        print(
            f"  {name:22s} {part['seconds']:7.3f} s {part['calls']:6d} calls "
            f"{100 * part['share_of_run']:5.1f} % {part['ms_per_step']:6.2f} ms/step"
        )
    if args.json:
        atomic_write_json(args.json, out, default=float)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
