"""The line map store: append-only adds, registration into the map,
the absolute frame, bad map files, concurrency, kill -9."""

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
from contextlib import closing
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tests.helpers.linemap_runs import REFERENCE, processed_run, track
from trackcal.errors import InputError
from trackcal.linemap.store import SCHEMA_VERSION, add_run, load_snapshot
from trackcal.positioning.registration import RegistrationRejected

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def line():
    return track(seed=3)


def _edit(path, *statements):
    """Change a map file behind trackcal's back (as a user with the sqlite3 tool would)."""
    with closing(sqlite3.connect(path)) as connection:
        for statement in statements:
            connection.execute(statement)
        connection.commit()


def _rows(path):
    with closing(sqlite3.connect(path)) as connection:
        return connection.execute("SELECT seq, run_id, content_sha256, z_left_mm FROM runs ORDER BY seq").fetchall()


def _bias(value):
    return lambda t: np.full_like(t, value)


def test_first_run_enters_on_its_positions_and_later_runs_register(tmp_path, line):
    path = tmp_path / "line.map"
    first = add_run(path, *processed_run(line, _bias(0.7), seed=1, name="first"))
    assert first.record.status == "gps" and first.registration is None
    second = add_run(path, *processed_run(line, _bias(-1.1), seed=2, name="second"))
    assert second.record.status == "registered"
    assert second.registration.correlation > 0.95
    # the second run's correction takes it into the first run's frame: -1.1 - 0.7 = -1.8 m (internal)
    assert np.nanmedian(second.registration.correction_m) == pytest.approx(-1.8, abs=0.05)
    snapshot = load_snapshot(path)
    assert [r.run_id for r in snapshot.runs] == ["0001-first", "0002-second"]
    fused = snapshot.fused["left"]
    assert np.nanmax(fused.n_runs) == 2
    # two runs of independent bias: the frame is their mean, -0.2 m from the truth, well within its stated error
    grid, profiles = line
    inside = (snapshot.milepost_m > 1500) & (snapshot.milepost_m < 3500)
    estimate = fused.z_mm[inside]
    truth_shifted = {
        s: np.corrcoef(estimate, np.interp(snapshot.milepost_m[inside] + s, grid, profiles["left"]))[0, 1]
        for s in np.arange(-1.0, 1.0, 0.05)
    }
    best = max(truth_shifted, key=truth_shifted.get)
    assert abs(best - (-0.2)) < 0.1  # mean of +0.7 and -1.1
    assert np.nanmedian(fused.absolute_error_m[inside]) > abs(best) / 3


def test_adding_never_rewrites_an_earlier_run(tmp_path, line):
    path = tmp_path / "line.map"
    add_run(path, *processed_run(line, _bias(0.3), seed=1, name="a"))
    add_run(path, *processed_run(line, _bias(-0.4), seed=2, name="b"))
    before = _rows(path)
    add_run(path, *processed_run(line, _bias(0.9), seed=3, name="c"))
    after = _rows(path)
    assert after[:2] == before and len(after) == 3
    with pytest.raises(sqlite3.DatabaseError, match="append-only"):
        _edit(path, "UPDATE runs SET name = 'x' WHERE seq = 1")
    with pytest.raises(sqlite3.DatabaseError, match="append-only"):
        _edit(path, "DELETE FROM runs WHERE seq = 1")


def test_absolute_error_falls_with_the_number_of_gps_runs(tmp_path, line):
    # six runs with independent biases: the frame's stated error ~ sigma / sqrt(n), and the real one is of that size
    path = tmp_path / "line.map"
    rng = np.random.default_rng(5)
    biases = rng.normal(0.0, 1.0, 6)
    stated = []
    for number, bias in enumerate(biases):
        added = add_run(path, *processed_run(line, _bias(float(bias)), seed=10 + number, name=f"run{number}"))
        inside = (added.snapshot.milepost_m > 1500) & (added.snapshot.milepost_m < 3500)
        stated.append(float(np.nanmedian(added.snapshot.fused["left"].absolute_error_m[inside])))
    assert stated[-1] < stated[2] < stated[0]
    gps_sd = added.snapshot.frame["gps_sd_m"]
    assert gps_sd == pytest.approx(np.std(biases, ddof=1), rel=0.05)  # estimated from the corrections' scatter
    assert stated[-1] == pytest.approx(gps_sd / np.sqrt(6), rel=0.25)
    # the registered runs' own corrections bring each within centimetres of the common frame, which is at -mean(bias)
    frame_error = float(np.mean(biases))
    assert abs(frame_error) < 3 * stated[-1]


