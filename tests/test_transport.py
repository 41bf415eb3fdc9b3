"""Tests for adoc_cvx.ot (solvers, wg_metric, step_lp): WG metric (17) against POT, LP (48)
across every solver against the exact "emd" method and an independent dense linprog
formulation, a planted optimum, infeasibility, solver options and fallbacks, input
validation."""

from __future__ import annotations

import dataclasses
import logging
import threading

import numpy as np
import ot
import pytest
import scipy.optimize
import scipy.sparse as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from adoc_cvx.bench import make_step_instance
from adoc_cvx.exceptions import SolverError
from adoc_cvx.ot import (
    EMD,
    GMM,
    StepLPResult,
    TransportResult,
    available_solvers,
    check_solver,
    clear_problem_cache,
    composed_cost,
    exact_transport_plan,
    solve_transport_lp,
    w2_squared,
    warm_transport_plan,
    wg_distance,
    wg_metric,
)

SOLVERS = available_solvers()
FIRST_ORDER = {"SCS", "OSQP"}  # ADMM solvers: looser tolerance, tightened options
FAST = [s for s in ("emd", "CLARABEL", "HIGHS") if s in SOLVERS]
# Options for the first-order solvers; their defaults stop at about 1e-3 relative accuracy
TEST_OPTIONS = {
    "SCS": {"eps_abs": 1e-7, "eps_rel": 1e-7},
    "OSQP": {"polishing": True, "max_iter": 20000, "eps_abs": 1e-6, "eps_rel": 1e-6},
}


def rel_tol(solver: str) -> float:
    return 1e-4 if solver in FIRST_ORDER else 1e-6


def random_gmm(rng: np.random.Generator, n: int, d: int = 2, spread: float = 5.0) -> GMM:
    a = rng.normal(size=(n, d, d))
    covs = 0.3 * a @ np.swapaxes(a, 1, 2) + 0.1 * np.eye(d)
    return GMM(rng.dirichlet(np.ones(n)), rng.uniform(0, spread, size=(n, d)), covs)


def dense_linprog(w_now, w_goal, stage, ctg) -> tuple[float | None, np.ndarray | None]:
    """LP (48) over the full dense variable set (forbidden entries bounded to 0), written
    with Kronecker products independently of transport's sparse incidence matrices."""
    n, j = stage.shape
    n_goal = ctg.shape[1]
    c = np.concatenate(
        [
            np.where(np.isfinite(stage), stage, 0.0).ravel(),
            np.where(np.isfinite(ctg), ctg, 0.0).ravel(),
        ]
    )
    upper = np.concatenate(
        [
            np.where(np.isfinite(stage), np.inf, 0.0).ravel(),
            np.where(np.isfinite(ctg), np.inf, 0.0).ravel(),
        ]
    )
    eye_n, eye_j, eye_l = sp.eye(n), sp.eye(j), sp.eye(n_goal)
    ones = lambda k: sp.csr_matrix(np.ones((1, k)))  # noqa: E731
    a_eq = sp.vstack(
        [
            sp.hstack([sp.kron(eye_n, ones(j)), sp.csr_matrix((n, j * n_goal))]),
            sp.hstack([sp.csr_matrix((n_goal, n * j)), sp.kron(ones(j), eye_l)]),
            sp.hstack([sp.kron(ones(n), eye_j), -sp.kron(eye_j, ones(n_goal))]),
        ]
    )
    b_eq = np.concatenate([w_now, w_goal, np.zeros(j)])
    res = scipy.optimize.linprog(
        c,
        A_eq=a_eq.tocsc(),
        b_eq=b_eq,
        bounds=np.column_stack([np.zeros_like(c), upper]),
        method="highs",
    )
    if res.status == 2:
        return None, None
    assert res.status == 0, res.message
    return float(res.fun), res.x


def check_step_result(res: StepLPResult, w_now, w_goal, stage, ctg, atol: float) -> None:
    """Marginals (34), conservation (35), no mass on forbidden pairs, objective recomputed."""
    assert res.status == "optimal"
    assert res.plan.shape == stage.shape and res.plan_to_goal.shape == ctg.shape
    assert np.all(res.plan >= 0) and np.all(res.plan_to_goal >= 0)
    np.testing.assert_allclose(res.plan.sum(axis=1), w_now, atol=atol)
    np.testing.assert_allclose(res.plan_to_goal.sum(axis=0), w_goal, atol=atol)
    np.testing.assert_allclose(res.plan.sum(axis=0), res.plan_to_goal.sum(axis=1), atol=atol)
    np.testing.assert_array_equal(res.next_weights, res.plan.sum(axis=0))
    assert np.all(res.plan[~np.isfinite(stage)] == 0.0)
    assert np.all(res.plan_to_goal[~np.isfinite(ctg)] == 0.0)
    not_receiving = ~np.isfinite(stage).any(axis=0)
    assert np.all(res.plan_to_goal[not_receiving] == 0.0)
    recomputed = np.sum(res.plan[np.isfinite(stage)] * stage[np.isfinite(stage)]) + np.sum(
        res.plan_to_goal[np.isfinite(ctg)] * ctg[np.isfinite(ctg)]
    )
    assert recomputed == pytest.approx(res.objective, rel=max(atol, 1e-9) * 10)


