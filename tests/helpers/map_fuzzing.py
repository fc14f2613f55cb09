"""Corrupt line maps (SQLite files, trackcal.linemap.store) at random and run the map commands on them.

The map input kinds of tests/helpers/fuzzing.py (``MAP_KINDS`` there): a
valid map of the default line, one corruption or two, then ``trackcal map
show``, ``map export``, ``map trend``, ``map view`` or ``process RUN --map``
in-process on the corrupted copy. The verdict is that of
:func:`tests.helpers.fuzzing.run_case`, with the map as the input that must
never change: a failed command leaves its bytes as they were (and leaves no
``-wal``, ``-shm`` or temporary file beside it); a command that only reads
the map leaves it so even when it succeeds; a successful ``process --map``
leaves a map that reads whole and holds the old rows unchanged and the new
run after them.

The valid maps (built once a process, :func:`map_sources`): the shipped run
of the default line processed into a new map (one run, anchored by its
trolley survey), and that map with a second run added (the same recording
without its survey, registered by its profile). ``process --map`` adds that
second run to the one-run map.

Corruptions (:data:`MAP_CORRUPTIONS`), each of a family:

- bytes: the file truncated (anywhere, at a page boundary, inside the
  header), bytes flipped (anywhere, in the header, in one page), a page
  zeroed or overwritten with random bytes, garbage appended, the whole file
  random bytes (with or without the SQLite header), an empty file;
- another program: a valid SQLite file of another kind (a browser history, a
  GeoPackage, an optimiser's study store, an empty database, tables named
  ``meta`` and ``runs`` of another schema, with or without the map's
  application id);
- schema: a table or trigger dropped, a column dropped, renamed or added,
  the schema version or application id changed, a metadata key removed or
  added, the journal mode changed, the file vacuumed (the last three keep a
  sound map);
- rows: a cell of a run row set to a value nobody thought of (NaN, infinity,
  huge and negative numbers, text for numbers, blobs of the wrong length or
  of NaNs), a row deleted, duplicated or renumbered, the metadata edited, so
  that the hash chain breaks;
- forged rows: the same edits with every row's hash recomputed and the
  triggers put back, so that the chain holds and only the contents are
  wrong (the readers' checks of the contents themselves).
"""

from __future__ import annotations

import atexit
import contextlib
import dataclasses
import io
import random
import shutil
import sqlite3
import tempfile
from contextlib import closing
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[2]
LINE_RUN = ROOT / "data" / "lines" / "alicante-l1" / "run"

_TRIGGERS = ("runs_append_only_update", "runs_append_only_delete", "meta_fixed_update", "meta_fixed_delete")
_SQLITE_HEADER = b"SQLite format 3\x00"


# ---------------------------------------------------------------------------
# The valid maps
# ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class MapSources:
    one_run_map: Path
    two_run_map: Path
    second_run: Path


_SOURCES: list[MapSources] = []


def map_sources() -> MapSources:
    """The valid maps and the run ``process --map`` adds, built on first use (about 5 s) and removed at exit."""
    if not _SOURCES:
        from trackcal.cli import main
        from trackcal.io.run_reader import read_run
        from trackcal.io.run_writer import write_run

        folder = Path(tempfile.mkdtemp(prefix="trackcal-map-fuzz-"))
        atexit.register(shutil.rmtree, folder, True)
        run = read_run(LINE_RUN)
        second = folder / "second-run"
        write_run(
            dataclasses.replace(
                run, metadata=dataclasses.replace(run.metadata, name="second"), trolley=None, path=None
            ),
            second,
        )
        one, two = folder / "one-run.map", folder / "two-run.map"
        with contextlib.redirect_stdout(io.StringIO()):
            assert main(["process", str(LINE_RUN), "--map", str(one), "--out", str(folder / "first-out")]) == 0
            shutil.copyfile(one, two)
            assert main(["process", str(second), "--map", str(two), "--out", str(folder / "second-out")]) == 0
        _SOURCES.append(MapSources(one, two, second))
    return _SOURCES[0]


