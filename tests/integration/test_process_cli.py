"""`trackcal process` end to end on run folders written by hand to the format."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from trackcal.model.bands import EN13848_BANDS, bandpass
from trackcal.cli import main

DATA = Path(__file__).resolve().parents[1] / "data"
HANDMADE = DATA / "runs" / "handmade"
UNITY = DATA / "params" / "unity_filter.yaml"


def test_process_recovers_the_handmade_profile(tmp_path):
    # The handmade accelerations are v^2 z''(s) of its trolley profile (axle-box on the rail):
    # with a neutral filter the chain must give the trolley profile back in D1.
    out = tmp_path / "out"
    assert main(["process", str(HANDMADE), "--params", str(UNITY), "--out", str(out)]) == 0
    profile = pd.read_csv(out / "profile.csv")
    assert list(profile.columns) == ["milepost_m", "z_left_mm", "z_right_mm"]
    assert np.allclose(np.diff(profile.milepost_m), 0.25)
    trolley = pd.read_csv(HANDMADE / "trolley.csv")
    inside = (profile.milepost_m > trolley.milepost_m.min() + 20) & (profile.milepost_m < trolley.milepost_m.max() - 20)
    for rail in ("left", "right"):
        truth = np.interp(profile.milepost_m[inside], trolley.milepost_m, trolley[f"z_{rail}_mm"])
        estimate = profile[f"z_{rail}_mm"][inside].to_numpy()
        a = bandpass(estimate, 0.25, EN13848_BANDS["D1"])
        b = bandpass(truth, 0.25, EN13848_BANDS["D1"])
        assert np.corrcoef(a, b)[0, 1] > 0.99
        assert np.sqrt(np.mean((a - b) ** 2)) < 0.1 * np.std(b)
    defects = pd.read_csv(out / "defects.csv")
    assert list(defects.columns) == ["rail", "kind", "start_m", "end_m", "peak_milepost_m", "value_mm", "limit_mm"]
    log = (out / "processing-log.txt").read_text()
    assert "es_ign_SPED2ETV2.tif" in log and "GPS gaps bridged: 1" in log and "km/h" in log


def test_the_chain_is_selectable_and_auto_takes_the_local_speed_one_on_a_run_that_stops(tmp_path):
    """The shipped line's run starts and ends at rest:
    'auto' takes the local-speed chain, '--chain spatial' the paper's form."""
    from trackcal.io.shipped import DATA_DIR

    run = DATA_DIR / "lines" / "alicante-l1" / "run"
    logs = {}
    for chain in ("auto", "spatial"):
        out = tmp_path / chain
        assert main(["process", str(run), "--out", str(out), "--chain", chain, "--no-progress"]) == 0
        logs[chain] = (out / "processing-log.txt").read_text()
    assert "mode local_speed" in logs["auto"] and "local-speed chain" in logs["auto"]
    assert "local-speed chain" not in logs["spatial"] and "mode local_speed" not in logs["spatial"]
    assert "standstill from the accelerations: 2 interval(s)" in logs["auto"]


def test_process_with_paper_parameters_by_default(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["process", str(HANDMADE), "--out", str(out)]) == 0
    assert "Table 2" in capsys.readouterr().out
    assert "Table 3" in (out / "processing-log.txt").read_text()


@pytest.mark.parametrize("case", ["missing_accel_csv", "gps_empty", "yaml_unknown_key_typo"])
def test_process_bad_run_writes_nothing(tmp_path, capsys, case):
    bad = DATA / "bad_runs" / case
    assert bad.is_dir(), f"test corpus lacks {case}"
    out = tmp_path / "out"
    assert main(["process", str(bad), "--out", str(out)]) != 0
    assert not out.exists()
    error = capsys.readouterr().err
    assert "error" in error and str(bad.name) in error


