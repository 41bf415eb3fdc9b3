"""Tests of ``adoc_cvx.sweep``: dotted-key overrides, sweep files, cells, runs on Dask
(a LocalCluster and a scheduler + worker started as subprocesses), resume, failing cells,
Ctrl-C, the report, and the ``sweep`` / ``report`` / ``--set`` command line.

Every run is tiny: the obstacle-free 6 x 4 km scenario with 10 robots, 40 steps, "emd".
"""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from _scenarios import free_scenario, interrupt_at_call

from adoc_cvx import cli
from adoc_cvx.config import config_to_dict, load_config
from adoc_cvx.exceptions import ConfigError
from adoc_cvx.io import load_run
from adoc_cvx.sweep import (
    RESULTS_CSV,
    RESULTS_PARQUET,
    TIMING_COLUMNS,
    apply_overrides,
    build_report,
    expand_cells,
    load_sweep,
    parse_override,
    read_results,
    run_sweep,
    spec_to_dict,
    success_rates,
    sweep_statistics,
)
from adoc_cvx.sweep import runner as sweep_runner
from adoc_cvx.sweep.report import report_markdown

ROOT = Path(__file__).resolve().parents[1]
#: A ring of obstacles around the goal mean (4.5, 2): the goal cannot be reached.
RING = [
    {"rect": [3.7, 1.2, 5.3, 1.4]},
    {"rect": [3.7, 2.6, 5.3, 2.8]},
    {"rect": [3.7, 1.4, 3.9, 2.6]},
    {"rect": [5.1, 1.4, 5.3, 2.6]},
]
#: A value the schema accepts but the solver "emd" rejects when the run starts.
BAD_OPTIONS = {"bogus": 1}


def tiny(name: str = "free", **top: object) -> dict:
    data = free_scenario(name, **top)
    data["robots"]["count"] = 10
    data["time"]["max_steps"] = 40
    return data


def _write(path: Path, data: object) -> str:
    path.write_text(yaml.safe_dump(data))
    return str(path)


# --- a fake scenario-family generator (adoc_cvx.scenarios.generate) -------------------------


def _fake_generate(family: str, seed: int, **params: object):
    if family != "open":
        raise ConfigError(f"unknown scenario family {family!r}; allowed: open")
    unknown = sorted(set(params) - {"robots"})
    if unknown:
        raise ConfigError(f"family 'open': unknown parameter(s) {unknown}; allowed: robots")
    data = tiny(f"open-s{seed}")
    data["goal"]["means"] = [[4.5, 1.5 + 0.5 * seed]]
    data["robots"]["count"] = int(params.get("robots", 10))
    return load_config(data)


@pytest.fixture(scope="module")
def families():
    """``adoc_cvx.scenarios.generate`` replaced by a fake family ``open``."""
    module = types.ModuleType("adoc_cvx.scenarios")
    module.generate = _fake_generate
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(sys.modules, "adoc_cvx.scenarios", module)
        yield module


@pytest.fixture(scope="module")
def scenario_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("scenarios")
    _write(d / "free.yaml", tiny("free"))
    # the ring is sensed at step 0 (an 8 km sensor), so it is a sensed obstacle, not a belief
    # to explore: the goal is unreachable at once, before any transport solve
    enclosed = tiny("enclosed", obstacles={"truth": RING, "prior": RING})
    enclosed["sensor"] = {"radius": 8.0}
    _write(d / "enclosed.yaml", enclosed)
    return d


def main_sweep(scenario_dir: Path) -> dict:
    """The sweep most tests run: 4 scenarios x 2 methods x 2 solver options, one seed."""
    return {
        "scenarios": [
            str(scenario_dir / "free.yaml"),
            str(scenario_dir / "enclosed.yaml"),
            {"family": "open", "seeds": [0, 1], "params": {"robots": 10}},
        ],
        "methods": ["adoc", "spp"],
        "seeds": [0],
        "set": {"planner.solver_options": [{}, BAD_OPTIONS]},
    }


