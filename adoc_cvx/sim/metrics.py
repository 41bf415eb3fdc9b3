r"""Performance metrics of a run: the paper's eqs. (63)–(64), Table I, and a success rule.

A trajectory is an array of shape (T + 1, N, 2): the positions of N robots (km) at
t = 0, dt, ..., T dt (h).

Symbols
-------
===========================================  =============================================
paper                                        code
===========================================  =============================================
:math:`\bar D(0)` (63), km                   :func:`mean_distance_km`
:math:`\bar E(T)` (64), J/kg                 :func:`mean_energy_j_per_kg`
:math:`\eta` (unit conversion)               ``eta = (1000 / 3600) ** 2`` ((km/h)^2 -> (m/s)^2)
:math:`T` (Table I)                          ``summarize(...)["steps"]``
oracle :math:`\bar D`, T                     :func:`adoc_cvx.sim.oracle.oracle_bound`
===========================================  =============================================

Decisions (docs/decisions.md, "sim and metrics"):

* units of (63)-(64)
* Table I and constant speed
* success rule uses the 99 percent ellipse
* collisions against the true map
* swept collisions
* minimum separation per frame
* separation violations
* oracle seeded by the initial positions
* one success rule, the 99 % ellipse, stated once
* the oracle knows the final truth
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from adoc_cvx.exceptions import UnreachableGoalError
from adoc_cvx.ot import GMM
from adoc_cvx.ot.gaussian import CHI2_2DOF_95, CHI2_2DOF_99
from adoc_cvx.planning import SuccessParams, success_rule
from adoc_cvx.sim.oracle import (
    ORACLE_MAX_ROBOTS,
    ORACLE_RESOLUTION_KM,
    OracleBound,
    oracle_bound,
)
from adoc_cvx.sim.separations import (
    _frame_stride,
    _reach,
    _separation_metrics,
    _separations,
)
from adoc_cvx.world import OccupancyGrid

__all__ = [
    "ETA_KMH_TO_MS_SQUARED",
    "mean_distance_km",
    "cumulative_mean_distance_km",
    "mean_energy_j_per_kg",
    "step_equivalents",
    "obstacle_collisions",
    "swept_collisions",
    "min_separation_km",
    "separation_violations",
    "summarize",
    "compute_metrics",
    "oracle_bound_or_none",
    "Precomputed",
]

ETA_KMH_TO_MS_SQUARED = (1000.0 / 3600.0) ** 2
"""(km/h)^2 -> (m/s)^2, the paper's eta in (64)."""


@dataclass(frozen=True)
class Precomputed:
    """Parts of :func:`summarize` computed elsewhere from its same inputs (by
    :mod:`adoc_cvx.sim.background` while the run went on); callables, so that a future is
    waited for only when its part is needed.

    Attributes
    ----------
    oracle : callable, optional
        ``oracle() -> OracleBound | None``: :func:`oracle_bound_or_none` of the first frame,
        the goal and the final truth, with the oracle options of the call.
    nearest : callable, optional
        ``nearest(t) -> ndarray, shape (N,)``: frame t's
        :func:`~adoc_cvx.sim.separations.nearest_other_distance`.
    """

    oracle: Callable[[], OracleBound | None] | None = None
    nearest: Callable[[int], np.ndarray] | None = None


def _as_trajectory(trajectory: ArrayLike) -> np.ndarray:
    traj = np.asarray(trajectory, dtype=float)
    if traj.ndim != 3 or traj.shape[2] != 2 or traj.shape[0] < 1:
        raise ValueError(f"trajectory must have shape (T + 1, N, 2), got {traj.shape}")
    if traj.shape[1] == 0:
        raise ValueError("trajectory holds no robots (N = 0)")
    if not np.all(np.isfinite(traj)):
        raise ValueError("trajectory contains non-finite positions")
    return traj


def _step_lengths(traj: np.ndarray) -> np.ndarray:
    """(T, N) distances travelled by each robot in each step, km."""
    return np.linalg.norm(np.diff(traj, axis=0), axis=2)


