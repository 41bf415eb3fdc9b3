r"""The oracle bound: how far and how long an all-knowing swarm would need.

Every robot knows the TRUE map at :math:`t_0`. Robot starts are matched to N samples of the
goal mixture :math:`\wp_f` on a grid of the true obstacles; the min-sum assignment gives
``distance_km`` (a lower bound on the mean distance :math:`\bar D(0)` of (63)), the
bottleneck assignment gives ``longest_km`` and ``steps`` =
:math:`\lceil` ``longest_km`` / (v :math:`\Delta t`) :math:`\rceil` (a lower bound on T).

Symbols
-------
=====================================  ==================================================
issue / paper                          code
=====================================  ==================================================
oracle :math:`\bar D`, km              ``OracleBound.distance_km``
oracle T, steps                        ``OracleBound.steps``
v (km/h), :math:`\Delta t` (h)         ``speed``, ``dt``
N samples of :math:`\wp_f`             ``goal_points`` (``sample_free_positions``)
=====================================  ==================================================

Assignments
-----------
Min-sum by :func:`scipy.optimize.linear_sum_assignment`; bottleneck by bisection over the
sorted distinct costs between a lower bound (no robot or goal sample is matched closer than
its nearest partner) and the min-sum assignment's longest edge, each test a
:func:`scipy.sparse.csgraph.maximum_bipartite_matching` of the edges no longer than the
candidate (:func:`bottleneck_assignment_cost`).

Decisions (docs/decisions.md, "sim and metrics"):

* oracle grid coarsening
* oracle geodesics on the 8-connected grid
* oracle cells and goal samples
* oracle subsample above max_robots
* oracle checked against the audit
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy import ndimage, sparse
from scipy.optimize import linear_sum_assignment
from scipy.sparse import csgraph

from adoc_cvx.exceptions import UnreachableGoalError
from adoc_cvx.ot import GMM
from adoc_cvx.planning import GridPathPlanner, grid_graph
from adoc_cvx.sim.sampling import sample_free_positions
from adoc_cvx.world import OccupancyGrid

__all__ = [
    "ORACLE_RESOLUTION_KM",
    "ORACLE_MAX_ROBOTS",
    "OracleBound",
    "oracle_bound",
    "bottleneck_assignment_cost",
]

ORACLE_RESOLUTION_KM = 0.1
"""Cell side of the oracle's grid, km."""

ORACLE_MAX_ROBOTS = 500
"""Largest number of robots matched exactly; above it a seeded subsample (decision 5)."""

_SOURCE_BLOCK = 64  # Dijkstra sources per call: bounds the (block, n_cells) distance array
_MINPLUS_ELEMENTS = 4_000_000  # bounds the (chunk, rows, cols) sums of the separator path
_STEP_EPS = 1e-9  # relative slack of the ceiling in ``steps`` (a whole number of steps)


@dataclass(frozen=True)
class OracleBound:
    """The oracle bound of one scenario and set of starts.

    Attributes
    ----------
    distance_km : float
        Mean matched geodesic of the min-sum assignment (lower bound on D̄ when ``exact``).
    longest_km : float
        Longest matched geodesic of the bottleneck assignment.
    steps : int
        ``ceil(longest_km / (speed * dt))`` (lower bound on T when ``exact``).
    n_robots : int
        N.
    n_matched : int
        Robots in the assignment: N, or ``max_robots`` for a subsample.
    resolution : float
        Cell side of the grid actually used, km.
    exact : bool
        Whether all N robots were matched (``n_matched == n_robots``).
    relaxed_distance_km, relaxed_longest_km : float
        Strict lower bounds on the full problem's values from nearest-partner distances
        over all N robots and goal samples (module notes, decision 5).
    method : str
        How the numbers were obtained, in words.
    """

    distance_km: float
    longest_km: float
    steps: int
    n_robots: int
    n_matched: int
    resolution: float
    exact: bool
    relaxed_distance_km: float
    relaxed_longest_km: float
    method: str


def _check_positive(name: str, value: float) -> float:
    if isinstance(value, bool) or not (
        isinstance(value, int | float | np.integer | np.floating)
        and math.isfinite(value)
        and value > 0
    ):
        raise ValueError(f"{name} must be a positive number, got {value!r}")
    return float(value)