@pytest.fixture(scope="module")
def paper_instances():
    out = {}
    for n in (4, 50, 320):
        inst = make_step_instance(n, seed=7 + n)
        ctg = inst.cost_to_go.copy()
        ctg[[5, 17, 40], :] = np.inf  # nodes with no path to any goal
        ctg[60, 1] = np.inf  # a node that cannot reach goal 1 only
        out[n] = (inst.weights_now, inst.weights_goal, inst.stage_cost, ctg)
    return out


# --------------------------------------------------------------------------- registry


def test_available_solvers_is_cvxpy_plus_emd() -> None:
    import cvxpy as cp

    assert SOLVERS == [*cp.installed_solvers(), "emd"]


def test_check_solver_canonicalises_names() -> None:
    assert check_solver("clarabel") == "CLARABEL"
    assert check_solver("EMD") == "emd"


@pytest.mark.parametrize("call", ["check", "lp", "wg", "fallback"])
def test_unknown_solver_message_lists_installed(call: str) -> None:
    w = np.array([1.0])
    g = GMM([1.0], [[0.0, 0.0]], [np.eye(2)])
    with pytest.raises(ValueError, match="no_such_solver") as info:
        if call == "check":
            check_solver("no_such_solver")
        elif call == "lp":
            solve_transport_lp(w, w, [[1.0]], [[1.0]], solver="no_such_solver")
        elif call == "wg":
            wg_distance(g, g, solver="no_such_solver")
        else:
            solve_transport_lp(w, w, [[1.0]], [[1.0]], fallback_solvers=("no_such_solver",))
    for name in SOLVERS:
        assert name in str(info.value)


def test_unknown_solver_rejected_before_input_validation() -> None:
    # bad weights *and* a bad solver: the solver name is reported (checked before any work)
    with pytest.raises(ValueError, match="unknown or uninstalled solver"):
        solve_transport_lp([-1.0], [1.0], [[1.0]], [[1.0]], solver="nope")


def test_results_are_frozen() -> None:
    w = np.array([1.0])
    res = solve_transport_lp(w, w, [[1.0]], [[2.0]], solver=EMD)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.objective = 0.0  # type: ignore[misc]
    g = GMM([1.0], [[0.0, 0.0]], [np.eye(2)])
    tr = wg_distance(g, g, solver=EMD)
    assert isinstance(tr, TransportResult)
    with pytest.raises(dataclasses.FrozenInstanceError):
        tr.distance = 1.0  # type: ignore[misc]


# --------------------------------------------------------------------------- WG metric


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_a=st.integers(1, 6), n_b=st.integers(1, 6))
def test_wg_distance_matches_pot_gmm_ot_loss(seed: int, n_a: int, n_b: int) -> None:
    rng = np.random.default_rng(seed)
    a, b = random_gmm(rng, n_a), random_gmm(rng, n_b)
    # POT returns d^2 of (17); we return d
    ref = float(
        ot.gmm.gmm_ot_loss(a.means, b.means, a.covariances, b.covariances, a.weights, b.weights)
    )
    for solver in ("emd", "CLARABEL"):
        res = wg_distance(a, b, solver=solver)
        assert res.distance**2 == pytest.approx(ref, rel=1e-6, abs=1e-8)
        np.testing.assert_allclose(res.plan.sum(axis=1), a.weights, atol=1e-7)
        np.testing.assert_allclose(res.plan.sum(axis=0), b.weights, atol=1e-7)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("n_a", [4, 50])
def test_wg_distance_every_solver_at_paper_sizes(solver: str, n_a: int) -> None:
    inst = make_step_instance(n_a, seed=3)
    a, b = inst.current, inst.goal
    ref = float(
        ot.gmm.gmm_ot_loss(a.means, b.means, a.covariances, b.covariances, a.weights, b.weights)
    )
    res = wg_distance(a, b, solver=solver, solver_options=TEST_OPTIONS.get(solver))
    assert res.solver == solver and res.status == "optimal"
    assert res.distance**2 == pytest.approx(ref, rel=rel_tol(solver))
    np.testing.assert_allclose(res.plan.sum(axis=1), a.weights, atol=10 * rel_tol(solver))
    np.testing.assert_allclose(res.plan.sum(axis=0), b.weights, atol=10 * rel_tol(solver))
    assert res.solve_time_s > 0


