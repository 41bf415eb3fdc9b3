"""Figures drawn in worker processes while the caller does other work.

A :class:`FigureJob` names a plotting function of :mod:`adoc_cvx.viz` and holds its
(picklable) arguments; :func:`render_figure` draws one job into the bytes of its file.
:class:`FigureWorkers` forks one worker process when it is created, which imports
matplotlib and draws one small figure (which loads the font cache) at once, i.e. while the
caller is still simulating on the other core, then forks the other workers from itself (so
matplotlib is imported once) and waits for jobs. :meth:`FigureWorkers.submit`
hands the jobs out (longest first, each to the least loaded worker) and returns at once;
:meth:`PendingFigures.result` collects the bytes. The workers never touch the result
directory: the caller writes the bytes after its data files, as it did when it drew them
itself, so the all-or-nothing order of a result directory is unchanged and a terminated
worker leaves no file behind. With ``processes=0``, or where ``fork`` is not the safe
default (only Linux forks here), the jobs are drawn in the calling process, on
:meth:`~PendingFigures.result`. This module imports no matplotlib itself.

Decisions (docs/decisions.md, "io, api and CLI"):

* figures drawn in forked worker processes
"""

from __future__ import annotations

import contextlib
import io
import multiprocessing
import os
import signal
import sys
import threading
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["FigureJob", "FigureWorkers", "PendingFigures", "render_figure", "PLOT_FUNCTIONS"]

#: The functions of :mod:`adoc_cvx.viz` a :class:`FigureJob` may name.
PLOT_FUNCTIONS = (
    "plot_scenario",
    "plot_pdf_snapshots",
    "plot_trajectories",
    "plot_method_comparison",
    "plot_time_series",
    "plot_distances",
)
_JOIN_TIMEOUT_S = 5.0


@dataclass(frozen=True)
class FigureJob:
    """One figure: ``adoc_cvx.viz.<function>(*args, **kwargs)``, saved as ``fmt``.

    Attributes
    ----------
    function : str
        One of :data:`PLOT_FUNCTIONS`.
    args : tuple
    kwargs : mapping
    cost : float
        Expected drawing time, s; only used to share jobs between workers.
    fmt : str
        File format, e.g. ``"png"``.
    dpi : float
    """

    function: str
    args: tuple = ()
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    cost: float = 1.0
    fmt: str = "png"
    dpi: float = 150

    def __post_init__(self) -> None:
        if self.function not in PLOT_FUNCTIONS:
            raise ValueError(
                f"FigureJob.function must be one of {list(PLOT_FUNCTIONS)}, got {self.function!r}"
            )

    def draw(self):
        """The :class:`matplotlib.figure.Figure` of this job."""
        from adoc_cvx import viz

        return getattr(viz, self.function)(*self.args, **dict(self.kwargs))


def render_figure(job: FigureJob) -> bytes:
    """Draw ``job`` and return the bytes ``Figure.savefig`` writes for it."""
    fig = job.draw()
    supported = fig.canvas.get_supported_filetypes()
    if job.fmt not in supported:
        raise ValueError(f"figure format {job.fmt!r} is not one of {sorted(supported)}")
    buffer = io.BytesIO()
    fig.savefig(buffer, format=job.fmt, dpi=job.dpi)
    return buffer.getvalue()


def _warm_up() -> None:
    """Import matplotlib and draw a figure with text, so fonts and Agg are loaded."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(1.0, 1.0))
    fig.add_subplot().set_title("warm-up")
    fig.savefig(io.BytesIO(), format="png", dpi=10)


def _serve(ends: list, parent_ends: list) -> None:
    """The first worker: warm up, fork the others from itself (matplotlib already loaded, so
    it is imported once), then serve ``ends[0]``; worker k serves ``ends[k]``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    for end in parent_ends:  # else the workers would never see the parent close its ends
        end.close()
    try:
        _warm_up()
    except Exception:  # noqa: BLE001 - a job then raises the same error, which is sent back
        pass
    helpers = []
    for k in range(1, len(ends)):
        pid = os.fork()
        if pid == 0:
            status = 1
            try:
                for j, end in enumerate(ends):
                    if j != k:
                        end.close()
                _loop(ends[k])
                status = 0
            finally:
                os._exit(status)
        helpers.append(pid)
        ends[k].close()
    try:
        _loop(ends[0])
    finally:
        for pid in helpers:
            os.waitpid(pid, 0)


