"""Solver-swap benchmark: LP (48) and the WG metric (17) across every installed solver.

Used by ``adoc-cvx bench solvers`` and ``benchmarks/solver_swap.py``. Instances follow the
paper's numerical example (Section VIII): a 20 x 16 km region, K = 320 collocation
Gaussians with means at (xi - 0.5, zeta - 0.5) km and covariance 0.5 I km² (62), L = 3 goal
components, and allowed moves with W2 < d_th = 4 km (45)--(46). Stage costs follow (37), the
costs to go (30) are shortest paths over the edge costs (42) (SciPy's Dijkstra), with two
synthetic rectangular obstacles providing :math:`\\langle g, m \\rangle`.

Every solver is timed side by side in one process, on the same instances; medians are
reported. "Cold" solves start from an empty problem cache (full CVXPY compilation),
"warm" solves reuse the cached model of the same sparsity pattern with new costs.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import cvxpy
import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra
from scipy.special import ndtr

from adoc_cvx.exceptions import SolverError
from adoc_cvx.io import atomic_write_json
from adoc_cvx.ot import (
    EMD,
    GMM,
    available_solvers,
    check_solver,
    clear_problem_cache,
    solve_transport_lp,
    w2_squared,
    wg_distance,
)

__all__ = ["StepInstance", "make_step_instance", "run_solver_benchmark"]

REGION = (20.0, 16.0)
D_TH = 4.0
# (x0, x1, y0, y1) in km: a wall with a gap and a block, as in a typical scenario
_OBSTACLES = ((8.0, 9.0, 0.0, 11.0), (13.0, 16.0, 9.0, 12.0))


@dataclass(frozen=True)
class StepInstance:
    """Arrays of one LP (48) instance, plus the mixtures they come from.

    Attributes
    ----------
    weights_now : ndarray, shape (N_k,)
    weights_goal : ndarray, shape (L,)
    stage_cost : ndarray, shape (N_k, J)
        ``inf`` where W2 >= d_th.
    cost_to_go : ndarray, shape (J, L)
    current : GMM
        The N_k components of the robot PDF.
    goal : GMM
        The L goal components (the last L of the J roadmap nodes).
    node_means : ndarray, shape (J, 2)
    node_covariances : ndarray, shape (J, 2, 2)
    """

    weights_now: np.ndarray
    weights_goal: np.ndarray
    stage_cost: np.ndarray
    cost_to_go: np.ndarray
    current: GMM
    goal: GMM
    node_means: np.ndarray
    node_covariances: np.ndarray


def _obstacle_mass(means: np.ndarray, variances: np.ndarray) -> np.ndarray:
    """Mass of axis-aligned Gaussians inside the obstacle rectangles, shape (n,)."""
    sd = np.sqrt(variances)
    total = np.zeros(means.shape[0])
    for x0, x1, y0, y1 in _OBSTACLES:  # two rectangles, vectorised over the Gaussians
        px = ndtr((x1 - means[:, 0]) / sd[:, 0]) - ndtr((x0 - means[:, 0]) / sd[:, 0])
        py = ndtr((y1 - means[:, 1]) / sd[:, 1]) - ndtr((y0 - means[:, 1]) / sd[:, 1])
        total += px * py
    return np.clip(total, 0.0, 1.0)


def make_step_instance(
    n_now: int,
    *,
    seed: int | np.random.Generator | None = None,
    d_th: float = D_TH,
    n_goal: int = 3,
) -> StepInstance:
    """A random LP (48) instance at the paper's sizes (J = 320 + n_goal).

    Parameters
    ----------
    n_now : int
        N_k, number of current components (random means in the region, isotropic
        covariances between 0.3 and 0.7 km²).
    seed : int, Generator or None
    d_th : float
        Component distance threshold (km); pairs with W2 >= d_th are forbidden.
    n_goal : int
        L, number of goal components (placed in the upper right of the region).

    Returns
    -------
    StepInstance
    """
    rng = np.random.default_rng(seed)
    width, height = REGION
    xi, zeta = np.meshgrid(np.arange(1, int(width) + 1), np.arange(1, int(height) + 1))
    coll_means = np.column_stack([xi.ravel() - 0.5, zeta.ravel() - 0.5])  # (62)
    coll_var = np.full((coll_means.shape[0], 2), 0.5)
    goal_means = rng.uniform([12.0, 10.0], [19.0, 15.0], size=(n_goal, 2))
    goal_var = rng.uniform(0.2, 0.8, size=(n_goal, 2))
    goal = GMM(
        rng.dirichlet(np.full(n_goal, 4.0)),
        goal_means,
        np.einsum("ni,ij->nij", goal_var, np.eye(2)),
    )
    now_var = rng.uniform(0.3, 0.7, size=n_now)
    current = GMM(
        rng.dirichlet(np.ones(n_now)),
        rng.uniform([0.5, 0.5], [7.0, 15.5], size=(n_now, 2)),
        now_var[:, None, None] * np.eye(2),
    )
    node_means = np.vstack([coll_means, goal_means])
    node_var = np.vstack([coll_var, goal_var])
    node_covs = np.einsum("ni,ij->nij", node_var, np.eye(2))
    n_nodes = node_means.shape[0]
    is_goal = np.arange(n_nodes) >= coll_means.shape[0]
    obstacle = np.where(is_goal, 0.0, _obstacle_mass(node_means, node_var))

    w2_now = w2_squared(current.means, current.covariances, node_means, node_covs)
    stage = w2_now + obstacle[None, :]  # (37)
    stage[w2_now >= d_th**2] = np.inf  # (46)

    w2_nodes = w2_squared(node_means, node_covs, node_means, node_covs)
    src, dst = np.nonzero((w2_nodes < d_th**2) & ~np.eye(n_nodes, dtype=bool))  # (45)
    edge_cost = w2_nodes[src, dst] + np.where(is_goal[dst], 0.0, obstacle[src])  # (42)
    # reversed graph: distances from each goal node back to every node = cost to go (30)
    reverse = sp.csr_matrix((edge_cost, (dst, src)), shape=(n_nodes, n_nodes))
    ctg = dijkstra(reverse, directed=True, indices=np.flatnonzero(is_goal)).T
    return StepInstance(
        weights_now=current.weights,
        weights_goal=goal.weights,
        stage_cost=stage,
        cost_to_go=np.ascontiguousarray(ctg),
        current=current,
        goal=goal,
        node_means=node_means,
        node_covariances=node_covs,
    )


def _median_ms(values: Sequence[float]) -> float | None:
    finite = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.median(finite) * 1e3) if finite else None


def _relative_gap(value: float | None, reference: float | None) -> float | None:
    if value is None or reference is None:
        return None
    return abs(value - reference) / max(abs(reference), 1e-12)


def _perturbed(inst: StepInstance, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Costs scaled by U(0.9, 1.1) entrywise: same sparsity pattern, new numbers."""
    return (
        inst.stage_cost * rng.uniform(0.9, 1.1, inst.stage_cost.shape),
        inst.cost_to_go * rng.uniform(0.9, 1.1, inst.cost_to_go.shape),
    )


