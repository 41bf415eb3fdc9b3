"""The metric parts computed beside the run (adoc_cvx.sim.background): the same metrics to
the bit with an executor as without, what is submitted when, and a failed job recomputed."""

from __future__ import annotations

import math
import os
import signal
import sys
from concurrent.futures import Executor, Future, ThreadPoolExecutor

import numpy as np
import pytest
from _scenarios import free_scenario

from adoc_cvx.api import simulate
from adoc_cvx.config import load_config
from adoc_cvx.ot import GMM
from adoc_cvx.sim import background, planned_distance_km, summarize
from adoc_cvx.sim.background import MetricWork, forked_executor, nearest_in_frames
from adoc_cvx.sim.metrics import Precomputed, oracle_bound_or_none
from adoc_cvx.sim.oracle import OracleBound
from adoc_cvx.world import OccupancyGrid

TIMING_KEYS = {"solution_time_s", "timings_s", "planning_time_by_part_s"}


class RecordingExecutor(ThreadPoolExecutor):
    """A one-thread executor that records the name of each function submitted to it."""

    def __init__(self) -> None:
        super().__init__(1)
        self.submitted: list[str] = []

    def submit(self, fn, /, *args, **kwargs):
        self.submitted.append(fn.__name__)
        return super().submit(fn, *args, **kwargs)


class FailingExecutor(Executor):
    """Every job fails (as when the worker process is lost)."""

    def __init__(self) -> None:
        self.submitted = 0

    def submit(self, fn, /, *args, **kwargs):
        self.submitted += 1
        future: Future = Future()
        future.set_exception(RuntimeError("the worker is gone"))
        return future


@pytest.fixture(scope="module")
def config():
    # 30 robots with bodies (separations counted) over ~70 steps
    return load_config(free_scenario("background", robots={"count": 30, "radius": 0.01}))


@pytest.fixture(scope="module")
def inline_run(config):
    return simulate(config)


def _same_run(a, b) -> None:
    assert np.array_equal(a.positions, b.positions)
    assert np.array_equal(a.planned_distance_series, b.planned_distance_series)
    keys = set(a.metrics) - TIMING_KEYS
    assert keys == set(b.metrics) - TIMING_KEYS
    for key in keys:
        x, y = a.metrics[key], b.metrics[key]
        same = x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
        assert same, (key, x, y)


def test_an_executor_gives_the_same_metrics_to_the_bit_and_gets_every_part(
    config, inline_run, monkeypatch
) -> None:
    """With chunks of 5 steps (several jobs, a partial last one) every metric, the planned
    distance series and the trajectory equal the inline run's; the executor got the oracle
    once, at the start, and planned-length and frame jobs covering the whole run."""
    monkeypatch.setattr(background, "CHUNK_STEPS", 5)
    with RecordingExecutor() as executor:
        run = simulate(config, executor=executor)
    _same_run(run, inline_run)
    steps = run.metrics["steps"]
    assert steps > 20 and run.metrics["separation_violations"] >= 0
    assert executor.submitted[0] == "oracle_bound_or_none"
    assert executor.submitted.count("oracle_bound_or_none") == 1
    assert executor.submitted.count("nearest_in_frames") == math.ceil((steps + 1) / 5)
    assert executor.submitted.count("planned_step_lengths") >= 2
    assert math.isfinite(run.metrics["oracle_distance_km"])
    assert run.metrics["planned_distance_km"] > 0


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the worker forks on Linux")
def test_the_forked_executor_gives_the_same_metrics_and_ignores_ctrl_c(config, inline_run) -> None:
    """The CLI's executor (one forked process): the same run; a SIGINT sent to its worker
    (a Ctrl-C reaches the whole process group) leaves it working."""
    with forked_executor() as executor:
        (pid,) = list(executor._processes)
        os.kill(pid, signal.SIGINT)
        assert executor.submit(int, "7").result(timeout=30) == 7
        run = simulate(config, executor=executor)
    _same_run(run, inline_run)


def test_jobs_the_executor_failed_are_computed_again_inline(
    config, inline_run, monkeypatch
) -> None:
    monkeypatch.setattr(background, "CHUNK_STEPS", 5)
    executor = FailingExecutor()
    run = simulate(config, executor=executor)
    assert executor.submitted > 10
    _same_run(run, inline_run)


def test_a_world_with_events_computes_its_oracle_at_the_end(config, inline_run) -> None:
    """With an obstacle event the final truth is not known at step 0: no oracle job (the
    other parts still go to the executor), and the metrics equal the inline run's."""
    event = {"step": 150, "add": [{"circle": [0.3, 0.3, 0.1]}]}  # far from the robots
    data = free_scenario("background-events", robots={"count": 30, "radius": 0.01})
    data["obstacles"] = {"truth": [], "prior": [], "events": [event]}
    with_events = load_config(data)
    with RecordingExecutor() as executor:
        run = simulate(with_events, executor=executor)
    assert "oracle_bound_or_none" not in executor.submitted
    assert "nearest_in_frames" in executor.submitted
    _same_run(run, simulate(with_events))


def _gmm(x: float) -> GMM:
    return GMM([0.5, 0.5], [[x, 0.0], [x, 1.0 + 0.1 * x]], [np.eye(2) * 0.1, np.eye(2) * 0.2])


