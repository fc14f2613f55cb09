"""L(k) (eq. 4), P(k) (eq. 5) and the forward operator in the wavenumber domain.

Checks against the published Table 2, against the paper's own DFT
convention written out literally (eqs. 2, 5, 13), Hermitian symmetry,
Parseval, and the convergence of the smoothed model to the exact one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from trackcal.model.parameters import FilterParameters
from trackcal.model.spectral import correct_spectrum, gain, phase_weight, rfft_wavenumbers
from trackcal.io.paramfile import table3_vehicle

TABLE2_FILE = Path(__file__).resolve().parents[2] / "data" / "parameters" / "real_vibroengineering_table2_filter.yaml"
# Table 2 of the paper, as printed: (kA, kB, kC, kD, kE, L1, L2, L3, a, b, k_phi0).
TABLE2 = {
    "right": (0.040, 0.042, 0.063, 0.251, 0.628, 1.000, 1.300, 0.200, 0.248, 1.347, 2.271),
    "left": (0.040, 0.042, 0.063, 0.251, 0.419, 1.000, 0.700, 0.500, 0.300, 1.800, 0.251),
}


def _table2(rail: str) -> FilterParameters:
    kA, kB, kC, kD, kE, L1, L2, L3, a, b, kphi = TABLE2[rail]
    return FilterParameters(kA, kB, kC, kD, kE, L1, L2, L3, kphi, a, b)


def test_shipped_parameter_set_is_table2():
    document = yaml.safe_load(TABLE2_FILE.read_text())
    for rail in ("right", "left"):
        assert FilterParameters.from_dict(document["rails"][rail]) == _table2(rail)


@pytest.mark.parametrize("rail", ["right", "left"])
def test_gain_honours_table2_breakpoints_and_gains(rail):
    kA, kB, kC, kD, kE, L1, L2, L3, *_ = TABLE2[rail]
    p = _table2(rail)
    expected = {
        0.0: 0.0,
        kA - 1e-9: 0.0,
        kA: L1,
        0.5 * (kA + kB): L1,
        kB: L1,
        0.5 * (kB + kC): 0.5 * (L1 + L2),
        kC: L2,
        0.5 * (kC + kD): L2,
        kD: L2,
        0.5 * (kD + kE): 0.5 * (L2 + L3),
        kE: L3,
        10.0: L3,
    }
    k = np.array(list(expected))
    np.testing.assert_allclose(gain(k, p), list(expected.values()), atol=1e-12)
    np.testing.assert_allclose(gain(-k, p), list(expected.values()), atol=1e-12)  # even in k


def _paper_dft(x: np.ndarray) -> np.ndarray:
    """Eq. (2) literally: X_s = sum_r x_r e^{+2 pi i (r-1)(s-1)/n}."""
    n = x.size
    r = np.arange(n)
    return np.exp(2j * np.pi * np.outer(r, r) / n) @ x


def _paper_inverse_dft(spectrum: np.ndarray) -> np.ndarray:
    """Eq. (13) literally: z_r = (1/n) sum_s Z_s e^{-2 pi i (r-1)(s-1)/n}."""
    n = spectrum.size
    r = np.arange(n)
    return np.exp(-2j * np.pi * np.outer(r, r) / n) @ spectrum / n


@pytest.mark.parametrize("rail", ["right", "left"])
def test_phase_correction_matches_the_paper_in_its_own_convention(rail):
    # n odd: no Nyquist bin, which has no conjugate partner to keep P Hermitian.
    rng = np.random.default_rng(5)
    n, spacing = 401, 0.25
    x = rng.normal(size=n)
    p = _table2(rail)
    k = 2 * np.pi * np.fft.fftfreq(n, d=spacing)  # signed wavenumber of each bin s
    # Eq. (5) in the paper's convention: beyond k_phi0 the phase becomes a k + b
    # (k > 0) or a k - b (k < 0), the magnitude is kept; L(k) of eq. (4) applied.
    X = _paper_dft(x)
    imposed = np.where(k > 0, p.phase_slope_m * k + p.phase_offset_rad, p.phase_slope_m * k - p.phase_offset_rad)
    corrected = np.where(np.abs(k) > p.phase_cutoff_rad_per_m, np.abs(X) * np.exp(1j * imposed), X) * gain(k, p)
    paper = _paper_inverse_dft(corrected)
    assert np.max(np.abs(paper.imag)) < 1e-9 * np.max(np.abs(paper.real))
    # trackcal: numpy's rfft, the forward operator without vehicle, irfft.
    ours = np.fft.irfft(correct_spectrum(np.fft.rfft(x), rfft_wavenumbers(n, spacing), 10.0, p, None), n=n)
    np.testing.assert_allclose(ours, paper.real, atol=1e-9 * np.max(np.abs(paper.real)))


@pytest.mark.parametrize("rail", ["right", "left"])
def test_corrected_spectrum_is_hermitian_and_parseval_holds(rail):
    rng = np.random.default_rng(9)
    n, spacing, speed = 2001, 0.25, 14.0
    x = np.cumsum(rng.normal(size=n)) * 1e-4  # red, like a displacement
    p, vehicle = _table2(rail), table3_vehicle()
    # Full complex FFT over signed k: the output must be real.
    k_full = 2 * np.pi * np.fft.fftfreq(n, d=spacing)
    Z_full = correct_spectrum(np.fft.fft(x), k_full, speed, p, vehicle)
    np.testing.assert_allclose(Z_full[1:][::-1], np.conj(Z_full[1:]), rtol=1e-12, atol=1e-15)
    z_full = np.fft.ifft(Z_full)
    assert np.max(np.abs(z_full.imag)) < 1e-12 * np.max(np.abs(z_full.real))
    # The rfft path gives the same profile.
    Z_half = correct_spectrum(np.fft.rfft(x), rfft_wavenumbers(n, spacing), speed, p, vehicle)
    z_half = np.fft.irfft(Z_half, n=n)
    np.testing.assert_allclose(z_half, z_full.real, atol=1e-12 * np.max(np.abs(z_half)))
    # Parseval with numpy's normalisation: sum z^2 = (1/n) sum |Z|^2, the
    # rfft bins other than k = 0 counted twice (n odd: no Nyquist bin).
    energy_space = np.sum(z_half**2)
    assert energy_space == pytest.approx(np.sum(np.abs(Z_full) ** 2) / n, rel=1e-10)
    assert energy_space == pytest.approx((np.abs(Z_half[0]) ** 2 + 2 * np.sum(np.abs(Z_half[1:]) ** 2)) / n, rel=1e-10)


def test_smoothed_model_converges_linearly_to_the_exact_one():
    # The L1 distance between smoothed and exact L(k) is dominated by the
    # step at kA: int |sigmoid(x / w) - H(x)| dx = 2 w ln 2, times L1 (per
    # side of k = 0); the softplus ramps only contribute O(w^2).
    p = _table2("right")
    k = np.linspace(0.0, 1.0, 2_000_001)
    dk = k[1] - k[0]
    exact = gain(k, p)
    distances = []
    for width in (1e-4, 5e-5, 2.5e-5):
        distance = np.sum(np.abs(gain(k, p, width) - exact)) * dk
        assert distance == pytest.approx(2 * np.log(2) * p.gain_1 * width, rel=0.05)
        distances.append(distance)
    assert distances[0] / distances[1] == pytest.approx(2.0, rel=0.05)
    assert distances[1] / distances[2] == pytest.approx(2.0, rel=0.05)
    # The phase blend converges the same way at k_phi0.
    for width in (1e-4, 5e-5):
        blend = np.sum(np.abs(phase_weight(k + 1.5, p, width) - phase_weight(k + 1.5, p))) * dk
        assert blend == pytest.approx(2 * np.log(2) * width, rel=0.05)
