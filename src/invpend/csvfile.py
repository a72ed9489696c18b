"""Reading measured data from CSV files: named numeric columns, one-line errors.

Lines that are blank or start with ``#`` are comments. The first other
line is the header (names are matched case-insensitively, in any order,
extra columns ignored; a name may carry its unit, ``voltage [V]``, which
must then be the SI unit the column is read in). Errors name the file and
the line at fault (its physical line in the file, counting comments and the
header, from 1) or the column. A file that is not text (invalid UTF-8, NUL bytes: a PNG, a
spreadsheet) is refused with one line.
"""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import numpy as np

from invpend.params import parse_number

__all__ = ["read_columns"]


def _line_of(data: bytes, offset: int) -> int:
    """The line (from 1) of the byte at ``offset``."""
    return data.count(b"\n", 0, offset) + 1


def read_columns(path: str | Path, units: dict[str, str | tuple[str, ...]], error: type[Exception], *,
                 limits: dict[str, float] | None = None, line_numbers: bool = False):
    """The named columns of a CSV file as float arrays (``units``: each column's name and SI unit, or the
    units it may be written in; ``limits``: the largest magnitude a reading of a column can have, in its
    unit, beyond which a cell is a typing or logging mistake: 1e300 A is no current).

    With ``line_numbers``, returns ``(columns, lines)``: ``lines[k]`` is the
    line of the file that holds data row k.

    Raises:
        error: the file is missing, unreadable, not text or empty, a column
            is missing, or a cell is not a finite number or is beyond its column's limit.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except IsADirectoryError:
        raise error(f"{path}: is a folder, not a CSV file") from None
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror}") from None
    if b"\0" in data:
        raise error(f"{path}: line {_line_of(data, data.index(0))}: a NUL byte; not a text (CSV) file")
    data = data.removeprefix(b"\xef\xbb\xbf")  # a UTF-8 byte-order mark, as spreadsheets write, is allowed
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: line {_line_of(data, exc.start)}: not UTF-8 text (byte 0x{data[exc.start]:02x}); "
                    "expected a CSV file") from None
    lines = text.splitlines()
    numbered = [(k, line) for k, line in enumerate(lines, start=1) if line.strip() and not line.lstrip().startswith("#")]
    if not numbered:
        raise error(f"{path}: empty file")
    try:
        rows = list(csv.reader(line for _, line in numbered))
    except csv.Error as exc:
        raise error(f"{path}: not a readable CSV file: {exc}") from None
    names = tuple(units)
    written = [h.strip() for h in rows[0]]
    split = [re.fullmatch(r"(.*?)\s*(?:\[(.*)\])?", h) for h in written]
    header = [m.group(1).lower() for m in split]  # matched without case; quoted as written
    for m, cell in zip(split, written):
        name, unit = m.group(1).lower(), m.group(2)
        accepted = (units[name],) if isinstance(units.get(name), str) else units.get(name, ())
        if name in units and unit is not None and unit.strip() not in accepted:
            raise error(f"{path}: column {cell!r}: give {name} in {' or '.join(accepted)}, not {unit.strip()}")
    missing = [c for c in names if c not in header]
    if missing:
        raise error(f"{path}: missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
                    f"(header has: {', '.join(written)})")
    index = {c: header.index(c) for c in names}
    columns: dict[str, list[float]] = {c: [] for c in names}
    for (line_number, _), row in zip(numbered[1:], rows[1:]):
        if len(row) > len(written) and any(cell.strip() for cell in row[len(written):]):
            raise error(f"{path}: line {line_number}: {len(row)} cells, the header has {len(written)} "
                        "(a shifted row?)")
        for c, i in index.items():
            cell = row[i].strip() if i < len(row) else ""
            try:
                value = parse_number(cell)
            except ValueError:
                raise error(f"{path}: line {line_number}, column {c}: not a number: {cell!r}") from None
            if not math.isfinite(value):
                raise error(f"{path}: line {line_number}, column {c}: not finite: {cell!r}")
            limit = (limits or {}).get(c)
            if limit is not None and abs(value) > limit:
                unit = split[i].group(2) or (units[c] if isinstance(units[c], str) else units[c][0])  # as the header says
                raise error(f"{path}: line {line_number}, column {c}: must be in [{-limit:g}, {limit:g}]"
                            f"{' ' + unit.strip() if unit.strip() != '-' else ''}, got {value:g}")
            columns[c].append(value)
    arrays = {c: np.array(v) for c, v in columns.items()}
    return (arrays, [k for k, _ in numbered[1:]]) if line_numbers else arrays
