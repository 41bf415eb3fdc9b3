"""Tests for adoc_cvx.viz.workers: figures drawn in forked processes."""

from __future__ import annotations

import contextlib
import sys
import time

import numpy as np
import pytest

from adoc_cvx.viz import FigureJob, FigureWorkers, render_figure

FORKS = sys.platform.startswith("linux")


def _series_job(n: int, cost: float = 1.0) -> FigureJob:
    steps = np.arange(n)
    return FigureJob(
        "plot_time_series", (steps, 1.0 / (1.0 + steps), steps / n), {"dt": 0.01}, cost=cost
    )


def test_unknown_plot_function_is_rejected_with_its_name() -> None:
    with pytest.raises(ValueError, match="'plot_nothing'"):
        FigureJob("plot_nothing")


def test_negative_process_count_is_rejected() -> None:
    with pytest.raises(ValueError, match="processes must be >= 0, got -1"):
        FigureWorkers(-1)


def test_workers_return_every_figure_in_order_and_equal_to_drawing_here() -> None:
    jobs = {f"f{n}.png": _series_job(n, cost=float(n)) for n in (3, 9, 5, 7, 4)}
    with FigureWorkers(2) as workers:
        assert workers.processes == (2 if FORKS else 0)
        images = workers.submit(jobs).result()
        # a second batch on the same workers
        again = workers.submit({"g.png": _series_job(6)}).result()
    assert list(images) == list(jobs)
    for name, job in jobs.items():
        assert images[name] == render_figure(job)
    assert again["g.png"] == render_figure(_series_job(6))


def test_an_error_in_a_worker_is_raised_in_the_caller() -> None:
    bad = FigureJob("plot_time_series", ([0, 1], [1.0], [0.0, 1.0]), {"dt": 0.01})
    with FigureWorkers(1) as workers:
        pending = workers.submit({"ok.png": _series_job(3), "bad.png": bad})
        with pytest.raises(ValueError, match="equal length"):
            pending.result()


def _running(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (Linux /proc)."""
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except FileNotFoundError:
        return False


def _all_stopped(pids, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while any(_running(p) for p in pids):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


@pytest.mark.skipif(not FORKS, reason="figure workers fork only on Linux")
@pytest.mark.parametrize("failing", [False, True])
def test_every_worker_process_stops_when_the_workers_are_left(failing) -> None:
    jobs = {"a.png": _series_job(50), "b.png": _series_job(60)}
    with pytest.raises(KeyboardInterrupt) if failing else contextlib.nullcontext():
        with FigureWorkers(2) as workers:
            workers.submit(jobs)  # two processes, a different one for each job
            pids = workers.ready()
            if failing:
                raise KeyboardInterrupt
    assert workers.processes == 0
    assert len(set(pids.values())) == 2
    assert _all_stopped(pids.values())


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="workers fork on Linux")
def test_a_batch_submitted_while_another_is_drawn_goes_to_the_less_loaded_worker() -> None:
    """Each worker is expected busy for the costs submitted to it (from when it is free):
    a second batch goes to the worker the first one loaded less, and collecting every
    batch of a worker frees it; the bytes are those drawn here."""
    from dataclasses import replace

    with FigureWorkers(2) as workers:
        start = time.monotonic()
        first = workers.submit(
            {
                "a.png": replace(_series_job(50), cost=100.0),
                "b.png": replace(_series_job(60), cost=20.0),
            }
        )
        busy = [t - start for t in workers._free_at]
        assert sorted(busy) == pytest.approx([20.0, 100.0], abs=1.0)
        light = busy.index(min(busy))
        second = workers.submit({"c.png": replace(_series_job(70), cost=50.0)})
        assert workers._free_at[light] - start == pytest.approx(70.0, abs=1.0)
        images = {**first.result(), **second.result()}
        assert max(workers._free_at) <= time.monotonic()
    assert images["c.png"] == render_figure(_series_job(70))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="workers fork on Linux")
def test_a_job_drawn_long_ago_does_not_hold_its_worker() -> None:
    """A batch submitted and left uncollected (the CLI's Fig. 1, collected at the end)
    holds its worker only for its cost: a batch submitted after that is shared between
    both workers, longest first (counting uncollected costs would put both on the other
    worker)."""
    from dataclasses import replace

    with FigureWorkers(2) as workers:
        early = workers.submit({"a.png": replace(_series_job(50), cost=0.5)})
        time.sleep(0.6)  # longer than its cost: it holds the worker no more
        late = workers.submit(
            {
                "b.png": replace(_series_job(60), cost=0.3),
                "c.png": replace(_series_job(70), cost=0.2),
            }
        )
        assert len(late._connections) == 2  # one job to each worker
        images = {**early.result(), **late.result()}
    assert images["b.png"] == render_figure(_series_job(60))
