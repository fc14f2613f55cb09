"""H1 sign convention, proven against a time-domain simulation of eq. (9).

The quarter-bogie is integrated in time (scipy's LSODA, tight tolerances)
over a known rail profile at constant speed; M, C, K and f are written here
from eq. (9) of the paper, independently of ``trackcal.model.vehicle``. The lower-mass
displacement x1 is then inverted through H1 in numpy's DFT convention and
must give the profile back within 1 % in the 3-70 m band; the paper's
literal eq. (12) (the complex conjugate, for its e^{+i...} forward DFT) must
not.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from trackcal.model.parameters import FilterParameters
from trackcal.model.spectral import correct_spectrum, rfft_wavenumbers
from trackcal.model.vehicle import h1
from trackcal.io.paramfile import table3_vehicle

# Table 3
M1, M2, K1, K2, C2 = 130.0, 8362.5, 1.55e7, 4.5e5, 30000.0
SPEED_M_PER_S = 16.0
LENGTH_M = 300.0  # the profile is periodic over this length
STEP_S = 0.01
WARM_UP_S = 8.0  # transients decay as exp(-1.8 t) (upper mode, 24 % damping)

# L(k) = 1 everywhere (k_a = 0, gains 1) and P inactive (k_phi0 far away).
IDENTITY_FILTER = FilterParameters(0.0, 1e-3, 2e-3, 3e-3, 4e-3, 1.0, 1.0, 1.0, 1e9, 0.0, 0.0)


def _paper_eq12(omega: np.ndarray) -> np.ndarray:
    """Eq. (12) exactly as printed."""
    w = omega
    numerator = (
        -(w**4) * M1 * M2 - 1j * w**3 * C2 * (M1 + M2) + w**2 * (M1 * K2 + M2 * (K1 + K2)) + 1j * w * C2 * K1 - K1 * K2
    )
    denominator = w**2 * K1 * M2 + 1j * w * K1 * C2 - K1 * K2
    return numerator / denominator


@pytest.fixture(scope="module")
def simulation():
    rng = np.random.default_rng(20240601)
    # Random profile band-limited to 3-150 m, periodic over LENGTH_M so
    # that one period of the steady-state response has an exact DFT.
    harmonics = np.arange(int(np.ceil(LENGTH_M / 150.0)), int(LENGTH_M / 3.0) + 1)
    k = 2 * np.pi * harmonics / LENGTH_M
    amplitude = rng.normal(size=k.size) / k  # track-like: long waves dominate
    amplitude *= 2e-3 / np.sqrt(np.sum(amplitude**2) / 2)  # 2 mm rms
    phase = rng.uniform(0, 2 * np.pi, k.size)
    omega = k * SPEED_M_PER_S

    def profile(t):
        return np.sum(amplitude * np.cos(omega * t + phase))

    # Eq. (9): m2 x2'' + c2 (x2' - x1') + k2 (x2 - x1) = 0,
    #          m1 x1'' - c2 x2' + c2 x1' - k2 x2 + (k1 + k2) x1 - k1 z = 0.
    def rhs(t, y):
        x1, x2, v1, v2 = y
        a1 = (C2 * v2 - C2 * v1 + K2 * x2 - (K1 + K2) * x1 + K1 * profile(t)) / M1
        a2 = (-C2 * (v2 - v1) - K2 * (x2 - x1)) / M2
        return [v1, v2, a1, a2]

    samples = int(round(LENGTH_M / SPEED_M_PER_S / STEP_S))
    t = np.arange(samples) * STEP_S
    solution = solve_ivp(
        rhs, (-WARM_UP_S, t[-1]), [0.0, 0.0, 0.0, 0.0], method="LSODA", rtol=1e-8, atol=1e-11, t_eval=t
    )
    assert solution.success
    z = np.array([profile(ti) for ti in t])
    return t, z, solution.y[0]


def _band_error(estimate: np.ndarray, truth: np.ndarray) -> float:
    """rms(error) / rms(truth) over the 3-70 m band (Parseval on the rfft bins)."""
    k = rfft_wavenumbers(truth.size, SPEED_M_PER_S * STEP_S)
    band = (k >= 2 * np.pi / 70.0) & (k <= 2 * np.pi / 3.0)
    error = np.fft.rfft(estimate - truth)[band]
    return float(np.sqrt(np.sum(np.abs(error) ** 2) / np.sum(np.abs(np.fft.rfft(truth)[band]) ** 2)))


def test_h1_numpy_convention_inverts_the_time_simulation(simulation):
    t, z, x1 = simulation
    spectrum = np.fft.rfft(x1)
    omega = 2 * np.pi * np.fft.rfftfreq(t.size, d=STEP_S)
    recovered = np.fft.irfft(h1(omega, table3_vehicle()) * spectrum, n=t.size)
    error = _band_error(recovered, z)
    # The requirement is 1 %; the ODE tolerances allow far better.
    assert error < 1e-4
    # The same through the forward operator with L = 1 and P inactive, on
    # the spatial grid (k = omega / v).
    k = rfft_wavenumbers(t.size, SPEED_M_PER_S * STEP_S)
    through_chain = np.fft.irfft(
        correct_spectrum(spectrum, k, SPEED_M_PER_S, IDENTITY_FILTER, table3_vehicle()), n=t.size
    )
    assert _band_error(through_chain, z) < 1e-4


def test_paper_literal_eq12_is_clearly_worse(simulation):
    t, z, x1 = simulation
    omega = 2 * np.pi * np.fft.rfftfreq(t.size, d=STEP_S)
    literal = _paper_eq12(omega)
    # Eq. (12) is the conjugate of numpy's H1 (its DFT has e^{+i...}).
    np.testing.assert_allclose(literal, np.conj(h1(omega, table3_vehicle())), rtol=1e-12)
    spectrum = np.fft.rfft(x1)
    error_literal = _band_error(np.fft.irfft(literal * spectrum, n=t.size), z)
    error_numpy = _band_error(np.fft.irfft(h1(omega, table3_vehicle()) * spectrum, n=t.size), z)
    error_none = _band_error(x1, z)  # no vehicle correction at all
    assert error_literal > 0.02  # measured 4.4 %
    assert error_literal > 100 * error_numpy
    # The conjugate doubles the phase error instead of removing it: worse
    # than no correction at all.
    assert error_literal > error_none
