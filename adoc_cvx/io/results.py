"""Run results on disk: ``metrics.json``, ``trajectories.npz``, ``config.yaml``, ``replans.json``.

Writing is all-or-nothing. :func:`save_run` first serialises every file in memory, then
hands them to :func:`adoc_cvx.io.atomic_write_files`: each is written to a temporary file
beside its target (flushed to disk), and only when all of them are written are they renamed
into place with :func:`os.replace`, ``metrics.json`` last; an earlier ``metrics.json`` is
removed just before the renames. A failure at any point before the renames removes the
temporary files and leaves the directory as it was (a previous run stays complete and
readable); ``metrics.json`` present means a complete result directory, and :func:`load_run`
refuses a directory without it.

``metrics.json``
    At least ``method, status, message, steps, solution_time_s, mean_distance_km,
    mean_energy_j_per_kg, success, arrived_fraction, obstacle_collisions, min_separation_km,
    final_wg_distance, replans`` (see :func:`adoc_cvx.sim.simulate`). Strict JSON: a
    non-finite number (e.g. ``min_separation_km`` of a single robot, ``inf``) is written as
    ``null``.

``trajectories.npz``
    ``positions`` (T + 1, N, 2) float64 km; ``series_steps``, ``wg_distance``, ``arrived``
    (S,); the planned PDFs ``planned_steps`` (P,), ``planned_n_components`` (P,),
    ``planned_weights`` (P, C) / ``planned_means`` (P, C, 2) / ``planned_covariances``
    (P, C, 2, 2) padded to the largest component count C; the map snapshots (at step 0, at
    every replan and at the end) ``map_steps`` (M,), ``maps`` (M, ny, nx) bool; ``truth``,
    ``prior`` (ny, nx) bool; ``map_resolution``, ``map_origin``. The boolean arrays are
    deflated and the others stored (:func:`npz_bytes`).

``config.yaml``
    The resolved configuration (:func:`adoc_cvx.config.dump_config`); ``load_config`` reads
    it back to an equal configuration.

``replans.json``
    One object per replan record (the planner's fields).

Decisions (docs/decisions.md, "io, api and CLI"):

* all-or-nothing result directories
* trajectories.npz: the maps deflated, the numbers stored
"""

from __future__ import annotations

import io
import json
import math
import os
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from adoc_cvx.ot import GMM
from adoc_cvx.world import OccupancyGrid

from .atomic import atomic_write_files

__all__ = [
    "save_run",
    "load_run",
    "METRICS_FILE",
    "TRAJECTORIES_FILE",
    "CONFIG_FILE",
    "REPLANS_FILE",
    "REQUIRED_METRICS",
]

METRICS_FILE = "metrics.json"
TRAJECTORIES_FILE = "trajectories.npz"
CONFIG_FILE = "config.yaml"
REPLANS_FILE = "replans.json"

#: Keys every ``metrics.json`` holds (checked by :func:`save_run`).
REQUIRED_METRICS = (
    "method",
    "status",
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
)


