"""read_run details beyond the bad-run corpus: tolerated variations and located errors."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from trackcal.errors import InputError
from trackcal.io.run_reader import read_gps, read_metadata, read_run
from trackcal.io.paramfile import table3_vehicle

DATA = Path(__file__).resolve().parents[1] / "data"
BASE = DATA / "bad_runs" / "valid_base"
HANDMADE = DATA / "runs" / "handmade"


@pytest.fixture
def run_folder(tmp_path):
    folder = tmp_path / "run"
    shutil.copytree(BASE, folder)
    return folder


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))


def _error(folder: Path, **keywords) -> InputError:
    with pytest.raises(InputError) as caught:
        read_run(folder, **keywords)
    return caught.value


def test_handmade_metadata():
    run = read_run(HANDMADE)
    metadata = run.metadata
    assert metadata.name == "handmade-alicante-ne"
    assert metadata.vehicle == table3_vehicle().replace(m1_kg=130.0, k1_N_per_m=1.55e7, wheelbase_m=1.8)
    # exact: a decimal written in the file is parsed to the nearest double, as is the literal here
    assert metadata.accelerometers.sample_rate_hz == 100.0
    assert [c.name for c in metadata.accelerometers.channels_of("left")] == ["az_a1_left", "az_a2_left"]
    assert metadata.survey_crs == "EPSG:23030"
    # exact: a decimal written in the file is parsed to the nearest double, as is the literal here
    assert metadata.reference.milepost_m == 40038.0 and metadata.reference.travel == "increasing"
    assert run.path == HANDMADE
    assert run.accel.time_s.dtype == np.float64
    assert run.gps.time_s.size == 146  # 150 fixes at 5 Hz minus the 4 of the gap


def test_run_yaml_path_is_accepted():
    assert read_run(HANDMADE / "run.yaml").path == HANDMADE


def test_defaults_where_run_yaml_leaves_things_out(run_folder):
    path = run_folder / "run.yaml"
    lines = path.read_text().splitlines(keepends=True)
    drop = ("name:", "vehicle:", "  m1_kg", "  k1_N", "  wheelbase", "  travel:")
    path.write_text("".join(line for line in lines if not line.startswith(drop)))
    metadata = read_metadata(path)
    assert metadata.name == "run"  # the folder's name
    assert metadata.vehicle == table3_vehicle()
    assert metadata.vehicle_defaulted == ("m1_kg", "m2_kg", "k1_N_per_m", "k2_N_per_m", "c2_N_s_per_m", "wheelbase_m")
    assert metadata.reference.travel == "increasing" and metadata.reference.travel_given is False


def test_travel_decreasing(run_folder):
    _edit(run_folder / "run.yaml", "travel: increasing", "travel: decreasing")
    reference = read_metadata(run_folder / "run.yaml").reference
    assert reference.travel == "decreasing" and reference.travel_given


def test_bad_travel_suggests(run_folder):
    _edit(run_folder / "run.yaml", "travel: increasing", "travel: increasin")
    error = _error(run_folder)
    assert error.column == "reference.travel" and "did you mean 'increasing'" in str(error)


def test_unknown_top_level_key_suggests(run_folder):
    _edit(run_folder / "run.yaml", "survey:", "surveys:")
    error = _error(run_folder)
    assert error.column == "surveys" and "did you mean 'survey'" in str(error)


def test_invalid_yaml_names_the_line(run_folder):
    _edit(run_folder / "run.yaml", "  units: m/s^2\n", "  units: [m/s^2\n")
    error = _error(run_folder)
    assert error.path.name == "run.yaml" and "not valid YAML" in str(error) and "line" in str(error)


def test_projected_crs_in_feet_is_rejected(run_folder):
    _edit(run_folder / "run.yaml", "crs: EPSG:23030", "crs: EPSG:2229")
    error = _error(run_folder)
    assert error.column == "survey.crs" and "metres" in str(error)


def test_other_metric_projected_crs_is_accepted(run_folder):
    _edit(run_folder / "run.yaml", "crs: EPSG:23030", "crs: EPSG:25830")
    assert read_metadata(run_folder / "run.yaml").survey_crs == "EPSG:25830"


def test_two_channels_on_one_wheel_are_rejected(run_folder):
    _edit(run_folder / "run.yaml", "az_a2_right: {axle: 2, rail: right}", "az_a2_right: {axle: 1, rail: right}")
    error = _error(run_folder)
    assert "az_a1_right" in str(error) and "both on axle 1" in str(error)


def test_header_whitespace_bom_crlf_and_trailing_blank_lines_are_tolerated(run_folder):
    reference = read_run(BASE)
    path = run_folder / "accel.csv"
    lines = path.read_text().splitlines()
    lines[0] = " , ".join(lines[0].split(","))
    path.write_bytes(("\ufeff" + "\r\n".join(lines) + "\r\n\r\n\r\n").encode("utf-8"))
    run = read_run(run_folder)
    for name, values in reference.accel.channels.items():
        # exact: every cell is parsed by a correctly rounded parser, whatever the header's spacing and line ends
        np.testing.assert_array_equal(run.accel.channels[name], values)


def test_a_blank_line_inside_is_an_empty_row_at_its_place(run_folder):
    path = run_folder / "accel.csv"
    lines = path.read_text().splitlines()
    lines.insert(31, "")  # becomes data row 31
    path.write_text("\n".join(lines) + "\n")
    error = _error(run_folder)
    assert error.row == 31 and error.column == "t" and "empty" in str(error)


def test_duplicate_column_is_rejected(run_folder):
    path = run_folder / "gps.csv"
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0] + ",lat"] + [line + ",1" for line in lines[1:]]) + "\n")
    error = _error(run_folder)
    assert error.path == path and error.column == "lat" and "more than once" in str(error)


def test_empty_file(run_folder):
    (run_folder / "accel.csv").write_text("")
    error = _error(run_folder)
    assert error.path.name == "accel.csv" and "empty" in str(error)


def test_missing_trolley_is_fine_unless_required(run_folder):
    (run_folder / "trolley.csv").unlink()
    assert read_run(run_folder).trolley is None
    error = _error(run_folder, require_trolley=True)
    assert error.path == run_folder / "trolley.csv" and "calibrate" in str(error)


def test_gps_gaps_and_integer_cells_are_fine(tmp_path):
    path = tmp_path / "gps.csv"
    path.write_text("t,lat,lon,alt\n0,38,-1,10\n7,38.001,-1,10\n7.2,38.002,-1,11\n")
    gps = read_gps(path)
    # exact: a decimal written in the file is parsed to the nearest double, as is the literal here
    np.testing.assert_array_equal(gps.time_s, [0.0, 7.0, 7.2])
    assert gps.latitude_deg.dtype == np.float64


def test_a_folder_that_does_not_exist(tmp_path):
    error = _error(tmp_path / "nowhere")
    assert error.path == tmp_path / "nowhere" and "does not exist" in str(error)


def test_accel_needs_two_rows(run_folder):
    path = run_folder / "accel.csv"
    path.write_text("\n".join(path.read_text().splitlines()[:2]) + "\n")
    error = _error(run_folder)
    assert error.path == path and "at least 2" in str(error)


def test_large_recording_reads(tmp_path):
    """250 000 rows (41 min at 100 Hz): correct values, first bad row found at the end."""
    folder = tmp_path / "big"
    shutil.copytree(BASE, folder)
    count = 250_000
    t = np.arange(count) / 100.0
    cells = [[f"{v:.6f}" for v in row] for row in np.column_stack([t, np.sin(t)[:, None] * np.arange(1, 5)]).tolist()]
    values = np.array([[float(cell) for cell in row[1:]] for row in cells])
    body = "\n".join(",".join(row) for row in cells)
    header = "t,az_a1_left,az_a1_right,az_a2_left,az_a2_right\n"
    (folder / "accel.csv").write_text(header + body + "\n")
    run = read_run(folder)
    # exact: the same text parsed by two correctly rounded parsers (Python's float and the reader's)
    np.testing.assert_array_equal(run.accel.channels["az_a2_right"], values[:, 3])
    lines = (header + body).split("\n")
    lines[count] = lines[count].rsplit(",", 1)[0] + ",nan"
    (folder / "accel.csv").write_text("\n".join(lines) + "\n")
    error = _error(folder)
    assert error.row == count and error.column == "az_a2_right"


@pytest.mark.parametrize("name", ["' az'", '"a,b"', "12"])
def test_channel_names_that_cannot_be_csv_columns(run_folder, name):
    _edit(run_folder / "run.yaml", "az_a1_left: {axle", f"{name}: {{axle")
    error = _error(run_folder)
    assert error.path.name == "run.yaml" and "cannot be a column" in str(error)


def test_true_false_cells_are_not_numbers(tmp_path):
    path = tmp_path / "gps.csv"
    path.write_text("t,lat,lon,alt\n0,38,-1,True\n1,38,-1,False\n")
    with pytest.raises(InputError) as caught:
        read_gps(path)
    assert caught.value.column == "alt" and caught.value.row == 1 and "not a number" in str(caught.value)


def test_day_of_service_keys_started_utc_travel_both_antenna(tmp_path):
    # run-format.md's optional parts for a day of service: read, checked, written back.
    import shutil

    from trackcal.errors import InputError
    from trackcal.io.run_reader import read_metadata, read_run
    from trackcal.io.run_writer import write_run

    handmade = Path(__file__).resolve().parents[1] / "data" / "runs" / "handmade"
    folder = tmp_path / "day"
    shutil.copytree(handmade, folder)
    text = (folder / "run.yaml").read_text()
    text = text.replace("format: run/1\n", "format: run/1\nstarted_utc: 2026-03-14T07:12:00Z\n")
    import re

    text = re.sub(r"^vehicle:.*$", "vehicle:\n  antenna_from_axle1_m: 0.4", text, count=1, flags=re.M)
    text = text.replace("travel: increasing", "travel: both")
    (folder / "run.yaml").write_text(text)
    metadata = read_metadata(folder / "run.yaml")
    assert metadata.started_utc.isoformat() == "2026-03-14T07:12:00+00:00"
    # exact: a decimal written in the file is parsed to the nearest double, as is the literal here
    assert metadata.antenna_from_axle1_m == 0.4
    assert metadata.reference.travel == "both"
    copy = write_run(read_run(folder), tmp_path / "copy")
    again = read_metadata(copy / "run.yaml")
    assert (again.started_utc, again.antenna_from_axle1_m, again.reference.travel) == (
        metadata.started_utc,
        0.4,
        "both",
    )
    (folder / "run.yaml").write_text(text.replace("2026-03-14T07:12:00Z", "yesterday"))
    with pytest.raises(InputError, match="started_utc 'yesterday' is not an ISO 8601 date and time") as caught:
        read_metadata(folder / "run.yaml")
    assert caught.value.column == "started_utc"
