r"""The planners' parameters: :class:`PlannerParams` (ADOC: roadmap and Algorithm 1) and
:class:`BaselineParams` (the shared options of the SAPF and SPP baselines).

Each dataclass holds its defaults and checks its own values (every rejected value at once,
as one :class:`~adoc_cvx.exceptions.ParameterError` naming the fields); the YAML section
``planner`` of :mod:`adoc_cvx.config` is composed of them. Where the YAML key differs from
the field name the field's metadata says so (``step_length`` is ``planner.D``,
``collocation_spacing`` is ``planner.collocation.spacing``); fields marked ``internal`` are
knobs of the algorithms that the YAML schema does not expose.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal, get_args

import numpy as np

from adoc_cvx.ot import available_solvers, check_solver
from adoc_cvx.params import (
    Checks,
    FrozenMapping,
    ValueEquality,
    covariance_issues,
    freeze,
    option,
)

__all__ = [
    "PlannerParams",
    "BaselineParams",
    "GOAL_EDGE_RULES",
    "SHORTEST_PATH_BACKENDS",
    "PACE_RULES",
    "FEEDBACK_RULES",
    "PATH_COSTS",
]

GoalEdgeRule = Literal["interpolated", "paper"]
ShortestPathBackend = Literal["networkx", "scipy"]
PaceRule = Literal["wg", "max_pair", "mass_quantile"]
FeedbackRule = Literal["planned", "measured"]
PathCost = Literal["w2_squared", "w2"]

GOAL_EDGE_RULES: tuple[str, ...] = get_args(GoalEdgeRule)
SHORTEST_PATH_BACKENDS: tuple[str, ...] = get_args(ShortestPathBackend)
PACE_RULES: tuple[str, ...] = get_args(PaceRule)
FEEDBACK_RULES: tuple[str, ...] = get_args(FeedbackRule)
PATH_COSTS: tuple[str, ...] = get_args(PathCost)


def _default_covariance() -> np.ndarray:
    return 0.5 * np.eye(2)


@dataclass(frozen=True, eq=False)
class PlannerParams(ValueEquality):
    r"""Every option of the ADOC planner (:class:`~adoc_cvx.planning.ADOCPlanner`), its
    roadmap (:class:`~adoc_cvx.planning.Roadmap`) and the ADOC method.

    Parameters
    ----------
    collocation_spacing : float
        Spacing (km) of the collocation grid of eq. (62), > 0 (YAML
        ``collocation.spacing``).
    collocation_covariance : ndarray, shape (2, 2)
        :math:`\Sigma` of every collocation component, symmetric positive definite (YAML
        ``collocation.covariance``); stored read-only.
    d_th : float
        Edge threshold :math:`d_{th}` of (45)–(47), km, > 0.
    step_length : float
        :math:`D` of (52), km per step, > 0 (YAML ``D``).
    prune : float
        Coupling entries and target components below this weight are dropped, in [0, 1).
    solver : str
        CVXPY solver of the LP (48) (or ``"emd"``), by name; stored in its canonical spelling.
    solver_options : mapping
        Passed to the solver; stored as a read-only mapping.
    feedback : {"planned", "measured"}
        What a replan starts from: the planned PDF or the robots' measured distribution.
    goal_edge_rule : {"interpolated", "paper"}
        Obstacle terms on edges into goal components.
    replan_on_map_change : bool
        Replan as soon as a map change raises the cost of the segment being followed.
    shortest_path_backend : {"networkx", "scipy"}
        Backend of the roadmap's cost to go (30).
    pace : {"wg", "max_pair", "mass_quantile"}
        How :math:`T_k` is set from the LP's coupling (see :mod:`adoc_cvx.planning`).
    pace_quantile : float
        Mass quantile of the ``mass_quantile`` pace, in (0, 1].
    pace_max_speedup : float
        Largest speed of a pair under ``mass_quantile``, in units of D, >= 1.
    fallback_solvers : tuple of str
        Solvers tried, in order, when ``solver`` ends non-optimal.
    obstacle_mass_bound : float
        A planned PDF with more obstacle mass than this is flagged and logged, >= 0.
    restart_after_steps : int
        Plan again from the measured PDF this many steps after the plan reached the goal
        without the robots meeting the success rule, >= 0 (0 disables it).
    feedback_tolerance : float
        Under ``feedback: measured`` a planned component is re-planned from its robots only
        when following the plan costs them a detour longer than this (km) plus the grid's
        and the sampling error (:mod:`adoc_cvx.planning.feedback`), >= 0.
    path_cost : {"w2_squared", "w2"}
        Transport term of every edge and move: the paper's :math:`W_2^2` (42), or the length
        :math:`W_2 + \epsilon W_2^2` (``epsilon = tie_break``).
    tie_break : float
        :math:`\epsilon` (1/km) of ``path_cost: w2``, >= 0.
    obstacle_weight : float or None
        Factor on every obstacle term of the edge and move costs, >= 0; None: ``step_length``
        under ``path_cost: w2`` (a step taken inside an obstacle costs one more step of
        travel), 1 under ``w2_squared`` (the paper's (42)). See :attr:`obstacle_factor`.
    scout_fraction : float
        Share :math:`f` of a component's weight sent to look at a believed obstacle its
        route goes around (:mod:`adoc_cvx.planning.scouting`), in [0, 0.25] (0 disables
        scouts).
    goal_tolerance : float or None
        (internal) WG distance at which a target counts as the goal; None: ``step_length``.
    stay_penalty : float or None
        (internal) Extra cost of staying on a node (collocation or goal); None: the transport
        term of a move of ``step_length``.
    replan_tolerance : float
        (internal) Obstacle-mass increase of the segment that triggers a replan, >= 0.
    replan_gain : float
        (internal) Relative drop of the segment's predicted cost to go, under a map that
        frees cells, that triggers a ``"map_cheaper"`` replan, >= 0.
    covariance_tolerance : float
        (internal) Largest W2 (km) between an interpolant's covariance and the one used for
        its obstacle mass, >= 0.
    support_sigmas : float
        (internal) Radius (standard deviations) beyond which a map change is taken not to
        affect a Gaussian's obstacle mass, > 0.
    block_occupied_paths : bool
        (internal) Give ``inf`` cost to moves whose mean path enters a known obstacle.

    Raises
    ------
    ParameterError
        Naming every rejected field.
    """

    collocation_spacing: float = option(1.0, key="collocation.spacing")
    collocation_covariance: np.ndarray = option(
        default_factory=_default_covariance, key="collocation.covariance", shape=(2, 2)
    )
    d_th: float = 4.0
    step_length: float = option(0.05, key="D")
    prune: float = 1e-3
    solver: str = "CLARABEL"
    solver_options: Mapping[str, Any] = option(default_factory=FrozenMapping)
    feedback: FeedbackRule = "planned"
    goal_edge_rule: GoalEdgeRule = "interpolated"
    replan_on_map_change: bool = True
    shortest_path_backend: ShortestPathBackend = "scipy"
    pace: PaceRule = "mass_quantile"
    pace_quantile: float = 0.5
    pace_max_speedup: float = 1.5
    fallback_solvers: tuple[str, ...] = ()
    obstacle_mass_bound: float = 0.05
    restart_after_steps: int = 50
    feedback_tolerance: float = 0.5
    path_cost: PathCost = "w2"
    tie_break: float = 0.05
    obstacle_weight: float | None = None
    scout_fraction: float = 0.01
    goal_tolerance: float | None = option(None, internal=True)
    stay_penalty: float | None = option(None, internal=True)
    replan_tolerance: float = option(1e-3, internal=True)
    replan_gain: float = option(0.05, internal=True)
    covariance_tolerance: float = option(0.025, internal=True)
    support_sigmas: float = option(5.0, internal=True)
    block_occupied_paths: bool = option(True, internal=True)

    def __post_init__(self) -> None:
        check = Checks(self)
        positive = ("collocation_spacing", "d_th", "step_length", "support_sigmas")
        check.number(*positive, rule="must be > 0", test=lambda v: v > 0)
        self._check_covariance(check)
        check.number("prune", rule="must be in [0, 1)", test=lambda v: 0 <= v < 1)
        self._check_solvers(check)
        if check.require(
            "solver_options", isinstance(self.solver_options, Mapping), "must be a mapping"
        ):
            object.__setattr__(self, "solver_options", freeze(self.solver_options))
        check.one_of("feedback", FEEDBACK_RULES)
        check.one_of("goal_edge_rule", GOAL_EDGE_RULES)
        check.one_of("shortest_path_backend", SHORTEST_PATH_BACKENDS)
        check.one_of("pace", PACE_RULES)
        check.one_of("path_cost", PATH_COSTS)
        check.flag("replan_on_map_change", "block_occupied_paths")
        check.number("pace_quantile", rule="must lie in (0, 1]", test=lambda v: 0 < v <= 1)
        check.number("pace_max_speedup", rule="must be >= 1", test=lambda v: v >= 1)
        at_least_0 = (
            "obstacle_mass_bound",
            "replan_tolerance",
            "replan_gain",
            "covariance_tolerance",
            "feedback_tolerance",
            "tie_break",
        )
        check.number(*at_least_0, rule="must be >= 0", test=lambda v: v >= 0)
        check.integer("restart_after_steps", rule="must be >= 0", test=lambda v: v >= 0)
        check.number("scout_fraction", rule="must lie in [0, 0.25]", test=lambda v: 0 <= v <= 0.25)
        for name in ("goal_tolerance", "stay_penalty", "obstacle_weight"):
            if getattr(self, name) is not None:
                check.number(name, rule="must be >= 0 (or None)", test=lambda v: v >= 0)
        check.done()

    @property
    def obstacle_factor(self) -> float:
        """The factor on the obstacle terms: ``obstacle_weight``, or its default by
        ``path_cost`` (``step_length`` under ``"w2"``, 1 under ``"w2_squared"``)."""
        if self.obstacle_weight is not None:
            return float(self.obstacle_weight)
        return self.step_length if self.path_cost == "w2" else 1.0

    def _check_covariance(self, check: Checks) -> None:
        name = "collocation_covariance"
        try:
            cov = np.array(self.collocation_covariance, dtype=float)
        except (TypeError, ValueError):
            cov = np.zeros(0)
        if not check.require(name, cov.shape == (2, 2), "must be a 2 x 2 matrix"):
            return
        if not check.require(name, bool(np.isfinite(cov).all()), "must be finite", value=cov):
            return
        for _, rule in covariance_issues(cov[None]):
            check.require(name, False, rule, value=cov)
        cov.setflags(write=False)
        object.__setattr__(self, name, cov)

    def _check_solvers(self, check: Checks) -> None:
        installed = f"not an installed solver; installed solvers: {', '.join(available_solvers())}"
        try:
            object.__setattr__(self, "solver", check_solver(self.solver))
        except ValueError:
            check.require("solver", False, installed)
        names = self.fallback_solvers
        if not check.require(
            "fallback_solvers",
            isinstance(names, list | tuple) and all(isinstance(s, str) for s in names),
            "must be a sequence of solver names",
        ):
            return
        canonical = []
        for i, name in enumerate(names):
            try:
                canonical.append(check_solver(name))
            except ValueError:
                check.require(f"fallback_solvers[{i}]", False, installed, value=name)
        object.__setattr__(self, "fallback_solvers", tuple(canonical))


@dataclass(frozen=True)
class BaselineParams:
    """Options of the paper's baselines (:mod:`adoc_cvx.methods.baselines`).

    Parameters
    ----------
    spp_resolution : float
        Cell side (km) of SPP's coarse shortest-path grid, > 0.
    assignment_exact_max : int
        Largest swarm whose goal assignment (SAPF, SPP) is one dense assignment; above it,
        blocks of this size, >= 2.

    Raises
    ------
    ParameterError
        Naming every rejected field.
    """

    spp_resolution: float = 0.25
    assignment_exact_max: int = 4000

    def __post_init__(self) -> None:
        check = Checks(self)
        check.number("spp_resolution", rule="must be > 0", test=lambda v: v > 0)
        check.integer("assignment_exact_max", rule="must be >= 2", test=lambda v: v >= 2)
        check.done()
