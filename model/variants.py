"""Forward operators of the calibratable model variants (pure physics).

Each operator maps the axle-box displacement spectrum X1(k) to the rail
profile spectrum Z(k), written once against :class:`trackcal.model.ops.Ops` so that
the same definition is evaluated in numpy (processing) and symbolically in
CasADi (calibration). ``values`` holds the variant's parameters by name;
their bounds, priors and which are free live in :mod:`trackcal.calib.variants`.

``paper``
    The paper's chain: ``Z = H1(v k) L(k) P(k) X1`` (eqs. 4-6, 11, 12) by
    :func:`trackcal.model.spectral.forward_parts`.
``sensor``
    The inverse of what distorted the signal, in time frequency
    ``omega = v k``: the accelerometer's first-order high-pass (corner
    ``sensor_corner_hz``), optionally a second first-order corner (the
    acquisition's AC coupling, ``second_corner_ratio`` times the first), a
    sensitivity ``gain`` and the quarter-bogie H1:
    ``Z = gain S1^-1 S2^-1 H1 X1`` with ``S^-1 = 1 - i w_c / w`` (numpy's
    convention, d/dt -> +i w), faded out beyond ``longest_wavelength_m`` and
    below ``lowest_frequency_hz`` where the inverse would only amplify noise
    and integration drift.

References
----------
.. [1] Real et al., Journal of Vibroengineering, eqs. (4)-(6), (11), (12).
"""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping

import numpy as np

from trackcal.model.names import unknown_name_message
from trackcal.model.ops import NUMPY, Ops, sigmoid
from trackcal.model.parameters import FILTER_FIELDS, FilterParameters, VehicleParameters
from trackcal.model.spectral import forward_parts
from trackcal.model.vehicle import complex_multiply, h1_parts

__all__ = [
    "SENSOR_LONGEST_WAVELENGTH_M",
    "SENSOR_LOWEST_FREQUENCY_HZ",
    "SENSOR_DEFAULTS",
    "FORWARD_OPERATORS",
    "paper_forward_parts",
    "sensor_forward_parts",
    "sensor_inverse_parts",
    "sensor_space_gain",
    "sensor_time_parts",
    "apply_variant",
    "vehicle_with",
]

#: The sensor variant fades its output out beyond this wavelength [m] (EN 13848's
#: D3 ends at 150 m; L(k) of Table 2 is zero beyond 2 pi / kA = 157 m) ...
SENSOR_LONGEST_WAVELENGTH_M = 150.0
#: ... and below this time frequency [Hz] (a tenth of a 0.5 Hz corner: the sensor
#: passes 10 % there). Both fixed, not fitted; recorded in the parameter file.
SENSOR_LOWEST_FREQUENCY_HZ = 0.05
#: Values a parameter file may leave out (written before these limits existed).
SENSOR_DEFAULTS = {
    "longest_wavelength_m": SENSOR_LONGEST_WAVELENGTH_M,
    "lowest_frequency_hz": SENSOR_LOWEST_FREQUENCY_HZ,
    "second_corner_ratio": 0.0,
}


def vehicle_with(values: Mapping[str, Any], vehicle: VehicleParameters) -> VehicleParameters:
    """``vehicle`` with k1 and c2 taken from ``values`` (calibrated or symbolic).

    Parameters
    ----------
    values : mapping of str to float or CasADi symbol
        Must hold ``k1_N_per_m`` [N/m] and ``c2_N_s_per_m`` [N s/m].
    vehicle : VehicleParameters
        The other quarter-bogie parameters.

    Returns
    -------
    VehicleParameters
        A copy of ``vehicle`` with the two values replaced.
    """
    return vehicle.replace(k1_N_per_m=values["k1_N_per_m"], c2_N_s_per_m=values["c2_N_s_per_m"])


def paper_forward_parts(re, im, k, speed, values, vehicle, width, ops: Ops = NUMPY):
    """The paper variant: ``forward_parts`` with the 11 filter values and k1, c2 from ``values``.

    Parameters
    ----------
    re, im : array_like or CasADi expression
        Real and imaginary parts of X1(k), the axle-box displacement spectrum [m * samples], one per bin.
    k : array_like or CasADi expression
        Wavenumber of each bin [rad/m], nonzero.
    speed : float, array_like or CasADi expression
        v of omega = v k [m/s]: a scalar, or one per bin.
    values : mapping of str to float or CasADi symbol
        The variant's parameters by name, with ``k1_N_per_m`` and ``c2_N_s_per_m``.
    vehicle : VehicleParameters
        Quarter-bogie (its masses; k1 and c2 come from ``values``).
    width : float, CasADi expression or None
        Smoothing width of L and P [rad/m]; ``None`` for the exact model (numpy only).
    ops : Ops
        Array backend.

    Returns
    -------
    (real, imaginary)
        Parts of Z(k), the rail profile spectrum [m * samples].
    """
    filter_parameters = FilterParameters(**{name: values[name] for name in FILTER_FIELDS})
    return forward_parts(re, im, k, speed, filter_parameters, vehicle_with(values, vehicle), width, ops)


