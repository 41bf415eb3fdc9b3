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
from typing import Any, Protocol

import numpy as np

from adoc_cvx.control import APFController, APFParams
from adoc_cvx.exceptions import SolverError, UnreachableGoalError
from adoc_cvx.gmm import GMM
from adoc_cvx.mapping import MapUpdate, make_mapper
from adoc_cvx.metrics import success_rule, summarize
from adoc_cvx.planner import ADOCPlanner
from adoc_cvx.roadmap import Roadmap, collocation_components
from adoc_cvx.transport import wg_distance
from adoc_cvx.world import OccupancyGrid, rasterize

__all__ = [
    "MethodTarget",
    "SwarmMethod",
    "ADOCMethod",
    "StepInfo",
    "SimulationResult",
    "simulate",
    "sample_initial_positions",
    "estimate_component_weights",
    "check_success",
    "SwarmEstimator",
    "register_method",
    "method_names",
]

GOAL_ELLIPSE_MAHALANOBIS2 = 5.991


@dataclass(frozen=True)
class MethodTarget:
    """What a method asks of the controller this step: a PDF or one point per robot."""

    pdf: GMM | None = None
    points: np.ndarray | None = None
    #: the PDF is the final goal (the plan has reached phi_f): the controller's far-field rule
    #: then counts a component as filled only by the robots inside its 99 % ellipse
    final: bool = False


class SwarmMethod(Protocol):
    """The interface every planning method implements."""

    name: str

    def reset(self, positions: np.ndarray, obstacle_map: OccupancyGrid) -> None: ...

    def target(
        self,
        step: int,
        positions: np.ndarray,
        obstacle_map: OccupancyGrid,
        map_update: MapUpdate,
    ) -> MethodTarget: ...

    @property
    def replan_records(self) -> list[Any]: ...


_METHODS: dict[str, Callable[..., SwarmMethod]] = {}


def register_method(name: str, factory: Callable[..., SwarmMethod]) -> None:
    """Register a method factory ``factory(config, *, rng) -> SwarmMethod`` under ``name``."""
    _METHODS[name] = factory


def method_names() -> list[str]:
    """Names of the registered methods."""
    _load_builtin_methods()
    return sorted(_METHODS)


def _load_builtin_methods() -> None:
    if "pdf-apf" not in _METHODS:
        try:  # the baselines register themselves on import
            import adoc_cvx.baselines  # noqa: F401
        except ImportError:  # pragma: no cover - baselines not available
            pass


def build_method(config: Any, *, rng: np.random.Generator) -> SwarmMethod:
    """Instantiate the method named by ``config.planner.method``."""
    _load_builtin_methods()
    name = config.planner.method
    if name not in _METHODS:
        raise ValueError(f"planner.method: unknown method {name!r}; allowed: {method_names()}")
    return _METHODS[name](config, rng=rng)


# --------------------------------------------------------------------------------------
# ADOC as a SwarmMethod


def estimate_component_weights(
    positions: np.ndarray,
    component_means: np.ndarray,
    collocation_spacing: float,
    goal: GMM,
    *,
    n_collocation: int,
    grid_shape: tuple[int, int],
) -> np.ndarray:
    """Weights on the roadmap components G = G_C ∪ G_f estimated from robot positions.

    A robot inside the 95% ellipse of a goal component is assigned to the nearest such goal
    (Mahalanobis); any other robot to the collocation component of its grid cell.

    Parameters
    ----------
    positions : ndarray, shape (N, 2)
    component_means : ndarray, shape (K + L, 2)
        Unused beyond its length; kept so callers pass the roadmap's components.
    collocation_spacing : float
    goal : GMM
    n_collocation : int
        K; collocation component index = row * nx + col of the (ny, nx) grid (62).
    grid_shape : tuple of int
        (ny, nx) of the collocation grid.

    Returns
    -------
    ndarray, shape (K + L,)
    """
    n = positions.shape[0]
    prec = np.linalg.inv(goal.covariances)
    diff = positions[:, None, :] - goal.means[None, :, :]
    maha2 = np.einsum("nli,lij,nlj->nl", diff, prec, diff)
    best_goal = np.argmin(maha2, axis=1)
    in_goal = maha2[np.arange(n), best_goal] <= GOAL_ELLIPSE_MAHALANOBIS2
    ny, nx = grid_shape
    cols = np.clip(np.floor(positions[:, 0] / collocation_spacing), 0, nx - 1).astype(np.intp)
    rows = np.clip(np.floor(positions[:, 1] / collocation_spacing), 0, ny - 1).astype(np.intp)
    index = np.where(in_goal, n_collocation + best_goal, rows * nx + cols)
    counts = np.bincount(index, minlength=component_means.shape[0]).astype(float)
    return counts / n