def _loop(connection) -> None:
    """Say which process serves ``connection``, then draw each list of ``(name, job)`` it
    receives, until ``None`` or the parent closes its end."""
    connection.send(("ready", os.getpid()))
    while True:
        try:
            jobs = connection.recv()
        except EOFError:
            return
        if jobs is None:
            return
        try:
            reply = ("ok", [(name, render_figure(job)) for name, job in jobs])
        except Exception as exc:  # noqa: BLE001 - re-raised by the parent
            reply = ("error", _picklable(exc))
        try:
            connection.send(reply)
        except (BrokenPipeError, OSError):
            return


def _picklable(exc: Exception) -> Exception:
    import pickle

    try:
        pickle.loads(pickle.dumps(exc))
    except Exception:  # noqa: BLE001 - any failure to round-trip
        return RuntimeError(f"{type(exc).__name__}: {exc}")
    return exc


class PendingFigures:
    """Figures being drawn; :meth:`result` waits for them."""

    def __init__(
        self,
        names: list[str],
        local: list[tuple[str, FigureJob]],
        connections: list,
        before_reply: list | None = None,
    ) -> None:
        self._names = names
        self._local = local
        self._connections = connections
        # per connection: called before its reply is read (the worker's "ready" first)
        self._before_reply = before_reply or [lambda: None for _ in connections]

    @property
    def names(self) -> tuple[str, ...]:
        """The names of the figures, in the order the jobs were given."""
        return tuple(self._names)

    def result(self) -> dict[str, bytes]:
        """The bytes of every figure, by name, in the order the jobs were given.

        Raises
        ------
        Exception
            The first error a job raised (in a worker or here); ``RuntimeError`` if a worker
            died.
        """
        images = {name: render_figure(job) for name, job in self._local}
        for connection, before in zip(self._connections, self._before_reply, strict=True):
            before()
            try:
                status, payload = connection.recv()
            except EOFError:
                raise RuntimeError("a figure worker process exited before its figures") from None
            if status == "error":
                raise payload
            images.update(payload)
        return {name: images[name] for name in self._names}


