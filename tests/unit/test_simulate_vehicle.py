"""The simulator's quarter-bogie in the time domain against the processing chain's H1.

A rail of pure cosine profile at constant speed: the simulated axle-box
acceleration of each wheel, fitted in the steady state, must equal
``-w^2 X1`` with ``X1 = Z / H1(w)`` from :func:`trackcal.model.vehicle.h1` (numpy's
convention), in magnitude and phase, for every wheel against its own input
(axle 2 runs the wheelbase later). The path is the simulator's own:
TrackProfile -> simulate_vehicle (quarter-bogies from
trackcal.model.vehicle.quarter_bogie_matrices) with an anti-alias filter in series,
sampled after it, exactly as the acquisition is simulated.
"""

from __future__ import annotations

import numpy as np
import pytest

from trackcal.model.vehicle import h1
from trackcal.simulate.config import Accelerometers, AntiAlias
from trackcal.simulate.sensor import analog_chain, analog_chain_response
from trackcal.simulate.track import TrackProfile
from trackcal.simulate.vehicle import simulate_vehicle
from trackcal.io.paramfile import table3_vehicle

SPEED_M_PER_S = 10.0
STEP_S = 1.0 / 2000
GRID_M = SPEED_M_PER_S * STEP_S  # grid points fall on the time samples: the input samples are exact cosines
AMPLITUDE_M = 1e-3


def cosine_track(wavelength_m: float, length_m: float) -> TrackProfile:
    s = np.arange(0.0, length_m + GRID_M / 2, GRID_M)
    z = AMPLITUDE_M * np.cos(2 * np.pi * s / wavelength_m)
    zero = np.zeros_like(s)
    return TrackProfile(s, z, z.copy(), zero, zero.copy(), [], np.zeros(0), np.ones(1))


@pytest.mark.parametrize("frequency_hz", [0.8, 1.2, 5.0, 20.0, 55.0, 80.0])
def test_time_simulation_agrees_with_h1(frequency_hz):
    vehicle = table3_vehicle()
    wavelength = SPEED_M_PER_S / frequency_hz
    duration = 12.0
    track = cosine_track(wavelength, SPEED_M_PER_S * duration + 10.0)
    time = np.arange(0.0, duration, STEP_S)
    leading = 5.0 + SPEED_M_PER_S * time
    # a wide-band anti-alias filter in series, as in the acquisition; it removes the images of the hold
    spec = Accelerometers(
        sample_rate_hz=2000, sensor_highpass=None, ac_coupling=None, anti_alias=AntiAlias(order=6, cutoff_hz=400)
    )
    chain = analog_chain(spec)
    response = simulate_vehicle(vehicle, track, time, leading, acquisition=(np.eye(4), np.ones(4), chain))
    w = 2 * np.pi * frequency_hz
    tail = time > 6.0  # upper-mass mode (1.2 Hz, damping ratio 0.25) long decayed
    expected_ratio = (-w * w / h1(np.array([w]), vehicle)[0]) * analog_chain_response(chain, np.array([frequency_hz]))[
        0
    ]
    # the hold scales the fundamental by sinc^2(f h) (0.7 % at 80 Hz, 2 kHz); its images are filtered out
    expected_ratio *= np.sinc(frequency_hz * STEP_S) ** 2
    basis = np.column_stack([np.cos(w * time[tail]), np.sin(w * time[tail])])
    for wheel in range(4):
        out_c, out_s = np.linalg.lstsq(basis, response.acquired_m_per_s2[tail, wheel], rcond=None)[0]
        in_c, in_s = np.linalg.lstsq(basis, response.wheel_input_m[tail, wheel], rcond=None)[0]
        ratio = complex(out_c, -out_s) / complex(in_c, -in_s)
        assert abs(ratio) / abs(expected_ratio) == pytest.approx(1.0, abs=2e-5)
        assert np.angle(ratio / expected_ratio) == pytest.approx(0.0, abs=2e-5)
    # the unfiltered axle-box samples: the same physics, but the acceleration's response stays large at
    # high frequency (-> k1/m1), so the images of the hold fold back onto f: sum them (0.25 % at 2 kHz)
    in_c, in_s = np.linalg.lstsq(basis, response.wheel_input_m[tail, 0], rcond=None)[0]
    out_c, out_s = np.linalg.lstsq(basis, response.acceleration_m_per_s2[tail, 0], rcond=None)[0]
    raw = complex(out_c, -out_s) / complex(in_c, -in_s)
    k = np.arange(-20000, 20001)
    lines = 2 * np.pi * (frequency_hz + k / STEP_S)
    hold = np.sum(np.sinc(frequency_hz * STEP_S + k) ** 2 * (-lines * lines / h1(lines, vehicle)))
    assert abs(raw / hold - 1) < 1e-4
    assert abs(raw / (-w * w / h1(np.array([w]), vehicle)[0]) - 1) < 4e-3


def test_stiffer_track_under_one_wheel_changes_only_that_wheel():
    vehicle = table3_vehicle()
    track = cosine_track(0.5, 80.0)
    stiff = TrackProfile(
        track.milepost_m,
        track.geometry_left_m,
        track.geometry_right_m,
        track.roughness_left_m,
        track.roughness_right_m,
        [],
        np.array([0.0]),
        np.array([1.0, 2.0]),  # factor 2 everywhere on the grid (breaks at 0)
    )
    time = np.arange(0.0, 3.0, STEP_S)
    leading = 5.0 + SPEED_M_PER_S * time
    soft = simulate_vehicle(vehicle, track, time, leading)
    hard = simulate_vehicle(vehicle, stiff, time, leading)
    doubled = simulate_vehicle(vehicle.replace(k1_N_per_m=2 * vehicle.k1_N_per_m), track, time, leading)
    np.testing.assert_allclose(hard.acceleration_m_per_s2, doubled.acceleration_m_per_s2, rtol=1e-9, atol=1e-9)
    assert not np.allclose(hard.acceleration_m_per_s2, soft.acceleration_m_per_s2)