# ---------------------------------------------------------------------------
# Corruptions: (path, rng) -> what was done, in place
# ---------------------------------------------------------------------------


def _page_size(data: bytes) -> int:
    size = int.from_bytes(data[16:18], "big") if len(data) >= 18 else 4096
    return 65536 if size == 1 else (size or 4096)


def truncate_map(path: Path, rng: random.Random) -> str:
    data = path.read_bytes()
    page = _page_size(data)
    where = rng.choice(["anywhere", "page", "header"])
    if where == "page" and len(data) > page:
        size = page * rng.randrange(1, len(data) // page)
    elif where == "header":
        size = rng.randrange(0, 100)
    else:
        size = rng.randrange(0, max(1, len(data)))
    path.write_bytes(data[:size])
    return f"truncated to {size} of {len(data)} bytes ({where})"


def flip_map_bytes(path: Path, rng: random.Random) -> str:
    data = bytearray(path.read_bytes() or b"\0")
    page = _page_size(data)
    where = rng.choice(["anywhere", "header", "page"])
    if where == "header":
        positions = [rng.randrange(0, 100) for _ in range(rng.randint(1, 3))]
    elif where == "page":
        start = page * rng.randrange(0, max(1, len(data) // page))
        positions = [start + rng.randrange(page) for _ in range(rng.randint(1, 16))]
    else:
        positions = [rng.randrange(len(data)) for _ in range(rng.randint(1, 8))]
    for position in positions:
        if position < len(data):
            data[position] = rng.randrange(256)
    path.write_bytes(bytes(data))
    return f"bytes flipped ({where}) at {sorted(positions)[:4]}"


def overwrite_page(path: Path, rng: random.Random) -> str:
    data = bytearray(path.read_bytes())
    page = _page_size(data)
    number = rng.randrange(0, max(1, len(data) // page))
    filler = rng.choice(["zeros", "random"])
    chunk = bytes(page) if filler == "zeros" else bytes(rng.randrange(256) for _ in range(page))
    data[number * page : (number + 1) * page] = chunk
    path.write_bytes(bytes(data))
    return f"page {number + 1} overwritten with {filler}"


def append_garbage(path: Path, rng: random.Random) -> str:
    count = rng.choice([1, 7, 100, 4096, 70000])
    with open(path, "ab") as stream:
        stream.write(bytes(rng.randrange(256) for _ in range(count)))
    return f"{count} bytes appended"


def random_file(path: Path, rng: random.Random) -> str:
    size = rng.choice([0, 1, 15, 16, 99, 100, 101, 4096, 20000])
    data = bytes(rng.randrange(256) for _ in range(size))
    header = rng.random() < 0.6
    if header:
        data = (_SQLITE_HEADER + data)[: max(size, 16)]
    path.write_bytes(data)
    return f"{len(data)} random bytes" + (" behind the SQLite header" if header else "")


def _sqlite(path: Path) -> sqlite3.Connection:
    return closing(sqlite3.connect(str(path), isolation_level=None))


def another_program(path: Path, rng: random.Random) -> str:
    from trackcal.linemap.store import APPLICATION_ID

    kind = rng.choice(
        [
            "browser history",
            "geopackage",
            "study store",
            "empty database",
            "meta and runs of another schema",
            "map tables without rows",
        ]
    )
    path.unlink()
    with _sqlite(path) as connection:
        if kind == "browser history":
            connection.execute(
                "CREATE TABLE moz_places (id INTEGER PRIMARY KEY, url TEXT, title TEXT, visit_count INTEGER)"
            )
            connection.executemany(
                "INSERT INTO moz_places (url, title, visit_count) VALUES (?, ?, ?)",
                [(f"https://example.org/{i}", f"page {i}", i) for i in range(50)],
            )
        elif kind == "geopackage":
            connection.execute("PRAGMA application_id = 1196444487")  # 'GPKG'
            connection.execute(
                "CREATE TABLE gpkg_contents (table_name TEXT PRIMARY KEY, data_type TEXT, identifier TEXT)"
            )
            connection.execute("INSERT INTO gpkg_contents VALUES ('track', 'features', 'track')")
        elif kind == "study store":
            connection.execute("CREATE TABLE studies (study_id INTEGER PRIMARY KEY, study_name TEXT)")
            connection.execute(
                "CREATE TABLE trials (trial_id INTEGER PRIMARY KEY, study_id INTEGER, state TEXT, value REAL)"
            )
            connection.executemany(
                "INSERT INTO trials (study_id, state, value) VALUES (1, 'COMPLETE', ?)",
                [(rng.random(),) for _ in range(30)],
            )
        elif kind == "empty database":
            connection.execute("PRAGMA user_version = 7")
        else:
            connection.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
            connection.executemany(
                "INSERT INTO meta VALUES (?, ?)",
                [
                    ("schema_version", "1"),
                    ("line", "somewhere"),
                    ("grid_spacing_m", "0.25"),
                    ("created_utc", "2026-01-01T00:00:00Z"),
                ],
            )
            if kind == "meta and runs of another schema":
                connection.execute("CREATE TABLE runs (id INTEGER PRIMARY KEY, name TEXT, seq INTEGER)")
                connection.executemany("INSERT INTO runs (name, seq) VALUES (?, ?)", [("a", 1), ("b", 2)])
            else:
                from trackcal.linemap.store import SCHEMA

                connection.executescript(
                    SCHEMA.replace("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);", "")
                )
        with_id = kind not in ("geopackage",) and rng.random() < 0.7
        if with_id:
            connection.execute(f"PRAGMA application_id = {APPLICATION_ID}")
    return f"another program's SQLite file: {kind}" + (" with the map's application id" if with_id else "")


def _drop_triggers(connection) -> None:
    for name in _TRIGGERS:
        connection.execute(f"DROP TRIGGER IF EXISTS {name}")


def wrong_schema(path: Path, rng: random.Random) -> str:
    change = rng.choice(
        [
            "drop runs",
            "drop meta",
            "drop column",
            "rename column",
            "add column",
            "schema version",
            "application id",
            "remove meta key",
            "add meta key",
            "drop triggers",
            "journal mode",
            "vacuum",
        ]
    )
    with _sqlite(path) as connection:
        if change == "drop runs":
            connection.execute("DROP TABLE runs")
        elif change == "drop meta":
            connection.execute("DROP TABLE meta")
        elif change in ("drop column", "rename column"):
            columns = [row[1] for row in connection.execute("PRAGMA table_info(runs)")]
            column = rng.choice([c for c in columns if c != "seq" and c != "run_id"])
            _drop_triggers(connection)
            if change == "drop column":
                connection.execute(f"ALTER TABLE runs DROP COLUMN {column}")
            else:
                connection.execute(f"ALTER TABLE runs RENAME COLUMN {column} TO {column}_old")
            change += f" {column}"
        elif change == "add column":
            connection.execute(
                f"ALTER TABLE runs ADD COLUMN extra_{rng.randrange(100)} "
                f"{rng.choice(['TEXT', 'REAL', 'BLOB'])} DEFAULT 1"
            )
        elif change == "schema version":
            _drop_triggers(connection)
            value = rng.choice(["0", "2", "1.0", "one", "", " 1"])
            connection.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'", (value,))
            change += f" {value!r}"
        elif change == "application id":
            connection.execute(f"PRAGMA application_id = {rng.choice([0, 1, -1, 0x74636D71])}")
        elif change == "remove meta key":
            _drop_triggers(connection)
            key = rng.choice(["line", "grid_spacing_m", "created_utc", "track_step_m", "created_by", "schema_version"])
            connection.execute("DELETE FROM meta WHERE key = ?", (key,))
            change += f" {key}"
        elif change == "add meta key":
            connection.execute("INSERT INTO meta VALUES (?, ?)", (f"note_{rng.randrange(100)}", "added by hand"))
        elif change == "drop triggers":
            _drop_triggers(connection)
        elif change == "journal mode":
            connection.execute(f"PRAGMA journal_mode = {rng.choice(['DELETE', 'TRUNCATE', 'PERSIST'])}")
        else:
            connection.execute("VACUUM")
    return f"schema: {change}"


_INTEGER_VALUES = [0, -1, 1, 2**31, 2**62, -(2**62), 10**15, 1.5, "x", "12", b"\x00", None]
_REAL_VALUES = [float("inf"), float("-inf"), 1e308, -1e308, 0.0, -0.0, 5e-324, -1.0, 1e12, "abc", "1.5", b"\x01", None]
_TEXT_VALUES = [
    "",
    "x" * 5000,
    "not json",
    "[1, 2",
    "\x00",
    "é",
    None,
    123,
    4.5,
    "decreasing",
    "increasing",
    "sideways",
    "registered",
    "anchored",
    "gps",
    "lost",
    "2026-13-45T99:99:99Z",
    "{}",
    "[]",
    '["a", 1]',
    b"\xff\xfe",
]


def _blob_values(rng: random.Random, blob: bytes | None) -> list:
    import numpy as np

    length = len(blob or b"")
    count = length // 8
    return [
        b"",
        bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64))),
        (blob or b"")[: max(0, length - rng.randint(1, 7))],
        (blob or b"")[: 8 * max(0, count - rng.randint(1, 50))],
        (blob or b"") + bytes(8 * rng.randint(1, 50)),
        np.full(max(count, 1), np.nan).tobytes(),
        np.full(max(count, 1), np.inf).tobytes(),
        np.full(max(count, 1), 1e308).tobytes(),
        np.zeros(rng.choice([1, 2, 10**6])).tobytes(),
        "text",
        1.0,
        None,
    ]


def _column_types(connection) -> dict[str, str]:
    return {row[1]: row[2].upper() for row in connection.execute("PRAGMA table_info(runs)")}


def _tamper(connection, rng: random.Random, *, cells: bool = False) -> str:
    """One edit of the rows or the metadata (triggers already dropped);
    ``cells``: of one cell or one metadata value only."""
    rows = connection.execute("SELECT seq FROM runs ORDER BY seq").fetchall()
    actions = (
        ["cell", "cell", "cell", "cell", "meta"]
        if cells
        else ["cell", "cell", "cell", "cell", "delete", "duplicate", "renumber", "swap", "meta"]
    )
    action = rng.choice(actions)
    if action == "meta" or not rows:
        key = rng.choice(["line", "grid_spacing_m", "created_utc", "track_step_m"])
        value = rng.choice(["0", "-0.25", "0.5", "nan", "inf", "1e308", "abc", "", "EPSG:25830 elsewhere", "0.2500001"])
        connection.execute("UPDATE meta SET value = ? WHERE key = ?", (value, key))
        return f"meta {key} = {value!r}"
    seq = rng.choice(rows)[0]
    if action == "delete":
        connection.execute("DELETE FROM runs WHERE seq = ?", (seq,))
        return f"row {seq} deleted"
    if action == "duplicate":
        columns = [c for c in _column_types(connection) if c not in ("seq", "run_id")]
        new_seq = len(rows) + 1
        connection.execute(
            f"INSERT INTO runs (seq, run_id, {', '.join(columns)}) SELECT ?, "
            f"?, {', '.join(columns)} FROM runs WHERE seq = ?",
            (new_seq, f"{new_seq:04d}-copy", seq),
        )
        return f"row {seq} copied as row {new_seq}"
    if action == "renumber":
        value = rng.choice([0, -1, 99, len(rows) + 1])
        with contextlib.suppress(sqlite3.IntegrityError):
            connection.execute("UPDATE runs SET seq = ? WHERE seq = ?", (value, seq))
        return f"row {seq} renumbered {value}"
    if action == "swap" and len(rows) > 1:
        connection.execute("UPDATE runs SET seq = -seq")
        connection.execute("UPDATE runs SET seq = CASE WHEN -seq = 1 THEN 2 WHEN -seq = 2 THEN 1 ELSE -seq END")
        return "rows 1 and 2 swapped"
    types = _column_types(connection)
    column = rng.choice(sorted(c for c in types if c != "seq"))
    kind = types[column]
    if kind == "BLOB":
        current = connection.execute(f"SELECT {column} FROM runs WHERE seq = ?", (seq,)).fetchone()[0]
        candidates = _blob_values(rng, current if isinstance(current, bytes) else None)
    elif kind == "INTEGER":
        candidates = list(_INTEGER_VALUES)
    elif kind == "REAL":
        candidates = list(_REAL_VALUES)
    else:
        candidates = list(_TEXT_VALUES)
    rng.shuffle(candidates)
    for value in candidates:
        try:
            connection.execute(f"UPDATE runs SET {column} = ? WHERE seq = ?", (value, seq))
        except sqlite3.IntegrityError:  # NOT NULL, UNIQUE: another value
            continue
        shown = f"{len(value)} bytes" if isinstance(value, bytes) else repr(value)[:40]
        return f"row {seq} {column} = {shown}"
    return f"row {seq} {column} unchanged (no value allowed)"


def tamper_rows(path: Path, rng: random.Random) -> str:
    with _sqlite(path) as connection:
        _drop_triggers(connection)
        done = _tamper(connection, rng)
        if rng.random() < 0.5:  # put the triggers back, as a careful editor would
            _restore_triggers(connection)
    return f"rows: {done}"


def _restore_triggers(connection) -> None:
    from trackcal.linemap.store import SCHEMA

    for statement in SCHEMA.split(";\n"):
        if statement.strip().startswith("CREATE TRIGGER"):
            with contextlib.suppress(sqlite3.OperationalError):  # a table no longer there, or a trigger still there
                connection.execute(statement.strip())


def forge_rows(path: Path, rng: random.Random) -> str:
    """Tamper, then recompute every row's hash chain so that only the contents are wrong."""
    from trackcal.linemap.store import ROW_FIELDS, _row_hash

    with _sqlite(path) as connection:
        _drop_triggers(connection)
        # whole rows deleted, copied or renumbered are the chain's to find (tamper_rows); here the contents
        done = [_tamper(connection, rng, cells=rng.random() < 0.85) for _ in range(rng.choice([1, 1, 2]))]
        meta = dict(connection.execute("SELECT key, value FROM meta").fetchall())
        salt = f"{meta.get('line')}|{meta.get('grid_spacing_m')}|{meta.get('created_utc')}"
        cursor = connection.execute("SELECT * FROM runs ORDER BY seq")
        names = [d[0] for d in cursor.description]
        previous = ""
        for values in cursor.fetchall():
            row = dict(zip(names, values))
            if any(name not in row for name in ROW_FIELDS):
                break
            row["previous_sha256"] = previous
            content = _row_hash(row, salt)
            connection.execute(
                "UPDATE runs SET previous_sha256 = ?, content_sha256 = ? WHERE seq = ?", (previous, content, row["seq"])
            )
            previous = content
        _restore_triggers(connection)
    return "forged: " + "; ".join(done)


def empty_map(path: Path, rng: random.Random) -> str:
    path.write_bytes(b"" if rng.random() < 0.5 else b"\n")
    return "empty file"


#: Corruptions by family.
MAP_CORRUPTIONS: dict[str, Callable[[Path, random.Random], str]] = {
    "truncate": truncate_map,
    "flip_bytes": flip_map_bytes,
    "overwrite_page": overwrite_page,
    "append_garbage": append_garbage,
    "random_file": random_file,
    "empty": empty_map,
    "another_program": another_program,
    "wrong_schema": wrong_schema,
    "tamper_rows": tamper_rows,
    "forge_rows": forge_rows,
}


def corrupt_map(path: Path, rng: random.Random) -> list[str]:
    """One corruption of the map at ``path`` (now and then a second one); returns what was done."""
    done = []
    for _ in range(rng.choice([1, 1, 1, 2])):
        name = rng.choice(sorted(MAP_CORRUPTIONS))
        try:
            done.append(f"{name}: {MAP_CORRUPTIONS[name](path, rng)}")
        except (sqlite3.Error, IndexError) as error:  # an earlier corruption left no database (or table) to edit
            done.append(f"{name}: not applicable ({error!r})")
    return done
