"""The calibration objective: CasADi against numpy, Parseval against the inverse FFT, smoothing limit."""

import numpy as np
import pytest

from trackcal.calib.error_measure import ErrorMeasure
from trackcal.calib.objective import build_objective, sparse_dm
from trackcal.calib.parameterisation import Prior
from trackcal.calib.pooling import pooled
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
        milepost,
        x1,
        trolley,
        speed,
        stretch_m=(200.0, 356.5),
        window_margin_m=margin,
        variant=variant,
        vehicle=table3_vehicle(),
        **options,
    )


CASES = {
    "paper-parseval": dict(variant="paper"),
    "paper-spatial-offset-priors": dict(
        variant="paper",
        margin=40.0,
        fit_offset=True,
        priors={"k1_N_per_m": Prior(1.55e7, 0.7), "gain_2": Prior(1.0, 0.5)},
    ),
    "paper-all-free": dict(
        variant="paper",
        free=(
            "k_a_rad_per_m",
            "k_b_rad_per_m",
            "k_c_rad_per_m",
            "k_d_rad_per_m",
            "k_e_rad_per_m",
            "gain_1",
            "gain_2",
            "phase_cutoff_rad_per_m",
        ),
        initial={"phase_cutoff_rad_per_m": 0.8},
    ),
    "sensor-spatial": dict(
        variant="sensor",
        margin=60.0,
        fit_offset=True,
        free=("sensor_corner_hz", "second_corner_ratio", "gain", "c2_N_s_per_m"),
        initial={"second_corner_ratio": 0.3},
    ),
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
    measure = ErrorMeasure(p)
    assert float(f) == pytest.approx(measure.cost(u), rel=1e-10)  # same model, numpy and CasADi
    step = 1e-6
    numeric = np.array([(measure.cost(u + step * e) - measure.cost(u - step * e)) / (2 * step) for e in np.eye(u.size)])
    scale = np.max(np.abs(numeric))
    assert scale > 0
    np.testing.assert_allclose(gradient, numeric, rtol=1e-5, atol=1e-6 * scale)
    # exact Hessian against a central difference of the CasADi gradient
    hessian = np.asarray(objective.hessian(u), dtype=float)
    numeric_h = np.column_stack(
        [
            (
                np.asarray(objective.cost_and_gradient(u + step * e)[1]).ravel()
                - np.asarray(objective.cost_and_gradient(u - step * e)[1]).ravel()
            )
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
    re, im = p.model_spectrum_parts(p.complete_values(values))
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
    assert ErrorMeasure(p).values_misfit_rms_mm(values) ** 2 == pytest.approx(expected, rel=1e-10)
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
    exact = ErrorMeasure(problem(smoothing_width_rad_per_m=None)).values_misfit_rms_mm(values)
    differences = []
    for width in (3e-2, 1e-2, 1e-3, 1e-4, 1e-6):
        smoothed = ErrorMeasure(problem(smoothing_width_rad_per_m=width)).values_misfit_rms_mm(values)
        differences.append(abs(smoothed - exact))
    assert all(a >= b for a, b in zip(differences[:-1], differences[1:])), differences
    assert differences[0] > 1e-4 * exact  # the default-size width does change the model
    assert differences[-1] < 1e-9 * exact
    # and the spectra converge bin by bin (the forward model itself)
    p_exact = problem(smoothing_width_rad_per_m=None)
    p_tiny = problem(smoothing_width_rad_per_m=1e-7)
    z_exact = np.array(p_exact.model_spectrum_parts(p_exact.complete_values(values)))
    z_tiny = np.array(p_tiny.model_spectrum_parts(p_tiny.complete_values(values)))
    np.testing.assert_allclose(z_tiny, z_exact, rtol=1e-8, atol=1e-12 * np.max(np.abs(z_exact)))


def test_band_and_resolution_errors():
    milepost, x1, trolley, speed = arrays(samples=200)
    with pytest.raises(ValueError, match="bins of a"):
        CalibrationProblem.from_arrays(
            milepost,
            x1,
            trolley,
            speed,
            stretch_m=(100.0, 120.0),
            band_m=(30.0, 40.0),
            window_margin_m=0,
            vehicle=table3_vehicle(),
        )
    bad = trolley.copy()
    bad[50] = np.nan
    with pytest.raises(ValueError, match="trolley_z_m is not finite at milepost 112.50"):
        CalibrationProblem.from_arrays(
            milepost, x1, bad, speed, stretch_m=(100.0, 140.0), window_margin_m=0, vehicle=table3_vehicle()
        )
    # NaN of X1 in the margin shortens the window; NaN of the trolley there does not (its fit is on the stretch)
    gap = x1.copy()
    gap[50] = np.nan
    p = CalibrationProblem.from_arrays(
        milepost,
        gap,
        trolley,
        speed,
        stretch_m=(120.0, 140.0),
        window_margin_m=20.0,
        band_m=(3.0, 15.0),
        vehicle=table3_vehicle(),
    )
    assert p.window_m[0] == pytest.approx(112.75)
    p = CalibrationProblem.from_arrays(
        milepost,
        x1,
        bad,
        speed,
        stretch_m=(120.0, 140.0),
        window_margin_m=20.0,
        band_m=(3.0, 15.0),
        vehicle=table3_vehicle(),
    )
    assert p.window_m[0] == pytest.approx(100.0)


def test_stretch_band_operator_is_the_band_pass_of_the_profile_less_its_long_waves():
    """G = band-pass of the profile less its least-squares polynomial of degree ceil(2 L / 70 m) (5 on 156.5 m)."""
    from trackcal.calib.windows import long_wave_degree, stretch_band_operator
    from trackcal.model.bands import WavelengthBand, bandpass

    rng = np.random.default_rng(11)
    profile = german_profile(156.5, 0.25, rng)[:626] + 0.002 * np.linspace(0, 1, 626)
    x = np.linspace(-1.0, 1.0, profile.size)
    assert long_wave_degree(626 * 0.25, 70.0) == 5
    assert long_wave_degree(20.0, 70.0) == 1  # a short survey keeps at least the line out
    smooth = np.polynomial.legendre.legval(x, np.polynomial.legendre.legfit(x, profile, 5))
    expected = bandpass(profile - smooth, 0.25, WavelengthBand("D1+D2", 3.0, 70.0))
    np.testing.assert_allclose(
        stretch_band_operator(profile.size, 0.25, (3.0, 70.0)) @ profile, expected, atol=1e-10 * np.abs(expected).max()
    )


def test_stretch_band_operator_removes_waves_longer_than_the_band():
    """D3 waves of 120-250 m on a 156.5 m survey:
    under 10 % of their amplitude left, and under 60 % of what the line's removal
    left (0.14-0.19 of 120-250 m waves); D1 waves pass and a 40 m D2 wave keeps 90 % (measured when G changed)."""
    from trackcal.calib.windows import stretch_band_operator

    s = np.arange(626) * 0.25
    operator = stretch_band_operator(s.size, 0.25, (3.0, 70.0))
    centred = np.linspace(-1.0, 1.0, s.size)
    line = np.vander(centred, 2)
    without_line = np.eye(s.size) - line @ np.linalg.pinv(line)

    def left(matrix, wavelength_m):
        waves = [np.sin(2 * np.pi * s / wavelength_m + phase) for phase in np.linspace(0, np.pi, 5)]
        return max(np.std(matrix @ wave) / np.std(wave) for wave in waves)

    from trackcal.model.bands import WavelengthBand, bandpass

    def line_removed_band_pass(wave):
        return bandpass(without_line @ wave, 0.25, WavelengthBand("D1+D2", 3.0, 70.0))

    for wavelength in (120.0, 150.0, 250.0):
        ours = left(operator, wavelength)
        waves = [np.sin(2 * np.pi * s / wavelength + phase) for phase in np.linspace(0, np.pi, 5)]
        before = max(np.std(line_removed_band_pass(wave)) / np.std(wave) for wave in waves)
        assert ours < 0.10 and ours < 0.6 * before, (wavelength, ours, before)
    assert left(operator, 10.0) > 0.99 and left(operator, 40.0) > 0.9


def test_survey_shorter_than_the_window_gives_the_misfit_of_the_band_passed_stretch():
    """Where the trolley covers only the stretch, the cost is ||G (model on the stretch - survey)||^2 up to a constant.

    G: the least-squares Legendre polynomial of degree ceil(2 L / 70 m) removed, then the mirrored band-pass, on the
    stretch alone (trackcal.model.bands.bandpass); the model on the stretch: the inverse
    rfft of its band spectrum over the whole window (numpy's irfft).
    """
    from trackcal.calib.windows import long_wave_degree
    from trackcal.model.bands import WavelengthBand, bandpass

    milepost, x1, trolley, speed = arrays()
    stretch = (200.0, 356.5)
    surveyed = trolley.copy()
    surveyed[(milepost < stretch[0] - 1.0) | (milepost > stretch[1] + 1.0)] = np.nan
    p = CalibrationProblem.from_arrays(
        milepost,
        x1,
        surveyed,
        speed,
        stretch_m=stretch,
        window_margin_m=60.0,
        variant="sensor",
        vehicle=table3_vehicle(),
        initial=start_values("sensor", "right"),
    )
    assert p.window_m[1] - p.window_m[0] > stretch[1] - stretch[0] + 100.0  # X1's context, not the survey's extent
    window = p.window_milepost_m()
    on_stretch = p.mask
    survey = trolley[np.searchsorted(milepost, window[on_stretch])]
    band = WavelengthBand("band", *p.band_m)
    x = np.arange(on_stretch.sum())

    def direct_cost(values):
        re, im = p.model_spectrum_parts(p.complete_values(values))
        model = p._synthesise(re + 1j * im)[on_stretch]
        difference = model - survey
        centred = np.linspace(-1.0, 1.0, x.size)
        degree = long_wave_degree(x.size * p.spacing_m, p.band_m[1])
        difference = difference - np.polynomial.legendre.legval(
            centred, np.polynomial.legendre.legfit(centred, difference, degree)
        )
        return np.mean((1000.0 * bandpass(difference, p.spacing_m, band)) ** 2)

    samples = [
        {},
        {"gain": 1.2},
        {"gain": 0.8, "sensor_corner_hz": 0.3},
        {"position_offset_m": 1.5, "c2_N_s_per_m": 60000.0},
    ]
    ours = [ErrorMeasure(p).values_misfit_rms_mm(v) ** 2 for v in samples]
    direct = [direct_cost(v) for v in samples]
    constant = direct[0] - ours[0]
    assert constant >= -1e-9
    np.testing.assert_allclose(np.array(ours) + constant, direct, rtol=1e-6)


def pass_problem(seed, speed_scale, margin, offset_shift=0):
    """A pass of the same rail at another speed: the same trolley, X1 its own (another seed's noise)."""
    milepost, x1, trolley, speed = arrays()
    rng = np.random.default_rng(seed)
    x1 = np.roll(x1, offset_shift) + 0.05 * np.std(x1) * rng.standard_normal(x1.size)
    return CalibrationProblem.from_arrays(
        milepost,
        x1,
        trolley,
        speed * speed_scale,
        stretch_m=(200.0, 356.5),
        window_margin_m=margin,
        variant="sensor",
        vehicle=table3_vehicle(),
        initial=start_values("sensor", "right"),
        fit_offset=True,
    )


@pytest.mark.parametrize("margin", [0.0, 40.0], ids=["parseval", "spatial"])
def test_pooled_problem_of_one_pass_is_that_pass(margin):
    single = pass_problem(1, 1.0, margin)
    pooled_problem = pooled([single])
    values = {"gain": 1.1, "sensor_corner_hz": 0.4, "position_offset_m": 0.6}
    assert ErrorMeasure(pooled_problem).values_misfit_rms_mm(values) == pytest.approx(
        ErrorMeasure(single).values_misfit_rms_mm(values), rel=1e-10
    )
    assert pooled_problem.effective_residual_count == pytest.approx(single.effective_residual_count)


def test_pooled_misfit_is_the_mean_of_the_passes_mean_squares_each_with_its_offset():
    passes = [
        pass_problem(1, 1.0, 0.0),
        pass_problem(2, 0.7, 40.0, offset_shift=4),
        pass_problem(3, 1.4, 60.0, offset_shift=-2),
    ]
    pooled_problem = pooled(passes)
    assert pooled_problem.free.count("position_offset_m") == 1 and "position_offset_m_pass3" in pooled_problem.free
    chain = {"gain": 0.9, "sensor_corner_hz": 0.35, "c2_N_s_per_m": 40000.0}
    offsets = [0.3, -1.0, 0.5]
    names = ["position_offset_m", "position_offset_m_pass2", "position_offset_m_pass3"]
    expected = np.mean(
        [ErrorMeasure(p).values_misfit_rms_mm({**chain, "position_offset_m": o}) ** 2 for p, o in zip(passes, offsets)]
    )
    assert ErrorMeasure(pooled_problem).values_misfit_rms_mm(
        {**chain, **dict(zip(names, offsets))}
    ) ** 2 == pytest.approx(expected, rel=1e-10)
    with pytest.raises(ValueError, match="no one profile"):
        pooled_problem.profiles()


def test_pooled_casadi_gradient_equals_central_difference_of_numpy_model():
    pooled_problem = pooled([pass_problem(1, 1.0, 40.0), pass_problem(2, 0.6, 40.0, offset_shift=3)])
    objective = build_objective(pooled_problem)
    rng = np.random.default_rng(5)
    lower, upper = pooled_problem.vector_bounds()
    u0 = pooled_problem.encode()
    u = np.clip(u0 + 0.05 * rng.standard_normal(u0.size) * np.minimum(1.0, upper - lower), lower, upper)
    f, gradient = objective.cost_and_gradient(u)
    measure = ErrorMeasure(pooled_problem)
    assert float(f) == pytest.approx(measure.cost(u), rel=1e-10)
    step = 1e-6
    numeric = np.array([(measure.cost(u + step * e) - measure.cost(u - step * e)) / (2 * step) for e in np.eye(u.size)])
    np.testing.assert_allclose(
        np.asarray(gradient, dtype=float).ravel(), numeric, rtol=1e-4, atol=1e-6 * np.max(np.abs(numeric))
    )


def test_sparse_dm_is_the_matrix_with_its_sparsity():
    import casadi as ca
    from scipy.sparse import csc_matrix

    rng = np.random.default_rng(7)
    dense = np.triu(rng.standard_normal((40, 30)))
    dense[rng.random(dense.shape) < 0.3] = 0.0
    converted = sparse_dm(csc_matrix(dense))
    # exact: values copied, not computed
    assert np.array_equal(np.array(converted), dense)
    assert converted.nnz() == np.count_nonzero(dense)
    assert converted.sparsity() == ca.DM(csc_matrix(dense)).sparsity()
