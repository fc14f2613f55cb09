"""write_run against read_run and against the files themselves (read back with the csv module)."""

from __future__ import annotations

import csv
import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from trackcal.io.atomic import run_sha256
from trackcal.errors import InputError
from trackcal.io.run import STANDARD_GRAVITY_M_PER_S2, Run
from trackcal.io.outputs import read_defects_csv, read_profile_csv, write_defects_csv, write_profile_csv
from trackcal.io.run_reader import read_run
from trackcal.io.run_writer import RunExistsError, write_run

DATA = Path(__file__).resolve().parents[1] / "data"
HANDMADE = DATA / "runs" / "handmade"


def _csv_columns(path: Path) -> dict[str, list[str]]:
    with open(path, newline="", encoding="utf-8") as stream:
        rows = list(csv.reader(stream))
    return {name: [row[k] for row in rows[1:]] for k, name in enumerate(rows[0])}


def _assert_same_run(first: Run, second: Run) -> None:
    assert first.metadata == second.metadata
    # exact: written with the shortest round-trip repr and read back by a correctly rounded parser
    np.testing.assert_array_equal(first.accel.time_s, second.accel.time_s)
    assert list(first.accel.channels) == list(second.accel.channels)
    for name in first.accel.channels:
        # exact: written with the shortest round-trip repr and read back by a correctly rounded parser
        np.testing.assert_array_equal(first.accel.channels[name], second.accel.channels[name])
    for field in dataclasses.fields(first.gps):
        # exact: written with the shortest round-trip repr and read back by a correctly rounded parser
        np.testing.assert_array_equal(getattr(first.gps, field.name), getattr(second.gps, field.name))
    assert (first.trolley is None) == (second.trolley is None)
    if first.trolley is not None:
        for field in dataclasses.fields(first.trolley):
            a, b = getattr(first.trolley, field.name), getattr(second.trolley, field.name)
            assert (a is None) == (b is None)
            if a is not None:
                # exact: written with the shortest round-trip repr and read back by a correctly rounded parser
                np.testing.assert_array_equal(a, b)


def test_handmade_read_write_read_is_identical(tmp_path):
    original = read_run(HANDMADE, require_trolley=True)
    written = write_run(original, tmp_path / "copy")
    assert written == tmp_path / "copy"
    again = read_run(written, require_trolley=True)
    _assert_same_run(original, again)
    assert again.metadata.vehicle_defaulted == ("m2_kg", "k2_N_per_m", "c2_N_s_per_m")
    assert again.metadata.reference.travel_given


def test_handmade_values_come_through_unchanged(tmp_path):
    """The file's text (at most 12 significant digits) is written back as the same numbers."""
    write_run(read_run(HANDMADE), tmp_path / "copy")
    for name in ("accel.csv", "gps.csv", "trolley.csv"):
        source, copy = _csv_columns(HANDMADE / name), _csv_columns(tmp_path / "copy" / name)
        assert list(source) == list(copy)
        for column in source:
            assert [float(v) for v in source[column]] == [float(v) for v in copy[column]], (name, column)


def test_write_run_is_byte_reproducible(tmp_path):
    run = read_run(HANDMADE)
    write_run(run, tmp_path / "a")
    write_run(run, tmp_path / "b")
    write_run(read_run(tmp_path / "a"), tmp_path / "c")  # write -> read -> write
    for name in ("run.yaml", "accel.csv", "gps.csv", "trolley.csv"):
        # exact: the same code on the same inputs on one machine gives the same bits
        # (across machines the outputs agree only to rounding)
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
        # exact: the same code on the same inputs on one machine gives the same bits
        # (across machines the outputs agree only to rounding)
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "c" / name).read_bytes()
    assert run_sha256(tmp_path / "a") == run_sha256(tmp_path / "b") == run_sha256(tmp_path / "c")


def test_full_precision_values_survive_to_12_significant_digits(tmp_path):
    run = read_run(HANDMADE)
    rng = np.random.default_rng(20240601)
    channels = {name: rng.normal(scale=3.0, size=values.size) for name, values in run.accel.channels.items()}
    noisy = dataclasses.replace(run, accel=dataclasses.replace(run.accel, channels=channels))
    back = read_run(write_run(noisy, tmp_path / "noisy"))
    for name, values in channels.items():
        np.testing.assert_allclose(back.accel.channels[name], values, rtol=5e-12, atol=0)


