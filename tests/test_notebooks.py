"""Execute every notebook in ``notebooks/`` at its small size, so the notebooks cannot rot.

Each notebook reads ``ADOC_NOTEBOOK_SMALL`` in its first code cell; the test sets it to ``1``
and runs the notebook top to bottom with nbclient, failing on any exception in any cell.

The kernel is always the interpreter running the tests: a private kernel spec is written
with :func:`ipykernel.kernelspec.write_kernel_spec` (its ``argv`` starts with
``sys.executable``) into a temporary directory, and the kernel manager looks only there. So
a fresh virtual environment needs no ``python -m ipykernel install``, and a ``python3``
kernel spec registered for another interpreter (``~/.local/share/jupyter/kernels``) cannot be
picked up by mistake. An extra cell appended to the executed copy prints the kernel's
``sys.executable`` and ``ADOC_NOTEBOOK_SMALL`` to prove both.

The committed notebooks must carry no outputs and stay small (checked on the files).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import nbformat
import pytest
from ipykernel.kernelspec import write_kernel_spec
from jupyter_client.kernelspec import KernelSpecManager
from jupyter_client.manager import AsyncKernelManager
from nbclient import NotebookClient

NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"

#: notebook -> the least number of figures (PNG outputs) it must display
NOTEBOOKS = {
    "01_quickstart.ipynb": 4,
    "02_solver_swap.ipynb": 3,
    "03_table1.ipynb": 2,
    "04_custom_scenario.ipynb": 3,
}
MAX_BYTES = 200_000
CELL_TIMEOUT_S = 300
KERNEL_NAME = "python3"
SMALL_SWITCH = 'ADOC_NOTEBOOK_SMALL = os.environ.get("ADOC_NOTEBOOK_SMALL", "0") == "1"'
PROBE_TAG = "ADOC-PROBE:"


def _code_cells(nb: nbformat.NotebookNode) -> list[nbformat.NotebookNode]:
    return [cell for cell in nb.cells if cell.cell_type == "code"]


def test_notebook_directory_holds_exactly_the_tested_notebooks() -> None:
    assert sorted(p.name for p in NOTEBOOK_DIR.glob("*.ipynb")) == sorted(NOTEBOOKS)


@pytest.mark.parametrize("name", sorted(NOTEBOOKS))
def test_committed_notebook_is_small_and_has_no_outputs(name: str) -> None:
    path = NOTEBOOK_DIR / name
    assert path.stat().st_size < MAX_BYTES, f"{name} is {path.stat().st_size} bytes"
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    cells = _code_cells(nb)
    dirty = [i for i, c in enumerate(cells) if c.outputs or c.execution_count is not None]
    assert not dirty, f"{name}: code cells {dirty} carry outputs or execution counts"
    assert SMALL_SWITCH in cells[0].source, f"{name}: first code cell must read the small switch"
    assert nb.metadata.kernelspec.name == KERNEL_NAME


@pytest.fixture(scope="module")
def kernel_spec_manager(tmp_path_factory: pytest.TempPathFactory) -> KernelSpecManager:
    """A kernel spec manager that knows one kernel: this interpreter's ipykernel."""
    kernels = tmp_path_factory.mktemp("kernels")
    write_kernel_spec(kernels / KERNEL_NAME)
    spec = json.loads((kernels / KERNEL_NAME / "kernel.json").read_text())
    assert spec["argv"][0] == sys.executable
    return KernelSpecManager(kernel_dirs=[str(kernels)])


def _probe_cell() -> nbformat.NotebookNode:
    return nbformat.v4.new_code_cell(
        f"import sys\nprint({PROBE_TAG!r}, sys.executable, ADOC_NOTEBOOK_SMALL, sep='|')"
    )


def _stream_text(cell: nbformat.NotebookNode) -> str:
    return "".join(o.get("text", "") for o in cell.outputs if o.output_type == "stream")


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(NOTEBOOKS))
def test_notebook_executes_at_small_size(
    name: str,
    kernel_spec_manager: KernelSpecManager,
    monkeypatch: pytest.MonkeyPatch,
    tmp_path: Path,
) -> None:
    monkeypatch.setenv("ADOC_NOTEBOOK_SMALL", "1")  # the kernel inherits the environment
    nb = nbformat.read(NOTEBOOK_DIR / name, as_version=4)
    nb.cells.append(_probe_cell())
    km = AsyncKernelManager(kernel_name=KERNEL_NAME, kernel_spec_manager=kernel_spec_manager)
    client = NotebookClient(
        nb,
        km=km,
        kernel_name=KERNEL_NAME,
        timeout=CELL_TIMEOUT_S,
        startup_timeout=120,
        allow_errors=False,  # CellExecutionError on the first failing cell
        resources={"metadata": {"path": str(tmp_path)}},  # cwd: files land in tmp_path
    )
    client.execute()

    cells = _code_cells(nb)
    errors = [o for c in cells for o in c.outputs if o.output_type == "error"]
    assert not errors
    probe = _stream_text(cells[-1]).strip().split("|")
    assert probe[0] == PROBE_TAG
    assert os.path.realpath(probe[1]) == os.path.realpath(sys.executable)
    assert probe[2] == "True", "the notebook did not switch to its small size"
    figures = sum(
        "image/png" in o.get("data", {})
        for c in cells
        for o in c.outputs
        if o.output_type in ("display_data", "execute_result")
    )
    assert figures >= NOTEBOOKS[name], f"{name} displayed {figures} figures"
