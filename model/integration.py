"""Double integration of accelerations with polynomial baseline correction (paper 5.1).

Acceleration is integrated twice by the trapezoidal rule; after each
integration a least-squares polynomial baseline (6th degree by default) is
subtracted, as in strong-motion seismology [2]_. The baseline absorbs the
unknown integration constant, a constant accelerometer offset (a ramp in
velocity) and slow drifts; it also removes whatever part of the true signal
is itself a low-degree polynomial over the record, which is why records must
be long compared with the longest wavelength of interest.

Zero initial velocity
---------------------
The paper requires the corrected velocity to vanish at the first instant.
This is imposed exactly by fitting the velocity baseline in a basis of
polynomials that vanish at ``t0`` (``P_j(tau) - P_j(-1)``, Legendre
polynomials ``P_j`` of degree 1..n on the scaled time ``tau`` in [-1, 1]):
since the raw velocity is 0 at ``t0`` by construction (trapezoidal rule
started from 0), the corrected velocity is 0 there too. This is right when
the record starts from rest; a record that starts while moving (the axle-box
then has a vertical velocity ``v dz/ds``) is better served by the
unconstrained fit (``zero_initial_velocity=False``), where the constant term
is free. The displacement baseline is always the unconstrained fit: pinning
the displacement at ``t0`` to zero would be arbitrary.

Conditioning
------------
Time is mapped to ``tau = 2 (t - t0) / (t_end - t0) - 1`` and the fit uses a
Legendre basis (``numpy.polynomial.legendre``), which is orthogonal on
[-1, 1] and keeps the least-squares problem well conditioned at degree 6 and
beyond, unlike monomials in seconds.

References
----------
.. [1] Real et al., Journal of Vibroengineering, section 5.1, Fig. 5.
.. [2] D. M. Boore, C. D. Stephens, W. B. Joyner, "Comments on baseline
   correction of digital strong-motion data", BSSA 92(4), 2002.
.. [3] P. J. Davis, P. Rabinowitz, Methods of Numerical Integration, 1984.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.polynomial import legendre
from scipy.integrate import cumulative_trapezoid

__all__ = ["IntegrationResult", "cumulative_trapezoidal", "polynomial_baseline", "integrate_acceleration"]


@dataclass(frozen=True)
class IntegrationResult:
    """Velocity and displacement of one record, raw and baseline-corrected.

    Attributes
    ----------
    time_s
        Sample times [s].
    velocity_raw, velocity, velocity_baseline
        Trapezoidal integral of the acceleration, its corrected version and
        the subtracted baseline [m/s]: ``velocity = velocity_raw - velocity_baseline``.
    displacement_raw, displacement, displacement_baseline
        Trapezoidal integral of the corrected velocity, its corrected version
        and the subtracted baseline [m].
    """

    time_s: np.ndarray
    velocity_raw: np.ndarray
    velocity: np.ndarray
    velocity_baseline: np.ndarray
    displacement_raw: np.ndarray
    displacement: np.ndarray
    displacement_baseline: np.ndarray


def _check_record(time_s: np.ndarray, values: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    time_s = np.asarray(time_s, dtype=float)
    values = np.asarray(values, dtype=float)
    if time_s.ndim != 1 or values.shape != time_s.shape:
        raise ValueError(
            f"{what}: time_s and values must be 1-D of equal length, got {time_s.shape} and {values.shape}"
        )
    if time_s.size < 2:
        raise ValueError(f"{what}: need at least 2 samples, got {time_s.size}")
    if not (np.all(np.isfinite(time_s)) and np.all(np.isfinite(values))):
        raise ValueError(f"{what}: NaN or infinite values")
    if not np.all(np.diff(time_s) > 0):
        raise ValueError(f"{what}: time_s must increase strictly")
    return time_s, values


def cumulative_trapezoidal(time_s: np.ndarray, values: np.ndarray, initial_value: float = 0.0) -> np.ndarray:
    """Cumulative trapezoidal integral ``F(t_i) = initial + sum (f_{j-1} + f_j) / 2 dt_j``.

    Parameters
    ----------
    time_s
        Strictly increasing sample times [s] (need not be uniform).
    values
        Integrand at those times [unit].
    initial_value
        ``F(t_0)`` [unit * s].

    Returns
    -------
    numpy.ndarray
        The integral at every sample [unit * s]; the error is O(h^2) for a
        smooth integrand (Euler-Maclaurin: ``+h^2/12 (f'(t) - f'(t0))`` for a uniform step h).
    """
    time_s, values = _check_record(time_s, values, "cumulative_trapezoidal")
    return cumulative_trapezoid(values, time_s, initial=0.0) + initial_value


def _cumulative_trapezoid(values: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """``scipy.integrate.cumulative_trapezoid(values, t, initial=0)``
    given ``steps = diff(t)``, with its operations in its order.

    The bits are scipy's; the steps are computed once for both integrals of
    a record, and scipy's array-API dispatch (a third of the cost on a
    segment of a few thousand samples) is skipped.
    """
    return np.concatenate(([0.0], np.cumsum(steps * (values[1:] + values[:-1]) / 2.0)))


def polynomial_baseline(
    time_s: np.ndarray,
    values: np.ndarray,
    degree: int = 6,
    *,
    zero_at_start: bool = False,
) -> np.ndarray:
    """Least-squares polynomial baseline of a record, in a scaled Legendre basis.

    Parameters
    ----------
    time_s
        Strictly increasing sample times [s].
    values
        Record to fit [unit].
    degree
        Polynomial degree (>= 0; >= 1 when ``zero_at_start``).
    zero_at_start
        Constrain the baseline to equal ``values[0]`` at ``time_s[0]``, so that
        the corrected record ``values - baseline`` is exactly 0 there. The fit
        is then over ``values - values[0]`` in the basis ``P_j(tau) - P_j(-1)``,
        ``j = 1..degree``, which spans exactly the polynomials of that degree
        vanishing at ``tau = -1``.

    Returns
    -------
    numpy.ndarray
        Baseline at every sample [unit].
    """
    time_s, values = _check_record(time_s, values, "polynomial_baseline")
    return _baseline(_legendre_basis(time_s, degree, zero_at_start), values, zero_at_start=zero_at_start)


def _legendre_basis(time_s: np.ndarray, degree: int, zero_at_start: bool) -> np.ndarray:
    """The columns P_0..P_degree of the scaled Legendre basis at the samples (degree checked)."""
    degree = int(degree)
    if degree < 0 or (zero_at_start and degree < 1):
        raise ValueError(f"baseline degree must be >= {1 if zero_at_start else 0}, got {degree}")
    if degree >= time_s.size:
        raise ValueError(f"baseline degree {degree} needs more than {degree} samples, got {time_s.size}")
    tau = 2.0 * (time_s - time_s[0]) / (time_s[-1] - time_s[0]) - 1.0
    return legendre.legvander(tau, degree)


def _baseline(basis: np.ndarray, values: np.ndarray, *, zero_at_start: bool, zero_at_end: bool = False) -> np.ndarray:
    """:func:`polynomial_baseline` on a checked record,
    given its basis (one basis serves both baselines of a record)."""
    degree = basis.shape[1] - 1
    if zero_at_end:
        return _baseline_through_ends(basis, values, zero_at_start=zero_at_start)
    if zero_at_start:
        start_row = legendre.legvander(np.array([-1.0]), degree)[0]
        constrained = basis[:, 1:] - start_row[1:]
        target = values - values[0]
        return values[0] + constrained @ _least_squares(constrained, target)
    return basis @ _least_squares(basis, values)


def _baseline_through_ends(basis: np.ndarray, values: np.ndarray, *, zero_at_start: bool) -> np.ndarray:
    """The baseline that equals ``values`` at the last sample (and at the first with ``zero_at_start``).

    ``basis`` is the unconstrained scaled Legendre basis (column 1 is tau).
    Both ends: the straight line through the two end values plus
    ``(1 - tau^2) P_j(tau)``, ``j = 0..degree-2``, fitted to the rest: exactly
    the polynomials of the degree through both end values. End only: the
    fit of ``values - values[-1]`` in ``P_j(tau) - P_j(1) = P_j(tau) - 1``.
    """
    degree = basis.shape[1] - 1
    tau = basis[:, 1]
    if zero_at_start:
        line = values[0] + (values[-1] - values[0]) * 0.5 * (tau + 1.0)
        if degree < 2:  # degree 1: the line through both end values is the whole baseline
            return line
        constrained = (1.0 - tau * tau)[:, None] * basis[:, : degree - 1]
        return line + constrained @ _least_squares(constrained, values - line)
    constrained = basis[:, 1:] - 1.0
    return values[-1] + constrained @ _least_squares(constrained, values - values[-1])


def _least_squares(basis: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Coefficients of the least-squares fit, by the normal equations.

    The scaled Legendre columns are nearly orthogonal on a uniform record
    (Gram matrix close to n diag(1 / (2j + 1)), condition ~13 for degree 6;
    a few hundred with the start constraint), so the normal equations lose
    nothing measurable against an SVD solve (1e-16 of the fit), and they
    cost a 7x7 solve instead of a LAPACK SVD of the n x 7 matrix: 0.3 ms
    instead of 1.2 ms (one thread) or 38 ms (OpenBLAS threads contending on
    a busy machine) for 12 000 samples.
    """
    gram = basis.T @ basis
    try:
        return np.linalg.solve(gram, basis.T @ target)
    except np.linalg.LinAlgError:  # a degenerate record: the SVD handles rank deficiency
        return np.linalg.lstsq(basis, target, rcond=None)[0]