# long: a 45-line numpydoc docstring; the body is 40 lines of one pipeline
def oracle_bound(
    starts: ArrayLike,
    goal: GMM,
    truth: OccupancyGrid,
    *,
    speed: float,
    dt: float,
    seed: int | np.random.Generator | None = None,
    resolution: float = ORACLE_RESOLUTION_KM,
    max_robots: int = ORACLE_MAX_ROBOTS,
) -> OracleBound:
    """Oracle distance and time for robots at ``starts`` to reach N samples of ``goal``.

    Parameters
    ----------
    starts : array_like, shape (N, 2)
        Robot start positions, km.
    goal : GMM
        Goal mixture :math:`\\wp_f`.
    truth : OccupancyGrid
        The true obstacle map; coarsened to ``resolution`` (module notes, decision 1).
    speed : float, keyword-only
        Robot speed v, km/h.
    dt : float, keyword-only
        Time step, h.
    seed : int, Generator or None, keyword-only
        Randomness of the goal samples (and of the subsample), resolved once with
        :func:`numpy.random.default_rng`.
    resolution : float, keyword-only
        Oracle cell side, km.
    max_robots : int, keyword-only
        Largest N solved exactly; above it a subsample of this size (decision 5).

    Returns
    -------
    OracleBound

    Raises
    ------
    ValueError
        Malformed ``starts`` or a non-positive ``speed``, ``dt``, ``resolution`` or
        ``max_robots``.
    UnreachableGoalError
        Some robot or goal sample is walled off from all partners (no finite matching).
    """
    points = _check_starts(starts)
    step_km = _check_positive("speed", speed) * _check_positive("dt", dt)
    if isinstance(max_robots, bool) or not isinstance(max_robots, int | np.integer):
        raise ValueError(f"max_robots must be a positive int, got {max_robots!r}")
    if max_robots < 1:
        raise ValueError(f"max_robots must be a positive int, got {max_robots!r}")
    rng = np.random.default_rng(seed)
    n = points.shape[0]
    goal_points = sample_free_positions(goal, n, truth, rng)

    blocked, res = _oracle_grid(truth, _check_positive("resolution", resolution))
    graph = grid_graph(blocked, res)  # symmetric: a directed Dijkstra
    robot_cells = _free_cells(points, blocked, res, truth.origin)
    goal_cells = _free_cells(goal_points, blocked, res, truth.origin)
    relaxed_distance, relaxed_longest = _relaxation(graph, robot_cells, goal_cells)

    m = min(n, int(max_robots))
    exact = m == n
    if not exact:
        robot_cells = robot_cells[rng.choice(n, size=m, replace=False)]
        goal_cells = goal_cells[:m]
    distance, longest = _assignments(_geodesics(graph, robot_cells, goal_cells, blocked))
    if exact:
        how = f"exact min-sum and bottleneck assignments of all {n} robots"
    else:
        distance = max(distance, relaxed_distance)
        longest = max(longest, relaxed_longest)
        how = (
            f"assignments of a seeded subsample of {m} of {n} robots (estimates), each raised "
            "to the nearest-partner lower bound over all robots"
        )
    return OracleBound(
        distance_km=distance,
        longest_km=longest,
        steps=int(math.ceil(longest / step_km * (1.0 - _STEP_EPS))),
        n_robots=n,
        n_matched=m,
        resolution=res,
        exact=exact,
        relaxed_distance_km=relaxed_distance,
        relaxed_longest_km=relaxed_longest,
        method=f"{how}; 8-connected {res:g} km grid of the true map, no corner cutting",
    )


