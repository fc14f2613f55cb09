"""The 2-DOF quarter-bogie (paper eqs. 9-12) and track stiffness helpers.

Sign convention
---------------
numpy's DFT has e^{-i omega t} in the forward transform, so a signal
``x(t) = X e^{+i omega t}`` turns d/dt into ``+i omega``. Substituting into
eq. (9) and solving for the rail profile Z gives, in numpy's convention,

    H1(omega) = Z / X1
              = [m1 m2 w^4 - i w^3 c2 (m1 + m2) - w^2 (m1 k2 + m2 (k1 + k2))
                 + i w c2 k1 + k1 k2] / [k1 (k2 - m2 w^2 + i w c2)]

which is the complex conjugate of the paper's eq. (12) (whose forward DFT,
eq. 2, has e^{+i...}; eq. 12 is printed with numerator and denominator both
negated, which cancels). The test
``tests/unit/test_vehicle_time_domain.py`` proves this against a time-domain
integration of eq. (9).

References
----------
.. [1] Real et al., Journal of Vibroengineering, eqs. (7)-(12), Table 3.
.. [2] S. L. Grassie et al., "The dynamic response of railway track to high
   frequency vertical excitation", J. Mech. Eng. Sci. 24 (1982): Hertz
   contact stiffness.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from trackcal.model.lti import SecondOrderSystem
from trackcal.model.ops import NUMPY, Ops
from trackcal.model.parameters import VehicleParameters

__all__ = [
    "h1_parts",
    "h1",
    "quarter_bogie_matrices",
    "quarter_bogie_second_order",
    "hertz_stiffness_grassie",
    "series_stiffness",
    "natural_frequencies_hz",
]


def h1_parts(omega_rad_per_s: Any, vehicle: VehicleParameters, ops: Ops = NUMPY) -> tuple[Any, Any]:
    """Real and imaginary parts of H1 = Z / X1 (numpy convention).

    Parameters
    ----------
    omega_rad_per_s
        Angular frequency [rad/s], any sign (H1(-w) = conj H1(w)).
    vehicle
        Quarter-bogie parameters; fields may be CasADi symbols.
    ops
        Array backend.

    Returns
    -------
    (real, imaginary)
        Parts of the dimensionless transfer function.
    """
    w = omega_rad_per_s
    m1, m2 = vehicle.m1_kg, vehicle.m2_kg
    k1, k2, c2 = vehicle.k1_N_per_m, vehicle.k2_N_per_m, vehicle.c2_N_s_per_m
    w2 = w * w
    numerator_re = m1 * m2 * w2 * w2 - w2 * (m1 * k2 + m2 * (k1 + k2)) + k1 * k2
    numerator_im = -w2 * w * c2 * (m1 + m2) + w * c2 * k1
    denominator_re = k1 * (k2 - m2 * w2)
    denominator_im = k1 * w * c2
    return complex_divide(numerator_re, numerator_im, denominator_re, denominator_im)


def h1(omega_rad_per_s: np.ndarray, vehicle: VehicleParameters) -> np.ndarray:
    """H1 = Z / X1 as a complex numpy array (numpy's DFT convention).

    Parameters
    ----------
    omega_rad_per_s : array_like
        Angular frequency [rad/s], any shape, any sign.
    vehicle : VehicleParameters
        Quarter-bogie parameters (numbers).

    Returns
    -------
    numpy.ndarray of complex
        The dimensionless transfer function from axle-box displacement to rail profile, shape of
        ``omega_rad_per_s``.
    """
    re, im = h1_parts(np.asarray(omega_rad_per_s, dtype=float), vehicle)
    return re + 1j * im


def complex_divide(a: Any, b: Any, c: Any, d: Any) -> tuple[Any, Any]:
    """(a + i b) / (c + i d) on real parts, for backends without complex numbers.

    Parameters
    ----------
    a, b : array_like or CasADi expression
        Real and imaginary parts of the numerator.
    c, d : array_like or CasADi expression
        Real and imaginary parts of the denominator (not both zero).

    Returns
    -------
    (real, imaginary)
        Parts of the quotient, in the numerator's unit over the denominator's.
    """
    scale = c * c + d * d
    return (a * c + b * d) / scale, (b * c - a * d) / scale


def complex_multiply(a: Any, b: Any, c: Any, d: Any) -> tuple[Any, Any]:
    """(a + i b) (c + i d) on real parts.

    Parameters
    ----------
    a, b : array_like or CasADi expression
        Real and imaginary parts of the first factor.
    c, d : array_like or CasADi expression
        Real and imaginary parts of the second factor.

    Returns
    -------
    (real, imaginary)
        Parts of the product.
    """
    return a * c - b * d, a * d + b * c


def quarter_bogie_matrices(vehicle: VehicleParameters) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mass, damping and stiffness matrices of eq. (9) and the input vector.

    ``M q'' + C q' + K q = f z`` with ``q = (x1, x2)`` and rail profile ``z``
    (and ``f z'' `` terms absent: the paper's model has no track damping).

    Parameters
    ----------
    vehicle : VehicleParameters
        Quarter-bogie parameters (numbers, not CasADi symbols).

    Returns
    -------
    M, C, K, f
        2x2 matrices [kg], [N s/m], [N/m] and the input vector [N/m].
    """
    m1, m2 = float(vehicle.m1_kg), float(vehicle.m2_kg)
    k1, k2, c2 = float(vehicle.k1_N_per_m), float(vehicle.k2_N_per_m), float(vehicle.c2_N_s_per_m)
    mass = np.array([[m1, 0.0], [0.0, m2]])
    damping = np.array([[c2, -c2], [-c2, c2]])
    stiffness = np.array([[k1 + k2, -k2], [-k2, k2]])
    forcing = np.array([k1, 0.0])
    return mass, damping, stiffness, forcing


def quarter_bogie_second_order(vehicle: VehicleParameters) -> SecondOrderSystem:
    """Eq. (9) as a :class:`~trackcal.model.lti.SecondOrderSystem`: input the rail profile z, output x1.

    Parameters
    ----------
    vehicle
        Quarter-bogie parameters (numbers).

    Returns
    -------
    SecondOrderSystem
        ``M q'' + C q' + K q = f z`` of :func:`quarter_bogie_matrices`, one input (z [m]) and one
        output, the axle-box displacement x1 [m]; its ``state_space()`` has the state ``(x1, x2, x1', x2')``.
    """
    mass, damping, stiffness, forcing = quarter_bogie_matrices(vehicle)
    return SecondOrderSystem(
        mass=mass,
        damping=damping,
        stiffness=stiffness,
        input_matrix=forcing.reshape(2, 1),
        displacement_outputs=np.array([[1.0, 0.0]]),
        acceleration_outputs=np.zeros((1, 2)),
    )


def natural_frequencies_hz(vehicle: VehicleParameters) -> np.ndarray:
    """Undamped natural frequencies of the quarter-bogie [Hz], ascending.

    Parameters
    ----------
    vehicle : VehicleParameters
        Quarter-bogie parameters (numbers).

    Returns
    -------
    numpy.ndarray
        The two natural frequencies [Hz], shape (2,), lowest first
        (:meth:`trackcal.model.lti.SecondOrderSystem.natural_frequencies_hz`).
    """
    return quarter_bogie_second_order(vehicle).natural_frequencies_hz()


def hertz_stiffness_grassie(
    wheel_load_N: float,
    wheel_radius_m: float = 0.34,
    rail_radius_m: float = 0.30,
    young_modulus_Pa: float = 2.1e11,
    poisson_ratio: float = 0.3,
) -> float:
    """Linearised Hertz contact stiffness [N/m], Grassie's form.

    ``k_H = (6 E^2 P sqrt(R_wheel R_rail) / (4 (1 - nu^2)^2))^(1/3)``.
    The paper's eq. (8) is garbled in print (``sqrt(R_wheel - R_rail)`` and
    ``(1 - nu)^2``); this is the form that follows from Hertz theory with an
    equivalent radius ``sqrt(R_wheel R_rail)``.

    Parameters
    ----------
    wheel_load_N
        Static wheel load P [N].
    wheel_radius_m, rail_radius_m
        Rolling radius of the wheel and transverse radius of the rail head [m].
    young_modulus_Pa, poisson_ratio
        Steel [Pa], [-].

    Returns
    -------
    float
        Contact stiffness k_H [N/m].
    """
    for name, value in (
        ("wheel_load_N", wheel_load_N),
        ("wheel_radius_m", wheel_radius_m),
        ("rail_radius_m", rail_radius_m),
        ("young_modulus_Pa", young_modulus_Pa),
    ):
        if not value > 0:
            raise ValueError(f"{name} must be positive, got {value}")
    if not 0 <= poisson_ratio < 0.5:
        raise ValueError(f"poisson_ratio must be in [0, 0.5), got {poisson_ratio}")
    E, P, nu = young_modulus_Pa, wheel_load_N, poisson_ratio
    radius = np.sqrt(wheel_radius_m * rail_radius_m)
    return float((6.0 * E**2 * P * radius / (4.0 * (1.0 - nu**2) ** 2)) ** (1.0 / 3.0))


def series_stiffness(*stiffnesses_N_per_m: float) -> float:
    """Eq. (7): springs in series, ``1 / sum(1 / k_i)`` [N/m].

    Typical call: ``series_stiffness(k_hertz, k_rail, k_sleeper, k_ballast,
    k_subgrade)``.

    Parameters
    ----------
    *stiffnesses_N_per_m : float
        One or more stiffnesses in series [N/m], each positive.

    Returns
    -------
    float
        The equivalent stiffness [N/m], below the smallest of them.
    """
    if not stiffnesses_N_per_m:
        raise ValueError("series_stiffness needs at least one stiffness")
    for value in stiffnesses_N_per_m:
        if not value > 0:
            raise ValueError(f"stiffnesses must be positive, got {value}")
    return float(1.0 / sum(1.0 / k for k in stiffnesses_N_per_m))