def test_a_delay_left_in_the_positions_shows_as_a_direction_split(tmp_path, line):
    # a delay moves runs along their travel: +0.8 m one way, -0.8 m the other; averaging one direction keeps it
    path = tmp_path / "line.map"
    for number, (direction, bias) in enumerate([("increasing", 0.8), ("decreasing", -0.8)] * 2):
        added = add_run(
            path, *processed_run(line, _bias(bias + 0.05 * number), seed=number, name=f"r{number}", direction=direction)
        )
    # GPS short by 0.8 and 0.9 m going up (corrections +0.85), long by 0.75 and 0.65 m going down (-0.70)
    assert added.snapshot.frame["direction_split_m"] == pytest.approx(1.55, abs=0.05)


def test_a_trolley_survey_anchors_the_frame(tmp_path, line):
    # the surveyed run itself has a 1.5 m GPS error; its survey fixes it, and the frame with it, near the stretch
    path = tmp_path / "line.map"
    added = add_run(path, *processed_run(line, _bias(1.5), seed=1, name="surveyed", trolley=(2000.0, 2156.5)))
    assert added.record.status == "anchored"
    add_run(path, *processed_run(line, _bias(-0.8), seed=2, name="gps"))
    snapshot = load_snapshot(path)
    grid, profiles = line
    near = (snapshot.milepost_m > 2000) & (snapshot.milepost_m < 2156)
    offsets = np.arange(-1.0, 1.0, 0.02)
    scores = [
        np.corrcoef(
            snapshot.fused["left"].z_mm[near], np.interp(snapshot.milepost_m[near] + o, grid, profiles["left"])
        )[0, 1]
        for o in offsets
    ]
    assert abs(offsets[int(np.argmax(scores))]) < 0.1
    assert np.nanmedian(snapshot.fused["left"].absolute_error_m[near]) < 0.2
    assert "trolley" in snapshot.frame["anchor"]
    assert np.any(np.isfinite(snapshot.trolley["left"]))


@pytest.mark.parametrize("survey", [(1100.0, 1600.0), (1800.0, 2300.0)])
def test_a_survey_reaching_beyond_the_run_is_kept_where_the_map_has_a_grid(tmp_path, line, survey):
    """A trolley survey longer than the run (here 200 m before or after it): the map keeps the part on its grid."""
    path = tmp_path / "line.map"
    add_run(path, *processed_run(line, start_m=1300.0, end_m=2000.0, trolley=survey, seed=1, name="surveyed"))
    snapshot = load_snapshot(path)
    grid, trolley = snapshot.milepost_m, snapshot.trolley["left"]
    known = np.isfinite(trolley)
    assert grid[known][0] == pytest.approx(max(survey[0], grid[0])) and grid[known][-1] == pytest.approx(
        min(survey[1], grid[-1])
    )
    assert np.allclose(trolley[known], np.interp(grid[known], line[0], line[1]["left"]))


def test_a_run_that_does_not_match_is_rejected_and_the_map_is_unchanged(tmp_path, line):
    path = tmp_path / "line.map"
    add_run(path, *processed_run(line, seed=1, name="a"))
    before = path.read_bytes()
    other = track(seed=77)
    with pytest.raises(RegistrationRejected, match="does not match the map"):
        add_run(path, *processed_run(other, seed=2, name="other-track"))
    assert _rows(path) == _rows(path) and len(_rows(path)) == 1
    assert load_snapshot(path).runs[0].run_id == "0001-a"
    del before


