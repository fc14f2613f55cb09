"""``trackcal simulate`` end to end: the run folder reads back through the processing chain's reader,
the output is reproducible to the byte, and the shipped default line equals a fresh regeneration.
"""

from __future__ import annotations

import filecmp
from pathlib import Path

import numpy as np
import pytest
import yaml

from trackcal.cli import main
from trackcal.io.shipped import LINES_DIR
from trackcal.io.run_reader import read_run
from trackcal.simulate import load_config, simulate, write_simulation

SMALL = {
    "name": "small-test-line",
    "seed": 11,
    "line": {
        "start_milepost_m": 900.0,
        "anchor": {"milepost_m": 1000.0, "x": 720000.0, "y": 4260000.0, "azimuth_deg": 60.0},
        "elements": [
            {"type": "straight", "length_m": 120.0},
            {"type": "clothoid", "length_m": 30.0, "to_radius_m": 200.0, "turn": "left"},
            {"type": "arc", "length_m": 80.0, "radius_m": 200.0, "turn": "left"},
            {"type": "clothoid", "length_m": 30.0},
            {"type": "straight", "length_m": 100.0},
        ],
        "heights": [{"milepost_m": 900.0, "height_m": 30.0}, {"milepost_m": 1260.0, "height_m": 34.0}],
    },
    "irregularity": {"spectrum": "german_high", "grid_step_m": 0.05},
    "defects": [{"kind": "cosine_dip", "milepost_m": 1050.0, "length_m": 6.0, "depth_mm": 8.0, "rail": "left"}],
    "track": {"stiffness_variation": {"rms_fraction": 0.1, "segment_m": 20.0}},
    "speed": {
        "start_milepost_m": 930.0,
        "end_milepost_m": 1200.0,
        "dwell_start_s": 2.0,
        "dwell_end_s": 2.0,
        "targets": [{"from_m": 930.0, "speed_kmh": 45.0}, {"from_m": 1100.0, "speed_kmh": 30.0}],
    },
    "vehicle": {"model": "quarter_bogie"},
    "gps": {"dropout_rate_per_s": 0.05},
}


@pytest.fixture
def small_config(tmp_path: Path) -> Path:
    path = tmp_path / "small.yaml"
    path.write_text(yaml.safe_dump(SMALL))
    return path


