"""Tests for adoc_cvx.io and RunResult.save/load: complete, atomic, round-tripping."""

from __future__ import annotations

import dataclasses
import json
import os
import stat
import sys

import numpy as np
import pytest

from adoc_cvx.api import RunResult, load_result, run
from adoc_cvx.config import config_to_dict, load_config
from adoc_cvx.io import (
    METRICS_FILE,
    REQUIRED_METRICS,
    TRAJECTORIES_FILE,
    atomic,
    atomic_write,
    atomic_write_files,
    load_run,
    results,
    save_run,
)

DATA_FILES = {"metrics.json", "trajectories.npz", "config.yaml", "replans.json"}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _strict_json(path) -> dict:
    """Parse ``path`` rejecting the non-standard constants NaN / Infinity."""

    def reject(name: str):
        raise ValueError(f"{path} holds the non-JSON constant {name}")

    return json.loads(path.read_text(), parse_constant=reject)


def _no_temp_files(directory) -> bool:
    return not [p for p in directory.rglob("*") if p.name.endswith(".tmp")]


@pytest.fixture(scope="module")
def small_result() -> RunResult:
    """ADOC on the built-in small scenario (a wall with a gap and an unseen obstacle)."""
    return run("small", solver="emd", robots=30)


def test_metrics_json_holds_every_required_key_as_strict_json(small_result, tmp_path) -> None:
    small_result.save(tmp_path, figures=False)
    assert {p.name for p in tmp_path.iterdir()} == DATA_FILES
    metrics = _strict_json(tmp_path / METRICS_FILE)
    assert set(REQUIRED_METRICS) <= set(metrics)
    for key in (
        "method",
        "steps",
        "solution_time_s",
        "mean_distance_km",
        "mean_energy_j_per_kg",
        "success",
        "arrived_fraction",
        "obstacle_collisions",
        "min_separation_km",
        "final_wg_distance",
        "replans",
    ):
        assert key in metrics, key
    assert metrics["method"] == "adoc" and metrics["status"] == small_result.status
    assert metrics["steps"] == small_result.positions.shape[0] - 1
    assert metrics["replans"] == len(_strict_json(tmp_path / "replans.json")) >= 2


def test_save_load_round_trip(small_result, tmp_path) -> None:
    small_result.save(tmp_path, figures=False)
    loaded = RunResult.load(tmp_path)
    sim, back = small_result.sim, loaded.sim
    assert loaded.config is None and loaded.config_yaml == small_result.config_yaml
    assert back.metrics == sim.metrics
    assert (back.method, back.status, back.message) == (sim.method, sim.status, sim.message)
    np.testing.assert_array_equal(back.positions, sim.positions)
    np.testing.assert_array_equal(back.series_steps, sim.series_steps)
    np.testing.assert_array_equal(back.wg_distance_series, sim.wg_distance_series)
    np.testing.assert_array_equal(back.arrived_series, sim.arrived_series)
    # planned PDFs: same steps, same components, bit for bit
    assert len(sim.planned_pdfs) > 0
    assert [s for s, _ in back.planned_pdfs] == [s for s, _ in sim.planned_pdfs]
    for (_, a), (_, b) in zip(back.planned_pdfs, sim.planned_pdfs, strict=True):
        np.testing.assert_array_equal(a.weights, b.weights)
        np.testing.assert_array_equal(a.means, b.means)
        np.testing.assert_array_equal(a.covariances, b.covariances)
    # map snapshots (step 0, every replan, the end), truth and prior
    assert [s for s, _ in back.map_snapshots] == [s for s, _ in sim.map_snapshots]
    assert len(sim.map_snapshots) == sim.metrics["replans"] + 2
    for (_, a), (_, b) in zip(back.map_snapshots, sim.map_snapshots, strict=True):
        np.testing.assert_array_equal(a.occupied, b.occupied)
        assert (a.resolution, tuple(a.origin)) == (b.resolution, tuple(b.origin))
    # the learned map changed between the first and the last snapshot
    assert not np.array_equal(back.map_snapshots[0][1].occupied, back.map_snapshots[-1][1].occupied)
    np.testing.assert_array_equal(back.truth.occupied, sim.truth.occupied)
    np.testing.assert_array_equal(back.prior.occupied, sim.prior.occupied)
    assert len(back.replan_records) == len(sim.replan_records)
    assert load_result(tmp_path).metrics == sim.metrics


def test_config_yaml_loads_back_to_an_equal_config(small_result, tmp_path) -> None:
    small_result.save(tmp_path, figures=False)
    assert load_config(tmp_path / "config.yaml") == small_result.config
    assert load_config(tmp_path / "config.yaml").planner.solver == "emd"


def test_padded_pdfs_with_different_component_counts_round_trip(small_result, tmp_path) -> None:
    counts = {g.n_components for _, g in small_result.sim.planned_pdfs}
    assert len(counts) > 1  # the padding is exercised
    small_result.save(tmp_path, figures=False)
    with np.load(tmp_path / TRAJECTORIES_FILE) as data:
        assert data["planned_n_components"].tolist() == [
            g.n_components for _, g in small_result.sim.planned_pdfs
        ]
        assert data["positions"].shape == small_result.positions.shape
        assert data["maps"].dtype == bool and data["maps"].ndim == 3


