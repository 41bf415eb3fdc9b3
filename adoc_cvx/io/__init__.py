"""Results on disk: save, load, and the one atomic writer every file of the package goes
through (result files, tables, figures, benchmark JSON)."""

from .atomic import atomic_save, atomic_write, atomic_write_files, atomic_write_json
from .results import (
    CONFIG_FILE,
    METRICS_FILE,
    REPLANS_FILE,
    REQUIRED_METRICS,
    TRAJECTORIES_FILE,
    load_run,
    save_run,
)

__all__ = [
    "atomic_write",
    "atomic_save",
    "atomic_write_json",
    "atomic_write_files",
    "save_run",
    "load_run",
    "METRICS_FILE",
    "TRAJECTORIES_FILE",
    "CONFIG_FILE",
    "REPLANS_FILE",
    "REQUIRED_METRICS",
]
