"""The simulator loop shared by every method (Algorithm 1, lines 1–18).

Each step: sense → update the map → (re)plan → next target → APF control → integrate
(eq. 5, single integrator, eq. 61) → record; the loop stops at success or at ``max_steps``.

Methods plug in through one small interface, :class:`SwarmMethod`: ``reset`` once with the
initial robot positions and map, then ``target`` every step, returning either a target PDF
(ADOC, PDF-APF) or one target point per robot (SAPF, SPP). Everything else — sensing,
mapping, APF repulsion, the speed rule, the success rule and the metrics — is the same for
every method.

Decisions
---------
* Initial positions are sampled from the initial GMM and re-drawn (vectorised rejection, at
  most 100 rounds) where a sample falls outside the region or inside a TRUE obstacle: a robot
  cannot start inside a wall.
* ``feedback="measured"`` (beyond the paper): at every replan the ADOC planner receives the
  robots' actual distribution, estimated as weights on the roadmap components G (each robot
  assigned to the goal component whose 95% ellipse holds it, else to the collocation component
  of its grid cell), instead of the planned PDF.
* The final WG distance is measured between that estimate and the goal GMM.
* Restart (beyond the paper): Algorithm 1 loops while φ_k ≠ φ_f. When the *planned* PDF has
  reached φ_f but the robots have not met the success rule ``planner.restart_after_steps``
  (50) steps later, ADOC plans again from the measured robot PDF (same estimate as above);
  the record of that replan has reason ``"restart"``. 0 disables it. Measured on the paper
  scenario: without it the swarm ends with goal shares [0.35, 0.46, 0.13] against
  [0.3, 0.4, 0.3] and never succeeds.
* A goal that turns out unreachable ends the run at once with ``status="unreachable"``; a
  transport solve that ends non-optimal (after any configured fallbacks) ends it with
  ``status="solver_failed"``. Both keep what was recorded and say why in ``message``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from adoc_cvx.config import ScenarioConfig, apf_params, swarm_estimator
from adoc_cvx.control import APFController
from adoc_cvx.exceptions import SolverError, UnreachableGoalError
from adoc_cvx.mapping import make_mapper
from adoc_cvx.ot import GMM
from adoc_cvx.planning.arrival import check_success
from adoc_cvx.sim.metrics import summarize
from adoc_cvx.sim.protocol import MethodFactory
from adoc_cvx.world import OccupancyGrid, rasterize

__all__ = [
    "StepInfo",
    "SimulationResult",
    "simulate",
    "sample_initial_positions",
]


@dataclass(frozen=True)
class StepInfo:
    """Progress of a run, handed to the ``progress`` callback after every step."""

    step: int
    max_steps: int
    arrived_fraction: float
    replans: int
    step_time_s: float
    elapsed_s: float


@dataclass(frozen=True)
class SimulationResult:
    """Everything one run produced.

    Attributes
    ----------
    method : str
    status : str
        ``"success"``, ``"max_steps"``, ``"unreachable"``, ``"solver_failed"`` or
        ``"interrupted"``.
    message : str
    positions : ndarray, shape (T + 1, N, 2)
        Robot positions at every step (km).
    metrics : dict
        The keys of ``metrics.json``.
    series_steps : ndarray, shape (S,)
        Steps at which the series below were recorded.
    wg_distance_series : ndarray, shape (S,)
        WG distance from the robots' estimated distribution to the goal.
    arrived_series : ndarray, shape (S,)
        Fraction of robots inside a goal ellipse.
    planned_pdfs : list of (int, GMM)
        The method's target PDF at recorded steps (empty for point-target methods).
    map_snapshots : list of (int, OccupancyGrid)
        The learned map m_k at step 0, at every replan and at the end.
    replan_records : list
    timings : dict
        Wall seconds per part (mapping, planning, control, metrics).
    """

    method: str
    status: str
    message: str
    positions: np.ndarray
    metrics: dict
    series_steps: np.ndarray
    wg_distance_series: np.ndarray
    arrived_series: np.ndarray
    planned_pdfs: list = field(default_factory=list)
    map_snapshots: list = field(default_factory=list)
    replan_records: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    truth: OccupancyGrid | None = None
    prior: OccupancyGrid | None = None

    @property
    def success(self) -> bool:
        return self.status == "success"


def sample_initial_positions(
    initial: GMM, n: int, truth: OccupancyGrid, rng: np.random.Generator
) -> np.ndarray:
    """``n`` robot positions drawn from ``initial``, none outside the region or in an obstacle.

    Returns
    -------
    ndarray, shape (n, 2)

    Raises
    ------
    ValueError
        If after 100 rounds of re-drawing some samples still fall in obstacles.
    """
    positions = initial.sample(n, rng)
    for _ in range(100):
        bad = truth.is_occupied(positions)
        if not bad.any():
            return positions
        positions[bad] = initial.sample(int(bad.sum()), rng)
    raise ValueError(
        "could not place the robots: the initial GMM puts almost all its mass outside the "
        "region or inside true obstacles"
    )


def _record_every(max_steps: int) -> int:
    return max(1, max_steps // 200)


def simulate(
    config: ScenarioConfig,
    method_factory: MethodFactory,
    *,
    progress: Callable[[StepInfo], None] | None = None,
) -> SimulationResult:
    """Run one method on one scenario.

    Parameters
    ----------
    config : ScenarioConfig
        The validated scenario (see :mod:`adoc_cvx.config`).
    method_factory : callable
        ``method_factory(config, *, rng) -> SwarmMethod``, called once after the robots'
        initial positions are drawn from ``rng`` (the registry of :mod:`adoc_cvx.methods`
        maps ``planner.method`` to one: the simulator never imports the methods).
    progress : callable, optional
        Called with a :class:`StepInfo` after every step.

    Returns
    -------
    SimulationResult
        Also when interrupted with Ctrl-C (``status="interrupted"``) or when a goal turns
        out unreachable (``status="unreachable"``).
    """
    rng = np.random.default_rng(config.seed)
    t_start = time.perf_counter()
    res = config.mapping.resolution
    truth = rasterize(config.obstacles.truth, config.region, res)
    prior = rasterize(config.obstacles.prior, config.region, res)
    mapper = make_mapper(
        config.mapping.kind,
        truth=truth,
        prior=prior,
        sensor_radius=config.sensor.radius,
        occlusion=config.sensor.occlusion,
        params=config.mapping.params,
    )
    positions = sample_initial_positions(config.initial, config.robots.count, truth, rng)
    method = method_factory(config, rng=rng)
    controller = APFController(apf_params(config))
    goal = config.goal
    sc = config.success

    timings = {"mapping_s": 0.0, "planning_s": 0.0, "control_s": 0.0, "metrics_s": 0.0}
    frames = [positions.copy()]
    series_steps: list[int] = []
    wg_series: list[float] = []
    arrived_series: list[float] = []
    planned: list[tuple[int, GMM]] = []
    snapshots: list[tuple[int, OccupancyGrid]] = []
    every = _record_every(config.time.max_steps)
    measure = swarm_estimator(config)

    t0 = time.perf_counter()
    update = mapper.update(positions)
    obstacle_map = mapper.obstacle_map()
    snapshots.append((0, obstacle_map))
    method.reset(positions, obstacle_map)
    timings["mapping_s"] += time.perf_counter() - t0

    status, message = "max_steps", f"stopped at max_steps = {config.time.max_steps}"
    n_records_seen = 0
    k = 0
    try:
        for k in range(config.time.max_steps):
            t_step = time.perf_counter()
            if k > 0:
                t0 = time.perf_counter()
                update = mapper.update(positions)
                obstacle_map = mapper.obstacle_map()
                timings["mapping_s"] += time.perf_counter() - t0
            t0 = time.perf_counter()
            target = method.target(k, positions, obstacle_map, update)
            timings["planning_s"] += time.perf_counter() - t0
            records = method.replan_records
            if len(records) > n_records_seen:
                n_records_seen = len(records)
                snapshots.append((k, obstacle_map))
            t0 = time.perf_counter()
            step = controller.step(
                positions,
                obstacle_map,
                target_pdf=target.pdf,
                target_points=target.points,
                final_target=target.final,
            )
            positions = step.new_positions
            frames.append(positions.copy())
            timings["control_s"] += time.perf_counter() - t0

            t0 = time.perf_counter()
            check = check_success(positions, goal, sc)
            if k % every == 0 or check.success:
                series_steps.append(k + 1)
                wg_series.append(measure.wg_distance(positions))
                arrived_series.append(check.arrived_fraction)
                if target.pdf is not None:
                    planned.append((k + 1, target.pdf))
            timings["metrics_s"] += time.perf_counter() - t0
            if progress is not None:
                now = time.perf_counter()
                progress(
                    StepInfo(
                        step=k + 1,
                        max_steps=config.time.max_steps,
                        arrived_fraction=check.arrived_fraction,
                        replans=len(records),
                        step_time_s=now - t_step,
                        elapsed_s=now - t_start,
                    )
                )
            if check.success:
                status, message = "success", f"goal distribution reached at step {k + 1}"
                break
    except UnreachableGoalError as exc:
        status, message = "unreachable", str(exc)
    except SolverError as exc:
        status, message = "solver_failed", f"step {k}: {exc}"
    except KeyboardInterrupt:
        status, message = "interrupted", f"interrupted by the user at step {k}"

    snapshots.append((len(frames) - 1, obstacle_map))
    trajectory = np.stack(frames)
    solution_time = time.perf_counter() - t_start
    metrics = summarize(
        trajectory,
        dt=config.time.dt,
        truth=truth,
        goal=goal,
        speed=config.robots.speed,
        success_fraction=sc.fraction,
        mahalanobis2=sc.mahalanobis2,
        weight_tolerance=sc.weight_tolerance,
    )
    metrics = {
        "method": method.name,
        "status": status,
        **metrics,
        "solution_time_s": solution_time,
        "final_wg_distance": measure.wg_distance(positions),
        "replans": len(method.replan_records),
        "n_robots": int(trajectory.shape[1]),
        "message": message,
        "timings_s": dict(timings),
        "planning_time_by_part_s": _planning_parts(method.replan_records),
    }
    metrics["success"] = status == "success"
    return SimulationResult(
        method=method.name,
        status=status,
        message=message,
        positions=trajectory,
        metrics=metrics,
        series_steps=np.asarray(series_steps, dtype=int),
        wg_distance_series=np.asarray(wg_series, dtype=float),
        arrived_series=np.asarray(arrived_series, dtype=float),
        planned_pdfs=planned,
        map_snapshots=snapshots,
        replan_records=list(method.replan_records),
        timings=timings,
        truth=truth,
        prior=prior,
    )


def _planning_parts(records: list[Any]) -> dict[str, float]:
    parts = ("time_edge_costs_s", "time_shortest_paths_s", "time_lp_s", "time_total_s")
    return {p: float(sum(getattr(r, p, 0.0) for r in records)) for p in parts}