@pytest.mark.parametrize("with_executor", [False, True])
def test_planned_lengths_are_the_running_planned_distance(with_executor, monkeypatch) -> None:
    """The total and the values at the marks are ``planned_distance_km`` of the distinct
    targets so far (from the initial PDF); a target repeated (the same object) adds
    nothing; a step without a target neither."""
    monkeypatch.setattr(background, "CHUNK_STEPS", 3)
    initial = _gmm(0.0)
    targets = [_gmm(1.0), None, _gmm(2.0), _gmm(3.5), _gmm(4.0), _gmm(6.0), _gmm(6.5)]
    targets.insert(3, targets[2])  # the same object twice in a row
    with ThreadPoolExecutor(1) as executor:
        work = MetricWork(executor if with_executor else None, initial)
        marks = []
        for target in targets:
            work.add_target(target)
            marks.append(work.planned_steps)
        total, series = work.planned_lengths(marks)
    distinct = [initial] + [
        t for i, t in enumerate(targets) if t is not None and t is not targets[i - 1]
    ]
    assert total == pytest.approx(planned_distance_km(distinct), rel=1e-12)
    expected = [planned_distance_km(distinct[: m + 1]) for m in marks]
    assert series == pytest.approx(expected, rel=1e-12)
    assert work.planned_steps == len(distinct) - 1 == 6 and work.last_target is targets[-1]


def test_precomputed_parts_only_where_their_inputs_hold() -> None:
    """No parts without an executor or when a robot was trapped (the metrics then leave it
    out); no oracle when the truth changed or it was never started."""
    grid = OccupancyGrid(np.zeros((10, 10), dtype=bool), 0.1)
    goal = _gmm(0.5)
    starts = np.array([[0.2, 0.2], [0.4, 0.3], [0.6, 0.5]])
    assert MetricWork(None, goal).precomputed(every_robot_free=True, truth_changed=False) is None
    with ThreadPoolExecutor(1) as executor:
        work = MetricWork(executor, goal)
        for frame in (starts, starts + 0.01):
            work.add_frame(frame)
        assert work.precomputed(every_robot_free=False, truth_changed=False) is None
        parts = work.precomputed(every_robot_free=True, truth_changed=False)
        assert parts.oracle is None  # never started
        assert np.array_equal(parts.nearest(1), nearest_in_frames((starts + 0.01)[None])[0])
        work.start_oracle(starts, goal, grid, speed=5.0, dt=0.01)
        assert work.precomputed(every_robot_free=True, truth_changed=True).oracle is None
        bound = work.precomputed(every_robot_free=True, truth_changed=False).oracle()
    assert bound == oracle_bound_or_none(starts, goal, grid, speed=5.0, dt=0.01)


def test_the_nearest_distances_of_frame_t_are_those_of_frame_t(monkeypatch) -> None:
    """Frames in chunks of 3 (the last one partial): ``nearest(t)`` is frame t's."""
    monkeypatch.setattr(background, "CHUNK_STEPS", 3)
    frames = np.random.default_rng(5).uniform(0, 1, size=(8, 6, 2))
    with ThreadPoolExecutor(1) as executor:
        work = MetricWork(executor, _gmm(0.0))
        for frame in frames:
            work.add_frame(frame)
        nearest = work.precomputed(every_robot_free=True, truth_changed=False).nearest
        for t, frame in enumerate(frames):
            assert np.array_equal(nearest(t), nearest_in_frames(frame[None])[0])


def test_nearest_in_frames_is_the_pairwise_minimum() -> None:
    rng = np.random.default_rng(3)
    frames = rng.uniform(0, 1, size=(4, 25, 2))
    gaps = np.linalg.norm(frames[:, :, None] - frames[:, None, :], axis=-1)
    gaps[:, np.arange(25), np.arange(25)] = np.inf
    assert np.allclose(nearest_in_frames(frames), gaps.min(axis=2), rtol=1e-14, atol=0)


def test_summarize_takes_its_precomputed_parts() -> None:
    """A precomputed oracle bound and nearest distances are what the metrics report (here
    made-up values that the trajectory itself would not give)."""
    grid = OccupancyGrid(np.zeros((10, 10), dtype=bool), 0.1)
    traj = np.array([[[0.2, 0.2], [0.8, 0.8]], [[0.25, 0.2], [0.8, 0.75]]])
    fake = OracleBound(
        distance_km=0.5,
        longest_km=0.6,
        steps=12,
        n_robots=2,
        n_matched=2,
        resolution=0.1,
        exact=True,
        relaxed_distance_km=0.5,
        relaxed_longest_km=0.6,
        method="made up",
    )
    parts = Precomputed(oracle=lambda: fake, nearest=lambda t: np.array([0.001, 0.5 + t]))
    out = summarize(
        traj, dt=0.01, truth=grid, goal=_gmm(0.5), speed=5.0, radius=0.01, precomputed=parts
    )
    assert out["oracle_distance_km"] == 0.5 and out["oracle_steps"] == 12
    assert out["time_ratio"] == 1 / 12
    assert out["min_separation_km"] == 0.001 and out["separation_violations"] == 1
    unreachable = Precomputed(oracle=lambda: None)
    out = summarize(traj, dt=0.01, truth=grid, goal=_gmm(0.5), speed=5.0, precomputed=unreachable)
    assert math.isnan(out["oracle_distance_km"]) and math.isnan(out["time_ratio"])
