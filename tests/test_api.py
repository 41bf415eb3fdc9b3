"""Tests for adoc_cvx.api: run / compare plumbing, Table I formatting, Ctrl-C in compare."""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest
from _scenarios import diag_cov, free_scenario, interrupt_at_call

from adoc_cvx import api as api_module
from adoc_cvx.api import ComparisonResult, RunResult, compare, comparison_table, run
from adoc_cvx.config import load_config
from adoc_cvx.exceptions import ConfigError


def _cov(v: float) -> list:
    return diag_cov(v)


def scenario(**top: object) -> dict:
    return free_scenario("api-test", **top)


def test_run_applies_overrides_and_reports_progress() -> None:
    infos = []
    result = run(scenario(), method="sapf", robots=12, seed=4, progress=infos.append)
    assert isinstance(result, RunResult)
    assert result.config.planner.method == "sapf" and result.method == "sapf"
    assert result.config.robots.count == 12 and result.config.seed == 4
    assert result.positions.shape[1] == 12 and result.metrics["n_robots"] == 12
    assert [i.step for i in infos] == list(range(1, result.metrics["steps"] + 1))
    assert load_config(scenario()) != result.config
    # the YAML carried by the result is the resolved configuration
    import yaml

    assert yaml.safe_load(result.config_yaml)["robots"]["count"] == 12


def test_run_rejects_a_bad_override_before_simulating() -> None:
    with pytest.raises(ConfigError, match="robots.count"):
        run(scenario(), robots=0)
    with pytest.raises(ConfigError, match="planner.solver"):
        run(scenario(), solver="NO_SUCH_SOLVER")


def test_comparison_table_formats_markdown_and_round_trips_csv() -> None:
    metrics = {
        "adoc": {
            "method": "adoc",
            "steps": 120,
            "solution_time_s": 1.234,
            "mean_distance_km": 5.5,
            "mean_energy_j_per_kg": 106.1,
            "success": True,
            "status": "success",
            "arrived_fraction": 0.9667,
            "obstacle_collisions": 0,
            "min_separation_km": 0.0123456,
        },
        "sapf": {
            "method": "sapf",
            "steps": 200,
            "solution_time_s": 0.5,
            "mean_distance_km": 9.75,
            "mean_energy_j_per_kg": 190.0,
            "success": False,
            "status": "max_steps",
            "arrived_fraction": 0.5,
            "obstacle_collisions": 3,
            "min_separation_km": None,  # read back from JSON as null
        },
    }
    md, text = comparison_table(metrics)
    lines = md.strip().splitlines()
    assert len(lines) == 4 and lines[0].startswith("| Approach | T |")
    assert "| adoc | 120 | 1.23 | 5.50 | 106.10 | yes | success | 96.7% | 0 | 0.01235 |" in md
    assert "| sapf | 200 | 0.50 | 9.75 | 190.00 | no | max_steps | 50.0% | 3 | - |" in md
    rows = list(csv.DictReader(io.StringIO(text)))
    assert [r["method"] for r in rows] == ["adoc", "sapf"]
    assert float(rows[0]["mean_distance_km"]) == 5.5 and int(rows[1]["steps"]) == 200
    assert rows[0]["success"] == "True" and rows[1]["min_separation_km"] == ""


@pytest.mark.parametrize(
    ("methods", "match"),
    [((), "at least one"), (("adoc", "bogus"), "unknown"), (("sapf", "sapf"), "more than once")],
)
def test_compare_rejects_bad_method_lists(methods, match) -> None:
    with pytest.raises(ConfigError, match=match):
        compare(scenario(), methods=methods)


_interrupt_at_call = interrupt_at_call


def test_ctrl_c_inside_the_second_run_stops_the_comparison(monkeypatch, tmp_path) -> None:
    first = run(scenario(), method="sapf")
    _interrupt_at_call(monkeypatch, first.metrics["steps"] + 5)  # 5th step of the 2nd method
    result = compare(scenario(), methods=("sapf", "spp", "adoc"))
    assert isinstance(result, ComparisonResult) and result.interrupted
    assert list(result.runs) == ["sapf", "spp"]  # adoc never started
    assert result.runs["sapf"].status == first.status
    assert result.runs["spp"].status == "interrupted"
    assert result.runs["spp"].metrics["steps"] == 4
    assert "| spp |" in result.table_markdown and "interrupted" in result.table_markdown
    out = result.save(tmp_path, figures=False)
    assert sorted(p.name for p in out.iterdir()) == ["sapf", "spp", "table1.csv", "table1.md"]


def test_ctrl_c_between_runs_keeps_the_finished_ones(monkeypatch) -> None:
    original = api_module.method_factory

    def method_factory(name):
        if name == "spp":
            raise KeyboardInterrupt
        return original(name)

    monkeypatch.setattr(api_module, "method_factory", method_factory)
    result = compare(scenario(), methods=("sapf", "spp"))
    assert result.interrupted and list(result.runs) == ["sapf"]


def test_compare_uses_one_seed_for_every_method() -> None:
    result = compare(scenario(), methods=("sapf", "spp"), seed=7, robots=10)
    a, b = (result.runs[m] for m in ("sapf", "spp"))
    assert a.config.seed == b.config.seed == 7
    np.testing.assert_array_equal(a.positions[0], b.positions[0])
    assert not result.interrupted
