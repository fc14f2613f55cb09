"""Calibration on a simulated run whose truth is not the fitted model.

Truth: random rails (German low-disturbance spectrum) run over in the time
domain by the quarter-bogie at 9-15 m/s, axle-box displacement through a
causal second-order Butterworth high-pass at 0.4 Hz (neither variant has
that shape), sixth-degree baseline, GPS offset 1 m, noise. Calibrated on
300-456.5 m; validated on three windows that do not overlap it (and lie at
other speeds).
"""

import numpy as np
import pytest

from trackcal.calib.error_measure import ErrorMeasure
from trackcal.calib.generalisation import holdout_errors, validation_errors
from trackcal.calib.identifiability import analyse
from trackcal.calib.optimise import calibrate
from trackcal.calib.problem import CalibrationProblem
from trackcal.calib.synthetic import simulate_run
from trackcal.io.paramfile import table3_vehicle
from trackcal.io.paramfile import start_values

STRETCH = (300.0, 456.5)
VALIDATION = [(600.0, 756.5), (850.0, 1006.5), (1100.0, 1256.5)]
RAILS = ("right", "left")  # right first: the order of the printed figures


@pytest.fixture(scope="module")
def run():
    return simulate_run(
        length_m=1400.0,
        speed_m_per_s=lambda s: 12.0 + 3.0 * np.sin(2 * np.pi * s / 1400.0),
        seed=5,
        sensor_order=2,
        sensor_corner_hz=0.4,
        position_offset_m=1.0,
        vehicle=table3_vehicle(),
    )


def problems(run, variant):
    return {
        rail: CalibrationProblem.from_arrays(
            run.milepost_m,
            run.displacement_m[rail],
            run.trolley_z_m[rail],
            run.speed_m_per_s,
            rail=rail,
            stretch_m=STRETCH,
            variant=variant,
            vehicle=table3_vehicle(),
            initial=start_values(variant, rail),
        )
        for rail in RAILS
    }


@pytest.fixture(scope="module")
def fitted(run):
    out = {}
    for variant in ("paper", "sensor"):
        ps = problems(run, variant)
        out[variant] = (ps, calibrate(ps, method="hybrid", seed=0, trials=150))
    return out


def test_windows_do_not_overlap_the_stretch():
    for start, end in VALIDATION:
        assert start >= STRETCH[1] + 100.0  # beyond the 100 m context of the FFT window too


def test_calibrated_paper_model_beats_table2_on_validation_windows(fitted):
    ps, result = fitted["paper"]
    for rail in RAILS:
        calibrated = validation_errors(ps[rail], result[rail].values, VALIDATION)
        table2 = validation_errors(ps[rail], {}, VALIDATION)  # start values: Table 2 + Table 3
        for window in VALIDATION:
            assert calibrated[window] < table2[window], (rail, window, calibrated[window], table2[window])
        assert result[rail].misfit_rms_mm < ErrorMeasure(ps[rail]).misfit_rms_mm()  # and on the stretch


def test_sensor_variant_generalises_better_than_the_paper_model(fitted):
    paper_ps, paper = fitted["paper"]
    sensor_ps, sensor = fitted["sensor"]
    for rail in RAILS:
        paper_errors = validation_errors(paper_ps[rail], paper[rail].values, VALIDATION)
        sensor_errors = validation_errors(sensor_ps[rail], sensor[rail].values, VALIDATION)
        for window in VALIDATION:
            assert sensor_errors[window] < 0.5 * paper_errors[window], (
                rail,
                window,
                sensor_errors[window],
                paper_errors[window],
            )
        # the physical offset is found (truth 1.0 m), which the paper model cannot express
        assert sensor[rail].values["position_offset_m"] == pytest.approx(1.0, abs=0.5)


def test_holdout_error_beside_calibration_error(fitted):
    for variant in ("paper", "sensor"):
        ps, _ = fitted[variant]
        errors = holdout_errors(ps["right"], fraction=0.25, local_starts=1)
        assert np.isfinite(errors.calibration_rms_mm) and np.isfinite(errors.holdout_rms_mm)
        if variant == "sensor":
            sensor_holdout = errors.holdout_rms_mm
        else:
            paper_holdout = errors.holdout_rms_mm
    assert sensor_holdout < paper_holdout


