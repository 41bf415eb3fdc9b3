r"""The Wasserstein-GMM metric (17) and the exact optimal-transport method ``"emd"``.

:func:`wg_distance` is the optimal transport between the weights of two mixtures under the
pairwise squared 2-Wasserstein cost (16), posed as a CVXPY problem over the coupling and
solved by any installed CVXPY solver, or exactly by our own ``"emd"`` method:
:func:`_exact_ot`, the network simplex of POT (``ot.emd``), or SciPy's HiGHS
(``scipy.optimize.linprog(method="highs")``) when POT is missing. :func:`_exact_ot` is also
the ``"emd"`` path of the step LP (48) (:mod:`adoc_cvx.ot.step_lp`).

Symbols
-------
==================================================  ===========================================
paper                                               code
==================================================  ===========================================
:math:`d(\varphi_1, \varphi_2)` (17)                ``wg_distance(a, b).distance`` (d, not d²)
:math:`[W_2(g_1^i, g_2^j)]^2` (16)                  :func:`adoc_cvx.ot.w2_squared`
:math:`\pi \in \Pi(\omega_1, \omega_2)` (17)        ``TransportResult.plan``
==================================================  ===========================================

Decisions (docs/decisions.md, "ot"):

* WG distance returns d, not d squared
* infinite cost means no variable
* round-off in plans clipped to 0
* emd solves LP (48) through the composed cost
* whole-robot transports call POT's network simplex directly
"""

from __future__ import annotations

import functools
import inspect
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import cvxpy as cp
import numpy as np
import scipy.optimize
import scipy.sparse as sp
from numpy.typing import ArrayLike

from adoc_cvx.deferred_imports import defer_import
from adoc_cvx.exceptions import SolverError
from adoc_cvx.ot.gaussian import w2_squared
from adoc_cvx.ot.mixture import GMM
from adoc_cvx.ot.solvers import EMD, _check_options, _solve_cvxpy, check_solver

#: POT (optional: "emd" falls back to scipy's HiGHS without it), imported on the first exact
#: transport: its own imports took 0.45-1.1 s, which a command that solves nothing
#: (``adoc-cvx scenarios``, a configuration error) need not pay; its ``ot.datasets`` (with
#: the scipy.stats it imports, most of that time) runs only if used
#: (:mod:`adoc_cvx.deferred_imports`). None: no POT
#: (the tests set it to exercise the fallback); ``_NOT_LOADED`` until first used.
_NOT_LOADED: Any = object()
_ot: Any = _NOT_LOADED


def _pot() -> Any:
    """The POT module, or None when it is not installed (imported once, on first use)."""
    global _ot
    if _ot is _NOT_LOADED:
        defer_import("ot.datasets")
        try:
            import ot
        except ImportError:  # pragma: no cover - exercised by setting _ot to None
            ot = None
        _ot = ot
    return _ot


def _emd_warm_starts() -> bool:
    """Whether the installed POT's ``emd`` takes warm-start potentials (POT >= 0.9.6)."""
    pot = _pot()
    return pot is not None and "potentials_init" in _emd_parameters(pot)


@functools.cache
def _network_simplex() -> Any:
    """POT's network simplex itself, ``ot.lp.emd_wrap.emd_c(a, b, M, max_iter, threads)``
    (what ``ot.emd`` calls after its argument handling), or None where this POT has no
    such function or it takes other arguments (docs/decisions.md, "whole-robot transports
    call POT's network simplex directly")."""
    if _pot() is None:
        return None
    try:
        from ot.lp.emd_wrap import emd_c

        names = list(inspect.signature(emd_c).parameters)
    except (ImportError, ValueError, TypeError):  # pragma: no cover - a POT that moved it
        return None
    # a private function: used only while it takes the arguments it took when this was
    # written (POT 0.9.4-0.9.7); else ``ot.emd``
    return emd_c if names[:5] == ["a", "b", "M", "max_iter", "numThreads"] else None


#: ``ot.emd``'s default ``numItermax``, passed to :func:`_network_simplex` calls.
_EMD_MAX_ITER = 100000


@functools.cache
def _emd_parameters(pot: Any) -> frozenset[str]:
    """The keyword parameters of ``pot.emd`` (read once: a signature costs ~20 µs)."""
    return frozenset(inspect.signature(pot.emd).parameters)