@pytest.fixture(scope="module")
def serial_run(families, scenario_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "sweep"
    result = run_sweep(main_sweep(scenario_dir), out, serial=True)
    return result


def _comparable(table: pd.DataFrame) -> pd.DataFrame:
    return table.drop(columns=list(TIMING_COLUMNS)).sort_values("cell_id").reset_index(drop=True)


def _assert_same_cells(a, b) -> None:
    """Equal rows (timings aside) and equal robot positions, cell by cell."""
    pd.testing.assert_frame_equal(_comparable(a.table), _comparable(b.table))
    ok = a.table[a.table["status"] != "error"]["cell_id"]
    assert len(ok) > 0
    for cell_id in ok:
        pa = load_run(a.out_dir / "runs" / cell_id)["positions"]
        pb = load_run(b.out_dir / "runs" / cell_id)["positions"]
        np.testing.assert_array_equal(pa, pb)


# --- overrides ------------------------------------------------------------------------------


def test_apply_overrides_equals_editing_the_yaml_form() -> None:
    base = load_config(tiny())
    cfg = apply_overrides(base, {"planner.feedback": "measured", "robots.count": 2000})
    data = config_to_dict(base)
    data["planner"]["feedback"] = "measured"
    data["robots"]["count"] = 2000
    assert cfg == load_config(data)
    assert (cfg.planner.feedback, cfg.robots.count) == ("measured", 2000)
    assert apply_overrides(base, {}) is base
    # a key inside a free-form section reaches the config
    cfg = apply_overrides(base, {"planner.solver_options.max_iter": 7})
    assert dict(cfg.planner.solver_options) == {"max_iter": 7}


@pytest.mark.parametrize(
    ("key", "fragments"),
    [
        ("planner.feedbak", ["planner.feedbak", "did you mean 'feedback'", "allowed keys here"]),
        ("plannr.feedback", ["plannr", "did you mean 'planner'", "allowed keys here"]),
        ("robots.count.x", ["robots.count.x", "robots.count holds a value"]),
        ("planner..d_th", ["planner..d_th", "dotted names"]),
    ],
)
def test_apply_overrides_rejects_a_key_the_schema_does_not_have(key, fragments) -> None:
    with pytest.raises(ConfigError) as info:
        apply_overrides(load_config(tiny()), {key: "measured"})
    for fragment in fragments:
        assert fragment in str(info.value), (fragment, str(info.value))


def test_apply_overrides_validates_values_like_a_file() -> None:
    with pytest.raises(ConfigError, match=r"robots\.count: got 0; must be >= 1") as info:
        apply_overrides(load_config(tiny()), {"robots.count": 0})
    assert ("robots.count", "got 0; must be >= 1") in info.value.problems


def test_parse_override_reads_the_value_as_yaml() -> None:
    assert parse_override("robots.count=2000") == ("robots.count", 2000)
    assert parse_override("control.rho_robot=1e-2") == ("control.rho_robot", 0.01)
    assert parse_override("planner.feedback=measured") == ("planner.feedback", "measured")
    assert parse_override("a.b=[1, 2]") == ("a.b", [1, 2])
    assert parse_override(" seed = 3") == ("seed", 3)
    with pytest.raises(ConfigError, match="expected KEY=VALUE"):
        parse_override("robots.count")
    with pytest.raises(ConfigError, match="YAML syntax error at line 1"):
        parse_override("a.b=[1, 2")


# --- sweep files ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("data", "fragments"),
    [
        (
            {"scenarios": ["small"], "method": ["adoc"], "seeds": [0]},
            ["method: unknown key (did you mean 'methods'?)", "methods: required key"],
        ),
        (
            {"scenarios": ["small"], "methods": ["adoc", "apf"], "seeds": [0, -1, 0]},
            ["unknown method(s) ['apf']", "expected integers >= 0, got [-1]", "[0] given more"],
        ),
        (
            {"scenarios": ["small"], "methods": ["adoc"], "seeds": [0], "solvers": ["NOPE"]},
            ["unknown or uninstalled solver 'NOPE'"],
        ),
        (
            {"scenarios": ["small"], "methods": ["adoc"], "seeds": []},
            ["the sweep has no cells: seeds empty"],
        ),
        (
            {"scenarios": [{"family": "open", "seeds": []}], "methods": ["adoc"], "seeds": [0]},
            ["the sweep has no cells: scenarios empty"],
        ),
        (
            {"scenarios": ["small"], "methods": ["adoc"], "seeds": [0], "set": {"seed": [1]}},
            ["set.seed: is a sweep axis: give it as the top-level 'seeds'"],
        ),
        (
            {"scenarios": ["small"], "methods": ["adoc"], "seeds": [0], "set": {"d_th": 3}},
            ["set.d_th: expected a list of values"],
        ),
        (
            {
                "scenarios": ["small"],
                "methods": ["adoc"],
                "seeds": [0],
                "set": {"planner": [{}], "control": [{}], "control.w1": [1.0]},
            },
            [
                "set.planner: would replace the sweep axis 'planner.method'",
                "set.control: overlaps set.control.w1",
            ],
        ),
        (
            {"scenarios": [{"famly": "open", "seeds": [0]}], "methods": ["adoc"], "seeds": [0]},
            ["scenarios[0].famly: unknown key (did you mean 'family'?)"],
        ),
    ],
)
def test_bad_sweep_files_are_rejected_with_every_problem(tmp_path, data, fragments) -> None:
    path = _write(tmp_path / "bad.yaml", data)
    with pytest.raises(ConfigError) as info:
        load_sweep(path)
    for fragment in fragments:
        assert fragment in str(info.value), (fragment, str(info.value))


