"""The CSV tables of the run format: strict reading of a header and numeric columns, writing with ``'%.12g'``.

Reading: every defect raises one :class:`trackcal.errors.InputError` naming
the file, the column and the 1-based data row (the header is row 0).
Tolerated: a UTF-8 byte-order mark, CRLF line ends, spaces around header
names, empty lines at the end. Rejected: duplicate columns, rows with more
fields than the header, empty cells (also blank lines inside the table),
'True'/'False' cells.

Writing: every float with ``'%.12g'`` (12 significant digits, Python's own
formatting, so the bytes are the same on every platform); the relative
rounding is at most 5e-13. A value read from a file with at most 12
significant digits is written back exactly as it was, so read -> write ->
read is lossless for such files and write -> read -> write is
byte-identical. Missing values are written ``NaN``; lines end with ``\\n``;
files are UTF-8.
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from trackcal.errors import InputError
from trackcal.model.names import did_you_mean

__all__ = [
    "FLOAT_FORMAT",
    "read_header",
    "read_columns",
    "finite_column",
    "require_columns",
    "check_strictly_increasing",
    "format_number",
    "name_list",
    "folder_listing",
    "csv_text",
    "format_cell",
    "csv_field",
    "as_1d",
    "column_name_problem",
]


#: printf format of every float written.
FLOAT_FORMAT = "%.12g"


_NAN_SPELLINGS = {"nan", "-nan", "+nan", "na", "n/a", "null", "none"}


def read_header(path: Path) -> list[str]:
    if not path.is_file():
        raise InputError(path, f"{path.name} is missing (files present: {folder_listing(path.parent)})")
    try:
        with open(path, encoding="utf-8-sig", newline="") as stream:
            line = stream.readline()
    except UnicodeDecodeError as error:
        raise InputError(path, f"not UTF-8 text ({error.reason} at byte {error.start})", row=0) from None
    if not line.strip():
        raise InputError(path, f"{path.name} is empty: the first line must be the header of column names", row=0)
    header = [name.strip() for name in next(csv.reader([line]))]
    for position, name in enumerate(header, start=1):
        if not name:
            raise InputError(
                path,
                f"column {position} of the header has no name (a trailing comma?); header: {line.strip()!r}",
                row=0,
            )
    duplicates = sorted({name for name in header if header.count(name) > 1})
    if duplicates:
        raise InputError(
            path, f"column {duplicates[0]!r} appears more than once in the header", column=duplicates[0], row=0
        )
    return header


def read_columns(path: Path, header: list[str], wanted: list[str]) -> dict[str, np.ndarray]:
    """Read ``wanted`` columns as finite float64 arrays; the first bad cell raises InputError."""
    try:
        frame = pd.read_csv(
            path,
            engine="c",
            header=0,
            names=header,  # all columns: with usecols pandas would not notice rows with too many fields
            na_filter=False,  # keep 'nan' and empty cells as text so that they can be told apart
            skip_blank_lines=False,  # keep row numbers equal to line numbers - 1
            encoding="utf-8-sig",
            low_memory=False,  # one dtype per column (chunked parsing may mix floats and text)
        )
    except pd.errors.ParserError as error:
        match = re.search(r"Expected (\d+) fields in line (\d+), saw (\d+)", str(error))
        if match:
            expected, line, saw = (int(g) for g in match.groups())
            raise InputError(
                path, f"line {line} has {saw} fields but the header has {expected}", row=line - 1
            ) from None
        raise InputError(path, f"cannot be read as CSV: {error}") from None
    except UnicodeDecodeError as error:
        raise InputError(path, f"not UTF-8 text ({error.reason} at byte {error.start})") from None
    frame = _drop_trailing_blank_rows(frame, wanted)
    return {column: finite_column(path, column, frame[column]) for column in wanted}


def _drop_trailing_blank_rows(frame: pd.DataFrame, columns: list[str]) -> pd.DataFrame:
    # Empty lines at the end of a file are harmless; inside it they are reported as empty cells.
    if len(frame) == 0 or any(pd.api.types.is_numeric_dtype(frame[c]) for c in columns):
        return frame
    blank = np.ones(len(frame), dtype=bool)
    for column in columns:
        blank &= frame[column].astype(str).str.strip().to_numpy() == ""
    last = len(frame)
    while last > 0 and blank[last - 1]:
        last -= 1
    return frame.iloc[:last]


def finite_column(path: Path, column: str, series: pd.Series) -> np.ndarray:
    if pd.api.types.is_bool_dtype(series):  # 'True'/'False' cells: text, not 1/0
        text = series.astype(str).to_numpy()
        values = np.full(len(series), np.nan)
    elif pd.api.types.is_numeric_dtype(series):
        values = series.to_numpy(dtype=np.float64)
        text = None
    else:
        text = series.astype(str).to_numpy()
        values = pd.to_numeric(series, errors="coerce").to_numpy(dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size == 0:
        return values
    index = int(bad[0])
    row = index + 1
    line = f"data row {row} (line {row + 1} of the file)"
    value = values[index]
    cell = text[index].strip() if text is not None else None
    if cell is not None and cell == "":
        problem = "is empty"
    elif np.isinf(value):
        problem = f"is infinite ({cell or format_number(value)})"
    elif cell is not None and cell.lower() not in _NAN_SPELLINGS:
        problem = f"is not a number: {cell!r}"
    else:
        problem = f"is NaN ({cell or 'nan'})"
    raise InputError(
        path,
        f"value of column {column!r} at {line} {problem}; every value must be a finite number",
        column=column,
        row=row,
    )


def require_columns(path: Path, header: list[str], required: Sequence[str], needs: str) -> None:
    for column in required:
        if column not in header:
            raise InputError(
                path,
                f"column {column!r} missing from {path.name}; {needs}; columns present: {name_list(header)}"
                f"{did_you_mean(column, [c for c in header if c not in required], cutoff=0.5)}",
                column=column,
            )


def check_strictly_increasing(path: Path, values: np.ndarray, column: str, what: str) -> None:
    bad = np.flatnonzero(np.diff(values) <= 0)
    if bad.size:
        index = int(bad[0]) + 1
        raise InputError(
            path,
            f"{what} does not increase: {column} = {format_number(values[index])} at data row {index + 1} "
            f"follows {column} = {format_number(values[index - 1])} at data row {index}",
            column=column,
            row=index + 1,
        )


def format_number(number: Any) -> str:
    return f"{float(number):.12g}"


def name_list(header: Sequence[str], limit: int = 20) -> str:
    shown = ", ".join(header[:limit])
    return shown + (f", ... ({len(header)} in all)" if len(header) > limit else "")


def folder_listing(folder: Path) -> str:
    try:
        names = sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))
    except OSError:
        return "none"
    return ", ".join(names) if names else "none"


def csv_text(header: Sequence[str], columns: Sequence[Any], *, finite: bool = False) -> str:
    """The CSV text of a table given by columns: the toolkit's one CSV writer.

    Parameters
    ----------
    header
        Column names.
    columns
        One sequence per column, all of one length. Numbers are written with
        :data:`FLOAT_FORMAT` (``NaN`` where missing); a column of text or of
        booleans (a list of ``str``/``bool``, or an array of that type) makes
        the table one of cells (:func:`format_cell`: text as it is, quoted
        where it needs to be, ``true``/``false``, integers by their digits).
    finite
        Refuse a non-finite number (ValueError naming the column and the index).

    Returns
    -------
    str
        Header and rows, each line ending with ``\\n``.
    """
    if any(_is_cell_column(column) for column in columns):
        return _cell_table_text(header, columns, finite=finite)
    arrays = [as_1d(column, name) for name, column in zip(header, columns)]
    sizes = {array.size for array in arrays}
    if len(sizes) > 1:
        raise ValueError(f"columns {', '.join(header)} differ in length: {[a.size for a in arrays]}")
    if finite:
        for name, array in zip(header, arrays):
            if not np.all(np.isfinite(array)):
                raise ValueError(
                    f"column {name} has non-finite values at index {int(np.flatnonzero(~np.isfinite(array))[0])}"
                )
    body = _formatted_rows(arrays)
    if not finite:
        body = body.replace("nan", "NaN")  # cells hold numbers only, so 'nan' is always a whole cell
    return ",".join(header) + "\n" + (body + "\n" if body else "")


def _is_cell_column(column: Any) -> bool:
    return np.asarray(column).dtype.kind in "bUSO" and len(column) > 0


def format_cell(value: Any) -> str:
    """One cell of a CSV table: ``true``/``false``, text
    (:func:`csv_field`), an integer's digits, a float by ``FLOAT_FORMAT``."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, str):
        return csv_field(value)
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    number = float(value)
    return "NaN" if math.isnan(number) else FLOAT_FORMAT % number


