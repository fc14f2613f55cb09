"""Comparing outputs of two runs of a command: what may differ is when and where they were made."""

from __future__ import annotations

import json
import sqlite3
from contextlib import closing
from pathlib import Path

import yaml

#: Keys of a parameter file that say when, how long, with what and where to.
WHEN_KEYS = {"created_utc", "date", "versions", "command", "wall_time_s"}

#: Columns of a line map's run rows that say when the row was added, the hashes that cover them, and the
#: hash of the parameter file (which holds its own date; the file itself is compared without it).
MAP_WHEN_COLUMNS = {"added_utc", "previous_sha256", "content_sha256", "parameter_file_sha256"}


def strip_when(value):
    """A parsed parameter file without what says when, how long, with what and where to."""
    if isinstance(value, dict):
        return {key: strip_when(item) for key, item in value.items() if key not in WHEN_KEYS}
    if isinstance(value, list):
        return [strip_when(item) for item in value]
    return value


def snapshot(path: Path) -> dict[str, bytes] | None:
    """A file's bytes (key ``""``), or a folder's files by relative path; None if absent."""
    if not path.exists():
        return None
    if path.is_file():
        return {"": path.read_bytes()}
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def map_content(data: bytes):
    """A line map's metadata and rows from its bytes, without the times of creation and of each add.

    Bytes that are not a whole SQLite database give a marker that equals
    nothing a whole map gives.
    """
    if len(data) >= 20 and data[18:20] == b"\x02\x02":
        data = data[:18] + b"\x01\x01" + data[20:]  # a WAL-mode file read as a rollback-journal one: memory has no WAL
    try:
        with closing(sqlite3.connect(":memory:")) as connection:
            connection.deserialize(data)
            meta = sorted(row for row in connection.execute("SELECT key, value FROM meta") if row[0] != "created_utc")
            cursor = connection.execute("SELECT * FROM runs ORDER BY seq")
            names = [d[0] for d in cursor.description]
            rows = [{n: v for n, v in zip(names, values) if n not in MAP_WHEN_COLUMNS} for values in cursor.fetchall()]
            verdict = connection.execute("PRAGMA integrity_check").fetchone()[0]
    except sqlite3.DatabaseError as error:
        return ("not a whole map", str(error), len(data))
    return {"meta": meta, "runs": rows, "integrity": verdict}


def without_dates(state: dict[str, bytes] | None) -> dict[str, object] | None:
    """A :func:`snapshot` with what says when removed:
    parameter files and logs without WHEN_KEYS, maps without their times.

    Everything else is compared byte for byte.
    """
    if state is None:
        return None
    out: dict[str, object] = {}
    for name, data in state.items():
        value: object = data
        if name.endswith(".sqlite") and data.startswith(b"SQLite format 3\x00"):
            value = map_content(data)
        elif (name == "" or name.endswith(".yaml")) and b"provenance:" in data[:100000]:
            try:
                document = yaml.safe_load(data)
            except yaml.YAMLError:
                document = None
            if isinstance(document, dict):
                value = yaml.safe_dump(strip_when(document), sort_keys=True).encode()
        elif name.endswith(".json") and b'"created_utc"' in data:
            try:
                value = strip_when(json.loads(data))
            except ValueError:
                value = data
        out[name] = value
    return out
