"""Registration of a run to a map by its profile: known shifts and drifts recovered, mismatches rejected."""

import numpy as np
import pytest

from tests.helpers.linemap_runs import processed_run, track
from trackcal.positioning.registration import (
    RegistrationOptions,
    RegistrationRejected,
    correlation_length_m,
    register_profile,
    single_lag,
    warp,
)


@pytest.fixture(scope="module")
def line():
    return track(seed=3)


def _truth_correction(processed, error):
    s = processed.milepost_m
    t = s.copy()
    for _ in range(30):
        t = s + error(t)
    return t - s


def test_known_constant_shift_is_recovered(line):
    grid, profiles = line
    error = lambda t: np.full_like(t, 1.37)  # noqa: E731  GPS puts every sample 1.37 m short
    processed, _ = processed_run(line, error, seed=1)
    result = register_profile(processed.milepost_m, processed.z_mm, grid, profiles)
    inside = np.isfinite(result.correction_m)
    assert abs(result.global_lag_m - 1.37) < 0.05
    residual = result.correction_m[inside] - 1.37
    assert np.sqrt(np.mean(residual**2)) < 0.05
    # the ends, seen by shorter windows, are less sure; the stated confidence covers them
    assert np.all(np.abs(residual) <= 3 * result.correction_sd_m[inside])
    assert result.correlation > 0.95 > result.correlation_before


def test_known_slow_drift_is_recovered(line):
    # 1 m offset plus a 0.6 m wander with a 1.2 km period: the GPS bias of a run
    grid, profiles = line
    error = lambda t: 1.0 + 0.6 * np.sin(2 * np.pi * (t - 1000.0) / 1200.0)  # noqa: E731
    processed, _ = processed_run(line, error, seed=2)
    truth = _truth_correction(processed, error)
    result = register_profile(processed.milepost_m, processed.z_mm, grid, profiles)
    inside = np.isfinite(result.correction_m)
    residual = result.correction_m[inside] - truth[inside]
    assert np.sqrt(np.mean(residual**2)) < 0.08
    assert np.sqrt(np.mean((truth - truth.mean()) ** 2)) > 0.4  # the drift is real, not a constant
    # the stated confidence covers the error where it is largest
    assert np.mean(np.abs(residual) <= 3 * result.correction_sd_m[inside]) > 0.95


def test_registration_against_a_noisy_map_of_the_same_line(line):
    # the map itself is one earlier run (noise, its own errors): still within a few centimetres of the relative truth
    grid, profiles = line
    first, _ = processed_run(line, lambda t: 0.4 + 0.0 * t, seed=3, noise_mm=0.3)
    second, _ = processed_run(line, lambda t: -0.9 + 0.3 * np.cos(t / 300.0), seed=4, noise_mm=0.3)
    result = register_profile(second.milepost_m, second.z_mm, first.milepost_m, first.z_mm)
    relative = _truth_correction(second, lambda t: -0.9 + 0.3 * np.cos(t / 300.0)) - 0.4
    inside = np.isfinite(result.correction_m)
    assert np.sqrt(np.mean((result.correction_m[inside] - relative[inside]) ** 2)) < 0.1


def test_a_run_of_another_line_is_rejected(line):
    grid, profiles = line
    other = track(seed=99)
    processed, _ = processed_run(other, seed=5)
    with pytest.raises(RegistrationRejected, match="does not match the map") as caught:
        register_profile(processed.milepost_m, processed.z_mm, grid, profiles)
    assert caught.value.reason == "correlation"
    assert caught.value.correlation < 0.3


def test_a_reversed_profile_is_rejected(line):
    # a run that went the other way but was processed as increasing: its profile runs backwards along the map
    grid, profiles = line
    processed, _ = processed_run(line, seed=6)
    reversed_z = {rail: values[::-1].copy() for rail, values in processed.z_mm.items()}
    with pytest.raises(RegistrationRejected, match="other direction"):
        register_profile(processed.milepost_m, reversed_z, grid, profiles)


def test_too_little_overlap_is_rejected(line):
    grid, profiles = line
    processed, _ = processed_run(line, start_m=1300.0, end_m=3700.0, seed=7)
    covered = {rail: np.where(grid < 1420.0, values, np.nan) for rail, values in profiles.items()}
    with pytest.raises(RegistrationRejected, match="overlaps the map by") as caught:
        register_profile(processed.milepost_m, processed.z_mm, grid, covered)
    assert caught.value.reason == "overlap"


