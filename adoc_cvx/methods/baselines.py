"""The paper's baselines (Section VIII-A), as methods of the shared simulator.

Every baseline uses the same sensing, online map, APF repulsion (56), speed rule and success
rule as ADOC; only the attraction differs:

* **PDF-APF** — the attractive potential (53) with the planned PDF replaced by the goal PDF.
* **SAPF** — N goal positions sampled from the goal PDF and assigned to the robots
  (interchangeable robots: an optimal assignment on Euclidean distances,
  :func:`scipy.optimize.linear_sum_assignment`); each robot is attracted to its own position.
* **SPP** — the same sampled and assigned goal positions; at every step each robot follows a
  shortest path to its goal on a grid graph of the latest map m_k, with the repulsion of (56).

Decisions (docs/decisions.md, "methods (baselines)"):

* SAPF and SPP share one assignment
* baseline goal samples hold every weight exactly

Decisions (docs/decisions.md, "planning"):

* coarse grid shortest paths

Decisions (docs/decisions.md, "control"):

* target points in a quadratic-then-conic well
* per-robot targets keep constant speed
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from adoc_cvx.config import ScenarioConfig
from adoc_cvx.mapping import MapUpdate
from adoc_cvx.ot import GMM
from adoc_cvx.planning import BaselineParams, GridPathPlanner
from adoc_cvx.sim.protocol import MethodTarget
from adoc_cvx.world import OccupancyGrid

__all__ = [
    "PDFAPFMethod",
    "SAPFMethod",
    "SPPMethod",
    "assign_goals",
    "GridPathPlanner",
    "SPPReplanRecord",
]


_DEFAULTS = BaselineParams()


def assign_goals(
    starts: np.ndarray, goals: np.ndarray, *, exact_max: int = _DEFAULTS.assignment_exact_max
) -> np.ndarray:
    """Assign one goal to each start minimising the total Euclidean distance.

    Parameters
    ----------
    starts, goals : ndarray, shape (N, 2)
    exact_max : int
        Largest N solved as one dense assignment; above it, blocks of this size after sorting
        both sets along y (default: :class:`~adoc_cvx.planning.BaselineParams`'
        ``assignment_exact_max``).

    Returns
    -------
    ndarray of int, shape (N,)
        A permutation: robot i goes to ``goals[perm[i]]``.
    """
    n = starts.shape[0]
    if goals.shape[0] != n:
        raise ValueError(f"{n} starts but {goals.shape[0]} goals")
    if n <= exact_max:
        cost = np.linalg.norm(starts[:, None, :] - goals[None, :, :], axis=-1)
        rows, cols = linear_sum_assignment(cost)
        perm = np.empty(n, dtype=np.intp)
        perm[rows] = cols
        return perm
    order_s = np.argsort(starts[:, 1], kind="stable")
    order_g = np.argsort(goals[:, 1], kind="stable")
    perm = np.empty(n, dtype=np.intp)
    for lo in range(0, n, exact_max):  # a loop over blocks, not robots
        s_idx = order_s[lo : lo + exact_max]
        g_idx = order_g[lo : lo + exact_max]
        cost = np.linalg.norm(starts[s_idx, None, :] - goals[None, g_idx, :], axis=-1)
        rows, cols = linear_sum_assignment(cost)
        perm[s_idx[rows]] = g_idx[cols]
    return perm


class PDFAPFMethod:
    """PDF-APF: attraction (53) toward the goal PDF itself."""

    name = "pdf-apf"
    control_law = "apf"  # the paper's APF toward phi_f, none of ADOC's rules

    def __init__(self, config: ScenarioConfig, *, rng: np.random.Generator | None = None) -> None:
        self._goal = config.goal

    @property
    def replan_records(self) -> list:
        return []

    def reset(self, positions: np.ndarray, obstacle_map: OccupancyGrid) -> None:
        return None

    def target(
        self, step: int, positions: np.ndarray, obstacle_map: OccupancyGrid, map_update: MapUpdate
    ) -> MethodTarget:
        return MethodTarget(pdf=self._goal, final=True)


class SAPFMethod:
    """SAPF: each robot attracted to its own goal position sampled from the goal PDF."""

    name = "sapf"
    control_law = "apf"

    def __init__(self, config: ScenarioConfig, *, rng: np.random.Generator) -> None:
        self._goal = config.goal
        self._rng = rng
        self._exact_max = config.planner.baselines.assignment_exact_max
        self.goal_points: np.ndarray | None = None

    @property
    def replan_records(self) -> list:
        return []

    def reset(self, positions: np.ndarray, obstacle_map: OccupancyGrid) -> None:
        samples = _sample_free(self._goal, positions.shape[0], obstacle_map, self._rng)
        perm = assign_goals(positions, samples, exact_max=self._exact_max)
        self.goal_points = samples[perm]

    def target(
        self, step: int, positions: np.ndarray, obstacle_map: OccupancyGrid, map_update: MapUpdate
    ) -> MethodTarget:
        return MethodTarget(points=self.goal_points)


def _sample_free(gmm: GMM, n: int, grid: OccupancyGrid, rng: np.random.Generator) -> np.ndarray:
    """Stratified samples of ``gmm`` (every component's share exact to rounding), each re-drawn
    from its own component (vectorised, bounded rounds) where it falls in an obstacle."""
    labels = gmm.stratified_labels(n)
    pts = gmm.sample_components(labels, rng)
    for _ in range(100):
        bad = grid.is_occupied(pts)
        if not bad.any():
            break
        pts[bad] = gmm.sample_components(labels[bad], rng)
    return pts


@dataclass(frozen=True)
class SPPReplanRecord:
    """One recomputation of SPP's shortest paths (the coarse grid changed)."""

    step: int
    n_sources: int
    n_nodes: int
    time_total_s: float
    reason: str


class SPPMethod:
    """SPP: per-robot shortest paths on the latest map toward assigned goal positions."""

    name = "spp"
    control_law = "apf"

    def __init__(self, config: ScenarioConfig, *, rng: np.random.Generator) -> None:
        self._goal = config.goal
        self._rng = rng
        self._resolution = config.planner.baselines.spp_resolution
        self._exact_max = config.planner.baselines.assignment_exact_max
        self._clearance = config.control.rho_obstacle
        self._records: list[SPPReplanRecord] = []
        self.paths: GridPathPlanner | None = None

    @property
    def replan_records(self) -> list:
        return self._records

    def reset(self, positions: np.ndarray, obstacle_map: OccupancyGrid) -> None:
        samples = _sample_free(self._goal, positions.shape[0], obstacle_map, self._rng)
        perm = assign_goals(positions, samples, exact_max=self._exact_max)
        self.paths = GridPathPlanner(
            samples[perm], resolution=self._resolution, clearance=self._clearance
        )
        self._records.clear()

    def target(
        self, step: int, positions: np.ndarray, obstacle_map: OccupancyGrid, map_update: MapUpdate
    ) -> MethodTarget:
        if self.paths is None:
            raise RuntimeError("reset() must be called before target()")
        t0 = time.perf_counter()
        if self.paths.update(obstacle_map):
            self._records.append(
                SPPReplanRecord(
                    step=step,
                    n_sources=self.paths.n_sources,
                    n_nodes=int(np.prod(self.paths._shape)),
                    time_total_s=time.perf_counter() - t0,
                    reason="initial" if step == 0 else "map_change",
                )
            )
        return MethodTarget(points=self.paths.waypoints(positions))