def test_wg_distance_between_single_gaussians_is_mean_distance() -> None:
    cov = np.array([[0.7, 0.2], [0.2, 0.4]])
    g = GMM([1.0], [[1.0, -2.0]], [cov])
    h = GMM([1.0], [[4.0, 2.0]], [cov])
    for solver in ("emd", "CLARABEL"):
        assert wg_distance(g, h, solver=solver).distance == pytest.approx(5.0, rel=1e-7)


@pytest.mark.parametrize("solver", FAST)
def test_wg_distance_to_itself_is_zero_with_diagonal_plan(solver: str) -> None:
    g = random_gmm(np.random.default_rng(5), 5)
    res = wg_distance(g, g, solver=solver)
    assert res.distance == pytest.approx(0.0, abs=1e-4)  # sqrt of a ~1e-9 objective
    # distinct components: every zero-cost plan is diag(w)
    np.testing.assert_allclose(res.plan, np.diag(g.weights), atol=1e-7)


def test_wg_distance_is_symmetric_and_plan_transposes() -> None:
    rng = np.random.default_rng(11)
    a, b = random_gmm(rng, 4), random_gmm(rng, 3)
    ab, ba = wg_distance(a, b, solver=EMD), wg_distance(b, a, solver=EMD)
    assert ab.distance == pytest.approx(ba.distance, rel=1e-12)
    cost = w2_squared(a.means, a.covariances, b.means, b.covariances)
    assert np.sum(ab.plan * cost) == pytest.approx(ab.distance**2, rel=1e-12)


def test_wg_distance_rejects_dimension_mismatch_and_non_gmm() -> None:
    g2 = GMM([1.0], [[0.0, 0.0]], [np.eye(2)])
    g3 = GMM([1.0], [[0.0, 0.0, 0.0]], [np.eye(3)])
    with pytest.raises(ValueError, match="dimension"):
        wg_distance(g2, g3)
    with pytest.raises(TypeError, match="GMM"):
        wg_distance(g2, np.zeros(2))  # type: ignore[arg-type]


def test_wg_distance_solver_options_reach_solver() -> None:
    rng = np.random.default_rng(2)
    a, b = random_gmm(rng, 6), random_gmm(rng, 5)
    with pytest.raises(SolverError) as info:
        wg_distance(a, b, solver="CLARABEL", solver_options={"max_iter": 1})
    assert info.value.status == "user_limit" and info.value.solver == "CLARABEL"


# --------------------------------------------------------------------------- LP (48)


def test_composed_cost_matches_brute_force() -> None:
    rng = np.random.default_rng(4)
    stage = np.where(rng.random((7, 9)) < 0.5, rng.uniform(0, 5, (7, 9)), np.inf)
    stage[:, 0] = 1.0
    ctg = np.where(rng.random((9, 3)) < 0.7, rng.uniform(0, 5, (9, 3)), np.inf)
    ctg[:, 2] = np.inf  # goal 2 unreachable from everywhere
    cost, via = composed_cost(stage, ctg)
    for i in range(7):
        for g in range(3):
            sums = [stage[i, j] + ctg[j, g] for j in range(9)]
            assert cost[i, g] == min(sums)
            if np.isfinite(cost[i, g]):
                assert via[i, g] == sums.index(min(sums))
    assert np.all(np.isinf(cost[:, 2]))


def step_cases():
    for n in (4, 50, 320):
        for solver in SOLVERS:
            marks = []
            if n == 320 and solver not in FAST:
                marks.append(pytest.mark.skip(reason="N_k=320 only for fast solvers (runtime)"))
            if solver == "OSQP":
                marks.append(
                    pytest.mark.skip(
                        reason="OSQP (ADMM) stalls on the degenerate LP (48) at paper sizes: "
                        "measured user_limit after 20000 iterations at N_k=4, and 1e-3 gaps "
                        "at N_k=50; it is exercised on the planted LP and the WG metric"
                    )
                )
            yield pytest.param(n, solver, marks=marks, id=f"{solver}-N{n}")


@pytest.mark.parametrize(("n_now", "solver"), list(step_cases()))
def test_lp_every_solver_matches_emd(paper_instances, n_now: int, solver: str) -> None:
    w_now, w_goal, stage, ctg = paper_instances[n_now]
    assert stage.shape == (n_now, 323) and ctg.shape == (323, 3)
    exact = solve_transport_lp(w_now, w_goal, stage, ctg, solver=EMD)
    res = solve_transport_lp(
        w_now, w_goal, stage, ctg, solver=solver, solver_options=TEST_OPTIONS.get(solver)
    )
    assert res.solver == solver
    assert res.objective == pytest.approx(exact.objective, rel=rel_tol(solver))
    atol = 1e-6 if solver not in FIRST_ORDER else 1e-4
    check_step_result(res, w_now, w_goal, stage, ctg, atol=atol)
    check_step_result(exact, w_now, w_goal, stage, ctg, atol=1e-12)
    assert res.build_time_s >= 0 and res.compile_time_s >= 0 and res.solve_time_s >= 0