class FigureWorkers:
    """Worker processes that draw figures (a context manager).

    Parameters
    ----------
    processes : int
        How many to fork now; 0 draws every job in the calling process.
    """

    def __init__(self, processes: int = 2) -> None:
        if processes < 0:
            raise ValueError(f"processes must be >= 0, got {processes}")
        self._process = None
        self._connections: list[Any] = []
        self.pids: dict[int, int] = {}
        self._senders: dict[int, threading.Thread] = {}
        # per worker: when (time.monotonic) it is expected to have drawn its jobs, and how
        # many of its batches are not yet collected
        self._free_at: list[float] = []
        self._outstanding: list[int] = []
        if processes == 0 or not sys.platform.startswith("linux"):
            return
        context = multiprocessing.get_context("fork")
        pipes = [context.Pipe() for _ in range(processes)]
        self._connections = [parent for parent, _ in pipes]
        self._free_at = [time.monotonic()] * processes
        self._outstanding = [0] * processes
        ends = [child for _, child in pipes]
        sys.stdout.flush()
        sys.stderr.flush()
        with warnings.catch_warnings():
            # Python >= 3.12 warns on fork in a process with threads (BLAS); a worker only
            # imports matplotlib and draws
            warnings.filterwarnings("ignore", category=DeprecationWarning, message=".*fork")
            self._process = context.Process(
                target=_serve, args=(ends, self._connections), daemon=True
            )
            self._process.start()
        for end in ends:
            end.close()

    @property
    def processes(self) -> int:
        """The number of worker processes (0: figures are drawn in the calling process)."""
        return len(self._connections)

    def _ready(self, k: int, timeout: float | None = None) -> None:
        """Wait (at most ``timeout`` s) until worker k has warmed up and learn its process
        id, consuming its first message."""
        if k in self.pids:
            return
        connection = self._connections[k]
        try:
            if timeout is not None and not connection.poll(timeout):
                return
            _, self.pids[k] = connection.recv()
        except EOFError:
            raise RuntimeError("a figure worker process exited before its figures") from None

    def ready(self) -> dict[int, int]:
        """Wait until every worker has warmed up; their process ids by worker."""
        for k in range(len(self._connections)):
            self._ready(k)
        return dict(self.pids)

    def _send(self, k: int, message: Any) -> None:
        """Send ``message`` to worker k without waiting for it: a thread writes it (a
        message larger than the pipe's buffer is only taken once the worker has warmed up),
        after the last one it wrote to that worker, so the messages keep their order."""
        previous = self._senders.get(k)
        if previous is not None:
            previous.join()
        connection = self._connections[k]

        def send() -> None:
            with contextlib.suppress(BrokenPipeError, OSError):  # the worker has gone
                connection.send(message)

        thread = threading.Thread(target=send, name=f"figure-worker-{k}-send", daemon=True)
        thread.start()
        self._senders[k] = thread

    def submit(self, jobs: Mapping[str, FigureJob]) -> PendingFigures:
        """Start drawing ``jobs`` (name -> job); returns at once (the jobs wait in the
        workers' pipes while they warm up). The jobs go longest first to the worker expected
        to be free first: each job keeps its worker busy for its ``cost`` from when the
        worker is free (or from now), until its batch is collected; so a batch submitted
        while another is drawn goes to the idle worker, and one drawn long ago holds none."""
        items = list(jobs.items())
        if not self._connections:
            return PendingFigures(list(jobs), items, [])
        chosen = list(range(len(self._connections)))
        shares: dict[int, list[tuple[str, FigureJob]]] = {k: [] for k in chosen}
        now = time.monotonic()
        for name, job in sorted(items, key=lambda item: -item[1].cost):
            k = min(chosen, key=lambda k: max(self._free_at[k], now))
            shares[k].append((name, job))
            self._free_at[k] = max(self._free_at[k], now) + job.cost
        used = [k for k in chosen if shares[k]]
        for k in used:
            self._outstanding[k] += 1
            self._send(k, shares[k])

        def collected(k: int) -> None:
            self._ready(k)  # its first message, before any reply
            self._outstanding[k] -= 1
            if self._outstanding[k] == 0:  # it has drawn everything it was given
                self._free_at[k] = min(self._free_at[k], time.monotonic())

        return PendingFigures(
            list(jobs),
            [],
            [self._connections[k] for k in used],
            [lambda k=k: collected(k) for k in used],
        )

    def close(self, *, terminate: bool = False) -> None:
        """Stop the workers (``terminate``: at once, without waiting for their jobs)."""
        if self._process is None:
            return
        if not terminate:
            for thread in self._senders.values():  # the jobs being written go first
                thread.join()
        for k, connection in enumerate(self._connections):
            if terminate:
                if k > 0:  # forked by the first worker: its id is in its first message
                    with contextlib.suppress(RuntimeError, OSError):
                        self._ready(k, timeout=_JOIN_TIMEOUT_S)
                if k in self.pids and k > 0:
                    with contextlib.suppress(ProcessLookupError):
                        os.kill(self.pids[k], signal.SIGTERM)
            else:
                with contextlib.suppress(BrokenPipeError, OSError):
                    connection.send(None)  # small: the pipe is empty by now
        if terminate:
            self._process.terminate()
            for thread in self._senders.values():  # a write to a dead worker fails at once
                thread.join(_JOIN_TIMEOUT_S)
        self._senders.clear()
        for connection in self._connections:  # the others then see the end of their pipe
            connection.close()
        self._process.join(_JOIN_TIMEOUT_S)
        if self._process.is_alive():
            self._process.kill()
            self._process.join()
        self._process = None
        self._connections = []

    def __enter__(self) -> FigureWorkers:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(terminate=exc_type is not None)