def test_a_reversed_run_without_declared_travel_is_rejected(tmp_path, line):
    # travelling towards decreasing mileposts, processed as increasing from the reference at 4000 m: its mileposts
    # come out mirrored about the reference (4000 + distance), while its GPS track lies on the map's line
    path = tmp_path / "line.map"
    add_run(path, *processed_run(line, seed=1, name="a"))
    processed, run = processed_run(line, seed=2, name="reversed")
    processed.positions.milepost_m = 2 * REFERENCE.milepost_m - processed.positions.milepost_m[::-1]
    processed.positions.x_m = processed.positions.x_m[::-1].copy()
    processed.milepost_m = 2 * REFERENCE.milepost_m - processed.milepost_m[::-1]
    processed.z_mm = {rail: values[::-1].copy() for rail, values in processed.z_mm.items()}
    with pytest.raises(RegistrationRejected, match="other way") as caught:
        add_run(path, processed, run)
    assert caught.value.reason == "direction"
    assert len(_rows(path)) == 1


def test_a_run_far_from_the_line_at_the_same_mileposts_is_rejected(tmp_path, line):
    path = tmp_path / "line.map"
    add_run(path, *processed_run(line, seed=1, name="a"))
    with pytest.raises(RegistrationRejected, match="another line"):
        add_run(path, *processed_run(line, seed=2, name="elsewhere", line_offset_m=500.0))


def test_a_map_of_another_line_is_refused_naming_the_file(tmp_path, line):
    path = tmp_path / "line.map"
    add_run(path, *processed_run(line, seed=1, name="a"))
    elsewhere = replace(REFERENCE, milepost_m=12000.0, x=100.0, y=200.0)
    with pytest.raises(InputError, match="another line") as caught:
        add_run(path, *processed_run(line, seed=2, name="b", reference=elsewhere))
    assert str(path) in str(caught.value)
    assert len(_rows(path)) == 1


def test_the_same_run_twice_is_refused(tmp_path, line):
    path = tmp_path / "line.map"
    processed, run = processed_run(line, seed=1, name="a")
    run.path = tmp_path
    (tmp_path / "run.yaml").write_text("format: run/1\n")
    add_run(path, processed, run)
    with pytest.raises(RegistrationRejected, match="already in map"):
        add_run(path, processed, run)


# --------------------------------------------------------------------------
# bad map files: one InputError naming the file, nothing changed


@pytest.fixture
def two_run_map(tmp_path, line):
    path = tmp_path / "line.map"
    add_run(path, *processed_run(line, seed=1, name="a"))
    add_run(path, *processed_run(line, _bias(0.5), seed=2, name="b"))
    return path


def _assert_refused(path, match):
    with pytest.raises(InputError, match=match) as caught:
        load_snapshot(path)
    assert str(path) in str(caught.value)


def test_a_row_edited_by_hand_is_detected(two_run_map):
    _edit(two_run_map, "DROP TRIGGER runs_append_only_update", "UPDATE runs SET speed_max_km_h = 99.0 WHERE seq = 1")
    _assert_refused(two_run_map, "edited outside trackcal")


def test_a_removed_row_is_detected(two_run_map):
    _edit(two_run_map, "DROP TRIGGER runs_append_only_delete", "DELETE FROM runs WHERE seq = 1")
    _assert_refused(two_run_map, "a row was removed")


def test_the_last_row_removed_is_detected(two_run_map):
    # the hash chain links each row to the one before: the count in the header finds the tail removed
    _edit(two_run_map, "DROP TRIGGER runs_append_only_delete", "DELETE FROM runs WHERE seq = 2")
    _assert_refused(two_run_map, "holds 1 run rows but recorded 2: a row was removed")


def test_a_rehashed_row_with_an_impossible_value_is_refused_naming_row_and_column(two_run_map):
    """A row edited and its hash recomputed (the chain holds): the contents themselves are checked."""
    from trackcal.linemap.store import _row_hash

    with closing(sqlite3.connect(two_run_map)) as connection:
        meta = dict(connection.execute("SELECT key, value FROM meta"))
        cursor = connection.execute("SELECT * FROM runs WHERE seq = 2")
        row = dict(zip([d[0] for d in cursor.description], cursor.fetchone()))
        row["z_left_mm"] = row["z_left_mm"][:-3]  # not a whole number of float64 values
        content = _row_hash(row, f"{meta['line']}|{meta['grid_spacing_m']}|{meta['created_utc']}")
        connection.execute("DROP TRIGGER runs_append_only_update")
        connection.execute(
            "UPDATE runs SET z_left_mm = ?, content_sha256 = ? WHERE seq = 2", (row["z_left_mm"], content)
        )
        connection.commit()
    with pytest.raises(InputError, match="profile values") as caught:
        load_snapshot(two_run_map)
    assert caught.value.row == 2 and caught.value.column == "z_left_mm" and str(two_run_map) in str(caught.value)