def test_npz_deflates_the_maps_stores_the_numbers_and_is_reproducible(small_result, tmp_path):
    import zipfile

    small_result.save(tmp_path / "a", figures=False)
    small_result.save(tmp_path / "b", figures=False)
    first = (tmp_path / "a" / TRAJECTORIES_FILE).read_bytes()
    assert first == (tmp_path / "b" / TRAJECTORIES_FILE).read_bytes()  # no timestamps
    with zipfile.ZipFile(tmp_path / "a" / TRAJECTORIES_FILE) as archive:
        kinds = {m.filename: m.compress_type for m in archive.infolist()}
    assert kinds["maps.npy"] == kinds["truth.npy"] == zipfile.ZIP_DEFLATED
    assert kinds["positions.npy"] == kinds["map_origin.npy"] == zipfile.ZIP_STORED
    # numpy reads it as its own archive: the same arrays as numpy's compressed writer gives
    reference = tmp_path / "reference.npz"
    arrays = results._trajectory_arrays(small_result.sim)
    np.savez_compressed(reference, **arrays)
    with np.load(tmp_path / "a" / TRAJECTORIES_FILE) as ours, np.load(reference) as theirs:
        assert sorted(ours.files) == sorted(theirs.files) == sorted(arrays)
        for name in arrays:
            assert ours[name].dtype == theirs[name].dtype
            np.testing.assert_array_equal(ours[name], theirs[name])


def test_failure_while_serialising_leaves_no_file(small_result, tmp_path, monkeypatch) -> None:
    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(results, "npz_bytes", boom)
    out = tmp_path / "run"
    with pytest.raises(OSError, match="disk full"):
        small_result.save(out, figures=False)
    assert not out.exists() or list(out.iterdir()) == []


def test_failure_midway_keeps_the_previous_complete_run(small_result, tmp_path, monkeypatch):
    out = tmp_path / "run"
    small_result.save(out, figures=False)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    calls = {"n": 0}
    real_fsync = os.fsync

    def fsync(fd):  # the third staged file fails to reach the disk
        calls["n"] += 1
        if calls["n"] == 3:
            raise OSError("I/O error")
        real_fsync(fd)

    monkeypatch.setattr(atomic.os, "fsync", fsync)
    other_sim = dataclasses.replace(
        small_result.sim,
        positions=small_result.positions + 0.01,
        metrics={**small_result.metrics, "mean_distance_km": -1.0},
    )
    other = dataclasses.replace(small_result, sim=other_sim)
    with pytest.raises(OSError, match="I/O error"):
        other.save(out, figures=False)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert _no_temp_files(tmp_path)
    assert load_run(out)["metrics"] == small_result.metrics