class ADOCMethod:
    """ADOC (Algorithm 1): the macroscopic planner of :mod:`adoc_cvx.planner` as a method."""

    name = "adoc"

    def __init__(self, config: Any, *, rng: np.random.Generator | None = None) -> None:
        pc = config.planner
        width, height = config.region.width, config.region.height
        coll_means, coll_covs = collocation_components(
            width, height, spacing=pc.collocation_spacing, covariance=pc.collocation_covariance
        )
        self._goal = config.goal
        self._estimator = SwarmEstimator(config)
        self._feedback = pc.feedback
        self._initial = config.initial
        self.roadmap = Roadmap(
            coll_means,
            coll_covs,
            config.goal,
            d_th=pc.d_th,
            step_length=pc.step_length,
            goal_edge_rule=pc.goal_edge_rule,
            shortest_path_backend=pc.shortest_path_backend,
        )
        self.planner = ADOCPlanner(
            self.roadmap,
            config.goal,
            step_length=pc.step_length,
            prune=pc.prune,
            solver=pc.solver,
            solver_options=dict(pc.solver_options),
            replan_on_map_change=pc.replan_on_map_change,
            d_th=pc.d_th,
            pace=pc.pace,
            pace_quantile=pc.pace_quantile,
            pace_max_speedup=pc.pace_max_speedup,
            fallback_solvers=tuple(pc.fallback_solvers),
            obstacle_mass_bound=pc.obstacle_mass_bound,
        )
        self._success = config.success
        self._settle_steps = int(pc.restart_after_steps)
        self._last_restart = 0
        self.restarts = 0

    @property
    def replan_records(self) -> list[Any]:
        return self.planner.records

    def measured_pdf(self, positions: np.ndarray) -> GMM:
        """The robots' distribution as a GMM on the roadmap components."""
        return self._estimator.gmm(positions)

    def reset(self, positions: np.ndarray, obstacle_map: OccupancyGrid) -> None:
        self.planner.reset(self._initial, obstacle_map)

    def target(
        self,
        step: int,
        positions: np.ndarray,
        obstacle_map: OccupancyGrid,
        map_update: MapUpdate,
    ) -> MethodTarget:
        if (
            self.planner.finished
            and self._settle_steps > 0
            and step - self._last_restart >= self._settle_steps
            and not self._arrived(positions)
        ):
            # the plan is at phi_f but the robots are not: plan again from where they are
            self.planner.restart(self.measured_pdf(positions))
            self._last_restart = step
            self.restarts += 1
        measured = None
        if self._feedback == "measured" and self.planner.replan_due(obstacle_map, map_update):
            measured = self.measured_pdf(positions)
        pdf = self.planner.next_target(obstacle_map, map_update, measured=measured)
        if not self.planner.finished:
            self._last_restart = step
        return MethodTarget(pdf=pdf, final=self.planner.finished)

    def _arrived(self, positions: np.ndarray) -> bool:
        return check_success(positions, self._goal, self._success).success


register_method("adoc", ADOCMethod)


# --------------------------------------------------------------------------------------
# The loop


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


def check_success(positions: np.ndarray, goal: GMM, success: Any) -> Any:
    """The success rule of :func:`adoc_cvx.metrics.success_rule` with the settings of a
    ``SuccessConfig`` (``fraction``, ``mahalanobis2``, ``weight_tolerance``)."""
    return success_rule(
        positions,
        goal,
        fraction=success.fraction,
        mahalanobis2=success.mahalanobis2,
        weight_tolerance=success.weight_tolerance,
    )


def _record_every(max_steps: int) -> int:
    return max(1, max_steps // 200)


def simulate(
    config: Any,
    *,
    progress: Callable[[StepInfo], None] | None = None,
) -> SimulationResult:
    """Run one method on one scenario.

    Parameters
    ----------
    config : ScenarioConfig
        The validated scenario (see :mod:`adoc_cvx.config`); ``config.planner.method`` names
        the method.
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
        **dict(config.mapping.options),
    )
    positions = sample_initial_positions(config.initial, config.robots.count, truth, rng)
    method = build_method(config, rng=rng)
    controller = APFController(_apf_params(config))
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
    measure = SwarmEstimator(config)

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


class SwarmEstimator:
    """The robots' distribution as a GMM on the roadmap components G = G_C ∪ G_f (see
    :func:`estimate_component_weights`), and its WG distance to the goal.

    Used for ``feedback: measured``, for ADOC's restart and for the recorded WG series.
    """

    def __init__(self, config: Any) -> None:
        pc = config.planner
        coll_means, coll_covs = collocation_components(
            config.region.width,
            config.region.height,
            spacing=pc.collocation_spacing,
            covariance=pc.collocation_covariance,
        )
        self.n_collocation = coll_means.shape[0]
        self.means = np.vstack([coll_means, config.goal.means])
        self.covariances = np.concatenate([coll_covs, config.goal.covariances])
        self.goal = config.goal
        self.spacing = pc.collocation_spacing
        self.grid_shape = (
            int(round(config.region.height / pc.collocation_spacing)),
            int(round(config.region.width / pc.collocation_spacing)),
        )

    def gmm(self, positions: np.ndarray) -> GMM:
        """The estimated robot PDF (components with at least one robot)."""
        w = estimate_component_weights(
            positions,
            self.means,
            self.spacing,
            self.goal,
            n_collocation=self.n_collocation,
            grid_shape=self.grid_shape,
        )
        keep = w > 0
        return GMM(w[keep], self.means[keep], self.covariances[keep], normalize=True)

    def wg_distance(self, positions: np.ndarray) -> float:
        """WG distance (17) from the estimated robot PDF to the goal (exact, ``"emd"``)."""
        return float(wg_distance(self.gmm(positions), self.goal, solver="emd").distance)


def _apf_params(config: Any) -> APFParams:
    cc = config.control
    fields = {f for f in APFParams.__dataclass_fields__}
    values = {k: v for k, v in vars(cc).items() if k in fields}
    values["speed"] = config.robots.speed
    values["dt"] = config.time.dt
    return APFParams(**values)
