"""Checks of a line map file before anything is read from it: header, SQLite integrity, schema, every row's contents.

The hash chain (:mod:`trackcal.linemap.store`) finds a row edited by hand;
these checks make a file that is not a sound map, or a row edited and
re-hashed, one :class:`trackcal.linemap.schema.MapFileError` naming the
file (and the row and column), never an exception deep inside the fusion.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path
from typing import Any, Callable

import numpy as np

from trackcal.linemap.schema import (
    APPLICATION_ID,
    ROW_FIELDS,
    SCHEMA_VERSION,
    SQLITE_HEADER,
    TRACK_STEP_M,
    MapFileError,
)

__all__ = ["check_header", "verify", "check_contents", "MAX_LINE_LENGTH_M"]


def check_header(path: Path) -> None:
    """Raise :class:`MapFileError` naming ``path`` unless it starts as an SQLite file that is not cut short.

    Parameters
    ----------
    path : pathlib.Path
        The map file (only its first 100 bytes and its size are read).
    """
    size = path.stat().st_size
    if size == 0:
        raise MapFileError(path, "the file is empty: not a line map (truncated?)")
    with open(path, "rb") as stream:
        head = stream.read(100)
    if not head.startswith(SQLITE_HEADER):
        raise MapFileError(path, "not a line map: the file is not an SQLite database")
    if len(head) < 100:
        raise MapFileError(path, "the map file is truncated (shorter than its header)")
    page_size = int.from_bytes(head[16:18], "big")
    page_size = 65536 if page_size == 1 else page_size
    page_count = int.from_bytes(head[28:32], "big")
    # the header's page count is valid only where its version-valid-for number equals the change counter
    valid = head[92:96] == head[24:28]
    if valid and page_size and page_count and size < page_size * page_count and not Path(str(path) + "-wal").exists():
        raise MapFileError(path, f"the map file is truncated: {size} bytes, its header says {page_size * page_count}")


def verify(connection: sqlite3.Connection, path: Path, *, full: bool = True) -> dict[str, str]:
    """The map's metadata, after checking its application id, integrity, schema version and the runs table's columns.

    Parameters
    ----------
    connection : sqlite3.Connection
        An open connection to the map.
    path : pathlib.Path
        The map file, named by every error.
    full : bool
        Run SQLite's ``PRAGMA quick_check`` too.

    Returns
    -------
    dict of str to str
        The ``meta`` table (``line``, ``grid_spacing_m``, ``created_utc``, ...); :class:`MapFileError` where a
        check fails.
    """
    try:
        application = connection.execute("PRAGMA application_id").fetchone()[0]
        if application != APPLICATION_ID:
            raise MapFileError(path, "an SQLite database but not a trackcal line map (no line-map application id)")
        if full:
            verdict = connection.execute("PRAGMA quick_check").fetchone()[0]
            if verdict != "ok":
                raise MapFileError(path, f"the map file is damaged (SQLite quick_check: {verdict})")
        meta = dict(connection.execute("SELECT key, value FROM meta").fetchall())
    except (sqlite3.DatabaseError, UnicodeDecodeError) as error:  # SQLite's text of a damaged page need not be UTF-8
        raise MapFileError(path, f"not a readable line map ({error})") from None
    if not all(isinstance(key, str) and isinstance(value, str) for key, value in meta.items()):
        raise MapFileError(
            path, "the map metadata holds values that are not text: the map was written by another program or edited"
        )
    version = meta.get("schema_version")
    if version != str(SCHEMA_VERSION):
        raise MapFileError(path, f"line map schema version {version!r}; this trackcal reads version {SCHEMA_VERSION}")
    for key in ("line", "grid_spacing_m", "created_utc"):
        if key not in meta:
            raise MapFileError(path, f"the map metadata lacks {key!r}")
    try:
        columns = [row[1] for row in connection.execute("PRAGMA table_info(runs)").fetchall()]
    except sqlite3.DatabaseError as error:
        raise MapFileError(path, f"not a readable line map ({error})") from None
    expected = (*ROW_FIELDS, "content_sha256")
    if not columns:
        raise MapFileError(path, "the map has no runs table")
    missing, unknown = [c for c in expected if c not in columns], [c for c in columns if c not in expected]
    if missing or unknown:
        raise MapFileError(
            path,
            f"the runs table is not that of schema version {SCHEMA_VERSION}"
            + (f"; it lacks {', '.join(missing)}" if missing else "")
            + (f"; it has {', '.join(unknown)}, unknown" if unknown else ""),
        )
    return meta


MAX_LINE_LENGTH_M = 1.0e6  # the mileposts a map may span (1000 km): what a row claims beyond that is an error
_DIRECTIONS = ("increasing", "decreasing")
_STATUSES = ("gps", "registered", "anchored")
_TEXT = ("run_id", "added_utc", "name", "vehicle", "parameter_file_sha256", "direction", "status", "notes")
_OPTIONAL_TEXT = ("started_utc", "parameter_file_name", "run_sha256")
_OPTIONAL_REAL = (
    "correlation",
    "correlation_before",
    "global_lag_m",
    "overlap_m",
    "survey_start_m",
    "survey_end_m",
    "survey_sd_m",
)
_INTEGERS = ("first_index", "point_count", "track_first_index")


def check_contents(the_map: Any, path: Path) -> None:
    """Every value the readers use has its type and a sane range, whatever the hashes say.

    The hash chain finds a row edited by hand; a row edited and re-hashed (or
    written by another program) must still give one error naming the map,
    never an exception deep inside the fusion.

    Parameters
    ----------
    the_map : object
        The map as read: ``meta`` (dict of text) and ``rows`` (one dict per run row, columns by name).
    path : pathlib.Path
        The map file, named by the :class:`MapFileError` (with the row and column) raised on the first bad value.
    """

    def fail(message: str, row: int | None = None, column: str | None = None):
        raise MapFileError(path, message, row=row, column=column)

    spacing, step = _check_meta(the_map, fail)
    firsts, ends = [], []
    for number, row in enumerate(the_map.rows, start=1):
        check = _row_check(row, number, fail)
        _check_row_values(row, check)
        _check_row_arrays(row, check, spacing, step)
        count, trolley = row["point_count"], row["trolley_first_index"]
        firsts.append(row["first_index"])
        ends.append(row["first_index"] + count)
        if trolley is not None:
            firsts.append(trolley)
            ends.append(trolley + row["trolley_point_count"])
    if firsts and (max(ends) - min(firsts)) * spacing > MAX_LINE_LENGTH_M:
        fail(
            f"the runs span {(max(ends) - min(firsts)) * spacing / 1000:.0f} km of mileposts, more than the "
            f"{MAX_LINE_LENGTH_M / 1000:.0f} km a line map may span: a row's grid index is wrong"
        )


def _check_meta(the_map: Any, fail: Callable[..., None]) -> tuple[float, float]:
    """The grid spacing and the track step of the map's metadata, checked with its line; ``fail`` raises."""
    numbers = {}
    for key, default in (("grid_spacing_m", None), ("track_step_m", TRACK_STEP_M)):
        try:
            numbers[key] = float(the_map.meta[key] if default is None else the_map.meta.get(key, default))
        except ValueError:
            fail(f"{the_map.meta[key]!r} in the map metadata is not a number", column=f"meta.{key}")
    spacing, step = numbers["grid_spacing_m"], numbers["track_step_m"]
    if not 0.01 <= spacing <= 10.0:
        fail(f"grid spacing {spacing!r} m in the map metadata (expected 0.01-10 m)", column="meta.grid_spacing_m")
    if step != TRACK_STEP_M:  # not in the rows' hash: the one value this trackcal writes
        fail(
            f"track step {step!r} m in the map metadata; "
            f"maps are written with {TRACK_STEP_M:g} m: the metadata was edited",
            column="meta.track_step_m",
        )
    if not isinstance(the_map.meta["line"], str) or not the_map.meta["line"].strip():
        fail("the map metadata names no line", column="meta.line")
    return spacing, step


