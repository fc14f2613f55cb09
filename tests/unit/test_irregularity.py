"""The irregularity generator against the spectra's formulas, and the defect shapes.

Independent references: closed-form variance integrals of the German and
FRA densities (partial fractions), scipy.signal.welch / coherence as the
spectral estimator, and elementary geometry of the defect shapes.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate, signal

from trackcal.model.irregularity import (
    FRA_AV_M2_RAD_PER_M,
    GERMAN_A_M_RAD,
    band_variance,
    cosine_dip,
    dipped_joint,
    fra_density,
    german_density,
    power_law_density,
    random_phase_profile,
    spectral_density,
    step_with_runout,
    two_rail_profiles,
)

STEP_M = 0.1
POINTS = 200_000  # 20 km per seed
SEEDS = range(6)
OCTAVES_M = [(2.0, 4.0), (4.0, 8.0), (8.0, 16.0), (16.0, 32.0), (32.0, 64.0), (64.0, 128.0)]


def german_variance_closed_form(level: str, low: float, high: float) -> float:
    # A Oc^2 / ((O^2+Or^2)(O^2+Oc^2)) = A Oc^2/(Oc^2-Or^2) [1/(O^2+Or^2) - 1/(O^2+Oc^2)]
    a, oc, orr = GERMAN_A_M_RAD[level], 0.8246, 0.0206
    primitive = lambda o: a * oc**2 / (oc**2 - orr**2) * (np.arctan(o / orr) / orr - np.arctan(o / oc) / oc)  # noqa: E731
    return primitive(high) - primitive(low)


def fra_variance_closed_form(track_class: int, low: float, high: float) -> float:
    # 0.25 Av Oc^2 / (O^2 (O^2+Oc^2)) = 0.25 Av [1/O^2 - 1/(O^2+Oc^2)]
    av, oc = FRA_AV_M2_RAD_PER_M[track_class], 0.8245
    primitive = lambda o: 0.25 * av * (-1.0 / o - np.arctan(o / oc) / oc)  # noqa: E731
    return primitive(high) - primitive(low)


def test_formulas_as_published():
    omega = np.array([0.01, 0.1, 1.0, 5.0])
    expected_low = 4.032e-7 * 0.8246**2 / ((omega**2 + 0.0206**2) * (omega**2 + 0.8246**2))
    np.testing.assert_allclose(german_density(omega, "low"), expected_low, rtol=1e-14)
    np.testing.assert_allclose(
        german_density(omega, "high") / german_density(omega, "low"), 1.080e-6 / 4.032e-7, rtol=1e-14
    )
    expected_fra6 = 0.25 * 0.0339e-4 * 0.8245**2 / (omega**2 * (omega**2 + 0.8245**2))
    np.testing.assert_allclose(fra_density(omega, 6), expected_fra6, rtol=1e-14)
    # class 6 is the best track, class 1 the worst
    values = [fra_density(np.array([0.5]), c)[0] for c in range(1, 7)]
    assert values == sorted(values, reverse=True)
    with pytest.raises(ValueError, match="did you mean 'german_low'"):
        spectral_density("german_lo", omega)


@pytest.mark.parametrize("low_m, high_m", [(3.0, 25.0), (25.0, 70.0), (1.0, 200.0)])
def test_band_variance_against_closed_form(low_m, high_m):
    low, high = 2 * np.pi / high_m, 2 * np.pi / low_m
    for level in ("low", "high"):
        assert band_variance(f"german_{level}", low_m, high_m) == pytest.approx(
            german_variance_closed_form(level, low, high), rel=1e-8
        )
    for track_class in (1, 4, 6):
        assert band_variance(f"fra_{track_class}", low_m, high_m) == pytest.approx(
            fra_variance_closed_form(track_class, low, high), rel=1e-8
        )


def _welch_density(profile: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # one-sided PSD in m^2/(cycle/m); S(Omega) = P(n) / (2 pi) at Omega = 2 pi n
    n, p = signal.welch(profile, fs=1.0 / STEP_M, window="hann", nperseg=8192, noverlap=4096, detrend="constant")
    return 2 * np.pi * n[1:], p[1:] / (2 * np.pi)


@pytest.mark.parametrize("name", ["german_low", "german_high", "fra_4"])
def test_generated_spectrum_matches_formula_per_octave(name):
    estimates = []
    for seed in SEEDS:
        profile = random_phase_profile(name, POINTS, STEP_M, 1.0, 200.0, np.random.default_rng(seed))
        omega, density = _welch_density(profile)
        estimates.append(density)
    estimate = np.mean(estimates, axis=0)
    target = spectral_density(name, omega)
    errors = []
    for short, long in OCTAVES_M:
        inside = (omega >= 2 * np.pi / long) & (omega < 2 * np.pi / short)
        errors.append(np.mean(estimate[inside]) / np.mean(target[inside]) - 1.0)
    assert np.max(np.abs(errors)) < 0.10, f"{name}: octave errors {np.round(errors, 4)}"


def test_variance_of_generated_profiles_is_the_one_sided_integral():
    # the convention check: sample variance = integral_0^inf S dOmega over the band (closed form)
    expected = german_variance_closed_form("high", 2 * np.pi / 200.0, 2 * np.pi / 1.0)
    variances = [
        np.var(random_phase_profile("german_high", POINTS, STEP_M, 1.0, 200.0, np.random.default_rng(s))) for s in SEEDS
    ]
    assert np.mean(variances) == pytest.approx(expected, rel=0.05)


def test_two_rails_have_the_density_and_the_coherence():
    rho = 0.6
    left_est, right_est, msc = [], [], []
    for seed in SEEDS:
        left, right = two_rail_profiles("german_low", POINTS, STEP_M, 1.0, 200.0, rho, np.random.default_rng(seed))
        omega, pl = _welch_density(left)
        _, pr = _welch_density(right)
        n, c = signal.coherence(left, right, fs=1.0 / STEP_M, nperseg=8192, noverlap=4096)
        left_est.append(pl)
        right_est.append(pr)
        msc.append(c[1:])
        assert np.corrcoef(left, right)[0, 1] == pytest.approx(rho, abs=0.05)
    band = (omega >= 2 * np.pi / 100.0) & (omega < 2 * np.pi / 2.0)
    target = spectral_density("german_low", omega[band])
    for estimate in (left_est, right_est):
        assert np.mean(np.mean(estimate, axis=0)[band]) / np.mean(target) == pytest.approx(1.0, abs=0.05)
    # magnitude-squared coherence rho^2 (estimator bias ~ 1/segments, small here)
    assert np.mean(np.mean(msc, axis=0)[band]) == pytest.approx(rho**2, abs=0.04)


def test_power_law_roughness_has_its_rms():
    rms = 2e-5

    def density(o):
        return power_law_density(o, rms, 0.1, 1.0, -3.0)

    value, _ = integrate.quad(lambda o: float(density(np.array(o))), 2 * np.pi / 1.0, 2 * np.pi / 0.1, limit=200)
    assert np.sqrt(value) == pytest.approx(rms, rel=1e-6)
    profile = random_phase_profile(density, 100_000, 0.02, 0.1, 1.0, np.random.default_rng(3))
    assert np.std(profile) == pytest.approx(rms, rel=0.03)


def test_cosine_dip_shape():
    s = np.linspace(90.0, 110.0, 20001)
    z = cosine_dip(s, 100.0, 8.0, 0.012)
    assert z.min() == pytest.approx(-0.012, abs=1e-12)
    assert s[np.argmin(z)] == pytest.approx(100.0, abs=1e-9)
    # exact: the dip is set to zero outside its support, not computed there
    assert np.all(z[(s < 96.0) | (s > 104.0)] == 0.0)
    # area of a raised cosine: -depth L / 2
    assert np.trapezoid(z, s) == pytest.approx(-0.012 * 8.0 / 2, rel=1e-6)
    assert np.max(np.abs(np.diff(z))) < 0.012 * np.pi / 8.0 * 1e-3 * 1.01  # slope bounded by pi d / L


def test_dipped_joint_and_step_shapes():
    s = np.round(np.linspace(0.0, 40.0, 40001), 6)
    joint = dipped_joint(s, 20.0, 2.0, 0.01)
    # exact: selects a grid point that the grid holds to the bit; a miss fails loudly (empty selection)
    assert joint[s == 20.0][0] == pytest.approx(-0.01)
    # exact: selects a grid point that the grid holds to the bit; a miss fails loudly (empty selection)
    assert joint[s == 19.5][0] == pytest.approx(-0.005)
    # exact: the joint is set to zero outside its support, not computed there
    assert np.all(joint[(s <= 19.0) | (s >= 21.0)] == 0.0)
    step = step_with_runout(s, 10.0, 0.3, 15.0, 0.009)
    # exact: selects a grid point that the grid holds to the bit; a miss fails loudly (empty selection)
    assert step[s == 10.3][0] == pytest.approx(-0.009)
    # exact: selects a grid point that the grid holds to the bit; a miss fails loudly (empty selection)
    assert step[s == 10.15][0] == pytest.approx(-0.0045)  # half-way down the cosine ramp
    # exact: selects a grid point that the grid holds to the bit; a miss fails loudly (empty selection)
    assert step[s == 17.8][0] == pytest.approx(-0.0045)  # half-way back up the run-out
    # exact: selects a grid point that the grid holds to the bit; a miss fails loudly (empty selection)
    assert np.all(step[(s <= 10.0) | (s >= 25.3)] == 0.0)
    # exact: selects a grid point that the grid holds to the bit; a miss fails loudly (empty selection)
    assert abs(step[s == 10.001][0]) < 1e-6  # the ramp leaves level with zero slope
