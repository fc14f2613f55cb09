"""Core definitions: parameter checks, smooth primitives, Hertz stiffness, H1 limits."""

import numpy as np
import pytest

from trackcal.model.ops import NUMPY, casadi_ops, sigmoid, softplus
from trackcal.model.parameters import FilterParameters
from trackcal.model.vehicle import h1, hertz_stiffness_grassie, natural_frequencies_hz, series_stiffness
from trackcal.io.paramfile import table3_vehicle

TABLE2_RIGHT = dict(
    k_a_rad_per_m=0.040,
    k_b_rad_per_m=0.042,
    k_c_rad_per_m=0.063,
    k_d_rad_per_m=0.251,
    k_e_rad_per_m=0.628,
    gain_1=1.0,
    gain_2=1.3,
    gain_3=0.2,
    phase_cutoff_rad_per_m=2.271,
    phase_slope_m=0.248,
    phase_offset_rad=1.347,
)


def test_filter_parameters_reject_unordered_breakpoints():
    with pytest.raises(ValueError, match="k_b_rad_per_m"):
        FilterParameters.from_dict({**TABLE2_RIGHT, "k_c_rad_per_m": 0.041}).check()


def test_unknown_parameter_suggests_name():
    with pytest.raises(ValueError, match="did you mean 'gain_2'"):
        FilterParameters.from_dict({**TABLE2_RIGHT, "gain2": 1.0})


def test_softplus_and_sigmoid_limits():
    x = np.linspace(-1, 1, 201)
    assert np.max(np.abs(softplus(x, 1e-6) - np.maximum(x, 0))) < 1e-6
    away = np.abs(x) > 1e-3
    assert np.max(np.abs(sigmoid(x, 1e-5)[away] - (x[away] > 0))) < 1e-12
    # no overflow for |x| / width = 1e6
    assert np.isfinite(softplus(np.array([1e3, -1e3]), 1e-3)).all()


def test_casadi_ops_agree_with_numpy():
    import casadi as ca

    ops = casadi_ops()
    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [softplus(x, 0.1, ops) + sigmoid(x, 0.2, ops)])
    for value in (-2.0, -0.05, 0.0, 0.3, 4.0):
        expected = softplus(np.array(value), 0.1, NUMPY) + sigmoid(np.array(value), 0.2, NUMPY)
        assert float(f(value)) == pytest.approx(float(expected), rel=1e-12)


def test_hertz_stiffness_is_derivative_of_hertz_law():
    # Hertz: P = (4/3) E* sqrt(R) delta^(3/2), E* = E / (2 (1 - nu^2)); k = dP/d delta at the static load.
    E, nu, P, r_wheel, r_rail = 2.1e11, 0.3, 83e3, 0.34, 0.30
    e_star = E / (2 * (1 - nu**2))
    radius = np.sqrt(r_wheel * r_rail)
    delta = (3 * P / (4 * e_star * np.sqrt(radius))) ** (2 / 3)
    h = delta * 1e-6
    force = lambda d: 4 / 3 * e_star * np.sqrt(radius) * d**1.5
    k_numeric = (force(delta + h) - force(delta - h)) / (2 * h)
    assert hertz_stiffness_grassie(P, r_wheel, r_rail, E, nu) == pytest.approx(k_numeric, rel=1e-6)
    # the technical notes quote about 1.3e9 N/m for these values
    assert 1.2e9 < hertz_stiffness_grassie(P, r_wheel, r_rail, E, nu) < 1.4e9


def test_series_stiffness_two_equal_springs():
    assert series_stiffness(2.0e7, 2.0e7) == pytest.approx(1.0e7)
    with pytest.raises(ValueError):
        series_stiffness(1e7, 0.0)


def test_h1_limits_and_resonances():
    vehicle = table3_vehicle()
    assert h1(np.array([0.0]), vehicle)[0] == pytest.approx(1.0)
    # H1(-w) = conj(H1(w)): a real operator
    w = np.array([3.0, 30.0, 300.0])
    np.testing.assert_allclose(h1(-w, vehicle), np.conj(h1(w, vehicle)))
    # undamped frequencies: upper mass on k2 (~sqrt(k2/m2)) and lower mass on k1 + k2
    f_low, f_high = natural_frequencies_hz(vehicle)
    assert f_low == pytest.approx(np.sqrt(4.5e5 / 8362.5) / (2 * np.pi), rel=0.02)
    assert f_high == pytest.approx(np.sqrt((1.55e7 + 4.5e5) / 130) / (2 * np.pi), rel=0.02)
    # technical notes: |H1| within 0.96-1.03 from 0.1 to 10 Hz for Table 3
    f = np.linspace(0.1, 10, 500)
    magnitude = np.abs(h1(2 * np.pi * f, vehicle))
    assert magnitude.min() > 0.95 and magnitude.max() < 1.04