def sensor_inverse_parts(omega_rad_per_s: Any, corner_hz: Any, ops: Ops = NUMPY) -> tuple[Any, Any]:
    """Inverse of a first-order high-pass ``i w / (i w + w_c)``: ``1 - i w_c / w``.

    numpy's DFT convention (d/dt -> +i w). ``omega`` must be nonzero (the
    calibration only uses in-band bins; :func:`apply_variant` zeroes DC).

    Parameters
    ----------
    omega_rad_per_s : array_like or CasADi expression
        Angular frequency [rad/s], nonzero.
    corner_hz : float or CasADi expression
        Corner frequency of the high-pass [Hz] (0: no corner, the inverse is 1).
    ops : Ops
        Array backend (not needed by the formula; kept for the common signature).

    Returns
    -------
    (real, imaginary)
        Parts of the dimensionless inverse, shape of ``omega_rad_per_s``.
    """
    return 1.0 + 0.0 * omega_rad_per_s, -(2.0 * math.pi * corner_hz) / omega_rad_per_s


def sensor_forward_parts(re, im, k, speed, values, vehicle, width, ops: Ops = NUMPY):
    """The sensor variant (module docstring); ``(re, im)`` of Z(k).

    Parameters
    ----------
    re, im : array_like or CasADi expression
        Real and imaginary parts of X1(k), the axle-box displacement spectrum [m * samples], one per bin.
    k : array_like or CasADi expression
        Wavenumber of each bin [rad/m], nonzero.
    speed : float, array_like or CasADi expression
        v of omega = v k [m/s]: a scalar, or one per bin.
    values : mapping of str to float or CasADi symbol
        ``sensor_corner_hz`` [Hz], ``second_corner_ratio`` [-], ``gain`` [-], ``longest_wavelength_m`` [m],
        ``lowest_frequency_hz`` [Hz], ``k1_N_per_m`` [N/m] and ``c2_N_s_per_m`` [N s/m].
    vehicle : VehicleParameters
        Quarter-bogie (its masses; k1 and c2 come from ``values``).
    width : float, CasADi expression or None
        Smoothing width of L and P [rad/m]; ``None`` for the exact model (numpy only). Not used by this
        variant; kept for the common signature of :data:`FORWARD_OPERATORS`.
    ops : Ops
        Array backend.

    Returns
    -------
    (real, imaginary)
        Parts of Z(k), the rail profile spectrum [m * samples].
    """
    omega = speed * k
    s1_re, s1_im = sensor_inverse_parts(omega, values["sensor_corner_hz"], ops)
    s2_re, s2_im = sensor_inverse_parts(omega, values["second_corner_ratio"] * values["sensor_corner_hz"], ops)
    s_re, s_im = complex_multiply(s1_re, s1_im, s2_re, s2_im)
    h_re, h_im = h1_parts(omega, vehicle_with(values, vehicle), ops)
    t_re, t_im = complex_multiply(s_re, s_im, h_re, h_im)
    # Where the sensor passes almost nothing (far below its corner) and beyond the
    # longest wavelength of interest, inverting it would amplify noise and the
    # integration drift without bound: fade the output out there (smooth steps,
    # a factor 1.25 wide, far outside the default 3-70 m band at tram speeds).
    k_low = 2.0 * math.pi / values["longest_wavelength_m"]
    omega_low = 2.0 * math.pi * values["lowest_frequency_hz"]
    fade = sigmoid(k - 1.25 * k_low, 0.1 * k_low, ops) * sigmoid(omega - 1.25 * omega_low, 0.1 * omega_low, ops)
    gain = values["gain"] * fade
    return complex_multiply(gain * re, gain * im, t_re, t_im)


