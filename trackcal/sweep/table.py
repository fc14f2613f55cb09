"""The results table of a sweep: one row per finished case, rebuilt from the case folders (never appended to)."""

from __future__ import annotations

import fnmatch
import io
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from trackcal.errors import TrackcalError
from trackcal.io.atomic import atomic_write_bytes, atomic_write_text
from trackcal.io.text import read_json
from trackcal.model.names import did_you_mean
from trackcal.sweep.expand import Case

__all__ = [
    "DONE_MARKER",
    "to_plain",
    "check_result",
    "case_row",
    "read_done",
    "build_table",
    "write_results",
    "metric_columns",
]


DONE_MARKER = "DONE"
"""The file a case folder gets last: a case has finished exactly when its folder holds it."""
_RESULT_KEYS = ("parameters", "calibration_cost", "metrics", "extra")


_REQUIRED_RESULT_KEYS = ("parameters", "calibration_cost", "metrics")


def to_plain(value: Any) -> Any:
    """JSON/YAML-safe copy: numpy scalars and arrays to Python numbers and lists."""
    if isinstance(value, dict):
        return {str(key): to_plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_plain(item) for item in value]
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        return to_plain(value.tolist())
    if hasattr(value, "item") and not isinstance(value, (str, bytes, int, float, bool)):
        return value.item()
    return value


def check_result(result: Any) -> dict[str, Any]:
    if not isinstance(result, dict):
        raise TypeError(f"the case runner must return a dict, got {type(result).__name__}")
    for key in result:
        if key not in _RESULT_KEYS:
            hint = did_you_mean(key, _RESULT_KEYS) or f" (known: {', '.join(_RESULT_KEYS)})"
            raise ValueError(f"the case runner returned an unknown key {key!r}{hint}")
    missing = [key for key in _REQUIRED_RESULT_KEYS if key not in result]
    if missing:
        raise ValueError(f"the case runner's result lacks {', '.join(missing)}")
    plain = to_plain(result)
    if not isinstance(plain["parameters"], dict) or not all(isinstance(v, dict) for v in plain["parameters"].values()):
        raise ValueError("result['parameters'] must map each rail to a mapping of parameter values")
    for column, value in _flatten_result(plain).items():
        if value is not None and not isinstance(value, (int, float, str, bool)):
            raise ValueError(f"result value {column} must be a number, text or None, got {type(value).__name__}")
    return plain


def _flatten(prefix: str, value: Any, into: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for key, item in value.items():
            _flatten(f"{prefix}.{key}" if prefix else str(key), item, into)
    elif isinstance(value, list):
        into[prefix] = json.dumps(value, separators=(",", ":"))
    else:
        into[prefix] = value


def _flatten_result(result: dict[str, Any]) -> dict[str, Any]:
    columns: dict[str, Any] = {}
    for rail, values in result["parameters"].items():
        _flatten(f"param.{rail}", values, columns)
    cost = result["calibration_cost"]
    if isinstance(cost, dict):
        _flatten("cost", cost, columns)
    else:
        columns["cost"] = cost
    _flatten("metric", result["metrics"], columns)
    _flatten("extra", result.get("extra") or {}, columns)
    return columns


def case_row(case: Case, stored: dict[str, Any]) -> dict[str, Any]:
    """One row of the results table: the case's inputs, its result, its wall time."""
    row: dict[str, Any] = {"case_id": case.case_id, "case_index": case.index, "seed": case.seed}
    for axis, value in case.axes.items():
        row[f"sweep.{axis}"] = value if not isinstance(value, (list, dict)) else json.dumps(value)
    config_columns: dict[str, Any] = {}
    _flatten("config", case.config, config_columns)
    row.update(config_columns)
    row.update(_flatten_result(stored["result"]))
    row["wall_time_s"] = stored["wall_time_s"]
    return row


def read_done(case_dir: Path) -> dict[str, Any] | None:
    """The stored result of a finished case folder, or None if unfinished or unreadable."""
    if not (case_dir / DONE_MARKER).is_file():
        return None
    try:
        return read_json(case_dir / "result.json")
    except (OSError, ValueError, TrackcalError):
        return None


def build_table(out_dir: str | Path, cases: Sequence[Case]) -> Any:
    """The results table (pandas DataFrame), rebuilt from the finished case folders.

    One row per finished case of ``cases``, in expansion order; other folders
    (cases of an earlier version of the experiment) are left out.
    """
    import pandas as pd

    cases_dir = Path(out_dir) / "cases"
    rows = []
    for case in cases:
        stored = read_done(cases_dir / case.case_id)
        if stored is not None:
            rows.append(case_row(case, stored))
    return pd.DataFrame(rows)


def write_results(table: Any, out_dir: str | Path) -> tuple[Path, Path]:
    """Write ``results.csv`` and ``results.parquet`` atomically.

    Returns
    -------
    (Path, Path)
        The CSV and the Parquet file.
    """
    out_dir = Path(out_dir)
    csv_path = atomic_write_text(out_dir / "results.csv", table.to_csv(index=False, lineterminator="\n"))
    buffer = io.BytesIO()
    table.to_parquet(buffer, index=False, engine="pyarrow")
    return csv_path, atomic_write_bytes(out_dir / "results.parquet", buffer.getvalue())


def metric_columns(table: Any, patterns: Sequence[str]) -> list[str]:
    """Numeric columns of ``table`` matching any of the shell ``patterns`` (case-insensitive)."""
    import pandas as pd

    columns = []
    for column in table.columns:
        if any(fnmatch.fnmatchcase(column.lower(), pattern.lower()) for pattern in patterns):
            if pd.api.types.is_numeric_dtype(table[column]) and not pd.api.types.is_bool_dtype(table[column]):
                columns.append(column)
    return columns
