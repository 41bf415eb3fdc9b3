"""benchmarks/efficiency.py end to end on a tiny suite (serial): the three parts, the tables
and the JSON agree with the sweeps' own results tables."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import yaml

from adoc_cvx.sweep import read_results

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "efficiency.py"


def _load():
    spec = importlib.util.spec_from_file_location("efficiency_benchmark", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_efficiency_benchmark_on_a_tiny_suite(tmp_path: Path) -> None:
    suite = tmp_path / "suite.yaml"
    suite.write_text(
        yaml.safe_dump(
            {
                "scenarios": ["small"],
                "methods": ["adoc", "spp"],
                "seeds": [0],
                "set": {"output.figures": [False], "time.max_steps": [150]},
            }
        )
    )
    out, js, md = tmp_path / "eff", tmp_path / "eff.json", tmp_path / "eff.md"
    argv = ["--suite", str(suite), "--out", str(out), "--serial", "--json", str(js)]
    argv += ["--markdown", str(md), "--table1-scenario", "small"]
    assert _load().main(argv) == 0
    summary = json.loads(js.read_text())
    suite_table = read_results(out / "suite")
    assert len(suite_table) == 2 and len(read_results(out / "no-bodies")) == 1
    bare = read_results(out / "no-bodies")
    rows = {(r["scenario"], r["method"]): r for r in summary["scenarios"]}
    for _, cell in suite_table.iterrows():
        row = rows[(cell["scenario"], cell["method"])]
        assert row["runs"] == 1 and row["steps"] == float(cell["steps"])
        assert row["min_separation_km"] == float(cell["min_separation_km"]) * 1000.0
    assert summary["no_bodies"][0]["steps"] == float(bare["steps"].iloc[0])
    text = md.read_text()
    assert "## ADOC with and without bodies" in text and "adoc + paper's APF" in text
    assert (out / "suite" / "report" / "report.md").is_file()
    assert set(summary["wall_time_s"]) == {"suite", "no-bodies", "adoc-apf", "measured"}
    measured = read_results(out / "measured")
    assert list(measured["planner.feedback"]) == ["measured"]
    assert summary["measured_feedback"][0]["steps"] == float(measured["steps"].iloc[0])
    assert "## ADOC with planned / measured feedback" in text
