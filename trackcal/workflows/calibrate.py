"""Calibration of run folders: the run bound to :mod:`calib`, the system delay, and the outcome.

:func:`calibrate_runs` is what ``trackcal calibrate`` calls: the chain of
each rail calibrated on the first run (positioning, the chain's axle-box
displacement per rail, one :class:`trackcal.calib.problem.CalibrationProblem`
per rail, the search, hold-out and validation errors, identifiability),
then the acquisition system's delay measured on every run given
(:mod:`trackcal.workflows.timing`), and the parameter set with its
provenance and its ``timing`` block. :func:`calibrate_run` is the same for
one run (``trackcal demo``). Options come as one frozen
:class:`trackcal.workflows.calibration_options.CalibrationOptions`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from threadpoolctl import threadpool_limits
from tqdm import tqdm

from trackcal.calib.error_measure import ErrorMeasure
from trackcal.calib.generalisation import holdout_errors
from trackcal.calib.identifiability import IdentifiabilityReport, analyse
from trackcal.calib.optimise import DEFAULT_TRIALS, calibrate
from trackcal.calib.problem import OFFSET_NAME, CalibrationProblem
from trackcal.calib.parameterisation import Prior
from trackcal.calib.pooling import pooled
from trackcal.calib.result import CalibrationResult, RailResult
from trackcal.calib.uncertainty import amplitude_factor, chain_uncertainty, refit_with_misfit_noise
from trackcal.calib.variants import DEFAULT_VARIANT, get_variant
from trackcal.errors import ConfigError, InputError
from trackcal.io.paramfile import CalibratedParameters, SystemTiming, from_calibration
from trackcal.io.priors import load_priors
from trackcal.io.run import Run
from trackcal.model.names import unknown_name_message
from trackcal.workflows.calibration_options import CalibrationOptions
from trackcal.workflows.checks import (
    check_range_in_survey,
    check_stretch_resolves_band,
    survey_extent_m,
    survey_slack_m,
    with_borrowed_survey,
)
from trackcal.workflows.line_calibration import line_problems
from trackcal.workflows.rail_data import problem_start, rail_displacements, survey_of
from trackcal.workflows.timing import TimingCalibration, calibrate_timing

#: How the chain is calibrated on the runs given: ``line`` (default: every pass, its survey
#: wherever it lies and the passes' consistency over their whole length), ``all`` (every pass,
#: on the stretch alone), ``first`` (the first run on the stretch: the paper's way).
CHAIN_PASSES = ("line", "all", "first")

#: The sensor variant's free parameters of a line calibration by default.
LINE_FREE = ("sensor_corner_hz", "second_corner_ratio", "gain", OFFSET_NAME)

__all__ = [
    "BLAS_THREAD_VARIABLES",
    "CHAIN_PASSES",
    "calibration_blas_threads",
    "LINE_FREE",
    "RunCalibration",
    "build_problems",
    "calibrate_run",
    "calibrate_runs",
    "window_misfit_rms_mm",
]


@dataclass
class RunCalibration:
    """Outcome of :func:`calibrate_run`.

    Attributes
    ----------
    parameters
        The parameter set (:class:`trackcal.io.paramfile.CalibratedParameters`), ready to save.
    result
        :class:`trackcal.calib.result.CalibrationResult` (per rail values, cost, history).
    problems
        Per rail the :class:`trackcal.calib.problem.CalibrationProblem`.
    identifiability
        Per rail the :class:`trackcal.calib.identifiability.IdentifiabilityReport` (empty if skipped).
    lines
        What was reported, line by line.
    wall_time_s
        Positioning, chain, search and analysis [s].
    timing
        The :class:`trackcal.workflows.timing.TimingCalibration` (None where the delay was given).
    """

    parameters: CalibratedParameters
    result: CalibrationResult
    problems: dict[str, CalibrationProblem]
    identifiability: dict[str, IdentifiabilityReport] = field(default_factory=dict)
    lines: list[str] = field(default_factory=list)
    wall_time_s: float = 0.0
    timing: TimingCalibration | None = None


def build_problems(
    run_data: Run,
    rails: tuple[str, ...],
    stretch_m: tuple[float, float],
    *,
    delay_s: float = 0.0,
    antenna_from_axle1_m: float | None = None,
    grid_spacing_m: float = 0.25,
    **problem_options: Any,
) -> tuple[dict[str, CalibrationProblem], list[str]]:
    """Per rail a :class:`trackcal.calib.problem.CalibrationProblem` from a read run; and notes."""
    if run_data.trolley is None:
        raise InputError(
            run_data.path or "run", "calibration needs trolley.csv in the run folder", column="trolley.csv"
        )
    check_range_in_survey(
        stretch_m,
        survey_extent_m(run_data),
        path=Path(run_data.path or "run") / "trolley.csv",
        option="--stretch",
        what="stretch",
        slack_m=survey_slack_m(run_data),
    )
    displacements, direction, notes = rail_displacements(
        run_data,
        rails,
        delay_s=delay_s,
        antenna_from_axle1_m=antenna_from_axle1_m,
        grid_spacing_m=grid_spacing_m,
    )
    notes += run_data.survey_mileposts[1]
    vehicle = run_data.metadata.vehicle
    problems = {}
    for rail, gridded in displacements.items():
        survey_m, survey_z = survey_of(run_data, rail)
        try:
            problems[rail] = CalibrationProblem.from_gridded(
                gridded,
                survey_m,
                survey_z,
                stretch_m=stretch_m,
                direction=direction,
                rail=rail,
                vehicle=vehicle,
                **problem_start(problem_options, rail),
            )
        except ValueError as error:
            raise ConfigError(f"{rail} rail: {error}") from None
    return problems, notes


def calibrate_run(
    run_data: Run,
    stretch_m: tuple[float, float],
    options: CalibrationOptions | None = None,
    *,
    echo: Callable[[str], None] = print,
    **keywords: Any,
) -> RunCalibration:
    """Calibrate the chain of each rail of one run against its trolley on a stretch, and its timing.

    ``options`` or, for convenience, the fields of :class:`CalibrationOptions`
    as keywords (not both). See :func:`calibrate_runs`.
    """
    return calibrate_runs([run_data], stretch_m, _options(options, keywords), echo=echo)


def calibrate_runs(
    runs: Sequence[Run],
    stretch_m: tuple[float, float],
    options: CalibrationOptions | None = None,
    *,
    echo: Callable[[str], None] = print,
) -> RunCalibration:
    """Calibrate the chain on the first run and the system delay on all of them.

    Parameters
    ----------
    runs
        Runs read with :func:`trackcal.io.run_reader.read_run`: several passes
        over the surveyed stretch (other speeds, both directions). The first
        needs trolley.csv; a later one without it is compared with the first
        one's survey.
    stretch_m
        Calibration stretch ``(start, end)`` [m of milepost].
    options
        :class:`CalibrationOptions`.
    echo
        Where report lines go (``print`` by default).

    Returns
    -------
    RunCalibration
    """
    with calibration_blas_threads():
        return _calibrate_runs(runs, stretch_m, options or CalibrationOptions(), echo)


#: Environment variables by which a user sets the BLAS threads; where one is set, it decides.
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def calibration_blas_threads() -> contextlib.AbstractContextManager:
    """One BLAS thread for the calibration, unless the environment sets the BLAS threads.

    Its dense algebra is small (least squares and QR of about 1000 x 450, Jacobians of a few hundred columns), where
    OpenBLAS's threads cost more than they give: measured on 2 cores, one pass over two rails took 5.9-6.2 s of CPU
    with 2 threads against 4.7-4.8 s with one (and a 950 x 436 least squares 1 s against 0.05 s when the other core
    was busy).

    Returns
    -------
    contextlib.AbstractContextManager
        The BLAS libraries limited to one thread inside it; where one of :data:`BLAS_THREAD_VARIABLES` is set, a
        context that changes nothing.
    """
    if any(os.environ.get(name) for name in BLAS_THREAD_VARIABLES):
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def _calibrate_runs(
    runs: Sequence[Run], stretch_m: tuple[float, float], options: CalibrationOptions, echo: Callable[[str], None]
) -> RunCalibration:
    """:func:`calibrate_runs` with its BLAS threads set."""
    if not runs:
        raise ConfigError("give at least one run folder")
    started = time.perf_counter()
    lines: list[str] = []

    def say(line: str) -> None:
        lines.append(line)
        echo(line)

    _check_options(options, stretch_m)
    first = runs[0]
    options, prior_record = _with_default_priors(options, first)
    if (
        options.chain_passes == "line"
        and options.free is None
        and get_variant(options.variant or DEFAULT_VARIANT).name == "sensor"
    ):
        # k1 and c2 ran to their bounds on both simulators when the line is fitted (they absorb what the quarter-bogie
        # leaves out) and gained nothing (r 0.001); held at run.yaml's values, they can still be freed with --free
        options = dataclasses.replace(options, free=LINE_FREE)
        say(f"free parameters on the line: {', '.join(LINE_FREE)} (k1, c2 held at run.yaml's values; --free to change)")
    if prior_record:
        say(f"priors: {prior_record['source']} ({prior_record['file']})")
    _check_ranges(first, stretch_m, options)
    problems = _problems(first, stretch_m, options)
    for problem in problems.values():
        say(problem.describe())
    searched, record = problems, {}
    surveys = {rail: [(problem, OFFSET_NAME)] for rail, problem in problems.items()}
    if options.chain_passes == "all" and len(runs) > 1:
        searched = _pooled_problems(runs, problems, stretch_m, options, say)
    elif options.chain_passes == "line":
        try:
            line = line_problems(runs, stretch_m, options, problem_options=_problem_keywords(options), say=say)
        except ValueError as error:
            raise ConfigError(str(error)) from None
        searched, record, surveys = line.problems, line.record, line.survey_problems
    result = _search(searched, first.metadata.name, options)
    searched, prior_noise = _refit_with_priors(searched, result, say)
    amplitude = _match_amplitude(result, surveys, options, say)
    reports, rail_extra = _rail_reports(problems, result, options, say, searched=searched)
    if searched is not problems:
        for rail, extra in rail_extra.items():
            extra["chain_passes"] = {
                "mode": options.chain_passes,
                "runs": [run.metadata.name for run in runs],
                "position_offsets_m": {
                    name: float(result[rail].values[name]) for name in searched[rail].pass_offset_names
                },
                **record.get(rail, {}),
            }
    for rail, extra in rail_extra.items():
        uncertainty = chain_uncertainty(searched[rail], result[rail].values)
        extra["uncertainty"] = uncertainty.as_dict()
        if prior_record:
            extra["priors"] = {**prior_record, "misfit_noise_mm": prior_noise.get(rail)}
        if rail in amplitude:
            extra["gain_matched_to_survey_amplitude"] = amplitude[rail]
        say(
            f"  {rail} rail: chain gain standard error "
            + ", ".join(
                f"{band} " + "/".join(f"{100 * v:.1f}" for v in row.values()) + " %"
                for band, row in uncertainty.gain_standard_error.items()
            )
            + f" at {'/'.join(s.split('_')[0] for s in next(iter(uncertainty.gain_standard_error.values())))} km/h"
        )
        if uncertainty.prior_share:
            say(
                f"  {rail} rail: prior's share of the information "
                + ", ".join(f"{name} {100 * share:.0f} %" for name, share in uncertainty.prior_share.items())
            )
    parameters = _parameter_set(first, result, problems, rail_extra, options)
    timing = None
    if options.delay_s is None:
        timing = calibrate_timing(runs, parameters, stretch_m, options, say=say)
        parameters = timing.apply_to(parameters)
    else:
        parameters.timing = SystemTiming(
            delay_s=float(options.delay_s), method="given", assumption="the delay was given, not measured"
        )
        say(f"system delay {options.delay_s:g} s given (not measured)")
    return RunCalibration(parameters, result, problems, reports, lines, time.perf_counter() - started, timing)


def _options(options: CalibrationOptions | None, keywords: dict[str, Any]) -> CalibrationOptions:
    if options is not None and keywords:
        raise ConfigError("give calibration options either as a CalibrationOptions or as keywords, not both")
    return options if options is not None else CalibrationOptions.from_keywords(**keywords)


def _pooled_problems(
    runs: Sequence[Run],
    problems: dict[str, CalibrationProblem],
    stretch_m: tuple[float, float],
    options: CalibrationOptions,
    say: Callable[[str], None],
) -> dict[str, CalibrationProblem]:
    """Per rail, the first run's problem pooled with those of the other runs
    (the first's survey where they have none)."""
    first = runs[0]
    passes = {rail: [problem] for rail, problem in problems.items()}
    for run in runs[1:]:
        run = with_borrowed_survey(run, first)
        try:
            extra = _problems(run, stretch_m, options)
        except (ConfigError, InputError) as error:
            raise ConfigError(f"{run.metadata.name}: cannot join the chain calibration: {error}") from None
        for rail, problem in extra.items():
            passes[rail].append(problem)
    pooled_problems = {rail: pooled(group) for rail, group in passes.items()}
    speeds = ", ".join(f"{3.6 * p.speed_m_per_s:.0f}" for p in passes[next(iter(passes))])
    say(f"chain calibrated on {len(runs)} passes over the stretch (mean speeds {speeds} km/h), an offset per pass")
    return pooled_problems


def _refit_with_priors(
    searched: dict[str, CalibrationProblem],
    result: CalibrationResult,
    say: Callable[[str], None],
) -> tuple[dict[str, CalibrationProblem], dict[str, float]]:
    """Per rail with priors: the MAP fit again with the priors scaled by the misfit reached (values updated in place).

    See :func:`trackcal.calib.uncertainty.refit_with_misfit_noise`. Returns the
    problems as re-scaled and the misfit [mm RMS] that scales each rail's priors.
    """
    refitted, noise = dict(searched), {}
    for rail, problem in searched.items():
        if not problem.parameterisation.priors:
            continue
        rail_result = result.rails[rail]
        problem, values, sigma = refit_with_misfit_noise(problem, rail_result.values)
        rail_result.values.update({name: values[name] for name in problem.free})
        rail_result.vehicle = rail_result.vehicle.replace(
            k1_N_per_m=rail_result.values["k1_N_per_m"], c2_N_s_per_m=rail_result.values["c2_N_s_per_m"]
        )
        u = problem.encode({name: values[name] for name in problem.free})
        measure = ErrorMeasure(problem)
        rail_result.u, rail_result.cost = u, float(measure.cost(u))
        rail_result.misfit_rms_mm = measure.misfit_rms_mm(u)
        refitted[rail], noise[rail] = problem, sigma
        say(
            f"  {rail} rail: priors scaled by the misfit reached ({sigma:.3f} mm RMS) and the fit repeated: "
            + ", ".join(
                f"{name}={values[name]:.5g}" for name in problem.free if not name.startswith(OFFSET_NAME + "_pass")
            )
        )
    return refitted, noise


def _match_amplitude(
    result: CalibrationResult,
    surveys: dict[str, list[tuple[CalibrationProblem, str]]],
    options: CalibrationOptions,
    say: Callable[[str], None],
) -> dict[str, dict[str, float]]:
    """Set each rail's sensor gain so that the model's band amplitude on the survey is the survey's.

    The least-squares gain shrinks by the fit's correlation
    (:func:`trackcal.calib.uncertainty.amplitude_factor`); only for the
    sensor variant with its gain free, unless ``options.gain_by`` is
    ``misfit``. Returns what the parameter file records per rail.
    """
    done = {}
    if options.gain_by == "misfit":
        return done
    for rail, rail_result in result.rails.items():
        problem = surveys[rail][0][0]
        if problem.variant.name != "sensor" or "gain" not in problem.free:
            continue
        factor, correlation = amplitude_factor(surveys[rail], rail_result.values)
        rail_result.values["gain"] = float(rail_result.values["gain"]) * factor
        done[rail] = {"factor": factor, "survey_correlation": correlation}
        say(
            f"  {rail} rail: gain x {factor:.4f} to match the survey's amplitude in the band "
            f"(the least-squares gain shrinks by the fit's correlation, {correlation:.3f}): "
            f"gain {rail_result.values['gain']:.4f}"
        )
    return done


def _with_default_priors(options: CalibrationOptions, run_data: Run) -> tuple[CalibrationOptions, dict[str, Any]]:
    """The options with the priors of ``options.priors_file`` (the sensor's datasheet) where none are given.

    Only for the sensor variant, only for parameters without a given prior;
    the vehicle's k1 and c2 are centred on run.yaml's values. Returns the
    options and what the parameter file records of the priors ({} if none).
    """
    variant = get_variant(options.variant or DEFAULT_VARIANT)
    if options.priors_file is None or options.priors_file == "none" or variant.name != "sensor":
        return options, {}
    prior_set = load_priors(None if options.priors_file == "datasheet" else options.priors_file)
    vehicle = run_data.metadata.vehicle
    specs = {spec.name: spec for spec in variant.specs("right", vehicle, {})}
    priors = dict(options.priors or {})
    record: dict[str, Any] = {"file": prior_set.path, "source": prior_set.source, "priors": {}}
    for name, (mean, width, log) in prior_set.priors.items():
        if name not in specs:
            raise ConfigError(
                f"{prior_set.path}: {unknown_name_message(name, tuple(specs), 'parameter of the sensor variant')}"
            )
        if log != (specs[name].transform != "identity"):
            raise ConfigError(
                f"{prior_set.path}: priors.{name}: give {'log_sd' if not log else 'sd'} ({name} is "
                f"{'a positive parameter fitted in log' if not log else 'fitted as it is'})"
            )
        if name not in priors:
            priors[name] = Prior(mean=mean, sd=width)
            record["priors"][name] = {"mean": mean, "log_sd" if log else "sd": width}
    for name, log_sd in prior_set.vehicle.items():
        if name not in priors:
            mean = float(getattr(vehicle, name))
            priors[name] = Prior(mean=mean, sd=log_sd)
            record["priors"][name] = {"mean": mean, "log_sd": log_sd}
    return dataclasses.replace(options, priors=priors), record


def _check_options(options: CalibrationOptions, stretch_m: tuple[float, float]) -> None:
    for window in options.validation_windows_m:
        if window[0] < stretch_m[1] and stretch_m[0] < window[1]:
            raise ConfigError(
                f"validation window {window[0]:g}:{window[1]:g} overlaps the stretch {stretch_m[0]:g}:{stretch_m[1]:g}"
            )
    if not options.rails:
        raise ConfigError("rails: give at least one rail, e.g. left,right")
    if options.chain_passes not in CHAIN_PASSES:
        raise ConfigError(unknown_name_message(options.chain_passes, CHAIN_PASSES, "chain_passes value"))
    if not 0 <= options.holdout_fraction < 1:
        raise ConfigError(f"holdout fraction {options.holdout_fraction}: must be in [0, 1)")
    if not options.defect_threshold_sd >= 0:  # NaN fails too
        raise ConfigError(
            f"--defect-threshold {options.defect_threshold_sd}: must be a number >= 0 (0 keeps the defects)"
        )


def _check_ranges(run_data: Run, stretch_m: tuple[float, float], options: CalibrationOptions) -> None:
    """The stretch resolves the band; the validation windows lie inside the first run's survey (before any work)."""
    if options.check_band_resolved:
        check_stretch_resolves_band(stretch_m, options.band_m)
    survey = survey_extent_m(run_data)
    for window in options.validation_windows_m:
        check_range_in_survey(
            window,
            survey,
            path=Path(run_data.path or "run") / "trolley.csv",
            option="--validate",
            what="validation window",
        )


def _problem_keywords(options: CalibrationOptions) -> dict[str, Any]:
    """The keywords of a rail's :class:`CalibrationProblem` from the options."""
    return dict(
        variant=options.variant or DEFAULT_VARIANT,
        free=None if options.free is None else tuple(options.free),
        fit_offset=options.fit_offset,
        band_m=options.band_m,
        window_margin_m=options.context_m,
        smoothing_width_rad_per_m=options.smoothing_width_rad_per_m,
        initial=options.initial,
        bounds=options.bounds,
        priors=options.priors,
    )


def _problems(
    run_data: Run, stretch_m: tuple[float, float], options: CalibrationOptions
) -> dict[str, CalibrationProblem]:
    """The per-rail problems, positioned with the given (or prior) delay."""
    delay = options.delay_s if options.delay_s is not None else options.delay_prior_s
    try:
        problems, _ = build_problems(
            run_data,
            tuple(options.rails),
            stretch_m,
            delay_s=delay,
            antenna_from_axle1_m=options.antenna_from_axle1_m,
            grid_spacing_m=options.grid_spacing_m,
            **_problem_keywords(options),
        )
    except ValueError as error:  # unknown names, bad bounds: one line
        raise ConfigError(str(error)) from None
    return problems


def _search(problems: dict[str, CalibrationProblem], run_name: str, options: CalibrationOptions) -> CalibrationResult:
    """The optimiser over every rail, with a progress bar."""
    given = options.search
    method = given.method
    trials = DEFAULT_TRIALS[method] if given.trials is None else given.trials
    starts = given.local_starts
    steps = len(problems) * ((trials if method != "casadi" else 0) + (starts if method in ("hybrid", "casadi") else 0))
    if method == "scipy":
        steps = 0
    bar = None
    if options.progress and steps > 0:
        bar = tqdm(total=steps, desc="calibrating", unit="step", file=sys.stderr, leave=False)
    study_name = None
    if given.storage:
        study_name = given.study_name or f"calibrate-{run_name}"
    try:
        search = dataclasses.replace(
            given, trials=trials, study_name=study_name, progress=bar.update if bar else given.progress
        )
        return calibrate(problems, search)
    finally:
        if bar is not None:
            bar.close()


def _rail_reports(
    problems: dict[str, CalibrationProblem],
    result: CalibrationResult,
    options: CalibrationOptions,
    say: Callable[[str], None],
    *,
    searched: dict[str, CalibrationProblem] | None = None,
) -> tuple[dict[str, IdentifiabilityReport], dict[str, dict[str, Any]]]:
    """Per rail: the summary, hold-out and validation errors and identifiability (reports, provenance extras).

    ``searched``: the problems the search ran on where they are not
    ``problems`` (pooled passes); the identifiability is theirs, the
    hold-out and validation errors the first run's.
    """
    searched = searched or problems
    reports: dict[str, IdentifiabilityReport] = {}
    rail_extra: dict[str, dict[str, Any]] = {}
    for rail, problem in problems.items():
        rail_result = result[rail]
        extra: dict[str, Any] = {}
        say(rail_result.summary())
        if options.holdout_fraction > 0:
            extra["holdout"] = _holdout(problem, options.holdout_fraction, say)
        if options.validation_windows_m:
            extra["validation_rms_mm"] = _validation_misfits(
                problem, rail, rail_result, options.validation_windows_m, say
            )
        if options.identifiability:
            report = analyse(searched[rail], rail_result)
            reports[rail] = report
            extra["identifiability"] = {name: report.levels[name] for name in report.names}
            extra["standard_errors"] = {name: float(value) for name, value in report.standard_errors.items()}
            for line in report.text().splitlines()[-len(report.names) :]:
                say(" " + line)
        rail_extra[rail] = extra
    return reports, rail_extra


def _holdout(problem: CalibrationProblem, fraction: float, say: Callable[[str], None]) -> dict[str, float]:
    errors = holdout_errors(problem, fraction=fraction, local_starts=1)
    say(
        f"  hold-out (last {100 * fraction:.0f} % of the stretch): "
        f"calibrated on the rest {errors.calibration_rms_mm:.3f} mm, "
        f"held out {errors.holdout_rms_mm:.3f} mm RMS"
    )
    return {
        "fraction": fraction,
        "calibration_rms_mm": errors.calibration_rms_mm,
        "holdout_rms_mm": errors.holdout_rms_mm,
    }


def _validation_misfits(
    problem: CalibrationProblem,
    rail: str,
    rail_result: RailResult,
    windows: Sequence[tuple[float, float]],
    say: Callable[[str], None],
) -> dict[str, float]:
    misfits = {}
    for window in windows:
        try:
            rms = window_misfit_rms_mm(problem, rail_result.values, window)
            start = window_misfit_rms_mm(problem, {}, window)
        except ValueError as error:
            raise ConfigError(f"validation window {window[0]:g}:{window[1]:g}, {rail} rail: {error}") from None
        misfits[f"{window[0]:g}:{window[1]:g}"] = rms
        say(f"  validation {window[0]:g}-{window[1]:g} m: {rms:.3f} mm RMS (start values: {start:.3f})")
    return misfits


def window_misfit_rms_mm(
    problem: CalibrationProblem, values: Mapping[str, float], window_m: tuple[float, float]
) -> float:
    """The model's misfit [mm RMS] with ``values`` (missing names: the start values) on a window [m of milepost].

    The problem's coordinate runs against the milepost when the run travels
    towards decreasing mileposts; the window is mapped onto it.
    """
    direction = problem.options.get("travel_direction", 1)
    coordinate = window_m if direction == 1 else (-window_m[1], -window_m[0])
    # the offsets of the other passes of a pooled calibration are no parameters of this run's problem
    values = {name: value for name, value in values.items() if not name.startswith(f"{OFFSET_NAME}_pass")}
    return float(ErrorMeasure(problem.with_stretch(coordinate)).values_misfit_rms_mm(values))


def _parameter_set(
    run_data: Run,
    result: CalibrationResult,
    problems: dict[str, CalibrationProblem],
    rail_extra: dict[str, dict[str, Any]],
    options: CalibrationOptions,
) -> CalibratedParameters:
    return from_calibration(
        result,
        problems,
        run=str(run_data.path),
        data_sha256=run_data.sha256,
        extra={
            "command": options.command or "trackcal.workflows.calibrate.calibrate_runs",
            "run_name": run_data.metadata.name,
            **(options.provenance or {}),
        },
        rail_extra=rail_extra,
    )