def test_the_gps_prior_keeps_the_run_off_a_periodic_wrong_peak():
    # a strictly periodic profile (6 m) matches at every multiple of 6 m: the prior picks the one nearest the GPS
    grid = np.arange(0.0, 3000.0, 0.25)
    rng = np.random.default_rng(0)
    periodic = np.sin(2 * np.pi * grid / 6.0) + 0.02 * rng.normal(size=grid.size)
    shifted = np.interp(grid + 0.8, grid, periodic)  # GPS 0.8 m short
    result = register_profile(
        grid[400:-400],
        {"left": shifted[400:-400]},
        grid,
        {"left": periodic},
        RegistrationOptions(max_shift_m=8.0, gps_sd_m=1.0, min_correlation=0.0, significance=0.0),
    )
    assert abs(result.global_lag_m - 0.8) < 0.1


def test_single_lag_and_warp_agree_on_a_known_shift(line):
    grid, profiles = line
    processed, _ = processed_run(line, lambda t: np.full_like(t, -0.6), start_m=2000.0, end_m=2160.0, seed=8)
    lag, sd, r = single_lag(processed.milepost_m, processed.z_mm, grid, profiles)
    # 160 m, 0.2 mm of noise: within two of its stated standard errors and a decimetre
    assert abs(lag + 0.6) < min(2 * sd, 0.1) and r > 0.9
    moved = warp(processed.milepost_m, processed.z_mm["left"], np.full(processed.milepost_m.size, lag), grid)
    inside = np.isfinite(moved)
    assert np.corrcoef(moved[inside], profiles["left"][inside])[0, 1] > 0.99


def test_correlation_length_of_white_noise_is_one_sample():
    rng = np.random.default_rng(1)
    assert correlation_length_m(rng.normal(size=20000), 0.25) == pytest.approx(0.25, rel=0.1)


def test_registration_of_a_2400_m_run_is_fast_enough_to_time(line):
    grid, profiles = line
    processed, _ = processed_run(line, lambda t: 0.5 + 0.0 * t, seed=9)
    result = register_profile(processed.milepost_m, processed.z_mm, grid, profiles)
    assert result.elapsed_s > 0 and result.overlap_m > 2300


def _reference_correlations(run, ref, lo, hi, lags):
    """The lag-by-lag loop that trackcal.positioning.registration._correlations replaced (reference only)."""
    from trackcal.positioning.registration import _pooled_correlation

    scores = np.full(lags.size, np.nan)
    for k, lag in enumerate(lags):
        scores[k] = _pooled_correlation([(a[lo - lag : hi - lag], b[lo:hi]) for a, b in zip(run, ref)])
    return scores


def test_correlations_over_lags_equal_the_loop_they_replaced():
    from trackcal.positioning import registration

    rng = np.random.default_rng(8)
    compared = 0
    for trial in range(120):
        n, pad = int(rng.integers(60, 6000)), int(rng.integers(5, 50))
        run = [np.concatenate([np.full(pad, np.nan), rng.normal(size=n), np.full(pad, np.nan)]) for _ in range(2)]
        ref = [r + 0.5 * rng.normal(size=r.size) + rng.normal() for r in run]
        for values in run + ref:  # holes of every density
            values[rng.random(values.size) < rng.uniform(0.0, 0.4)] = np.nan
        if trial % 7 == 0:
            run[1][:] = np.nan  # one rail without profile
        if trial % 11 == 0:
            ref[0][pad + 5 : pad + n - 5] = np.nan  # a rail with fewer than 16 common samples
        lo, hi = pad + int(rng.integers(0, 10)), pad + n - int(rng.integers(0, 10))
        if trial % 13 == 0:
            hi = lo + int(rng.integers(0, 40))  # short windows, down to none
        lags = np.arange(-(pad - 2), pad - 1)
        scores = registration._correlations(run, ref, lo, hi, lags)
        expected = _reference_correlations(run, ref, lo, hi, lags)
        # exact: NaN marks a lag with too few samples, decided by counts, not by values
        np.testing.assert_array_equal(np.isnan(scores), np.isnan(expected))
        finite = np.isfinite(expected)
        compared += int(finite.sum())
        np.testing.assert_allclose(scores[finite], expected[finite], rtol=1e-9, atol=1e-12)
    assert compared > 1000


def test_an_overlap_too_short_for_any_correlation_to_count_says_so(line):
    # significance / sqrt(n_eff) above 1 would ask for a correlation no run can reach: the rejection says why instead
    grid, profiles = line
    processed, _ = processed_run(line, seed=8)
    with pytest.raises(RegistrationRejected, match="cannot be told from chance") as caught:
        register_profile(
            processed.milepost_m, processed.z_mm, grid, profiles, options=RegistrationOptions(significance=400.0)
        )
    assert caught.value.reason == "overlap"
    assert "required" not in str(caught.value)
