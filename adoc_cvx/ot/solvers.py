r"""The solver registry of :mod:`adoc_cvx.ot` and the one place a CVXPY problem is solved.

Solvers are named by their CVXPY string (``"CLARABEL"``, ``"HIGHS"``, ...), matched
case-insensitively and validated before any work; our own exact method ``"emd"`` lives in
the same registry (:func:`available_solvers`). :func:`_solve_cvxpy` solves a problem with
one solver and raises :class:`~adoc_cvx.exceptions.SolverError` on anything but an optimal
status; :func:`_run_with_fallbacks` tries a sequence of solvers in order, logging each
switch on the ``"adoc_cvx.ot"`` logger.

Decisions (docs/decisions.md, "ot"):

* solver options go to the first solver only
* HiGHS banner silenced
* Clarabel KKT regularisation
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import sys
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import cvxpy as cp

from adoc_cvx.exceptions import SolverError

__all__ = ["EMD", "available_solvers", "check_solver"]

logger = logging.getLogger("adoc_cvx.ot")

EMD = "emd"
"""Name of our exact method in the solver registry."""


def available_solvers() -> list[str]:
    """Solvers accepted by :mod:`adoc_cvx.ot`: ``cvxpy.installed_solvers()`` plus ``"emd"``.

    Returns
    -------
    list of str
    """
    return [*_installed_cvxpy_solvers(), EMD]


@functools.cache
def _installed_cvxpy_solvers() -> tuple[str, ...]:
    # cvxpy.installed_solvers() probes imports (about 1 ms); the answer is fixed per process
    return tuple(cp.installed_solvers())


def check_solver(name: str) -> str:
    """Validate a solver name and return its canonical spelling.

    CVXPY names are matched case-insensitively (``"clarabel"`` -> ``"CLARABEL"``).

    Parameters
    ----------
    name : str

    Returns
    -------
    str

    Raises
    ------
    ValueError
        If ``name`` is not installed; the message lists the installed solvers.
    """
    installed = available_solvers()
    if isinstance(name, str):
        for candidate in installed:
            if candidate.upper() == name.upper():
                return candidate
    raise ValueError(
        f"unknown or uninstalled solver {name!r}; installed solvers: {', '.join(installed)}"
    )


def _check_options(solver_options: Mapping[str, Any] | None) -> dict[str, Any]:
    if solver_options is None:
        return {}
    if not isinstance(solver_options, Mapping):
        raise TypeError(
            f"solver_options must be a mapping of option names to values, "
            f"got {type(solver_options).__name__}"
        )
    return dict(solver_options)


def _solver_sequence(solver: str, fallback_solvers: Sequence[str]) -> list[str]:
    if isinstance(fallback_solvers, str):
        raise ValueError(
            f"fallback_solvers must be a sequence of solver names, got the string "
            f"{fallback_solvers!r} (write ({fallback_solvers!r},))"
        )
    return [check_solver(solver), *(check_solver(name) for name in fallback_solvers)]


def _run_with_fallbacks(
    solvers: list[str],
    solver_options: dict[str, Any],
    attempt: Callable[[str, dict[str, Any]], Any],
) -> Any:
    """Call ``attempt(solver, options)`` for each solver until one succeeds."""
    failures: list[SolverError] = []
    for position, name in enumerate(solvers):
        options = solver_options if position == 0 else {}
        try:
            return attempt(name, options)
        except SolverError as exc:
            failures.append(exc)
            if position + 1 < len(solvers):
                logger.warning(
                    "solver %s failed with status %r (%s); trying %s",
                    name,
                    exc.status,
                    exc,
                    solvers[position + 1],
                )
    if len(failures) == 1:
        raise failures[0]
    summary = "; ".join(f"{exc.solver}: {exc.status}" for exc in failures)
    last = failures[-1]
    raise SolverError(
        f"every solver failed ({summary}); last error: {last}",
        status=last.status,
        solver=last.solver,
    ) from last


#: Settings applied to a solver unless the caller's ``solver_options`` name them. Clarabel's
#: default static KKT regularisation (1e-8) leaves a primal residual of about 2e-8 on LP
#: (48), just above its 1e-8 feasibility tolerance, so it ended "AlmostSolved" (CVXPY:
#: optimal_inaccurate) on instances of the paper run; 1e-10 solves them to 1e-8 relative
#: (tests/data/lp48_*.npz).
SOLVER_DEFAULTS: dict[str, dict[str, Any]] = {
    "CLARABEL": {"static_regularization_constant": 1e-10},
}


#: Solvers whose native library writes a banner to the process's stdout (file descriptor 1)
#: on every solve whatever its options say: highspy 1.16 prints "Running HiGHS ..." even with
#: ``output_flag=False`` (ERGO-Code/HiGHS#2749). Their solves run with fd 1 sent to
#: /dev/null unless the caller asks for output (``verbose=True``).
_BANNER_SOLVERS = frozenset({"HIGHS"})


@contextlib.contextmanager
def _native_stdout_silenced(enabled: bool):
    """Send file descriptor 1 to /dev/null inside the block (native-library prints)."""
    if not enabled:
        yield
        return
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # no real stdout (e.g. captured): nothing
        yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), fd)
        yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def _solve_cvxpy(problem: cp.Problem, solver: str, options: dict[str, Any]) -> tuple[float, float]:
    """Solve in place; return (compile_time_s, solve_time_s) or raise SolverError."""
    options = {**SOLVER_DEFAULTS.get(solver, {}), **options}
    silence = solver in _BANNER_SOLVERS and not options.get("verbose", False)
    start = time.perf_counter()
    try:
        with warnings.catch_warnings(), _native_stdout_silenced(silence):
            # an inaccurate solution raises SolverError below; CVXPY's warning is redundant
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            problem.solve(solver=solver, **options)
    except cp.error.SolverError as exc:
        raise SolverError(
            f"solver {solver} raised an error: {exc}", status="solver_error", solver=solver
        ) from exc
    wall = time.perf_counter() - start
    compile_time = float(problem.compilation_time or 0.0)
    if problem.status != cp.OPTIMAL:
        raise SolverError(
            f"solver {solver} ended with status {problem.status!r}",
            status=str(problem.status),
            solver=solver,
        )
    return compile_time, max(wall - compile_time, 0.0)
