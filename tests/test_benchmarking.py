"""Tests for adoc_cvx.benchmarking: the paper-size instance generator and the solver-swap
benchmark's output (table, JSON written atomically, gaps to the exact method)."""

from __future__ import annotations

import json
import sys

import numpy as np
import ot
import pytest

from adoc_cvx.bench import make_step_instance, run_solver_benchmark
from adoc_cvx.ot import w2_squared


def test_instance_has_paper_geometry_and_threshold() -> None:
    inst = make_step_instance(6, seed=1)
    assert inst.stage_cost.shape == (6, 323) and inst.cost_to_go.shape == (323, 3)
    # collocation means (xi - 0.5, zeta - 0.5) on the 20 x 16 km grid, covariance 0.5 I (62)
    coll = inst.node_means[:320]
    assert set(map(tuple, coll)) == {(x - 0.5, y - 0.5) for x in range(1, 21) for y in range(1, 17)}
    np.testing.assert_array_equal(
        inst.node_covariances[:320], np.tile(0.5 * np.eye(2), (320, 1, 1))
    )
    np.testing.assert_array_equal(inst.node_means[320:], inst.goal.means)
    # a pair is allowed exactly when W2 < d_th = 4 (checked with POT's Bures-Wasserstein)
    rng = np.random.default_rng(0)
    for i, j in zip(rng.integers(0, 6, 200), rng.integers(0, 323, 200), strict=True):
        w2 = float(
            ot.gaussian.bures_wasserstein_distance(
                inst.current.means[i],
                inst.node_means[j],
                inst.current.covariances[i],
                inst.node_covariances[j],
            )
        )
        if abs(w2 - 4.0) > 1e-6:
            assert np.isfinite(inst.stage_cost[i, j]) == (w2 < 4.0)


def test_cost_to_go_satisfies_bellman_equations() -> None:
    inst = make_step_instance(60, seed=3)
    means, covs = inst.node_means, inst.node_covariances
    n = means.shape[0]
    w2 = w2_squared(means, covs, means, covs)
    is_goal = np.arange(n) >= 320
    # recompute the edge costs (42) from the stage costs: the obstacle term of node i is
    # stage - W2^2 for any current component that may move to i
    diff = inst.stage_cost - w2_squared(
        inst.current.means, inst.current.covariances, means, covs
    )  # inf where the move is forbidden
    obstacle = diff.min(axis=0)
    edge_ok = (w2 < 16.0) & ~np.eye(n, dtype=bool)
    known = np.isfinite(obstacle)
    assert known.sum() > 100
    for goal in range(3):
        ctg = inst.cost_to_go[:, goal]
        assert ctg[320 + goal] == 0.0
        via = np.where(
            edge_ok, w2 + np.where(is_goal[None, :], 0.0, obstacle[:, None]) + ctg[None, :], np.inf
        )
        best = via.min(axis=1)
        rows = known & (np.arange(n) != 320 + goal)  # nodes whose obstacle term we know
        np.testing.assert_allclose(ctg[rows], best[rows], rtol=1e-12)


def test_quick_benchmark_writes_json_and_table(tmp_path) -> None:
    lines: list[str] = []
    path = tmp_path / "out" / "bench.json"
    result = run_solver_benchmark(
        quick=True,
        json_path=str(path),
        repeats=1,
        echo=lines.append,
        sizes=(4,),
        solvers=("CLARABEL",),
    )
    on_disk = json.loads(path.read_text())
    assert on_disk == json.loads(json.dumps(result))
    assert [p.name for p in path.parent.iterdir()] == ["bench.json"]  # no temp file left
    lp = {row["solver"]: row for row in result["lp48"]}
    assert set(lp) == {"CLARABEL", "emd"}
    assert lp["CLARABEL"]["status"] == "optimal" and lp["CLARABEL"]["max_rel_gap"] < 1e-6
    assert lp["emd"]["max_rel_gap"] == 0.0
    assert all(row["n_now"] == 4 and row["n_nodes"] == 323 for row in result["lp48"])
    wg = result["wg17"]
    assert {(r["n_a"], r["solver"]) for r in wg} == {
        (n, s) for n in (4, 50) for s in ("CLARABEL", "emd")
    }
    assert all(r["max_rel_gap"] < 1e-6 for r in wg)
    assert result["w2_squared"]["pairs"] == "323x323" and result["w2_squared"]["median_ms"] > 0
    text = "\n".join(lines)
    assert "LP (48)" in text and "WG metric (17)" in text and "CLARABEL" in text


def test_benchmark_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="repeats must be at least 1"):
        run_solver_benchmark(quick=True, json_path=None, repeats=0, echo=lambda s: None)
    with pytest.raises(ValueError, match="installed solvers"):
        run_solver_benchmark(
            quick=True, json_path=None, repeats=1, echo=lambda s: None, solvers=("NOPE",)
        )


def _run_script():
    import importlib.util
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "benchmarks" / "run.py"
    spec = importlib.util.spec_from_file_location("run_benchmark", script)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # so that worker processes can unpickle its functions
    spec.loader.exec_module(module)
    return module