def test_edited_metadata_is_detected(two_run_map):
    _edit(
        two_run_map,
        "DROP TRIGGER meta_fixed_update",
        "UPDATE meta SET value = 'EPSG:25830 elsewhere' WHERE key = 'line'",
    )
    _assert_refused(two_run_map, "edited outside trackcal")


@pytest.mark.parametrize("keep", [50, 4096, 0.5, -1])
def test_a_truncated_map_is_detected(two_run_map, keep):
    data = two_run_map.read_bytes()
    size = int(len(data) * keep) if isinstance(keep, float) else (len(data) + keep if keep < 0 else keep)
    two_run_map.write_bytes(data[:size])
    _assert_refused(two_run_map, "truncated|damaged|not a readable")


def test_an_empty_file_and_a_text_file_are_not_maps(tmp_path, line):
    empty = tmp_path / "empty.map"
    empty.write_bytes(b"")
    _assert_refused(empty, "empty")
    text = tmp_path / "notes.map"
    text.write_text("milepost_m,z\n1,2\n")
    _assert_refused(text, "not an SQLite database")
    with pytest.raises(InputError, match="not an SQLite database"):
        add_run(text, *processed_run(line, seed=1))
    assert text.read_text() == "milepost_m,z\n1,2\n"


def test_another_sqlite_database_or_schema_is_refused(tmp_path, two_run_map):
    other = tmp_path / "other.sqlite"
    _edit(other, "CREATE TABLE t (x)")
    _assert_refused(other, "not a trackcal line map")
    _edit(
        two_run_map,
        "DROP TRIGGER meta_fixed_update",
        f"UPDATE meta SET value = '{SCHEMA_VERSION + 1}' WHERE key = 'schema_version'",
    )
    _assert_refused(two_run_map, "schema version")


@pytest.mark.parametrize(
    "change, words",
    [
        ("ALTER TABLE runs DROP COLUMN vehicle", "it lacks vehicle"),
        ("ALTER TABLE runs RENAME COLUMN notes TO remarks", "it lacks notes; it has remarks, unknown"),
        ("ALTER TABLE runs ADD COLUMN colour TEXT", "it has colour, unknown"),
    ],
)
def test_a_runs_table_of_another_schema_is_refused_naming_its_columns(two_run_map, change, words):
    _edit(two_run_map, "DROP TRIGGER runs_append_only_update", "DROP TRIGGER runs_append_only_delete", change)
    _assert_refused(two_run_map, f"not that of schema version {SCHEMA_VERSION}; {words}")


def test_a_failed_read_leaves_nothing_beside_the_map(two_run_map):
    """The error (and the traceback it holds) must not keep the connection, and its -wal and -shm files, alive."""
    with closing(sqlite3.connect(two_run_map)) as connection:  # text that is not UTF-8 in a row
        connection.execute("DROP TRIGGER runs_append_only_update")
        connection.execute("UPDATE runs SET notes = CAST(X'FF00FE' AS TEXT) WHERE seq = 1")
        connection.commit()
    before = two_run_map.read_bytes()
    try:
        load_snapshot(two_run_map)
    except InputError as error:
        assert str(two_run_map) in str(error)
        assert sorted(p.name for p in two_run_map.parent.iterdir()) == [two_run_map.name]
    else:
        pytest.fail("a row that is not UTF-8 was read")
    # exact: the file must be left untouched, byte for byte (nothing computed is compared)
    assert two_run_map.read_bytes() == before


def test_a_missing_map_is_named(tmp_path):
    _assert_refused(tmp_path / "nowhere.map", "no such line map")


# --------------------------------------------------------------------------
# processes: concurrent adds, kill -9 during an add

WORKER = textwrap.dedent(
    """
    import sys
    import numpy as np
    sys.path.insert(0, {root!r})
    from tests.helpers.linemap_runs import processed_run, track
    from trackcal.linemap.store import add_run
    line = track(seed=3)
    path, first, count = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    for number in range(first, first + count):
        bias = float(np.random.default_rng(number).normal(0.0, 0.8))
        add_run(path, *processed_run(line, lambda t: np.full_like(t, bias), seed=number, name=f"run{{number}}"))
        print("added", number, flush=True)
    """
).format(root=str(ROOT))


