"""Run results on disk: ``metrics.json``, ``trajectories.npz``, ``config.yaml`` and figures.

Every file is written atomically (a temporary file in the same directory, then
:func:`os.replace`), so an interrupted or failed run never leaves a half-written file.
:func:`load_run` reads back what :func:`save_run` wrote.

``trajectories.npz`` holds
    ``positions`` (T + 1, N, 2) float64 km; ``series_steps``, ``wg_distance``, ``arrived``;
    ``planned_steps`` (P,), ``planned_weights`` / ``planned_means`` / ``planned_covariances``
    padded to the largest component count (weights 0 on padding);
    ``map_steps`` (M,), ``maps`` (M, ny, nx) bool; ``truth``, ``prior`` (ny, nx) bool;
    ``map_resolution``, ``map_origin``.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from adoc_cvx.gmm import GMM
from adoc_cvx.world import OccupancyGrid

__all__ = ["atomic_write", "save_run", "load_run", "METRICS_FILE", "TRAJECTORIES_FILE"]

METRICS_FILE = "metrics.json"
TRAJECTORIES_FILE = "trajectories.npz"
CONFIG_FILE = "config.yaml"


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "wb") -> Iterator[Any]:
    """Open a temporary file beside ``path``; on success rename it onto ``path``.

    On any exception the temporary file is removed and ``path`` is left untouched.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as handle:
            yield handle
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp creates 0600; give the usual mode
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def _pad_pdfs(pdfs: list[tuple[int, GMM]]) -> dict[str, np.ndarray]:
    if not pdfs:
        return {
            "planned_steps": np.zeros(0, dtype=int),
            "planned_weights": np.zeros((0, 0)),
            "planned_means": np.zeros((0, 0, 2)),
            "planned_covariances": np.zeros((0, 0, 2, 2)),
        }
    cmax = max(g.n_components for _, g in pdfs)
    p = len(pdfs)
    weights = np.zeros((p, cmax))
    means = np.zeros((p, cmax, 2))
    covs = np.tile(np.eye(2), (p, cmax, 1, 1))
    for i, (_, g) in enumerate(pdfs):  # one row per recorded step, not a hot path
        c = g.n_components
        weights[i, :c], means[i, :c], covs[i, :c] = g.weights, g.means, g.covariances
    return {
        "planned_steps": np.array([s for s, _ in pdfs], dtype=int),
        "planned_weights": weights,
        "planned_means": means,
        "planned_covariances": covs,
    }


def save_run(result: Any, config_yaml: str, out_dir: str | os.PathLike) -> dict[str, Path]:
    """Write a :class:`~adoc_cvx.sim.SimulationResult` to ``out_dir``.

    Parameters
    ----------
    result : SimulationResult
    config_yaml : str
        The resolved configuration as YAML text.
    out_dir : path

    Returns
    -------
    dict
        File role → path written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    maps = result.map_snapshots
    ref = result.truth if result.truth is not None else maps[0][1]
    arrays = {
        "positions": result.positions,
        "series_steps": result.series_steps,
        "wg_distance": result.wg_distance_series,
        "arrived": result.arrived_series,
        "map_steps": np.array([s for s, _ in maps], dtype=int),
        "maps": np.stack([m.occupied for _, m in maps]) if maps else np.zeros((0, 0, 0), bool),
        "truth": result.truth.occupied if result.truth is not None else np.zeros((0, 0), bool),
        "prior": result.prior.occupied if result.prior is not None else np.zeros((0, 0), bool),
        "map_resolution": np.array(ref.resolution),
        "map_origin": np.array(ref.origin),
        **_pad_pdfs(result.planned_pdfs),
    }
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    with atomic_write(out / TRAJECTORIES_FILE) as fh:
        fh.write(buffer.getvalue())
    written["trajectories"] = out / TRAJECTORIES_FILE
    with atomic_write(out / CONFIG_FILE, "w") as fh:
        fh.write(config_yaml)
    written["config"] = out / CONFIG_FILE
    records = [_record_dict(r) for r in result.replan_records]
    with atomic_write(out / "replans.json", "w") as fh:
        json.dump(records, fh, indent=2, default=_json_default)
    written["replans"] = out / "replans.json"
    # metrics last: its presence marks a complete result directory
    with atomic_write(out / METRICS_FILE, "w") as fh:
        json.dump(result.metrics, fh, indent=2, default=_json_default)
    written["metrics"] = out / METRICS_FILE
    return written


def _record_dict(record: Any) -> dict:
    if hasattr(record, "__dataclass_fields__"):
        return {k: getattr(record, k) for k in record.__dataclass_fields__}
    return dict(record)


def load_run(out_dir: str | os.PathLike) -> dict[str, Any]:
    """Read a result directory written by :func:`save_run`.

    Returns
    -------
    dict
        ``metrics`` (dict), ``replans`` (list of dict), ``config_yaml`` (str) and the arrays of
        ``trajectories.npz``; ``planned_pdfs`` as a list of (step, GMM) and ``map_snapshots``
        as a list of (step, OccupancyGrid), ``truth`` and ``prior`` as OccupancyGrid.
    """
    out = Path(out_dir)
    if not (out / METRICS_FILE).exists():
        raise FileNotFoundError(f"{out} holds no {METRICS_FILE}: not a complete run directory")
    with open(out / METRICS_FILE) as fh:
        metrics = json.load(fh)
    with np.load(out / TRAJECTORIES_FILE) as data:
        arrays = {k: data[k] for k in data.files}
    res = float(arrays["map_resolution"])
    origin = tuple(arrays["map_origin"].tolist())
    pdfs = []
    for step, w, m, c in zip(
        arrays["planned_steps"],
        arrays["planned_weights"],
        arrays["planned_means"],
        arrays["planned_covariances"],
        strict=True,
    ):
        keep = w > 0
        pdfs.append((int(step), GMM(w[keep], m[keep], c[keep], normalize=True)))
    snaps = [
        (int(s), OccupancyGrid(occ, res, origin))
        for s, occ in zip(arrays["map_steps"], arrays["maps"], strict=True)
    ]
    replans_path = out / "replans.json"
    replans = json.loads(replans_path.read_text()) if replans_path.exists() else []
    return {
        "metrics": metrics,
        "replans": replans,
        "config_yaml": (out / CONFIG_FILE).read_text(),
        **arrays,
        "planned_pdfs": pdfs,
        "map_snapshots": snaps,
        "truth": OccupancyGrid(arrays["truth"], res, origin) if arrays["truth"].size else None,
        "prior": OccupancyGrid(arrays["prior"], res, origin) if arrays["prior"].size else None,
    }
