"""The signal chain end to end on synthetic runs whose rail profile is known.

Accelerations are generated from eq. (9) of the paper with M, C, K and f
written here (independently of ``trackcal.model.vehicle``): at constant speed in
closed form (steady-state response of each sinusoid of the profile), with a
stop by a time-domain simulation (scipy.signal.lsim, input sampled at
1 kHz). The chain runs with L = 1 and P inactive, so it must return the rail
profile itself.

Error measure: rms of the 3-70 m band-passed error over rms of the
band-passed truth (trackcal.model.bands.bandpass with a 20 % raised-cosine
transition, so that the larger error at a segment's ends does not ring into
the middle), away from the segment ends. Tolerance budget at constant
speed: the 6th-degree baselines remove, besides drift, what of the signal a
polynomial over the segment can absorb; their end effect (Legendre
polynomials are flexible near the ends) reaches about 100 m into a 1.2 km
segment; gridding by cell means attenuates 3 m waves by 1.1 %. Measured:
0.5-1.3 % away from the ends; asserted: 2.5 %.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid
from scipy.signal import lsim

from trackcal.model.bands import EN13848_BANDS, bandpass
from trackcal.model.chain import rail_profiles
from trackcal.model.chain_types import ChainOptions
from trackcal.model.correction import (
    assemble_windows,
    correct_displacement,
    mean_speed_h1_error,
    paper_profile,
    spectral_windows,
    window_values,
)
from trackcal.model.gridding import axle_box_displacement, crop
from trackcal.model.parameters import FilterParameters
from trackcal.model.spectral import forward_parts
from trackcal.io.paramfile import table3_vehicle

M1, M2, K1, K2, C2 = 130.0, 8362.5, 1.55e7, 4.5e5, 30000.0  # Table 3
VEHICLE = table3_vehicle()
WHEELBASE_M = VEHICLE.wheelbase_m
IDENTITY_FILTER = FilterParameters(0.0, 1e-3, 2e-3, 3e-3, 4e-3, 1.0, 1.0, 1.0, 1e9, 0.0, 0.0)
FILTERS = {"left": IDENTITY_FILTER, "right": IDENTITY_FILTER}
STEP_S = 0.01
BAND = EN13848_BANDS["D1+D2"]


def _matrices():
    """Eq. (9): M q'' + C q' + K q = f z, q = (x1, x2)."""
    mass = np.diag([M1, M2])
    damping = np.array([[C2, -C2], [-C2, C2]])
    stiffness = np.array([[K1 + K2, -K2], [-K2, K2]])
    return mass, damping, stiffness, np.array([K1, 0.0])


def _lower_mass_response(omega: np.ndarray) -> np.ndarray:
    """X1 / Z for z = Re(Z e^{+i omega t}), omega >= 0."""
    mass, damping, stiffness, forcing = _matrices()
    return np.array(
        [np.linalg.solve(stiffness - w * w * mass + 1j * w * damping, forcing.astype(complex))[0] for w in omega]
    )


class Profile:
    """A rail profile: 60 sinusoids, wavelengths log-uniform in 3-150 m, 2 mm rms."""

    def __init__(self, seed: int):
        rng = np.random.default_rng(seed)
        wavelength = np.exp(rng.uniform(np.log(3.0), np.log(150.0), 60))
        self.k = 2 * np.pi / wavelength
        amplitude = rng.normal(size=60) * np.sqrt(wavelength)
        self.amplitude = amplitude * 2e-3 / np.sqrt(np.sum(amplitude**2) / 2)
        self.phase = rng.uniform(0, 2 * np.pi, 60)

    def __call__(self, s):
        return np.sum(
            self.amplitude * np.cos(np.multiply.outer(np.asarray(s, dtype=float), self.k) + self.phase), axis=-1
        )

    def constant_speed_acceleration(self, start_m: float, velocity_m_per_s: float, t: np.ndarray) -> np.ndarray:
        """x1'' of the axle at s(t) = start + velocity t (velocity signed), steady state."""
        omega = self.k * abs(velocity_m_per_s)
        response = _lower_mass_response(omega)
        # z_j(t) = A cos(k v t + k s0 + phi): for v < 0 the time frequency is
        # |k v| and the response's phase enters with the opposite sign.
        phase = np.multiply.outer(t, self.k * velocity_m_per_s) + self.k * start_m + self.phase
        phase = phase + np.sign(velocity_m_per_s) * np.angle(response)
        return np.sum(-(omega**2) * self.amplitude * np.abs(response) * np.cos(phase), axis=-1)