def test_writing_in_g_divides_by_standard_gravity(tmp_path):
    run = read_run(HANDMADE)
    spec = dataclasses.replace(run.metadata.accelerometers, units="g")
    in_g = dataclasses.replace(run, metadata=dataclasses.replace(run.metadata, accelerometers=spec))
    write_run(in_g, tmp_path / "g")
    assert yaml.safe_load((tmp_path / "g" / "run.yaml").read_text())["accelerometers"]["units"] == "g"
    file_values = _csv_columns(tmp_path / "g" / "accel.csv")
    source_values = _csv_columns(HANDMADE / "accel.csv")
    for name in run.accel.channels:
        in_file = np.array([float(v) for v in file_values[name]])
        in_m_per_s2 = np.array([float(v) for v in source_values[name]])
        np.testing.assert_allclose(in_file, in_m_per_s2 / 9.80665, rtol=1e-11, atol=1e-15)
    back = read_run(tmp_path / "g")
    assert back.metadata.accelerometers.units == "g"
    for name in run.accel.channels:  # the reader multiplies back: m/s^2 inside
        np.testing.assert_allclose(back.accel.channels[name], run.accel.channels[name], rtol=1e-11, atol=1e-15)


def test_reading_g_multiplies_by_standard_gravity(tmp_path):
    folder = tmp_path / "run"
    shutil.copytree(HANDMADE, folder)
    text = (folder / "run.yaml").read_text().replace("units: m/s^2", "units: g")
    (folder / "run.yaml").write_text(text)
    in_g = read_run(folder)
    in_si = read_run(HANDMADE)
    for name in in_si.accel.channels:
        # exact: one IEEE multiplication by g on each side, correctly rounded
        np.testing.assert_array_equal(in_g.accel.channels[name], in_si.accel.channels[name] * STANDARD_GRAVITY_M_PER_S2)


def test_written_run_yaml_is_plain_yaml_with_the_format_keys(tmp_path):
    write_run(read_run(HANDMADE), tmp_path / "copy")
    document = yaml.safe_load((tmp_path / "copy" / "run.yaml").read_text())
    assert document == {
        "format": "run/1",
        "name": "handmade-alicante-ne",
        "vehicle": {"m1_kg": 130, "k1_N_per_m": 15500000, "wheelbase_m": 1.8},
        "accelerometers": {
            "sample_rate_hz": 100,
            "units": "m/s^2",
            "channels": {
                "az_a1_left": {"axle": 1, "rail": "left"},
                "az_a1_right": {"axle": 1, "rail": "right"},
                "az_a2_left": {"axle": 2, "rail": "left"},
                "az_a2_right": {"axle": 2, "rail": "right"},
            },
        },
        "survey": {"crs": "EPSG:23030"},
        "reference": {"milepost_m": 40038, "x": 746916.579, "y": 4267605.15, "travel": "increasing"},
    }


def test_awkward_names_and_numbers_round_trip(tmp_path):
    run = read_run(HANDMADE)
    metadata = dataclasses.replace(
        run.metadata,
        name="line 1: 'Hospital' -> Finestrat # am, yes",
        vehicle=run.metadata.vehicle.replace(k1_N_per_m=1.234e-20, m2_kg=1e20),
        vehicle_defaulted=("c2_N_s_per_m",),
        reference=dataclasses.replace(run.metadata.reference, travel="decreasing", travel_given=True),
    )
    renamed = {"yes": "az_a1_left", "a b": "az_a1_right", "1": "az_a2_left", "az:x": "az_a2_right"}
    channels = tuple(
        dataclasses.replace(c, name=next(k for k, v in renamed.items() if v == c.name))
        for c in metadata.accelerometers.channels
    )
    metadata = dataclasses.replace(
        metadata, accelerometers=dataclasses.replace(metadata.accelerometers, channels=channels)
    )
    accel = dataclasses.replace(run.accel, channels={k: run.accel.channels[v] for k, v in renamed.items()})
    odd = dataclasses.replace(run, metadata=metadata, accel=accel)
    back = read_run(write_run(odd, tmp_path / "odd"))
    assert back.metadata == metadata


def test_run_without_trolley_writes_no_trolley_file(tmp_path):
    run = dataclasses.replace(read_run(HANDMADE), trolley=None)
    write_run(run, tmp_path / "bare")
    assert sorted(p.name for p in (tmp_path / "bare").iterdir()) == ["accel.csv", "gps.csv", "run.yaml"]
    with pytest.raises(InputError) as caught:
        read_run(tmp_path / "bare", require_trolley=True)
    assert caught.value.path.name == "trolley.csv"


