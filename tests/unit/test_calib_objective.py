"""The calibration objective: CasADi against numpy, Parseval against the inverse FFT, smoothing limit."""

import numpy as np
import pytest

from trackcal.calib.objective import build_objective
from trackcal.calib.parameterisation import Prior
from trackcal.calib.problem import CalibrationProblem
from trackcal.calib.synthetic import german_profile
from trackcal.io.paramfile import start_values, table2_filters
from trackcal.io.paramfile import table3_vehicle


def arrays(seed=0, samples=1600, spacing=0.25):
    rng = np.random.default_rng(seed)
    milepost = 100.0 + np.arange(samples) * spacing
    x1 = german_profile(samples * spacing, spacing, rng)
    trolley = 1.3 * np.roll(x1, 3) + german_profile(samples * spacing, spacing, rng) * 0.1
    speed = 12.0 + 2.0 * np.sin(np.arange(samples) / samples * 3)
    return milepost, x1, trolley, speed


def problem(variant="paper", margin=0.0, **options):
    options = {**options, "initial": start_values(variant, "right", options.get("initial"))}
    milepost, x1, trolley, speed = arrays()
    return CalibrationProblem.from_arrays(
        milepost, x1, trolley, speed, stretch_m=(200.0, 356.5), window_margin_m=margin, variant=variant, vehicle=table3_vehicle(), **options
    )


CASES = {
    "paper-parseval": dict(variant="paper"),
    "paper-spatial-offset-priors": dict(
        variant="paper", margin=40.0, fit_offset=True, priors={"k1_N_per_m": Prior(1.55e7, 0.7), "gain_2": Prior(1.0, 0.5)}
    ),
    "paper-all-free": dict(
        variant="paper",
        free=("k_a_rad_per_m", "k_b_rad_per_m", "k_c_rad_per_m", "k_d_rad_per_m", "k_e_rad_per_m", "gain_1", "gain_2", "phase_cutoff_rad_per_m"),
        initial={"phase_cutoff_rad_per_m": 0.8},
    ),
    "sensor-spatial": dict(variant="sensor", margin=60.0, fit_offset=True, free=("sensor_corner_hz", "second_corner_ratio", "gain", "c2_N_s_per_m"), initial={"second_corner_ratio": 0.3}),
}


@pytest.mark.parametrize("case", CASES)
def test_casadi_gradient_equals_central_difference_of_numpy_model(case):
    options = dict(CASES[case])
    p = problem(**options)
    objective = build_objective(p)
    rng = np.random.default_rng(4)
    lower, upper = p.parameterisation.u_bounds()
    u0 = p.parameterisation.from_values({})
    u = np.clip(u0 + 0.05 * rng.standard_normal(u0.size) * np.minimum(1.0, upper - lower), lower, upper)
    f, gradient = objective.cost_and_gradient(u)
    gradient = np.asarray(gradient, dtype=float).ravel()
    assert float(f) == pytest.approx(p.cost(u), rel=1e-10)  # same model, numpy and CasADi
    step = 1e-6
    numeric = np.array([(p.cost(u + step * e) - p.cost(u - step * e)) / (2 * step) for e in np.eye(u.size)])
    scale = np.max(np.abs(numeric))
    assert scale > 0
    np.testing.assert_allclose(gradient, numeric, rtol=1e-5, atol=1e-6 * scale)
    # exact Hessian against a central difference of the CasADi gradient
    hessian = np.asarray(objective.hessian(u), dtype=float)
    numeric_h = np.column_stack(
        [
            (np.asarray(objective.cost_and_gradient(u + step * e)[1]).ravel() - np.asarray(objective.cost_and_gradient(u - step * e)[1]).ravel())
            / (2 * step)
            for e in np.eye(u.size)
        ]
    )
    np.testing.assert_allclose(hessian, numeric_h, rtol=1e-4, atol=1e-5 * np.max(np.abs(numeric_h)))


