"""Tests for the ``base`` key of a scenario document (adoc_cvx.config.bases): the result
equals the base with the document's changes set by hand, relative paths and chains of
bases, and one clear error for each bad base."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from adoc_cvx.cli import main
from adoc_cvx.config import config_to_dict, load_config
from adoc_cvx.config.bases import merged_over
from adoc_cvx.config.dotted import set_dotted
from adoc_cvx.exceptions import ConfigError
from adoc_cvx.mapping import GridMapperParams, HilbertParams
from adoc_cvx.sweep import expand_cells, load_sweep


def _write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def _by_hand(base: str, name: str, changes: dict) -> dict:
    """The base's dict form with ``changes`` (dotted key -> value) set, renamed ``name``
    and run into runs/<name>."""
    data = config_to_dict(load_config(base))
    for key, value in changes.items():
        set_dotted(data, key, value)
    data["name"], data["output"]["dir"] = name, f"runs/{name}"
    return data


def test_a_document_on_a_builtin_equals_the_builtin_with_its_changes(tmp_path) -> None:
    path = _write(
        tmp_path / "denser.yaml",
        "base: paper\nrobots: {count: 2000}\ncontrol: {law: apf, separation: 0.5}\n"
        "planner: {d_th: 5.0}\nobstacles: {truth: []}\n",
    )
    changes = {
        "robots.count": 2000,
        "control.law": "apf",
        "control.separation": 0.5,
        "planner.d_th": 5.0,
        "obstacles.truth": [],  # a list replaces the base's; the prior is kept
    }
    loaded = load_config(path)
    assert config_to_dict(loaded) == _by_hand("paper", "denser", changes)
    assert loaded.obstacles.truth == () and len(loaded.obstacles.prior) == 7
    # the planner keys the document does not give are the base's (merged, not replaced)
    assert loaded.planner.adoc.solver == load_config("paper").planner.adoc.solver


def test_the_name_and_output_folder_are_the_documents_own(tmp_path) -> None:
    named = _write(tmp_path / "a.yaml", "base: paper\nname: wide\n")
    assert (load_config(named).name, load_config(named).output.dir) == ("wide", "runs/wide")
    unnamed = _write(tmp_path / "b.yaml", "base: paper\n")
    assert (load_config(unnamed).name, load_config(unnamed).output.dir) == ("b", "runs/b")
    given = _write(tmp_path / "c.yaml", "base: paper\noutput: {dir: elsewhere}\n")
    assert load_config(given).output.dir == "elsewhere"
    assert load_config(given).output.figures is load_config("paper").output.figures
    # a mapping source has no file name: the default name
    assert load_config({"base": "small"}).name == "custom"


def test_relative_bases_are_taken_from_each_documents_folder(tmp_path) -> None:
    _write(tmp_path / "family" / "common.yaml", "base: small\nrobots: {count: 30}\n")
    _write(tmp_path / "family" / "runs" / "one.yaml", "base: ../common.yaml\nseed: 3\n")
    top = _write(tmp_path / "top.yaml", "base: family/runs/one.yaml\ntime: {max_steps: 50}\n")
    loaded = load_config(top)
    changes = {"robots.count": 30, "seed": 3, "time.max_steps": 50}
    assert config_to_dict(loaded) == _by_hand("small", "top", changes)


def test_a_mapping_of_another_kind_starts_from_that_kinds_defaults(tmp_path) -> None:
    other = load_config(_write(tmp_path / "g.yaml", "base: paper\nmapping: {kind: grid}\n"))
    assert other.mapping.kind == "grid" and other.mapping.params == GridMapperParams()
    same = load_config(_write(tmp_path / "h.yaml", "base: paper\nmapping: {resolution: 0.1}\n"))
    assert same.mapping.resolution == 0.1
    assert (
        same.mapping.params
        == load_config("paper").mapping.params
        != HilbertParams(length_scale=9.0)
    )
    # the same kind, given again, keeps the base's options
    kept = load_config(_write(tmp_path / "k.yaml", "base: paper\nmapping: {kind: hilbert}\n"))
    assert kept.mapping.params == load_config("paper").mapping.params


def test_merging_goes_to_every_depth_and_copies() -> None:
    base = {"a": {"b": {"c": 1, "d": [1, 2]}, "e": 2}, "f": 3}
    changes = {"a": {"b": {"c": 5}}, "f": None, "g": {"h": [4]}}
    out = merged_over(base, changes)
    assert out == {"a": {"b": {"c": 5, "d": [1, 2]}, "e": 2}, "f": None, "g": {"h": [4]}}
    out["g"]["h"].append(5)
    assert changes["g"]["h"] == [4] and base["a"]["b"] == {"c": 1, "d": [1, 2]}


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("base: no_such_scenario\n", ("base: 'no_such_scenario' is neither a file", "small")),
        ("base: 5\n", ("base: got 5", "paper")),
        ("base: ''\n", ("base: got ''", "path of a YAML scenario file")),
        ("base: list.yaml\n", ("is not a mapping of keys",)),
        ("base: paper\ncontrol: {lw: apf}\n", ("control.lw", "on base 'paper'")),
    ],
)
def test_a_bad_base_is_one_clear_error(tmp_path, text, expected) -> None:
    _write(tmp_path / "list.yaml", "- 1\n- 2\n")
    with pytest.raises(ConfigError) as info:
        load_config(_write(tmp_path / "doc.yaml", text))
    for part in expected:
        assert part in str(info.value)


def test_a_cycle_of_bases_is_reported(tmp_path) -> None:
    _write(tmp_path / "a.yaml", "base: b.yaml\n")
    _write(tmp_path / "b.yaml", "base: a.yaml\n")
    with pytest.raises(ConfigError, match="the bases form a cycle") as info:
        load_config(tmp_path / "a.yaml")
    assert str(tmp_path / "a.yaml") in str(info.value)


def test_adoc_cvx_run_reads_a_base_and_writes_the_whole_configuration(tmp_path, capsys) -> None:
    path = _write(
        tmp_path / "short.yaml",
        "base: small\ntime: {max_steps: 3}\noutput: {figures: false}\n",
    )
    out = tmp_path / "run"
    code = main(["run", str(path), "--out", str(out), "-q"])
    assert code == 1, capsys.readouterr()  # max_steps: the goal is not reached in 3 steps
    written = (out / "config.yaml").read_text(encoding="utf-8")
    assert "base:" not in written
    expected = config_to_dict(load_config(path))
    expected["output"]["dir"] = str(out)
    assert config_to_dict(load_config(out / "config.yaml")) == expected
    assert json.loads((out / "metrics.json").read_text(encoding="utf-8"))["steps"] == 3


def test_a_sweep_reads_scenario_files_with_a_base_beside_it(tmp_path) -> None:
    _write(tmp_path / "scenarios" / "few.yaml", "base: small\nrobots: {count: 20}\n")
    sweep = _write(
        tmp_path / "sweep.yaml",
        "scenarios: [scenarios/few.yaml, small]\nmethods: [adoc]\nseeds: [0]\n",
    )
    cells = expand_cells(load_sweep(sweep))
    few = next(cell for cell in cells if cell.scenario == "few")
    assert config_to_dict(few.config) == _by_hand("small", "few", {"robots.count": 20}) | {
        "output": config_to_dict(few.config)["output"]  # the sweep sets each cell's folder
    }
    assert {cell.scenario for cell in cells} == {"few", "small"}
