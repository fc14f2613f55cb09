"""Vertical track irregularity: named spectra, a random-phase generator, discrete defects.

Spectrum convention
-------------------
Every density here is **one-sided in angular wavenumber**: ``S(Omega)`` in
m^2/(rad/m) for ``Omega`` in rad/m, ``Omega = 2 pi / lambda``, defined for
``Omega > 0`` only, so that the variance of the profile is

    sigma^2 = integral_0^inf S(Omega) dOmega            [m^2].

The density in cycles per metre (``n = Omega / 2 pi``, what
``scipy.signal.welch`` returns for a profile sampled in metres) is
``S_n(n) = 2 pi S(2 pi n)`` in m^2/(cycle/m). This is the convention in
which the German and FRA formulas are usually quoted for vehicle-track
simulation (e.g. Zhai, *Vehicle-Track Coupled Dynamics*, 2020, ch. 4).
A check of the convention by the variance integral
(:func:`band_standard_deviation`): the German low-disturbance spectrum has
a standard deviation of 0.98 mm over 3-25 m (EN 13848 D1) and 3.3 mm over
1-200 m; the high-disturbance one 1.6 mm and 5.3 mm; FRA class 6 1.4 mm
and 5.0 mm, class 4 5.7 mm and 20 mm. Those D1 figures sit where
EN 13848-6 puts good to fair track (0.75-2.5 mm), which is what the
German spectra are meant to describe; read as two-sided (integral over
-inf..inf) they would be sqrt(2) larger.

German spectra (low / high disturbance)::

    S(O) = A Oc^2 / ((O^2 + Or^2) (O^2 + Oc^2))
    Oc = 0.8246 rad/m, Or = 0.0206 rad/m,
    A = 4.032e-7 m rad (low), 1.080e-6 m rad (high).

FRA classes 1-6 (class 6 is the best track)::

    S(O) = 0.25 Av Oc^2 / (O^2 (O^2 + Oc^2)),  Oc = 0.8245 rad/m,
    Av = 1.2107, 1.0181, 0.6816, 0.5376, 0.2095, 0.0339 (x 1e-4 m^2 rad/m).

Generator
---------
:func:`random_phase_profile` sums cosines at the DFT wavenumbers of a grid
(one inverse real FFT): amplitude ``sqrt(2 S(Omega_j) dOmega)``, phase
uniform in [0, 2 pi), only inside the requested wavelength band. The
periodogram of the padded record is then the target exactly; the profile
is Gaussian by the central limit theorem. The FFT length is padded by the
longest wavelength so that the two ends of the profile are not correlated
by the periodicity of the DFT.

Two rails (:func:`two_rail_profiles`): ``z_rail = sqrt(rho) c + sqrt(1 - rho) e_rail``
with a common component ``c`` and independent ``e_left``, ``e_right``, all
three of density S. Each rail then has density S and the cross-spectral
density of the rails is ``rho S``: ``rho`` is the coherence (cross-spectrum
over auto-spectrum, the correlation coefficient of the two rails), and the
magnitude-squared coherence is ``rho^2``.

References
----------
.. [1] W. Zhai, Vehicle-Track Coupled Dynamics, Springer 2020, sec. 4.3
   (German and American track spectra).
.. [2] FRA, Track Geometry Specification (the six classes), as fitted by
   Hamid & Yang (1981); see also Claus & Schiehlen (1998) for the German
   spectra.
"""

from __future__ import annotations

from collections.abc import Callable
import numpy as np
from scipy import integrate

from trackcal.model.names import did_you_mean

__all__ = [
    "GERMAN_CUTOFF_RAD_PER_M",
    "GERMAN_ROLLOFF_RAD_PER_M",
    "GERMAN_A_M_RAD",
    "FRA_CUTOFF_RAD_PER_M",
    "FRA_AV_M2_RAD_PER_M",
    "SPECTRUM_NAMES",
    "german_density",
    "fra_density",
    "power_law_density",
    "spectral_density",
    "density_function",
    "band_variance",
    "band_standard_deviation",
    "random_phase_profile",
    "two_rail_profiles",
    "cosine_dip",
    "dipped_joint",
    "step_with_runout",
]

