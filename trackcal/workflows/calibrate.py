"""Calibration of a run folder: the run bound to :mod:`calib`, and its outcome.

:func:`calibrate_run` is what ``trackcal calibrate``, ``trackcal demo`` and
the sweeps call: positioning, the chain's axle-box displacement per rail,
one :class:`trackcal.calib.problem.CalibrationProblem` per rail, the search, hold-out
and validation errors, identifiability, and the parameter set with its
provenance.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

__all__ = ["RunCalibration", "build_problems", "calibrate_run"]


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
    """

    parameters: Any
    result: Any
    problems: dict[str, Any]
    identifiability: dict[str, Any] = field(default_factory=dict)
    lines: list[str] = field(default_factory=list)
    wall_time_s: float = 0.0


def build_problems(
    run_data: Any,
    rails: tuple[str, ...],
    stretch_m: tuple[float, float],
    *,
    latency_s: float = 0.0,
    axle_ahead_of_antenna_m: float = 0.0,
    grid_spacing_m: float = 0.25,
    **problem_options: Any,
) -> tuple[dict[str, Any], list[str]]:
    """Per rail a :class:`trackcal.calib.problem.CalibrationProblem` from a read run; and notes."""
    import numpy as np

    from trackcal.calib.problem import CalibrationProblem
    from trackcal.model.chain import ChainOptions, axle_box_displacement, axle_offset_along_travel_m
    from trackcal.errors import ConfigError, InputError
    from trackcal.positioning.samples import locate_samples

    if run_data.trolley is None:
        raise InputError(run_data.path or "run", "calibration needs trolley.csv in the run folder", column="trolley.csv")
    positions = locate_samples(run_data, latency_s=latency_s, axle_ahead_of_antenna_m=axle_ahead_of_antenna_m)
    notes = list(positions.notes)
    trolley = run_data.trolley
    survey_milepost, survey_notes = run_data.survey_mileposts
    notes += survey_notes
    options = ChainOptions(grid_spacing_m=grid_spacing_m)
    vehicle = run_data.metadata.vehicle
    problems = {}
    direction = 1 if positions.direction == "increasing" else -1
    for rail in rails:
        channels = run_data.metadata.accelerometers.channels_of(rail)
        if not channels:
            known = sorted({c.rail for c in run_data.metadata.accelerometers.channels})
            raise ConfigError(f"--rails: the run has no channel on the {rail!r} rail (it has: {', '.join(known)})")
        gridded = [
            axle_box_displacement(
                run_data.accel.time_s, run_data.accel.channels[c.name], positions.milepost_m, positions.speed_m_per_s, options,
                offset_along_travel_m=axle_offset_along_travel_m(c.axle, vehicle.wheelbase_m),
            )
            for c in channels
            if c.name in run_data.accel.channels
        ]
        z_mm = trolley.z_left_mm if rail == "left" else trolley.z_right_mm
        try:
            problems[rail] = CalibrationProblem.from_gridded(
                gridded, np.asarray(survey_milepost, dtype=float), np.asarray(z_mm, dtype=float) * 1e-3, stretch_m=stretch_m,
                direction=direction, rail=rail, vehicle=vehicle, **problem_options,
            )
        except ValueError as error:
            raise ConfigError(f"{rail} rail: {error}") from None
    return problems, notes