def _simulate(profile: Profile, t_fine: np.ndarray, s_fine: np.ndarray, t: np.ndarray) -> np.ndarray:
    """x1'' by exact (matrix-exponential, linear-hold) simulation of eq. (9) from static equilibrium."""
    mass, damping, stiffness, forcing = _matrices()
    inverse = np.linalg.inv(mass)
    a = np.block([[np.zeros((2, 2)), np.eye(2)], [-inverse @ stiffness, -inverse @ damping]])
    b = np.concatenate([np.zeros(2), inverse @ forcing])[:, None]
    z = profile(s_fine)
    _, state, _ = lsim((a, b, np.eye(4), np.zeros((4, 1))), z, t_fine, X0=[z[0], z[0], 0.0, 0.0])
    x1, x2, v1, v2 = (np.interp(t, t_fine, state[:, i]) for i in range(4))
    z_t = profile(np.interp(t, t_fine, s_fine))
    return (C2 * v2 - C2 * v1 + K2 * x2 - (K1 + K2) * x1 + K1 * z_t) / M1


def _finite_runs(values: np.ndarray) -> list[np.ndarray]:
    index = np.flatnonzero(np.isfinite(values))
    return [run for run in np.split(index, np.flatnonzero(np.diff(index) > 1) + 1) if run.size]


def _band_error(milepost: np.ndarray, estimate: np.ndarray, profile: Profile, margin_m: float, select=None) -> float:
    """Relative rms error in 3-70 m, over the finite runs, ``margin_m`` away from their ends."""
    error_sq, truth_sq = 0.0, 0.0
    for run in _finite_runs(estimate):
        s = milepost[run]
        truth = profile(s)
        error = bandpass(estimate[run] - truth, 0.25, BAND, taper_fraction=0.2)
        reference = bandpass(truth, 0.25, BAND, taper_fraction=0.2)
        keep = (s >= s[0] + margin_m) & (s <= s[-1] - margin_m)
        if select is not None:
            keep &= select[run]
        error_sq += np.sum(error[keep] ** 2)
        truth_sq += np.sum(reference[keep] ** 2)
    return float(np.sqrt(error_sq / truth_sq))


def _constant_speed_run(direction: int, speed: float = 15.0, length_m: float = 1200.0, start_m: float = 1000.0):
    profiles = {"left": Profile(7), "right": Profile(8)}
    t = np.arange(0.0, length_m / speed, STEP_S)
    milepost = start_m + direction * speed * t  # of the leading axle
    channels, specs = {}, []
    for rail, profile in profiles.items():
        for axle in (1, 2):
            name = f"az_a{axle}_{rail}"
            # The trailing axle is wheelbase_m behind along the travel.
            behind = start_m - direction * (axle - 1) * WHEELBASE_M
            channels[name] = profile.constant_speed_acceleration(behind, direction * speed, t)
            specs.append((name, axle, rail))
    return t, channels, specs, milepost, np.full(t.size, speed), profiles


@pytest.fixture(scope="module")
def increasing_run():
    return _constant_speed_run(+1)


