"""The simulated sensor and acquisition chain against the analytic responses of its analog prototypes.

References: scipy.signal.freqs on the transfer-function coefficients of
scipy.signal.butter (analog), which the chain's state space never uses; a
sinusoid's amplitude and phase fitted in the steady state.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from trackcal.simulate.config import Accelerometers, AntiAlias, HighPass
from trackcal.simulate.sensor import analog_chain, channel_gains, digitise, quantisation_step_m_per_s2, run_analog_chain

G = 9.80665


def butter_response(order: int, corner_hz: float, kind: str, frequency_hz: np.ndarray) -> np.ndarray:
    b, a = signal.butter(order, 2 * np.pi * corner_hz, kind, analog=True)
    return signal.freqs(b, a, worN=2 * np.pi * frequency_hz)[1]


def simulated_response(
    spec: Accelerometers, frequency_hz: float, step_s: float, duration_s: float, settle_s: float
) -> complex:
    t = np.arange(0.0, duration_s, step_s)
    w = 2 * np.pi * frequency_hz
    y = run_analog_chain(analog_chain(spec), np.cos(w * t)[:, None], step_s)[:, 0]
    tail = t >= settle_s
    c, s = np.linalg.lstsq(np.column_stack([np.cos(w * t[tail]), np.sin(w * t[tail])]), y[tail], rcond=None)[0]
    return complex(c, -s)


HIGHPASS_ONLY = dict(ac_coupling=None, anti_alias=None)


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("frequency_hz", [0.1, 0.25, 0.5, 1.0, 3.0])
def test_sensor_highpass_matches_its_analog_prototype(order, frequency_hz):
    spec = Accelerometers(sensor_highpass=HighPass(corner_hz=0.5, order=order), **HIGHPASS_ONLY)
    simulated = simulated_response(spec, frequency_hz, 1e-3, duration_s=40.0 + 5.0 / frequency_hz, settle_s=20.0)
    expected = butter_response(order, 0.5, "highpass", np.array([frequency_hz]))[0]
    # hold error at 1 kHz: (pi f h)^2 / 3 < 3e-5 on the fundamental; images pass the high-pass at gain 1
    assert abs(simulated / expected - 1) < 1e-4, (simulated, expected)


@pytest.mark.parametrize("frequency_hz", [0.05, 0.1, 0.3])
def test_ac_coupling_matches_its_analog_prototype(frequency_hz):
    spec = Accelerometers(sensor_highpass=None, ac_coupling=HighPass(corner_hz=0.1, order=1), anti_alias=None)
    simulated = simulated_response(spec, frequency_hz, 1e-2, duration_s=60.0 + 4.0 / frequency_hz, settle_s=50.0)
    expected = butter_response(1, 0.1, "highpass", np.array([frequency_hz]))[0]
    assert abs(simulated / expected - 1) < 1e-4


@pytest.mark.parametrize("frequency_hz", [2.0, 20.0, 35.0, 40.0, 45.0, 60.0])
def test_anti_alias_filter_matches_its_analog_prototype(frequency_hz):
    spec = Accelerometers(sensor_highpass=None, ac_coupling=None, anti_alias=AntiAlias(order=6))  # 0.4 x 100 Hz
    step = 1.0 / 20000
    simulated = simulated_response(spec, frequency_hz, step, duration_s=0.5 + 3.0 / frequency_hz, settle_s=0.4)
    expected = butter_response(6, 40.0, "lowpass", np.array([frequency_hz]))[0] * np.sinc(frequency_hz * step) ** 2
    assert abs(simulated / expected - 1) < 1e-5
    assert abs(simulated) == pytest.approx(1 / np.sqrt(1 + (frequency_hz / 40.0) ** 12), rel=1e-4)


def test_whole_chain_is_the_product_of_its_parts():
    spec = Accelerometers()  # 0.5 Hz sensor, 0.1 Hz coupling, 6th-order 40 Hz anti-alias
    f = np.array([0.2, 0.5, 2.0, 10.0, 40.0])
    chain = analog_chain(spec)
    product = (
        butter_response(1, 0.5, "highpass", f)
        * butter_response(1, 0.1, "highpass", f)
        * butter_response(6, 40.0, "lowpass", f)
    )
    np.testing.assert_allclose(
        signal.freqs_zpk(chain.zeros, chain.poles, chain.gain, worN=2 * np.pi * f)[1], product, rtol=1e-12
    )
    # and the time simulation of the series connection
    for frequency_hz, expected in zip(f[[1, 3]], product[[1, 3]]):
        simulated = simulated_response(spec, frequency_hz, 1e-4, duration_s=25.0 + 2.0 / frequency_hz, settle_s=24.0)
        assert abs(simulated / expected - 1) < 1e-4


def test_noise_quantisation_and_clipping():
    spec = Accelerometers(noise_rms_g=0.0005, adc_bits=16, full_scale_g=50.0, decimals=6)
    step = quantisation_step_m_per_s2(spec)
    assert step == pytest.approx(2 * 50.0 * G / 2**16)
    rng = np.random.default_rng(0)
    quiet = digitise(np.zeros((20000, 1)), spec, rng)
    # noise of 0.0049 m/s^2 against a 0.015 m/s^2 step: quantised noise has rms sqrt(sigma^2 + step^2/12) roughly
    counts = quiet[:, 0] / step
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6 / step)
    fine = Accelerometers(noise_rms_g=0.0005, adc_bits=24, full_scale_g=500.0, decimals=7)
    noise = digitise(np.zeros((20000, 1)), fine, np.random.default_rng(1))
    assert np.std(noise) == pytest.approx(0.0005 * G, rel=0.03)
    clipped = digitise(np.array([[1e4], [-1e4]]), spec, rng)
    np.testing.assert_allclose(np.abs(clipped[:, 0]), 50.0 * G, rtol=1e-6)


def test_channel_gains():
    spec = Accelerometers(gain_error_rms=0.02, gains={"az_a1_left": 1.05})
    gains = [channel_gains(spec, np.random.default_rng(seed)) for seed in range(300)]
    # exact: the value given is passed through unchanged, no arithmetic (a channel's stated gain)
    assert all(g["az_a1_left"] == 1.05 for g in gains)
    others = np.array([g["az_a2_right"] for g in gains])
    assert np.mean(others) == pytest.approx(1.0, abs=0.004)
    assert np.std(others) == pytest.approx(0.02, rel=0.15)
    # fixing one gain leaves the draws of the others unchanged
    free = channel_gains(Accelerometers(gain_error_rms=0.02), np.random.default_rng(7))
    fixed = channel_gains(spec, np.random.default_rng(7))
    assert free["az_a2_right"] == fixed["az_a2_right"]