def sensor_time_parts(omega, values, vehicle, ops: Ops = NUMPY):
    """What of the sensor variant acts in time:
    ``S1^-1 S2^-1 H1`` times the fade below ``lowest_frequency_hz``; ``(re, im)``.

    With :func:`sensor_space_gain` it factors :func:`sensor_forward_parts`
    exactly: ``forward(X, k, v) = space_gain(k) * time_parts(v k) * X``.
    ``omega`` must be nonzero.

    Parameters
    ----------
    omega : array_like or CasADi expression
        Angular frequency [rad/s], nonzero.
    values : mapping of str to float or CasADi symbol
        ``sensor_corner_hz`` [Hz], ``second_corner_ratio`` [-], ``lowest_frequency_hz`` [Hz], ``k1_N_per_m``
        [N/m] and ``c2_N_s_per_m`` [N s/m].
    vehicle : VehicleParameters
        Quarter-bogie (its masses; k1 and c2 come from ``values``).
    ops : Ops
        Array backend.

    Returns
    -------
    (real, imaginary)
        Parts of the dimensionless time part, shape of ``omega``.
    """
    s1_re, s1_im = sensor_inverse_parts(omega, values["sensor_corner_hz"], ops)
    s2_re, s2_im = sensor_inverse_parts(omega, values["second_corner_ratio"] * values["sensor_corner_hz"], ops)
    s_re, s_im = complex_multiply(s1_re, s1_im, s2_re, s2_im)
    h_re, h_im = h1_parts(omega, vehicle_with(values, vehicle), ops)
    t_re, t_im = complex_multiply(s_re, s_im, h_re, h_im)
    omega_low = 2.0 * math.pi * values["lowest_frequency_hz"]
    fade = sigmoid(omega - 1.25 * omega_low, 0.1 * omega_low, ops)
    return fade * t_re, fade * t_im


def sensor_space_gain(k, values, ops: Ops = NUMPY):
    """What of the sensor variant acts in space:
    the sensitivity ``gain`` and the fade beyond ``longest_wavelength_m`` (real).

    Parameters
    ----------
    k : array_like or CasADi expression
        Wavenumber [rad/m].
    values : mapping of str to float or CasADi symbol
        ``gain`` [-] and ``longest_wavelength_m`` [m] are read.
    ops : Ops
        Array backend.

    Returns
    -------
    array_like or CasADi expression
        The real space gain [-], shape of ``k``.
    """
    k_low = 2.0 * math.pi / values["longest_wavelength_m"]
    return values["gain"] * sigmoid(k - 1.25 * k_low, 0.1 * k_low, ops)


#: Forward operator of each variant, by name.
FORWARD_OPERATORS: dict[str, Callable[..., tuple[Any, Any]]] = {
    "paper": paper_forward_parts,
    "sensor": sensor_forward_parts,
}


def apply_variant(
    spectrum: np.ndarray,
    wavenumber_rad_per_m: np.ndarray,
    speed_m_per_s: float | np.ndarray,
    variant: str,
    values: Mapping[str, float],
    vehicle: VehicleParameters,
    width_rad_per_m: float | None,
    position_offset_m: float = 0.0,
) -> np.ndarray:
    """numpy convenience for processing: the corrected rail spectrum Z(k).

    Parameters
    ----------
    spectrum
        ``numpy.fft.rfft`` of the baseline-corrected displacement [m * samples].
    wavenumber_rad_per_m
        k of each bin [rad/m].
    speed_m_per_s
        Speed of the change of variable omega = v k [m/s].
    variant, values, vehicle, width_rad_per_m
        As calibrated: the variant's values by name (physical); k1 and c2
        from ``values`` where given, else from ``vehicle``.
    position_offset_m
        Recorded minus true milepost of the inertial data [m]: the output is
        advanced by it (``Z e^{+i k d}``).

    Returns
    -------
    numpy.ndarray
        Complex Z(k); the DC bin is set to zero.
    """
    try:
        forward = FORWARD_OPERATORS[variant]
    except KeyError:
        raise ValueError(unknown_name_message(variant, tuple(FORWARD_OPERATORS), "model variant")) from None
    # k1, c2 come from the vehicle unless the values carry them (a parameter file keeps
    # them in its vehicle block); the sensor variant's fixed fade-out limits default
    defaults = SENSOR_DEFAULTS if variant == "sensor" else {}
    values = {
        **defaults,
        "k1_N_per_m": float(vehicle.k1_N_per_m),
        "c2_N_s_per_m": float(vehicle.c2_N_s_per_m),
        **dict(values),
    }
    spectrum = np.asarray(spectrum)
    k = np.asarray(wavenumber_rad_per_m, dtype=float)
    safe_k = np.where(k == 0, 1.0, k)
    re, im = forward(spectrum.real, spectrum.imag, safe_k, speed_m_per_s, values, vehicle, width_rad_per_m, NUMPY)
    z = (re + 1j * im) * np.exp(1j * k * position_offset_m)
    return np.where(k == 0, 0.0, z)