GERMAN_CUTOFF_RAD_PER_M = 0.8246
GERMAN_ROLLOFF_RAD_PER_M = 0.0206
#: A of the German spectra [m rad].
GERMAN_A_M_RAD = {"low": 4.032e-7, "high": 1.080e-6}
FRA_CUTOFF_RAD_PER_M = 0.8245
#: Av of the FRA classes [m^2 rad/m] (1e-4 m^2 = 1 cm^2).
FRA_AV_M2_RAD_PER_M = {1: 1.2107e-4, 2: 1.0181e-4, 3: 0.6816e-4, 4: 0.5376e-4, 5: 0.2095e-4, 6: 0.0339e-4}

#: Names accepted by :func:`spectral_density`.
SPECTRUM_NAMES = ("german_low", "german_high") + tuple(f"fra_{c}" for c in range(1, 7))

Density = Callable[[np.ndarray], np.ndarray]


def german_density(omega_rad_per_m: np.ndarray, level: str = "low") -> np.ndarray:
    """German low/high-disturbance vertical-level density, one-sided [m^2/(rad/m)].

    Parameters
    ----------
    omega_rad_per_m
        Angular wavenumber Omega > 0 [rad/m].
    level
        'low' (A = 4.032e-7 m rad) or 'high' (A = 1.080e-6 m rad).

    Returns
    -------
    numpy.ndarray
        S(Omega) [m^2/(rad/m)], shape of ``omega_rad_per_m``.
    """
    if level not in GERMAN_A_M_RAD:
        raise ValueError(f"German spectrum level must be 'low' or 'high', got {level!r}")
    o = np.asarray(omega_rad_per_m, dtype=float)
    a, oc, or_ = GERMAN_A_M_RAD[level], GERMAN_CUTOFF_RAD_PER_M, GERMAN_ROLLOFF_RAD_PER_M
    return a * oc**2 / ((o**2 + or_**2) * (o**2 + oc**2))


def fra_density(omega_rad_per_m: np.ndarray, track_class: int) -> np.ndarray:
    """FRA class 1-6 vertical-profile density, one-sided [m^2/(rad/m)].

    ``S = 0.25 Av Oc^2 / (O^2 (O^2 + Oc^2))``; it diverges as O -> 0, so it
    is only meaningful over a finite band.

    Parameters
    ----------
    omega_rad_per_m : array_like
        Angular wavenumber Omega > 0 [rad/m].
    track_class : int
        FRA track class, 1 (worst) to 6 (best).

    Returns
    -------
    numpy.ndarray
        S(Omega) [m^2/(rad/m)], shape of ``omega_rad_per_m``.
    """
    if track_class not in FRA_AV_M2_RAD_PER_M:
        raise ValueError(f"FRA track class must be 1-6, got {track_class!r}")
    o = np.asarray(omega_rad_per_m, dtype=float)
    av, oc = FRA_AV_M2_RAD_PER_M[track_class], FRA_CUTOFF_RAD_PER_M
    return 0.25 * av * oc**2 / (o**2 * (o**2 + oc**2))


