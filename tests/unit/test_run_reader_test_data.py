"""The committed test runs are the output of tests/data/make_test_runs.py, and the handmade run is what it claims.

The facts about the handmade run are checked with the standard library and
pyproj's geodesic (independent of trackcal.io.run_reader): reading it with csv.
"""

from __future__ import annotations

import csv
import importlib.util
import math
from pathlib import Path

import numpy as np
import pyproj
import pytest

from trackcal.io.run_reader import read_run

DATA = Path(__file__).resolve().parents[1] / "data"
HANDMADE = DATA / "runs" / "handmade"


def _load_generator():
    spec = importlib.util.spec_from_file_location("make_test_runs", DATA / "make_test_runs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _columns(path: Path) -> dict[str, list[float]]:
    with open(path, newline="", encoding="utf-8") as stream:
        rows = list(csv.DictReader(stream))
    return {key: [float(row[key]) for row in rows] for key in rows[0]}


def test_committed_runs_are_the_generator_output(tmp_path):
    _load_generator().write(tmp_path)
    made = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    assert made, "generator wrote nothing"
    for relative in made:
        assert (DATA / relative).read_bytes() == (tmp_path / relative).read_bytes(), relative
    committed = {p.relative_to(DATA) for p in (DATA / "bad_runs").rglob("*/*") if p.is_file()}
    committed |= {p.relative_to(DATA) for p in HANDMADE.rglob("*") if p.is_file()}
    assert committed == set(made), "files in the test-run folders that the generator does not make"


def test_handmade_run_is_small():
    assert sum(p.stat().st_size for p in HANDMADE.iterdir()) < 1_000_000


def test_handmade_accel_is_30_s_at_100_hz_with_four_channels():
    accel = _columns(HANDMADE / "accel.csv")
    assert list(accel) == ["t", "az_a1_left", "az_a1_right", "az_a2_left", "az_a2_right"]
    assert len(accel["t"]) == 3000
    assert accel["t"][0] == 0.0 and accel["t"][-1] == pytest.approx(29.99, abs=1e-12)
    assert np.allclose(np.diff(accel["t"]), 0.01, atol=1e-9)


def test_handmade_gps_runs_north_east_at_12_m_per_s_with_a_1_s_gap():
    gps = _columns(HANDMADE / "gps.csv")
    t = np.array(gps["t"])
    steps = np.diff(t)
    assert np.sum(steps > 0.3) == 1 and steps.max() == pytest.approx(1.0)
    assert np.allclose(steps[steps < 0.3], 0.2)
    geod = pyproj.Geod(ellps="WGS84")
    azimuth, _, distance = geod.inv(gps["lon"][:-1], gps["lat"][:-1], gps["lon"][1:], gps["lat"][1:])
    speed = np.array(distance) / steps
    assert np.allclose(speed, 12.0, rtol=2e-3)  # 8-decimal degrees: ~1 mm per fix
    assert np.allclose(azimuth, 45.0, atol=0.1)
    assert 38.51 < min(gps["lat"]) and max(gps["lat"]) < 38.53
    assert -0.171 < min(gps["lon"]) and max(gps["lon"]) < -0.16


def test_handmade_trolley_is_every_half_metre_with_growing_mileposts():
    trolley = _columns(HANDMADE / "trolley.csv")
    spacing = np.hypot(np.diff(trolley["x"]), np.diff(trolley["y"]))
    # grid distance = ground distance times the UTM scale factor (about 1.0004 at 2.8 deg from zone 30's meridian)
    assert np.allclose(spacing, 0.5 * 1.0004, atol=2e-3)
    assert np.allclose(np.diff(trolley["milepost_m"]), 0.5)
    assert len(trolley["x"]) == 201


def test_handmade_accelerations_are_the_second_derivative_of_the_trolley_profile():
    """At constant speed v, a(t) = v^2 z''(d): compare with second differences of trolley.csv (0.5 m apart)."""
    trolley = _columns(HANDMADE / "trolley.csv")
    accel = _columns(HANDMADE / "accel.csv")
    distance = np.array(trolley["milepost_m"]) - 40038.0 + 120.0  # the reference is at d = 120 m
    step = 0.5
    for rail, channel, offset_m in (("left", "az_a1_left", 0.0), ("right", "az_a2_right", 1.8)):
        z_m = np.array(trolley[f"z_{rail}_mm"]) * 1e-3
        curvature = (z_m[2:] - 2 * z_m[1:-1] + z_m[:-2]) / step**2
        d = distance[1:-1]
        # the channel samples its rail at d - offset_m, i.e. at t = (d + offset_m) / v
        times = (d + offset_m) / 12.0
        measured = np.interp(times, accel["t"], accel[channel])
        expected = 12.0**2 * curvature
        residual = measured - expected
        # what is left is the 0.02 m/s^2 noise sine, the O(h^2) error of the second difference
        # (5 m wavelength: 1 - sinc-like factor ~ 1.3 %) and interpolation between samples
        assert np.sqrt(np.mean(residual**2)) < 0.03
        assert np.sqrt(np.mean(expected**2)) > 0.1  # and the signal is far above that


def test_handmade_reference_point_lies_on_the_trolley_line():
    run = read_run(HANDMADE, require_trolley=True)
    reference = run.metadata.reference
    trolley = run.trolley
    index = int(np.argmin(np.abs(trolley.milepost_m - reference.milepost_m)))
    assert trolley.milepost_m[index] == reference.milepost_m
    assert math.hypot(trolley.x_m[index] - reference.x, trolley.y_m[index] - reference.y) < 0.002