def test_identifiability_says_what_the_stretch_cannot_determine(fitted):
    ps, result = fitted["paper"]
    problem = ps["right"].with_free(("k_c_rad_per_m", "gain_2", "k1_N_per_m"), result["right"].values)
    local = calibrate(problem, method="casadi", seed=0, local_starts=1)["right"]
    report = analyse(problem, local, profile=("k1_N_per_m",))
    # kC = 0.063 rad/m (100 m) lies below the 3-70 m band (0.090 rad/m): no bin sees it
    assert report.levels["k_c_rad_per_m"] == "not identifiable"
    # only the 0.02 rad/m smoothing tail reaches the first band bin
    assert report.sensitivities_mm["k_c_rad_per_m"] < 1e-2 * report.sensitivities_mm["gain_2"]
    assert report.levels["gain_2"] == "identifiable"
    profile = report.profiles["k1_N_per_m"]
    assert profile.cost_profile.shape == (9,) and np.all(profile.cost_profile >= profile.cost_optimum * (1 - 1e-6))
    assert "k1_N_per_m is" in report.verdicts["k1_N_per_m"] and "factor of 4" in report.verdicts["k1_N_per_m"]
    assert report.levels["k1_N_per_m"] in ("identifiable", "weakly identifiable", "not identifiable")
    sensor_ps, sensor = fitted["sensor"]
    sensor_report = analyse(sensor_ps["right"], sensor["right"])
    assert sensor_report.levels["gain"] == "identifiable"
    assert sensor_report.levels["position_offset_m"] == "identifiable"
    # the Butterworth truth has complex poles: the fit pushes the two real corners
    # together (ratio at its bound 1), where they can no longer be told apart
    assert sensor["right"].values["second_corner_ratio"] > 0.99
    pairs = {(a, b) for a, b, _ in sensor_report.strongly_correlated(0.99)}
    assert ("sensor_corner_hz", "second_corner_ratio") in pairs
    assert set(sensor_report.profiles) == {"k1_N_per_m", "c2_N_s_per_m"}


def test_a_survey_of_the_stretch_alone_calibrates_with_the_context_of_the_axle_box_signal(run):
    """The trolley covers only the stretch (the paper's case): X1 still gives the FFT window its 100 m of context.

    Against the same survey with the window cut to it (no context, the
    correction wraps around its ends), the validation errors on the full
    truth fall; the offset is found either way (truth 1.0 m).
    """

    def survey_only(margin):
        out = {}
        for rail in RAILS:
            trolley = run.trolley_z_m[rail].copy()
            trolley[(run.milepost_m < STRETCH[0] - 1.0) | (run.milepost_m > STRETCH[1] + 1.0)] = np.nan
            out[rail] = CalibrationProblem.from_arrays(
                run.milepost_m,
                run.displacement_m[rail],
                trolley,
                run.speed_m_per_s,
                rail=rail,
                stretch_m=STRETCH,
                variant="sensor",
                vehicle=table3_vehicle(),
                initial=start_values("sensor", rail),
                window_margin_m=margin,
            )
        return out

    full = problems(run, "sensor")
    errors = {}
    for label, margin in (("context", 100.0), ("cut", 0.0)):
        ps = survey_only(margin)
        result = calibrate(ps, method="hybrid", seed=0, trials=150)
        errors[label] = [
            e for rail in RAILS for e in validation_errors(full[rail], result[rail].values, VALIDATION).values()
        ]
        for rail in RAILS:
            assert result[rail].values["position_offset_m"] == pytest.approx(1.0, abs=0.5)
        if label == "context":
            assert all(p.window_m[1] - p.window_m[0] > 300.0 for p in ps.values())
    # measured: 0.36 mm against 0.45 mm mean over 2 rails x 3 windows
    assert np.mean(errors["context"]) < 0.9 * np.mean(errors["cut"]), errors