def calibrate_run(
    run_data: Any,
    stretch_m: tuple[float, float],
    *,
    rails: Sequence[str] = ("left", "right"),
    variant: str | None = None,
    free: Sequence[str] | None = None,
    fit_offset: bool | None = None,
    band_m: tuple[float, float] = (3.0, 70.0),
    context_m: float = 100.0,
    smoothing_width_rad_per_m: float | None = 0.02,
    method: str = "hybrid",
    trials: int | None = None,
    seed: int = 0,
    sampler: str = "cmaes",
    local_starts: int | None = None,
    storage: str | None = None,
    holdout_fraction: float = 0.2,
    validation_windows_m: Sequence[tuple[float, float]] = (),
    identifiability: bool = True,
    latency_s: float = 0.0,
    axle_ahead_of_antenna_m: float = 0.0,
    grid_spacing_m: float = 0.25,
    progress: bool = True,
    command: str | None = None,
    echo: Callable[[str], None] = print,
) -> RunCalibration:
    """Calibrate the chain of each rail of a run against its trolley on a stretch.

    Parameters
    ----------
    run_data
        A run read with its trolley (:func:`trackcal.io.run_reader.read_run`).
    stretch_m
        Calibration stretch ``(start, end)`` [m of milepost].
    rails, variant, free, fit_offset, band_m, context_m, smoothing_width_rad_per_m
        The problem: rails, model variant (default :data:`trackcal.calib.variants.DEFAULT_VARIANT`),
        free parameters, GPS offset, band of wavelengths [m], context around the
        stretch [m], smoothing width of L and P [rad/m].
    method, trials, seed, sampler, local_starts, storage
        The search (:func:`trackcal.calib.optimise.calibrate`).
    holdout_fraction
        Share of the stretch held out for the hold-out error (0: none).
    validation_windows_m
        Windows [m] on which to report the misfit of the calibrated parameters.
    identifiability
        Run the identifiability analysis (standard errors, correlations, cost profiles along k1, c2).
    latency_s, axle_ahead_of_antenna_m, grid_spacing_m
        Positioning (GPS latency [s], antenna to leading axle [m]) and chain grid [m].
    progress
        Show a progress bar on stderr.
    command
        Command line, for the provenance.
    echo
        Where report lines go (``print`` by default).

    Returns
    -------
    RunCalibration
    """
    import sys

    from trackcal.calib.generalisation import holdout_errors
    from trackcal.calib.identifiability import analyse
    from trackcal.calib.optimise import DEFAULT_LOCAL_STARTS, DEFAULT_TRIALS, calibrate
    from trackcal.calib.variants import DEFAULT_VARIANT
    from trackcal.errors import ConfigError
    from trackcal.io.paramfile import from_calibration

    started = time.perf_counter()
    lines: list[str] = []

    def say(line: str) -> None:
        lines.append(line)
        echo(line)

    for window in validation_windows_m:
        if window[0] < stretch_m[1] and stretch_m[0] < window[1]:
            raise ConfigError(f"validation window {window[0]:g}:{window[1]:g} overlaps the stretch {stretch_m[0]:g}:{stretch_m[1]:g}")
    if not rails:
        raise ConfigError("rails: give at least one rail, e.g. left,right")
    if not 0 <= holdout_fraction < 1:
        raise ConfigError(f"holdout fraction {holdout_fraction}: must be in [0, 1)")
    try:
        problems, _ = build_problems(
            run_data, tuple(rails), stretch_m, latency_s=latency_s, axle_ahead_of_antenna_m=axle_ahead_of_antenna_m, grid_spacing_m=grid_spacing_m,
            variant=variant or DEFAULT_VARIANT, free=tuple(free) if free else None, fit_offset=fit_offset, band_m=band_m,
            window_margin_m=context_m, smoothing_width_rad_per_m=smoothing_width_rad_per_m,
        )
    except ValueError as error:  # unknown names, bad bounds: one line
        raise ConfigError(str(error)) from None
    for problem in problems.values():
        say(problem.describe())

    trials = DEFAULT_TRIALS[method] if trials is None else trials
    starts = DEFAULT_LOCAL_STARTS if local_starts is None else local_starts
    steps = len(problems) * ((trials if method != "casadi" else 0) + (starts if method in ("hybrid", "casadi") else 0))
    if method == "scipy":
        steps = 0
    bar = None
    if progress and steps > 0:
        from tqdm import tqdm

        bar = tqdm(total=steps, desc="calibrating", unit="step", file=sys.stderr, leave=False)
    try:
        result = calibrate(
            problems, method=method, trials=trials, seed=seed, sampler=sampler, local_starts=starts, storage=storage,
            study_name=f"calibrate-{run_data.metadata.name}" if storage else None, progress=bar.update if bar else None,
        )
    finally:
        if bar is not None:
            bar.close()

    reports: dict[str, Any] = {}
    rail_extra: dict[str, dict[str, Any]] = {}
    for rail, problem in problems.items():
        rail_result = result[rail]
        extra: dict[str, Any] = {}
        say(rail_result.summary())
        if holdout_fraction > 0:
            errors = holdout_errors(problem, fraction=holdout_fraction, local_starts=1)
            extra["holdout"] = {"fraction": holdout_fraction, "calibration_rms_mm": errors.calibration_rms_mm, "holdout_rms_mm": errors.holdout_rms_mm}
            say(f"  hold-out (last {100 * holdout_fraction:.0f} % of the stretch): calibrated on the rest {errors.calibration_rms_mm:.3f} mm, "
                f"held out {errors.holdout_rms_mm:.3f} mm RMS")
        if validation_windows_m:
            direction = problem.options.get("travel_direction", 1)
            extra["validation_rms_mm"] = {}
            for window in validation_windows_m:
                coordinate = window if direction == 1 else (-window[1], -window[0])
                try:
                    rms = problem.with_stretch(coordinate).values_misfit_rms_mm(rail_result.values)
                    start = problem.with_stretch(coordinate).values_misfit_rms_mm({})
                except ValueError as error:
                    raise ConfigError(f"validation window {window[0]:g}:{window[1]:g}, {rail} rail: {error}") from None
                extra["validation_rms_mm"][f"{window[0]:g}:{window[1]:g}"] = rms
                say(f"  validation {window[0]:g}-{window[1]:g} m: {rms:.3f} mm RMS (start values: {start:.3f})")
        if identifiability:
            report = analyse(problem, rail_result)
            reports[rail] = report
            extra["identifiability"] = {name: report.levels[name] for name in report.names}
            extra["standard_errors"] = {name: float(value) for name, value in report.standard_errors.items()}
            for line in report.text().splitlines()[-len(report.names):]:
                say(" " + line)
        rail_extra[rail] = extra
    parameters = from_calibration(
        result, problems, run=str(run_data.path), data_sha256=run_data.sha256,
        extra={"command": command or "trackcal.workflows.calibrate.calibrate_run", "run_name": run_data.metadata.name},
        rail_extra=rail_extra,
    )
    return RunCalibration(parameters, result, problems, reports, lines, time.perf_counter() - started)
