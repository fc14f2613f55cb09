"""The toolkit's outputs: ``profile.csv`` and ``defects.csv`` (section "What the toolkit writes" of the run format).

Written atomically (:mod:`trackcal.io.atomic`) in the number format of
:mod:`trackcal.io.csv_table`; read back with the same strictness as a run.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from trackcal.errors import InputError
from trackcal.io.atomic import atomic_write_text
from trackcal.model.rails import RAILS
from trackcal.io.csv_table import FLOAT_FORMAT, as_1d, csv_text, read_header, require_columns

__all__ = [
    "PROFILE_COLUMNS",
    "DEFECT_COLUMNS",
    "DEFECT_KINDS",
    "write_profile_csv",
    "write_defects_csv",
    "read_profile_csv",
    "read_defects_csv",
]


PROFILE_COLUMNS = ("milepost_m", "z_left_mm", "z_right_mm")


DEFECT_COLUMNS = ("rail", "kind", "start_m", "end_m", "peak_milepost_m", "value_mm", "limit_mm")


DEFECT_KINDS = ("difference", "variation")


def write_profile_csv(
    path: str | Path,
    milepost_m: np.ndarray,
    z_left_mm: np.ndarray | None,
    z_right_mm: np.ndarray | None,
) -> Path:
    """Write profile.csv (milepost_m, z_left_mm, z_right_mm) atomically.

    Both rail columns are always written; a rail without a profile (no
    channel on it: pass None) or a point without an estimate is ``NaN``.

    Parameters
    ----------
    path
        Destination file; its folder must exist.
    milepost_m
        Uniform milepost grid [m], finite and strictly monotonic.
    z_left_mm, z_right_mm
        Vertical profile of each rail [mm], positive up, or None.

    Returns
    -------
    Path
        ``path``.
    """
    milepost = as_1d(milepost_m, "milepost_m")
    if milepost.size and not np.all(np.isfinite(milepost)):
        raise ValueError("milepost_m must be finite")
    steps = np.diff(milepost)
    if steps.size and not (np.all(steps > 0) or np.all(steps < 0)):
        raise ValueError("milepost_m must be strictly monotonic")
    if steps.size > 1 and np.max(np.abs(steps - steps[0])) > 1e-6 * abs(steps[0]):
        raise ValueError("milepost_m must be a uniform grid (profile.csv, run-format.md)")
    columns = [milepost]
    for name, values in (("z_left_mm", z_left_mm), ("z_right_mm", z_right_mm)):
        if values is None:
            columns.append(np.full(milepost.size, np.nan))
            continue
        array = as_1d(values, name)
        if array.size != milepost.size:
            raise ValueError(f"{name} has {array.size} values but milepost_m has {milepost.size}")
        if np.any(np.isinf(array)):
            raise ValueError(f"{name} has infinite values")
        columns.append(array)
    return atomic_write_text(path, csv_text(PROFILE_COLUMNS, columns))


def write_defects_csv(path: str | Path, defects: Iterable[Any]) -> Path:
    """Write defects.csv atomically.

    Parameters
    ----------
    path
        Destination file; its folder must exist.
    defects
        Objects or mappings with ``rail`` ('left' | 'right'), ``kind``
        ('difference' | 'variation'), ``start_m``, ``end_m``,
        ``peak_milepost_m``, ``value_mm``, ``limit_mm`` (finite numbers).
        Other attributes or keys are ignored. The header is written even
        when there are no defects. Rows are written in the given order.

    Returns
    -------
    Path
        ``path``.
    """
    lines = [",".join(DEFECT_COLUMNS)]
    for number, defect in enumerate(defects, start=1):
        fields = {}
        for column in DEFECT_COLUMNS:
            if isinstance(defect, Mapping):
                if column not in defect:
                    raise ValueError(f"defect {number} has no {column!r} (keys: {', '.join(map(str, defect))})")
                fields[column] = defect[column]
            else:
                if not hasattr(defect, column):
                    raise ValueError(f"defect {number} ({type(defect).__name__}) has no attribute {column!r}")
                fields[column] = getattr(defect, column)
        if fields["rail"] not in RAILS:
            raise ValueError(f"defect {number}: rail must be 'left' or 'right', got {fields['rail']!r}")
        if fields["kind"] not in DEFECT_KINDS:
            raise ValueError(f"defect {number}: kind must be 'difference' or 'variation', got {fields['kind']!r}")
        cells = [fields["rail"], fields["kind"]]
        for column in DEFECT_COLUMNS[2:]:
            value = float(fields[column])
            if not math.isfinite(value):
                raise ValueError(f"defect {number}: {column} must be finite, got {value!r}")
            cells.append(FLOAT_FORMAT % value)
        lines.append(",".join(cells))
    return atomic_write_text(path, "\n".join(lines) + "\n")


def read_profile_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read a profile.csv written by :func:`write_profile_csv`.

    Returns
    -------
    milepost_m, z_left_mm, z_right_mm : numpy.ndarray
        [m], [mm], [mm]; NaN where the file has NaN (or an empty cell).
    """
    path = Path(path)
    header = read_header(path)
    require_columns(path, header, PROFILE_COLUMNS, "profile.csv holds milepost_m, z_left_mm, z_right_mm")
    frame = pd.read_csv(path, engine="c", encoding="utf-8-sig", low_memory=False)
    arrays = []
    for column in PROFILE_COLUMNS:
        numbers = pd.to_numeric(frame[column], errors="coerce").to_numpy(dtype=np.float64)
        bad = np.flatnonzero(np.isnan(numbers) & frame[column].notna().to_numpy())
        if bad.size:
            raise InputError(path, f"value of column {column!r} is not a number", column=column, row=int(bad[0]) + 1)
        arrays.append(numbers)
    if not np.all(np.isfinite(arrays[0])):
        row = int(np.flatnonzero(~np.isfinite(arrays[0]))[0]) + 1
        raise InputError(path, "milepost_m must be finite", column="milepost_m", row=row)
    return arrays[0], arrays[1], arrays[2]


def read_defects_csv(path: str | Path) -> list[dict[str, Any]]:
    """Read a defects.csv: one dict per row with the :data:`DEFECT_COLUMNS` (numbers as float)."""
    path = Path(path)
    header = read_header(path)
    require_columns(path, header, DEFECT_COLUMNS, "defects.csv holds " + ", ".join(DEFECT_COLUMNS))
    with open(path, encoding="utf-8-sig", newline="") as stream:
        rows = list(csv.DictReader(stream))
    defects = []
    for number, row in enumerate(rows, start=1):
        defect: dict[str, Any] = {}
        for column, allowed in (("rail", RAILS), ("kind", DEFECT_KINDS)):
            if row[column] not in allowed:
                raise InputError(
                    path, f"{column} must be {' or '.join(allowed)}, got {row[column]!r}", column=column, row=number
                )
            defect[column] = row[column]
        for column in DEFECT_COLUMNS[2:]:
            try:
                defect[column] = float(row[column])
            except (TypeError, ValueError):
                raise InputError(path, f"value {row[column]!r} is not a number", column=column, row=number) from None
        defects.append(defect)
    return defects
