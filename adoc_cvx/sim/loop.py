"""The simulator loop shared by every method (Algorithm 1, lines 1–18).

Each step: sense → update the map → (re)plan → next target → APF control → safety layer →
integrate (eq. 5, single integrator, eq. 61) → record; the loop stops at success or at
``max_steps``.

Methods plug in through one small interface, :class:`SwarmMethod`: ``reset`` once with the
initial robot positions and map, then ``target`` every step, returning either a target PDF
(ADOC, PDF-APF) or one target point per robot (SAPF, SPP). Everything else — sensing,
mapping, APF repulsion, the speed rule, the safety layer, the success rule and the
metrics — is the same for every method.

Decisions (docs/decisions.md, "sim and metrics"):

* initial positions re-drawn out of obstacles
* unreachable goals and solver failures end the run
* success rule uses the 99 percent ellipse

Decisions (docs/decisions.md, "planning"):

* measured feedback on the roadmap components

Decisions (docs/decisions.md, "methods (baselines)"):

* restart from the measured PDF

Decisions (docs/decisions.md, "io, api and CLI"):

* Ctrl-C keeps what was recorded

Decisions (docs/decisions.md, "control"):

* robot bodies and a safety layer (`robots.radius`, `control/safety.py`)
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Executor
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from adoc_cvx.config import ScenarioConfig, apf_params, swarm_estimator, tracking_params
from adoc_cvx.control import (
    APFController,
    SafetyParams,
    TransportController,
    enforce_safety,
    law_diagnostics,
    make_controller,
)
from adoc_cvx.exceptions import ConfigError, SolverError, UnreachableGoalError
from adoc_cvx.mapping import make_mapper
from adoc_cvx.ot import GMM
from adoc_cvx.planning import SuccessCheck, SwarmEstimator, check_success
from adoc_cvx.sim.background import MetricWork
from adoc_cvx.sim.environment import run_environment
from adoc_cvx.sim.metrics import summarize
from adoc_cvx.sim.protocol import MethodFactory, SwarmMethod
from adoc_cvx.sim.sampling import CrowdedSamplesError, sample_free_positions
from adoc_cvx.world import ChangingWorld, OccupancyGrid, rasterize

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
    planned_distance_series : ndarray, shape (S,)
        Length (km) of the planned PDF's own path up to each recorded step
        (:func:`~adoc_cvx.sim.planned_distance_km`); empty for point-target methods.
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
    planned_distance_series: np.ndarray = field(default_factory=lambda: np.zeros(0))
    map_snapshots: list = field(default_factory=list)
    replan_records: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    truth: OccupancyGrid | None = None
    prior: OccupancyGrid | None = None

    @property
    def success(self) -> bool:
        return self.status == "success"


def sample_initial_positions(
    initial: GMM,
    n: int,
    truth: OccupancyGrid,
    rng: np.random.Generator,
    *,
    radius: float = 0.0,
) -> np.ndarray:
    """``n`` robot positions drawn from ``initial``, none outside the region or in an
    obstacle, no two closer than ``2 * radius`` (km).

    Returns
    -------
    ndarray, shape (n, 2)

    Raises
    ------
    ConfigError
        If the robots cannot be separated (naming ``robots.radius`` and ``robots.count``).
    ValueError
        If after :data:`~adoc_cvx.sim.sampling.MAX_REDRAW_ROUNDS` rounds of re-drawing some
        samples still fall in obstacles.
    """
    try:
        return sample_free_positions(initial, n, truth, rng, separation=2.0 * radius)
    except CrowdedSamplesError as exc:
        raise ConfigError(
            f"robots.radius = {radius:g} km with robots.count = {n}: the initial GMM cannot "
            f"hold {n} robots at least {2 * radius:g} km apart ({exc}); lower robots.radius "
            "or robots.count, or widen the initial components"
        ) from exc
    except ValueError as exc:
        raise ValueError(
            "could not place the robots: the initial GMM puts almost all its mass outside the "
            "region or inside true obstacles"
        ) from exc


def _record_every(max_steps: int) -> int:
    return max(1, max_steps // 200)


def simulate(
    config: ScenarioConfig,
    method_factory: MethodFactory,
    *,
    progress: Callable[[StepInfo], None] | None = None,
    on_steps_done: Callable[[SimulationResult], None] | None = None,
    executor: Executor | None = None,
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
    on_steps_done : callable, optional
        Called once after the last step with the result before its metrics (``metrics``
        empty, everything else final), e.g. to start drawing figures while the metrics
        are computed.
    executor : concurrent.futures.Executor, optional
        Where the metric parts that feed nothing back into the run are computed while it
        goes on (:mod:`adoc_cvx.sim.background`); the result is the same as without.

    Returns
    -------
    SimulationResult
        Also when interrupted with Ctrl-C (``status="interrupted"``) or when a goal turns
        out unreachable (``status="unreachable"``).
    """
    rng = np.random.default_rng(config.seed)
    t_start = time.perf_counter()
    setup = _set_up(config, method_factory, rng)
    record = _Record(
        every=_record_every(config.time.max_steps), work=MetricWork(executor, config.initial)
    )
    swarm = _start(setup, record)
    if not config.obstacles.events:  # else the final truth is not known yet
        record.work.start_oracle(
            record.frames[0], config.goal, setup.truth, speed=config.robots.speed, dt=config.time.dt
        )
    status, message = _run_steps(config, setup, swarm, record, t_start, progress)
    record.work.steps_done()
    record.snapshots.append((len(record.frames) - 1, swarm.obstacle_map))
    trajectory = np.stack(record.frames)
    record.planned_km, planned_series = record.work.planned_lengths(record.planned_marks)
    solution_time = time.perf_counter() - t_start
    result = SimulationResult(
        method=setup.method.name,
        status=status,
        message=message,
        positions=trajectory,
        metrics={},
        series_steps=np.asarray(record.series_steps, dtype=int),
        wg_distance_series=np.asarray(record.wg_series, dtype=float),
        arrived_series=np.asarray(record.arrived_series, dtype=float),
        planned_pdfs=record.planned,
        planned_distance_series=np.asarray(planned_series, dtype=float),
        map_snapshots=record.snapshots,
        replan_records=list(setup.method.replan_records),
        timings=record.timings,
        truth=setup.truth,
        prior=setup.prior,
    )
    if on_steps_done is not None:
        on_steps_done(result)
    metrics = _metrics(config, setup, swarm, record, trajectory, solution_time, status, message)
    return replace(result, metrics=metrics)