__all__ = [
    "TransportResult",
    "WarmTransport",
    "wg_distance",
    "exact_transport_plan",
    "warm_transport_plan",
]

_FORBIDDEN_MASS_TOL = 1e-10


@dataclass(frozen=True)
class TransportResult:
    """Result of :func:`wg_distance`.

    Attributes
    ----------
    distance : float
        The WG metric :math:`d` of (17) (the square root of the optimal cost).
    plan : ndarray, shape (n_a, n_b)
        Optimal coupling of the two weight vectors.
    status : str
        ``"optimal"`` (anything else raises :class:`~adoc_cvx.exceptions.SolverError`).
    solver : str
        The solver that produced the plan.
    solve_time_s : float
        Wall time of building and solving the problem (CVXPY compilation included).
    """

    distance: float
    plan: np.ndarray
    status: str
    solver: str
    solve_time_s: float


def _exact_ot(
    a: np.ndarray,
    b: np.ndarray,
    cost: np.ndarray,
    options: dict[str, Any],
    *,
    equal_sums: bool = False,
) -> np.ndarray:
    """Exact OT plan between ``a`` and ``b``; ``inf`` entries of ``cost`` carry no mass.

    Uses ``ot.emd`` (infinite entries replaced by an exact penalty and checked afterwards;
    :func:`_emd_plan`) or, without POT, ``scipy.optimize.linprog(method="highs")`` over the
    finite entries. ``equal_sums``: the sums of ``a`` and ``b`` are equal by construction.
    """
    finite = np.isfinite(cost)
    pot = _pot()
    if pot is not None:
        finite_values = cost[finite]
        shifted = np.where(finite, cost - finite_values.min(), 0.0)
        # Any plan using a forbidden pair can be rerouted along a cycle of at most
        # 2 min(n, m) arcs; this penalty makes that rerouting always pay (exact penalty).
        penalty = (min(cost.shape) + 1) * float(shifted.max()) + 1.0
        shifted[~finite] = penalty
        plan = _emd_plan(pot, a, b, np.ascontiguousarray(shifted), options, equal_sums)
        forbidden_mass = float(plan[~finite].sum())
        if forbidden_mass > _FORBIDDEN_MASS_TOL:
            raise SolverError(
                f"infeasible: the weights cannot be transported without using forbidden "
                f"pairs (mass {forbidden_mass:.3g} would need them)",
                status="infeasible",
                solver=EMD,
            )
        plan[~finite] = 0.0
        return plan
    rows, cols = np.nonzero(finite)
    n_var = rows.size
    n_a, n_b = cost.shape
    a_eq = sp.vstack(
        [
            sp.csr_matrix((np.ones(n_var), (rows, np.arange(n_var))), shape=(n_a, n_var)),
            sp.csr_matrix((np.ones(n_var), (cols, np.arange(n_var))), shape=(n_b, n_var)),
        ]
    ).tocsc()
    res = scipy.optimize.linprog(
        cost[rows, cols],
        A_eq=a_eq,
        b_eq=np.concatenate([a, b]),
        bounds=(0, None),
        method="highs",
        options=options or None,
    )
    if res.status != 0:
        status = "infeasible" if res.status == 2 else "solver_error"
        raise SolverError(f"HiGHS (emd fallback): {res.message}", status=status, solver=EMD)
    plan = np.zeros_like(cost)
    plan[rows, cols] = np.maximum(res.x, 0.0)
    return plan


def _emd_plan(
    pot: Any, a: np.ndarray, b: np.ndarray, cost: np.ndarray, options: dict, equal_sums: bool
) -> np.ndarray:
    """``ot.emd(a, b, cost, **options)``; with ``equal_sums`` and no options, POT's network
    simplex called directly: ``ot.emd`` scales ``b`` to the sum of ``a`` (the
    identity when the sums are equal) and drops zero weights, which the solver ignores by
    itself, so the plan is the same; its argument handling costs about 0.1 ms a call."""
    simplex = _network_simplex() if equal_sums and not options else None
    if simplex is not None:
        plan, _, _, _, code = simplex(
            np.ascontiguousarray(a), np.ascontiguousarray(b), cost, _EMD_MAX_ITER, 1
        )
        warning = None if int(code) == 1 else f"network simplex result code {int(code)}"
    else:
        if equal_sums and "check_marginals" in _emd_parameters(pot):
            options = {"check_marginals": False, **options}
        plan, log = pot.emd(a, b, cost, log=True, **options)
        warning = log.get("warning")
        if warning is None and int(log.get("result_code", 1)) != 1:
            warning = f"result code {log.get('result_code')}"
    if warning is not None:
        raise SolverError(
            f"ot.emd did not reach an optimum: {warning}", status="solver_error", solver=EMD
        )
    return np.asarray(plan, dtype=float)


