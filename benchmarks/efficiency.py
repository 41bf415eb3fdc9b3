"""The efficiency benchmark: the built-in suite (every scenario kind x the four methods x seeds
0-4) against the oracle bound, the price of the robot bodies, and Table I.

    python benchmarks/efficiency.py --out runs/efficiency [--workers 2] [--resume]

Three sweeps on a local Dask cluster (``--workers``, default: the cores) or on the cluster of
``--scheduler``, each with its report (``DIR/<part>/report/``):

* ``suite``: ``adoc_cvx/scenarios/suite.yaml`` (``--seeds`` overrides its seeds);
* ``no-bodies``: ADOC on the suite's built-in scenarios with ``robots.radius = 0``, beside the
  suite's ADOC cells (T and D(0) with and without bodies);
* ``adoc-apf``: ADOC with the paper's APF (``control.law: apf``) on the paper scenario, the
  extra row of Table I;
* ``measured``: ADOC with ``planner.feedback: measured`` on the paper scenario and the
  adaptive ones (prior-open, prior-closed, door-closes, shortcut-opens, enclosed-goal), beside
  the suite's ``planned`` cells.

Then it writes ``docs/benchmarks/efficiency.json`` (``--json``) and the Markdown tables
(``--markdown``, default ``docs/benchmarks/efficiency.md``): per scenario and method the
success rate and the medians of T, D(0), E(T), their oracle ratios, planned / oracle, arrived
fraction, minimum separation, swept collisions and wall time; the bodies side by side; Table I.
``--skip`` leaves out parts (``no-bodies``, ``adoc-apf``, ``measured``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import yaml

from adoc_cvx.io import atomic_write, atomic_write_json
from adoc_cvx.sweep import build_report, read_results, run_sweep

SUITE = Path(__file__).resolve().parents[1] / "adoc_cvx" / "scenarios" / "suite.yaml"
METHODS = ("adoc", "pdf-apf", "sapf", "spp")
#: (results column, label, digits) of the per-scenario table: medians over all runs
COLUMNS = (
    ("steps", "T", 0),
    ("mean_distance_km", "D km", 1),
    ("mean_energy_j_per_kg", "E J/kg", 0),
    ("time_ratio", "T/or", 2),
    ("distance_ratio", "D/or", 2),
    ("planned_ratio", "plan/or", 2),
    ("arrived_fraction_99", "arr99", 3),
    ("min_separation_km", "min sep m", 1),
    ("swept_collisions", "swept", 0),
    ("separation_violations", "viol", 0),
    ("wall_time_s", "wall s", 1),
)
SCALE = {"min_separation_km": 1000.0}  # shown in metres
#: the scenarios of the measured-feedback part (those of the adaptive issue, and the paper's)
MEASURED = ("paper", "prior-open", "prior-closed", "door-closes", "shortcut-opens", "enclosed-goal")


def _suite(path: Path, seeds: list[int] | None) -> dict:
    spec = yaml.safe_load(path.read_text(encoding="utf-8"))
    if seeds is not None:
        spec["seeds"] = seeds
    return spec


def _named(spec: dict) -> list[str]:
    return [s for s in spec["scenarios"] if isinstance(s, str)]


def _parts(spec: dict, skip: set[str], table1: str) -> dict[str, dict]:
    figures = {"output.figures": [False]}
    parts = {"suite": spec}
    if "no-bodies" not in skip:
        parts["no-bodies"] = {
            "scenarios": _named(spec),
            "methods": ["adoc"],
            "seeds": spec["seeds"],
            "set": {**figures, "robots.radius": [0.0]},
        }
    if "adoc-apf" not in skip:
        parts["adoc-apf"] = {
            "scenarios": [table1],
            "methods": ["adoc"],
            "seeds": spec["seeds"],
            "set": {**figures, "control.law": ["apf"]},
        }
    if "measured" not in skip:
        named = set(_named(spec))
        parts["measured"] = {
            "scenarios": list(
                dict.fromkeys(s for s in (table1, *MEASURED) if s in named or s == table1)
            ),
            "methods": ["adoc"],
            "seeds": spec["seeds"],
            "set": {**figures, "planner.feedback": ["measured"]},
        }
    return parts


def _fmt(value, digits: int) -> str:
    if value is None or value != value:  # None or NaN
        return "-"
    return f"{value:.{digits}f}"


def _scenario_rows(table) -> list[dict]:
    """Per (scenario, method): runs, successes and the medians of COLUMNS over all runs."""
    rows = []
    ran = table[table["status"] != "error"]
    for (scenario, method), group in ran.groupby(["scenario", "method"], sort=False):
        row = {"scenario": scenario, "method": method, "runs": int(len(group))}
        row["successes"] = int(group["success"].astype("boolean").fillna(False).sum())
        row["statuses"] = sorted(set(group["status"]))
        for column, _, _ in COLUMNS:
            values = group[column].astype("float64") * SCALE.get(column, 1.0)
            row[column] = None if values.isna().all() else float(values.median())
        rows.append(row)
    return rows


def _markdown_scenarios(rows: list[dict]) -> list[str]:
    head = ["scenario", "method", "success"] + [label for _, label, _ in COLUMNS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["scenario"], r["method"], f"{r['successes']}/{r['runs']}"]
        cells += [_fmt(r[c], d) for c, _, d in COLUMNS]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _side_by_side(suite_rows: list[dict], bare_rows: list[dict], what: str) -> list[str]:
    """ADOC's suite rows beside the rows of a variant (``what``: its column label)."""
    bare = {r["scenario"]: r for r in bare_rows}
    lines = [
        f"| scenario | success {what} | T {what} | D km {what} |",
        "|---|---|---|---|",
    ]
    for r in suite_rows:
        b = bare.get(r["scenario"])
        if r["method"] != "adoc" or b is None:
            continue
        lines.append(
            f"| {r['scenario']} | {r['successes']}/{r['runs']} / {b['successes']}/{b['runs']} "
            f"| {_fmt(r['steps'], 0)} / {_fmt(b['steps'], 0)} "
            f"| {_fmt(r['mean_distance_km'], 1)} / {_fmt(b['mean_distance_km'], 1)} |"
        )
    return lines


