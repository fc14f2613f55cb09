"""The local-speed chain (trackcal.model.local_speed) against runs simulated in time.

The truth is not the chain: a random rail profile run over by the Table 3
quarter-bogie in the time domain (scipy.signal.lsim at 400 Hz), its
axle-box acceleration through a causal first-order high-pass at 0.3 Hz
(the accelerometer), positions and speeds exact (tests/helpers/stop_runs.py).
The chain is given the true sensor corner and vehicle (the sensor variant),
so it must return the rail profile itself.

Error measure: rms of the 3-70 m band-passed error over rms of the
band-passed truth (ideal band-pass over the run, 20 % raised-cosine
transition), on the part of the run where the speed is at least 2 m/s
(below it the 3-70 m band lies under the sensor variant's 0.05 Hz fade: at
1 m/s a 25 m wave is 0.04 Hz, which no chain can take back from a 0.3 Hz
sensor without amplifying its noise 60-fold).

Tolerance budget of the local-speed chain on a run through a stop: the
time-domain fade below 0.0625 Hz and the 5-fold limit of the sensor
inverse (both remove D2 content within ~20 m of the stop, where it lies at
0.05-0.2 Hz), gridding by cell means (1.1 % at 3 m). Measured with the
default limit: 5.2 % (1.3 m/s^2), 5.6 % (0.9), 6.7 % (0.5); with the exact
inverse 5.1-6.6 %. Asserted: 8 %. The constant-speed chain
(the sensor's corners and H1 at one speed per segment) on the same runs:
measured 12.3 % (1.3 m/s^2), 16.3 % (0.9), 23.1 % (0.5); asserted above 10 %.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import butter, sosfiltfilt

from tests.helpers.stop_runs import stop_run
from trackcal.io.paramfile import table3_vehicle
from trackcal.model.bands import EN13848_BANDS, bandpass
from trackcal.model.chain import rail_profiles
from trackcal.model.chain_types import ChainOptions
from trackcal.model.integration import integrate_acceleration
from trackcal.model.local_speed import (
    SENSOR_INVERSE_LIMIT,
    SplitCorrection,
    limited_inverse_weight,
    sensor_inverse_gain,
    speed_varies,
    split_correction,
)
from trackcal.model.variants import sensor_forward_parts, sensor_space_gain, sensor_time_parts, SENSOR_DEFAULTS

VEHICLE = table3_vehicle()
CORNER_HZ = 0.3
TRUE_SENSOR = {"sensor_corner_hz": CORNER_HZ, "second_corner_ratio": 0.0, "gain": 1.0}
BAND = EN13848_BANDS["D1+D2"]


def _relative_error(milepost, estimate, run, minimum_speed_m_per_s=2.0):
    finite = np.isfinite(estimate)
    s, z = milepost[finite], estimate[finite]
    truth = np.interp(s, run.profile_milepost_m, run.profile_m)
    error = bandpass(z - truth, 0.25, BAND, taper_fraction=0.2)
    reference = bandpass(truth, 0.25, BAND, taper_fraction=0.2)
    order = np.argsort(run.milepost_m)
    speed = np.interp(s, run.milepost_m[order], run.speed_m_per_s[order])
    keep = speed >= minimum_speed_m_per_s
    return float(np.sqrt(np.sum(error[keep] ** 2) / np.sum(reference[keep] ** 2)))


def _profile(run, mode, correction=None):
    correction = correction or split_correction("sensor", TRUE_SENSOR, VEHICLE)
    return rail_profiles(
        run.time_s,
        {"a1": run.acceleration_m_per_s2},
        [("a1", 1, "left")],
        run.milepost_m,
        run.speed_m_per_s,
        {"left": correction},
        VEHICLE,
        ChainOptions(mode=mode),
    )


@pytest.fixture(scope="module", params=[0.5, 0.9, 1.3], ids=lambda a: f"{a}m/s2")
def run_through_a_stop(request):
    return stop_run(request.param, VEHICLE, sensor_corner_hz=CORNER_HZ)


def test_a_stop_at_several_accelerations_is_recovered_by_the_new_chain_and_not_by_the_constant_speed_one(
    run_through_a_stop,
):
    run = run_through_a_stop
    new = _profile(run, "local_speed")
    old = _profile(run, "spatial")
    new_error = _relative_error(new.milepost_m, new.z_m["left"], run)
    old_error = _relative_error(old.milepost_m, old.z_m["left"], run)
    assert new_error < 0.08, new_error
    assert old_error > 0.10, old_error
    # one record through the stop: no gap, no step at the stand
    finite = np.isfinite(new.z_m["left"])
    assert finite[np.searchsorted(new.milepost_m, run.stop_milepost_m)]
    assert any("joined at their standstill" in note for note in new.notes)


def test_auto_takes_the_local_speed_chain_where_the_speed_varies(run_through_a_stop):
    run = run_through_a_stop
    auto = _profile(run, "auto")
    assert any("mode local_speed" in note for note in auto.notes)
    local = _profile(run, "local_speed")
    np.testing.assert_allclose(auto.z_m["left"], local.z_m["left"], rtol=0, atol=1e-12)
    varies, _ = speed_varies(run.time_s, run.speed_m_per_s, ChainOptions())
    assert varies
    steady, why = speed_varies(run.time_s, np.full(run.time_s.size, 12.0), ChainOptions())
    assert not steady and "within" in why


def test_at_constant_speed_the_new_chain_agrees_with_the_paper_form():
    """No stop, 12 m/s throughout: omega = v k holds, so splitting the correction changes nothing but resampling."""
    rng = np.random.default_rng(5)
    from trackcal.calib.synthetic import first_order_highpass, german_profile
    from tests.helpers.stop_runs import _axle_acceleration

    profile = german_profile(2000.0, 0.05, rng, shortest_m=2.0, longest_m=60.0)
    profile_milepost = -600.0 + 0.05 * np.arange(profile.size)
    speed = 12.0
    # the sensor and the bogie run for 40 s before the record starts (their state is then the steady one)
    fine = np.arange(-40.0, 1300.0 / speed, 1.0 / 400.0)
    milepost = 50.0 + speed * fine
    acceleration = first_order_highpass(
        _axle_acceleration(fine + 40.0, np.interp(milepost, profile_milepost, profile), VEHICLE), 400.0, CORNER_HZ
    )
    acceleration = sosfiltfilt(butter(6, 35.0, fs=400.0, output="sos"), acceleration)
    recorded = fine >= 0.0
    t, a, m = fine[recorded][::4], acceleration[recorded][::4], milepost[recorded][::4]
    # the exact inverse of the corners (no limit): the limited one is a deliberate difference
    for correction in (
        split_correction("sensor", TRUE_SENSOR, VEHICLE, inverse_limit=np.inf),
        split_correction("paper", _identity_filter(), VEHICLE),
    ):
        results = {}
        for mode in ("spatial", "local_speed"):
            results[mode] = rail_profiles(
                t,
                {"a1": a},
                [("a1", 1, "left")],
                m,
                np.full(t.size, speed),
                {"left": correction},
                VEHICLE,
                ChainOptions(mode=mode),
            )
        grid = results["spatial"].milepost_m
        inner = (grid > 250.0) & (grid < 1100.0)
        old = results["spatial"].z_m["left"]
        new = np.interp(grid, results["local_speed"].milepost_m, results["local_speed"].z_m["left"])
        band_old = bandpass(old, 0.25, BAND)[inner]
        band_new = bandpass(new, 0.25, BAND)[inner]
        # measured 0.30 % (sensor), 0.16 % (paper variant): the baselines (6th degree on the paper's
        # form, 1st on the new one) and the two resamplings differ (time then grid, against grid then k)
        assert np.sqrt(np.mean((band_new - band_old) ** 2) / np.mean(band_old**2)) < 0.02


def _identity_filter():
    return {
        "k_a_rad_per_m": 0.0,
        "k_b_rad_per_m": 1e-3,
        "k_c_rad_per_m": 2e-3,
        "k_d_rad_per_m": 3e-3,
        "k_e_rad_per_m": 4e-3,
        "gain_1": 1.0,
        "gain_2": 1.0,
        "gain_3": 1.0,
        "phase_cutoff_rad_per_m": 1e9,
        "phase_slope_m": 0.0,
        "phase_offset_rad": 0.0,
    }


def test_the_sensor_split_factors_the_sensor_forward_operator():
    """time_parts(v k) * space_gain(k) is the sensor variant's
    forward operator at speed v (same formulas, other order)."""
    values = {**SENSOR_DEFAULTS, **TRUE_SENSOR, "second_corner_ratio": 0.4, "k1_N_per_m": 1.55e7, "c2_N_s_per_m": 3e4}
    k = np.linspace(0.01, 3.0, 300)
    rng = np.random.default_rng(1)
    x = rng.standard_normal(k.size) + 1j * rng.standard_normal(k.size)
    for speed in (2.0, 9.0, 20.0):
        re, im = sensor_forward_parts(x.real, x.imag, k, speed, values, VEHICLE, None)
        t_re, t_im = sensor_time_parts(speed * k, values, VEHICLE)
        split = sensor_space_gain(k, values) * (t_re + 1j * t_im) * x
        np.testing.assert_allclose(split, re + 1j * im, rtol=1e-12, atol=1e-15)


def test_split_correction_is_also_the_combined_operator():
    correction = split_correction("sensor", TRUE_SENSOR, VEHICLE)
    assert isinstance(correction, SplitCorrection)
    k = np.linspace(0.0, 2.0, 50)
    spectrum = np.ones(k.size, dtype=complex)
    # exact: calling the correction is its combined operator, the same function
    np.testing.assert_array_equal(correction(spectrum, k, 10.0), correction.combined(spectrum, k, 10.0))
    with pytest.raises(ValueError, match="model variant"):
        split_correction("sensr", TRUE_SENSOR, VEHICLE)


def test_zero_velocity_at_both_ends_of_a_record_at_rest():
    """A known motion: x(t) = sin^2 (pi t / T) (at rest at both ends) plus an accelerometer offset."""
    t = np.arange(0.0, 20.0, 0.01)
    period = t[-1]
    x = 1e-3 * np.sin(np.pi * t / period) ** 2 * np.sin(2 * np.pi * t / 1.7)
    acceleration = np.gradient(np.gradient(x, t, edge_order=2), t, edge_order=2) + 0.02
    result = integrate_acceleration(t, acceleration, 1, zero_initial_velocity=True, zero_final_velocity=True)
    # exact: the initial velocity is set to zero (the boundary condition), not computed
    assert result.velocity[0] == 0.0 and abs(result.velocity[-1]) < 1e-15
    # the offset is a ramp in velocity, removed exactly by the line; the motion comes back to its discretisation error
    error = (result.displacement - result.displacement.mean()) - (x - x.mean())
    assert np.sqrt(np.mean(error**2)) < 0.02 * np.sqrt(np.mean((x - x.mean()) ** 2))


def test_the_forward_model_for_a_calibration_recovers_the_profile_with_the_true_values():
    """local_speed_forward (what a calibration on a stretch
    with a stop would call per parameter set) with the true values."""
    from trackcal.model.local_speed import integrate_segments, local_speed_forward

    run = stop_run(0.9, VEHICLE, sensor_corner_hz=CORNER_HZ)
    channel = integrate_segments(
        run.time_s, run.acceleration_m_per_s2, run.milepost_m, run.speed_m_per_s, ChainOptions(mode="local_speed")
    )
    (gridded,) = local_speed_forward([channel], "sensor", TRUE_SENSOR, VEHICLE)
    assert _relative_error(gridded.milepost_m, gridded.displacement_m, run) < 0.08  # measured 4.7 %, as the chain
    (wrong,) = local_speed_forward([channel], "sensor", {**TRUE_SENSOR, "sensor_corner_hz": 0.6}, VEHICLE)
    assert (
        _relative_error(wrong.milepost_m, wrong.displacement_m, run) > 0.1
    )  # the corner is seen: a calibration has a gradient


def test_the_limited_inverse_is_exact_where_the_sensor_passes_well_and_bounded_where_it_does_not():
    # analytic: w(g) = (1 + (g / L)^8)^(-1/8), so g w <= L for every g and 1 - w <= (g / L)^8 / 8
    gain = np.geomspace(1.0, 1e4, 2001)
    weighted = gain * limited_inverse_weight(gain, 5.0)
    assert np.all(weighted <= 5.0 * (1.0 + 1e-12))
    well = gain <= 3.0
    assert np.all(1.0 - limited_inverse_weight(gain[well], 5.0) <= (gain[well] / 5.0) ** 8 / 8.0 + 1e-15)
    assert np.max(1.0 - limited_inverse_weight(gain[well], 5.0)) < 0.0022
    assert weighted[-1] == pytest.approx(5.0, rel=1e-6)
    # exact: no limit gives a weight of one
    assert np.array_equal(limited_inverse_weight(gain, np.inf), np.ones_like(gain))


def test_the_sensor_time_part_is_the_exact_inverse_times_the_limiting_weight():
    omega = 2.0 * np.pi * np.geomspace(0.01, 20.0, 400)
    ones = np.ones(omega.size, dtype=complex)
    limited = split_correction("sensor", TRUE_SENSOR, VEHICLE).time_part(ones, omega)
    exact = split_correction("sensor", TRUE_SENSOR, VEHICLE, inverse_limit=np.inf).time_part(ones, omega)
    full = {**SENSOR_DEFAULTS, **TRUE_SENSOR}
    weight = limited_inverse_weight(sensor_inverse_gain(omega, full), SENSOR_INVERSE_LIMIT)
    np.testing.assert_allclose(limited, exact * weight, rtol=1e-12, atol=0.0)