@pytest.mark.parametrize("direction", [+1, -1])
def test_constant_speed_run_returns_the_profile(direction, increasing_run):
    t, channels, specs, milepost, speed, profiles = increasing_run if direction > 0 else _constant_speed_run(-1)
    result = rail_profiles(t, channels, specs, milepost, speed, FILTERS, VEHICLE, ChainOptions())
    for rail, profile in profiles.items():
        assert _band_error(result.milepost_m, result.z_m[rail], profile, 100.0) < 0.025
        # Each axle on its own: this is what proves the trailing axle's
        # shift (sign and size) for this direction of travel.
        for axle in (1, 2):
            assert _band_error(result.milepost_m, result.per_channel[f"az_a{axle}_{rail}"], profile, 100.0) < 0.025
        # Sensitivity: a trailing axle misplaced by twice the wheelbase (the
        # wrong sign) would be far off.
        trailing = result.per_channel[f"az_a2_{rail}"]
        shift = int(round(2 * WHEELBASE_M / 0.25))
        misplaced = np.roll(trailing, shift if direction > 0 else -shift)
        assert _band_error(result.milepost_m, misplaced, profile, 100.0) > 0.3
        # Fused over both axles where both cover a point.
        assert np.max(result.axle_count[rail]) == 2
    assert any("fused" in note for note in result.notes)
    # Mileposts of the grid: uniform 0.25 m, spanning the run (both axles).
    np.testing.assert_allclose(np.diff(result.milepost_m), 0.25)
    covered = result.milepost_m[np.isfinite(result.z_m["left"])]
    assert covered.min() == pytest.approx(min(milepost.min(), milepost.min() - WHEELBASE_M * direction), abs=1.0)
    assert covered.max() == pytest.approx(max(milepost.max(), milepost.max() - WHEELBASE_M * direction), abs=1.0)


def test_vehicle_correction_matters(increasing_run):
    # Without H1 (vehicle=None inside the forward operator) the error in the
    # band is the vehicle's own few per cent: the test above is not blind to it.
    t, channels, specs, milepost, speed, profiles = increasing_run
    gridded = axle_box_displacement(t, channels["az_a1_left"], milepost, speed)
    with_vehicle = correct_displacement(gridded, IDENTITY_FILTER, VEHICLE)
    without = correct_displacement(gridded, IDENTITY_FILTER, None)
    e_with = _band_error(gridded.milepost_m, with_vehicle, profiles["left"], 100.0)
    e_without = _band_error(gridded.milepost_m, without, profiles["left"], 100.0)
    assert e_without > 3 * e_with


def test_correction_is_exactly_the_forward_operator_on_the_exposed_windows(increasing_run):
    # The calibration takes X1 from axle_box_displacement and applies
    # forward_parts itself: same windows, same spectra, same result.
    t, channels, _, milepost, speed, _ = increasing_run
    options = ChainOptions(window_length_m=400.0)
    gridded = axle_box_displacement(t, channels["az_a1_right"], milepost, speed, options)
    table2_right = FilterParameters(0.040, 0.042, 0.063, 0.251, 0.628, 1.0, 1.3, 0.2, 2.271, 0.248, 1.347)
    windows = spectral_windows(gridded, options)
    assert len(windows) > 1
    by_hand = []
    for w in windows:
        re, im = forward_parts(
            w.spectrum.real, w.spectrum.imag, w.wavenumber_rad_per_m, w.speed_m_per_s, table2_right, VEHICLE
        )
        by_hand.append(window_values(w, re + 1j * im))
    np.testing.assert_allclose(
        assemble_windows(gridded, windows, by_hand),
        correct_displacement(gridded, table2_right, VEHICLE, options),
        rtol=0,
        atol=1e-15,
    )
    # The window data are the gridded X1 in travel order, and the synthesis
    # weights are a partition of unity.
    total = np.zeros(gridded.milepost_m.size)
    for w in windows:
        np.testing.assert_allclose(
            np.fft.irfft(w.spectrum, n=w.sample_count)[: w.index.size],
            gridded.displacement_m[w.index],
            rtol=0,
            atol=1e-17,
        )
        np.add.at(total, w.index, w.synthesis_weight)
    np.testing.assert_allclose(total[np.isfinite(gridded.displacement_m)], 1.0)


def test_paper_mode_and_windows_agree_with_the_spatial_mode_at_constant_speed(increasing_run):
    t, channels, specs, milepost, speed, profiles = increasing_run
    spatial = rail_profiles(t, channels, specs, milepost, speed, FILTERS, VEHICLE, ChainOptions())
    for options in (ChainOptions(mode="paper"), ChainOptions(window_length_m=300.0)):
        other = rail_profiles(t, channels, specs, milepost, speed, FILTERS, VEHICLE, options)
        np.testing.assert_allclose(other.milepost_m, spatial.milepost_m)
        for rail, profile in profiles.items():
            assert _band_error(other.milepost_m, other.z_m[rail], profile, 100.0) < 0.025


