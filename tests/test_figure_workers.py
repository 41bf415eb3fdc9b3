"""Tests for adoc_cvx.viz.workers: figures drawn in forked processes."""

from __future__ import annotations

import sys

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


def test_leaving_on_an_exception_stops_the_workers() -> None:
    with pytest.raises(KeyboardInterrupt), FigureWorkers(2) as workers:
        processes = [p for p, _ in workers._workers]
        workers.submit({"a.png": _series_job(50), "b.png": _series_job(60)})
        raise KeyboardInterrupt
    assert workers.processes == 0
    assert not any(p.is_alive() for p in processes)