@pytest.mark.parametrize("n_now", [4, 50])
def test_lp_matches_independent_dense_linprog(paper_instances, n_now: int) -> None:
    w_now, w_goal, stage, ctg = paper_instances[n_now]
    ref, _ = dense_linprog(w_now, w_goal, stage, ctg)
    for solver in ("emd", "CLARABEL", "HIGHS"):
        res = solve_transport_lp(w_now, w_goal, stage, ctg, solver=solver)
        assert res.objective == pytest.approx(ref, rel=1e-6)


def planted_instance(seed: int):
    """LP (48) with a unique optimum known by construction (complementary slackness).

    Duals u (rows), v (goals), p (nodes); each source i sends all of its mass through its
    own node j(i) to goal g(i). Costs have zero reduced cost on those arcs and a strictly
    positive one elsewhere, so the planted plan is the unique optimum and the optimal value
    is w_now @ u + w_goal @ v."""
    rng = np.random.default_rng(seed)
    n, j, n_goal = 6, 11, 3
    u, v, p = rng.uniform(1, 2, n), rng.uniform(2, 3, n_goal), rng.uniform(0, 1, j)
    node = rng.permutation(j)[:n]
    goal = np.r_[np.arange(n_goal), rng.integers(0, n_goal, n - n_goal)]
    w_now = rng.dirichlet(np.ones(n))
    w_goal = np.bincount(goal, weights=w_now, minlength=n_goal)
    stage = u[:, None] + p[None, :] + rng.uniform(0.1, 1.0, (n, j))
    ctg = v[None, :] - p[:, None] + rng.uniform(0.1, 1.0, (j, n_goal))
    stage[np.arange(n), node] = u + p[node]
    ctg[node, goal] = v[goal] - p[node]
    # forbid some off-plan pairs
    off = rng.random((n, j)) < 0.3
    off[np.arange(n), node] = False
    stage[off] = np.inf
    plan = np.zeros((n, j))
    plan[np.arange(n), node] = w_now
    plan_to_goal = np.zeros((j, n_goal))
    np.add.at(plan_to_goal, (node, goal), w_now)
    return w_now, w_goal, stage, ctg, w_now @ u + w_goal @ v, plan, plan_to_goal


@pytest.mark.parametrize("solver", [s for s in SOLVERS])
def test_planted_optimum_is_recovered(solver: str) -> None:
    w_now, w_goal, stage, ctg, value, plan, plan_to_goal = planted_instance(3)
    res = solve_transport_lp(
        w_now, w_goal, stage, ctg, solver=solver, solver_options=TEST_OPTIONS.get(solver)
    )
    tol = rel_tol(solver)
    assert res.objective == pytest.approx(value, rel=tol)
    np.testing.assert_allclose(res.plan, plan, atol=10 * tol)
    np.testing.assert_allclose(res.plan_to_goal, plan_to_goal, atol=10 * tol)


@st.composite
def small_instances(draw):
    seed = draw(st.integers(0, 2**32 - 1))
    n, j, n_goal = draw(st.integers(1, 5)), draw(st.integers(1, 7)), draw(st.integers(1, 3))
    density = draw(st.sampled_from([0.3, 0.6, 1.0]))
    rng = np.random.default_rng(seed)
    stage = np.where(rng.random((n, j)) < density, rng.uniform(0, 10, (n, j)), np.inf)
    stage[np.arange(n), rng.integers(0, j, n)] = rng.uniform(0, 10, n)  # a finite entry/row
    ctg = np.where(rng.random((j, n_goal)) < density, rng.uniform(0, 10, (j, n_goal)), np.inf)
    w_now = rng.dirichlet(np.ones(n))
    w_now[rng.random(n) < 0.2] = 0.0  # zero-weight components are allowed
    if w_now.sum() == 0:
        w_now[0] = 1.0
    return w_now / w_now.sum(), rng.dirichlet(np.ones(n_goal)), stage, ctg


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_instances())
def test_lp_random_small_instances_agree_with_linprog(instance) -> None:
    w_now, w_goal, stage, ctg = instance
    ref, _ = dense_linprog(w_now, w_goal, stage, ctg)
    for solver in ("emd", "CLARABEL", "HIGHS"):
        if ref is None:
            with pytest.raises(SolverError) as info:
                solve_transport_lp(w_now, w_goal, stage, ctg, solver=solver)
            assert info.value.status.startswith("infeasible"), info.value.status
            assert info.value.solver == solver
        else:
            res = solve_transport_lp(w_now, w_goal, stage, ctg, solver=solver)
            assert res.objective == pytest.approx(ref, rel=1e-6, abs=1e-8)
            check_step_result(res, w_now, w_goal, stage, ctg, atol=1e-6)