def power_law_density(
    omega_rad_per_m: np.ndarray, rms_m: float, shortest_m: float, longest_m: float, exponent: float = -3.0
) -> np.ndarray:
    """A power law ``S ~ Omega^exponent`` normalised to ``rms_m`` over a wavelength band.

    Used for short-wave rail roughness (a few hundredths of a millimetre
    between ~0.1 and ~1 m). Zero outside the band.

    Parameters
    ----------
    omega_rad_per_m : array_like
        Angular wavenumber [rad/m].
    rms_m : float
        Standard deviation of the profile over the band [m] (>= 0).
    shortest_m, longest_m : float
        Wavelength band [m], ``0 < shortest_m < longest_m``.
    exponent : float
        Power of Omega [-].

    Returns
    -------
    numpy.ndarray
        S(Omega) [m^2/(rad/m)], shape of ``omega_rad_per_m``; its integral over the band is ``rms_m**2``.
    """
    if not 0 < shortest_m < longest_m:
        raise ValueError(f"need 0 < shortest_m < longest_m, got {shortest_m}, {longest_m}")
    if rms_m < 0:
        raise ValueError(f"rms_m must be >= 0, got {rms_m}")
    o = np.asarray(omega_rad_per_m, dtype=float)
    low, high = 2 * np.pi / longest_m, 2 * np.pi / shortest_m
    p = exponent + 1.0
    integral = np.log(high / low) if abs(p) < 1e-12 else (high**p - low**p) / p
    inside = (o >= low) & (o <= high)
    safe = np.where(inside, o, 1.0)
    return np.where(inside, rms_m**2 * safe**exponent / integral, 0.0)


def spectral_density(name: str, omega_rad_per_m: np.ndarray) -> np.ndarray:
    """Density of a named spectrum (:data:`SPECTRUM_NAMES`), one-sided [m^2/(rad/m)].

    Parameters
    ----------
    name : str
        One of :data:`SPECTRUM_NAMES` (``german_low``, ``german_high``, ``fra_1`` .. ``fra_6``).
    omega_rad_per_m : array_like
        Angular wavenumber Omega > 0 [rad/m].

    Returns
    -------
    numpy.ndarray
        S(Omega) [m^2/(rad/m)], shape of ``omega_rad_per_m``.
    """
    return density_function(name)(omega_rad_per_m)


def density_function(name: str) -> Density:
    """The density ``S(Omega)`` of a named spectrum as a function.

    Parameters
    ----------
    name : str
        One of :data:`SPECTRUM_NAMES`; another name raises ``ValueError`` suggesting the closest.

    Returns
    -------
    callable
        ``S(omega_rad_per_m)`` -> density [m^2/(rad/m)].
    """
    if name == "german_low":
        return lambda o: german_density(o, "low")
    if name == "german_high":
        return lambda o: german_density(o, "high")
    if name.startswith("fra_") and name[4:].isdigit() and int(name[4:]) in FRA_AV_M2_RAD_PER_M:
        track_class = int(name[4:])
        return lambda o: fra_density(o, track_class)
    raise ValueError(
        f"unknown spectrum {name!r}{did_you_mean(name, SPECTRUM_NAMES)} (known: {', '.join(SPECTRUM_NAMES)})"
    )


def band_variance(density: str | Density, shortest_m: float, longest_m: float) -> float:
    """Variance [m^2] of a profile of the given density between two wavelengths (adaptive quadrature).

    Parameters
    ----------
    density : str or callable
        Name of a spectrum (:data:`SPECTRUM_NAMES`) or a function ``S(Omega)`` [m^2/(rad/m)].
    shortest_m, longest_m : float
        Wavelength band [m].

    Returns
    -------
    float
        ``integral S(Omega) dOmega`` over ``2 pi / longest_m .. 2 pi / shortest_m`` [m^2].
    """
    function = density_function(density) if isinstance(density, str) else density
    low, high = 2 * np.pi / longest_m, 2 * np.pi / shortest_m
    # integrate in log(Omega): the densities span decades
    value, _ = integrate.quad(
        lambda u: float(function(np.array(np.exp(u)))) * np.exp(u), np.log(low), np.log(high), limit=200
    )
    return float(value)