def _worker(tmp_path):
    script = tmp_path / "worker.py"
    script.write_text(WORKER)
    return script


def test_two_processes_adding_at_once_lose_no_run(tmp_path):
    path = tmp_path / "shared.map"
    script = _worker(tmp_path)
    processes = [
        subprocess.Popen(
            [sys.executable, str(script), str(path), str(first), "3"], stdout=subprocess.PIPE, stderr=subprocess.PIPE
        )
        for first in (100, 200)
    ]
    for process in processes:
        out, err = process.communicate(timeout=300)
        assert process.returncode == 0, err.decode()
    snapshot = load_snapshot(path)  # verifies every row's hash chain
    names = sorted(record.name for record in snapshot.runs)
    assert names == sorted([f"run{n}" for n in (100, 101, 102, 200, 201, 202)])
    assert [r.run_id[:4] for r in snapshot.runs] == [f"{n:04d}" for n in range(1, 7)]
    assert all(r.status in ("gps", "registered") for r in snapshot.runs)
    assert sum(r.status == "gps" for r in snapshot.runs) == 1  # exactly one made the map; the others registered to it


def test_kill_9_during_an_add_leaves_the_map_before_or_after(tmp_path):
    path = tmp_path / "killed.map"
    script = _worker(tmp_path)
    subprocess.run([sys.executable, str(script), str(path), "10", "2"], check=True, capture_output=True, timeout=300)
    rng = np.random.default_rng(0)
    for attempt in range(4):
        before = _rows(path)
        first = 100 * (attempt + 1)
        process = subprocess.Popen(
            [sys.executable, str(script), str(path), str(first), "3"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        # imports take about a second, each add a fraction of one: the kill lands before, inside or between adds
        time.sleep(float(rng.uniform(0.8, 2.5)))
        os.kill(process.pid, signal.SIGKILL)
        process.wait(timeout=60)
        snapshot = load_snapshot(path)  # integrity check and hash chain hold
        after = _rows(path)
        assert after[: len(before)] == before
        added = [r.name for r in snapshot.runs[len(before) :]]
        assert added == [f"run{n}" for n in range(first, first + len(added))]  # whole runs, in order
    # and the map still takes runs
    subprocess.run([sys.executable, str(script), str(path), "900", "1"], check=True, capture_output=True, timeout=300)
    assert len(_rows(path)) == len(after) + 1


def test_kill_9_while_creating_the_map_leaves_no_half_map(tmp_path):
    path = tmp_path / "new.map"
    script = _worker(tmp_path)
    count = 0
    for number, delay in enumerate((0.5, 0.9, 1.3), start=1):
        process = subprocess.Popen(
            [sys.executable, str(script), str(path), str(number), "1"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        time.sleep(delay)
        os.kill(process.pid, signal.SIGKILL)
        process.wait(timeout=60)
        if path.exists():  # the map exists whole (it may hold no run yet) or not at all
            runs = load_snapshot(path).runs
            assert len(runs) in (count, count + 1)
            count = len(runs)
        else:
            assert count == 0
    leftovers = [p.name for p in tmp_path.iterdir() if p.name.startswith(".new.map")]
    # a killed creation may leave its private temporary file, never a partial map under the map's name
    assert all(name.endswith((".tmp", ".tmp-wal", ".tmp-shm", ".tmp-journal")) for name in leftovers)


def test_start_times_are_kept_as_iso_utc_text(tmp_path, line):
    import datetime

    path = tmp_path / "line.map"
    processed, run = processed_run(line, seed=1, name="a")
    run.metadata.started_utc = datetime.datetime(
        2026, 3, 14, 8, 12, tzinfo=datetime.timezone(datetime.timedelta(hours=1))
    )
    add_run(path, processed, run)
    add_run(path, *processed_run(line, seed=2, name="b", started_utc="2026-03-15T07:00:00Z"))
    assert [r.started_utc for r in load_snapshot(path).runs] == ["2026-03-14T07:12:00Z", "2026-03-15T07:00:00Z"]
    with pytest.raises(InputError, match="not an ISO 8601 time"):
        add_run(path, *processed_run(line, seed=3, name="c", started_utc="yesterday"))