def test_a_gps_fix_outside_the_crs_grid_is_one_error_naming_its_row(tmp_path, capsys):
    """Latitude -1 (south of the equator): outside the ED50 grid of the survey CRS; found by the fuzz campaign."""
    import shutil

    run = tmp_path / "run"
    shutil.copytree(HANDMADE, run)
    lines = (run / "gps.csv").read_text().splitlines()
    cells = lines[35].split(",")
    cells[1] = "-1"
    lines[35] = ",".join(cells)
    (run / "gps.csv").write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    assert main(["process", str(run), "--out", str(out)]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert (
        len(error) == 1
        and f"{run / 'gps.csv'}, column 'lat/lon', row 35" in error[0]
        and "cannot be transformed" in error[0]
    ), error
    assert not out.exists()


def test_process_error_mid_way_leaves_existing_folder_untouched(tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("user file")
    import trackcal.workflows.process as pipeline

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(pipeline, "write_defects_csv", broken)
    with pytest.raises(RuntimeError):
        main(["process", str(HANDMADE), "--out", str(out)])
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]


def test_process_in_the_other_direction_of_travel(tmp_path):
    # The handmade run played backwards is a traversal towards decreasing mileposts at the same
    # speed (a = v^2 z''(s) is even in v); the trailing axle then leads, so the axle labels swap,
    # and the antenna, which was above the old leading axle, now sits one wheelbase behind the new one.
    import dataclasses

    from trackcal.io.run import AccelRecording, ChannelSpec, GpsFixes
    from trackcal.io.run_reader import read_run
    from trackcal.io.run_writer import write_run

    run = read_run(HANDMADE)
    end = float(run.accel.time_s[-1])
    accel = AccelRecording(
        time_s=run.accel.time_s.copy(),
        channels={name: values[::-1].copy() for name, values in run.accel.channels.items()},
    )
    keep = run.gps.time_s <= end
    gps = GpsFixes(
        *(
            values[keep][::-1].copy()
            for values in (end - run.gps.time_s, run.gps.latitude_deg, run.gps.longitude_deg, run.gps.altitude_m)
        )
    )
    swapped = tuple(ChannelSpec(c.name, 3 - c.axle, c.rail) for c in run.metadata.accelerometers.channels)
    metadata = dataclasses.replace(
        run.metadata,
        name="handmade-reversed",
        accelerometers=dataclasses.replace(run.metadata.accelerometers, channels=swapped),
        reference=dataclasses.replace(run.metadata.reference, travel="decreasing", travel_given=True),
    )
    folder = write_run(dataclasses.replace(run, metadata=metadata, accel=accel, gps=gps), tmp_path / "reversed")

    out = tmp_path / "out"
    wheelbase = str(run.metadata.vehicle.wheelbase_m)
    assert (
        main(["process", str(folder), "--params", str(UNITY), "--axle-ahead-of-antenna", wheelbase, "--out", str(out)])
        == 0
    )
    assert "decreasing with time" in (out / "processing-log.txt").read_text()
    profile = pd.read_csv(out / "profile.csv")
    trolley = pd.read_csv(HANDMADE / "trolley.csv")
    inside = (profile.milepost_m > trolley.milepost_m.min() + 20) & (profile.milepost_m < trolley.milepost_m.max() - 20)
    for rail in ("left", "right"):
        truth = np.interp(profile.milepost_m[inside], trolley.milepost_m, trolley[f"z_{rail}_mm"])
        a = bandpass(profile[f"z_{rail}_mm"][inside].to_numpy(), 0.25, EN13848_BANDS["D1"])
        b = bandpass(truth, 0.25, EN13848_BANDS["D1"])
        assert np.corrcoef(a, b)[0, 1] > 0.99
        assert np.sqrt(np.mean((a - b) ** 2)) < 0.1 * np.std(b)


@pytest.mark.parametrize(
    "key, value, words", [("wheelbase_m", 2.4, "wheelbase 2.4 m"), ("m1_kg", 400.0, "unsprung mass of 400 kg")]
)
def test_process_refuses_a_parameter_file_calibrated_for_another_bogie(tmp_path, capsys, key, value, words):
    from trackcal.io.paramfile import CalibratedParameters, RailParameters, save_parameters
    from trackcal.io.run_reader import read_run

    run_vehicle = read_run(HANDMADE).metadata.vehicle
    sensor = {
        "sensor_corner_hz": 0.5,
        "second_corner_ratio": 0.2,
        "gain": 1.0,
        "longest_wavelength_m": 150.0,
        "lowest_frequency_hz": 0.05,
    }

    def parameter_file(name, vehicle):
        rails = {rail: RailParameters(values=dict(sensor), vehicle=vehicle) for rail in ("left", "right")}
        return save_parameters(
            tmp_path / name, CalibratedParameters(variant="sensor", rails=rails, smoothing_width_rad_per_m=None)
        )

    # the car body's share changes with the load: a heavier m2 is the same vehicle
    same = parameter_file("same.yaml", run_vehicle.replace(m2_kg=1.3 * run_vehicle.m2_kg))
    other = parameter_file("other.yaml", run_vehicle.replace(**{key: value}))
    assert main(["process", str(HANDMADE), "--params", str(same), "--out", str(tmp_path / "same")]) == 0
    capsys.readouterr()
    assert main(["process", str(HANDMADE), "--params", str(other), "--out", str(tmp_path / "other")]) == 2
    error = capsys.readouterr().err
    assert "other.yaml" in error and f"vehicle.{key}" in error and words in error and "another vehicle type" in error
    assert not (tmp_path / "other").exists()