def test_trolley_without_milepost_column(tmp_path):
    run = read_run(HANDMADE)
    run = dataclasses.replace(run, trolley=dataclasses.replace(run.trolley, milepost_m=None))
    back = read_run(write_run(run, tmp_path / "nomp"))
    assert back.trolley.milepost_m is None
    assert _csv_columns(tmp_path / "nomp" / "trolley.csv").keys() == {"x", "y", "z_left_mm", "z_right_mm"}


def test_write_run_refuses_an_existing_folder_unless_told(tmp_path):
    run = read_run(HANDMADE)
    target = write_run(run, tmp_path / "run")
    with pytest.raises(RunExistsError):
        write_run(run, target)
    changed = dataclasses.replace(run, metadata=dataclasses.replace(run.metadata, name="second"))
    write_run(changed, target, overwrite=True)
    assert read_run(target).metadata.name == "second"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no temporary or backup folder left


def test_write_run_never_replaces_a_folder_that_is_not_a_run(tmp_path):
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "thesis.tex").write_text("years of work")
    with pytest.raises(RunExistsError):
        write_run(read_run(HANDMADE), precious, overwrite=True)
    assert (precious / "thesis.tex").read_text() == "years of work"


def test_write_run_rejects_inconsistent_runs_before_touching_the_disk(tmp_path):
    run = read_run(HANDMADE)
    short = dict(run.accel.channels)
    short["az_a1_left"] = short["az_a1_left"][:-1]
    broken = dataclasses.replace(run, accel=dataclasses.replace(run.accel, channels=short))
    with pytest.raises(ValueError, match="differ in length"):
        write_run(broken, tmp_path / "parent" / "run")
    missing = {k: v for k, v in run.accel.channels.items() if k != "az_a2_right"}
    with pytest.raises(ValueError, match="channels"):
        write_run(dataclasses.replace(run, accel=dataclasses.replace(run.accel, channels=missing)), tmp_path / "run")
    gps_nan = run.gps.latitude_deg.copy()
    gps_nan[3] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        write_run(dataclasses.replace(run, gps=dataclasses.replace(run.gps, latitude_deg=gps_nan)), tmp_path / "run")
    assert list(tmp_path.iterdir()) == []


def test_extra_columns_are_allowed_and_recorded(tmp_path):
    folder = tmp_path / "run"
    shutil.copytree(HANDMADE, folder)
    lines = (folder / "accel.csv").read_text().splitlines()
    lines = [lines[0] + ",temperature_c,note"] + [line + ",21.5,ok" for line in lines[1:]]
    (folder / "accel.csv").write_text("\n".join(lines) + "\n")
    lines = (folder / "gps.csv").read_text().splitlines()
    (folder / "gps.csv").write_text("\n".join([lines[0] + ",hdop"] + [line + ",0.9" for line in lines[1:]]) + "\n")
    run = read_run(folder)
    assert run.extra_columns == {"accel.csv": ["temperature_c", "note"], "gps.csv": ["hdop"]}
    _assert_same_run(run, read_run(HANDMADE))


# --- outputs --------------------------------------------------------------


def test_profile_csv_has_both_rails_and_nan_for_a_missing_one(tmp_path):
    milepost = 40000.0 + 0.25 * np.arange(9)
    left = np.sin(milepost)
    path = write_profile_csv(tmp_path / "profile.csv", milepost, left, None)
    columns = _csv_columns(path)
    assert list(columns) == ["milepost_m", "z_left_mm", "z_right_mm"]
    assert columns["z_right_mm"] == ["NaN"] * 9
    assert [float(v) for v in columns["milepost_m"]] == milepost.tolist()
    back_milepost, back_left, back_right = read_profile_csv(path)
    # exact: written with the shortest round-trip repr and read back by a correctly rounded parser
    np.testing.assert_array_equal(back_milepost, milepost)
    np.testing.assert_allclose(back_left, left, rtol=5e-12)
    assert np.all(np.isnan(back_right))


def test_profile_csv_rejects_a_grid_that_is_not_uniform(tmp_path):
    with pytest.raises(ValueError, match="uniform"):
        write_profile_csv(tmp_path / "p.csv", np.array([0.0, 1.0, 3.0]), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="values"):
        write_profile_csv(tmp_path / "p.csv", np.arange(3.0), np.zeros(2), np.zeros(3))
    assert list(tmp_path.iterdir()) == []


@dataclasses.dataclass
class _Defect:
    rail: str
    kind: str
    start_m: float
    end_m: float
    peak_milepost_m: float
    value_mm: float
    limit_mm: float
    band: str = "D1"  # extra attribute: ignored