def _bench_lp(
    n_now: int,
    solvers: list[str],
    repeats: int,
    budget_s: float,
) -> list[dict[str, Any]]:
    inst = make_step_instance(n_now, seed=1000 + n_now)
    rng = np.random.default_rng(n_now)
    records: dict[str, dict[str, list]] = {
        s: {k: [] for k in ("build", "compile", "solve", "total", "warm_compile", "warm_total")}
        | {"gap": [], "objective": [], "status": [], "spent": [0.0]}
        for s in solvers
    }
    for _ in range(repeats):
        cold_costs, warm_costs = _perturbed(inst, rng), _perturbed(inst, rng)
        args = (inst.weights_now, inst.weights_goal)
        ref_cold = solve_transport_lp(*args, *cold_costs, solver=EMD).objective
        ref_warm = solve_transport_lp(*args, *warm_costs, solver=EMD).objective
        for name in solvers:  # interleaved: every solver sees the same machine load
            rec = records[name]
            if rec["spent"][0] > budget_s and rec["status"]:
                continue
            started = time.perf_counter()
            clear_problem_cache()
            try:
                t0 = time.perf_counter()
                cold = solve_transport_lp(*args, *cold_costs, solver=name)
                t1 = time.perf_counter()
                warm = solve_transport_lp(*args, *warm_costs, solver=name)
                t2 = time.perf_counter()
            except SolverError as exc:
                rec["status"].append(exc.status)
            else:
                rec["status"].append(cold.status)
                rec["build"].append(cold.build_time_s)
                rec["compile"].append(cold.compile_time_s)
                rec["solve"].append(cold.solve_time_s)
                rec["total"].append(t1 - t0)
                rec["warm_compile"].append(warm.compile_time_s)
                rec["warm_total"].append(t2 - t1)
                rec["objective"].append(cold.objective)
                rec["gap"].append(
                    max(
                        _relative_gap(cold.objective, ref_cold),
                        _relative_gap(warm.objective, ref_warm),
                    )
                )
            rec["spent"][0] += time.perf_counter() - started
    rows = []
    for name in solvers:
        rec = records[name]
        ok = [s for s in rec["status"] if s == "optimal"]
        rows.append(
            {
                "problem": "lp48",
                "n_now": n_now,
                "n_nodes": int(inst.stage_cost.shape[1]),
                "n_goal": int(inst.cost_to_go.shape[1]),
                "n_pairs": int(np.isfinite(inst.stage_cost).sum()),
                "solver": name,
                "status": _status_summary(rec["status"]),
                "runs": len(rec["status"]),
                "optimal_runs": len(ok),
                "build_ms": _median_ms(rec["build"]),
                "compile_ms": _median_ms(rec["compile"]),
                "solve_ms": _median_ms(rec["solve"]),
                "total_ms": _median_ms(rec["total"]),
                "warm_compile_ms": _median_ms(rec["warm_compile"]),
                "warm_total_ms": _median_ms(rec["warm_total"]),
                "max_rel_gap": max(rec["gap"]) if rec["gap"] else None,
            }
        )
    return rows