def test_spec_round_trips_through_its_dict(tmp_path) -> None:
    data = {
        "scenarios": ["small", {"family": "open", "seeds": [0, 2], "params": {"robots": 5}}],
        "methods": ["adoc", "spp"],
        "solvers": ["clarabel"],
        "seeds": [0, 1],
        "robots": [20],
        "set": {"control.rho_robot": [0.05, 0.1]},
    }
    spec = load_sweep(_write(tmp_path / "s.yaml", data))
    assert spec.solvers == ("CLARABEL",)  # canonical spelling
    assert load_sweep(spec_to_dict(spec)) == load_sweep(spec_to_dict(spec))
    assert spec_to_dict(spec)["set"] == {"control.rho_robot": [0.05, 0.1]}


def _no_work(monkeypatch) -> None:
    def fail(*args, **kwargs):
        raise AssertionError("a cell ran")

    monkeypatch.setattr(sweep_runner, "run_cell", fail)
    monkeypatch.setattr(sweep_runner, "_client", fail)


@pytest.mark.parametrize(
    ("axes", "fragments"),
    [
        ({"set": {"planner.feedbak": ["measured"]}}, ["planner.feedbak", "did you mean"]),
        ({"set": {"robots.speed": [5.0, -1.0]}}, ["robots.speed", "-1.0"]),
        ({"scenarios": ["no-such-scenario"]}, ["scenarios[0] (no-such-scenario)"]),
        ({"scenarios": [{"family": "open", "seeds": [0], "params": {"n": 1}}]}, ["['n']"]),
        ({"scenarios": [{"family": "walls", "seeds": [0]}]}, ["unknown scenario family"]),
        ({"set": {"planner.d_th": [2.5, 2.5000]}}, ["given more than once"]),
        ({"scenarios": ["small", "small.yaml"]}, ["the sweep repeats cells"]),
    ],
)
def test_invalid_cells_fail_before_any_work(
    families, tmp_path, monkeypatch, axes, fragments
) -> None:
    _no_work(monkeypatch)
    sweep = {"scenarios": ["small"], "methods": ["adoc"], "seeds": [0]} | axes
    out = tmp_path / "out"
    with pytest.raises(ConfigError) as info:
        run_sweep(sweep, out)
    for fragment in fragments:
        assert fragment in str(info.value), (fragment, str(info.value))
    assert not out.exists()


def test_families_need_the_generator(tmp_path, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "adoc_cvx.scenarios", types.ModuleType("adoc_cvx.scenarios"))
    _no_work(monkeypatch)
    sweep = {"scenarios": [{"family": "open", "seeds": [0]}], "methods": ["adoc"], "seeds": [0]}
    with pytest.raises(ConfigError, match="scenario families need adoc_cvx.scenarios.generate"):
        run_sweep(sweep, tmp_path / "out")