def initial_grids(config: ScenarioConfig) -> tuple[OccupancyGrid, OccupancyGrid]:
    """The true map at step 0 and the prior map of a scenario, as a run rasterises them
    (:attr:`SimulationResult.truth`, :attr:`SimulationResult.prior`)."""
    world, prior = _world_and_prior(config)
    return world.grid, prior


def _world_and_prior(config: ScenarioConfig) -> tuple[ChangingWorld, OccupancyGrid]:
    res = config.mapping.resolution
    world = ChangingWorld(config.obstacles.truth, config.obstacles.events, config.region, res)
    return world, rasterize(config.obstacles.prior, config.region, res)


@dataclass(frozen=True)
class _Setup:
    """What one run is made of, built once before the first step."""

    truth: OccupancyGrid  # at step 0
    prior: OccupancyGrid
    world: ChangingWorld  # the true obstacles as events change them
    mapper: Any
    initial_positions: np.ndarray
    method: SwarmMethod
    controller: APFController | TransportController
    safety: SafetyParams
    measure: SwarmEstimator


def _set_up(
    config: ScenarioConfig, method_factory: MethodFactory, rng: np.random.Generator
) -> _Setup:
    """The true and prior maps, the mapper, the robots' start, the method and the controller.

    The order of the draws from ``rng`` is part of the result: first the initial positions,
    then whatever the method factory draws (the same seed gives the same run).
    """
    world, prior = _world_and_prior(config)
    truth = world.grid
    mapper = make_mapper(
        config.mapping.kind,
        truth=truth,
        prior=prior,
        sensor_radius=config.sensor.radius,
        occlusion=config.sensor.occlusion,
        params=config.mapping.params,
    )
    positions = sample_initial_positions(
        config.initial, config.robots.count, truth, rng, radius=config.robots.radius
    )
    method = method_factory(config, rng=rng)
    return _Setup(
        truth=truth,
        prior=prior,
        world=world,
        mapper=mapper,
        initial_positions=positions,
        method=method,
        # a method may fix its law (the baselines use the paper's APF); else ``control.law``
        controller=make_controller(
            apf_params(config), tracking_params(config), law=getattr(method, "control_law", None)
        ),
        safety=config.robots.safety,
        measure=swarm_estimator(config),
    )


@dataclass
class _Swarm:
    """The state carried from one step to the next (mutable, private to the loop)."""

    positions: np.ndarray  # shape (N, 2), km
    obstacle_map: OccupancyGrid  # the learned map m_k
    update: Any  # the mapper's last update (what changed), handed to the method
    trapped: np.ndarray  # shape (N,), robots covered by a shape an event added


