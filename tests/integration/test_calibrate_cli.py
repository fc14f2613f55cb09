"""``trackcal calibrate`` on the shipped simulated line (richer bogie, two high-pass corners, gain errors).

The truth of data/lines/alicante-l1 is not the fitted model: a bogie with
pitch and roll, track masses under the wheels, Hertz contact, a 0.5 Hz
sensor high-pass *and* 0.1 Hz AC coupling, a 40 Hz anti-alias filter, 1 %
gain errors, GPS positioning. Calibrated on 156.5 m, validated on two
windows that do not overlap the stretch (nor its 100 m of FFT context).
"""

import numpy as np
import pytest

from trackcal.calib.error_measure import ErrorMeasure
from trackcal.io.atomic import run_sha256
from trackcal.cli import main
from trackcal.workflows.calibrate import build_problems
from trackcal.io.paramfile import load_parameters
from trackcal.io.shipped import LINES_DIR
from trackcal.io.run_reader import read_run

RUN = LINES_DIR / "alicante-l1" / "run"
STRETCH = (38300.0, 38456.5)
VALIDATION = [(38700.0, 38856.5), (39300.0, 39456.5)]


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    out = tmp_path_factory.mktemp("calibrate") / "parameters.yaml"
    argv = [
        "calibrate",
        str(RUN),
        "--stretch",
        f"{STRETCH[0]}:{STRETCH[1]}",
        "--out",
        str(out),
        "--trials",
        "40",
        "--starts",
        "2",
        "--seed",
        "3",
        "--holdout",
        "0.2",
        "--no-identifiability",
        "--no-progress",
    ]
    for window in VALIDATION:
        argv += ["--validate", f"{window[0]}:{window[1]}"]
    assert main(argv) == 0
    return out


def test_parameter_file_has_provenance_and_reloads(calibrated):
    parameters = load_parameters(calibrated)
    assert parameters.variant == "sensor" and set(parameters.rails) == {"left", "right"}
    provenance = parameters.provenance
    assert provenance["data_sha256"] == run_sha256(RUN)
    assert provenance["stretch_m"] == list(STRETCH) and provenance["seed"] == 3 and provenance["method"] == "hybrid"
    for rail in ("left", "right"):
        assert "holdout" in provenance["rails"][rail] and len(provenance["rails"][rail]["validation_rms_mm"]) == 2


def test_calibrated_parameters_beat_table2_on_validation_windows(calibrated):
    parameters = load_parameters(calibrated)
    run = read_run(RUN, require_trolley=True)
    paper, _ = build_problems(run, ("left", "right"), STRETCH, variant="paper")
    sensor, _ = build_problems(run, ("left", "right"), STRETCH, variant="sensor")
    for rail in ("left", "right"):
        values = parameters.rails[rail].all_values()
        for window in VALIDATION:
            table2 = ErrorMeasure(paper[rail].with_stretch(window)).values_misfit_rms_mm(
                {}
            )  # Table 2 + Table 3, no offset
            fitted = ErrorMeasure(sensor[rail].with_stretch(window)).values_misfit_rms_mm(values)
            assert fitted < 0.6 * table2, (rail, window, fitted, table2)
            # the file's record is the same number
            assert parameters.provenance["rails"][rail]["validation_rms_mm"][
                f"{window[0]:g}:{window[1]:g}"
            ] == pytest.approx(fitted, rel=1e-9)
        assert np.isfinite(parameters.rails[rail].position_offset_m)


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--stretch", "38400:38300"], "need A < B"),
        (["--stretch", "38300:38456.5", "--validate", "38400:38600"], "overlaps the stretch"),
        (["--stretch", "38300:38456.5", "--free", "gain,sensor_corner"], "did you mean 'sensor_corner_hz'"),
        (["--stretch", "38300:38456.5", "--rails", "middle"], "no channel on the 'middle' rail"),
    ],
)
def test_bad_arguments_are_one_line_errors(tmp_path, capsys, extra, message):
    out = tmp_path / "p.yaml"
    code = main(["calibrate", str(RUN), "--out", str(out), "--no-progress", "--trials", "2", *extra])
    assert code == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and message in error[0]
    assert not out.exists()