def test_scenario_paths_are_relative_to_the_sweep_file(scenario_dir, monkeypatch) -> None:
    path = _write(
        scenario_dir / "relative.yaml",
        {"scenarios": ["free.yaml", "small"], "methods": ["spp"], "seeds": [3]},
    )
    monkeypatch.chdir(ROOT)
    cells = expand_cells(load_sweep(path))
    assert [(c.scenario, c.seed, c.robots) for c in cells] == [("free", 3, 10), ("small", 3, 60)]


def test_cells_are_the_product_with_family_scenarios(families, scenario_dir) -> None:
    spec = load_sweep(main_sweep(scenario_dir))
    cells = expand_cells(spec)
    assert len(cells) == 4 * 2 * 2
    assert len({c.cell_id for c in cells}) == len(cells)
    family = [c for c in cells if c.family == "open"]
    assert sorted({(c.scenario, c.scenario_seed) for c in family}) == [
        ("open-s0", 0),
        ("open-s1", 1),
    ]
    first = cells[0]
    assert (first.scenario, first.family, first.scenario_seed) == ("free", "free", None)
    assert (first.method, first.seed, first.solver, first.robots) == ("adoc", 0, "emd", 10)
    assert first.config.planner.method == "adoc" and first.config.seed == 0
    bad = [c for c in cells if dict(c.settings)["planner.solver_options"] == BAD_OPTIONS]
    assert all(dict(c.config.planner.solver_options) == BAD_OPTIONS for c in bad)
    assert len(bad) == len(cells) // 2


# --- running --------------------------------------------------------------------------------


def test_serial_sweep_records_every_cell_and_its_failures(serial_run) -> None:
    table = serial_run.table
    assert serial_run.n_cells == serial_run.n_run == len(table) == 16
    assert not serial_run.interrupted
    bad = table["planner.solver_options"].astype(str).str.contains("bogus")
    # the bad override value: the run raises, recorded with its error; the rest finished
    raised = table[bad & (table["method"] == "adoc") & (table["scenario"] != "enclosed")]
    assert len(raised) == 3 and set(raised["status"]) == {"error"}
    assert raised["error"].str.contains("bogus").all()
    assert serial_run.n_errors == 3
    # the unreachable goal (an obstacle ring around it): recorded as such
    enclosed = table[(table["scenario"] == "enclosed") & (table["method"] == "adoc")]
    assert set(enclosed["status"]) == {"unreachable"} and not enclosed["success"].any()
    others = table[(table["status"] != "error") & ~table.index.isin(enclosed.index)]
    assert set(others["status"]) <= {"success", "max_steps"}
    assert table["error"].isna().sum() == len(table) - 3
    # both files hold the same table; each finished cell has its run directory
    assert (serial_run.out_dir / RESULTS_CSV).is_file()
    pd.testing.assert_frame_equal(read_results(serial_run.out_dir), table)
    assert len(pd.read_csv(serial_run.out_dir / RESULTS_CSV)) == len(table)
    for row in table[table["status"] != "error"].to_dict("records"):
        metrics = load_run(serial_run.out_dir / "runs" / row["cell_id"])["metrics"]
        for key in ("steps", "mean_distance_km", "success", "min_separation_km", "status"):
            assert row[key] == metrics[key], key
    for cell_id in raised["cell_id"]:
        assert not (serial_run.out_dir / "runs" / cell_id).exists()


