"""Deferred third-party submodules (:mod:`adoc_cvx.deferred_imports`): the run never executes
``ot.datasets`` (scipy.stats) or ``numpy.f2py``, and code that uses them gets the whole module."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from adoc_cvx.deferred_imports import defer_import


def _python(code: str, *, cwd: Path | None = None) -> list[str]:
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=cwd
    )
    assert done.returncode == 0, done.stderr
    return done.stdout.splitlines()


def test_a_run_executes_neither_pot_datasets_nor_f2py_and_both_load_when_used(
    tmp_path: Path,
) -> None:
    code = (
        "import sys\n"
        "from adoc_cvx.cli import main\n"
        f"main(['run', 'small', '--out', {str(tmp_path / 'run')!r}, '-q', '--set',"
        " 'output.figures=false', '--set', 'time.max_steps=3'])\n"
        "print('ot' in sys.modules)\n"  # the run imported POT (its first exact transport)
        "import ot, numpy\n"
        "print('ot.datasets' in sys.modules, 'scipy.stats' in sys.modules,"
        " 'make_1D_gauss' in vars(ot.datasets), 'run_main' in vars(numpy.f2py))\n"
        # first use runs the module's code in place: the same object, the whole module
        "datasets = ot.datasets\n"
        "g = ot.datasets.make_1D_gauss(5, 2.0, 1.0)\n"
        "print(sys.modules['ot.datasets'] is datasets, type(datasets).__name__,"
        " 'scipy.stats' in sys.modules, round(float(g.sum()), 12), int(g.argmax()))\n"
        "from numpy.f2py import run_main\n"
        "print(callable(run_main), type(numpy.f2py).__name__, hasattr(numpy.f2py, 'nope'))\n"
    )
    lines = _python(code)
    assert lines[-4:] == [
        "True",
        "True False False False",
        "True module True 1.0 2",
        "True module False",
    ]


def test_defer_import_refuses_what_it_cannot_defer() -> None:
    assert defer_import("numpy.linalg") is False  # imported already
    assert defer_import("no_such_package_here.sub") is False
    assert defer_import("numpy.no_such_submodule") is False
    with pytest.raises(ValueError, match="package.module"):
        defer_import("toplevel")
    with pytest.raises(ValueError, match="package.module"):
        defer_import("a.b.c")


def test_a_deferred_submodule_that_fails_is_imported_again_afterwards(tmp_path: Path) -> None:
    package = tmp_path / "pkg_fails"
    package.mkdir()
    (package / "__init__.py").write_text("from . import sub\n")
    (package / "sub.py").write_text(
        "import os\nif os.environ.get('FAIL') == '1':\n    raise RuntimeError('boom')\nVALUE = 7\n"
    )
    code = (
        "import os, sys\n"
        "from adoc_cvx.deferred_imports import defer_import\n"
        "print(defer_import('pkg_fails.sub'), defer_import('pkg_fails.sub'))\n"
        "import pkg_fails\n"  # its ``from . import sub`` binds the deferred module
        "print(type(pkg_fails.sub).__name__, 'VALUE' in vars(pkg_fails.sub))\n"
        "os.environ['FAIL'] = '1'\n"
        "try:\n"
        "    pkg_fails.sub.VALUE\n"
        "except RuntimeError as error:\n"
        "    print('raised', error, 'pkg_fails.sub' in sys.modules)\n"
        "os.environ['FAIL'] = '0'\n"
        "import importlib\n"
        "print(importlib.import_module('pkg_fails.sub').VALUE)\n"
    )
    assert _python(code, cwd=tmp_path) == [
        "True False",
        "_DeferredModule False",
        "raised boom False",
        "7",
    ]