def _check_starts(starts: ArrayLike) -> np.ndarray:
    points = np.asarray(starts, dtype=float)
    if points.ndim != 2 or points.shape[1] != 2 or points.shape[0] == 0:
        raise ValueError(f"starts must have shape (N, 2) with N >= 1, got {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError("starts contains non-finite positions")
    return points


def _assignments(cost: np.ndarray) -> tuple[float, float]:
    """Mean matched cost of the min-sum assignment and the bottleneck cost (decision 4)."""
    try:
        rows, cols = linear_sum_assignment(cost)
    except ValueError as exc:  # scipy: "cost matrix is infeasible"
        raise UnreachableGoalError(f"the oracle finds no finite matching: {exc}") from exc
    matched = cost[rows, cols]
    return float(matched.mean()), bottleneck_assignment_cost(cost, upper=float(matched.max()))


def bottleneck_assignment_cost(cost: ArrayLike, *, upper: float | None = None) -> float:
    """Smallest possible longest edge of a perfect matching (bottleneck assignment).

    Bisection over the sorted distinct finite costs: a candidate c is feasible when the
    bipartite graph of the edges with cost <= c has a perfect matching
    (:func:`scipy.sparse.csgraph.maximum_bipartite_matching`). The search starts at the
    largest of the row and column minima (every row and column needs an edge).

    Parameters
    ----------
    cost : array_like, shape (m, m)
        ``inf`` marks a forbidden pair.
    upper : float, keyword-only, optional
        A cost known to be feasible (e.g. the longest edge of the min-sum assignment).

    Returns
    -------
    float

    Raises
    ------
    ValueError
        A non-square or empty cost matrix, NaN costs, or ``upper`` below the largest row or
        column minimum.
    UnreachableGoalError
        No perfect matching of finite edges exists.
    """
    c = np.asarray(cost, dtype=float)
    if c.ndim != 2 or c.shape[0] != c.shape[1] or c.shape[0] == 0:
        raise ValueError(f"cost must be a non-empty square matrix, got shape {c.shape}")
    if np.isnan(c).any():
        raise ValueError("cost contains NaN")
    lower = max(float(c.min(axis=1).max()), float(c.min(axis=0).max()))
    if not math.isfinite(lower):
        raise UnreachableGoalError("a row or column of the cost matrix has no finite entry")
    top = math.inf if upper is None else float(upper)
    candidates = np.unique(c[np.isfinite(c) & (c >= lower) & (c <= top)])
    if candidates.size == 0:
        raise ValueError(f"upper = {top} is below the largest row or column minimum {lower}")
    lo, hi = 0, candidates.size - 1
    if not _has_perfect_matching(c <= candidates[hi]):
        raise UnreachableGoalError("no perfect matching of finite edges exists")
    while lo < hi:  # invariant: candidates[hi] is feasible, everything below lo is not
        mid = (lo + hi) // 2
        if _has_perfect_matching(c <= candidates[mid]):
            hi = mid
        else:
            lo = mid + 1
    return float(candidates[hi])


def _has_perfect_matching(allowed: np.ndarray) -> bool:
    match = csgraph.maximum_bipartite_matching(sparse.csr_matrix(allowed), perm_type="column")
    return bool(np.all(match >= 0))


def _oracle_grid(truth: OccupancyGrid, resolution: float) -> tuple[np.ndarray, float]:
    """Blocked cells of the coarse grid, shape (cy, cx), and its cell side (decision 1)."""
    blocked = GridPathPlanner(np.zeros((0, 2)), resolution=resolution).coarse_blocked(truth)
    if blocked.all():
        raise UnreachableGoalError("the oracle grid has no free cell")
    return blocked, max(1, round(resolution / truth.resolution)) * truth.resolution


def _free_cells(
    points: np.ndarray, blocked: np.ndarray, res: float, origin: tuple[float, float]
) -> np.ndarray:
    """Flat index of each point's coarse cell, moved to the nearest free cell (decision 3)."""
    cy, cx = blocked.shape
    cols = np.clip(np.floor((points[:, 0] - origin[0]) / res), 0, cx - 1).astype(np.intp)
    rows = np.clip(np.floor((points[:, 1] - origin[1]) / res), 0, cy - 1).astype(np.intp)
    if blocked[rows, cols].any():
        _, (near_r, near_c) = ndimage.distance_transform_edt(blocked, return_indices=True)
        rows, cols = near_r[rows, cols], near_c[rows, cols]
    return rows * cx + cols


def _relaxation(
    graph: sparse.csr_matrix, robot_cells: np.ndarray, goal_cells: np.ndarray
) -> tuple[float, float]:
    """Nearest-partner lower bounds (mean, longest) over all robots and goal samples."""
    to_goal = csgraph.dijkstra(graph, indices=np.unique(goal_cells), min_only=True)
    to_robot = csgraph.dijkstra(graph, indices=np.unique(robot_cells), min_only=True)
    robot_nearest, goal_nearest = to_goal[robot_cells], to_robot[goal_cells]
    if not (np.isfinite(robot_nearest).all() and np.isfinite(goal_nearest).all()):
        raise UnreachableGoalError(
            "the oracle finds a robot or a goal sample walled off from every partner "
            "on the true map"
        )
    mean = max(float(robot_nearest.mean()), float(goal_nearest.mean()))
    longest = max(float(robot_nearest.max()), float(goal_nearest.max()))
    return mean, longest


def _geodesics(
    graph: sparse.csr_matrix,
    row_cells: np.ndarray,
    col_cells: np.ndarray,
    blocked: np.ndarray,
    *,
    separate: bool = True,
) -> np.ndarray:
    """Graph distances between the cells, shape (len(row_cells), len(col_cells)).

    Direct: one Dijkstra per distinct cell of the side with fewer of them, in blocks of
    ``_SOURCE_BLOCK`` sources (the graph is symmetric, so either side may be the source).
    Through a separator, when one has fewer free cells than that side has distinct cells: a
    grid column (or row) strictly between the two sides' cells, crossed by every path from
    one side to the other (a move of the 8-connected graph changes the column by at most
    one), so ``d(a, b) = min over its free cells s of d(a, s) + d(s, b)``, one Dijkstra per
    free cell of the separator (decision "oracle geodesics on the 8-connected grid");
    ``separate=False`` forces the direct path (benchmarks).
    """
    row_src, row_inv = np.unique(row_cells, return_inverse=True)
    col_src, col_inv = np.unique(col_cells, return_inverse=True)
    separator = _separator(blocked, row_src, col_src) if separate else blocked.ravel()
    if separator.size < min(row_src.size, col_src.size):
        table = _through_separator(graph, separator, row_src, col_src)
        return table[row_inv][:, col_inv]
    transpose = col_src.size < row_src.size
    sources, targets = (col_src, row_cells) if transpose else (row_src, col_cells)
    table = np.empty((sources.size, targets.size))
    for start in range(0, sources.size, _SOURCE_BLOCK):  # blocks of sources, not cells
        block = sources[start : start + _SOURCE_BLOCK]
        table[start : start + block.size] = csgraph.dijkstra(graph, indices=block)[:, targets]
    return table[col_inv].T if transpose else table[row_inv]


def _separator(blocked: np.ndarray, cells_a: np.ndarray, cells_b: np.ndarray) -> np.ndarray:
    """Flat indices of the free cells of the grid column or row, strictly between the cells
    ``cells_a`` and ``cells_b``, with the fewest free cells; every cell of the grid when no
    column or row lies strictly between them."""
    cy, cx = blocked.shape
    free = ~blocked
    best = np.arange(cy * cx)
    # two candidates: the columns, then the rows between the two sides
    for coord_a, coord_b, per_line, line_cells in (
        (
            cells_a % cx,
            cells_b % cx,
            free.sum(axis=0),
            lambda k: np.flatnonzero(free[:, k]) * cx + k,
        ),
        (
            cells_a // cx,
            cells_b // cx,
            free.sum(axis=1),
            lambda k: k * cx + np.flatnonzero(free[k]),
        ),
    ):
        lo = min(coord_a.max(), coord_b.max()) + 1
        hi = max(coord_a.min(), coord_b.min())  # lines lo .. hi - 1 lie strictly between
        if lo >= hi:  # the two sides overlap along this axis
            continue
        flat = line_cells(lo + int(np.argmin(per_line[lo:hi])))
        if flat.size < best.size:
            best = flat
    return best


def _through_separator(
    graph: sparse.csr_matrix, separator: np.ndarray, row_src: np.ndarray, col_src: np.ndarray
) -> np.ndarray:
    """min over separator cells s of d(row, s) + d(s, col), shape (rows, cols)."""
    to_rows = np.empty((separator.size, row_src.size))
    to_cols = np.empty((separator.size, col_src.size))
    for start in range(0, separator.size, _SOURCE_BLOCK):  # blocks of sources, not cells
        block = separator[start : start + _SOURCE_BLOCK]
        dist = csgraph.dijkstra(graph, indices=block)
        to_rows[start : start + block.size] = dist[:, row_src]
        to_cols[start : start + block.size] = dist[:, col_src]
    table = np.full((row_src.size, col_src.size), np.inf)
    chunk = max(1, _MINPLUS_ELEMENTS // max(1, table.size))
    for start in range(0, separator.size, chunk):  # (chunk, rows, cols) at a time
        part = to_rows[start : start + chunk, :, None] + to_cols[start : start + chunk, None, :]
        np.minimum(table, part.min(axis=0), out=table)
    return table