def _table1(table, apf_table, scenario: str) -> list[str]:
    """Table I: medians over successes and over failures separately, on ``scenario``."""
    lines = [
        "| method | success | T succ. / fail. | D km succ. / fail. | E J/kg succ. / fail. "
        "| T/oracle | D/oracle |",
        "|---|---|---|---|---|---|---|",
    ]
    frames = [(m, table[table["method"] == m]) for m in METHODS]
    if apf_table is not None:
        frames.insert(1, ("adoc + paper's APF", apf_table))
    for label, frame in frames:
        frame = frame[(frame["scenario"] == scenario) & (frame["status"] != "error")]
        if frame.empty:
            continue
        ok = frame["success"].astype("boolean").fillna(False).to_numpy(dtype=bool)
        cells = [label, f"{int(ok.sum())}/{len(frame)}"]
        for column, digits in (("steps", 0), ("mean_distance_km", 1), ("mean_energy_j_per_kg", 0)):
            values = frame[column].astype("float64")
            succ = values[ok].median() if ok.any() else None
            fail = values[~ok].median() if (~ok).any() else None
            cells.append(f"{_fmt(succ, digits)} / {_fmt(fail, digits)}")
        for column in ("time_ratio", "distance_ratio"):
            cells.append(_fmt(frame[column].astype("float64").median(), 2))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/efficiency")
    parser.add_argument("--suite", default=str(SUITE), help="sweep file (default: the suite)")
    parser.add_argument("--serial", action="store_true", help="one process, no Dask")
    parser.add_argument("--table1-scenario", default="paper")
    parser.add_argument("--seeds", type=int, nargs="+", default=None)
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--scheduler", default=None)
    parser.add_argument("--resume", action="store_true")
    parser.add_argument(
        "--skip", nargs="*", default=[], choices=["no-bodies", "adoc-apf", "measured"]
    )
    parser.add_argument("--json", default="docs/benchmarks/efficiency.json")
    parser.add_argument("--markdown", default="docs/benchmarks/efficiency.md")
    args = parser.parse_args(argv)
    spec = _suite(Path(args.suite), args.seeds)
    out = Path(args.out)
    walls, tables, interrupted = {}, {}, False
    for name, sweep in _parts(spec, set(args.skip), args.table1_scenario).items():
        t0 = time.perf_counter()
        result = run_sweep(
            sweep,
            out / name,
            scheduler=args.scheduler,
            workers=args.workers,
            resume=args.resume,
            serial=args.serial,
        )
        walls[name] = time.perf_counter() - t0
        build_report(out / name)
        tables[name] = read_results(out / name)
        print(f"{name}: {result.n_cells} cells ({result.n_run} run) in {walls[name]:.0f} s")
        if result.interrupted:
            interrupted = True
            break
    suite_rows = _scenario_rows(tables["suite"])
    bare_rows = _scenario_rows(tables["no-bodies"]) if "no-bodies" in tables else []
    markdown = ["## Per scenario and method (medians over seeds)", ""]
    markdown += _markdown_scenarios(suite_rows)
    if bare_rows:
        markdown += ["", "## ADOC with and without bodies (medians)", ""]
        markdown += _side_by_side(suite_rows, bare_rows, "with / without")
    measured_rows = _scenario_rows(tables["measured"]) if "measured" in tables else []
    if measured_rows:
        markdown += ["", "## ADOC with planned / measured feedback (medians)", ""]
        markdown += _side_by_side(suite_rows, measured_rows, "planned / measured")
    markdown += ["", f"## Table I ({args.table1_scenario} scenario)", ""]
    markdown += _table1(tables["suite"], tables.get("adoc-apf"), args.table1_scenario)
    text = "\n".join(markdown) + "\n"
    print(text)
    cell_time = {
        name: float(t["wall_time_s"].astype("float64").sum()) for name, t in tables.items()
    }
    summary = {
        "suite": spec,
        "wall_time_s": walls,
        "cell_time_s": cell_time,
        "interrupted": interrupted,
        "scenarios": suite_rows,
        "no_bodies": bare_rows,
        "measured_feedback": measured_rows,
    }
    atomic_write_json(args.json, summary, default=float)
    with atomic_write(args.markdown, "w") as fh:
        fh.write(text)
    return 130 if interrupted else 0


if __name__ == "__main__":
    sys.exit(main())
