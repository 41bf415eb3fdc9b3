"""Every run records what it was computed with (docs/decisions.md, "every run records its
environment"): the versions, the CPU, numpy's SIMD kernels and the BLAS core type, checked
against the packages' own reports."""

from __future__ import annotations

import json
import platform

import numpy as np
import pytest
import scipy

from adoc_cvx.api import run
from adoc_cvx.io import METRICS_FILE
from adoc_cvx.sim import environment_summary, run_environment
from adoc_cvx.sim.environment import PACKAGES


def test_the_versions_are_those_the_packages_report() -> None:
    env = run_environment()
    assert env["python"] == platform.python_version()
    assert env["numpy"] == np.__version__
    assert env["scipy"] == scipy.__version__
    import cvxpy
    import networkx

    assert env["cvxpy"] == cvxpy.__version__
    assert env["networkx"] == networkx.__version__
    assert set(PACKAGES) <= set(env)


def test_numpy_simd_lists_what_numpy_itself_reports(capsys) -> None:
    """``np.show_runtime()`` prints the SIMD extensions found on this CPU; the record names
    exactly those."""
    np.show_runtime()
    printed = capsys.readouterr().out
    if "'found'" not in printed:
        pytest.skip("this numpy's show_runtime() prints no 'found' list")
    found_block = printed.split("'found'", 1)[1].split("]", 1)[0]
    found = {token.strip(" '\"[\n,:") for token in found_block.split(",")}
    found.discard("")
    recorded = set(run_environment()["numpy_simd"].split()) - {"none"}
    assert recorded == found


def test_blas_names_the_library_numpy_was_built_with() -> None:
    built = np.show_config(mode="dicts")["Build Dependencies"]["blas"]["name"].lower()
    recorded = run_environment()["blas"].lower()
    # e.g. "scipy-openblas" built, "openblas 0.3.31 Haswell" loaded; "mkl-sdl" and "mkl ..."
    assert any(part in recorded for part in built.split("-") if len(part) > 2), (built, recorded)


def test_the_summary_holds_every_recorded_value_in_one_line() -> None:
    env = run_environment()
    line = environment_summary()
    assert "\n" not in line
    for key, value in env.items():
        if value is not None:
            assert f"{key} {value}" in line, key
    # a value the environment lacks is left out, not written as None
    without = environment_summary({**env, "pot": None})
    assert " | pot " not in without and "None" not in without
    assert without.count(" | ") == line.count(" | ") - (env["pot"] is not None)


@pytest.mark.slow
def test_metrics_json_and_a_sweep_row_carry_the_environment(tmp_path) -> None:
    from adoc_cvx.config import load_config, with_overrides
    from adoc_cvx.sweep.runner import run_cell

    result = run("small", solver="emd", robots=10)
    result.save(tmp_path / "run", figures=False)
    saved = json.loads((tmp_path / "run" / METRICS_FILE).read_text())
    assert saved["environment"] == run_environment()
    config = with_overrides(load_config("small"), solver="emd", robots=10)
    row = run_cell(config, {"cell_id": "c"}, str(tmp_path / "cell"))
    assert row["environment"] == environment_summary()