def _row_check(row: dict, number: int, fail: Callable[..., None]) -> Callable[[str, bool, str], None]:
    """The check of one run row's column: ``fail`` naming the row, the column, the value and what was expected."""

    def check(column: str, ok: bool, expected: str):
        if not ok:
            value = row[column]
            shown = f"{len(value)} bytes" if isinstance(value, bytes) else repr(value)[:60]
            fail(
                f"{shown} where {expected} is expected: the map was written by another program or edited",
                number,
                column,
            )

    return check


def _check_row_values(row: dict, check: Callable[[str, bool, str], None]) -> None:
    """A run row's text, names, integers, speeds, lags and survey numbers have their type and range."""
    for column in _TEXT:
        check(column, isinstance(row[column], str), "text")
    for column in _OPTIONAL_TEXT:
        check(column, row[column] is None or isinstance(row[column], str), "text or nothing")
    check("direction", row["direction"] in _DIRECTIONS, " or ".join(_DIRECTIONS))
    check("status", row["status"] in _STATUSES, ", ".join(_STATUSES))
    for column in _INTEGERS:
        check(column, _is_integer(row[column]), "an integer")
    for column in ("speed_min_km_h", "speed_max_km_h"):
        check(column, _is_real(row[column]) and 0.0 <= row[column] <= 1000.0, "a speed of 0-1000 km/h")
    check(
        "line_speed_km_h",
        _is_real(row["line_speed_km_h"]) and 0.0 < row["line_speed_km_h"] <= 1000.0,
        "a line speed of 0-1000 km/h",
    )
    check("gps_sd_m", _is_real(row["gps_sd_m"]) and 1e-3 <= row["gps_sd_m"] <= 1e4, "a GPS error of 0.001-10000 m")
    check(
        "anchor_lag_m",
        _is_real(row["anchor_lag_m"]) and abs(row["anchor_lag_m"]) <= MAX_LINE_LENGTH_M,
        "a lag in metres",
    )
    for column in _OPTIONAL_REAL:
        check(
            column,
            row[column] is None or (_is_real(row[column]) and abs(row[column]) <= MAX_LINE_LENGTH_M),
            "a number or nothing",
        )
    surveyed = row["survey_start_m"] is not None
    check(
        "survey_end_m",
        (row["survey_end_m"] is not None) == surveyed
        and (not surveyed or row["survey_end_m"] >= row["survey_start_m"]),
        "the end of the survey (with its start, not before it)",
    )
    check(
        "survey_sd_m",
        not surveyed or (row["survey_sd_m"] is not None and row["survey_sd_m"] >= 1e-3),
        "the survey's positioning error [m]",
    )