def csv_field(text: str) -> str:
    """``text`` as a CSV field: in double quotes
    (inner ones doubled) where it holds a comma, a quote or a line break."""
    return '"' + text.replace('"', '""') + '"' if any(character in text for character in ',"\r\n') else text


def _cell_table_text(header: Sequence[str], columns: Sequence[Any], *, finite: bool) -> str:
    sizes = {len(column) for column in columns}
    if len(sizes) > 1:
        raise ValueError(f"columns {', '.join(header)} differ in length: {[len(column) for column in columns]}")
    if finite:
        for name, column in zip(header, columns):
            for index, value in enumerate(column):
                if isinstance(value, (float, np.floating)) and not math.isfinite(value):
                    raise ValueError(f"column {name} has non-finite values at index {index}")
    rows = [",".join(format_cell(value) for value in row) for row in zip(*columns)]
    return ",".join(header) + "\n" + "".join(row + "\n" for row in rows)


#: Rows formatted by one ``%`` operation: a format of this many rows applied to their values at once.
_ROWS_PER_FORMAT = 4096


def _formatted_rows(arrays: Sequence[np.ndarray]) -> str:
    """The rows of the columns, each with ``FLOAT_FORMAT`` and commas, joined by newlines (no final newline).

    The same bytes as formatting row by row (the same ``%`` conversions),
    but one ``%`` operation per block of rows instead of per row: measured
    20 % less time for a 28 000-row profile.
    """
    if not arrays or arrays[0].size == 0:
        return ""
    row_format = ",".join([FLOAT_FORMAT] * len(arrays))
    table = np.column_stack(arrays)
    full_block = "\n".join([row_format] * _ROWS_PER_FORMAT)
    blocks = []
    for start in range(0, table.shape[0], _ROWS_PER_FORMAT):
        rows = table[start : start + _ROWS_PER_FORMAT]
        block_format = full_block if rows.shape[0] == _ROWS_PER_FORMAT else "\n".join([row_format] * rows.shape[0])
        blocks.append(block_format % tuple(rows.ravel().tolist()))
    return "\n".join(blocks)


def as_1d(values: Any, name: str) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64)
    if array.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {array.shape}")
    return array


def column_name_problem(name: Any) -> str | None:
    """Why ``name`` cannot be a CSV column name of the format (None if it can)."""
    if not isinstance(name, str):
        return f"it must be text, not {type(name).__name__}"
    if not name.strip():
        return "it is empty"
    if name != name.strip():
        return "it has leading or trailing spaces"
    if any(character in name for character in ',"\r\n'):
        return "it contains a comma, a double quote or a line break"
    return None
