r"""The transport LP (48) of one ADOC step and its exact ``"emd"`` method.

:func:`solve_transport_lp` moves the current weights :math:`\omega_k` onto the roadmap
components (stage cost (37)) and from there onto the goal weights :math:`\omega_f` (cost to
go (30)), subject to (34)--(35) and the sparsity (46), (49)--(50). It is posed as a CVXPY
problem and solved by any installed CVXPY solver (:mod:`adoc_cvx.ot.solvers`), or exactly by
our own ``"emd"`` method (network simplex from POT, or SciPy's HiGHS when POT is missing;
:mod:`adoc_cvx.ot.wg_metric`).

Symbols
-------
==================================================  ===========================================
paper                                               code
==================================================  ===========================================
:math:`\omega_k` (19)                               ``weights_now``, shape (N_k,)
:math:`\omega_f` (20)                               ``weights_goal``, shape (L,)
:math:`\mathcal{L}_k^{\iota, j}` (37)               ``stage_cost``, shape (N_k, J), J = L + K
:math:`\tilde{\mathcal{L}}_k^{j, \jmath}` (30)      ``cost_to_go``, shape (J, L)
:math:`\pi_k(\iota, j)` (43), (48)                  ``StepLPResult.plan``, shape (N_k, J)
:math:`\tilde{\pi}_k(j, \jmath)` (43), (48)         ``StepLPResult.plan_to_goal``, shape (J, L)
:math:`\omega_{k+1}^j` (35), (44)                   ``StepLPResult.next_weights``, shape (J,)
:math:`\mathcal{I}_k^\iota` (47)                    ``numpy.isfinite(stage_cost[iota])``
:math:`\mathcal{I}_k` (51)                          columns with a finite ``stage_cost`` entry
:math:`\min_j (\mathcal{L} + \tilde{\mathcal{L}})`  :func:`composed_cost`, shape (N_k, L)
==================================================  ===========================================

Forbidden pairs are marked by ``numpy.inf``: ``stage_cost[iota, j] = inf`` where (46)/(49)
forbid the move, ``cost_to_go[j, jj] = inf`` where no path in the roadmap reaches the goal.

Formulation of LP (48)
----------------------
One nonnegative variable vector ``z = [x, y]``: ``x`` holds :math:`\pi_k(\iota, j)` on the
finite pairs of ``stage_cost`` only, ``y`` holds :math:`\tilde{\pi}_k(j, \jmath)` only on
rows :math:`j \in \mathcal{I}_k` and finite ``cost_to_go`` (a single stacked vector and one
``scipy.sparse`` incidence matrix compile about 30 % faster in CVXPY than two variables
and three constraints). The equality rows are: rows of :math:`\pi_k` sum to
:math:`\omega_k` (34), columns of :math:`\tilde{\pi}_k` sum to :math:`\omega_f` (34),
and for every :math:`j \in \mathcal{I}_k` the column sum of :math:`\pi_k` equals the row sum of
:math:`\tilde{\pi}_k` (35). Costs and weights are ``cvxpy.Parameter`` objects, so one
compiled (DPP) problem is cached per sparsity pattern (a small LRU cache,
:func:`clear_problem_cache`) and a re-solve with new numbers skips most of CVXPY's
compilation. A cached problem in use by another thread is never shared; a private copy is
built instead. The problem is compiled with CVXPY's ``canon_backend="COO"`` unless
``solver_options`` says otherwise (CVXPY's automatic choice switches to COO only from 1000
parameter entries; below that its CPP backend compiled LP (48) about 4x slower). Solvers
that CVXPY reaches only through its QP path (OSQP) get a constant, uncached problem instead:
their parametrised canonicalisation took seconds at N_k = 320.

The ``"emd"`` method
--------------------
The intermediate nodes of LP (48) have no capacity, so any feasible
:math:`(\pi_k, \tilde{\pi}_k)` decomposes into paths :math:`\iota \to j \to \jmath` and the
optimum equals the optimal transport between :math:`\omega_k` and :math:`\omega_f` under
the composed (min-plus) cost :math:`C[\iota, \jmath] = \min_j (\mathcal{L}^{\iota j} +
\tilde{\mathcal{L}}^{j \jmath})`. That :math:`N_k \times L` problem is solved exactly
(``ot.emd``, or ``scipy.optimize.linprog(method="highs")`` when POT is missing) and the mass
of each :math:`(\iota, \jmath)` is routed through the minimising :math:`j^*` (ties go to the
lowest index). Pairs with :math:`C = \infty` carry no mass; an instance in which that is
impossible raises :class:`~adoc_cvx.exceptions.SolverError` with ``status="infeasible"``.

Decisions (docs/decisions.md, "ot"):

* LP (48) counts every term once
* index typos in (34)-(35)
* infinite cost means no variable
* emd solves LP (48) through the composed cost
* LP weights within 1e-6 are rescaled
* round-off in plans clipped to 0
* solver options go to the first solver only
* LP (48) drops one redundant row
* a CVXPY solver's failure on LP (48) is checked for infeasibility
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import cvxpy as cp
import numpy as np
import scipy.sparse as sp
from cvxpy.reductions.solvers import defines as _cvxpy_defines
from numpy.typing import ArrayLike

from adoc_cvx.exceptions import SolverError
from adoc_cvx.ot.solvers import (
    EMD,
    _check_options,
    _run_with_fallbacks,
    _solve_cvxpy,
    _solver_sequence,
)
from adoc_cvx.ot.wg_metric import _exact_ot

__all__ = ["StepLPResult", "solve_transport_lp", "composed_cost", "clear_problem_cache"]

_WEIGHT_TOL = 1e-6
_CACHE_SIZE = 16


@dataclass(frozen=True)
class StepLPResult:
    r"""Result of :func:`solve_transport_lp` (LP (48) of one ADOC step).

    Attributes
    ----------
    objective : float
        Optimal value :math:`\sum \mathcal{L}\pi_k + \sum \tilde{\mathcal{L}}
        \tilde{\pi}_k`.
    plan : ndarray, shape (N_k, J)
        :math:`\pi_k`; exactly 0 on forbidden pairs.
    plan_to_goal : ndarray, shape (J, L)
        :math:`\tilde{\pi}_k`; exactly 0 outside :math:`\mathcal{I}_k` and where the
        cost to go is infinite.
    next_weights : ndarray, shape (J,)
        :math:`\omega_{k+1}` of (35): the column sums of ``plan``.
    status : str
        ``"optimal"`` (anything else raises :class:`~adoc_cvx.exceptions.SolverError`).
    solver : str
        The solver that produced the plan (a fallback if the first one failed).
    build_time_s : float
        Wall time spent assembling the problem (index sets, sparse matrices, parameter
        values; the composed cost for ``"emd"``).
    compile_time_s : float
        CVXPY's compilation time (0 for ``"emd"``).
    solve_time_s : float
        Wall time of the solve itself, excluding compilation.
    """

    objective: float
    plan: np.ndarray
    plan_to_goal: np.ndarray
    next_weights: np.ndarray
    status: str
    solver: str
    build_time_s: float
    compile_time_s: float
    solve_time_s: float


# --------------------------------------------------------------------------- validation


def _weights(value: ArrayLike, name: str) -> np.ndarray:
    w = np.asarray(value, dtype=float)
    if w.ndim != 1 or w.shape[0] == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array, got shape {w.shape}")
    if not np.all(np.isfinite(w)):
        bad = int(np.flatnonzero(~np.isfinite(w))[0])
        raise ValueError(f"{name}[{bad}] = {w[bad]} is not finite")
    negative = np.flatnonzero(w < 0)
    if negative.size:
        raise ValueError(f"{name}[{negative[0]}] = {w[negative[0]]} is negative")
    total = float(w.sum())
    if abs(total - 1.0) > _WEIGHT_TOL:
        raise ValueError(f"{name} sums to {total!r}, not 1 (tolerance {_WEIGHT_TOL})")
    return w / total


def _costs(value: ArrayLike, name: str, shape: tuple[int, int]) -> np.ndarray:
    c = np.asarray(value, dtype=float)
    if c.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {c.shape}")
    total = c.sum()  # NaN if any entry is NaN (or +inf meets -inf); -inf if any is -inf
    if np.isnan(total) or total == -np.inf:
        if np.isnan(c).any():
            r, col = np.argwhere(np.isnan(c))[0]
            raise ValueError(f"{name}[{r}, {col}] is NaN")
        r, col = np.argwhere(np.isneginf(c))[0]
        raise ValueError(f"{name}[{r}, {col}] is -inf; only +inf (forbidden) is allowed")
    return c


def _validate_step(
    weights_now: ArrayLike,
    weights_goal: ArrayLike,
    stage_cost: ArrayLike,
    cost_to_go: ArrayLike,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    w_now = _weights(weights_now, "weights_now")
    w_goal = _weights(weights_goal, "weights_goal")
    stage = np.asarray(stage_cost, dtype=float)
    if stage.ndim != 2:
        raise ValueError(f"stage_cost must be 2-D (N_k, J), got shape {stage.shape}")
    n_now, n_nodes = w_now.shape[0], stage.shape[1]
    stage = _costs(stage, "stage_cost", (n_now, n_nodes))
    ctg = _costs(cost_to_go, "cost_to_go", (n_nodes, w_goal.shape[0]))
    no_move = np.flatnonzero(~np.isfinite(stage).any(axis=1))
    if no_move.size:
        raise ValueError(
            f"stage_cost row {int(no_move[0])} has no finite entry: component "
            f"{int(no_move[0])} of weights_now may move nowhere"
            + (f" (rows {no_move.tolist()} in all)" if no_move.size > 1 else "")
        )
    return w_now, w_goal, stage, ctg


# --------------------------------------------------------------------------- LP (48)


def composed_cost(stage_cost: ArrayLike, cost_to_go: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    r"""Min-plus product :math:`C[\iota, \jmath] = \min_j (\mathcal{L}^{\iota j} +
    \tilde{\mathcal{L}}^{j \jmath})` and its minimiser.

    Parameters
    ----------
    stage_cost : array_like, shape (N_k, J)
        ``inf`` on forbidden pairs.
    cost_to_go : array_like, shape (J, L)
        ``inf`` where no path exists.

    Returns
    -------
    cost : ndarray, shape (N_k, L)
        ``inf`` where no route exists.
    via : ndarray of int, shape (N_k, L)
        The minimising intermediate component ``j`` (lowest index on ties; meaningless
        where ``cost`` is ``inf``).
    """
    stage = np.asarray(stage_cost, dtype=float)
    ctg = np.asarray(cost_to_go, dtype=float)
    if stage.ndim != 2 or ctg.ndim != 2 or ctg.shape[0] != stage.shape[1]:
        raise ValueError(
            f"stage_cost (N_k, J) and cost_to_go (J, L) do not chain: shapes {stage.shape} "
            f"and {ctg.shape}"
        )
    n_now, n_goal = stage.shape[0], ctg.shape[1]
    cost = np.empty((n_now, n_goal))
    via = np.empty((n_now, n_goal), dtype=np.intp)
    total = np.empty_like(stage)
    rows = np.arange(n_now)
    # one dense (N_k, J) pass per goal component: contiguous rows make argmin fast, and
    # L is small (a handful of goal components), so this loop is not over robots or cells
    for goal in range(n_goal):
        np.add(stage, ctg[:, goal], out=total)  # L^{iota j} + L~^{j goal}
        best = np.argmin(total, axis=1)  # first minimiser: lowest j on ties
        via[:, goal] = best
        cost[:, goal] = total[rows, best]
    return cost, via


def _solve_step_emd(
    w_now: np.ndarray,
    w_goal: np.ndarray,
    stage: np.ndarray,
    ctg: np.ndarray,
    options: dict[str, Any],
) -> StepLPResult:
    start = time.perf_counter()
    cost, via = composed_cost(stage, ctg)
    reachable = np.isfinite(cost)
    stuck = np.flatnonzero((w_now > 0) & ~reachable.any(axis=1))
    if stuck.size:
        raise SolverError(
            f"infeasible: components {stuck.tolist()} of weights_now reach no goal component",
            status="infeasible",
            solver=EMD,
        )
    orphan = np.flatnonzero((w_goal > 0) & ~reachable[w_now > 0].any(axis=0))
    if orphan.size:
        raise SolverError(
            f"infeasible: goal components {orphan.tolist()} are reachable from no component "
            "of weights_now that carries mass",
            status="infeasible",
            solver=EMD,
        )
    built = time.perf_counter()
    coupling = _exact_ot(w_now, w_goal, cost, options)
    # route the mass of (iota, jj) through its minimiser j* = via[iota, jj]
    n_now, n_nodes = stage.shape
    n_goal = ctg.shape[1]
    iota = np.repeat(np.arange(n_now), n_goal)
    goal = np.tile(np.arange(n_goal), n_now)
    mass = coupling.ravel()
    mid = via.ravel()
    plan = np.bincount(iota * n_nodes + mid, weights=mass, minlength=n_now * n_nodes)
    plan_to_goal = np.bincount(mid * n_goal + goal, weights=mass, minlength=n_nodes * n_goal)
    plan = plan.reshape(n_now, n_nodes)
    objective = float(np.sum(coupling[reachable] * cost[reachable]))
    done = time.perf_counter()
    return StepLPResult(
        objective=objective,
        plan=plan,
        plan_to_goal=plan_to_goal.reshape(n_nodes, n_goal),
        next_weights=plan.sum(axis=0),
        status="optimal",
        solver=EMD,
        build_time_s=built - start,
        compile_time_s=0.0,
        solve_time_s=done - built,
    )


def _raise_if_infeasible(
    w_now: np.ndarray,
    w_goal: np.ndarray,
    stage: np.ndarray,
    ctg: np.ndarray,
    solver: str,
    failure: SolverError,
) -> None:
    """Raise ``SolverError(status="infeasible")`` when LP (48) has no feasible point.

    Called when a CVXPY solver ended without an optimum: on an infeasible LP that is only
    just infeasible (a Hall condition missed by 1e-3 of the mass) an interior-point solver
    may end "user_limit" or fail instead of certifying infeasibility. The exact transport of
    the ``"emd"`` path decides it.
    """
    try:
        _solve_step_emd(w_now, w_goal, stage, ctg, {})
    except SolverError as exact:
        if exact.status == "infeasible":
            raise SolverError(
                f"{exact} (solver {solver} ended with status {failure.status!r})",
                status="infeasible",
                solver=solver,
            ) from failure


class _StepProblem:
    """CVXPY model of LP (48) for one sparsity pattern.

    ``parametrized=True``: costs and weights are ``cvxpy.Parameter`` (DPP), so the model can
    be cached and re-solved with new numbers. ``parametrized=False``: a constant problem is
    built by :meth:`set_values` (for solvers that CVXPY reaches only through its QP path,
    such as OSQP, where the parametrised canonicalisation took seconds at N_k = 320).
    """

    def __init__(
        self,
        n_now: int,
        n_nodes: int,
        n_goal: int,
        pair_rows: np.ndarray,
        pair_cols: np.ndarray,
        goal_rows: np.ndarray,
        goal_cols: np.ndarray,
        *,
        parametrized: bool = True,
    ) -> None:
        self.shape = (n_now, n_nodes, n_goal)
        self.pair_rows, self.pair_cols = pair_rows, pair_cols
        self.goal_rows, self.goal_cols = goal_rows, goal_cols
        self.lock = threading.Lock()
        n_pairs, n_to_goal = pair_rows.size, goal_rows.size
        receiving = np.zeros(n_nodes, dtype=bool)  # I_k of (51)
        receiving[pair_cols] = True
        n_recv = int(receiving.sum())
        position = np.full(n_nodes, -1, dtype=np.intp)
        position[receiving] = np.arange(n_recv)
        # Equality rows: [0, N_k) rows of pi_k (34); [N_k, N_k + L) columns of pi~_k (34);
        # then one conservation row (35) per j in I_k. Variables z = [pi_k pairs, pi~_k
        # pairs]; each column of the incidence matrix has exactly two nonzeros, so the CSC
        # arrays are written down directly (rows ascending within each column).
        conserve = n_now + n_goal + position
        indices = np.concatenate(
            [
                np.column_stack([pair_rows, conserve[pair_cols]]).ravel(),
                np.column_stack([n_now + goal_cols, conserve[goal_rows]]).ravel(),
            ]
        )
        data = np.concatenate([np.ones(2 * n_pairs), np.tile([1.0, -1.0], n_to_goal)])
        n_var = n_pairs + n_to_goal
        incidence = sp.csc_matrix(
            (data, indices, np.arange(0, 2 * n_var + 1, 2)),
            shape=(n_now + n_goal + n_recv, n_var),
        )
        # The rows are linearly dependent: (sum of the pi_k rows) - (sum of the conservation
        # rows) - (sum of the goal columns) vanishes identically, since both marginals carry
        # unit mass. Interior-point solvers stall on the redundant equality (Clarabel ended
        # "AlmostSolved" with a 2e-8 primal residual on a 5 x 112 instance from the paper
        # run), so the last goal-column row is dropped; it is implied by the others.
        self._redundant_row = n_now + n_goal - 1
        keep_rows = np.ones(incidence.shape[0], dtype=bool)
        keep_rows[self._redundant_row] = False
        incidence = sp.csc_matrix(incidence.tocsr()[keep_rows])
        self.n_pairs = n_pairs
        self.n_recv = n_recv
        self.parametrized = parametrized
        self.incidence = incidence
        self.z = cp.Variable(n_var, nonneg=True)
        self.problem: cp.Problem | None = None
        if parametrized:
            self.cost = cp.Parameter(n_var)
            self.rhs = cp.Parameter(incidence.shape[0])
            self.problem = self._problem(self.cost, self.rhs)

    def _problem(self, cost: Any, rhs: Any) -> cp.Problem:
        objective = cp.Minimize(cost @ self.z)  # (43)/(48)
        return cp.Problem(objective, [self.incidence @ self.z == rhs])  # (34)-(35)

    def set_values(
        self, w_now: np.ndarray, w_goal: np.ndarray, stage: np.ndarray, ctg: np.ndarray
    ) -> None:
        cost = np.concatenate(
            [stage[self.pair_rows, self.pair_cols], ctg[self.goal_rows, self.goal_cols]]
        )
        rhs = np.concatenate([w_now, w_goal, np.zeros(self.n_recv)])
        rhs = np.delete(rhs, self._redundant_row)
        if self.parametrized:
            self.cost.value = cost
            self.rhs.value = rhs
        else:
            self.problem = self._problem(cost, rhs)

    def plans(self) -> tuple[np.ndarray, np.ndarray]:
        n_now, n_nodes, n_goal = self.shape
        values = np.maximum(np.asarray(self.z.value, dtype=float), 0.0)
        plan = np.zeros((n_now, n_nodes))
        plan[self.pair_rows, self.pair_cols] = values[: self.n_pairs]
        plan_to_goal = np.zeros((n_nodes, n_goal))
        plan_to_goal[self.goal_rows, self.goal_cols] = values[self.n_pairs :]
        return plan, plan_to_goal


# solvers CVXPY reaches through its conic path (the parametrised, cached model is fast there)
_CONIC_SOLVERS = frozenset(_cvxpy_defines.CONIC_SOLVERS)
_problem_cache: OrderedDict[tuple, _StepProblem] = OrderedDict()
_cache_lock = threading.Lock()


def clear_problem_cache() -> None:
    """Forget every cached LP (48) model (the next solve compiles from scratch)."""
    with _cache_lock:
        _problem_cache.clear()


def _step_problem(stage: np.ndarray, ctg: np.ndarray) -> _StepProblem:
    """The model for this sparsity pattern (cached if possible), with its lock held."""
    allowed = np.isfinite(stage)
    receiving = allowed.any(axis=0)
    to_goal = np.isfinite(ctg) & receiving[:, None]
    key = (stage.shape, ctg.shape, np.packbits(allowed).tobytes(), np.packbits(to_goal).tobytes())
    with _cache_lock:
        model = _problem_cache.get(key)
        if model is not None and model.lock.acquire(blocking=False):
            _problem_cache.move_to_end(key)
            return model
    pair_rows, pair_cols = np.nonzero(allowed)
    goal_rows, goal_cols = np.nonzero(to_goal)
    model = _StepProblem(*stage.shape, ctg.shape[1], pair_rows, pair_cols, goal_rows, goal_cols)
    model.lock.acquire()
    with _cache_lock:
        if key not in _problem_cache:
            _problem_cache[key] = model
            while len(_problem_cache) > _CACHE_SIZE:
                _problem_cache.popitem(last=False)
    return model


def _solve_step_cvxpy(
    w_now: np.ndarray,
    w_goal: np.ndarray,
    stage: np.ndarray,
    ctg: np.ndarray,
    solver: str,
    options: dict[str, Any],
) -> StepLPResult:
    start = time.perf_counter()
    parametrized = solver in _CONIC_SOLVERS
    if parametrized:
        model = _step_problem(stage, ctg)
    else:
        pair_rows, pair_cols = np.nonzero(np.isfinite(stage))
        goal_rows, goal_cols = np.nonzero(
            np.isfinite(ctg) & np.isfinite(stage).any(axis=0)[:, None]
        )
        model = _StepProblem(
            *stage.shape,
            ctg.shape[1],
            pair_rows,
            pair_cols,
            goal_rows,
            goal_cols,
            parametrized=False,
        )
        model.lock.acquire()
    try:
        if model.goal_rows.size == 0:
            raise SolverError(
                "infeasible: no component reachable from weights_now has a path to any goal",
                status="infeasible",
                solver=solver,
            )
        model.set_values(w_now, w_goal, stage, ctg)
        built = time.perf_counter()
        if parametrized:
            # CVXPY picks its COO canonicalisation backend only for DPP problems with >= 1000
            # parameter entries; below that its default (CPP) was measured 4x slower here
            options = {"canon_backend": "COO", **options}
        try:
            compile_time, solve_time = _solve_cvxpy(model.problem, solver, options)
        except SolverError as exc:
            if exc.status != "infeasible":
                _raise_if_infeasible(w_now, w_goal, stage, ctg, solver, exc)
            raise
        plan, plan_to_goal = model.plans()
        objective = float(model.problem.value)
    finally:
        model.lock.release()
    return StepLPResult(
        objective=objective,
        plan=plan,
        plan_to_goal=plan_to_goal,
        next_weights=plan.sum(axis=0),
        status="optimal",
        solver=solver,
        build_time_s=built - start,
        compile_time_s=compile_time,
        solve_time_s=solve_time,
    )


def solve_transport_lp(
    weights_now: ArrayLike,
    weights_goal: ArrayLike,
    stage_cost: ArrayLike,
    cost_to_go: ArrayLike,
    *,
    solver: str = "CLARABEL",
    solver_options: Mapping[str, Any] | None = None,
    fallback_solvers: Sequence[str] = (),
) -> StepLPResult:
    r"""Solve the transport LP (48) of one ADOC step.

    .. math::

        \min_{\pi_k, \tilde{\pi}_k \ge 0} \sum_{\iota, j} \mathcal{L}_k^{\iota j}
        \pi_k(\iota, j) + \sum_{j, \jmath} \tilde{\mathcal{L}}_k^{j \jmath}
        \tilde{\pi}_k(j, \jmath)

    subject to (34)--(35): :math:`\sum_j \pi_k(\iota, j) = \omega_k^\iota`,
    :math:`\sum_j \tilde{\pi}_k(j, \jmath) = \omega_f^\jmath`,
    :math:`\sum_\iota \pi_k(\iota, j) = \sum_\jmath \tilde{\pi}_k(j, \jmath)`, with
    variables only on finite costs ((46), (49)--(50)).

    Parameters
    ----------
    weights_now : array_like, shape (N_k,)
        :math:`\omega_k`, nonnegative, summing to 1.
    weights_goal : array_like, shape (L,)
        :math:`\omega_f`, nonnegative, summing to 1.
    stage_cost : array_like, shape (N_k, J)
        :math:`\mathcal{L}_k^{\iota j}` of (37); ``inf`` on forbidden pairs; every row needs
        a finite entry.
    cost_to_go : array_like, shape (J, L)
        :math:`\tilde{\mathcal{L}}_k^{j \jmath}` of (30); ``inf`` where no path exists.
    solver : str, keyword-only
        A name from :func:`available_solvers`. ``"emd"`` solves the equivalent
        :math:`N_k \times L` transport under :func:`composed_cost` exactly.
    solver_options : mapping, optional
        Passed straight to ``problem.solve(solver=solver, **solver_options)`` (to ``ot.emd``
        for ``"emd"``); used for ``solver`` only, not for the fallbacks.
    fallback_solvers : sequence of str, keyword-only
        Tried in order, with default options, if ``solver`` fails; each switch is logged
        on the ``"adoc_cvx.ot"`` logger and the result names the solver used.

    Returns
    -------
    StepLPResult

    Raises
    ------
    ValueError
        Unknown solver names (checked before any work), negative weights, weights not
        summing to 1, mismatched shapes, NaN or -inf costs, a ``stage_cost`` row with no
        finite entry.
    SolverError
        No solver reached an optimal solution; ``.status`` (e.g. ``"infeasible"``,
        ``"user_limit"``, ``"optimal_inaccurate"``, ``"solver_error"``) and ``.solver``
        are those of the last attempt.
    """
    solvers = _solver_sequence(solver, fallback_solvers)
    options = _check_options(solver_options)
    w_now, w_goal, stage, ctg = _validate_step(weights_now, weights_goal, stage_cost, cost_to_go)

    def attempt(name: str, opts: dict[str, Any]) -> StepLPResult:
        if name == EMD:
            return _solve_step_emd(w_now, w_goal, stage, ctg, opts)
        return _solve_step_cvxpy(w_now, w_goal, stage, ctg, name, opts)

    return _run_with_fallbacks(solvers, options, attempt)
