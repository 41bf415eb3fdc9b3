"""The results table of a sweep: one row per cell, in ``DIR/results.parquet`` and
``DIR/results.csv``.

Both files are rewritten whole, each atomically (a temporary file moved into place), every
time a row arrives, so a reader never sees a half-written table. Column types are chosen
from the values so that Parquet can hold them: integers with gaps become nullable integers
(``Int64``), a column mixing kinds (e.g. a ``set`` value that is a number in one cell and a
string in another) is stored as text.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from adoc_cvx.io import atomic_write

__all__ = ["ResultsTable", "read_results", "RESULTS_PARQUET", "RESULTS_CSV"]

RESULTS_PARQUET = "results.parquet"
RESULTS_CSV = "results.csv"


def _missing(value: Any) -> bool:
    if value is None:
        return True
    if isinstance(value, float | np.floating):
        return math.isnan(value)
    import pandas as pd

    return value is pd.NA


def _column(values: list[Any]):
    """A pandas Series of a dtype that holds ``values`` (missing: None, NaN or NA)."""
    import pandas as pd

    present = [v for v in values if not _missing(v)]
    if not present:
        return pd.Series([None] * len(values), dtype="object")
    flags = [isinstance(v, bool | np.bool_) for v in present]
    if all(flags):
        return pd.Series(values, dtype="boolean")
    numbers = [isinstance(v, int | float | np.integer | np.floating) for v in present]
    if all(numbers) and not any(flags):
        if all(isinstance(v, int | np.integer) for v in present):
            return pd.Series([None if _missing(v) else int(v) for v in values], dtype="Int64")
        return pd.Series([np.nan if _missing(v) else float(v) for v in values], dtype="float64")
    text = [None if _missing(v) else v if isinstance(v, str) else _text(v) for v in values]
    return pd.Series(text)  # the string dtype of the pandas version


def _text(value: Any) -> str:
    """A value of a mixed column as text: JSON for lists and mappings (``set`` values)."""
    if isinstance(value, Mapping | list | tuple):
        return json.dumps(value, sort_keys=True, default=str)
    return str(value)


def _frame(rows: Sequence[Mapping[str, Any]]):
    import pandas as pd

    columns: dict[str, None] = {}
    for row in rows:
        columns.update(dict.fromkeys(row))
    data = {name: _column([row.get(name) for row in rows]) for name in columns}
    return pd.DataFrame(data, columns=list(columns))


def read_results(out_dir: str | os.PathLike):
    """The results table of a sweep directory as a pandas DataFrame.

    Raises
    ------
    FileNotFoundError
        If ``out_dir`` holds no ``results.parquet``.
    """
    import pandas as pd

    path = Path(out_dir) / RESULTS_PARQUET
    if not path.is_file():
        raise FileNotFoundError(f"no sweep results table {str(path)!r}")
    return pd.read_parquet(path)


class ResultsTable:
    """The rows of a sweep by ``cell_id``, written to disk after every change.

    Parameters
    ----------
    out_dir : path
        The sweep directory; rows of an existing table there are loaded.
    order : sequence of str
        Cell ids in the order of the sweep's product; rows are written in that order, rows
        of other cells (from an earlier sweep in the same directory) after them.
    """

    def __init__(self, out_dir: str | os.PathLike, order: Sequence[str] = ()) -> None:
        self.out_dir = Path(out_dir)
        self._order = {cell_id: i for i, cell_id in enumerate(order)}
        self._rows: dict[str, dict[str, Any]] = {}
        if (self.out_dir / RESULTS_PARQUET).is_file():
            for row in read_results(self.out_dir).to_dict("records"):
                self._rows[str(row["cell_id"])] = row

    def __contains__(self, cell_id: object) -> bool:
        return cell_id in self._rows

    def __len__(self) -> int:
        return len(self._rows)

    def row(self, cell_id: str) -> dict[str, Any]:
        return self._rows[cell_id]

    def add(self, row: Mapping[str, Any]) -> None:
        """Add or replace the row of ``row["cell_id"]`` and rewrite both files."""
        self._rows[str(row["cell_id"])] = dict(row)
        self.write()

    def frame(self):
        """The table as a pandas DataFrame, in product order."""
        rows = sorted(
            self._rows.values(), key=lambda r: self._order.get(r["cell_id"], len(self._order))
        )
        return _frame(rows)

    def write(self) -> None:
        """Rewrite ``results.parquet`` and ``results.csv``, each atomically."""
        frame = self.frame()
        with atomic_write(self.out_dir / RESULTS_PARQUET, "wb") as handle:
            frame.to_parquet(handle, index=False)
        with atomic_write(self.out_dir / RESULTS_CSV, "w") as handle:
            frame.to_csv(handle, index=False)