@dataclass
class _Record:
    """What a run records as it goes: frames, series, PDFs, map snapshots, timings."""

    every: int  # the series are recorded every ``every`` steps (and at success)
    work: MetricWork  # the planned length, and in an executor the oracle and separations
    frames: list[np.ndarray] = field(default_factory=list)
    series_steps: list[int] = field(default_factory=list)
    wg_series: list[float] = field(default_factory=list)
    arrived_series: list[float] = field(default_factory=list)
    planned: list[tuple[int, GMM]] = field(default_factory=list)
    planned_km: float = 0.0  # the planned PDF's path length, known after the last step
    planned_marks: list[int] = field(default_factory=list)  # planned steps at recorded steps
    snapshots: list[tuple[int, OccupancyGrid]] = field(default_factory=list)
    slowed: list[float] = field(default_factory=list)  # fraction slowed by the safety layer
    timings: dict[str, float] = field(default_factory=lambda: dict.fromkeys(_TIMED, 0.0))
    n_replans_seen: int = 0
    truth_changes: list[tuple[int, OccupancyGrid]] = field(default_factory=list)

    @contextlib.contextmanager
    def timed(self, part: str) -> Iterator[None]:
        """Add the wall time of the ``with`` block to ``timings[part]``."""
        t0 = time.perf_counter()
        yield
        self.timings[part] += time.perf_counter() - t0


_TIMED = ("mapping_s", "planning_s", "control_s", "safety_s", "metrics_s")


def _start(setup: _Setup, record: _Record) -> _Swarm:
    """Step 0: the first sensing and map, and the method's reset on them."""
    positions = setup.initial_positions
    record.frames.append(positions.copy())
    record.work.add_frame(record.frames[-1])
    with record.timed("mapping_s"):
        update = setup.mapper.update(positions)
        obstacle_map = setup.mapper.obstacle_map()
        record.snapshots.append((0, obstacle_map))
        setup.method.reset(positions, obstacle_map)
    trapped = np.zeros(positions.shape[0], dtype=bool)
    return _Swarm(positions=positions, obstacle_map=obstacle_map, update=update, trapped=trapped)


def _run_steps(
    config: ScenarioConfig,
    setup: _Setup,
    swarm: _Swarm,
    record: _Record,
    t_start: float,
    progress: Callable[[StepInfo], None] | None,
) -> tuple[str, str]:
    """Step until success or ``max_steps``; returns ``(status, message)``.

    A goal found unreachable, a failed transport solve and Ctrl-C end the run with their
    status; what was recorded up to then is kept.
    """
    max_steps = config.time.max_steps
    k = 0
    try:
        for k in range(max_steps):
            t_step = time.perf_counter()
            check = _step(k, config, setup, swarm, record)
            if progress is not None:
                now = time.perf_counter()
                progress(
                    StepInfo(
                        step=k + 1,
                        max_steps=max_steps,
                        arrived_fraction=check.arrived_fraction,
                        replans=len(setup.method.replan_records),
                        step_time_s=now - t_step,
                        elapsed_s=now - t_start,
                    )
                )
            if check.success:
                return "success", f"goal distribution reached at step {k + 1}"
    except UnreachableGoalError as exc:
        return "unreachable", str(exc)
    except SolverError as exc:
        return "solver_failed", f"step {k}: {exc}"
    except KeyboardInterrupt:
        return "interrupted", f"interrupted by the user at step {k}"
    return "max_steps", f"stopped at max_steps = {max_steps}"