def test_missing_channels_degrade_and_say_so(increasing_run):
    t, channels, specs, milepost, speed, profiles = increasing_run
    partial = dict(channels)
    del partial["az_a2_left"]
    partial["az_a1_right"] = np.full(t.size, np.nan)  # a dead channel
    result = rail_profiles(t, partial, specs, milepost, speed, FILTERS, VEHICLE, ChainOptions())
    text = "\n".join(result.notes)
    assert "az_a2_left" in text and "missing" in text
    assert "az_a1_right" in text and "no finite sample" in text
    assert "left rail: az_a2_left missing; profile from axle 1 only" in text
    assert np.max(result.axle_count["left"]) == 1 and np.max(result.axle_count["right"]) == 1
    for rail, profile in profiles.items():
        assert _band_error(result.milepost_m, result.z_m[rail], profile, 100.0) < 0.025
    # Leading axle alone, by option, when both exist; when it is dead, the trailing one says so.
    alone = rail_profiles(t, partial, specs, milepost, speed, FILTERS, VEHICLE, ChainOptions(fuse_axles=False))
    assert "right rail: leading channel az_a1_right missing; profile from axle 2 (az_a2_right)" in alone.notes
    # exact: with fuse_axles off the rail's profile is the leading channel's, copied
    np.testing.assert_array_equal(alone.z_m["left"], alone.per_channel["az_a1_left"])
    # No channel at all on a rail: an empty profile and a note.
    none_left = {k: v for k, v in channels.items() if "left" not in k}
    empty = rail_profiles(t, none_left, specs, milepost, speed, FILTERS, VEHICLE)
    assert np.all(np.isnan(empty.z_m["left"])) and "left rail: no usable channel; its profile is empty" in empty.notes


@pytest.fixture(scope="module")
def stop_run():
    """Rest 2 s, 0-15 m/s in 15 s, 25 s cruise, stop in 15 s, 5 s at rest, and again."""
    phases = [
        (2, 0, 0),
        (15, 0, 15),
        (25, 15, 15),
        (15, 15, 0),
        (5, 0, 0),
        (15, 0, 15),
        (25, 15, 15),
        (15, 15, 0),
        (2, 0, 0),
    ]
    total = sum(p[0] for p in phases)
    t_fine = np.arange(0.0, total, 0.001)
    v_fine = np.zeros_like(t_fine)
    start = 0.0
    for duration, v0, v1 in phases:
        inside = (t_fine >= start) & (t_fine < start + duration)
        v_fine[inside] = v0 + (v1 - v0) * (t_fine[inside] - start) / duration
        start += duration
    s_fine = 500.0 + cumulative_trapezoid(v_fine, t_fine, initial=0.0)
    t = np.arange(0.0, total - 0.01, STEP_S)
    profile = Profile(11)
    channels = {
        "a1": _simulate(profile, t_fine, s_fine, t),
        "a2": _simulate(profile, t_fine, s_fine - WHEELBASE_M, t),
    }
    return t, channels, np.interp(t, t_fine, s_fine), np.interp(t, t_fine, v_fine), profile