def test_defects_csv_columns_and_values(tmp_path):
    defects = [
        _Defect("left", "difference", 40010.5, 40012.0, 40011.25, -27.5, 25.0),
        {
            "rail": "right",
            "kind": "variation",
            "start_m": 40100.0,
            "end_m": 40103.0,
            "peak_milepost_m": 40101.5,
            "value_mm": 9.125,
            "limit_mm": 8.0,
            "speed_km_h": 40,
        },
    ]
    path = write_defects_csv(tmp_path / "defects.csv", defects)
    assert path.read_text().splitlines() == [
        "rail,kind,start_m,end_m,peak_milepost_m,value_mm,limit_mm",
        "left,difference,40010.5,40012,40011.25,-27.5,25",
        "right,variation,40100,40103,40101.5,9.125,8",
    ]
    assert read_defects_csv(path)[1] == {k: v for k, v in defects[1].items() if k != "speed_km_h"}


def test_empty_defects_csv_has_its_header(tmp_path):
    path = write_defects_csv(tmp_path / "defects.csv", [])
    assert path.read_text() == "rail,kind,start_m,end_m,peak_milepost_m,value_mm,limit_mm\n"
    assert read_defects_csv(path) == []


def test_defects_csv_rejects_bad_entries(tmp_path):
    good = dict(rail="left", kind="variation", start_m=0, end_m=1, peak_milepost_m=0.5, value_mm=9, limit_mm=8)
    with pytest.raises(ValueError, match="kind"):
        write_defects_csv(tmp_path / "d.csv", [{**good, "kind": "twist"}])
    with pytest.raises(ValueError, match="peak_milepost_m"):
        write_defects_csv(tmp_path / "d.csv", [{k: v for k, v in good.items() if k != "peak_milepost_m"}])
    assert list(tmp_path.iterdir()) == []


def test_started_utc_and_antenna_round_trip(tmp_path):
    import datetime

    original = read_run(HANDMADE, require_trolley=True)
    assert original.metadata.started_utc is None and original.metadata.antenna_from_axle1_m is None
    moment = datetime.datetime(2026, 3, 14, 7, 12, 0, 500000, tzinfo=datetime.timezone.utc)
    metadata = dataclasses.replace(original.metadata, started_utc=moment, antenna_from_axle1_m=-0.75)
    written = write_run(dataclasses.replace(original, metadata=metadata), tmp_path / "copy")
    text = (written / "run.yaml").read_text()
    assert "started_utc: 2026-03-14T07:12:00.500000Z" in text and "antenna_from_axle1_m: -0.75" in text
    again = read_run(written)
    # exact: written with the shortest round-trip repr and read back by a correctly rounded parser
    assert again.metadata.started_utc == moment and again.metadata.antenna_from_axle1_m == -0.75
    assert again.metadata.vehicle == original.metadata.vehicle


@pytest.mark.parametrize(
    "line, message",
    [
        ("started_utc: 2026-03-14T08:12:00+01:00", "must be in UTC"),
        ("started_utc: yesterday", "not an ISO 8601"),
    ],
)
def test_bad_started_utc_is_one_error(tmp_path, line, message):
    folder = tmp_path / "run"
    shutil.copytree(HANDMADE, folder)
    text = (folder / "run.yaml").read_text()
    (folder / "run.yaml").write_text(text.replace("format: run/1\n", f"format: run/1\n{line}\n"))
    with pytest.raises(InputError, match=message):
        read_run(folder)


def test_antenna_from_run_yaml_is_used_and_the_command_line_wins():
    from trackcal.positioning.samples import locate_samples

    run = read_run(HANDMADE)
    base = locate_samples(run)
    moved = locate_samples(
        dataclasses.replace(run, metadata=dataclasses.replace(run.metadata, antenna_from_axle1_m=2.0))
    )
    given = locate_samples(
        dataclasses.replace(run, metadata=dataclasses.replace(run.metadata, antenna_from_axle1_m=2.0)),
        antenna_from_axle1_m=0.0,
    )
    direction = 1 if base.direction == "increasing" else -1
    # axle 1 is 2 m ahead of the antenna along the travel
    np.testing.assert_allclose(moved.milepost_m - base.milepost_m, 2.0 * direction, atol=1e-9)
    np.testing.assert_allclose(given.milepost_m, base.milepost_m, atol=1e-9)
    assert any("(run.yaml)" in note for note in moved.notes)
