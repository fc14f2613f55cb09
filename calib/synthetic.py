"""Synthetic stretches for tests and benchmarks of the calibration.

Two kinds:

:func:`simulate_run`
    A "truth" that is *not* the model being fitted: a random rail profile
    (German low-disturbance spectrum), run over in the time domain by the
    quarter-bogie of eq. (9) (``scipy.signal.lsim``, exact for the
    piecewise-linear input) at a speed that varies along the track, the
    axle-box displacement seen through a causal first-order high-pass (the
    accelerometer's lower cut-off, bilinear transform), a sixth-degree
    polynomial baseline removed over the run (as the paper's baseline
    correction), resampled at mileposts that carry a constant GPS offset,
    plus white noise on the displacement and on the trolley.
:func:`simulate_model_pair`
    Data made by the very forward model being fitted (for recovery tests):
    a random band-limited X1 on one window and ``z = irfft(F(X1))``.

The displacement is taken straight from the simulation (no accelerations
integrated): the chain's integration and baseline correction
(:mod:`trackcal.model.chain`) are stood in for by the polynomial baseline,
so that a calibration test here depends on the calibration alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np

from trackcal.model.parameters import VehicleParameters
from trackcal.model.irregularity import german_density
from trackcal.model.vehicle import quarter_bogie_second_order
from trackcal.calib.variants import get_variant
from trackcal.model.variants import apply_variant

__all__ = [
    "SyntheticRun",
    "german_profile",
    "quarter_bogie_response",
    "first_order_highpass",
    "simulate_run",
    "simulate_model_pair",
]


@dataclass
class SyntheticRun:
    """A simulated run on a uniform milepost grid, per rail.

    Attributes
    ----------
    milepost_m
        Uniform grid [m] (recorded mileposts for the inertial data, true
        mileposts for the trolley: they differ by ``truth['position_offset_m']``).
    speed_m_per_s
        Speed at each grid point [m/s].
    displacement_m
        Baseline-corrected axle-box displacement as measured [m], per rail.
    trolley_z_m
        Trolley profile [m], per rail (true profile plus survey noise).
    profile_m
        True rail profile [m], per rail.
    truth
        What generated it (vehicle per rail, sensor corner, offset, seed).
    """

    milepost_m: np.ndarray
    speed_m_per_s: np.ndarray
    displacement_m: dict[str, np.ndarray]
    trolley_z_m: dict[str, np.ndarray]
    profile_m: dict[str, np.ndarray]
    truth: dict = field(default_factory=dict)


def german_profile(
    length_m: float,
    spacing_m: float,
    rng: np.random.Generator,
    *,
    level: str = "low",
    shortest_m: float = 1.0,
    longest_m: float = 300.0,
) -> np.ndarray:
    """Random profile [m] with the German one-sided spectrum, band-limited to [shortest, longest] m.

    Random phases, amplitudes ``sqrt(2 S(O) dO)`` per bin; ``S`` is
    :func:`trackcal.model.irregularity.german_density` of ``level``.

    Parameters
    ----------
    length_m : float
        Length of the profile [m].
    spacing_m : float
        Grid spacing [m].
    rng : numpy.random.Generator
        Random generator (one uniform phase per rfft bin is drawn).
    level : str
        'low' or 'high' disturbance (the German spectrum's two levels).
    shortest_m, longest_m : float
        Wavelength band of the profile [m].

    Returns
    -------
    numpy.ndarray
        (round(length_m / spacing_m),) heights [m], periodic over the length.
    """
    n = int(round(length_m / spacing_m))
    k = 2 * np.pi * np.fft.rfftfreq(n, d=spacing_m)
    dk = 2 * np.pi / (n * spacing_m)
    psd = german_density(k, level)
    band = (k >= 2 * np.pi / longest_m) & (k <= 2 * np.pi / shortest_m)
    amplitude = np.where(band, np.sqrt(2 * psd * dk), 0.0)
    phase = rng.uniform(0, 2 * np.pi, k.size)
    spectrum = amplitude * np.exp(1j * phase) * n / 2
    return np.fft.irfft(spectrum, n=n)


def quarter_bogie_response(time_s: np.ndarray, rail_z_m: np.ndarray, vehicle: VehicleParameters) -> np.ndarray:
    """Axle-box (lower mass) displacement x1(t) [m] of eq. (9) driven by z(t), from rest.

    ``scipy.signal.lsim`` integrates the state space exactly for an input
    linear between samples.

    Parameters
    ----------
    time_s : numpy.ndarray
        (n,) times [s], increasing (uniform steps for ``lsim``).
    rail_z_m : numpy.ndarray
        (n,) rail height under the wheel at those times [m].
    vehicle : VehicleParameters
        Quarter-bogie; starts at static equilibrium on the first height.

    Returns
    -------
    numpy.ndarray
        (n,) axle-box displacement x1 [m].
    """
    from scipy.signal import StateSpace, lsim

    system = quarter_bogie_second_order(vehicle).state_space()
    x0 = np.array([rail_z_m[0], rail_z_m[0], 0.0, 0.0])  # static equilibrium on the first level
    _, y, _ = lsim(StateSpace(system.a, system.b, system.c, system.d), rail_z_m, time_s, X0=x0)
    return np.asarray(y, dtype=float)


def first_order_highpass(signal: np.ndarray, sample_rate_hz: float, corner_hz: float, order: int = 1) -> np.ndarray:
    """Causal high-pass by the bilinear transform (prewarped corner).

    ``order=1``: ``s / (s + w_c)``; ``order=2``: the Butterworth
    ``s^2 / (s^2 + sqrt(2) w_c s + w_c^2)`` (complex poles: a shape no chain
    of first-order corners reproduces).

    Parameters
    ----------
    signal : numpy.ndarray
        (n,) uniformly sampled signal, any unit; its first value is removed before filtering.
    sample_rate_hz : float
        Sampling rate [Hz].
    corner_hz : float
        Corner frequency [Hz]; 0 or less returns a copy of ``signal``.
    order : int
        1 (first order) or 2 (Butterworth).

    Returns
    -------
    numpy.ndarray
        (n,) filtered signal, unit of ``signal``.
    """
    from scipy.signal import bilinear, lfilter

    if corner_hz <= 0:
        return np.asarray(signal, dtype=float).copy()
    wc = 2 * sample_rate_hz * np.tan(np.pi * corner_hz / sample_rate_hz)
    if order == 1:
        b, a = bilinear([1.0, 0.0], [1.0, wc], fs=sample_rate_hz)
    elif order == 2:
        b, a = bilinear([1.0, 0.0, 0.0], [1.0, np.sqrt(2.0) * wc, wc**2], fs=sample_rate_hz)
    else:
        raise ValueError(f"order must be 1 or 2, got {order}")
    return lfilter(b, a, signal - signal[0])


def simulate_run(
    *,
    length_m: float = 1600.0,
    spacing_m: float = 0.25,
    speed_m_per_s: float | Callable[[np.ndarray], np.ndarray] = 14.0,
    rails: tuple[str, ...] = ("right", "left"),
    vehicle: VehicleParameters,
    vehicles: Mapping[str, VehicleParameters] | None = None,
    sensor_corner_hz: float = 0.5,
    sensor_order: int = 1,
    simulation_rate_hz: float = 200.0,
    position_offset_m: float = 0.0,
    displacement_noise_mm: float = 0.02,
    trolley_noise_mm: float = 0.1,
    baseline_degree: int = 6,
    seed: int = 0,
) -> SyntheticRun:
    """Simulate a run over random rails; see the module docstring.

    Parameters
    ----------
    length_m, spacing_m
        Track length and output grid spacing [m].
    speed_m_per_s
        Constant speed, or a function of milepost [m/s] (positive).
    rails
        Rail names; each gets its own random profile.
    vehicle
        Quarter-bogie of every rail (e.g. the paper's Table 3,
        :func:`trackcal.io.paramfile.table3_vehicle`).
    vehicles
        Quarter-bogie per rail where it differs from ``vehicle``.
    sensor_corner_hz
        Corner of the sensor's high-pass [Hz] (0: none).
    sensor_order
        1 (first-order) or 2 (Butterworth) high-pass.
    simulation_rate_hz
        Time step of the simulation [Hz].
    position_offset_m
        Recorded minus true milepost of the inertial data [m].
    displacement_noise_mm, trolley_noise_mm
        White noise on the measured displacement and on the trolley [mm RMS].
    baseline_degree
        Degree of the polynomial baseline removed over the run (negative: none).
    seed
        Seed of everything random.

    Returns
    -------
    SyntheticRun
        Per rail the measured displacement, trolley and true profiles [m] on the recorded milepost grid, the speed
        [m/s] and what generated them.
    """
    rng = np.random.default_rng(seed)
    fine_spacing = spacing_m / 2
    fine_milepost = np.arange(int(round(length_m / fine_spacing))) * fine_spacing
    if callable(speed_m_per_s):
        fine_speed = np.asarray(speed_m_per_s(fine_milepost), dtype=float)
    else:
        fine_speed = np.full(fine_milepost.shape, float(speed_m_per_s))
    if np.any(fine_speed <= 0):
        raise ValueError("speed must be positive")
    # time at each milepost: t(s) = integral ds / v
    fine_time = np.concatenate([[0.0], np.cumsum(fine_spacing / (0.5 * (fine_speed[1:] + fine_speed[:-1])))])
    time_s = np.arange(0.0, fine_time[-1], 1.0 / simulation_rate_hz)
    position_m = np.interp(time_s, fine_time, fine_milepost)
    milepost = np.arange(int(round(length_m / spacing_m))) * spacing_m
    milepost = milepost[milepost <= position_m[-1] - 2 * spacing_m]
    vehicles = dict(vehicles or {})
    taper = _tukey(fine_milepost.size, 40.0 / length_m)
    out = SyntheticRun(
        milepost_m=milepost,
        speed_m_per_s=np.interp(milepost, fine_milepost, fine_speed),
        displacement_m={},
        trolley_z_m={},
        profile_m={},
        truth={
            "sensor_corner_hz": sensor_corner_hz,
            "sensor_order": sensor_order,
            "position_offset_m": position_offset_m,
            "seed": seed,
            "vehicles": {},
        },
    )
    from scipy.interpolate import CubicSpline

    for rail in rails:
        rail_vehicle = vehicles.get(rail, vehicle)
        profile = german_profile(length_m, fine_spacing, rng) * taper
        spline = CubicSpline(fine_milepost, profile)
        x1 = quarter_bogie_response(time_s, spline(position_m), rail_vehicle)
        measured = first_order_highpass(x1, simulation_rate_hz, sensor_corner_hz, sensor_order)
        if baseline_degree >= 0:
            scaled_time = time_s / time_s[-1]
            coefficients = np.polynomial.polynomial.polyfit(scaled_time, measured, baseline_degree)
            measured = measured - np.polynomial.polynomial.polyval(scaled_time, coefficients)
        # recorded milepost of each sample = true + offset; resample onto the uniform grid
        displacement = CubicSpline(position_m + position_offset_m, measured)(milepost)
        displacement += rng.normal(0.0, displacement_noise_mm * 1e-3, milepost.size)
        truth_profile = spline(milepost)
        out.profile_m[rail] = truth_profile
        out.displacement_m[rail] = displacement
        out.trolley_z_m[rail] = truth_profile + rng.normal(0.0, trolley_noise_mm * 1e-3, milepost.size)
        out.truth["vehicles"][rail] = rail_vehicle
    return out


def simulate_model_pair(
    variant,
    values: Mapping[str, float],
    *,
    samples: int = 626,
    spacing_m: float = 0.25,
    speed_m_per_s: float = 14.0,
    vehicle: VehicleParameters,
    smoothing_width_rad_per_m: float | None = 0.02,
    noise_mm: float = 0.0,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(milepost, X1, trolley) made by the forward model itself on one window.

    X1 is a random profile through a 0.5 Hz-like attenuation (so it looks
    like a measured displacement); the trolley is ``irfft(F(X1))`` on the
    same window, plus optional white noise [mm]. Calibrate it with
    ``detrend=False`` and the stretch equal to the whole window: then the
    fitted model is exactly the generating one.

    Parameters
    ----------
    variant : str or Variant
        The model variant that makes the trolley profile.
    values : mapping of str to float
        Its physical parameter values (``position_offset_m`` [m] optional).
    samples : int
        Window length in samples.
    spacing_m : float
        Grid spacing [m].
    speed_m_per_s : float
        Constant speed [m/s].
    vehicle : VehicleParameters
        Quarter-bogie (k1 and c2 from ``values`` where given).
    smoothing_width_rad_per_m : float or None
        Smoothing width of L and P [rad/m] (paper variant).
    noise_mm : float
        White noise on the trolley [mm RMS].
    seed : int
        Seed of the profile and the noise.

    Returns
    -------
    milepost_m, x1_m, trolley_m : numpy.ndarray
        (samples,) grid [m] from 0, axle-box displacement [m] and trolley profile [m].
    """

    rng = np.random.default_rng(seed)
    x = german_profile(samples * spacing_m, spacing_m, rng, longest_m=200.0)
    k = 2 * np.pi * np.fft.rfftfreq(samples, d=spacing_m)
    spectrum = np.fft.rfft(x)
    omega = speed_m_per_s * np.where(k == 0, 1.0, k)
    highpass = 1j * omega / (1j * omega + 2 * np.pi * 0.5)
    x1 = np.fft.irfft(np.where(k == 0, 0.0, spectrum * highpass), n=samples)
    full = dict(values)
    z_spectrum = apply_variant(
        np.fft.rfft(x1),
        k,
        speed_m_per_s,
        get_variant(variant).name,
        full,
        vehicle,
        smoothing_width_rad_per_m,
        float(full.get("position_offset_m", 0.0)),
    )
    trolley = np.fft.irfft(z_spectrum, n=samples) + rng.normal(0.0, noise_mm * 1e-3, samples)
    return np.arange(samples) * spacing_m, x1, trolley


def _tukey(n: int, fraction: float) -> np.ndarray:
    from scipy.signal.windows import tukey

    return tukey(n, alpha=min(1.0, 2 * fraction))
