"""Results on disk: save, load, atomic writes."""

from .results import (
    CONFIG_FILE,
    METRICS_FILE,
    REPLANS_FILE,
    REQUIRED_METRICS,
    TRAJECTORIES_FILE,
    atomic_write,
    atomic_write_files,
    load_run,
    save_run,
)

__all__ = [
    "atomic_write",
    "atomic_write_files",
    "save_run",
    "load_run",
    "METRICS_FILE",
    "TRAJECTORIES_FILE",
    "CONFIG_FILE",
    "REPLANS_FILE",
    "REQUIRED_METRICS",
]