def cumulative_mean_distance_km(trajectory: ArrayLike, *, chunk: int = 64) -> np.ndarray:
    """The robots' mean distance travelled up to each frame: the running sum of (63)'s terms.

    Parameters
    ----------
    trajectory : array_like, shape (T + 1, N, 2)
    chunk : int
        Frames per vectorised block (bounds the temporary memory at large N).

    Returns
    -------
    ndarray, shape (T + 1,)
        Entry k is :math:`\frac1N\\sum_i\\sum_{\tau<k}\\|x_i(\tau+1)-x_i(\tau)\\|`; entry 0 is 0
        and entry T is :func:`mean_distance_km`.
    """
    traj = _as_trajectory(trajectory)
    steps = np.empty(traj.shape[0] - 1)
    for start in range(0, steps.size, chunk):
        block = traj[start : start + chunk + 1]
        steps[start : start + chunk] = np.linalg.norm(np.diff(block, axis=0), axis=2).mean(axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def mean_distance_km(trajectory: ArrayLike) -> float:
    r"""Average distance travelled, :math:`\bar D(0)` of (63).

    :math:`\bar D(0) = \frac1N\sum_i\sum_{\tau=0}^{T-1}\|x_i((\tau+1)\Delta t) -
    x_i(\tau\Delta t)\|`.

    Parameters
    ----------
    trajectory : array_like, shape (T + 1, N, 2)
        Positions in km.

    Returns
    -------
    float
        km.
    """
    traj = _as_trajectory(trajectory)
    return float(_step_lengths(traj).sum(axis=0).mean())


def mean_energy_j_per_kg(
    trajectory: ArrayLike, dt: float, *, eta: float = ETA_KMH_TO_MS_SQUARED
) -> float:
    r"""Average kinetic energy per kg, :math:`\bar E(T)` of (64).

    :math:`\bar E(T) = \frac{\eta}{2N}\sum_i\sum_{\tau=1}^{T}
    [\|x_i(\tau\Delta t) - x_i((\tau-1)\Delta t)\| / \Delta t]^2`, velocities in km/h.

    Parameters
    ----------
    trajectory : array_like, shape (T + 1, N, 2)
        Positions in km.
    dt : float
        Time step in hours.
    eta : float, keyword-only
        Unit conversion of the squared speed; the default turns (km/h)^2 into (m/s)^2 so
        the result is in J/kg.

    Returns
    -------
    float
        J/kg with the default ``eta``.
    """
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive number of hours, got {dt!r}")
    if not (math.isfinite(eta) and eta > 0):
        raise ValueError(f"eta must be a positive number, got {eta!r}")
    traj = _as_trajectory(trajectory)
    speed_sq = (_step_lengths(traj) / dt) ** 2
    return float(0.5 * eta * speed_sq.sum(axis=0).mean())


def step_equivalents(
    mean_distance: float,
    mean_energy: float,
    *,
    speed: float = 5.0,
    dt: float = 0.01,
    eta: float = ETA_KMH_TO_MS_SQUARED,
) -> tuple[float, float]:
    """Full-speed step counts implied by :math:`\\bar D` and by :math:`\\bar E`.

    Under a constant speed ``speed`` while moving, both equal the mean number of moving
    steps per robot; a moving step slower than ``speed`` lowers the energy count more than
    the distance count, a faster one raises it more.

    Parameters
    ----------
    mean_distance : float
        :math:`\\bar D(0)`, km.
    mean_energy : float
        :math:`\\bar E(T)`, J/kg.
    speed : float
        km/h.
    dt : float
        h.
    eta : float

    Returns
    -------
    from_distance, from_energy : float
    """
    return (
        float(mean_distance / (speed * dt)),
        float(mean_energy / (0.5 * eta * speed**2)),
    )


def obstacle_collisions(
    trajectory: ArrayLike, truth: OccupancyGrid, *, per_robot: bool = False
) -> int | np.ndarray:
    """Robot-steps spent in occupied cells of the true map (module notes, decision 4).

    Parameters
    ----------
    trajectory : array_like, shape (T + 1, N, 2)
    truth : OccupancyGrid
        The true obstacle map; points outside it count as collisions.
    per_robot : bool, keyword-only
        Return the count per robot, shape (N,), instead of the total.

    Returns
    -------
    int, or ndarray of int, shape (N,)
    """
    traj = _as_trajectory(trajectory)
    n_frames, n = traj.shape[0], traj.shape[1]
    counts = np.zeros(n, dtype=np.int64)
    chunk = max(1, 2_000_000 // n)  # frames per chunk, bounds the memory of the lookup
    for start in range(1, n_frames, chunk):
        frames = traj[start : start + chunk].reshape(-1, 2)
        hit = truth.is_occupied(frames).reshape(-1, n)
        counts += hit.sum(axis=0)
    return counts if per_robot else int(counts.sum())


def swept_collisions(
    trajectory: ArrayLike,
    truth: OccupancyGrid,
    *,
    spacing: float | None = None,
    per_robot: bool = False,
) -> int | np.ndarray:
    """Robot-steps whose straight segment passes through an obstacle (module notes, 6).

    Parameters
    ----------
    trajectory : array_like, shape (T + 1, N, 2)
    truth : OccupancyGrid
        The true obstacle map; points outside it count as collisions.
    spacing : float, keyword-only, optional
        Largest distance between two looked-up points of a segment, km; by default a
        quarter of ``truth.resolution``.
    per_robot : bool, keyword-only
        Return the count per robot, shape (N,), instead of the total.

    Returns
    -------
    int, or ndarray of int, shape (N,)
    """
    traj = _as_trajectory(trajectory)
    gap = 0.25 * truth.resolution if spacing is None else spacing
    if isinstance(gap, bool) or not (math.isfinite(gap) and gap > 0):
        raise ValueError(f"spacing must be a positive number of km, got {spacing!r}")
    n_frames, n = traj.shape[0], traj.shape[1]
    counts = np.zeros(n, dtype=np.int64)
    chunk = max(1, 1_000_000 // n)  # steps per chunk, bounds the memory of the lookups
    for start in range(0, n_frames - 1, chunk):
        frames = traj[start : start + chunk + 1]
        ends = truth.is_occupied(frames.reshape(-1, 2)).reshape(frames.shape[:2])
        hit = (ends[:-1] | ends[1:]).ravel()
        tail, delta = frames[:-1].reshape(-1, 2), np.diff(frames, axis=0).reshape(-1, 2)
        hit |= _interior_hits(tail, delta, truth, gap)
        counts += hit.reshape(-1, n).sum(axis=0)
    return counts if per_robot else int(counts.sum())


_SHARED_INTERVALS = 8  # segments up to this many intervals share one set of fractions


def _interior_hits(
    tail: np.ndarray, delta: np.ndarray, truth: OccupancyGrid, gap: float
) -> np.ndarray:
    """Whether an interior point of each segment ``tail + s * delta`` (0 < s < 1), no more
    than ``gap`` from the next one, lies in an obstacle; shape (S,).

    Segments needing at most ``_SHARED_INTERVALS`` intervals are all cut into the same
    number (the largest they need), one vectorised lookup per fraction; longer ones (rare:
    jumps) each get their own count, all their points in one ragged lookup.
    """
    n_intervals = np.ceil(np.linalg.norm(delta, axis=1) / gap).astype(np.intp)
    hit = np.zeros(tail.shape[0], dtype=bool)
    shared = int(min(n_intervals.max(initial=0), _SHARED_INTERVALS))
    for j in range(1, shared):  # a few fractions, each over all segments of the chunk
        hit |= truth.is_occupied(tail + (j / shared) * delta)
    long = np.flatnonzero(n_intervals > shared)
    if long.size:
        n_inner = n_intervals[long] - 1
        segment = np.repeat(long, n_inner)
        first = np.cumsum(n_inner) - n_inner  # offset of each long segment's first point
        j = np.arange(segment.size) - np.repeat(first, n_inner) + 1  # 1 .. n_intervals - 1
        frac = (j / n_intervals[segment])[:, None]
        inner = truth.is_occupied(tail[segment] + frac * delta[segment])
        hit[segment[inner]] = True
    return hit


def min_separation_km(trajectory: ArrayLike, *, frame_stride: int = 1) -> float:
    """Smallest distance between two robots over the run (module notes, decision 5).

    Parameters
    ----------
    trajectory : array_like, shape (T + 1, N, 2)
    frame_stride : int, keyword-only
        Examine frames 0, k, 2k, ... and the last one.

    Returns
    -------
    float
        km; ``inf`` for a single robot.
    """
    traj = _as_trajectory(trajectory)
    return _separations(traj, frame_stride=_frame_stride(frame_stride), reach=None)[0]


def separation_violations(
    trajectory: ArrayLike, radius: float, *, per_robot: bool = False
) -> int | np.ndarray:
    """Robot-steps with another robot closer than ``2 * radius`` (module notes, decision 7).

    Parameters
    ----------
    trajectory : array_like, shape (T + 1, N, 2)
    radius : float
        Robot body radius, km.
    per_robot : bool, keyword-only
        Return the count per robot, shape (N,), instead of the total.

    Returns
    -------
    int, or ndarray of int, shape (N,)
    """
    reach = _reach(radius)
    traj = _as_trajectory(trajectory)
    counts = _separations(traj, frame_stride=traj.shape[0], reach=reach)[1]
    return counts if per_robot else int(counts.sum())


# long: its docstring lists every key of metrics.json it computes; the body is 45 lines
def summarize(
    trajectory: ArrayLike,
    *,
    dt: float,
    truth: OccupancyGrid,
    goal: GMM,
    speed: float | None = None,
    eta: float = ETA_KMH_TO_MS_SQUARED,
    success_fraction: float = SuccessParams.fraction,
    mahalanobis2: float = SuccessParams.mahalanobis2,
    weight_tolerance: float = SuccessParams.weight_tolerance,
    frame_stride: int = 1,
    truth_changes: Sequence[tuple[int, OccupancyGrid]] = (),
    radius: float = 0.0,
    oracle_seed: int | np.random.Generator | None = None,
    oracle_resolution: float = ORACLE_RESOLUTION_KM,
    oracle_max_robots: int = ORACLE_MAX_ROBOTS,
    precomputed: Precomputed | None = None,
) -> dict:
    """The metrics of one run.

    Parameters
    ----------
    trajectory : array_like, shape (T + 1, N, 2)
    dt : float
        Time step, h.
    truth : OccupancyGrid
        True obstacle map at t = 0 (the oracle columns use the map of the last frame: this
        one, or the last of ``truth_changes``; decision "the oracle knows the final truth").
    goal : GMM
        Goal mixture :math:`\\wp_f`.
    speed : float, optional
        Nominal speed (km/h); when given, the two step counts of :func:`step_equivalents`
        and the oracle columns (module notes, decision 8) are added.
    eta : float
        Unit conversion of (64).
    success_fraction, mahalanobis2, weight_tolerance : float
        Passed to :func:`success_rule` (``fraction=success_fraction``) on the final frame,
        with the map of the last frame as its ``obstacles``.
    frame_stride : int
        Passed to :func:`min_separation_km`.
    truth_changes : sequence of (int, OccupancyGrid)
        A changing world: from frame ``t`` on (increasing ``t`` >= 1) the true map is that
        grid; collisions are counted against the map of their frame (module notes, 4, 6).
    radius : float
        Robot body radius (km) of :func:`separation_violations`; 0: point robots.
    oracle_seed, oracle_resolution, oracle_max_robots
        ``seed``, ``resolution`` and ``max_robots`` of
        :func:`~adoc_cvx.sim.oracle.oracle_bound`; ``oracle_seed=None`` derives a seed
        from the initial positions.
    precomputed : Precomputed, optional
        Parts already computed from these same inputs (the oracle bound, the nearest-robot
        distances); the result is the same as without.

    Returns
    -------
    dict
        ``steps`` (T), ``n_robots``, ``mean_distance_km``, ``mean_energy_j_per_kg``,
        ``success``, ``success_status``, ``arrived_fraction``, ``fraction_per_component``
        (list), ``obstacle_collisions`` (robot-steps), ``robots_collided``,
        ``swept_collisions`` (robot-steps), ``min_separation_km``,
        ``separation_violations`` (robot-steps), ``arrived_fraction_95``,
        ``arrived_fraction_99``, and with ``speed``
        ``moving_steps_from_distance``, ``moving_steps_from_energy``,
        ``oracle_distance_km``, ``oracle_steps``, ``distance_ratio`` and ``time_ratio``.
    """
    traj = _as_trajectory(trajectory)
    distance = mean_distance_km(traj)
    energy = mean_energy_j_per_kg(traj, dt, eta=eta)
    final_truth = truth_changes[-1][1] if truth_changes else truth
    check = success_rule(
        traj[-1],
        goal,
        fraction=success_fraction,
        mahalanobis2=mahalanobis2,
        weight_tolerance=weight_tolerance,
        obstacles=final_truth,
    )
    collisions, swept = _collisions_over_time(traj, truth, truth_changes)
    inside = {
        f"arrived_fraction_{level}": success_rule(
            traj[-1], goal, mahalanobis2=chi2, obstacles=final_truth
        ).arrived_fraction
        for level, chi2 in ((95, CHI2_2DOF_95), (99, CHI2_2DOF_99))
    }
    out = {
        "steps": int(traj.shape[0] - 1),
        "n_robots": int(traj.shape[1]),
        "mean_distance_km": distance,
        "mean_energy_j_per_kg": energy,
        "success": bool(check.success),
        "success_status": check.status,
        "arrived_fraction": check.arrived_fraction,
        **inside,
        "fraction_per_component": [float(f) for f in check.fraction_per_component],
        "obstacle_collisions": int(collisions.sum()),
        "robots_collided": int(np.count_nonzero(collisions)),
        "swept_collisions": swept,
        **_separation_metrics(
            traj, frame_stride, radius, None if precomputed is None else precomputed.nearest
        ),
    }
    if speed is not None:
        from_d, from_e = step_equivalents(distance, energy, speed=speed, dt=dt, eta=eta)
        out["moving_steps_from_distance"] = from_d
        out["moving_steps_from_energy"] = from_e
        oracle = _oracle_metrics(
            traj,
            distance,
            goal,
            final_truth,
            speed=speed,
            dt=dt,
            seed=oracle_seed,
            resolution=oracle_resolution,
            max_robots=oracle_max_robots,
            precomputed=None if precomputed is None else precomputed.oracle,
        )
        out.update(oracle)
    return out


def _collisions_over_time(
    traj: np.ndarray, truth: OccupancyGrid, changes: Sequence[tuple[int, OccupancyGrid]]
) -> tuple[np.ndarray, int]:
    """Per-robot obstacle collisions and the total swept collisions, each frame (each step
    t - 1 -> t) against the true map in force at frame t."""
    pieces = [(0, truth), *changes]
    n_frames = traj.shape[0]
    collisions = np.zeros(traj.shape[1], dtype=np.int64)
    swept = 0
    for i, (t0, grid) in enumerate(pieces):
        t1 = pieces[i + 1][0] if i + 1 < len(pieces) else n_frames
        if t1 <= t0 or t0 >= n_frames:
            continue
        # frames t0..t1-1 (and the steps into them); the leading frame is not itself counted
        part = traj[max(t0 - 1, 0) : t1]
        collisions += obstacle_collisions(part, grid, per_robot=True)
        swept += swept_collisions(part, grid)
    return collisions, swept


def oracle_bound_or_none(
    starts: np.ndarray,
    goal: GMM,
    truth: OccupancyGrid,
    *,
    seed: int | np.random.Generator | None = None,
    **options,
) -> OracleBound | None:
    """:func:`~adoc_cvx.sim.oracle.oracle_bound` of the oracle columns: ``seed=None``
    derives the seed from ``starts`` (module notes, decision 8); ``None`` when the goal is
    walled off. ``options``: ``speed``, ``dt``, ``resolution``, ``max_robots``."""
    seed = _seed_from_positions(starts) if seed is None else seed
    try:
        return oracle_bound(starts, goal, truth, seed=seed, **options)
    except UnreachableGoalError:
        return None


def _oracle_metrics(
    traj: np.ndarray,
    distance: float,
    goal: GMM,
    truth: OccupancyGrid,
    *,
    precomputed: Callable[[], OracleBound | None] | None,
    **options,
) -> dict:
    """The oracle columns (module notes, decision 8); ``nan`` when the goal is walled off."""
    if precomputed is None:
        bound = oracle_bound_or_none(traj[0], goal, truth, **options)
    else:
        bound = precomputed()
    if bound is None:
        oracle_distance, oracle_steps = math.nan, math.nan
    else:
        oracle_distance, oracle_steps = bound.distance_km, bound.steps
    return {
        "oracle_distance_km": oracle_distance,
        "oracle_steps": oracle_steps,
        "distance_ratio": _ratio(distance, oracle_distance),
        "time_ratio": _ratio(traj.shape[0] - 1, oracle_steps),
    }


def _seed_from_positions(positions: np.ndarray) -> int:
    """A 64-bit seed from the bytes of ``positions`` (module notes, decision 8)."""
    digest = hashlib.sha256(np.ascontiguousarray(positions, dtype=float).tobytes()).digest()
    return int.from_bytes(digest[:8], "little")


def _ratio(value: float, oracle: float) -> float:
    """``value / oracle``; ``inf`` for a zero oracle (``nan`` for 0 / 0 or a ``nan`` one)."""
    if oracle == 0:
        return math.inf if value > 0 else math.nan
    return float(value / oracle)


def compute_metrics(
    trajectory: ArrayLike,
    *,
    dt: float,
    truth: OccupancyGrid,
    goal: GMM,
    speed: float | None = None,
    **options,
) -> dict:
    """Alias of :func:`summarize` under the name used in ``docs/architecture.md``."""
    return summarize(trajectory, dt=dt, truth=truth, goal=goal, speed=speed, **options)
