"""The arrival (success) rule, shared by every method and the metrics.

Decisions (docs/decisions.md, "sim and metrics"):

* success rule uses the 99 percent ellipse
* success needs 98 % arrived and every share within 0.02
* a robot arrives only on its component's side of the walls
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy import ndimage

from adoc_cvx.ot import GMM, mahalanobis_squared
from adoc_cvx.params import Checks
from adoc_cvx.world import OccupancyGrid


@dataclass(frozen=True)
class SuccessParams:
    """The arrival rule shared by every method and the metrics: a run succeeds when at least
    ``fraction`` of the robots lie within squared Mahalanobis distance ``mahalanobis2`` of
    some goal component and each component's share of the robots is within
    ``weight_tolerance`` of its weight.

    Defaults: 98 % of the robots inside the 99 % ellipses (9.2103, the 0.99 quantile of
    :math:`\\chi^2_2`), shares within 0.02 (``docs/decisions.md``, "sim and metrics").

    Parameters
    ----------
    fraction : float
        Required fraction of arrived robots, in (0, 1].
    mahalanobis2 : float
        Squared Mahalanobis radius of a component's ellipse, > 0 (9.2103: 99 %; 5.991: 95 %).
    weight_tolerance : float
        Allowed ``|share of component l - weight_l|``, in [0, 1].

    Raises
    ------
    ParameterError
        Naming every rejected field.
    """

    fraction: float = 0.98
    mahalanobis2: float = 9.2103
    weight_tolerance: float = 0.02

    def __post_init__(self) -> None:
        check = Checks(self)
        # the wording serves both success_rule's and the configuration's messages
        rule = "must lie in (0, 1] (a fraction must be in (0, 1])"
        check.number("fraction", rule=rule, test=lambda v: 0 < v <= 1)
        check.number("mahalanobis2", rule="must be > 0", test=lambda v: v > 0)
        check.number("weight_tolerance", rule="must be in [0, 1]", test=lambda v: 0 <= v <= 1)
        check.done()


_DEFAULT = SuccessParams()


@dataclass(frozen=True)
class SuccessCheck:
    """Outcome of :func:`success_rule`.

    Attributes
    ----------
    success : bool
    arrived_fraction : float
        Fraction of robots inside some goal component's ellipse.
    fraction_per_component : ndarray, shape (L,)
        Fraction of all robots assigned to each goal component.
    weight_error : float
        Largest ``|fraction_per_component - goal.weights|``.
    status : str
        ``"success"``, ``"too_few_arrived"`` or ``"weights_mismatch"``.

    Unpacking gives ``(success, arrived_fraction)``, the pair the architecture notes name.
    """

    success: bool
    arrived_fraction: float
    fraction_per_component: np.ndarray
    weight_error: float
    status: str

    def __iter__(self):
        return iter((self.success, self.arrived_fraction))


def success_rule(
    positions: ArrayLike,
    goal: GMM,
    *,
    fraction: float = _DEFAULT.fraction,
    mahalanobis2: float = _DEFAULT.mahalanobis2,
    weight_tolerance: float = _DEFAULT.weight_tolerance,
    obstacles: OccupancyGrid | None = None,
) -> SuccessCheck:
    """Whether the swarm has reached the goal mixture (module notes, decision 3).

    Parameters
    ----------
    positions : array_like, shape (N, 2)
    goal : GMM
        Two-dimensional goal mixture with L components.
    fraction, mahalanobis2, weight_tolerance : float
        The rule's settings, defaults and checks of :class:`SuccessParams`.
    obstacles : OccupancyGrid, optional
        The map the robots move on (the simulator passes the true map). With it, a robot
        inside a component's ellipse counts for that component only from a cell of
        :func:`goal_regions` (the ellipse's free part on the mean's side of the walls);
        without it, every point of the ellipse counts.

    Returns
    -------
    SuccessCheck
    """
    p = np.asarray(positions, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] == 0:
        raise ValueError(f"positions must have shape (N, 2) with N >= 1, got {p.shape}")
    if goal.dim != 2:
        raise ValueError(f"goal must be two-dimensional, got dim {goal.dim}")
    rule = SuccessParams(fraction, mahalanobis2, weight_tolerance)
    fraction, mahalanobis2 = rule.fraction, rule.mahalanobis2
    weight_tolerance = rule.weight_tolerance
    n = p.shape[0]
    maha = goal.mahalanobis_squared(p)
    if obstacles is not None:
        regions = _cached_regions(goal, obstacles, mahalanobis2)
        rows, cols, inside = obstacles.cell_index(p)
        reach = regions[:, rows * obstacles.shape[1] + cols].T  # (N, L)
        reach &= inside[:, None]
        maha = np.where(reach, maha, np.inf)
    nearest = np.argmin(maha, axis=1)
    arrived = maha[np.arange(n), nearest] <= mahalanobis2
    counts = np.bincount(nearest[arrived], minlength=goal.n_components)
    per_component = counts / n
    arrived_fraction = float(arrived.mean())
    weight_error = float(np.abs(per_component - goal.weights).max())
    if arrived_fraction < fraction:
        status = "too_few_arrived"
    elif weight_error > weight_tolerance + 1e-12:  # shares are counts / N: allow round-off
        status = "weights_mismatch"
    else:
        status = "success"
    per_component.setflags(write=False)
    return SuccessCheck(status == "success", arrived_fraction, per_component, weight_error, status)


def check_success(
    positions: np.ndarray,
    goal: GMM,
    success: SuccessParams,
    *,
    obstacles: OccupancyGrid | None = None,
) -> SuccessCheck:
    """The success rule of :func:`success_rule` with the settings of a
    :class:`SuccessParams` (a scenario's ``config.success``)."""
    return success_rule(
        positions,
        goal,
        fraction=success.fraction,
        mahalanobis2=success.mahalanobis2,
        weight_tolerance=success.weight_tolerance,
        obstacles=obstacles,
    )


def goal_regions(goal: GMM, obstacles: OccupancyGrid, *, mahalanobis2: float) -> np.ndarray:
    """For each goal component, the cells from which a robot in its ellipse has arrived.

    The ellipse's cells are those whose centre lies within squared Mahalanobis distance
    ``mahalanobis2`` of the component, grown by one cell (8 neighbours) so that every cell
    the ellipse covers is one; the region is the 4-connected piece of their free cells
    that holds the component's mean (the nearest such free cell to the mean when the
    mean's own cell is occupied or outside the grid). A wall across the ellipse thus
    leaves the far side out: robots there are inside the ellipse but not at the component
    (decision "a robot arrives only on its component's side of the walls").

    Parameters
    ----------
    goal : GMM
        Two-dimensional, L components.
    obstacles : OccupancyGrid
    mahalanobis2 : float
        Squared Mahalanobis radius of the ellipses, > 0.

    Returns
    -------
    ndarray of bool, shape (L, ny * nx)
        Row l flags the cells (``row * nx + col``) of component l's region; empty when the
        ellipse holds no free cell.
    """
    if goal.dim != 2:
        raise ValueError(f"goal must be two-dimensional, got dim {goal.dim}")
    if not mahalanobis2 > 0:
        raise ValueError(f"mahalanobis2 must be > 0, got {mahalanobis2}")
    ny, nx = obstacles.shape
    res, (x0, y0) = obstacles.resolution, obstacles.origin
    regions = np.zeros((goal.n_components, ny * nx), dtype=bool)
    four = ndimage.generate_binary_structure(2, 1)
    for comp in range(goal.n_components):  # a handful of goal components
        mean, cov = goal.means[comp], goal.covariances[comp]
        half = np.sqrt(mahalanobis2 * np.diag(cov))  # the ellipse's half extents (km)
        c0 = max(int(np.floor((mean[0] - half[0] - x0) / res)) - 1, 0)
        c1 = min(int(np.floor((mean[0] + half[0] - x0) / res)) + 2, nx)
        r0 = max(int(np.floor((mean[1] - half[1] - y0) / res)) - 1, 0)
        r1 = min(int(np.floor((mean[1] + half[1] - y0) / res)) + 2, ny)
        if c0 >= c1 or r0 >= r1:
            continue  # the ellipse lies outside the grid
        xs = x0 + (np.arange(c0, c1) + 0.5) * res
        ys = y0 + (np.arange(r0, r1) + 0.5) * res
        centres = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
        maha = mahalanobis_squared(centres, mean[None], cov[None]).reshape(r1 - r0, c1 - c0)
        grown = ndimage.binary_dilation(maha <= mahalanobis2, structure=np.ones((3, 3)))
        free = grown & ~obstacles.occupied[r0:r1, c0:c1]
        if not free.any():
            continue
        labels, _ = ndimage.label(free, structure=four)
        # the mean's cell, or the free cell of the window nearest to the mean
        cells = np.flatnonzero(free)
        nearest = cells[np.argmin(((centres[cells] - mean) ** 2).sum(axis=1))]
        (mr,), (mc,), (inside,) = obstacles.cell_index(mean[None])
        in_window = inside and r0 <= mr < r1 and c0 <= mc < c1
        own = (mr - r0) * (c1 - c0) + (mc - c0) if in_window else -1
        start = own if own >= 0 and free.flat[own] else nearest
        piece = labels == labels.flat[start]
        window = np.zeros((ny, nx), dtype=bool)
        window[r0:r1, c0:c1] = piece
        regions[comp] = window.ravel()
    regions.setflags(write=False)
    return regions


#: (goal, obstacles, mahalanobis2) -> regions of the last few maps (a run asks every step)
_REGION_CACHE: list[tuple[GMM, OccupancyGrid, float, np.ndarray]] = []
_REGION_CACHE_SIZE = 4
_region_lock = threading.Lock()


def _cached_regions(goal: GMM, obstacles: OccupancyGrid, mahalanobis2: float) -> np.ndarray:
    """:func:`goal_regions`, kept for the same goal and map objects (both immutable)."""
    with _region_lock:
        for g, grid, m2, regions in _REGION_CACHE:
            if g is goal and grid is obstacles and m2 == mahalanobis2:
                return regions
    regions = goal_regions(goal, obstacles, mahalanobis2=mahalanobis2)
    with _region_lock:
        _REGION_CACHE.insert(0, (goal, obstacles, mahalanobis2, regions))
        del _REGION_CACHE[_REGION_CACHE_SIZE:]
    return regions