def test_emd_without_pot_uses_highs(monkeypatch, paper_instances) -> None:
    w_now, w_goal, stage, ctg = paper_instances[50]
    with_pot = solve_transport_lp(w_now, w_goal, stage, ctg, solver=EMD)
    monkeypatch.setattr(wg_metric, "_ot", None)
    without = solve_transport_lp(w_now, w_goal, stage, ctg, solver=EMD)
    assert without.objective == pytest.approx(with_pot.objective, rel=1e-9)
    check_step_result(without, w_now, w_goal, stage, ctg, atol=1e-9)
    g = random_gmm(np.random.default_rng(1), 4)
    h = random_gmm(np.random.default_rng(2), 3)
    ref = float(
        ot.gmm.gmm_ot_loss(g.means, h.means, g.covariances, h.covariances, g.weights, h.weights)
    )
    assert wg_distance(g, h, solver=EMD).distance ** 2 == pytest.approx(ref, rel=1e-9)
    # infeasibility is reported the same way
    with pytest.raises(SolverError, match="infeasible"):
        solve_transport_lp(
            [0.5, 0.5],
            [0.5, 0.5],
            [[1.0, 1.0], [1.0, 1.0]],
            [[1.0, np.inf], [1.0, np.inf]],
            solver=EMD,
        )


# Hall-type infeasibility: both sources reach only goal 0, which holds 0.2 of the mass
HALL = (
    np.array([0.5, 0.5]),
    np.array([0.2, 0.8]),
    np.array([[1.0, 2.0, np.inf], [np.inf, 1.0, 3.0]]),
    np.array([[1.0, np.inf], [2.0, np.inf], [0.5, np.inf]]),
)
# structural: node 2 is the only one that reaches goal 1, and nobody can move to it
ORPHAN = (
    np.array([0.5, 0.5]),
    np.array([0.5, 0.5]),
    np.array([[1.0, 2.0, np.inf], [np.inf, 1.0, np.inf]]),
    np.array([[1.0, np.inf], [2.0, np.inf], [0.5, 1.0]]),
)
# a source whose only moves lead to dead ends
STUCK = (
    np.array([0.5, 0.5]),
    np.array([1.0]),
    np.array([[1.0, np.inf], [np.inf, 1.0]]),
    np.array([[1.0], [np.inf]]),
)


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("case", ["hall", "orphan", "stuck"])
def test_infeasible_instances_raise_solver_error(solver: str, case: str) -> None:
    w_now, w_goal, stage, ctg = {"hall": HALL, "orphan": ORPHAN, "stuck": STUCK}[case]
    assert dense_linprog(w_now, w_goal, stage, ctg)[0] is None  # truly infeasible
    with pytest.raises(SolverError) as info:
        solve_transport_lp(w_now, w_goal, stage, ctg, solver=solver)
    assert info.value.solver == solver
    assert info.value.status.startswith("infeasible"), info.value.status


def test_zero_weight_source_may_be_stuck() -> None:
    # STUCK becomes feasible when the stuck source carries no mass
    _, w_goal, stage, ctg = STUCK
    w_now = np.array([1.0, 0.0])
    for solver in FAST:
        res = solve_transport_lp(w_now, w_goal, stage, ctg, solver=solver)
        assert res.objective == pytest.approx(2.0, rel=1e-7)
        assert res.plan[1].sum() == pytest.approx(0.0, abs=1e-8)


def test_solver_options_reach_solver_and_fallback_is_logged(paper_instances, caplog) -> None:
    w_now, w_goal, stage, ctg = paper_instances[50]
    with pytest.raises(SolverError) as info:
        solve_transport_lp(
            w_now, w_goal, stage, ctg, solver="CLARABEL", solver_options={"max_iter": 1}
        )
    assert info.value.status == "user_limit" and info.value.solver == "CLARABEL"
    # the fallback runs with its own defaults (HiGHS would reject Clarabel's max_iter)
    with caplog.at_level(logging.WARNING, logger="adoc_cvx.ot"):
        res = solve_transport_lp(
            w_now,
            w_goal,
            stage,
            ctg,
            solver="CLARABEL",
            solver_options={"max_iter": 1},
            fallback_solvers=("HIGHS",),
        )
    assert res.solver == "HIGHS"
    exact = solve_transport_lp(w_now, w_goal, stage, ctg, solver=EMD)
    assert res.objective == pytest.approx(exact.objective, rel=1e-6)
    messages = [r.getMessage() for r in caplog.records if r.name == "adoc_cvx.ot"]
    assert any("CLARABEL" in m and "user_limit" in m and "HIGHS" in m for m in messages)


def test_all_solvers_failing_reports_each(paper_instances) -> None:
    w_now, w_goal, stage, ctg = HALL
    with pytest.raises(SolverError, match=r"CLARABEL: infeasible.*emd: infeasible") as info:
        solve_transport_lp(w_now, w_goal, stage, ctg, fallback_solvers=("emd",))
    assert info.value.solver == "emd"