def test_one_run_records_its_timing_and_what_was_assumed(calibrated):
    import yaml

    parameters = load_parameters(calibrated)
    timing = parameters.timing
    assert timing is not None and timing.runs[0]["data_sha256"] == run_sha256(RUN)
    assert timing.diagnostics["within_condition_number"] is None or timing.diagnostics["within_condition_number"] > 1
    true_delay = yaml.safe_load((RUN.parent / "truth" / "summary.yaml").read_text())["timing"]["delay_s"]
    print(
        f"\none pass: {timing.method}, delay {timing.delay_s:.4f} s, "
        f"SE {timing.delay_standard_error_s}, true {true_delay:.4f} s; {timing.assumption}"
    )
    if timing.separable:
        # the stretch brakes from 70 to 40 km/h: the speed varies within the pass
        assert timing.method == "within_passes"
        assert abs(timing.delay_s - true_delay) <= 2 * timing.delay_standard_error_s
    else:
        # exact: the value given is passed through unchanged, no arithmetic (the prior delay)
        assert timing.method == "prior" and timing.delay_s == 0.0 and "NOT separable" in timing.assumption


@pytest.fixture(scope="module")
def line_map_with_a_second_pass(tmp_path_factory):
    """A line map of the shipped run and of the same recording as another pass (no survey), kept under recordings/."""
    import dataclasses

    from trackcal.io.run_writer import write_run

    root = tmp_path_factory.mktemp("map-recordings")
    shipped = read_run(RUN)
    second = write_run(
        dataclasses.replace(
            shipped, metadata=dataclasses.replace(shipped.metadata, name="second-pass"), trolley=None, path=None
        ),
        root / "recordings" / "day-1" / "second-pass",
    )
    line_map = root / "line.map"
    for folder, out in ((RUN, "first"), (second, "second")):
        assert main(["process", str(folder), "--map", str(line_map), "--out", str(root / out), "--no-progress"]) == 0
    return root, line_map, second


def test_calibrate_with_a_map_takes_the_runs_whose_recordings_are_found(line_map_with_a_second_pass, capsys):
    """``--map``: the map's runs found again by their recordings' hashes under --recordings, and calibrated on."""
    root, line_map, second = line_map_with_a_second_pass
    capsys.readouterr()
    out = root / "parameters.yaml"
    recordings = root / "recordings"
    assert (
        main(
            [
                "calibrate",
                str(RUN),
                "--map",
                str(line_map),
                "--recordings",
                str(recordings),
                "--stretch",
                f"{STRETCH[0]}:{STRETCH[1]}",
                "--out",
                str(out),
                "--chain-passes",
                "first",
                "--trials",
                "5",
                "--starts",
                "1",
                "--no-identifiability",
                "--no-progress",
            ]
        )
        == 0
    )
    # the surveyed run is in the map too, but given: neither found again nor missing
    assert f"line map {line_map}: 1 of its 1 runs found under {recordings}" in capsys.readouterr().out
    assert [entry["data_sha256"] for entry in load_parameters(out).timing.runs] == [run_sha256(RUN), run_sha256(second)]


def test_a_map_run_whose_recording_is_not_found_is_named(line_map_with_a_second_pass, tmp_path):
    from trackcal.workflows.map_recordings import find_map_recordings

    root, line_map, second = line_map_with_a_second_pass
    found = find_map_recordings(line_map, [root / "recordings"], exclude=[RUN])
    assert [folder for _, folder in found.found] == [second] and found.missing == ()
    elsewhere = find_map_recordings(line_map, [tmp_path], exclude=[RUN])  # an empty folder
    assert elsewhere.found == () and [record.name for record in elsewhere.missing] == ["second-pass"]
    assert "0 of its 1 runs found" in elsewhere.summary() and "not found (left out): second-pass" in elsewhere.summary()
    everything = find_map_recordings(line_map, [root / "recordings"])  # nothing excluded: the shipped run is not there
    assert [record.name for record in everything.missing] == [read_run(RUN).metadata.name]


def test_recordings_without_a_map_is_an_error(tmp_path, capsys):
    code = main(
        [
            "calibrate",
            str(RUN),
            "--recordings",
            str(tmp_path),
            "--stretch",
            f"{STRETCH[0]}:{STRETCH[1]}",
            "--out",
            str(tmp_path / "p.yaml"),
            "--no-progress",
        ]
    )
    assert code != 0
    assert "--recordings is for --map" in capsys.readouterr().err
    assert not (tmp_path / "p.yaml").exists()
