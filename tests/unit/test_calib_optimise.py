"""Optimisers: recovery of known parameters, frozen parameters, seeds, storage, one result type."""

import numpy as np
import pytest

from trackcal.calib.error_measure import ErrorMeasure
from trackcal.calib.identifiability import analyse
from trackcal.calib.optimise import calibrate
from trackcal.calib.problem import CalibrationProblem
from trackcal.calib.result import CalibrationResult, RailResult
from trackcal.calib.synthetic import simulate_model_pair
from tests.helpers.calibration import TRUTH
from trackcal.io.paramfile import table3_vehicle
from trackcal.io.paramfile import start_values


def model_problem(noise_mm, seed=3, truth=TRUTH, variant="paper", **options):
    """Data made by the very model being fitted (window = stretch, no detrend/taper)."""
    options = {**options, "initial": start_values(variant, "right", options.get("initial"))}
    milepost, x1, trolley = simulate_model_pair(variant, truth, noise_mm=noise_mm, seed=seed, vehicle=table3_vehicle())
    return CalibrationProblem.from_arrays(
        milepost,
        x1,
        trolley,
        14.0,
        stretch_m=(milepost[0], milepost[-1] + 0.25),
        window_margin_m=0.0,
        detrend=False,
        taper=False,
        variant=variant,
        vehicle=table3_vehicle(),
        **options,
    )


def test_known_parameters_are_recovered_noise_free():
    p = model_problem(0.0)
    result = calibrate(p, method="casadi", seed=0)["right"]  # starts at Table 2, far from the truth
    assert result.misfit_rms_mm < 1e-6
    for name in p.free:
        assert result.values[name] == pytest.approx(TRUTH[name], rel=1e-5), name


def test_known_parameters_are_recovered_within_their_standard_errors():
    # 0.02 mm of white noise on the trolley (signal about 2 mm RMS). Stated tolerances:
    # breakpoints and gains 2 %, cut-off 1 %, a and b 0.15, k1 and c2 20 %; and every
    # estimate within 4 of its own Gauss-Newton standard errors.
    tolerances = {
        "k_d_rad_per_m": 0.02,
        "k_e_rad_per_m": 0.02,
        "gain_2": 0.02,
        "gain_3": 0.02,
        "phase_cutoff_rad_per_m": 0.01,
        "k1_N_per_m": 0.2,
        "c2_N_s_per_m": 0.2,
    }
    p = model_problem(0.02)
    result = calibrate(p, method="casadi", seed=0)["right"]
    report = analyse(p, result, reoptimise=False)
    for name in p.free:
        error = result.values[name] - TRUTH[name]
        if name in ("phase_slope_m", "phase_offset_rad"):
            assert abs(error) < 0.15, name
        else:
            assert abs(error) < tolerances[name] * abs(TRUTH[name]), name
        assert abs(error) < 4 * report.standard_errors[name], (name, error, report.standard_errors[name])
        assert report.levels[name] == "identifiable"


def test_sensor_variant_recovers_corners_gain_and_offset():
    truth = {
        "sensor_corner_hz": 0.35,
        "second_corner_ratio": 0.4,
        "gain": 0.9,
        "k1_N_per_m": 1.55e7,
        "c2_N_s_per_m": 3.0e4,
        "position_offset_m": 1.3,
    }
    p = model_problem(0.0, truth=truth, variant="sensor", fit_offset=True)
    result = calibrate(p, method="casadi", seed=0)["right"]
    for name in ("sensor_corner_hz", "second_corner_ratio", "gain", "position_offset_m", "k1_N_per_m", "c2_N_s_per_m"):
        assert result.values[name] == pytest.approx(truth[name], rel=1e-5), name


