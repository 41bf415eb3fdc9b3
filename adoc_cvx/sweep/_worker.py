"""Set-up of the worker processes of a sweep's LocalCluster (a Dask ``preload`` module).

A Ctrl-C in the terminal reaches every process of its group, the workers included; the
client alone handles it (cancelling the pending cells and closing the cluster), so the
workers ignore it instead of dying with a traceback each.
"""

from __future__ import annotations

import signal
import threading
from typing import Any


def dask_setup(worker: Any) -> None:
    """Called by Dask in each new worker process."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
