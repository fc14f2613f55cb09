"""The passes' consistency over the line (calib.consistency) and the joint problem, against simulated passes.

The passes are time-domain simulations (calib.synthetic.simulate_run: the
quarter-bogie through lsim, a causal first-order sensor high-pass, a
polynomial baseline, noise), not the fitted model; one track, three speeds.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from trackcal.calib.error_measure import ErrorMeasure
from trackcal.calib.consistency import LineConsistency, PassDisplacement, consistency_blocks, register_lag_m
from trackcal.calib.optimise import calibrate
from trackcal.calib.parameterisation import Parameterisation, Prior
from trackcal.calib.pooling import joint
from trackcal.calib.problem import CalibrationProblem
from trackcal.calib.synthetic import simulate_run
from trackcal.calib.uncertainty import chain_uncertainty, refit_with_misfit_noise
from trackcal.calib.windows import stretch_band_operator
from trackcal.io.paramfile import table3_vehicle
from trackcal.model.ops import NUMPY
from trackcal.model.bands import WavelengthBand, bandpass
from trackcal.model.variants import apply_variant

VEHICLE = table3_vehicle()
SPEEDS = (9.0, 13.0, 17.0)
STRETCH = (600.0, 756.5)
FREE = ("sensor_corner_hz", "second_corner_ratio", "gain")
TRUTH = {"sensor_corner_hz": 0.5, "second_corner_ratio": 0.0, "gain": 1.0}


@pytest.fixture(scope="module")
def runs():
    # one seed: one track for every pass (and noise of the same draws, at other speeds)
    return [
        simulate_run(
            length_m=2000.0,
            speed_m_per_s=v,
            vehicle=VEHICLE,
            sensor_corner_hz=0.5,
            sensor_order=1,
            seed=5,
            rails=("right",),
        )
        for v in SPEEDS
    ]


def survey_problem(run, stretch=STRETCH, **options):
    inside = (run.milepost_m >= stretch[0]) & (run.milepost_m < stretch[1])
    trolley = np.where(inside, run.trolley_z_m["right"], np.nan)
    return CalibrationProblem.from_arrays(
        run.milepost_m,
        run.displacement_m["right"],
        trolley,
        run.speed_m_per_s,
        rail="right",
        stretch_m=stretch,
        vehicle=VEHICLE,
        free=FREE,
        fit_offset=False,
        **options,
    )


def passes_of(runs, reverse_second=False):
    out = []
    for number, run in enumerate(runs):
        out.append(
            PassDisplacement(
                f"p{number}",
                run.milepost_m,
                run.displacement_m["right"],
                run.speed_m_per_s,
                np.zeros(run.milepost_m.size, dtype=int),
                1,
            )
        )
    return out


def chain_error(values) -> float:
    """RMS of |F_est / F_true - 1| over 3-70 m at 30, 45 and 60 km/h (the chain's relative error)."""
    k = 2 * np.pi / np.geomspace(70.0, 3.0, 200)
    errors = []
    for speed in (30 / 3.6, 45 / 3.6, 60 / 3.6):
        estimate = apply_variant(np.ones(k.size, dtype=complex), k, speed, "sensor", values, VEHICLE, None)
        truth = apply_variant(np.ones(k.size, dtype=complex), k, speed, "sensor", TRUTH, VEHICLE, None)
        errors.append(np.abs(estimate / truth - 1.0))
    return float(np.sqrt(np.mean(np.concatenate(errors) ** 2)))


def joint_problem(runs, **options):
    survey = survey_problem(runs[0], **options)
    blocks = consistency_blocks(passes_of(runs), band_m=(3.0, 70.0))
    consistency = LineConsistency.from_blocks(blocks, survey_samples=survey.misfit_sample_count)
    consistency = consistency.reregistered(
        survey.parameterisation.initial_values(), survey.variant, VEHICLE, survey.smoothing_width_rad_per_m
    )
    return joint([survey], [0], consistency)


def test_register_lag_finds_a_known_shift():
    rng = np.random.default_rng(3)
    spacing = 0.25
    signal = np.convolve(rng.normal(size=3000), np.hanning(40), mode="same")
    shifted = np.interp(np.arange(3000) * spacing - 1.3, np.arange(3000) * spacing, signal)  # a feature 1.3 m further
    lag, r = register_lag_m(signal[200:2800], shifted[200:2800], spacing, (3.0, 25.0))
    assert lag == pytest.approx(1.3, abs=0.05) and r > 0.95


def test_blocks_cover_the_common_track_and_leave_out_a_standstill(runs):
    passes = passes_of(runs)
    blocks = consistency_blocks(passes, band_m=(3.0, 70.0), block_length_m=300.0)
    covered = sum(b.length_m for b in blocks)
    assert covered > 0.9 * 2000.0 - 300.0 and all(len(b.passes) == 3 for b in blocks)
    # a pass that varies its speed by 30 % on a block is left out there
    varying = PassDisplacement(
        "slow",
        passes[0].milepost_m,
        passes[0].displacement_m,
        passes[0].speed_m_per_s * (1 + 0.3 * np.sin(passes[0].milepost_m / 40.0)),
        passes[0].segment_id,
        1,
    )
    blocks = consistency_blocks([varying, *passes[1:]], band_m=(3.0, 70.0))
    assert all(0 not in [p.pass_index for p in b.passes] for b in blocks)


def _milepost_spectra(block, values, problem):
    spectra = []
    for item in block.passes:
        z = apply_variant(
            item.spectrum,
            block.wavenumber_rad_per_m,
            item.speed_m_per_s,
            "sensor",
            values,
            VEHICLE,
            problem.smoothing_width_rad_per_m,
        )
        spectra.append(z * np.exp(1j * block.wavenumber_rad_per_m * item.lag_m))
    return np.array(spectra)


def test_the_consistency_term_is_the_relative_deviation_of_the_passes_per_bin(runs):
    """The residuals against a direct computation away from the start: spectra turned to mileposts, the mean removed,
    each bin's deviation over its own power, weighted by the bin's share of the block's power at the start."""
    problem = joint_problem(runs)
    c = problem.consistency
    start = problem.parameterisation.initial_values()
    values = dict(start, sensor_corner_hz=0.8 * start["sensor_corner_hz"], gain=1.3)
    residual = c.residuals(values, problem.variant, VEHICLE, problem.smoothing_width_rad_per_m, NUMPY)
    total = 0.0
    for number, block in enumerate(c.blocks):
        w = block.bin_weight
        at_start = np.sum(w * np.abs(_milepost_spectra(block, start, problem)) ** 2, axis=0)
        share = at_start / at_start.sum()
        spectra = _milepost_spectra(block, values, problem)
        deviation = spectra - spectra.mean(axis=0)
        total += c.block_scale[number] * np.sum(
            share * np.sum(w * np.abs(deviation) ** 2, axis=0) / np.sum(w * np.abs(spectra) ** 2, axis=0)
        )
    assert float(residual @ residual) == pytest.approx(total, rel=1e-9)
    # the gain scales every pass alike: the term does not see it
    again = c.residuals(dict(values, gain=2.5), problem.variant, VEHICLE, problem.smoothing_width_rad_per_m, NUMPY)
    assert float(again @ again) == pytest.approx(float(residual @ residual), rel=1e-9)


def test_a_factor_common_to_every_pass_at_each_wavenumber_leaves_the_term_unchanged(runs):
    """Whatever acts on every pass alike in wavenumber
    (a chain that turned down the long waves on every pass, the track)
    is not a disagreement between the passes: scaling every pass's spectrum by the same f(k) changes nothing."""
    problem = joint_problem(runs)
    c = problem.consistency
    values = problem.parameterisation.initial_values()
    k = c.wavenumber_rad_per_m
    factor = 0.2 + 1.5 * (k / k.max()) ** 2  # long waves turned down five-fold, short ones up
    scaled = replace(c, spectrum=c.spectrum * factor)
    first = c.residuals(values, problem.variant, VEHICLE, problem.smoothing_width_rad_per_m, NUMPY)
    second = scaled.residuals(values, problem.variant, VEHICLE, problem.smoothing_width_rad_per_m, NUMPY)
    assert float(second @ second) == pytest.approx(float(first @ first), rel=1e-9)


def test_the_casadi_consistency_term_is_the_numpy_one(runs):
    import casadi as ca

    from trackcal.model.ops import casadi_ops

    problem = joint_problem(runs)
    c = problem.consistency
    start = problem.parameterisation.initial_values()
    values = dict(start, sensor_corner_hz=0.7 * start["sensor_corner_hz"], gain=0.9)
    expected = c.residuals(values, problem.variant, VEHICLE, problem.smoothing_width_rad_per_m, NUMPY)
    symbolic = c.residuals(
        {key: ca.DM(value) for key, value in values.items()},
        problem.variant,
        VEHICLE,
        problem.smoothing_width_rad_per_m,
        casadi_ops(),
    )
    np.testing.assert_allclose(
        np.array(ca.evalf(symbolic)).ravel(), expected, rtol=1e-9, atol=1e-12 * np.abs(expected).max()
    )


def shape_error(values) -> float:
    """:func:`chain_error` after the best single gain factor: how wrong the chain's shape (corner, phase) is."""
    k = 2 * np.pi / np.geomspace(70.0, 3.0, 200)
    ratios = []
    for speed in (30 / 3.6, 45 / 3.6, 60 / 3.6):
        estimate = apply_variant(np.ones(k.size, dtype=complex), k, speed, "sensor", values, VEHICLE, None)
        truth = apply_variant(np.ones(k.size, dtype=complex), k, speed, "sensor", TRUTH, VEHICLE, None)
        ratios.append(estimate / truth)
    ratio = np.concatenate(ratios)
    gain = np.vdot(ratio, np.ones_like(ratio)).real / np.vdot(ratio, ratio).real
    return float(np.sqrt(np.mean(np.abs(gain * ratio - 1.0) ** 2)))


def with_long_wave_noise(runs, share: float):
    """Each pass with its own noise on X1 in 25-70 m (D2), ``share`` of X1's D2 standard deviation: what a sensor's
    drift leaves after double integration, independent between passes."""
    band = WavelengthBand("D2", 25.0, 70.0)
    noisy = []
    for number, run in enumerate(runs):
        x1 = run.displacement_m["right"]
        noise = bandpass(np.random.default_rng(100 + number).standard_normal(x1.size), 0.25, band)
        noise *= share * np.std(bandpass(x1 - x1.mean(), 0.25, band)) / np.std(noise)
        noisy.append(replace(run, displacement_m={"right": x1 + noise}))
    return noisy


def test_both_recover_a_clean_sensor_and_the_line_fixes_the_shape_where_the_stretch_is_noisy(runs):
    """Three passes at 9-17 m/s, a survey of 156.5 m.

    Clean X1 (0.02 mm white noise): the stretch alone and the line both recover the chain within 1 % (seen 0.003 and
    0.007). With each pass's X1 carrying its own D2 noise of 30 % of its D2 signal, the stretch alone trades the corner
    against the noise (0.43 Hz for 0.5) and the line does not (0.51 Hz): the chain's shape error is at least 2.5x
    smaller with the line (seen 0.061 against 0.013). Its gain is still the survey's, shrunk by the noise on the
    stretch (0.87; the stretch alone 0.99, its corner compensating): only the survey fixes the gain."""
    single = calibrate(survey_problem(runs[0]), method="casadi", local_starts=3, seed=0)["right"]
    joint = calibrate(joint_problem(runs), method="casadi", local_starts=3, seed=0)["right"]
    assert chain_error(single.values) < 0.01 and chain_error(joint.values) < 0.01, (single.values, joint.values)
    noisy = with_long_wave_noise(runs, 0.3)
    single = calibrate(survey_problem(noisy[0]), method="casadi", local_starts=3, seed=0)["right"]
    joint = calibrate(joint_problem(noisy), method="casadi", local_starts=3, seed=0)["right"]
    assert shape_error(joint.values) * 2.5 < shape_error(single.values), (
        shape_error(single.values),
        shape_error(joint.values),
    )
    assert abs(joint.values["sensor_corner_hz"] - 0.5) < 0.5 * abs(single.values["sensor_corner_hz"] - 0.5)


def test_the_prior_decides_only_where_the_data_cannot(runs):
    """c2 (twice Table 3 as the prior's mean) follows its prior on a 156.5 m stretch, but not with the line behind it.

    The corner's prior (0.8 Hz against the true 0.5) never decides: the data do.
    Seen: the stretch alone c2 at 0.917 of the prior's mean, prior share 0.893;
    with the line 0.51 of it (the truth: 0.5), share 0.029; corner 0.495 / 0.503 Hz, share 0.000 / 0.000.
    """
    vehicle_c2 = VEHICLE.c2_N_s_per_m
    priors = {"sensor_corner_hz": Prior(mean=0.8, sd=0.5), "c2_N_s_per_m": Prior(mean=2 * vehicle_c2, sd=0.1)}
    free = FREE + ("c2_N_s_per_m",)
    outcome = {}
    for kind in ("stretch", "line"):
        problem = survey_problem(runs[0], priors=priors) if kind == "stretch" else joint_problem(runs, priors=priors)
        problem = problem.with_parameterisation(
            Parameterisation(
                list(problem.parameterisation.specs.values()), free, problem.parameterisation.ordered, priors
            )
        )
        result = calibrate(problem, method="casadi", local_starts=2, seed=0)["right"]
        reached = ErrorMeasure(problem).misfit_rms_mm({name: result.values[name] for name in problem.free})
        problem, values, sigma = refit_with_misfit_noise(problem, result.values)
        assert (
            sigma == pytest.approx(reached, rel=1e-9) and problem.prior_noise_mm == sigma
        )  # the misfit reached scales the priors
        outcome[kind] = (chain_uncertainty(problem, values).prior_share, values)
    shares, values = outcome["stretch"]
    assert shares["c2_N_s_per_m"] > 0.8 and values["c2_N_s_per_m"] == pytest.approx(2 * vehicle_c2, rel=0.10)
    assert shares["sensor_corner_hz"] < 0.05 and abs(values["sensor_corner_hz"] - 0.5) < 0.02
    shares, values = outcome["line"]
    # the line decides c2, and decides it near the truth (Table 3's, half the prior's mean)
    assert shares["c2_N_s_per_m"] < 0.1 and values["c2_N_s_per_m"] == pytest.approx(vehicle_c2, rel=0.10)
    assert shares["sensor_corner_hz"] < 0.05 and abs(values["sensor_corner_hz"] - 0.5) < 0.02


def test_the_misfit_counts_every_surveyed_sample_of_a_window(runs):
    """A survey 40 m beyond the stretch:
    the cost is the band-limited misfit on all its samples (a direct computation)."""
    wide = (STRETCH[0] - 40.0, STRETCH[1] + 40.0)
    problem = survey_problem(runs[0], stretch=wide)
    assert problem.misfit_sample_count == int(round((wide[1] - wide[0]) / 0.25))
    milepost = problem.window_milepost_m()
    run = runs[0]
    survey = np.interp(milepost, run.milepost_m, run.trolley_z_m["right"])[problem.mask]
    operator = stretch_band_operator(int(problem.mask.sum()), 0.25, problem.band_m)
    costs = []
    for values in (TRUTH, {"sensor_corner_hz": 0.3, "second_corner_ratio": 0.2, "gain": 0.9}):
        _, model, _ = problem.profiles(values)  # the band-limited model on the misfit samples (A Z)
        error = operator @ model - operator @ survey
        costs.append((ErrorMeasure(problem).misfit_rms_mm(values) ** 2, 1e6 * float(np.mean(error**2))))
    # equal up to a constant (the part of the survey no band signal of the window explains)
    (a1, b1), (a2, b2) = costs
    assert a2 - a1 == pytest.approx(b2 - b1, rel=1e-6)