def band_limited_misfit_by_irfft(p: CalibrationProblem, values) -> float:
    """Independent: full spectra, ideal band-pass, numpy.fft.irfft, mean square on the mask [mm^2]."""
    n = p.window_size
    k = 2 * np.pi * np.fft.rfftfreq(n, d=p.spacing_m)
    band = (k >= 2 * np.pi / p.band_m[1]) & (k <= 2 * np.pi / p.band_m[0])
    re, im = p.model_spectrum_parts(p._complete(values))
    model = np.zeros(k.size, complex)
    model[band] = re + 1j * im
    trolley = np.zeros(k.size, complex)
    trolley[band] = p.trolley_spectrum
    error = np.fft.irfft(model - trolley, n=n)[p.mask] * 1000.0
    return float(np.mean(error**2))


@pytest.mark.parametrize("margin", [0.0, 50.0])
def test_misfit_forms_equal_the_inverse_fft_misfit(margin):
    p = problem(margin=margin, fit_offset=True, initial={"position_offset_m": 0.7})
    values = dict(table2_filters()["right"].as_dict(), gain_2=1.1, position_offset_m=0.7)
    expected = band_limited_misfit_by_irfft(p, values)
    assert p.values_misfit_rms_mm(values) ** 2 == pytest.approx(expected, rel=1e-10)
    assert p.form == ("parseval" if margin == 0 else "spatial")
    # a mask covering the whole window is the Parseval form
    assert p.with_mask(np.ones(p.window_size, dtype=bool)).form == "parseval"
    # R factor against the full partial inverse DFT
    a = p.synthesis_matrix() if p.form == "spatial" else None
    if a is not None:
        e = np.random.default_rng(2).standard_normal(a.shape[1])
        assert np.sum((a @ e) ** 2) == pytest.approx(np.sum((p.synthesis @ e) ** 2), rel=1e-10)


def test_smoothed_model_converges_to_the_exact_paper_model():
    # kP = 0.9 and breakpoints away from bins: the exact model is continuous at every bin
    values = dict(table2_filters()["left"].as_dict(), phase_cutoff_rad_per_m=0.9)
    exact = problem(smoothing_width_rad_per_m=None).values_misfit_rms_mm(values)
    differences = []
    for width in (3e-2, 1e-2, 1e-3, 1e-4, 1e-6):
        smoothed = problem(smoothing_width_rad_per_m=width).values_misfit_rms_mm(values)
        differences.append(abs(smoothed - exact))
    assert all(a >= b for a, b in zip(differences[:-1], differences[1:])), differences
    assert differences[0] > 1e-4 * exact  # the default-size width does change the model
    assert differences[-1] < 1e-9 * exact
    # and the spectra converge bin by bin (the forward model itself)
    p_exact = problem(smoothing_width_rad_per_m=None)
    p_tiny = problem(smoothing_width_rad_per_m=1e-7)
    z_exact = np.array(p_exact.model_spectrum_parts(p_exact._complete(values)))
    z_tiny = np.array(p_tiny.model_spectrum_parts(p_tiny._complete(values)))
    np.testing.assert_allclose(z_tiny, z_exact, rtol=1e-8, atol=1e-12 * np.max(np.abs(z_exact)))


def test_band_and_resolution_errors():
    milepost, x1, trolley, speed = arrays(samples=200)
    with pytest.raises(ValueError, match="bins of a"):
        CalibrationProblem.from_arrays(milepost, x1, trolley, speed, stretch_m=(100.0, 120.0), band_m=(30.0, 40.0), window_margin_m=0, vehicle=table3_vehicle())
    bad = trolley.copy()
    bad[50] = np.nan
    with pytest.raises(ValueError, match="trolley_z_m is not finite at milepost 112.50"):
        CalibrationProblem.from_arrays(milepost, x1, bad, speed, stretch_m=(100.0, 140.0), window_margin_m=0, vehicle=table3_vehicle())
    # NaN in the margin shortens the window instead
    p = CalibrationProblem.from_arrays(milepost, x1, bad, speed, stretch_m=(120.0, 140.0), window_margin_m=20.0, band_m=(3.0, 15.0), vehicle=table3_vehicle())
    assert p.window_m[0] == pytest.approx(112.75)