def test_against_times_this_tree_and_a_revision_side_by_side() -> None:
    """``benchmarks/run.py --against``: the committed HEAD runs the same steps as this tree
    (the same metrics), each tree's controller time is part of its run, and the ratios are
    to this tree's run of the same round."""
    bench = _run_script()
    out = bench.inprocess_timings(["HEAD"], "small", 1, max_steps=15)
    this, head = out["trees"]["this tree"], out["trees"]["HEAD"]
    assert this["wall_ratio_to_this_tree"] == 1.0
    assert this["control_per_step_ratio_to_this_tree"] == 1.0
    for tree in (this, head):
        assert tree["metrics"]["steps"] == 15
        assert 0 < tree["control_s"] < tree["wall_s"]
        assert tree["control_ms_per_step"] > 0
    assert len(out["probe_s"]) == 1
    with pytest.raises(ValueError, match="no-such-revision"):
        bench.inprocess_timings(["no-such-revision"], "small", 1, max_steps=5)


def test_queue_runs_compare_delay_pricing_off_from_the_start_and_triggered() -> None:
    """``--queues``: one row per scenario x seed x mode, in that order; the triggered row is
    the sized scenario's own run (the same T and D as running it directly), which within 40
    steps (under the trigger's 100-step window) prices nothing, as the off row."""
    module = _run_script()
    rows = module.queue_runs(["small"], 120, [0, 1], max_steps=40, workers=2)
    assert [(r["seed"], r["mode"], r["pricing_from_step"]) for r in rows] == [
        (seed, mode, 0 if mode == "from the first step" else None)
        for seed in (0, 1)
        for mode in ("off", "from the first step", "triggered")
    ]
    assert [r["delay_levels"] for r in rows[:3]] == [0.0, 0.5, 0.5]
    assert [r["delay_trigger"] for r in rows[:3]] == [0.45, 0.0, 0.45]
    assert all(r["robots"] == 120 and r["steps"] == 40 for r in rows)
    assert all(r["swept_collisions"] == 0 and r["control_ms_per_step"] > 0 for r in rows)
    from adoc_cvx.api import run
    from adoc_cvx.config import load_config, with_overrides

    sized = module._sized(load_config("small"), 120, "CLARABEL", "density")
    direct = run(module._with_max_steps(with_overrides(sized, seed=1), 40)).metrics
    for row in (rows[3], rows[5]):
        assert row["steps"] == direct["steps"]
        assert row["mean_distance_km"] == direct["mean_distance_km"]


def test_part_timings_nest_restore_and_repeat_the_same_run() -> None:
    """``benchmarks/parts.py``: the parts of a short run, each counted once per call; the
    nested ones within their parents; the wrapped functions restored afterwards; repeated
    runs are the same run."""
    import importlib.util
    from pathlib import Path

    import adoc_cvx.sim.loop as loop
    from adoc_cvx.control import TransportController

    script = Path(__file__).resolve().parents[1] / "benchmarks" / "parts.py"
    spec = importlib.util.spec_from_file_location("parts_benchmark", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    before = (loop.enforce_safety, TransportController.step)
    out = module.part_timings("small", 2, max_steps=12)
    assert (loop.enforce_safety, TransportController.step) == before
    parts = out["parts"]
    assert out["same_positions"] and out["steps"] == 12 and len(out["runs_s"]) == 2
    for name in ("target", "planner", "scouts", "control", "mapping", "safety", "arrival"):
        assert parts[name]["calls"] == 12, name
    assert parts["set_up"]["calls"] == parts["metrics"]["calls"] == 1
    assert parts["lp"]["calls"] == parts["replans"]["calls"] >= 1
    for inner, outer in (
        ("lp", "replans"),
        ("planner", "target"),
        ("scouts", "target"),
        ("control_dijkstra_rows", "control"),
        ("sensing", "mapping"),
    ):
        assert parts[inner]["seconds"] <= parts[outer]["seconds"], (inner, outer)
    top = ("set_up", "target", "control", "mapping", "safety", "arrival", "metrics")
    assert sum(parts[n]["seconds"] for n in top) <= out["run_s"] * 1.001


def test_the_control_reference_is_the_law_with_its_fields_at_that_revision() -> None:
    """``benchmarks/control.py --reference``: the law, its distance fields and its
    projection are loaded from the revision (other classes than the current ones), the
    package's modules are left as they were, and on the same inputs the reference at HEAD
    moves the robots as this tree does."""
    import importlib.util
    from pathlib import Path

    import adoc_cvx.control.geodesic_fields as geodesic_fields
    import adoc_cvx.control.transport_law as transport_law
    from adoc_cvx.control import APFParams, TransportController

    script = Path(__file__).resolve().parents[1] / "benchmarks" / "control.py"
    spec = importlib.util.spec_from_file_location("control_benchmark", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    before = {name: sys.modules[name] for name in module._module_names()}
    reference = module.reference_law("HEAD")
    assert {name: sys.modules[name] for name in module._module_names()} == before
    assert reference is not TransportController
    law, ref = TransportController(APFParams()), reference(APFParams())
    grid = module.paper_like_map()
    rng = np.random.default_rng(0)
    p = rng.uniform((0.5, 0.5), (5.5, 15.5), size=(200, 2))
    p = p[~grid.is_occupied(p)]
    for k in range(4):
        target = module.moving_plan(k)
        ours, theirs = law.step(p, grid, target_pdf=target), ref.step(p, grid, target_pdf=target)
        np.testing.assert_array_equal(ours.new_positions, theirs.new_positions)
        p = ours.new_positions
    assert type(ref._fields) is not geodesic_fields.GeodesicFields
    assert type(ref._fields).__module__ == geodesic_fields.__name__
    assert transport_law.TransportController is TransportController
