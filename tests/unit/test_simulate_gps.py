"""GPS fixes: converted back to the survey CRS they give the true path within the noise that was added.

The inverse conversion is trackcal.positioning.geodesy.wgs84_to_survey (the processing
chain's); the true path comes from the alignment and the motion, not from
the GPS module.
"""

from __future__ import annotations

import numpy as np
import pytest

from trackcal.positioning.geodesy import wgs84_to_survey
from trackcal.io.shipped import LINES_DIR
from trackcal.simulate.config import Gps, load_config
from trackcal.simulate.gps import gauss_markov, simulate_gps
from trackcal.simulate.motion import plan_motion
from trackcal.simulate.runner import build_alignment

CONFIG = load_config(LINES_DIR / "alicante-l1" / "config.yaml")


def run_gps(spec: Gps, seed: int = 0):
    motion = plan_motion(CONFIG.speed)
    alignment = build_alignment(CONFIG)
    fixes, truth = simulate_gps(
        spec, motion, alignment, "EPSG:23030", lambda s: np.full(np.shape(s), 60.0), np.random.default_rng(seed)
    )
    return motion, alignment, fixes, truth


def test_round_trip_recovers_the_true_path_plus_the_added_error():
    spec = Gps(dropout_rate_per_s=0.0)
    motion, alignment, fixes, truth = run_gps(spec)
    x, y, info = wgs84_to_survey(fixes.longitude_deg, fixes.latitude_deg, "EPSG:23030")
    assert info.grid_used
    # the true path, independently: leading-axle milepost at (t - latency) through the alignment
    milepost, _ = motion.state(motion.recording_start_s + fixes.time_s - spec.latency_s)
    true_x, true_y = alignment.position(milepost)
    added_x = truth.bias_x_m + truth.noise_x_m
    added_y = truth.bias_y_m + truth.noise_y_m
    # 1e-7 degree of rounding is at most 1.1 cm in latitude and 0.9 cm in longitude
    assert np.max(np.abs(x - (true_x + added_x))) < 0.012
    assert np.max(np.abs(y - (true_y + added_y))) < 0.012
    error = np.hypot(x - true_x, y - true_y)
    assert np.all(error <= np.hypot(added_x, added_y) + 0.016)
    # and the added error is what was asked for: white 1.5 m and a bias of 2 m per axis
    assert np.std(truth.noise_x_m) == pytest.approx(1.5, rel=0.1)
    assert np.sqrt(np.mean(truth.bias_x_m**2 + truth.bias_y_m**2) / 2) == pytest.approx(2.0, rel=0.5)
    np.testing.assert_allclose(
        fixes.altitude_m, 60.0 + spec.antenna_height_m + spec.geoid_undulation_m + truth.altitude_error_m, atol=0.006
    )
    steps = np.diff(fixes.time_s)
    np.testing.assert_allclose(steps, 0.2, atol=2e-4)


def test_without_noise_the_fixes_are_the_path():
    spec = Gps(noise_m=0.0, bias_m=0.0, dropout_rate_per_s=0.0, latency_s=0.0, lat_lon_decimals=10, gaps=[])
    motion, alignment, fixes, _ = run_gps(spec)
    x, y, _ = wgs84_to_survey(fixes.longitude_deg, fixes.latitude_deg, "EPSG:23030")
    milepost, _ = motion.state(motion.recording_start_s + fixes.time_s)
    true_x, true_y = alignment.position(milepost)
    assert np.max(np.hypot(x - true_x, y - true_y)) < 1e-3


def test_dropouts_and_gaps():
    spec = Gps(dropout_rate_per_s=0.05, dropout_mean_s=2.0, gaps=[{"from_m": 38905, "to_m": 38935}])
    motion, _, fixes, truth = run_gps(spec, seed=3)
    dropped = truth.fixes_expected - fixes.time_s.size
    expected = 5.0 * (0.05 * motion.duration_s * 2.0) + 30.0 / (50 / 3.6) * 5.0  # outages + the gap
    assert dropped == pytest.approx(expected, rel=0.6)
    milepost, _ = motion.state(motion.recording_start_s + fixes.time_s - spec.latency_s)
    assert not np.any((milepost >= 38905) & (milepost <= 38935))


def test_gauss_markov_statistics():
    rng = np.random.default_rng(5)
    b = gauss_markov(200_000, 0.2, 2.0, 60.0, rng)
    assert np.std(b) == pytest.approx(2.0, rel=0.1)
    lag = 300  # 60 s
    assert np.corrcoef(b[:-lag], b[lag:])[0, 1] == pytest.approx(np.exp(-1.0), abs=0.08)