def band_standard_deviation(density: str | Density, shortest_m: float, longest_m: float) -> float:
    """Standard deviation [m] of a profile of the given density between two wavelengths.

    Parameters
    ----------
    density : str or callable
        Name of a spectrum (:data:`SPECTRUM_NAMES`) or a function ``S(Omega)`` [m^2/(rad/m)].
    shortest_m, longest_m : float
        Wavelength band [m].

    Returns
    -------
    float
        Square root of :func:`band_variance` [m].
    """
    return float(np.sqrt(band_variance(density, shortest_m, longest_m)))


def random_phase_profile(
    density: str | Density,
    point_count: int,
    step_m: float,
    shortest_m: float,
    longest_m: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """A random profile [m] of a given one-sided density on a uniform grid.

    Parameters
    ----------
    density
        Name of a spectrum or a function ``S(Omega)`` [m^2/(rad/m)].
    point_count
        Number of grid points.
    step_m
        Grid spacing [m]; the shortest wavelength must be at least two steps.
    shortest_m, longest_m
        Wavelength band [m]; the density is zero outside it.
    rng
        Random generator (consumes ``n_fft // 2 + 1`` uniform numbers).

    Returns
    -------
    numpy.ndarray
        ``point_count`` heights [m], zero mean in expectation.
    """
    if point_count < 2 or not step_m > 0:
        raise ValueError(f"need at least 2 points and a positive step, got {point_count}, {step_m}")
    if not 2 * step_m <= shortest_m < longest_m:
        raise ValueError(
            f"need 2 step_m <= shortest_m < longest_m, got step {step_m} m, band {shortest_m}-{longest_m} m"
        )
    function = density_function(density) if isinstance(density, str) else density
    n_fft = int(point_count + np.ceil(longest_m / step_m))
    n_fft += n_fft % 2  # even: the Nyquist bin is real and outside any band we allow
    omega = 2 * np.pi * np.fft.rfftfreq(n_fft, d=step_m)
    d_omega = 2 * np.pi / (n_fft * step_m)
    inside = (omega >= 2 * np.pi / longest_m) & (omega <= 2 * np.pi / shortest_m)
    inside[0] = False
    amplitude = np.zeros_like(omega)
    amplitude[inside] = np.sqrt(2.0 * function(omega[inside]) * d_omega)
    phase = rng.uniform(0.0, 2 * np.pi, size=omega.size)
    # irfft: x[n] = (1/N) sum X_k e^{+i...}; one bin 0<k<N/2 gives (2/N)|X_k| cos(...)
    spectrum = 0.5 * n_fft * amplitude * np.exp(1j * phase)
    return np.fft.irfft(spectrum, n=n_fft)[:point_count]


def two_rail_profiles(
    density: str | Density,
    point_count: int,
    step_m: float,
    shortest_m: float,
    longest_m: float,
    coherence: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Left and right rail profiles [m], each of the given density, with coherence ``rho``.

    ``z = sqrt(rho) common + sqrt(1 - rho) independent``; see the module
    docstring. ``coherence`` in [0, 1].

    Parameters
    ----------
    density : str or callable
        Name of a spectrum or a function ``S(Omega)`` [m^2/(rad/m)].
    point_count : int
        Number of grid points.
    step_m : float
        Grid spacing [m].
    shortest_m, longest_m : float
        Wavelength band [m].
    coherence : float
        rho in [0, 1]: the cross-spectral density of the rails over their auto-spectral density [-].
    rng : numpy.random.Generator
        Random generator; three profiles are drawn from it (common, left, right, in that order).

    Returns
    -------
    left, right : numpy.ndarray
        (point_count,) heights [m] of each rail.
    """
    if not 0.0 <= coherence <= 1.0:
        raise ValueError(f"coherence must lie in [0, 1], got {coherence}")
    common = random_phase_profile(density, point_count, step_m, shortest_m, longest_m, rng)
    left = random_phase_profile(density, point_count, step_m, shortest_m, longest_m, rng)
    right = random_phase_profile(density, point_count, step_m, shortest_m, longest_m, rng)
    a, b = np.sqrt(coherence), np.sqrt(1.0 - coherence)
    return a * common + b * left, a * common + b * right


# ---------------------------------------------------------------------------
# Discrete defects: shapes z(s) [m], positive up, zero outside their extent
# ---------------------------------------------------------------------------


def cosine_dip(milepost_m: np.ndarray, centre_m: float, length_m: float, depth_m: float) -> np.ndarray:
    """A raised-cosine dip: ``-depth (1 - cos(2 pi (s - start) / L)) / 2`` over ``[centre - L/2, centre + L/2]``.

    A negative depth makes a hump.

    Parameters
    ----------
    milepost_m : array_like
        Positions along the track [m], any shape.
    centre_m : float
        Centre of the dip [m].
    length_m : float
        Its total length L [m] (> 0).
    depth_m : float
        Its depth [m], positive down.

    Returns
    -------
    numpy.ndarray
        Height [m], positive up, shape of ``milepost_m``; 0 outside the defect.
    """
    _positive("length_m", length_m)
    s = np.asarray(milepost_m, dtype=float)
    u = (s - (centre_m - 0.5 * length_m)) / length_m
    inside = (u >= 0) & (u <= 1)
    return np.where(inside, -0.5 * depth_m * (1.0 - np.cos(2 * np.pi * u)), 0.0)


def dipped_joint(milepost_m: np.ndarray, centre_m: float, length_m: float, depth_m: float) -> np.ndarray:
    """A dipped rail joint: a symmetric V of total length L and depth d, vertex at the joint.

    ``-d (1 - 2 |s - centre| / L)`` for ``|s - centre| < L / 2``: the two
    rail ends sag towards the joint with a slope discontinuity there.

    Parameters
    ----------
    milepost_m : array_like
        Positions along the track [m], any shape.
    centre_m : float
        Position of the joint [m].
    length_m : float
        Total length L of the V [m] (> 0).
    depth_m : float
        Depth d at the joint [m], positive down.

    Returns
    -------
    numpy.ndarray
        Height [m], positive up, shape of ``milepost_m``; 0 outside the defect.
    """
    _positive("length_m", length_m)
    s = np.asarray(milepost_m, dtype=float)
    r = np.abs(s - centre_m) / (0.5 * length_m)
    return np.where(r < 1, -depth_m * (1.0 - r), 0.0)


def step_with_runout(
    milepost_m: np.ndarray, start_m: float, ramp_m: float, runout_m: float, depth_m: float
) -> np.ndarray:
    """A step down of ``depth`` over a short raised-cosine ramp, then a linear return to level.

    ``z`` falls from 0 to ``-depth`` between ``start`` and ``start + ramp``
    (half a cosine, so the slope is continuous), then rises linearly back to
    0 over ``runout``. A level change that never returned would be a design
    change, not a defect.

    Parameters
    ----------
    milepost_m : array_like
        Positions along the track [m], any shape.
    start_m : float
        Where the ramp starts [m].
    ramp_m : float
        Length of the raised-cosine ramp down [m] (> 0).
    runout_m : float
        Length of the linear return to level [m] (> 0).
    depth_m : float
        Depth of the step [m], positive down.

    Returns
    -------
    numpy.ndarray
        Height [m], positive up, shape of ``milepost_m``; 0 outside the defect.
    """
    _positive("ramp_m", ramp_m)
    _positive("runout_m", runout_m)
    s = np.asarray(milepost_m, dtype=float)
    u = (s - start_m) / ramp_m
    w = (s - start_m - ramp_m) / runout_m
    ramp = 0.5 * (1.0 - np.cos(np.pi * np.clip(u, 0.0, 1.0)))
    runout = 1.0 - np.clip(w, 0.0, 1.0)
    shape = np.where(u < 1.0, ramp, runout)
    return np.where((u > 0) & (w < 1), -depth_m * shape, 0.0)


def _positive(name: str, value: float) -> None:
    if not value > 0:
        raise ValueError(f"{name} must be positive, got {value}")
