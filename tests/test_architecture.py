"""The package's shape: one-way imports between the subpackages (import-linter contracts in
pyproject.toml)."""

from __future__ import annotations

import ast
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


MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 80


def _modules() -> list[Path]:
    modules = sorted((ROOT / "adoc_cvx").rglob("*.py"))
    if len(modules) < 20:
        raise RuntimeError(f"found only {len(modules)} modules under {ROOT / 'adoc_cvx'}")
    return modules


def _long_reason(lines: list[str], lineno: int) -> bool:
    """A ``# long: <reason>`` comment on the line above a definition (or its decorators)."""
    i = lineno - 2
    while i >= 0 and lines[i].lstrip().startswith("@"):
        i -= 1
    return i >= 0 and lines[i].strip().startswith("# long:") and len(lines[i].strip()) > 10


def test_modules_are_short() -> None:
    """No module over 600 lines: a topic that grows splits into private modules."""
    long = {
        str(p.relative_to(ROOT)): n
        for p in _modules()
        if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES
    }
    assert not long, f"modules over {MAX_MODULE_LINES} lines: {long}"


def test_functions_are_short_or_say_why() -> None:
    """No function over 80 lines unless a ``# long: <reason>`` comment stands above it."""
    offenders = []
    for path in _modules():
        text = path.read_text()
        lines = text.splitlines()
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES and not _long_reason(lines, first):
                    offenders.append(
                        f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({length})"
                    )
    assert not offenders, "functions over 80 lines without a '# long:' reason:\n" + "\n".join(
        offenders
    )