def exact_transport_plan(
    a: ArrayLike, b: ArrayLike, cost: ArrayLike, *, equal_sums: bool = False
) -> np.ndarray:
    """Exact optimal transport plan between the marginals ``a`` and ``b`` (the ``"emd"``
    path: POT's network simplex, or SciPy's HiGHS without POT).

    Parameters
    ----------
    a : array_like, shape (n,)
    b : array_like, shape (m,)
        Non-negative, with equal sums (e.g. robot counts and component capacities).
    cost : array_like, shape (n, m)
        ``inf`` marks forbidden pairs, which carry no mass.
    equal_sums : bool
        The sums of ``a`` and ``b`` are equal by construction (e.g. whole robots): POT's
        network simplex is called without ``ot.emd``'s argument handling and its check that
        the sums agree to 6 decimals (0.1 ms of a 0.3 ms call on 100 x 5 marginals). The
        plan is the same.

    Returns
    -------
    ndarray, shape (n, m)
        A vertex of the transportation polytope: with integer marginals its entries are
        integers (up to round-off).

    Raises
    ------
    SolverError
        If no optimum is reached or the marginals need a forbidden pair.
    """
    return _exact_ot(
        np.asarray(a, dtype=float),
        np.asarray(b, dtype=float),
        np.asarray(cost, dtype=float),
        {},
        equal_sums=equal_sums,
    )


@dataclass(frozen=True)
class WarmTransport:
    """Result of :func:`warm_transport_plan`.

    Attributes
    ----------
    plan : ndarray, shape (n, m)
        An optimal plan (a vertex of the transportation polytope).
    u : ndarray, shape (n,)
    v : ndarray, shape (m,)
        Optimal dual potentials of the marginals: ``cost - u[:, None] - v[None, :] >= 0``
        everywhere (to round-off), with equality where ``plan > 0``.
    warm : bool
        Whether the solver was started from the given potentials.
    """

    plan: np.ndarray
    u: np.ndarray
    v: np.ndarray
    warm: bool