def _plain_json(value: Any) -> Any:
    """``value`` with numpy types turned into Python ones and non-finite floats into None."""
    if isinstance(value, Mapping):
        return {str(k): _plain_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain_json(value.tolist())
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        number = float(value)
        return number if math.isfinite(number) else None
    if hasattr(value, "__dataclass_fields__"):
        return _plain_json({k: getattr(value, k) for k in value.__dataclass_fields__})
    if value is None or isinstance(value, bool | int | str):
        return value
    return str(value)


def _json_bytes(value: Any) -> bytes:
    return (json.dumps(_plain_json(value), indent=2, allow_nan=False) + "\n").encode("utf-8")


def _pad_pdfs(pdfs: list[tuple[int, GMM]]) -> dict[str, np.ndarray]:
    if not pdfs:
        return {
            "planned_steps": np.zeros(0, dtype=np.int64),
            "planned_n_components": np.zeros(0, dtype=np.int64),
            "planned_weights": np.zeros((0, 0)),
            "planned_means": np.zeros((0, 0, 2)),
            "planned_covariances": np.zeros((0, 0, 2, 2)),
        }
    counts = np.array([g.n_components for _, g in pdfs], dtype=np.int64)
    cmax = int(counts.max())
    p = len(pdfs)
    weights = np.zeros((p, cmax))
    means = np.zeros((p, cmax, 2))
    covs = np.tile(np.eye(2), (p, cmax, 1, 1))
    for i, (_, g) in enumerate(pdfs):  # one row per recorded step, not a hot path
        c = g.n_components
        weights[i, :c], means[i, :c], covs[i, :c] = g.weights, g.means, g.covariances
    return {
        "planned_steps": np.array([s for s, _ in pdfs], dtype=np.int64),
        "planned_n_components": counts,
        "planned_weights": weights,
        "planned_means": means,
        "planned_covariances": covs,
    }


def _trajectory_arrays(result: Any) -> dict[str, np.ndarray]:
    maps = list(result.map_snapshots)
    if result.truth is not None:
        ref = result.truth
    elif maps:
        ref = maps[0][1]
    else:
        raise ValueError("the result holds neither the true map nor any map snapshot")
    return {
        "positions": np.asarray(result.positions, dtype=float),
        "series_steps": np.asarray(result.series_steps, dtype=np.int64),
        "wg_distance": np.asarray(result.wg_distance_series, dtype=float),
        "arrived": np.asarray(result.arrived_series, dtype=float),
        "planned_distance_km": np.asarray(
            getattr(result, "planned_distance_series", np.zeros(0)), dtype=float
        ),
        "map_steps": np.array([s for s, _ in maps], dtype=np.int64),
        "maps": (
            np.stack([m.occupied for _, m in maps])
            if maps
            else np.zeros((0, *ref.shape), dtype=bool)
        ),
        "truth": result.truth.occupied if result.truth is not None else np.zeros((0, 0), bool),
        "prior": result.prior.occupied if result.prior is not None else np.zeros((0, 0), bool),
        "map_resolution": np.array(float(ref.resolution)),
        "map_origin": np.array(ref.origin, dtype=float),
        **_pad_pdfs(list(result.planned_pdfs)),
    }


def npz_bytes(arrays: Mapping[str, Any]) -> bytes:
    """The ``.npz`` archive of ``arrays`` (read by :func:`numpy.load`), boolean arrays
    deflated and the others stored.

    The map snapshots (bool) shrink about fiftyfold; the float trajectories deflate only
    to about 77 % of their size, at several times the cost of writing the whole file (paper
    scenario: 0.20 s for ``numpy.savez_compressed``, 0.05 s this way, 4.4 MB against
    3.3 MB; docs/decisions.md, "trajectories.npz: the maps deflated, the numbers stored").
    Every member carries the same fixed date, so the same arrays give the same bytes.
    """
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", allowZip64=True) as archive:
        for name, value in arrays.items():
            array = np.asanyarray(value)
            member = zipfile.ZipInfo(f"{name}.npy", date_time=_NPZ_DATE)
            member.compress_type = (
                zipfile.ZIP_DEFLATED if array.dtype == bool else zipfile.ZIP_STORED
            )
            with archive.open(member, "w", force_zip64=True) as handle:
                np.lib.format.write_array(handle, array, allow_pickle=False)
    return buffer.getvalue()


#: the date of every member of ``trajectories.npz`` (the earliest a zip file can hold)
_NPZ_DATE = (1980, 1, 1, 0, 0, 0)


def save_run(result: Any, config_yaml: str, out_dir: str | os.PathLike) -> dict[str, Path]:
    """Write a :class:`~adoc_cvx.sim.SimulationResult` to ``out_dir``, all files or none.

    Parameters
    ----------
    result : SimulationResult
    config_yaml : str
        The resolved configuration as YAML text.
    out_dir : path
        Created if missing.

    Returns
    -------
    dict
        File role (``trajectories``, ``config``, ``replans``, ``metrics``) → path written.

    Raises
    ------
    ValueError
        If ``result.metrics`` lacks one of :data:`REQUIRED_METRICS`.
    """
    missing = [k for k in REQUIRED_METRICS if k not in result.metrics]
    if missing:
        raise ValueError(f"result.metrics lacks the keys {missing}")
    files = {
        TRAJECTORIES_FILE: npz_bytes(_trajectory_arrays(result)),
        CONFIG_FILE: config_yaml.encode("utf-8"),
        REPLANS_FILE: _json_bytes(list(result.replan_records)),
        METRICS_FILE: _json_bytes(result.metrics),
    }
    paths = atomic_write_files(out_dir, files, last=METRICS_FILE)
    roles = {
        TRAJECTORIES_FILE: "trajectories",
        CONFIG_FILE: "config",
        REPLANS_FILE: "replans",
        METRICS_FILE: "metrics",
    }
    return {roles[name]: path for name, path in paths.items()}


def load_run(out_dir: str | os.PathLike) -> dict[str, Any]:
    """Read a result directory written by :func:`save_run`.

    Returns
    -------
    dict
        ``metrics`` (dict), ``replans`` (list of dict), ``config_yaml`` (str) and the arrays of
        ``trajectories.npz``; ``planned_pdfs`` as a list of (step, GMM) and ``map_snapshots``
        as a list of (step, OccupancyGrid), ``truth`` and ``prior`` as OccupancyGrid (or
        None if not stored).

    Raises
    ------
    FileNotFoundError
        If ``out_dir`` holds no ``metrics.json`` (not a complete result directory).
    """
    out = Path(out_dir)
    if not (out / METRICS_FILE).is_file():
        raise FileNotFoundError(f"{out} holds no {METRICS_FILE}: not a complete run directory")
    metrics = json.loads((out / METRICS_FILE).read_text(encoding="utf-8"))
    with np.load(out / TRAJECTORIES_FILE) as data:
        arrays = {k: data[k] for k in data.files}
    res = float(arrays["map_resolution"])
    origin = tuple(float(v) for v in arrays["map_origin"])
    counts = arrays.get("planned_n_components")
    if counts is None:  # written before the counts were stored: padding has weight 0
        counts = (arrays["planned_weights"] > 0).sum(axis=1)
    pdfs = [
        (int(step), GMM(w[:c], m[:c], cov[:c]))
        for step, c, w, m, cov in zip(
            arrays["planned_steps"],
            counts,
            arrays["planned_weights"],
            arrays["planned_means"],
            arrays["planned_covariances"],
            strict=True,
        )
    ]
    snaps = [
        (int(s), OccupancyGrid(occ, res, origin))
        for s, occ in zip(arrays["map_steps"], arrays["maps"], strict=True)
    ]
    replans_path = out / REPLANS_FILE
    replans = json.loads(replans_path.read_text(encoding="utf-8")) if replans_path.exists() else []
    return {
        "metrics": metrics,
        "replans": replans,
        "config_yaml": (out / CONFIG_FILE).read_text(encoding="utf-8"),
        **arrays,
        "planned_pdfs": pdfs,
        "map_snapshots": snaps,
        "truth": OccupancyGrid(arrays["truth"], res, origin) if arrays["truth"].size else None,
        "prior": OccupancyGrid(arrays["prior"], res, origin) if arrays["prior"].size else None,
    }