def _bench_wg(n_a: int, solvers: list[str], repeats: int, budget_s: float) -> list[dict[str, Any]]:
    inst = make_step_instance(n_a, seed=2000 + n_a)
    a, b = inst.current, inst.goal
    reference = wg_distance(a, b, solver=EMD).distance
    times: dict[str, list[float]] = {s: [] for s in solvers}
    gaps: dict[str, list[float]] = {s: [] for s in solvers}
    statuses: dict[str, list[str]] = {s: [] for s in solvers}
    spent = dict.fromkeys(solvers, 0.0)
    for _ in range(repeats):
        for name in solvers:
            if spent[name] > budget_s and statuses[name]:
                continue
            started = time.perf_counter()
            try:
                result = wg_distance(a, b, solver=name)
            except SolverError as exc:
                statuses[name].append(exc.status)
            else:
                statuses[name].append(result.status)
                times[name].append(result.solve_time_s)
                gaps[name].append(_relative_gap(result.distance**2, reference**2))
            spent[name] += time.perf_counter() - started
    rows = []
    for name in solvers:
        rows.append(
            {
                "problem": "wg17",
                "n_a": n_a,
                "n_b": b.n_components,
                "solver": name,
                "status": _status_summary(statuses[name]),
                "runs": len(statuses[name]),
                "optimal_runs": statuses[name].count("optimal"),
                "total_ms": _median_ms(times[name]),
                "max_rel_gap": max(gaps[name]) if gaps[name] else None,
            }
        )
    return rows


def _bench_w2(repeats: int) -> dict[str, Any]:
    inst = make_step_instance(1, seed=0)
    means, covs = inst.node_means, inst.node_covariances
    times = []
    for _ in range(max(repeats, 20)):
        t0 = time.perf_counter()
        w2_squared(means, covs, means, covs)
        times.append(time.perf_counter() - t0)
    return {"pairs": f"{means.shape[0]}x{means.shape[0]}", "median_ms": _median_ms(times)}


def _status_summary(statuses: Sequence[str]) -> str:
    """``"optimal"`` if every run was optimal, else the failure statuses seen."""
    failed = sorted(set(statuses) - {"optimal"})
    return "optimal" if not failed else "/".join(failed)


def _warm_up(solvers: list[str]) -> None:
    """One untimed solve per solver, so first-call costs (imports, JIT-like caches of
    CVXPY) do not land in the first timed case."""
    inst = make_step_instance(2, seed=0)
    for name in solvers:
        try:
            solve_transport_lp(
                inst.weights_now,
                inst.weights_goal,
                inst.stage_cost,
                inst.cost_to_go,
                solver=name,
            )
            wg_distance(inst.current, inst.goal, solver=name)
        except SolverError:
            pass
    clear_problem_cache()


def _ok_runs(row: dict[str, Any]) -> str:
    return f"{row['optimal_runs']}/{row['runs']}"