def test_cli_writes_a_run_folder_that_reads_back(small_config, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["simulate", str(small_config), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "small-test-line" in printed and str(out / "run") in printed
    run = read_run(out / "run", require_trolley=True)
    simulation = simulate(load_config(small_config))
    # what the reader gives back is what the simulator made
    # exact: written with the shortest round-trip repr and read back by a correctly rounded parser;
    # the simulation is the same code on the same inputs in this process
    np.testing.assert_array_equal(run.accel.time_s, simulation.run.accel.time_s)
    for name, values in simulation.run.accel.channels.items():
        # exact: written with the shortest round-trip repr and read back by a correctly rounded parser;
        # the simulation is the same code on the same inputs in this process
        np.testing.assert_array_equal(run.accel.channels[name], values)
    # exact: written with the shortest round-trip repr and read back by a correctly rounded parser;
    # the simulation is the same code on the same inputs in this process
    np.testing.assert_array_equal(run.gps.latitude_deg, simulation.run.gps.latitude_deg)
    # exact: written with the shortest round-trip repr and read back by a correctly rounded parser;
    # the simulation is the same code on the same inputs in this process
    np.testing.assert_array_equal(run.trolley.z_left_mm, simulation.run.trolley.z_left_mm)
    # exact: written with the shortest round-trip repr and read back by a correctly rounded parser;
    # the simulation is the same code on the same inputs in this process
    np.testing.assert_array_equal(run.trolley.milepost_m, simulation.run.trolley.milepost_m)
    assert run.metadata.accelerometers.sample_rate_hz == 100
    assert [c.name for c in run.metadata.accelerometers.channels] == [
        "az_a1_left",
        "az_a1_right",
        "az_a2_left",
        "az_a2_right",
    ]
    assert run.metadata.vehicle_defaulted == ()
    # exact: a decimal written in the file is parsed to the nearest double, as is the literal here
    assert run.metadata.vehicle.k1_N_per_m == 1.55e7
    reference_x, reference_y = simulation.alignment.position(np.array([1000.0]))
    assert (run.metadata.reference.x, run.metadata.reference.y) == pytest.approx(
        (reference_x[0], reference_y[0]), abs=1e-3
    )
    assert run.metadata.reference.travel == "increasing"
    # the recording: standing, moving, standing; the trolley spans the recorded stretch
    assert run.accel.time_s[-1] == pytest.approx(simulation.motion.duration_s, abs=0.01)
    # exact: the survey grid starts at the configured milepost, a decimal that is exact in binary
    assert run.trolley.milepost_m[0] == 930.0 and run.trolley.milepost_m[-1] > 1199.4
    # the truth beside the run, not inside it
    assert sorted(p.name for p in (out / "run").iterdir()) == ["accel.csv", "gps.csv", "run.yaml", "trolley.csv"]
    truth = out / "truth"
    for name in (
        "profile.csv",
        "defects.csv",
        "positions.csv",
        "channels.csv",
        "gps.csv",
        "summary.yaml",
        "config.yaml",
    ):
        assert (truth / name).is_file(), name
    profile = np.loadtxt(truth / "profile.csv", delimiter=",", skiprows=1)
    trolley_truth = np.interp(run.trolley.milepost_m, profile[:, 0], profile[:, 1])
    assert np.std(run.trolley.z_left_mm - trolley_truth) == pytest.approx(0.3, rel=0.15)
    positions = np.loadtxt(truth / "positions.csv", delimiter=",", skiprows=1)
    # exact: written with the shortest round-trip repr and read back by a correctly rounded parser
    np.testing.assert_array_equal(positions[:, 0], run.accel.time_s)
    # exact: written with the shortest round-trip repr and read back by a correctly rounded parser
    assert positions[0, 1] == 930.0 and positions[-1, 1] == pytest.approx(1200.0, abs=1e-4)
    defects = (truth / "defects.csv").read_text().splitlines()
    assert len(defects) == 2 and ",cosine_dip,left,1050," in defects[1]


def test_same_seed_same_bytes_other_seed_other_data(small_config, tmp_path):
    for name in ("a", "b"):
        assert main(["simulate", str(small_config), "--out", str(tmp_path / name)]) == 0
    assert main(["simulate", str(small_config), "--out", str(tmp_path / "c"), "--seed", "12"]) == 0
    for folder in ("run", "truth"):
        names = sorted(p.name for p in (tmp_path / "a" / folder).iterdir())
        match, mismatch, errors = filecmp.cmpfiles(
            tmp_path / "a" / folder, tmp_path / "b" / folder, names, shallow=False
        )
        assert mismatch == [] and errors == [], (folder, mismatch, errors)
    # exact: another seed gives other noise, so other bytes
    assert (tmp_path / "a" / "run" / "accel.csv").read_bytes() != (tmp_path / "c" / "run" / "accel.csv").read_bytes()
    assert yaml.safe_load((tmp_path / "c" / "truth" / "config.yaml").read_text())["seed"] == 12


def test_existing_output_is_kept_unless_overwrite(small_config, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["simulate", str(small_config), "--out", str(out)]) == 0
    before = (out / "run" / "accel.csv").read_bytes()
    assert main(["simulate", str(small_config), "--out", str(out), "--seed", "5"]) == 2
    assert "already exists" in capsys.readouterr().err
    # exact: the file must be left untouched, byte for byte (nothing computed is compared)
    assert (out / "run" / "accel.csv").read_bytes() == before
    assert main(["simulate", str(small_config), "--out", str(out), "--seed", "5", "--overwrite"]) == 0
    # exact: the file must be left untouched, byte for byte (nothing computed is compared)
    assert (out / "run" / "accel.csv").read_bytes() != before
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary folders left


def test_bad_config_is_one_clear_error(tmp_path, capsys):
    bad = dict(SMALL, speed=dict(SMALL["speed"], acceleration=1.0))
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(bad))
    assert main(["simulate", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "speed.acceleration: unknown key; did you mean 'acceleration_m_per_s2'?" in err
    assert not (tmp_path / "out").exists()


def test_shipped_default_line_equals_a_fresh_regeneration(tmp_path):
    shipped = LINES_DIR / "alicante-l1"
    simulation = simulate(load_config(shipped / "config.yaml"))
    write_simulation(simulation, tmp_path)
    for folder in ("run", "truth"):
        names = sorted(p.name for p in (shipped / folder).iterdir())
        assert names == sorted(p.name for p in (tmp_path / folder).iterdir())
        match, mismatch, errors = filecmp.cmpfiles(shipped / folder, tmp_path / folder, names, shallow=False)
        assert mismatch == [] and errors == [], (
            f"{folder}: {mismatch} differ from a regeneration; if the change is intended, regenerate with "
            "'trackcal simulate data/lines/alicante-l1/config.yaml --out data/lines/alicante-l1 --overwrite'"
        )
    # what the default line promises
    summary = simulation.summary
    assert summary["recording"]["start_milepost_m"] == 37642 and summary["recording"]["end_milepost_m"] == 40038
    assert 40 <= summary["recording"]["max_speed_kmh"] <= 70
    defects = simulation.track.defects
    exceeding = [d for d in defects if d.exceeds_difference or d.exceeds_variation]
    assert len(exceeding) >= 3 and len(defects) - len(exceeding) >= 3
    assert sum(p.stat().st_size for p in shipped.rglob("*") if p.is_file()) < 5e6
