"""Trapezoidal double integration and polynomial baseline correction (paper 5.1).

Everything is checked against closed-form signals: the trapezoidal error
against its Euler-Maclaurin leading term, the baseline against a known
polynomial drift and a constant accelerometer offset.
"""

from __future__ import annotations

import numpy as np
import pytest

from trackcal.model.integration import cumulative_trapezoidal, integrate_acceleration, polynomial_baseline

RECORD_S = 120.0
STEP_S = 0.01
# Periods short against the record (0.7-5.3 s over 120 s).
PERIODS_S = np.array([0.7, 1.3, 2.1, 3.7, 5.3])
AMPLITUDES_M = np.array([0.5e-3, 2e-3, 3e-3, 1e-3, 2e-3])


def _signal(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x = e(t) sum A cos(w t) with the C-infinity envelope e = sin^4(pi t / T).

    The envelope makes x and its derivatives vanish at both ends, so the
    signal has (almost) no component a polynomial can absorb: what the
    baseline removes must then be the drift alone. Returns x, x', x''
    analytically (product rule).
    """
    w = 2 * np.pi / PERIODS_S
    phase = np.multiply.outer(t, w)
    c = np.sum(AMPLITUDES_M * np.cos(phase), axis=-1)
    dc = np.sum(-AMPLITUDES_M * w * np.sin(phase), axis=-1)
    ddc = np.sum(-AMPLITUDES_M * w**2 * np.cos(phase), axis=-1)
    q = np.pi / RECORD_S
    s, co = np.sin(q * t), np.cos(q * t)
    e = s**4
    de = 4 * s**3 * co * q
    dde = q**2 * (12 * s**2 * co**2 - 4 * s**4)
    return e * c, de * c + e * dc, dde * c + 2 * de * dc + e * ddc


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def test_trapezoidal_error_is_second_order_and_matches_euler_maclaurin():
    # f = cos(w t): exact integral sin(w t) / w; Euler-Maclaurin gives the
    # leading error of the composite rule, +h^2/12 (f'(T) - f'(0)).
    w, end = 2 * np.pi / 1.7, 10.0
    errors = []
    for h in (0.02, 0.01, 0.005):
        t = np.linspace(0.0, end, int(round(end / h)) + 1)
        integral = cumulative_trapezoidal(t, np.cos(w * t))
        error = integral[-1] - np.sin(w * end) / w
        predicted = h**2 / 12 * (-w * np.sin(w * end) - 0.0)
        assert error == pytest.approx(predicted, rel=1e-3)
        errors.append(error)
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=1e-3)
    assert errors[1] / errors[2] == pytest.approx(4.0, rel=1e-3)


def test_known_displacement_recovered_through_offset_and_drift():
    t = np.arange(0.0, RECORD_S + STEP_S / 2, STEP_S)
    x, v, a = _signal(t)
    # A constant accelerometer offset and a slow linear drift of the offset:
    # in velocity a ramp and a parabola, in displacement up to a cubic, all
    # far larger than the signal (0.05 m/s^2 over 120 s is 6 m/s).
    measured = a + 0.05 + 1e-3 * t
    result = integrate_acceleration(t, measured, 6)
    # exact: the integral starts at zero by construction (its initial value, set, not computed)
    assert result.velocity[0] == 0.0
    assert _rms(result.velocity - v) < 1e-3 * _rms(v)
    assert _rms(result.displacement - x) < 1e-3 * _rms(x)
    # The pieces add up (what the Fig. 5 plots show).
    np.testing.assert_allclose(result.velocity, result.velocity_raw - result.velocity_baseline, atol=1e-15)
    np.testing.assert_allclose(result.displacement, result.displacement_raw - result.displacement_baseline, atol=1e-15)
    # The velocity baseline is the drift: offset * t + drift * t^2 / 2.
    drift = 0.05 * t + 0.5e-3 * t**2
    assert _rms(result.velocity_baseline - drift) < 1e-3 * _rms(v)
    # Without correction the drift swamps the signal by orders of magnitude.
    uncorrected = integrate_acceleration(t, measured, None)
    assert _rms(uncorrected.displacement - x) > 1e4 * _rms(x)


def test_polynomial_drift_removed_from_a_known_displacement():
    t = np.arange(0.0, RECORD_S + STEP_S / 2, STEP_S)
    x, _, _ = _signal(t)
    tau = t / RECORD_S
    drift = 0.3 - 1.2 * tau + 4.0 * tau**3 - 2.5 * tau**6  # degree 6, metres
    baseline = polynomial_baseline(t, x + drift, 6)
    assert _rms(x + drift - baseline - x) < 1e-3 * _rms(x)
    # Degree 5 cannot represent the tau^6 term: a clearly larger residual.
    assert _rms(x + drift - polynomial_baseline(t, x + drift, 5) - x) > 10 * _rms(x + drift - baseline - x)


def test_zero_initial_velocity_constraint_is_exact():
    rng = np.random.default_rng(2)
    t = np.sort(rng.uniform(0.0, 50.0, 3000))  # non-uniform sampling on purpose
    values = np.cumsum(rng.normal(size=t.size)) * 1e-3 + 0.2
    baseline = polynomial_baseline(t, values, 6, zero_at_start=True)
    assert baseline[0] == pytest.approx(values[0], abs=1e-15)
    # The constrained fit is the best fit among polynomials through that
    # point: any such perturbation increases the residual.
    residual = np.sum((values - baseline) ** 2)
    tau = 2 * (t - t[0]) / (t[-1] - t[0]) - 1
    for power in range(1, 7):
        perturbed = baseline + 1e-4 * ((tau + 1) ** power)
        assert np.sum((values - perturbed) ** 2) > residual


def test_high_degree_fit_is_well_conditioned():
    # Monomials in seconds over a 1000 s record would be hopeless at degree
    # 10; the scaled Legendre basis recovers an exact polynomial to rounding.
    t = np.linspace(0.0, 1000.0, 20001)
    tau = t / 1000.0
    poly = np.polynomial.Polynomial(np.arange(1.0, 12.0))(tau)
    assert np.max(np.abs(polynomial_baseline(t, poly, 10) - poly)) < 1e-9 * np.max(np.abs(poly))


def test_rejects_bad_records():
    with pytest.raises(ValueError, match="increase"):
        integrate_acceleration(np.array([0.0, 1.0, 1.0]), np.zeros(3))
    with pytest.raises(ValueError, match="NaN"):
        integrate_acceleration(np.arange(10.0), np.r_[np.zeros(9), np.nan])
    with pytest.raises(ValueError, match="degree"):
        polynomial_baseline(np.arange(5.0), np.zeros(5), 6)


def test_integration_trapezoid_is_scipys_to_the_bit():
    from scipy.integrate import cumulative_trapezoid

    from trackcal.model.integration import _cumulative_trapezoid

    rng = np.random.default_rng(12)
    for n in (2, 3, 1000, 7001):
        t = np.cumsum(rng.uniform(0.005, 0.015, n))
        values = rng.normal(size=n)
        # exact: elementwise IEEE operations and a sequential cumsum, no BLAS,
        # the same operations in scipy's order (the function promises scipy's bits)
        np.testing.assert_array_equal(
            _cumulative_trapezoid(values, np.diff(t)), cumulative_trapezoid(values, t, initial=0.0)
        )