def test_two_worker_local_cluster_gives_the_serial_results(
    serial_run, tmp_path, monkeypatch
) -> None:
    keys = list(sweep_runner.BLAS_ENV)
    real_client, seen = sweep_runner._client, {}

    @contextlib.contextmanager
    def spy(scheduler, workers):
        with real_client(scheduler, workers) as client:
            seen["nthreads"] = sorted(client.nthreads().values())
            seen["env"] = list(client.run(lambda: {k: os.environ.get(k) for k in keys}).values())
            yield client

    monkeypatch.setattr(sweep_runner, "_client", spy)
    sweep = yaml.safe_load((serial_run.out_dir / "sweep.yaml").read_text())
    result = run_sweep(sweep, tmp_path / "dist", workers=2)
    assert (result.n_run, result.n_errors) == (16, 3)
    _assert_same_cells(serial_run, result)
    # two worker processes, one thread each, single-threaded BLAS
    assert seen["nthreads"] == [1, 1]
    assert seen["env"] == [dict.fromkeys(keys, "1")] * 2


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for_port(port: int, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"dask scheduler exited with code {proc.returncode}")
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 0.5):
            return
        time.sleep(0.2)
    raise TimeoutError(f"no dask scheduler on 127.0.0.1:{port} after {timeout} s")


