"""The package's shape: one-way imports between the subpackages (import-linter contracts in
pyproject.toml)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _lint_imports() -> list[str]:
    exe = shutil.which("lint-imports")
    if exe is not None:
        return [exe]
    code = "import sys; from importlinter.cli import lint_imports_command as c; sys.exit(c())"
    return [sys.executable, "-c", code]


def test_import_contracts_are_kept() -> None:
    proc = subprocess.run(
        [*_lint_imports(), "--no-cache", "--no-logo"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    n = len(declared["contracts"])
    assert n >= 1
    assert f"{n} kept, 0 broken" in proc.stdout, proc.stdout
