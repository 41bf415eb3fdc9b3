"""The metric parts a run computes as it goes, inline or beside it in an executor.

Three parts of a run's metrics feed nothing back into the run: the oracle bound (of the
first frame, the goal and the true map), the planned PDF's step lengths
(:func:`~adoc_cvx.sim.plan_length.planned_step_km`) and each frame's nearest-robot distances
(:func:`~adoc_cvx.sim.separations.nearest_other_distance`). :class:`MetricWork` computes the
planned lengths inline as the run goes and leaves the other two to
:func:`~adoc_cvx.sim.metrics.summarize` at the end; given an executor
(``simulate(..., executor=...)``; ``adoc-cvx run`` passes one forked process, the core the
simulation leaves idle), it submits all three as the run goes, a chunk of steps per job, and
collects them at its end.

Either way the metrics are the same to the bit: each part is the same pure function of the
same inputs, and the planned length is summed term by term in step order. The oracle is
submitted at step 0 only for a world without events, and its result used only if no robot
was trapped, when its inputs are indeed the first frame and the step-0 true map; the
nearest-robot distances are used only if no robot was trapped (the metrics then see every
robot). A job that fails in the executor (a lost worker process, say) is computed again
inline at the end, so an error of the computation itself is raised there, after the run.

Decisions (docs/decisions.md, "io, api and CLI"):

* metric parts computed beside the run
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from itertools import accumulate
from typing import Any

import numpy as np

from adoc_cvx.ot import GMM
from adoc_cvx.sim.metrics import Precomputed, oracle_bound_or_none
from adoc_cvx.sim.plan_length import planned_step_lengths
from adoc_cvx.sim.separations import nearest_other_distance
from adoc_cvx.world import OccupancyGrid

__all__ = ["MetricWork", "nearest_in_frames", "forked_executor"]

#: Steps (planned lengths, frames) per job handed to the executor.
CHUNK_STEPS = 64


def nearest_in_frames(frames: np.ndarray) -> np.ndarray:
    """:func:`~adoc_cvx.sim.separations.nearest_other_distance` of each frame.

    Parameters
    ----------
    frames : ndarray, shape (F, N, 2)
        N >= 2.

    Returns
    -------
    ndarray, shape (F, N)
    """
    return np.stack([nearest_other_distance(frame) for frame in frames])


#: Niceness added to the worker process of :func:`forked_executor`: where it competes with
#: the figure workers (their warm-up, at the start of a run) they go first.
BACKGROUND_NICENESS = 10


def lower_priority() -> None:
    """Ignore Ctrl-C (the run's to handle) and add :data:`BACKGROUND_NICENESS`."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with contextlib.suppress(OSError):  # a platform without nice
        os.nice(BACKGROUND_NICENESS)


@contextlib.contextmanager
def forked_executor() -> Iterator[Executor | None]:
    """One worker process, forked now (so before any thread of the caller's exists, and
    after its imports), for ``simulate(..., executor=...)``; ``None`` where ``fork`` is not
    the safe default (only Linux forks here). It ignores Ctrl-C, which the run handles, and
    runs at a lower priority (:func:`lower_priority`)."""
    if not sys.platform.startswith("linux"):
        yield None
        return
    sys.stdout.flush()
    sys.stderr.flush()
    context = multiprocessing.get_context("fork")
    executor = ProcessPoolExecutor(1, mp_context=context, initializer=lower_priority)
    try:
        executor.submit(int).result()  # fork the worker now
        yield executor
    finally:  # jobs not started (a run left on an error) are dropped
        executor.shutdown(wait=True, cancel_futures=True)


class _Job:
    """``function(*args, **kwargs)``: submitted to an executor, or run now without one."""

    def __init__(
        self, executor: Executor | None, function: Callable[..., Any], *args: Any, **kwargs: Any
    ) -> None:
        self._call = (function, args, kwargs)
        self._future: Future | None = None
        self._value: Any = None
        self._done = False
        if executor is None:
            self._value, self._done = function(*args, **kwargs), True
        else:
            self._future = executor.submit(function, *args, **kwargs)

    def result(self) -> Any:
        """The value; a job the executor failed is computed again here (module notes)."""
        if not self._done:
            try:
                self._value = self._future.result()
            except Exception:  # noqa: BLE001 - recomputed inline: a real error raises there
                function, args, kwargs = self._call
                self._value = function(*args, **kwargs)
            self._done = True
        return self._value


class MetricWork:
    """The planned length, the oracle bound and the nearest-robot distances of one run.

    Parameters
    ----------
    executor : concurrent.futures.Executor or None
        Where the parts are computed (module notes); ``None``: the planned lengths inline,
        the rest by :func:`~adoc_cvx.sim.metrics.summarize`.
    initial : GMM
        The initial PDF, where the planned path starts.
    """

    def __init__(self, executor: Executor | None, initial: GMM) -> None:
        self._executor = executor
        self._initial = initial
        self.last_target: GMM | None = None  # the previous step's target PDF
        self._pairs: list[tuple[GMM, GMM]] = []  # planned steps not yet in a job
        self._planned: list[_Job] = []  # jobs of consecutive planned steps, in order
        self.planned_steps = 0  # planned steps so far (terms of the planned length)
        self._frames: list[np.ndarray] = []  # frames not yet in a job
        self._frame_jobs: list[_Job] = []  # CHUNK_STEPS frames each, in order
        self._oracle: _Job | None = None

    def start_oracle(
        self, starts: np.ndarray, goal: GMM, truth: OccupancyGrid, *, speed: float, dt: float
    ) -> None:
        """Submit the oracle bound of a world without events (nothing without an executor)."""
        if self._executor is not None:
            self._oracle = _Job(
                self._executor, oracle_bound_or_none, starts, goal, truth, speed=speed, dt=dt
            )

    def add_target(self, target: GMM | None) -> None:
        """The step's target PDF: the displacement from the previous one (the initial PDF
        before the first) is a planned step; an unchanged target adds none."""
        if target is None:
            return
        previous = self._initial if self.last_target is None else self.last_target
        if target is not previous:
            self._pairs.append((previous, target))
            self.planned_steps += 1
            if self._executor is None or len(self._pairs) == CHUNK_STEPS:
                self._flush_pairs()
        self.last_target = target

    def add_frame(self, frame: np.ndarray) -> None:
        """A recorded frame, shape (N, 2) (frame 0 first); kept by reference, not copied."""
        if self._executor is None or frame.shape[0] < 2:
            return
        self._frames.append(frame)
        if len(self._frames) == CHUNK_STEPS:
            self._flush_frames()

    def steps_done(self) -> None:
        """Submit what the last chunks hold (after the last step, before the figures are
        handed to their workers, so these jobs do not wait behind them)."""
        self._flush_pairs()
        self._flush_frames()

    def planned_lengths(self, marks: Sequence[int]) -> tuple[float, list[float]]:
        """The planned path length (km) after all steps and after the first ``m`` planned
        steps for each ``m`` of ``marks`` (non-decreasing): running sums in step order."""
        self._flush_pairs()
        terms = [term for job in self._planned for term in job.result()]
        running = [0.0, *accumulate(terms)]
        return running[-1], [running[m] for m in marks]

    def precomputed(self, *, every_robot_free: bool, truth_changed: bool) -> Precomputed | None:
        """The parts :func:`~adoc_cvx.sim.metrics.summarize` may take (module notes)."""
        if self._executor is None or not every_robot_free:
            return None
        self._flush_frames()
        oracle = None if self._oracle is None or truth_changed else self._oracle.result
        nearest = self._nearest if self._frame_jobs else None
        return Precomputed(oracle=oracle, nearest=nearest)

    def _nearest(self, t: int) -> np.ndarray:
        return self._frame_jobs[t // CHUNK_STEPS].result()[t % CHUNK_STEPS]

    def _flush_pairs(self) -> None:
        if self._pairs:
            self._planned.append(_Job(self._executor, planned_step_lengths, self._pairs))
            self._pairs = []

    def _flush_frames(self) -> None:
        if self._frames:
            chunk = np.stack(self._frames)
            self._frame_jobs.append(_Job(self._executor, nearest_in_frames, chunk))
            self._frames = []
