"""The kernels of the separation metrics (:func:`~adoc_cvx.sim.metrics.min_separation_km`,
:func:`~adoc_cvx.sim.metrics.separation_violations`): each frame's nearest other robot,
from one k-d tree per frame (never N x N).

Decisions (docs/decisions.md, "sim and metrics"):

* minimum separation per frame
* separation violations
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["nearest_other_distance"]


def _frame_stride(frame_stride: int) -> int:
    if isinstance(frame_stride, bool) or not isinstance(frame_stride, int | np.integer):
        raise ValueError(f"frame_stride must be a positive int, got {frame_stride!r}")
    if frame_stride < 1:
        raise ValueError(f"frame_stride must be a positive int, got {frame_stride!r}")
    return int(frame_stride)


def _reach(radius: float) -> float:
    """2 radius, the separation two bodies of ``radius`` need."""
    if isinstance(radius, bool) or not (math.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be a positive number of km, got {radius!r}")
    return 2.0 * float(radius)


def nearest_other_distance(points: np.ndarray) -> np.ndarray:
    """Each robot's distance to its nearest other robot (one k-d tree, never N x N).

    Parameters
    ----------
    points : ndarray, shape (N, 2)
        One frame, N >= 2.

    Returns
    -------
    ndarray, shape (N,)
        km.
    """
    return cKDTree(points).query(points, k=2)[0][:, 1]


def _separations(
    traj: np.ndarray,
    *,
    frame_stride: int,
    reach: float | None,
    nearest: Callable[[int], np.ndarray] | None = None,
) -> tuple[float, np.ndarray]:
    """:func:`min_separation_km` over frames 0, k, 2k, ... and the last, and (``reach``
    given) per robot the frames 1..T in which another robot is closer than ``reach``,
    from each frame's :func:`nearest_other_distance` (``nearest(t)`` when given: the same,
    computed elsewhere)."""
    n_frames, n = traj.shape[:2]
    counts = np.zeros(n, dtype=np.int64)
    if n < 2:
        return math.inf, counts
    sampled = set(range(0, n_frames, frame_stride)) | {n_frames - 1}
    frames = sorted(sampled | (set(range(1, n_frames)) if reach is not None else set()))
    best = math.inf
    for t in frames:
        nearest_t = nearest_other_distance(traj[t]) if nearest is None else nearest(t)
        if t in sampled:
            best = min(best, float(nearest_t.min()))
        if reach is not None and t >= 1:
            counts += nearest_t < reach
    return best, counts


def _separation_metrics(
    traj: np.ndarray,
    frame_stride: int,
    radius: float,
    nearest: Callable[[int], np.ndarray] | None = None,
) -> dict:
    """``min_separation_km`` and ``separation_violations`` (0 for point robots) in one pass
    over the frames (:func:`_separations`; ``nearest`` as there)."""
    reach = _reach(radius) if radius > 0 else None
    best, counts = _separations(
        traj, frame_stride=_frame_stride(frame_stride), reach=reach, nearest=nearest
    )
    return {"min_separation_km": best, "separation_violations": int(counts.sum())}