def test_run_with_a_stop(stop_run):
    t, channels, milepost, speed, profile = stop_run
    specs = [("a1", 1, "left"), ("a2", 2, "left")]
    # the paper's constant-speed form (mode 'auto' takes the local-speed
    # chain on this run: see test_run_with_a_stop_local_speed)
    result = rail_profiles(
        t, channels, specs, milepost, speed, {"left": IDENTITY_FILTER}, VEHICLE, ChainOptions(mode="spatial")
    )
    segment_notes = [n for n in result.notes if n.startswith("segment ")]
    assert len(segment_notes) == 2 and all("zero initial velocity imposed" in n for n in segment_notes)
    stop_m = float(milepost[np.argmin(np.abs(t - 61.0))])  # where the tram stands
    for name in ("a1", "a2"):
        z = result.per_channel[name]
        runs = _finite_runs(z)
        assert len(runs) == 2
        # The gap per axle is the distance covered below 1 m/s: v^2 / (2 a) twice, 1 m.
        gap_m = result.milepost_m[runs[1][0]] - result.milepost_m[runs[0][-1]]
        assert 0.5 < gap_m < 2.0
        offset = 0.0 if name == "a1" else -WHEELBASE_M
        assert result.milepost_m[runs[0][-1]] < stop_m + offset < result.milepost_m[runs[1][0]]
    # The fused profile bridges each axle's gap with the other axle.
    assert len(_finite_runs(result.z_m["left"])) == 1
    grid_speed = result.speed_m_per_s
    # At cruise the chain is as good as at constant speed, with 600 m
    # segments (measured 1.9-2.1 %).
    cruise = grid_speed >= 14.0
    for z in (result.z_m["left"], result.per_channel["a1"], result.per_channel["a2"]):
        assert _band_error(result.milepost_m, z, profile, 0.0, select=cruise) < 0.035
    # While accelerating and braking the time-domain baseline removes what
    # is slow in time, i.e. longer waves at lower speed (a 6th-degree
    # polynomial over 53 s passes periods below ~15 s: 30 m at 2 m/s).
    # Measured 8.8-12.4 % above 5 m/s: the limit of the method, not hidden.
    moving = grid_speed >= 5.0
    for z in (result.per_channel["a1"], result.per_channel["a2"]):
        assert _band_error(result.milepost_m, z, profile, 0.0, select=moving) < 0.2


def test_run_with_a_stop_local_speed(stop_run):
    """The same run by the default chain (mode 'auto': the local-speed one, the run stops): one record through the stop.

    Measured 1.2-1.3 % at cruise (>= 14 m/s), 1.3-1.5 % above 5 m/s and 1.4-2.2 % over
    the whole run, against 2.6 % / 11-12 % / 19 % for the paper's form above; asserted
    2.5 % at cruise and above 5 m/s, 4 % over the whole run.
    """
    t, channels, milepost, speed, profile = stop_run
    specs = [("a1", 1, "left"), ("a2", 2, "left")]
    result = rail_profiles(t, channels, specs, milepost, speed, {"left": IDENTITY_FILTER}, VEHICLE)
    assert any("mode local_speed" in note for note in result.notes)
    for name in ("a1", "a2"):
        assert len(_finite_runs(result.per_channel[name])) == 1  # joined at the stop: no gap
    grid_speed = result.speed_m_per_s
    for z in (result.z_m["left"], result.per_channel["a1"], result.per_channel["a2"]):
        assert _band_error(result.milepost_m, z, profile, 0.0, select=grid_speed >= 14.0) < 0.025
        assert _band_error(result.milepost_m, z, profile, 0.0, select=grid_speed >= 5.0) < 0.025
        assert _band_error(result.milepost_m, z, profile, 0.0, select=grid_speed >= 0.0) < 0.04


def _ramp_run(v_start: float, v_end: float, length_m: float, profile: Profile):
    duration = 2 * length_m / (v_start + v_end)
    t_fine = np.arange(0.0, duration, 0.001)
    v_fine = v_start + (v_end - v_start) * t_fine / duration
    s_fine = 100.0 + cumulative_trapezoid(v_fine, t_fine, initial=0.0)
    t = np.arange(0.0, duration - 0.01, STEP_S)
    return t, _simulate(profile, t_fine, s_fine, t), np.interp(t, t_fine, s_fine), np.interp(t, t_fine, v_fine)


def test_cost_of_h1_at_the_mean_speed():
    # 2 km accelerating from 40 to 70 km/h. With L = 1 and P inactive the
    # paper mode applies H1 in time, i.e. at the true omega whatever the
    # speed: the reference. One spatial window at the mean speed differs
    # from it by the mean-speed approximation; 200 m windows, each at its
    # own speed, remove most of it.
    profile = Profile(21)
    t, acceleration, milepost, speed = _ramp_run(40 / 3.6, 70 / 3.6, 2000.0, profile)
    assert mean_speed_h1_error(speed, VEHICLE) == pytest.approx(0.0585, abs=0.002)  # the worst-case bound
    assert mean_speed_h1_error(np.full(10, 15.0), VEHICLE) < 1e-12
    gridded = axle_box_displacement(t, acceleration, milepost, speed)
    exact_h1 = paper_profile(t, acceleration, milepost, speed, IDENTITY_FILTER, VEHICLE).displacement_m
    whole = correct_displacement(gridded, IDENTITY_FILTER, VEHICLE)
    windowed = correct_displacement(gridded, IDENTITY_FILTER, VEHICLE, ChainOptions(window_length_m=200.0))
    inner = slice(400, -400)  # 100 m from the ends

    def relative(a, b):
        d = bandpass(a - b, 0.25, BAND, taper_fraction=0.2)[inner]
        return np.sqrt(np.mean(d**2)) / np.sqrt(np.mean(bandpass(b, 0.25, BAND, taper_fraction=0.2)[inner] ** 2))

    cost_whole, cost_windowed = relative(whole, exact_h1), relative(windowed, exact_h1)
    assert 0.003 < cost_whole < 0.02  # measured 1.2 %: small, as |H1| ~ 1 predicts
    assert cost_windowed < 0.5 * cost_whole
    assert _band_error(gridded.milepost_m, windowed, profile, 100.0) < _band_error(
        gridded.milepost_m, whole, profile, 100.0
    )