def test_keyboard_interrupt_while_writing_leaves_no_temp_file(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(atomic.os, "replace", lambda *a: (_ for _ in ()).throw(KeyboardInterrupt()))
    with pytest.raises(KeyboardInterrupt):
        atomic_write_files(tmp_path, {"a.txt": b"1", "metrics.json": b"{}"}, last=METRICS_FILE)
    assert list(tmp_path.iterdir()) == []


def test_atomic_write_replaces_on_success_and_keeps_the_old_file_on_error(tmp_path) -> None:
    target = tmp_path / "sub" / "table.md"
    with atomic_write(target, "w") as fh:
        fh.write("first ±\n")
    assert target.read_text(encoding="utf-8") == "first ±\n"
    mode = stat.S_IMODE(target.stat().st_mode)
    mask = os.umask(0)
    os.umask(mask)
    assert mode == 0o666 & ~mask
    with pytest.raises(RuntimeError, match="half-way"), atomic_write(target, "w") as fh:
        fh.write("second, partial")
        raise RuntimeError("half-way")
    assert target.read_text(encoding="utf-8") == "first ±\n"
    assert [p.name for p in target.parent.iterdir()] == ["table.md"]
    with pytest.raises(ValueError, match="mode"), atomic_write(target, "a"):
        pass


def test_atomic_write_files_removes_the_stale_marker_and_writes_it_last(tmp_path) -> None:
    (tmp_path / METRICS_FILE).write_text('{"old": true}')
    paths = atomic_write_files(
        tmp_path, {METRICS_FILE: b'{"new": true}', "data.bin": b"\x00\x01"}, last=METRICS_FILE
    )
    assert list(paths) == ["data.bin", METRICS_FILE]
    assert json.loads((tmp_path / METRICS_FILE).read_text()) == {"new": True}
    with pytest.raises(ValueError, match="last="):
        atomic_write_files(tmp_path, {"x": b""}, last="metrics.json")


def test_atomic_write_json_round_trips_and_leaves_no_temp_file(tmp_path) -> None:
    target = tmp_path / "sub" / "bench.json"
    payload = {"median_ms": np.float64(1.5), "rows": [1, 2]}
    assert atomic.atomic_write_json(target, payload, default=float) == target
    assert json.loads(target.read_text(encoding="utf-8")) == {"median_ms": 1.5, "rows": [1, 2]}
    assert target.read_text(encoding="utf-8").endswith("}\n")
    with pytest.raises(TypeError):  # not serialisable: the earlier file stays
        atomic.atomic_write_json(target, {"x": object()})
    assert json.loads(target.read_text(encoding="utf-8"))["rows"] == [1, 2]
    assert [p.name for p in target.parent.iterdir()] == ["bench.json"]


def test_atomic_write_files_syncs_every_file_before_any_rename(tmp_path, monkeypatch) -> None:
    events: list[tuple[str, int]] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        events.append(("fsync", os.fstat(fd).st_ino))
        real_fsync(fd)

    def replace(src, dst):
        events.append(("replace", os.stat(src).st_ino))
        real_replace(src, dst)

    monkeypatch.setattr(atomic.os, "fsync", fsync)
    monkeypatch.setattr(atomic.os, "replace", replace)
    files = {METRICS_FILE: b"{}", "a.bin": b"1", "b.bin": b"2"}
    atomic_write_files(tmp_path, files, last=METRICS_FILE)
    inode = {name: (tmp_path / name).stat().st_ino for name in files}
    first_rename = next(i for i, (kind, _) in enumerate(events) if kind == "replace")
    assert {("fsync", inode[name]) for name in files} <= set(events[:first_rename])
    renames = [ino for kind, ino in events if kind == "replace"]
    assert renames == [inode["a.bin"], inode["b.bin"], inode[METRICS_FILE]]
    if os.name == "posix":  # the directory is synced before the marker's rename and after it
        directory = ("fsync", tmp_path.stat().st_ino)
        marker_at = events.index(("replace", inode[METRICS_FILE]))
        assert directory in events[first_rename:marker_at]
        assert directory in events[marker_at + 1 :]


def test_non_finite_metrics_are_written_as_null(tmp_path) -> None:
    data = config_to_dict(load_config("small"))
    data["robots"]["count"], data["time"]["max_steps"] = 1, 10
    data["planner"]["solver"] = "emd"
    single = run(data)
    assert single.metrics["min_separation_km"] == float("inf")
    single.save(tmp_path, figures=False)
    assert _strict_json(tmp_path / METRICS_FILE)["min_separation_km"] is None


def test_incomplete_directory_is_refused(tmp_path) -> None:
    (tmp_path / TRAJECTORIES_FILE).write_bytes(b"")
    with pytest.raises(FileNotFoundError, match="metrics.json"):
        load_run(tmp_path)


def test_save_run_requires_the_metric_keys(small_result, tmp_path) -> None:
    metrics = dict(small_result.metrics)
    del metrics["final_wg_distance"]
    broken = dataclasses.replace(small_result.sim, metrics=metrics)
    with pytest.raises(ValueError, match="final_wg_distance"):
        save_run(broken, small_result.config_yaml, tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_figures_are_written_and_stale_ones_removed(small_result, tmp_path) -> None:
    small_result.save(tmp_path, figures=True)
    figures = {
        "trajectories.png",
        "time_series.png",
        "distances.png",
        "fig1_scenario.png",
        "fig2_snapshots.png",
    }
    assert {p.name for p in tmp_path.iterdir()} == DATA_FILES | figures
    for name in figures:
        assert (tmp_path / name).read_bytes()[:8] == PNG_SIGNATURE
    # re-saving without figures leaves no figure of the earlier save behind
    small_result.save(tmp_path, figures=False)
    assert {p.name for p in tmp_path.iterdir()} == DATA_FILES


def test_a_loaded_result_draws_its_figures(small_result, tmp_path) -> None:
    import matplotlib.pyplot as plt

    small_result.save(tmp_path, figures=False)
    loaded = RunResult.load(tmp_path)
    for make in (
        loaded.plot_trajectories,
        loaded.plot_time_series,
        loaded.plot_snapshots,
        loaded.plot_distances,
    ):
        fig = make()
        assert fig.axes
        plt.close(fig)
    with pytest.raises(ValueError, match="configuration"):
        loaded.plot_scenario()


def test_figures_drawn_by_worker_processes_are_the_same_files(small_result, tmp_path) -> None:
    from adoc_cvx.viz import FigureWorkers, save_figure

    with FigureWorkers(2) as workers:
        assert workers.processes == (2 if sys.platform.startswith("linux") else 0)
        small_result.save(tmp_path / "workers", workers=workers)
    small_result.save(tmp_path / "here")
    names = {p.name for p in (tmp_path / "here").iterdir()}
    assert {p.name for p in (tmp_path / "workers").iterdir()} == names
    for name in names:
        assert (tmp_path / "workers" / name).read_bytes() == (tmp_path / "here" / name).read_bytes()
    # and the bytes are what save_figure writes to a file name
    save_figure(small_result.plot_trajectories(), tmp_path / "direct.png")
    direct = (tmp_path / "direct.png").read_bytes()
    assert direct == (tmp_path / "workers" / "trajectories.png").read_bytes()