@pytest.mark.parametrize("method", ["hybrid", "optuna", "casadi", "scipy"])
def test_frozen_parameters_stay_frozen_and_every_method_returns_the_same_type(method):
    free = ("gain_2", "gain_3", "k_e_rad_per_m")
    p = model_problem(
        0.0,
        free=free,
        initial={"k_d_rad_per_m": 0.35, "phase_cutoff_rad_per_m": 1.2, "phase_slope_m": 0.5, "phase_offset_rad": 0.8},
    )
    result = calibrate(p, method=method, seed=1, trials=60, local_starts=2)
    assert isinstance(result, CalibrationResult) and result.method == method and result.seed == 1
    rail = result["right"]
    assert isinstance(rail, RailResult)
    start = p.parameterisation.initial_values()
    for name, value in rail.values.items():
        if name not in free:
            assert value == start[name], name  # exactly, not approximately
    assert rail.free == tuple(n for n in p.parameterisation.names if n in free)
    assert rail.evaluations > 0 and rail.wall_time_s > 0 and rail.history.shape[1] == 2
    assert np.isfinite(rail.gradient_norm) and rail.cost == pytest.approx(rail.misfit_rms_mm**2, rel=1e-9)
    assert rail.cost <= ErrorMeasure(p).cost(p.parameterisation.from_values({})) + 1e-12
    if method in ("hybrid", "casadi"):
        assert rail.gradient_norm < 1e-5


def test_optuna_stage_is_reproducible_with_its_seed_and_uses_storage(tmp_path):
    p = model_problem(0.0)
    a = calibrate(p, method="optuna", trials=40, seed=7, sampler="tpe")["right"]
    b = calibrate(p, method="optuna", trials=40, seed=7, sampler="tpe")["right"]
    c = calibrate(p, method="optuna", trials=40, seed=8, sampler="tpe")["right"]
    assert a.values == b.values and a.cost == b.cost
    assert c.values != a.values
    journal = tmp_path / "study.log"
    d = calibrate(p, method="optuna", trials=40, seed=7, sampler="tpe", storage=str(journal), study_name="s")["right"]
    assert journal.stat().st_size > 0
    assert d.values == a.values
    import optuna
    from optuna.storages.journal import JournalFileBackend

    study = optuna.load_study(
        study_name="s-right", storage=optuna.storages.JournalStorage(JournalFileBackend(str(journal)))
    )
    assert len(study.trials) == 40


def test_unknown_method_or_sampler_suggests():
    p = model_problem(0.0)
    with pytest.raises(ValueError, match="did you mean 'hybrid'"):
        calibrate(p, method="hybird")
    with pytest.raises(ValueError, match="did you mean 'cmaes'"):
        calibrate(p, method="optuna", sampler="cmaess", trials=2)


def test_lower_bound_pruner_never_prunes_a_trial_that_could_have_won():
    import optuna

    from trackcal.calib.optimise import LowerBoundPruner, _values_from_trial, global_search

    p = model_problem(0.0)
    outcome = global_search(p, trials=80, seed=0, sampler="tpe", pruner=LowerBoundPruner(), chunks=5)
    assert outcome.pruned > 0
    best = outcome.ranked_costs[0]
    for trial in outcome.study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.PRUNED,)):
        full = ErrorMeasure(p).cost(
            p.parameterisation.from_values(_values_from_trial(p.parameterisation, trial.params))
        )
        assert full >= best
        assert full >= max(trial.intermediate_values.values()) * (1 - 1e-12)  # partial sums are lower bounds


def test_kfold_and_holdout_on_model_data_generalise_exactly():
    from trackcal.calib.generalisation import holdout_errors, kfold_errors

    p = model_problem(
        0.0,
        free=("gain_2", "gain_3", "k_e_rad_per_m"),
        initial={
            "k_d_rad_per_m": 0.35,
            "phase_cutoff_rad_per_m": 1.2,
            "phase_slope_m": 0.5,
            "phase_offset_rad": 0.8,
            "k1_N_per_m": 2.0e7,
            "c2_N_s_per_m": 4.0e4,
        },
    )
    folds = kfold_errors(p, folds=3, local_starts=1)
    assert len(folds.folds) == 3
    # the generating model fitted on two thirds reproduces the third it never saw
    assert folds.holdout_rms_mm < 1e-5 and folds.calibration_rms_mm < 1e-5
    for values in folds.values:
        assert values["gain_2"] == pytest.approx(TRUTH["gain_2"], rel=1e-5)
    split = holdout_errors(p, fraction=0.3, where="start", local_starts=1)
    assert split.holdout_rms_mm < 1e-5