def warm_transport_plan(
    a: ArrayLike, b: ArrayLike, cost: ArrayLike, v_init: ArrayLike | None = None
) -> WarmTransport:
    """Exact optimal transport plan and its dual potentials, the network simplex started
    from the column potentials ``v_init`` (e.g. the last solve's ``v`` of a slowly changing
    problem; the row potentials are the tight ``min_j cost[i, j] - v_init[j]``).

    The optimum is exact whatever ``v_init`` is; a good one only shortens the solve. With
    ties the plan may be another optimal vertex than a cold start's. Without POT, or with a
    POT whose ``emd`` takes no warm start, the solve is cold (``warm`` False).

    Parameters
    ----------
    a : array_like, shape (n,)
    b : array_like, shape (m,)
        Non-negative, with equal sums.
    cost : array_like, shape (n, m)
        Finite.
    v_init : array_like, shape (m,), optional

    Raises
    ------
    ValueError
        If ``cost`` has a non-finite entry or ``v_init`` the wrong shape.
    SolverError
        If no optimum is reached.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    cost = np.asarray(cost, dtype=float)
    if cost.shape != (a.size, b.size) or not np.all(np.isfinite(cost)):
        raise ValueError(f"cost must be finite with shape {(a.size, b.size)}, got {cost.shape}")
    if v_init is not None and np.shape(v_init) != (b.size,):
        raise ValueError(f"v_init must have shape {(b.size,)}, got {np.shape(v_init)}")
    pot = _pot()
    if pot is None:
        return WarmTransport(*_highs_with_duals(a, b, cost), False)
    shift = float(cost.min())
    shifted = np.ascontiguousarray(cost - shift)
    options: dict[str, Any] = {}
    warm = v_init is not None and _emd_warm_starts()
    if warm:
        beta = np.asarray(v_init, dtype=float)
        options["potentials_init"] = ((shifted - beta[None, :]).min(axis=1), beta)
    plan, log = pot.emd(a, b, shifted, log=True, **options)
    if log.get("warning") is not None or int(log.get("result_code", 1)) != 1:
        raise SolverError(
            f"ot.emd did not reach an optimum: {log.get('warning')}",
            status="solver_error",
            solver=EMD,
        )
    return WarmTransport(np.asarray(plan, dtype=float), log["u"] + shift, log["v"], warm)


def _highs_with_duals(a, b, cost):
    """The transport LP by HiGHS with its dual potentials (the no-POT path of
    :func:`warm_transport_plan`)."""
    n_a, n_b = cost.shape
    rows, cols = np.divmod(np.arange(n_a * n_b), n_b)
    arcs = np.arange(rows.size)
    a_eq = sp.vstack(
        [
            sp.csr_matrix((np.ones(arcs.size), (rows, arcs)), shape=(n_a, arcs.size)),
            sp.csr_matrix((np.ones(arcs.size), (cols, arcs)), shape=(n_b, arcs.size)),
        ]
    ).tocsc()
    res = scipy.optimize.linprog(
        cost.ravel(), A_eq=a_eq, b_eq=np.concatenate([a, b]), bounds=(0, None), method="highs"
    )
    if res.status != 0:
        raise SolverError(f"HiGHS (emd fallback): {res.message}", status="solver_error", solver=EMD)
    duals = res.eqlin.marginals
    return np.maximum(res.x, 0.0).reshape(n_a, n_b), duals[:n_a], duals[n_a:]


# --------------------------------------------------------------------------- WG metric


def wg_distance(
    a: GMM,
    b: GMM,
    *,
    solver: str = "CLARABEL",
    solver_options: Mapping[str, Any] | None = None,
) -> TransportResult:
    r"""Wasserstein-GMM distance (17) between two Gaussian mixtures.

    :math:`d(\varphi_a, \varphi_b)^2 = \min_{\pi \in \Pi(\omega_a, \omega_b)} \sum_{ij}
    W_2(g_a^i, g_b^j)^2 \pi(i, j)`, posed as a CVXPY problem over the coupling.

    Parameters
    ----------
    a, b : GMM
        Mixtures of the same dimension with ``n_a`` and ``n_b`` components.
    solver : str, keyword-only
        A name from :func:`available_solvers`; ``"emd"`` solves exactly.
    solver_options : mapping, optional
        Passed straight to ``problem.solve(solver=solver, **solver_options)`` (to
        ``ot.emd`` for ``"emd"``).

    Returns
    -------
    TransportResult
        ``distance`` is :math:`d` (not :math:`d^2`); ``plan`` has shape (n_a, n_b).

    Raises
    ------
    ValueError
        Unknown solver, or mixtures of different dimensions.
    SolverError
        The solver did not report an optimal solution.

    Examples
    --------
    >>> g = GMM([1.0], [[0.0, 0.0]], [np.eye(2)])
    >>> h = GMM([1.0], [[3.0, 4.0]], [np.eye(2)])
    >>> round(wg_distance(g, h, solver="emd").distance, 9)
    5.0
    """
    name = check_solver(solver)
    options = _check_options(solver_options)
    if not isinstance(a, GMM) or not isinstance(b, GMM):
        raise TypeError(
            f"a and b must be GMM instances, got {type(a).__name__} and {type(b).__name__}"
        )
    if a.dim != b.dim:
        raise ValueError(f"mixtures differ in dimension: a.dim = {a.dim}, b.dim = {b.dim}")
    start = time.perf_counter()
    cost = w2_squared(a.means, a.covariances, b.means, b.covariances)  # (16)
    wa, wb = a.weights / a.weights.sum(), b.weights / b.weights.sum()
    if name == EMD:
        plan = _exact_ot(wa, wb, cost, options)
        value = float(np.sum(plan * cost))
    else:
        coupling = cp.Variable(cost.shape, nonneg=True)
        problem = cp.Problem(
            cp.Minimize(cp.sum(cp.multiply(cost, coupling))),  # (17)
            [cp.sum(coupling, axis=1) == wa, cp.sum(coupling, axis=0) == wb],
        )
        _solve_cvxpy(problem, name, options)
        plan = np.maximum(np.asarray(coupling.value, dtype=float), 0.0)
        value = float(problem.value)
    return TransportResult(
        distance=float(np.sqrt(max(value, 0.0))),
        plan=plan,
        status="optimal",
        solver=name,
        solve_time_s=time.perf_counter() - start,
    )
