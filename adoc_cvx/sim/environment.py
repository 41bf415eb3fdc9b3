"""What a run was computed with: the interpreter, the numerical packages, the CPU and the
kernels numpy and BLAS chose on it.

A run is deterministic on one machine (same configuration and seed, same result to the
bit), but need not be across machines: numpy picks its SIMD kernels and OpenBLAS its core type at
run time from the CPU, and a chaotic run (a potential-field swarm jostling for hundreds of
steps) amplifies a last-bit difference into metres. So every run records its environment
(``metrics.json``'s ``environment``, a sweep's ``environment`` column), and a result that
does not reproduce can be traced to what changed.

Decisions (docs/decisions.md, "io, api and CLI"):

* every run records its environment
"""

from __future__ import annotations

import functools
import platform
from importlib import metadata
from pathlib import Path

__all__ = ["PACKAGES", "run_environment", "environment_summary"]

#: The distributions whose versions a run records (``None`` where not installed).
PACKAGES = ("adoc-cvx", "numpy", "scipy", "cvxpy", "clarabel", "pot", "networkx")


def _version(distribution: str) -> str | None:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def _cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux, else :func:`platform.processor`)."""
    cpuinfo = Path("/proc/cpuinfo")
    try:
        for line in cpuinfo.read_text(encoding="utf-8", errors="replace").splitlines():
            if line.startswith("model name"):
                return line.partition(":")[2].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _numpy_simd() -> str:
    """The SIMD extensions numpy dispatches to on this CPU beyond its build's baseline
    (numpy's runtime feature table; ``unknown`` where this numpy does not expose it)."""
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:  # pragma: no cover - numpy < 2
        try:
            from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__
        except ImportError:
            return "unknown"
    found = [name for name in __cpu_dispatch__ if __cpu_features__.get(name)]
    return " ".join(found) if found else "none"


def _blas() -> str:
    """The BLAS libraries loaded by numpy and SciPy, with the core type each chose."""
    from threadpoolctl import threadpool_info

    parts = []
    for lib in threadpool_info():
        if lib.get("user_api") != "blas":
            continue
        text = f"{lib.get('internal_api')} {lib.get('version')}"
        if lib.get("architecture"):
            text += f" {lib['architecture']}"
        parts.append(text)
    return ", ".join(sorted(set(parts))) or "none"


@functools.cache
def run_environment() -> dict[str, str | None]:
    """The environment of this process (computed once), as recorded with every run.

    Returns
    -------
    dict
        ``python``, ``platform``, ``cpu`` (model name), ``numpy_simd`` (the SIMD extensions
        numpy dispatches to), ``blas`` (library, version and core type) and the version of
        each of :data:`PACKAGES` (``None`` where not installed).
    """
    import numpy  # noqa: F401 - loaded first, so its BLAS is among the libraries listed

    env: dict[str, str | None] = {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu": _cpu_model(),
        "numpy_simd": _numpy_simd(),
        "blas": _blas(),
    }
    env.update({name: _version(name) for name in PACKAGES})
    return env


def environment_summary(env: dict[str, str | None] | None = None) -> str:
    """One line of :func:`run_environment` (a sweep's ``environment`` column), e.g.
    ``python 3.11.7 | numpy 2.4.6 | ... | cpu AMD EPYC | numpy_simd AVX2 ...``."""
    env = run_environment() if env is None else env
    order = ("python", *PACKAGES, "cpu", "numpy_simd", "blas", "platform")
    return " | ".join(f"{key} {env.get(key)}" for key in order if env.get(key) is not None)