@pytest.fixture(scope="module")
def dask_scheduler():
    """``dask scheduler`` and one ``dask worker`` as subprocesses on 127.0.0.1."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)
    env = dict(os.environ, PYTHONPATH=path)
    dask = [sys.executable, "-m", "dask"]
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
    procs: list[subprocess.Popen] = []
    try:
        scheduler = subprocess.Popen(
            [*dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            **quiet,
        )
        procs.append(scheduler)
        _wait_for_port(port, scheduler)
        worker = [*dask, "worker", address, "--nthreads", "1", "--no-nanny"]
        procs.append(subprocess.Popen([*worker, "--host", "127.0.0.1", "--no-dashboard"], **quiet))
        yield address
    finally:
        for proc in reversed(procs):
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def test_sweep_on_a_running_scheduler(serial_run, dask_scheduler, tmp_path) -> None:
    sweep = yaml.safe_load((serial_run.out_dir / "sweep.yaml").read_text())
    result = run_sweep(sweep, tmp_path / "ext", scheduler=dask_scheduler, workers=1)
    assert (result.n_run, result.n_errors) == (16, 3)
    _assert_same_cells(serial_run, result)


def test_resume_computes_nothing_twice(families, scenario_dir, tmp_path, monkeypatch) -> None:
    sweep = main_sweep(scenario_dir) | {"set": {}}
    first = run_sweep(sweep, tmp_path / "out", serial=True)
    assert (first.n_run, first.n_errors) == (8, 0)
    with pytest.raises(FileExistsError, match="already holds"):
        run_sweep(sweep, tmp_path / "out", serial=True)

    def fail(*args, **kwargs):
        raise AssertionError("a finished cell ran again")

    monkeypatch.setattr(sweep_runner, "run_cell", fail)
    monkeypatch.setattr(sweep_runner, "_client", fail)
    again = run_sweep(sweep, tmp_path / "out", resume=True)
    assert (again.n_cells, again.n_skipped, again.n_run) == (8, 8, 0)
    pd.testing.assert_frame_equal(again.table, first.table)
    # a cell whose run directory is gone runs again (and only that one)
    monkeypatch.undo()
    gone = first.table["cell_id"].iloc[3]
    for f in (tmp_path / "out" / "runs" / gone).iterdir():
        f.unlink()
    third = run_sweep(sweep, tmp_path / "out", serial=True, resume=True)
    assert (third.n_skipped, third.n_run) == (7, 1)
    pd.testing.assert_frame_equal(_comparable(third.table), _comparable(first.table))


def test_resume_runs_the_cells_that_raised_again(serial_run, tmp_path) -> None:
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(serial_run.out_dir, out)
    sweep = yaml.safe_load((out / "sweep.yaml").read_text())
    again = run_sweep(sweep, out, serial=True, resume=True)
    assert (again.n_skipped, again.n_run, again.n_errors) == (13, 3, 3)


def test_ctrl_c_keeps_the_finished_rows(families, scenario_dir, tmp_path) -> None:
    seen = []

    def progress(info) -> None:
        if info.row is not None:
            seen.append(info.row["cell_id"])
        if len(seen) == 3:
            raise KeyboardInterrupt

    result = run_sweep(main_sweep(scenario_dir), tmp_path / "out", serial=True, progress=progress)
    assert result.interrupted and result.n_run == 3
    assert list(read_results(tmp_path / "out")["cell_id"]) == seen


def test_ctrl_c_inside_a_simulation_stops_a_serial_sweep(
    families, scenario_dir, tmp_path, monkeypatch
) -> None:
    interrupt_at_call(monkeypatch, 50)  # inside the second cell (40 steps each)
    sweep = main_sweep(scenario_dir) | {"set": {}}
    result = run_sweep(sweep, tmp_path / "out", serial=True)
    assert result.interrupted and result.n_run == 1
    assert len(read_results(tmp_path / "out")) == 1


def test_ctrl_c_cancels_a_distributed_sweep(
    families, scenario_dir, dask_scheduler, tmp_path
) -> None:
    def progress(info) -> None:
        if info.done == 1:
            raise KeyboardInterrupt

    t0 = time.perf_counter()
    sweep, out = main_sweep(scenario_dir), tmp_path / "out"
    result = run_sweep(sweep, out, scheduler=dask_scheduler, progress=progress)
    assert result.interrupted and result.n_run == 1
    assert len(read_results(tmp_path / "out")) == 1
    assert time.perf_counter() - t0 < 60


def test_warnings_of_a_cell_are_recorded_and_relayed(
    scenario_dir, tmp_path, monkeypatch, caplog
) -> None:
    import logging

    from adoc_cvx import api

    real = api.run_config

    def warn_then_run(config, **kwargs):
        logging.getLogger("adoc_cvx.planning").warning("first\nwarning")
        logging.getLogger("adoc_cvx.planning").warning("second")
        return real(config, **kwargs)

    monkeypatch.setattr(api, "run_config", warn_then_run)
    sweep = {"scenarios": [str(scenario_dir / "free.yaml")], "methods": ["spp"], "seeds": [0]}
    table = run_sweep(sweep, tmp_path / "out", serial=True).table
    assert table["n_warnings"].tolist() == [2]
    assert table["warnings"].tolist() == ["first warning | second"]
    # rows from workers: the client logs each cell's warnings once
    row = table.iloc[0].to_dict()
    recorder = sweep_runner._Recorder(
        sweep_runner.ResultsTable(tmp_path / "relay"), None, 1, 0, relog=True
    )
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="adoc_cvx.sweep"):
        recorder(row)
    relayed = [r.getMessage() for r in caplog.records if r.name.startswith("adoc_cvx.sweep")]
    assert relayed == [f"{row['cell_id']}: first warning | second"]


# --- report ---------------------------------------------------------------------------------


def _table(**extra: list) -> pd.DataFrame:
    """adoc on family A: 5 successes with T = 1..5 and 2 failures (T = 40, 60), 1 error;
    spp on A: 2 failures; adoc on B: 1 success."""
    rows = [("A", "adoc", "success", True, t) for t in (3, 1, 5, 2, 4)]
    rows += [("A", "adoc", "max_steps", False, 40), ("A", "adoc", "max_steps", False, 60)]
    rows += [("A", "adoc", "error", False, None)]
    rows += [("A", "spp", "unreachable", False, 7), ("A", "spp", "max_steps", False, 9)]
    rows += [("B", "adoc", "success", True, 11)]
    table = pd.DataFrame(rows, columns=["family", "method", "status", "success", "steps"])
    table["cell_id"] = [f"c{i}" for i in range(len(table))]
    table["error"] = [("RuntimeError: x" if s == "error" else None) for s in table["status"]]
    table["mean_distance_km"] = table["steps"] * 0.5
    table["mean_energy_j_per_kg"] = table["steps"] * 2.0
    table["min_separation_km"] = 0.01
    table["obstacle_collisions"] = 0
    for name, values in extra.items():
        table[name] = values
    return table


def test_statistics_are_medians_and_quartiles_over_successes_and_failures() -> None:
    stats = sweep_statistics(_table())
    index = stats.set_index(["family", "method", "outcome", "metric"])
    s = index.loc[("A", "adoc", "successes", "steps")]
    assert (s["n"], s["median"], s["q1"], s["q3"]) == (5, 3.0, 2.0, 4.0)
    f = index.loc[("A", "adoc", "failures", "steps")]
    assert (f["n"], f["median"], f["q1"], f["q3"]) == (2, 50.0, 45.0, 55.0)
    assert index.loc[("A", "adoc", "successes", "mean_distance_km")]["median"] == 1.5
    assert ("A", "spp", "successes", "steps") not in index.index
    assert "distance_ratio" not in set(stats["metric"])
    with_ratio = sweep_statistics(_table(distance_ratio=[1.0] * 11))
    assert "distance_ratio" in set(with_ratio["metric"])
    rates = success_rates(_table()).set_index(["family", "method"])
    assert rates.loc[("A", "adoc")].to_dict() == {
        "runs": 7,
        "errors": 1,
        "successes": 5,
        "success_rate": 5 / 7,
    }
    assert rates.loc[("A", "spp"), "success_rate"] == 0.0


def test_build_report_writes_markdown_and_figures(tmp_path) -> None:
    _table(time_ratio=[2.0] * 11).to_parquet(tmp_path / RESULTS_PARQUET)
    report = build_report(tmp_path)
    names = sorted(p.name for p in report.files)
    assert names == ["box_A.png", "box_B.png", "report.md", "success_heatmap.png"]
    for path in report.files:
        assert path.parent == tmp_path / "report" and path.stat().st_size > 0
    md = (tmp_path / "report" / "report.md").read_text()
    assert md == report.markdown
    assert "| adoc | successes | 5 | 3 [2, 4] |" in md
    assert "| adoc | failures | 2 | 50 [45, 55] |" in md
    assert "71% (5/7, 1 raised)" in md and "T / oracle" in md
    assert "`c7`: RuntimeError: x" in md


def test_the_report_says_what_the_cells_were_computed_with(tmp_path) -> None:
    """One environment: one line. Two (a sweep spread over machines): each with its cell
    count. A table without the column (an older sweep): nothing."""
    same = ["python 3.11 | numpy 2.4"] * 11
    md = report_markdown(_table(environment=same), *_stats(_table()), title="t")
    assert "Computed with: python 3.11 | numpy 2.4." in md
    mixed = ["cpu A"] * 4 + ["cpu B"] * 6 + [None]
    md = report_markdown(_table(environment=mixed), *_stats(_table()), title="t")
    assert "Computed in 2 environments (cells):" in md
    assert "- 4: cpu A" in md and "- 6: cpu B" in md
    assert "Computed" not in report_markdown(_table(), *_stats(_table()), title="t")


def _stats(table):
    return sweep_statistics(table), success_rates(table)


# --- command line ---------------------------------------------------------------------------


def _main(capsys, *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_run_with_set_overrides(scenario_dir, tmp_path, capsys) -> None:
    out = tmp_path / "run"
    code, _, err = _main(
        capsys,
        *("run", str(scenario_dir / "free.yaml"), "--out", str(out), "--no-figures", "-q"),
        *("--set", "planner.feedback=measured", "--set", "robots.count=12"),
    )
    assert code in (0, 1), err
    written = yaml.safe_load((out / "config.yaml").read_text())
    assert written["planner"]["feedback"] == "measured"
    assert written["robots"]["count"] == 12
    assert load_run(out)["positions"].shape[1] == 12


@pytest.mark.parametrize(
    ("argv", "fragments"),
    [
        (["--set", "planner.feedbak=measured"], ["planner.feedbak", "did you mean 'feedback'"]),
        (["--set", "robots.count"], ["argument --set", "expected KEY=VALUE"]),
        (["--set", "seed=1", "--set", "seed=2"], ["--set: seed given more than once"]),
    ],
)
def test_run_with_a_bad_set_exits_2(scenario_dir, tmp_path, capsys, argv, fragments) -> None:
    out = tmp_path / "run"
    code, _, err = _main(capsys, "run", str(scenario_dir / "free.yaml"), "--out", str(out), *argv)
    assert code == 2
    assert err.startswith("adoc-cvx: ") and "Traceback" not in err
    for fragment in fragments:
        assert fragment in err, (fragment, err)
    assert not out.exists()


def test_compare_with_set(scenario_dir, tmp_path, capsys) -> None:
    code, _, err = _main(
        capsys,
        *("compare", str(scenario_dir / "free.yaml"), "--methods", "adoc", "spp"),
        *("--out", str(tmp_path / "cmp"), "--no-figures", "-q", "--set", "robots.count=7"),
    )
    assert code == 0, err
    for method in ("adoc", "spp"):
        assert load_run(tmp_path / "cmp" / method)["positions"].shape[1] == 7


def test_cli_sweep_and_report(dask_scheduler, scenario_dir, tmp_path, capsys) -> None:
    sweep = {"scenarios": [str(scenario_dir / "free.yaml")], "methods": ["adoc"], "seeds": [0, 1]}
    path = _write(tmp_path / "mine.yaml", sweep | {"set": {"planner.solver_options": [{}]}})
    out = tmp_path / "sw"
    argv = ["sweep", path, "--scheduler", dask_scheduler, "--workers", "1", "--out", str(out)]
    code, stdout, err = _main(capsys, *argv, "-q")
    assert code == 0, err
    assert "2 cells: 2 run (0 raised), 0 skipped" in stdout
    assert len(read_results(out)) == 2 and (out / RESULTS_CSV).is_file()
    code, _, err = _main(capsys, *argv)
    assert code == 2 and "pass --resume" in err
    code, stdout, err = _main(capsys, *argv, "--resume", "-q")
    assert code == 0 and "2 skipped" in stdout, err
    code, stdout, err = _main(capsys, "report", str(out))
    assert code == 0, err
    assert "## free" in stdout and (out / "report" / "success_heatmap.png").is_file()
    # a cell that raises: exit code 1, the row kept
    bad = _write(tmp_path / "bad.yaml", sweep | {"set": {"planner.solver_options": [BAD_OPTIONS]}})
    argv = ["sweep", bad, "--scheduler", dask_scheduler, "--out", str(tmp_path / "sw2"), "-q"]
    code, stdout, err = _main(capsys, *argv)
    assert code == 1 and "2 cell(s) raised" in err
    assert set(read_results(tmp_path / "sw2")["status"]) == {"error"}


def test_cli_bad_sweep_exits_2_before_any_work(tmp_path, capsys, monkeypatch) -> None:
    _no_work(monkeypatch)
    path = _write(tmp_path / "s.yaml", {"scenarios": ["small"], "methods": ["adoc"], "seed": [0]})
    out = tmp_path / "out"
    code, _, err = _main(capsys, "sweep", path, "--out", str(out))
    assert code == 2 and "seed: unknown key (did you mean 'seeds'?)" in err
    assert not out.exists()
    code, _, err = _main(capsys, "sweep", str(tmp_path / "missing.yaml"), "--out", str(out))
    assert code == 2 and "not found" in err
    code, _, err = _main(capsys, "report", str(tmp_path))
    assert code == 2 and "holds no sweep results" in err


def test_table1_benchmark_script_runs_as_a_sweep(dask_scheduler, scenario_dir, tmp_path) -> None:
    import json

    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)
    argv = [sys.executable, str(ROOT / "benchmarks" / "table1.py")]
    argv += ["--scenario", str(scenario_dir / "free.yaml"), "--seeds", "1", "--robots", "10"]
    argv += ["--solver", "emd", "--max-steps", "40", "--scheduler", dask_scheduler]
    argv += ["--out", str(tmp_path / "t1"), "--json", str(tmp_path / "t1.json")]
    proc = subprocess.run(
        argv, capture_output=True, text=True, timeout=300, env=dict(os.environ, PYTHONPATH=path)
    )
    assert proc.returncode == 0, proc.stderr
    assert "| adoc |" in proc.stdout and "T/SPP" in proc.stdout
    data = json.loads((tmp_path / "t1.json").read_text())
    assert set(data["medians"]) == {"adoc", "pdf-apf", "sapf", "spp"}
    assert data["ratios_to_spp"]["spp"]["steps"] in (1.0, None)
    assert (tmp_path / "t1" / "report" / "report.md").is_file()