def test_solver_exception_becomes_solver_error(paper_instances) -> None:
    w_now, w_goal, stage, ctg = paper_instances[4]
    with pytest.raises(SolverError) as info:
        solve_transport_lp(
            w_now,
            w_goal,
            stage,
            ctg,
            solver="SCIPY",
            solver_options={"scipy_options": {"maxiter": 1}},
        )
    assert info.value.status == "solver_error" and info.value.solver == "SCIPY"


def test_bad_option_name_is_not_swallowed(paper_instances) -> None:
    w_now, w_goal, stage, ctg = paper_instances[4]
    with pytest.raises(TypeError, match="bogus"):
        solve_transport_lp(
            w_now, w_goal, stage, ctg, solver="CLARABEL", solver_options={"bogus": 1}
        )
    with pytest.raises(TypeError, match="mapping"):
        solve_transport_lp(w_now, w_goal, stage, ctg, solver_options=[("max_iter", 1)])
    with pytest.raises(ValueError, match="sequence of solver names"):
        solve_transport_lp(w_now, w_goal, stage, ctg, fallback_solvers="HIGHS")


def test_cached_problem_resolves_with_new_numbers(paper_instances) -> None:
    w_now, w_goal, stage, ctg = paper_instances[50]
    rng = np.random.default_rng(0)
    clear_problem_cache()
    first = solve_transport_lp(w_now, w_goal, stage, ctg)
    # same sparsity pattern, different costs and weights: the cached model must not leak
    stage2 = stage * rng.uniform(0.5, 1.5, stage.shape)
    ctg2 = ctg * rng.uniform(0.5, 1.5, ctg.shape)
    w_now2 = rng.dirichlet(np.ones(w_now.size))
    second = solve_transport_lp(w_now2, w_goal, stage2, ctg2)
    exact = solve_transport_lp(w_now2, w_goal, stage2, ctg2, solver=EMD)
    assert second.objective == pytest.approx(exact.objective, rel=1e-6)
    assert second.objective != pytest.approx(first.objective, rel=1e-3)
    check_step_result(second, w_now2, w_goal, stage2, ctg2, atol=1e-6)


def test_concurrent_solves_of_one_pattern_are_independent(paper_instances) -> None:
    w_now, w_goal, stage, ctg = paper_instances[4]
    scales = [1.0, 2.0, 3.0, 4.0]
    results: dict[float, float] = {}

    def work(scale: float) -> None:
        results[scale] = solve_transport_lp(w_now, w_goal, stage * scale, ctg * scale).objective

    threads = [threading.Thread(target=work, args=(s,)) for s in scales]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    base = solve_transport_lp(w_now, w_goal, stage, ctg, solver=EMD).objective
    for s in scales:
        assert results[s] == pytest.approx(s * base, rel=1e-6)


W1 = np.array([0.5, 0.5])
S1 = np.array([[1.0, np.inf], [2.0, 1.0]])
C1 = np.array([[1.0], [2.0]])
G1 = np.array([1.0])


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((np.array([1.5, -0.5]), G1, S1, C1), r"weights_now\[1\] = -0.5 is negative"),
        ((np.array([0.5, 0.4]), G1, S1, C1), "weights_now sums to 0.9"),
        ((W1, np.array([0.7]), S1, C1), "weights_goal sums to 0.7"),
        ((W1, G1, S1[:1], C1), r"stage_cost must have shape \(2, 2\)"),
        ((W1, G1, S1, np.ones((3, 1))), r"cost_to_go must have shape \(2, 1\)"),
        ((W1, np.array([0.5, 0.5]), S1, C1), r"cost_to_go must have shape \(2, 2\)"),
        ((W1, G1, np.array([[1.0, 2.0], [np.inf, np.inf]]), C1), "stage_cost row 1 has no"),
        ((W1, G1, np.array([[1.0, np.nan], [2.0, 1.0]]), C1), r"stage_cost\[0, 1\] is NaN"),
        ((W1, G1, S1, np.array([[1.0], [np.nan]])), r"cost_to_go\[1, 0\] is NaN"),
        ((W1, G1, np.array([[1.0, -np.inf], [2.0, 1.0]]), C1), "-inf"),
        ((np.array([[0.5, 0.5]]), G1, S1, C1), "1-D"),
        ((np.array([0.5, np.nan]), G1, S1, C1), "not finite"),
    ],
)
def test_bad_inputs_raise_clear_value_errors(args, match: str) -> None:
    for solver in ("emd", "CLARABEL"):
        with pytest.raises(ValueError, match=match):
            solve_transport_lp(*args, solver=solver)


