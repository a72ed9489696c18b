"""Reading measured data from CSV files: named numeric columns, one-line errors.

Lines that are blank or start with ``#`` are comments. The first other
line is the header (names are matched case-insensitively, in any order,
extra columns ignored). Errors name the file and the row (its line in the
file) or the column at fault.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

__all__ = ["read_columns"]


def read_columns(path: str | Path, names: tuple[str, ...], error: type[Exception]) -> dict[str, np.ndarray]:
    """The named columns of a CSV file as float arrays.

    Raises:
        error: the file is missing or empty, a column is missing, or a cell
            is not a finite number.
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    numbered = [(k, line) for k, line in enumerate(lines, start=1) if line.strip() and not line.lstrip().startswith("#")]
    if not numbered:
        raise error(f"{path}: empty file")
    rows = list(csv.reader(line for _, line in numbered))
    header = [h.strip().lower() for h in rows[0]]
    missing = [c for c in names if c not in header]
    if missing:
        raise error(f"{path}: missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
                    f"(header has: {', '.join(header)})")
    index = {c: header.index(c) for c in names}
    columns: dict[str, list[float]] = {c: [] for c in names}
    for (line_number, _), row in zip(numbered[1:], rows[1:]):
        for c, i in index.items():
            cell = row[i].strip() if i < len(row) else ""
            try:
                value = float(cell)
            except ValueError:
                raise error(f"{path}: row {line_number}, column {c}: not a number: {cell!r}") from None
            if not math.isfinite(value):
                raise error(f"{path}: row {line_number}, column {c}: not finite: {cell!r}")
            columns[c].append(value)
    return {c: np.array(v) for c, v in columns.items()}