def _check_row_arrays(row: dict, check: Callable[[str, bool, str], None], spacing: float, step: float) -> None:
    """A run row's grid placement, profiles, corrections, trolley survey and centreline hold sound values."""
    count = row["point_count"]
    check("point_count", 1 <= count <= MAX_LINE_LENGTH_M / spacing, "a count of grid points within the line")
    check("first_index", abs(row["first_index"]) * spacing <= 1e7, "a grid index within 10000 km")
    for column in ("z_left_mm", "z_right_mm"):
        check(
            column,
            row[column] is None or _values(row[column], count, limit=1e4),
            f"{count} profile values [mm] or nothing",
        )
    check(
        "z_right_mm",
        row["z_left_mm"] is not None or row["z_right_mm"] is not None,
        "a profile of at least one rail",
    )
    check(
        "correction_m",
        _values(row["correction_m"], count, limit=MAX_LINE_LENGTH_M),
        f"{count} position corrections [m]",
    )
    check(
        "correction_sd_m",
        _values(row["correction_sd_m"], count, limit=MAX_LINE_LENGTH_M, low=0.0),
        f"{count} standard deviations [m]",
    )
    trolley = row["trolley_first_index"]
    check("trolley_first_index", trolley is None or _is_integer(trolley), "an integer or nothing")
    check(
        "trolley_point_count",
        (row["trolley_point_count"] is None) == (trolley is None)
        and (
            trolley is None
            or (
                _is_integer(row["trolley_point_count"])
                and 1 <= row["trolley_point_count"] <= MAX_LINE_LENGTH_M / spacing
            )
        ),
        "the number of trolley points (with the trolley's first index)",
    )
    for column in ("trolley_left_mm", "trolley_right_mm"):
        check(
            column,
            row[column] is None
            or (trolley is not None and _values(row[column], row["trolley_point_count"], limit=1e4)),
            "the trolley's profile [mm] or nothing",
        )
    check("track_first_index", abs(row["track_first_index"]) * step <= 1e7, "a track index within 10000 km")
    points = len(row["track_x_m"]) // 8 if isinstance(row["track_x_m"], bytes) else 0
    check(
        "track_x_m",
        points >= 1 and _values(row["track_x_m"], points, limit=1e9, finite=True),
        "the run's centreline x [m]",
    )
    check(
        "track_y_m",
        _values(row["track_y_m"], points, limit=1e9, finite=True),
        f"{points} centreline y [m] (as many as x)",
    )


def _is_integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_real(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and bool(np.isfinite(value))


def _values(blob: Any, count: int, *, limit: float, low: float | None = None, finite: bool = False) -> bool:
    """``blob`` holds ``count`` little-endian doubles, NaN
    (unless ``finite``) or within +-``limit`` (and >= ``low``)."""
    if not isinstance(blob, bytes) or len(blob) != 8 * count:
        return False
    values = np.frombuffer(blob, dtype="<f8")
    known = np.isfinite(values)
    if finite and not known.all():
        return False
    if np.isinf(values).any() or (np.abs(values[known]) > limit).any():
        return False
    return low is None or not (values[known] < low).any()