def test_weights_within_tolerance_are_rescaled() -> None:
    w = np.array([0.5, 0.5 + 5e-7])
    res = solve_transport_lp(w, G1, S1, C1, solver=EMD)
    assert res.plan.sum() == pytest.approx(1.0, abs=1e-15)
    # source 0 must use node 0 (cost 1 + 1); source 1 prefers node 1 (1 + 2) over 0 (2 + 1)
    np.testing.assert_allclose(res.plan.sum(axis=1), w / w.sum(), rtol=1e-15)
    expected = res.plan[0].sum() * 2.0 + res.plan[1].sum() * 3.0
    assert res.objective == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("name", ["lp48_paper_step57", "lp48_paper_seed2_step43"])
def test_clarabel_solves_paper_instances_that_ended_almost_solved(name: str) -> None:
    """Regression: LP (48) instances from paper runs that Clarabel ended 'AlmostSolved' with
    (a linearly dependent marginal row; then its default 1e-8 KKT regularisation): with the
    redundant row dropped and SOLVER_DEFAULTS they are optimal and agree with network simplex."""
    import pathlib

    data = np.load(pathlib.Path(__file__).parent / "data" / f"{name}.npz")
    args = (data["w"], data["wg"], data["stage"], data["ctg"])
    exact = solve_transport_lp(*args, solver="emd")
    clarabel = solve_transport_lp(*args, solver="CLARABEL")
    assert clarabel.status == "optimal"
    assert clarabel.objective == pytest.approx(exact.objective, rel=1e-7)
    np.testing.assert_allclose(clarabel.plan_to_goal.sum(axis=0), data["wg"], atol=1e-6)
    np.testing.assert_allclose(clarabel.plan.sum(axis=1), data["w"], atol=1e-6)


def test_user_solver_options_override_the_clarabel_defaults() -> None:
    """SOLVER_DEFAULTS apply only where solver_options are silent: asking for Clarabel's own
    default regularisation (1e-8) brings back the 'AlmostSolved' failure."""
    import pathlib

    from adoc_cvx.exceptions import SolverError as _SolverError

    data = np.load(pathlib.Path(__file__).parent / "data" / "lp48_paper_seed2_step43.npz")
    args = (data["w"], data["wg"], data["stage"], data["ctg"])
    with pytest.raises(_SolverError) as info:
        solve_transport_lp(
            *args, solver="CLARABEL", solver_options={"static_regularization_constant": 1e-8}
        )
    assert info.value.status == "optimal_inaccurate" and info.value.solver == "CLARABEL"