def test_crop_keeps_a_stretch_in_travel_order(increasing_run):
    t, channels, _, milepost, speed, _ = _constant_speed_run(-1, length_m=600.0)
    gridded = axle_box_displacement(t, channels["az_a1_left"], milepost, speed)
    part = crop(gridded, 700.0, 850.0)
    assert part.milepost_m[0] == pytest.approx(700.0) and part.milepost_m[-1] == pytest.approx(850.0)
    (segment,) = part.segments
    assert segment.direction == -1 and np.all(np.diff(part.milepost_m[segment.index]) < 0)
    # exact: values selected or copied, no arithmetic (crop only indexes)
    np.testing.assert_array_equal(part.displacement_m[segment.index], segment.values)
    # exact: values selected or copied, no arithmetic (crop only indexes)
    np.testing.assert_array_equal(
        part.displacement_m, gridded.displacement_m[(gridded.milepost_m >= 700) & (gridded.milepost_m <= 850)]
    )


def test_segments_and_options_are_validated():
    with pytest.raises(ValueError, match="did you mean 'baseline_degree'"):
        ChainOptions.from_dict({"baseline_degre": 6})
    with pytest.raises(ValueError, match="mode"):
        ChainOptions(mode="time")
    t = np.arange(0.0, 20.0, STEP_S)
    milepost = 10.0 * t
    milepost[700] = milepost[698]  # a jump back while moving
    with pytest.raises(ValueError, match="not strictly monotonic"):
        axle_box_displacement(t, np.zeros(t.size), milepost, np.full(t.size, 10.0))
    # Standstill only: nothing to grid, and a short stretch is dropped with a note.
    speed = np.where((t > 5) & (t < 7), 2.0, 0.0)
    gridded = axle_box_displacement(t, np.zeros(t.size), np.cumsum(speed) * STEP_S, speed)
    assert gridded.milepost_m.size == 0 and "dropped" in gridded.notes[0]


def test_timing_of_a_2400_m_run_at_100_hz():
    # 2.4 km at 50 km/h, four channels, Table 2 parameters, both rails.
    speed = 50 / 3.6
    t = np.arange(0.0, 2400.0 / speed, STEP_S)
    rng = np.random.default_rng(1)
    channels = {f"c{axle}{rail}": rng.normal(size=t.size) * 0.3 for axle in (1, 2) for rail in "lr"}
    specs = [(f"c{axle}{rail}", axle, {"l": "left", "r": "right"}[rail]) for axle in (1, 2) for rail in "lr"]
    table2 = {
        "right": FilterParameters(0.040, 0.042, 0.063, 0.251, 0.628, 1.0, 1.3, 0.2, 2.271, 0.248, 1.347),
        "left": FilterParameters(0.040, 0.042, 0.063, 0.251, 0.419, 1.0, 0.7, 0.5, 0.251, 0.300, 1.800),
    }
    start = time.perf_counter()
    result = rail_profiles(t, channels, specs, 37642.0 + speed * t, np.full(t.size, speed), table2, VEHICLE)
    elapsed = time.perf_counter() - start
    assert np.isfinite(result.z_m["left"]).sum() > 9000
    assert elapsed < 2.0  # measured ~0.05 s on the 2-core machine
