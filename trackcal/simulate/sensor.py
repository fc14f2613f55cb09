"""The accelerometer and acquisition chain.

Per channel, in the order the signal meets them:

1. sensitivity (gain) error of the channel, a factor ``1 + e``;
2. the accelerometer's own high-pass (ICP sensors: 0.5 Hz class), an
   analog Butterworth high-pass;
3. the acquisition's AC coupling, another analog Butterworth high-pass;
4. the causal anti-alias filter, an analog Butterworth low-pass (default
   6th order at 0.4 of the sampling rate);
5. sampling at the chosen rate (every R-th internal sample);
6. white noise at the sensor's resolution (0.0005 g rms for the PCB
   354C02; that figure is broadband, 1 Hz-10 kHz, so adding it whole to
   each sample is on the safe side);
7. quantisation to the ADC step ``2 full_scale / 2^bits`` and clipping.

The analog part (2-4) is simulated in series with the vehicle as one
continuous linear system (:func:`acquisition_state_space`), discretised
exactly for rail inputs linear between internal samples
(:mod:`trackcal.model.lti`), and sampled after the anti-alias filter, as the
acquisition does; its frequency response is :func:`analog_chain_response`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from trackcal.model.lti import StateSpace, discretise_foh, simulate_switched
from trackcal.io.run import STANDARD_GRAVITY_M_PER_S2
from trackcal.simulate.config import Accelerometers

__all__ = [
    "AnalogChain",
    "analog_chain",
    "analog_chain_response",
    "acquisition_state_space",
    "run_analog_chain",
    "digitise",
    "channel_gains",
]


@dataclass(frozen=True)
class AnalogChain:
    """The analog filters as zeros, poles and gain (s-plane, rad/s) and as a state space."""

    zeros: np.ndarray
    poles: np.ndarray
    gain: float
    state_space: StateSpace | None  # None: no filter at all (identity)


def analog_chain(spec: Accelerometers) -> AnalogChain:
    """Butterworth prototypes of the sensor high-pass, the AC coupling and the anti-alias filter."""
    sections = []
    kinds = []
    zeros, poles, gain = [], [], 1.0
    for highpass in (spec.sensor_highpass, spec.ac_coupling):
        if highpass is not None:
            sections.append(
                signal.butter(highpass.order, 2 * np.pi * highpass.corner_hz, "highpass", analog=True, output="zpk")
            )
            kinds.append("highpass")
    if spec.anti_alias is not None:
        cutoff = spec.anti_alias.cutoff_hz if spec.anti_alias.cutoff_hz is not None else 0.4 * spec.sample_rate_hz
        sections.append(signal.butter(spec.anti_alias.order, 2 * np.pi * cutoff, "lowpass", analog=True, output="zpk"))
        kinds.append("lowpass")
    if not sections:
        return AnalogChain(np.zeros(0), np.zeros(0), 1.0, None)
    for z, p, k in sections:
        zeros.append(z)
        poles.append(p)
        gain *= k
    # series connection of first- and second-order sections, each of unit gain in its pass band,
    # keeps the state space well scaled (a single section carrying (2 pi 40)^6 would not be)
    blocks = []
    for (z, p, k), kind in zip(sections, kinds):
        for pole in p[np.imag(p) >= 0]:
            if np.imag(pole) == 0:
                b = np.array([0.0, 1.0, 0.0]) if kind == "highpass" else np.array([0.0, 0.0, -pole.real])
                a = np.array([0.0, 1.0, -pole.real])
            else:
                magnitude2 = float(abs(pole) ** 2)
                b = np.array([1.0, 0.0, 0.0]) if kind == "highpass" else np.array([0.0, 0.0, magnitude2])
                a = np.array([1.0, -2.0 * pole.real, magnitude2])
            blocks.append(_section_state_space(b, a))
    a_total, b_total, c_total, d_total = blocks[0]
    for a2, b2, c2, d2 in blocks[1:]:
        n1, n2 = a_total.shape[0], a2.shape[0]
        a_new = np.block([[a_total, np.zeros((n1, n2))], [b2 @ c_total, a2]])
        b_new = np.vstack([b_total, b2 @ d_total])
        c_new = np.hstack([d2 @ c_total, c2])
        d_new = d2 @ d_total
        a_total, b_total, c_total, d_total = a_new, b_new, c_new, d_new
    return AnalogChain(
        np.concatenate(zeros), np.concatenate(poles), float(gain), StateSpace(a_total, b_total, c_total, d_total)
    )


def _section_state_space(b: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, ...]:
    """Controllable canonical form of ``(b0 s^2 + b1 s + b2) / (a0 s^2 + a1 s + a2)`` (a0 may be 0: first order)."""
    b = np.asarray(b, dtype=float)
    a = np.asarray(a, dtype=float)
    if a[0] == 0.0:  # first-order section stored as [0, b1, b2] / [0, a1, a2]
        if b[0] != 0.0:
            raise ValueError("improper analog section")
        b1, b2 = b[1] / a[1], b[2] / a[1]
        a2 = a[2] / a[1]
        return np.array([[-a2]]), np.array([[1.0]]), np.array([[b2 - b1 * a2]]), np.array([[b1]])
    b = b / a[0]
    a = a / a[0]
    d = b[0]
    return (
        np.array([[-a[1], -a[2]], [1.0, 0.0]]),
        np.array([[1.0], [0.0]]),
        np.array([[b[1] - d * a[1], b[2] - d * a[2]]]),
        np.array([[d]]),
    )


def analog_chain_response(chain: AnalogChain, frequency_hz: np.ndarray) -> np.ndarray:
    """Complex response of the analog chain at the given frequencies (``scipy.signal.freqs_zpk``)."""
    frequency_hz = np.asarray(frequency_hz, dtype=float)
    if chain.state_space is None:
        return np.ones(frequency_hz.shape, dtype=complex)
    _, response = signal.freqs_zpk(chain.zeros, chain.poles, chain.gain, worN=2 * np.pi * frequency_hz)
    return response


def acquisition_state_space(
    vehicle: StateSpace, selection: np.ndarray, gains: np.ndarray, chain: AnalogChain
) -> StateSpace:
    """The vehicle in series with the gain and analog chain of each channel, as one state space.

    Simulating the cascade as one continuous system (rather than sampling
    the axle-box accelerations first and filtering the samples) keeps the
    sampling where the acquisition has it, after the anti-alias filter: the
    axle-box signal's content far above the internal rate is filtered in
    continuous time and does not alias.

    Parameters
    ----------
    vehicle
        State space with p outputs (axle-box accelerations [m/s^2]).
    selection
        (c, p) 0/1 matrix: which vehicle output each channel measures.
    gains
        (c,) sensitivity factor of each channel.
    chain
        The analog filters (the same for every channel).

    Returns
    -------
    StateSpace
        Outputs: the c channels after their analog chains, then the p vehicle
        outputs unfiltered; states: the vehicle's, then c copies of the chain's.
    """
    mix = np.diag(np.asarray(gains, dtype=float)) @ np.asarray(selection, dtype=float)  # (c, p)
    channels = mix.shape[0]
    nv = vehicle.a.shape[0]
    if chain.state_space is None:
        c = np.vstack([mix @ vehicle.c, vehicle.c])
        d = np.vstack([mix @ vehicle.d, vehicle.d])
        return StateSpace(vehicle.a, vehicle.b, c, d)
    single = chain.state_space
    eye = np.eye(channels)
    a_s, b_s, c_s, d_s = (np.kron(eye, m) for m in (single.a, single.b, single.c, single.d))
    ns = a_s.shape[0]
    a = np.block([[vehicle.a, np.zeros((nv, ns))], [b_s @ mix @ vehicle.c, a_s]])
    b = np.vstack([vehicle.b, b_s @ mix @ vehicle.d])
    c = np.vstack([np.hstack([d_s @ mix @ vehicle.c, c_s]), np.hstack([vehicle.c, np.zeros((vehicle.c.shape[0], ns))])])
    d = np.vstack([d_s @ mix @ vehicle.d, vehicle.d])
    return StateSpace(a, b, c, d)


def run_analog_chain(chain: AnalogChain, signals: np.ndarray, step_s: float) -> np.ndarray:
    """Filter each column of ``signals`` (sampled every ``step_s``, linear in between) through the chain.

    The same code path as the simulator's (:func:`acquisition_state_space`
    with a pass-through in place of the vehicle). The chain starts at rest.
    """
    signals = np.asarray(signals, dtype=float)
    columns = signals.shape[1]
    passthrough = StateSpace(np.zeros((0, 0)), np.zeros((0, columns)), np.zeros((columns, 0)), np.eye(columns))
    system = acquisition_state_space(passthrough, np.eye(columns), np.ones(columns), chain)
    discrete = discretise_foh(system, step_s)
    index = np.zeros(signals.shape[0] - 1, dtype=np.intp)
    outputs, _ = simulate_switched([discrete], index, signals, np.zeros(system.a.shape[0]))
    return outputs[:, :columns]


def channel_gains(spec: Accelerometers, rng: np.random.Generator) -> dict[str, float]:
    """Sensitivity factor of each channel: the given ``gains`` or ``1 + N(0, gain_error_rms)``."""
    draws = rng.normal(0.0, 1.0, size=len(spec.channels))  # always drawn, so fixing one gain leaves the others alone
    gains = {}
    for draw, name in zip(draws, spec.channels):
        gains[name] = float(spec.gains[name]) if name in spec.gains else float(1.0 + spec.gain_error_rms * draw)
    return gains


def digitise(samples_m_per_s2: np.ndarray, spec: Accelerometers, rng: np.random.Generator) -> np.ndarray:
    """Add white noise, quantise and clip; returns values in m/s^2 rounded as written (``decimals`` in ``units``)."""
    g = STANDARD_GRAVITY_M_PER_S2
    noisy = samples_m_per_s2 + rng.normal(0.0, spec.noise_rms_g * g, size=samples_m_per_s2.shape)
    full_scale = spec.full_scale_g * g
    if spec.adc_bits is not None:
        step = 2.0 * full_scale / 2.0**spec.adc_bits
        noisy = np.round(noisy / step) * step
    noisy = np.clip(noisy, -full_scale, full_scale)
    scale = 1.0 if spec.units == "m/s^2" else 1.0 / g
    return np.round(noisy * scale, spec.decimals) / scale


def quantisation_step_m_per_s2(spec: Accelerometers) -> float | None:
    """The ADC step [m/s^2], or None without quantisation."""
    if spec.adc_bits is None:
        return None
    return 2.0 * spec.full_scale_g * STANDARD_GRAVITY_M_PER_S2 / 2.0**spec.adc_bits


__all__.append("quantisation_step_m_per_s2")