def test_highs_banner_does_not_reach_stdout() -> None:
    """highspy prints its banner on fd 1 at every solve whatever its options; our HIGHS solves
    silence fd 1, and what Python prints before and after still arrives (in a subprocess, so
    pytest's capture does not hide the native write)."""
    import subprocess
    import sys

    if "HIGHS" not in available_solvers():
        pytest.skip("HIGHS is not installed")
    code = (
        "from adoc_cvx.ot import solve_transport_lp\n"
        "print('before', flush=True)\n"
        "r = solve_transport_lp([0.5, 0.5], [1.0], [[1.0, 2.0], [2.0, 1.0]], [[1.0], [2.0]],"
        " solver='HIGHS')\n"
        "print('after', r.objective)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert "HiGHS" not in out.stdout
    assert out.stdout.split() == ["before", "after", "2.5"]


def _check_warm_result(res, a, b, cost, tol=1e-9) -> None:
    """Marginals, dual feasibility and complementary slackness: together they prove
    optimality."""
    assert np.allclose(res.plan.sum(axis=1), a, atol=tol)
    assert np.allclose(res.plan.sum(axis=0), b, atol=tol)
    reduced = cost - res.u[:, None] - res.v[None, :]
    scale = tol * (1.0 + np.abs(cost).max())
    assert reduced.min() >= -scale
    assert np.all(np.abs(reduced[res.plan > tol]) <= scale)


@pytest.mark.parametrize("pot", [True, False], ids=["pot", "highs"])
def test_warm_transport_is_exact_from_any_start(monkeypatch, pot: bool) -> None:
    rng = np.random.default_rng(7)
    if not pot:
        monkeypatch.setattr(wg_metric, "_ot", None)
    for _ in range(20):
        n, m = int(rng.integers(2, 60)), int(rng.integers(2, 12))
        a = rng.integers(1, 9, n).astype(float)
        b = np.bincount(rng.integers(0, m, int(a.sum())), minlength=m).astype(float)
        cost = rng.uniform(0, 10, (n, m))
        cold = warm_transport_plan(a, b, cost)
        _check_warm_result(cold, a, b, cost)
        best = float((exact_transport_plan(a, b, cost) * cost).sum())
        assert float((cold.plan * cost).sum()) == pytest.approx(best, rel=1e-12)
        # started from the duals of a perturbed problem, from nonsense, and from the optimum
        other = warm_transport_plan(a, b, cost + rng.normal(0, 0.5, cost.shape)).v
        for v_init in (other, rng.normal(0, 100, m), cold.v):
            warm = warm_transport_plan(a, b, cost, v_init)
            assert warm.warm == (pot and wg_metric._emd_warm_starts())
            _check_warm_result(warm, a, b, cost)
            assert float((warm.plan * cost).sum()) == pytest.approx(best, rel=1e-12)
            # integer marginals give an integral vertex
            assert np.allclose(warm.plan, np.rint(warm.plan), atol=1e-9)


def test_warm_transport_rejects_bad_inputs() -> None:
    with pytest.raises(ValueError, match="finite"):
        warm_transport_plan([1.0, 1.0], [2.0], [[1.0], [np.inf]])
    with pytest.raises(ValueError, match="v_init"):
        warm_transport_plan([1.0, 1.0], [2.0], [[1.0], [2.0]], v_init=[0.0, 0.0])


def test_a_barely_infeasible_lp_is_reported_infeasible_by_every_solver() -> None:
    """Goals 0 and 1 (0.772 of the mass) are reachable only from rows carrying 0.770: the LP
    misses Hall's condition by 0.0014. Clarabel ended 'user_limit' or failed on it; every
    solver must report 'infeasible' (a hypothesis example of the test above)."""
    inf = np.inf
    w_now = np.array([0.26201501, 0.21078497, 0.2787249, 0.22967789, 0.01879722])
    w_goal = np.array([0.35602552, 0.41573752, 0.22823696])
    stage = np.array(
        [
            [inf, inf, 3.54838245, inf, 9.9338473, inf, 8.70631055],
            [1.36433785, inf, inf, 7.38291574, inf, inf, inf],
            [inf, 1.35066409, inf, 2.29156437, 8.7305546, 1.12746479, inf],
            [3.29757545, inf, inf, inf, inf, inf, inf],
            [inf, inf, inf, inf, 4.09964572, 4.94935349, 5.54900437],
        ]
    )
    ctg = np.array(
        [
            [inf, inf, 5.9307522],
            [inf, inf, 2.60766149],
            [inf, inf, inf],
            [3.3655811, inf, 2.36732812],
            [2.1470024, 7.06659277, 5.41944471],
            [2.42343986, 9.5674082, inf],
            [inf, inf, 8.10068035],
        ]
    )
    w_now, w_goal = w_now / w_now.sum(), w_goal / w_goal.sum()
    assert dense_linprog(w_now, w_goal, stage, ctg)[0] is None
    for solver in ("emd", "CLARABEL", "HIGHS"):
        with pytest.raises(SolverError) as info:
            solve_transport_lp(w_now, w_goal, stage, ctg, solver=solver)
        assert info.value.status == "infeasible" and info.value.solver == solver


def test_equal_sums_calls_the_network_simplex_directly(monkeypatch) -> None:
    """``equal_sums=True`` calls POT's network simplex without ``ot.emd`` and gives
    ``ot.emd``'s plan, also with zero weights and forbidden pairs; without it ``ot.emd``
    is called and checks the sums."""
    pot = pytest.importorskip("ot")
    if wg_metric._network_simplex() is None:
        pytest.skip("this POT has no ot.lp.emd_wrap.emd_c")
    if "check_marginals" not in wg_metric._emd_parameters(pot):  # read (and cached) first
        pytest.skip("this POT has no check_marginals")
    seen = []
    emd = pot.emd

    def recording(*args, **kwargs):
        seen.append(kwargs.get("check_marginals", True))
        return emd(*args, **kwargs)

    monkeypatch.setattr(pot, "emd", recording)
    rng = np.random.default_rng(3)
    for trial in range(20):
        a = rng.integers(0 if trial % 2 else 1, 9, 40).astype(float)
        b = np.bincount(rng.integers(0, 7, int(a.sum())), minlength=9).astype(float)
        cost = rng.uniform(0, 10, (40, 9))
        if trial % 3 == 0:
            cost[rng.random(cost.shape) < 0.2] = np.inf
            cost[:, 0] = 1.0  # every row keeps a finite entry to a served column
        seen.clear()
        plain = exact_transport_plan(a, b, cost)
        assert seen == [True]
        unchecked = exact_transport_plan(a, b, cost, equal_sums=True)
        assert seen == [True]  # not through ot.emd
        np.testing.assert_array_equal(plain, unchecked)
        np.testing.assert_allclose(unchecked.sum(axis=1), a, atol=1e-9)
        np.testing.assert_allclose(unchecked.sum(axis=0), b, atol=1e-9)
        assert np.all(unchecked[~np.isfinite(cost)] == 0)
    with pytest.raises(AssertionError, match="same sum"):
        exact_transport_plan(a, b + 1.0, cost)
    # a POT without the solver entry point: ot.emd, its sum check off
    monkeypatch.setattr(wg_metric, "_network_simplex", lambda: None)
    seen.clear()
    np.testing.assert_array_equal(exact_transport_plan(a, b, cost, equal_sums=True), unchecked)
    assert seen == [False]