def _step(
    k: int, config: ScenarioConfig, setup: _Setup, swarm: _Swarm, record: _Record
) -> SuccessCheck:
    """One step k: sense and map, target, APF control, the safety layer and integration
    (eq. 5), record.

    Returns the success check (:func:`~adoc_cvx.planning.check_success`) of the new
    positions.
    """
    if k > 0:
        with record.timed("mapping_s"):
            _apply_events(k, setup, swarm, record)
            swarm.update = setup.mapper.update(swarm.positions)
            swarm.obstacle_map = setup.mapper.obstacle_map()
    free = ~swarm.trapped
    moving = swarm.positions[free]
    with record.timed("planning_s"):
        target = setup.method.target(k, moving, swarm.obstacle_map, swarm.update)
    with record.timed("metrics_s"):
        record.work.add_target(target.pdf)
    n_replans = len(setup.method.replan_records)
    if n_replans > record.n_replans_seen:  # a replan: keep the map it was made on
        record.n_replans_seen = n_replans
        record.snapshots.append((k, swarm.obstacle_map))
    with record.timed("control_s"):
        proposed = swarm.positions
        if moving.shape[0]:
            step = setup.controller.step(
                moving,
                swarm.obstacle_map if target.route_map is None else target.route_map,
                target_pdf=target.pdf,
                target_points=_free_points(target.points, free),
                final_target=target.final,
                scouts=target.scouts,
            )
            proposed = swarm.positions.copy()
            proposed[free] = step.new_positions
    with record.timed("safety_s"):
        safe = enforce_safety(swarm.positions, proposed, swarm.obstacle_map, setup.safety)
        swarm.positions = safe.new_positions
        moving = swarm.positions[free]
        record.slowed.append(safe.slowed_fraction)
        record.frames.append(swarm.positions.copy())
        record.work.add_frame(record.frames[-1])
    with record.timed("metrics_s"):
        # trapped robots are out of the success rule (docs/decisions.md, trapped robots)
        check = check_success(
            moving if moving.shape[0] else swarm.positions,
            config.goal,
            config.success,
            obstacles=setup.world.grid,
        )
        if k % record.every == 0 or check.success:
            record.series_steps.append(k + 1)
            record.wg_series.append(
                setup.measure.wg_distance(moving if moving.shape[0] else swarm.positions)
            )
            record.arrived_series.append(check.arrived_fraction)
            if target.pdf is not None:
                record.planned.append((k + 1, target.pdf))
                record.planned_marks.append(record.work.planned_steps)
    return check


def _apply_events(k: int, setup: _Setup, swarm: _Swarm, record: _Record) -> None:
    """Apply the obstacle events of step k (before sensing): the mapper senses the new truth
    and robots that an added shape covers are trapped (a removal releases them)."""
    covered_before = setup.world.covered(swarm.positions)
    changed = setup.world.advance(k)
    if changed is None:
        return
    setup.mapper.set_truth(setup.world.grid)
    record.truth_changes.append((k, setup.world.grid))
    covered = setup.world.covered(swarm.positions)
    swarm.trapped = (swarm.trapped | (covered & ~covered_before)) & covered


def _free_points(points: np.ndarray | None, free: np.ndarray) -> np.ndarray | None:
    """Per-robot target points of the robots that are not trapped."""
    if points is None or free.all():
        return points
    return points[free] if points.shape[0] == free.shape[0] else points


def _metrics(
    config: ScenarioConfig,
    setup: _Setup,
    swarm: _Swarm,
    record: _Record,
    trajectory: np.ndarray,
    solution_time: float,
    status: str,
    message: str,
) -> dict[str, Any]:
    """The keys of ``metrics.json``, in their order.

    ``trajectory`` has shape (T + 1, N, 2); ``swarm.positions`` is its last row.
    """
    sc = config.success
    free = ~swarm.trapped
    summary = summarize(
        trajectory[:, free] if free.any() else trajectory,
        dt=config.time.dt,
        truth=setup.truth,
        truth_changes=record.truth_changes,
        goal=config.goal,
        speed=config.robots.speed,
        success_fraction=sc.fraction,
        mahalanobis2=sc.mahalanobis2,
        weight_tolerance=sc.weight_tolerance,
        radius=config.robots.radius,
        precomputed=record.work.precomputed(
            every_robot_free=bool(free.all()), truth_changed=bool(record.truth_changes)
        ),
    )
    summary["robots_slowed_fraction"] = float(np.mean(record.slowed)) if record.slowed else 0.0
    summary.update(law_diagnostics(setup.controller))
    records = setup.method.replan_records
    planned = record.planned_km if record.work.last_target is not None else None
    oracle = summary.get("oracle_distance_km")
    return {
        "method": setup.method.name,
        "status": status,
        **summary,
        "planned_distance_km": planned,
        "planned_ratio": planned / oracle if planned is not None and oracle else None,
        "solution_time_s": solution_time,
        "final_wg_distance": setup.measure.wg_distance(
            swarm.positions[free] if free.any() else swarm.positions
        ),
        "replans": len(records),
        "n_robots": int(trajectory.shape[1]),
        "trapped_robots": int(np.count_nonzero(swarm.trapped)),
        "obstacle_events": setup.world.n_events_applied,
        "message": message,
        "timings_s": dict(record.timings),
        "planning_time_by_part_s": _planning_parts(records),
        "success": status == "success",
        "environment": dict(run_environment()),
    }


def _planning_parts(records: list[Any]) -> dict[str, float]:
    parts = ("time_edge_costs_s", "time_shortest_paths_s", "time_lp_s", "time_total_s")
    return {p: float(sum(getattr(r, p, 0.0) for r in records)) for p in parts}