def integrate_acceleration(
    time_s: np.ndarray,
    acceleration_m_per_s2: np.ndarray,
    baseline_degree: int | None = 6,
    *,
    zero_initial_velocity: bool = True,
    zero_final_velocity: bool = False,
) -> IntegrationResult:
    """Double trapezoidal integration with baseline correction (paper 5.1).

    Steps: ``v_raw = cumtrapz(a)`` with ``v_raw(t0) = 0``; ``v = v_raw - p_v``
    with ``p_v`` the least-squares polynomial (constrained to ``p_v(t0) = 0``
    when ``zero_initial_velocity``); ``x_raw = cumtrapz(v)`` with
    ``x_raw(t0) = 0``; ``x = x_raw - p_x`` with ``p_x`` the unconstrained
    least-squares polynomial.

    Parameters
    ----------
    time_s
        Strictly increasing sample times [s].
    acceleration_m_per_s2
        Vertical acceleration [m/s^2].
    baseline_degree
        Degree of both baselines; ``None`` for no correction (baselines 0).
    zero_initial_velocity
        Impose ``v(t0) = 0`` on the corrected velocity (the paper's initial
        condition; right when the record starts from rest).
    zero_final_velocity
        Impose ``v(t_end) = 0`` too (a record that ends at a standstill:
        braking to rest). With both ends at degree 1 the baseline is the
        straight line through the two end values.

    Returns
    -------
    IntegrationResult
    """
    time_s, acceleration = _check_record(time_s, acceleration_m_per_s2, "integrate_acceleration")
    # the record is checked once and its basis built once for both baselines
    basis = None if baseline_degree is None else _legendre_basis(time_s, baseline_degree, zero_initial_velocity)
    if basis is not None and zero_final_velocity and basis.shape[1] < 2:
        raise ValueError(f"zero_final_velocity needs baseline_degree >= 1, got {baseline_degree}")
    steps = np.diff(time_s)
    velocity_raw = _cumulative_trapezoid(acceleration, steps)
    if basis is None:
        velocity_baseline = np.zeros_like(velocity_raw)
    else:
        velocity_baseline = _baseline(
            basis, velocity_raw, zero_at_start=zero_initial_velocity, zero_at_end=zero_final_velocity
        )
    velocity = velocity_raw - velocity_baseline
    displacement_raw = _cumulative_trapezoid(velocity, steps)
    if basis is None:
        displacement_baseline = np.zeros_like(displacement_raw)
    else:
        displacement_baseline = _baseline(basis, displacement_raw, zero_at_start=False)
    displacement = displacement_raw - displacement_baseline
    return IntegrationResult(
        time_s=time_s,
        velocity_raw=velocity_raw,
        velocity=velocity,
        velocity_baseline=velocity_baseline,
        displacement_raw=displacement_raw,
        displacement=displacement,
        displacement_baseline=displacement_baseline,
    )