def _fmt(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def run_solver_benchmark(
    *,
    quick: bool,
    json_path: str | None,
    repeats: int | None,
    echo: Callable[[str], None],
    sizes: Sequence[int] | None = None,
    solvers: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Time LP (48) and the WG metric (17) for every installed solver and ``"emd"``.

    Parameters
    ----------
    quick : bool
        N_k in (4, 50) and 3 repeats (under a minute) instead of (4, 50, 320) and 7.
    json_path : str or None
        Where to write the results (with :func:`adoc_cvx.io.atomic_write_json`).
    repeats : int or None
        Solves per case (the default depends on ``quick``); a solver that has used up
        its time budget on a case stops early (``runs`` says how many were made).
    echo : callable
        Receives the printed table line by line.
    sizes : sequence of int, optional
        N_k values of LP (48), overriding the defaults.
    solvers : sequence of str, optional
        Solver names (default: :func:`~adoc_cvx.ot.available_solvers`); ``"emd"``
        is always included as the reference.

    Returns
    -------
    dict
        ``{"meta": ..., "w2_squared": ..., "lp48": [rows], "wg17": [rows]}``; times in ms
        are medians, ``max_rel_gap`` is relative to ``"emd"``.
    """
    names = [check_solver(s) for s in (solvers if solvers is not None else available_solvers())]
    if EMD not in names:
        names.append(EMD)
    n_repeats = int(repeats) if repeats is not None else (3 if quick else 7)
    if n_repeats < 1:
        raise ValueError(f"repeats must be at least 1, got {repeats}")
    lp_sizes = tuple(sizes) if sizes is not None else ((4, 50) if quick else (4, 50, 320))
    budget_s = 2.0 if quick else 15.0
    wg_sizes = (4, 50)

    w2 = _bench_w2(n_repeats)  # first: numpy alone, before any solver has started threads
    _warm_up(names)
    lp_rows = [row for n in lp_sizes for row in _bench_lp(n, names, n_repeats, budget_s)]
    wg_rows = [row for n in wg_sizes for row in _bench_wg(n, names, n_repeats, budget_s)]

    _echo_tables(w2, lp_rows, wg_rows, echo)
    result = {
        "meta": _meta(quick=quick, repeats=n_repeats, solvers=names),
        "w2_squared": w2,
        "lp48": lp_rows,
        "wg17": wg_rows,
    }
    if json_path is not None:
        atomic_write_json(json_path, result)
        echo(f"wrote {json_path}")
    return result


def _meta(*, quick: bool, repeats: int, solvers: list[str]) -> dict[str, Any]:
    """The settings and versions a benchmark result was measured with."""
    return {
        "quick": bool(quick),
        "repeats": repeats,
        "solvers": solvers,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "cvxpy": cvxpy.__version__,
        "cpu_count": os.cpu_count(),
        "d_th_km": D_TH,
    }


def _echo_tables(
    w2: dict[str, Any],
    lp_rows: list[dict[str, Any]],
    wg_rows: list[dict[str, Any]],
    echo: Callable[[str], None],
) -> None:
    """Print the W2 timing and the LP (48) and WG (17) tables line by line."""
    echo(f"w2_squared {w2['pairs']} pairs: median {_fmt(w2['median_ms'], '.3f')} ms")
    echo("")
    echo("LP (48), medians in ms (cold = empty cache, warm = same pattern, new costs)")
    header = (
        f"{'N_k':>4} {'solver':<9} {'status':<18} {'ok/runs':>7} {'build':>7} {'compile':>8} "
        f"{'solve':>8} {'total':>8} {'w.comp':>7} {'w.total':>8} {'gap':>9}"
    )
    echo(header)
    echo("-" * len(header))
    for r in lp_rows:
        echo(
            f"{r['n_now']:>4} {r['solver']:<9} {r['status']:<18} {_ok_runs(r):>7} "
            f"{_fmt(r['build_ms'], '7.2f')} {_fmt(r['compile_ms'], '8.2f')} "
            f"{_fmt(r['solve_ms'], '8.2f')} {_fmt(r['total_ms'], '8.2f')} "
            f"{_fmt(r['warm_compile_ms'], '7.2f')} {_fmt(r['warm_total_ms'], '8.2f')} "
            f"{_fmt(r['max_rel_gap'], '9.1e')}"
        )
    echo("")
    echo("WG metric (17), medians in ms (gap on d^2)")
    header = (
        f"{'n_a':>4} {'n_b':>4} {'solver':<9} {'status':<18} {'ok/runs':>7} {'total':>8} {'gap':>9}"
    )
    echo(header)
    echo("-" * len(header))
    for r in wg_rows:
        echo(
            f"{r['n_a']:>4} {r['n_b']:>4} {r['solver']:<9} {r['status']:<18} {_ok_runs(r):>7} "
            f"{_fmt(r['total_ms'], '8.2f')} {_fmt(r['max_rel_gap'], '9.1e')}"
        )
