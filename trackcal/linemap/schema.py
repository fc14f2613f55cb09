"""The line map's file: its SQLite schema, the identifiers that mark it, and the error a bad file gives.

Documented in docs/line-map.md. :mod:`trackcal.linemap.store` writes and
reads it; :mod:`trackcal.linemap.integrity` checks a file before anything
is read from it.
"""

from __future__ import annotations

from trackcal.errors import InputError

__all__ = ["SCHEMA_VERSION", "APPLICATION_ID", "TRACK_STEP_M", "SQLITE_HEADER", "SCHEMA", "ROW_FIELDS", "MapFileError"]

SCHEMA_VERSION = 1
APPLICATION_ID = 0x74636D70  # "tcmp": marks an SQLite file as a trackcal line map
TRACK_STEP_M = 5.0  # the centreline of each run is kept every 5 m
SQLITE_HEADER = b"SQLite format 3\x00"

SCHEMA = (
    """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE runs (
    seq INTEGER PRIMARY KEY,
    run_id TEXT NOT NULL UNIQUE,
    added_utc TEXT NOT NULL,
    name TEXT NOT NULL,
    started_utc TEXT,
    vehicle TEXT NOT NULL,
    parameter_file_sha256 TEXT NOT NULL,
    parameter_file_name TEXT,
    run_sha256 TEXT,
    direction TEXT NOT NULL,
    speed_min_km_h REAL NOT NULL,
    speed_max_km_h REAL NOT NULL,
    line_speed_km_h REAL NOT NULL,
    status TEXT NOT NULL,
    correlation REAL,
    correlation_before REAL,
    global_lag_m REAL,
    overlap_m REAL,
    gps_sd_m REAL NOT NULL,
    anchor_lag_m REAL NOT NULL,
    survey_start_m REAL,
    survey_end_m REAL,
    survey_sd_m REAL,
    first_index INTEGER NOT NULL,
    point_count INTEGER NOT NULL,
    z_left_mm BLOB,
    z_right_mm BLOB,
    correction_m BLOB NOT NULL,
    correction_sd_m BLOB NOT NULL,
    trolley_first_index INTEGER,
    trolley_point_count INTEGER,
    trolley_left_mm BLOB,
    trolley_right_mm BLOB,
    track_first_index INTEGER NOT NULL,
    track_x_m BLOB NOT NULL,
    track_y_m BLOB NOT NULL,
    notes TEXT NOT NULL,
    previous_sha256 TEXT NOT NULL,
    content_sha256 TEXT NOT NULL
);
"""
    "CREATE TRIGGER runs_append_only_update BEFORE UPDATE ON runs BEGIN "
    "SELECT RAISE(ABORT, 'the line map is append-only'); END;\n"
    "CREATE TRIGGER runs_append_only_delete BEFORE DELETE ON runs BEGIN "
    "SELECT RAISE(ABORT, 'the line map is append-only'); END;\n"
    "CREATE TRIGGER meta_fixed_update BEFORE UPDATE ON meta BEGIN "
    "SELECT RAISE(ABORT, 'the line map metadata is fixed'); END;\n"
    "CREATE TRIGGER meta_fixed_delete BEFORE DELETE ON meta BEGIN "
    "SELECT RAISE(ABORT, 'the line map metadata is fixed'); END;\n"
)

ROW_FIELDS = (
    "seq",
    "run_id",
    "added_utc",
    "name",
    "started_utc",
    "vehicle",
    "parameter_file_sha256",
    "parameter_file_name",
    "run_sha256",
    "direction",
    "speed_min_km_h",
    "speed_max_km_h",
    "line_speed_km_h",
    "status",
    "correlation",
    "correlation_before",
    "global_lag_m",
    "overlap_m",
    "gps_sd_m",
    "anchor_lag_m",
    "survey_start_m",
    "survey_end_m",
    "survey_sd_m",
    "first_index",
    "point_count",
    "z_left_mm",
    "z_right_mm",
    "correction_m",
    "correction_sd_m",
    "trolley_first_index",
    "trolley_point_count",
    "trolley_left_mm",
    "trolley_right_mm",
    "track_first_index",
    "track_x_m",
    "track_y_m",
    "notes",
    "previous_sha256",
)


class MapFileError(InputError):
    """A map file that is not a sound line map of the expected line (names the file)."""
