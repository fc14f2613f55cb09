"""Wavenumber-domain correction: gain L(k) (eq. 4), phase P(k) (eq. 5), and
the forward operator Z = H1(v k) L(k) P(k) X1 (eqs. 6, 11).

Each function is written once against :class:`trackcal.model.ops.Ops`, so the same
definition serves numpy (processing) and CasADi (calibration). Complex
spectra are ``(real, imaginary)`` pairs; :func:`correct_spectrum` is the
numpy convenience over complex arrays.

Conventions
-----------
Spectra are in numpy's DFT convention (``numpy.fft.rfft``: e^{-i...}
forward). The paper's eq. (2) uses e^{+i...}, so for a real signal
``X_paper = conj(X_numpy)``. Table 2's ``a`` and ``b`` (paper's convention)
impose the phase ``a k + b`` for ``k > k_phi0`` and ``a k - b`` for
``k < -k_phi0``; in numpy's convention the imposed phase is the negative:
``-(a k + b)`` for ``k > k_phi0`` and ``-(a k - b)`` for ``k < -k_phi0``.
Hermitian symmetry ``X(-k) = conj X(k)`` is kept, so the output is real.

Smoothing
---------
With ``width_rad_per_m`` > 0, steps become logistic sigmoids and ramps
softplus functions of that width in k [rad/m]; both converge to the exact
paper model as the width goes to zero (``tests/unit/test_spectral.py``).
With ``width_rad_per_m=None`` the exact piecewise model is used (numpy only).

References
----------
.. [1] Real et al., Journal of Vibroengineering, eqs. (2)-(6), (11), Table 2.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from trackcal.model.ops import NUMPY, Ops, sigmoid, softplus
from trackcal.model.parameters import FilterParameters, VehicleParameters
from trackcal.model.vehicle import complex_multiply, h1_parts

__all__ = [
    "rfft_wavenumbers",
    "gain",
    "gain_exact",
    "imposed_phase_numpy",
    "phase_weight",
    "phase_corrected_parts",
    "forward_parts",
    "correct_spectrum",
]


def rfft_wavenumbers(sample_count: int, spacing_m: float) -> np.ndarray:
    """Wavenumbers [rad/m] of ``numpy.fft.rfft`` on a uniform grid of spacing [m].

    Parameters
    ----------
    sample_count : int
        Number of samples of the transformed signal (at least 2).
    spacing_m : float
        Grid spacing [m] (> 0).

    Returns
    -------
    numpy.ndarray
        k = 2 pi f of each rfft bin [rad/m], shape (sample_count // 2 + 1,), from 0 up.
    """
    if sample_count < 2 or not spacing_m > 0:
        raise ValueError(f"need at least 2 samples and a positive spacing, got {sample_count}, {spacing_m}")
    return 2.0 * np.pi * np.fft.rfftfreq(sample_count, d=spacing_m)


def gain_exact(wavenumber_rad_per_m: np.ndarray, p: FilterParameters) -> np.ndarray:
    """L(k) of eq. (4) exactly as printed, on ``|k|``.

    Parameters
    ----------
    wavenumber_rad_per_m : array_like
        k [rad/m], any shape, any sign.
    p : FilterParameters
        Filter parameters (numbers).

    Returns
    -------
    numpy.ndarray
        The gain [-], shape of ``wavenumber_rad_per_m``: 0 below k_a, L1, ramp, L2, ramp, L3 beyond k_e.
    """
    k = np.abs(np.asarray(wavenumber_rad_per_m, dtype=float))
    kA, kB, kC, kD, kE = (
        float(v) for v in (p.k_a_rad_per_m, p.k_b_rad_per_m, p.k_c_rad_per_m, p.k_d_rad_per_m, p.k_e_rad_per_m)
    )
    L1, L2, L3 = float(p.gain_1), float(p.gain_2), float(p.gain_3)
    conditions = [k < kA, k < kB, k < kC, k < kD, k < kE]
    choices = [
        np.zeros_like(k),
        np.full_like(k, L1),
        (L2 - L1) / (kC - kB) * (k - kB) + L1,
        np.full_like(k, L2),
        (L3 - L2) / (kE - kD) * (k - kD) + L2,
    ]
    return np.select(conditions, choices, default=L3)


def gain(wavenumber_rad_per_m: Any, p: FilterParameters, width_rad_per_m: Any = None, ops: Ops = NUMPY) -> Any:
    """L(k) (eq. 4), smoothed when ``width_rad_per_m`` is given.

    L is written as a step plus four ramps,
    ``L1 H(|k|-kA) + s1 [R(|k|-kB) - R(|k|-kC)] + s2 [R(|k|-kD) - R(|k|-kE)]``
    with ``s1 = (L2-L1)/(kC-kB)`` and ``s2 = (L3-L2)/(kE-kD)``; the smoothed
    model replaces H by a sigmoid and R by a softplus of the given width.

    Parameters
    ----------
    wavenumber_rad_per_m
        k [rad/m], any sign.
    p
        Filter parameters (floats or CasADi symbols).
    width_rad_per_m
        Smoothing width [rad/m]; ``None`` for the exact model (numpy only).
    ops
        Array backend.

    Returns
    -------
    array_like or CasADi expression
        The gain L(k) [-], shape of ``wavenumber_rad_per_m``.
    """
    if width_rad_per_m is None:
        return gain_exact(wavenumber_rad_per_m, p)
    k = ops.fabs(wavenumber_rad_per_m)
    w = width_rad_per_m
    slope_1 = (p.gain_2 - p.gain_1) / (p.k_c_rad_per_m - p.k_b_rad_per_m)
    slope_2 = (p.gain_3 - p.gain_2) / (p.k_e_rad_per_m - p.k_d_rad_per_m)
    return (
        p.gain_1 * sigmoid(k - p.k_a_rad_per_m, w, ops)
        + slope_1 * (softplus(k - p.k_b_rad_per_m, w, ops) - softplus(k - p.k_c_rad_per_m, w, ops))
        + slope_2 * (softplus(k - p.k_d_rad_per_m, w, ops) - softplus(k - p.k_e_rad_per_m, w, ops))
    )


def imposed_phase_numpy(wavenumber_rad_per_m: Any, p: FilterParameters, ops: Ops = NUMPY) -> Any:
    """Phase imposed beyond k_phi0, in numpy's convention [rad].

    ``-(a k + b sign(k))``: the negative of the paper's ``a k +- b``.

    Parameters
    ----------
    wavenumber_rad_per_m : array_like or CasADi expression
        k [rad/m], any sign.
    p : FilterParameters
        Filter parameters; ``phase_slope_m`` (a) and ``phase_offset_rad`` (b) are read.
    ops : Ops
        Array backend.

    Returns
    -------
    array_like or CasADi expression
        The imposed phase [rad], shape of ``wavenumber_rad_per_m`` (0 offset at k = 0).
    """
    k = wavenumber_rad_per_m
    if ops is NUMPY:
        sign = np.sign(k)
    else:
        sign = ops.if_else(k > 0, 1.0, ops.if_else(k < 0, -1.0, 0.0))
    return -(p.phase_slope_m * k + p.phase_offset_rad * sign)


def phase_weight(wavenumber_rad_per_m: Any, p: FilterParameters, width_rad_per_m: Any = None, ops: Ops = NUMPY) -> Any:
    """Share of the imposed phase: 0 inside ``|k| <= k_phi0``, 1 outside (smoothed).

    Parameters
    ----------
    wavenumber_rad_per_m : array_like or CasADi expression
        k [rad/m], any sign.
    p : FilterParameters
        Filter parameters; ``phase_cutoff_rad_per_m`` (k_phi0) is read.
    width_rad_per_m : float or CasADi expression, optional
        Smoothing width [rad/m]; ``None`` for the exact step (numpy only).
    ops : Ops
        Array backend.

    Returns
    -------
    array_like or CasADi expression
        Weight in [0, 1] [-], shape of ``wavenumber_rad_per_m``.
    """
    distance = ops.fabs(wavenumber_rad_per_m) - p.phase_cutoff_rad_per_m
    if width_rad_per_m is None:
        return (np.asarray(distance) > 0).astype(float)
    return sigmoid(distance, width_rad_per_m, ops)


def phase_corrected_parts(
    spectrum_re: Any,
    spectrum_im: Any,
    wavenumber_rad_per_m: Any,
    p: FilterParameters,
    width_rad_per_m: Any = None,
    ops: Ops = NUMPY,
) -> tuple[Any, Any]:
    """P(k) applied to a spectrum (eq. 5), numpy convention.

    Beyond ``k_phi0`` the measured phase is discarded and ``|X| e^{i phi*}``
    kept; inside it X is unchanged. Smoothed, the two are blended by
    :func:`phase_weight`.

    Parameters
    ----------
    spectrum_re, spectrum_im : array_like or CasADi expression
        Real and imaginary parts of the spectrum X(k), any unit, one value per bin.
    wavenumber_rad_per_m : array_like or CasADi expression
        k of each bin [rad/m].
    p : FilterParameters
        Filter and phase parameters.
    width_rad_per_m : float or CasADi expression, optional
        Smoothing width [rad/m]; ``None`` for the exact model (numpy only).
    ops : Ops
        Array backend.

    Returns
    -------
    (real, imaginary)
        Parts of P(k) X(k), same unit and shape as the spectrum; the magnitude is unchanged.
    """
    weight = phase_weight(wavenumber_rad_per_m, p, width_rad_per_m, ops)
    magnitude = ops.sqrt(spectrum_re * spectrum_re + spectrum_im * spectrum_im)
    phase = imposed_phase_numpy(wavenumber_rad_per_m, p, ops)
    imposed_re = magnitude * ops.cos(phase)
    imposed_im = magnitude * ops.sin(phase)
    return (
        (1.0 - weight) * spectrum_re + weight * imposed_re,
        (1.0 - weight) * spectrum_im + weight * imposed_im,
    )


def forward_parts(
    spectrum_re: Any,
    spectrum_im: Any,
    wavenumber_rad_per_m: Any,
    speed_m_per_s: Any,
    p: FilterParameters,
    vehicle: VehicleParameters | None,
    width_rad_per_m: Any = None,
    ops: Ops = NUMPY,
) -> tuple[Any, Any]:
    """The forward operator ``Z = H1(omega) L(k) P(k) X1`` with ``omega = v k``.

    Parameters
    ----------
    spectrum_re, spectrum_im
        X1(k): baseline-corrected axle-box displacement spectrum [m * samples].
    wavenumber_rad_per_m
        k of each bin [rad/m].
    speed_m_per_s
        v of the change of variable omega = v k [m/s]: a scalar, or per bin.
    p
        Filter and phase parameters.
    vehicle
        Quarter-bogie; ``None`` skips the H1 inversion (H1 = 1).
    width_rad_per_m
        Smoothing width of L and P [rad/m]; ``None`` for the exact model.
    ops
        Array backend.

    Returns
    -------
    (real, imaginary)
        Z(k), the rail profile spectrum.
    """
    re, im = phase_corrected_parts(spectrum_re, spectrum_im, wavenumber_rad_per_m, p, width_rad_per_m, ops)
    g = gain(wavenumber_rad_per_m, p, width_rad_per_m, ops)
    re, im = g * re, g * im
    if vehicle is not None:
        h_re, h_im = h1_parts(speed_m_per_s * wavenumber_rad_per_m, vehicle, ops)
        re, im = complex_multiply(re, im, h_re, h_im)
    return re, im


def correct_spectrum(
    spectrum: np.ndarray,
    wavenumber_rad_per_m: np.ndarray,
    speed_m_per_s: float | np.ndarray,
    p: FilterParameters,
    vehicle: VehicleParameters | None,
    width_rad_per_m: float | None = None,
) -> np.ndarray:
    """numpy convenience of :func:`forward_parts` on a complex spectrum.

    Parameters
    ----------
    spectrum : numpy.ndarray of complex
        X1(k): baseline-corrected axle-box displacement spectrum [m * samples], one value per bin.
    wavenumber_rad_per_m : numpy.ndarray
        k of each bin [rad/m], same shape as ``spectrum``.
    speed_m_per_s : float or numpy.ndarray
        v of omega = v k [m/s]: a scalar, or one per bin.
    p : FilterParameters
        Filter and phase parameters (numbers).
    vehicle : VehicleParameters or None
        Quarter-bogie; ``None`` skips the H1 inversion.
    width_rad_per_m : float, optional
        Smoothing width of L and P [rad/m]; ``None`` for the exact model.

    Returns
    -------
    numpy.ndarray of complex
        Z(k), the rail profile spectrum [m * samples], shape of ``spectrum``.
    """
    spectrum = np.asarray(spectrum)
    re, im = forward_parts(
        spectrum.real,
        spectrum.imag,
        np.asarray(wavenumber_rad_per_m, dtype=float),
        speed_m_per_s,
        p,
        vehicle,
        width_rad_per_m,
    )
    return re + 1j * im
