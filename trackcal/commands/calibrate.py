"""``trackcal calibrate RUN --stretch A:B --out PARAMS.yaml``: fit the chain to the trolley survey.

Reads the run folder (trolley.csv required), locates the samples
(:func:`trackcal.positioning.locate_samples`), integrates each channel to the
baseline-corrected axle-box displacement on the milepost grid
(:func:`model.chain.axle_box_displacement`), averages the axles of each
rail, and calibrates the chosen model variant per rail against the trolley
on the stretch (:mod:`calib`). Writes the parameter file (atomic, with
provenance) and prints, per rail, the calibration, hold-out and validation
errors and the identifiability verdicts.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

__all__ = ["register", "run", "parse_range", "build_problems"]

DEFAULT_RAILS = ("left", "right")


def register(subparsers: argparse._SubParsersAction) -> None:
    from calib.optimise import METHODS, SAMPLERS
    from calib.variants import DEFAULT_VARIANT, VARIANTS

    parser = subparsers.add_parser(
        "calibrate",
        help="calibrate the filter/sensor and vehicle parameters of each rail against the trolley",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("run", type=Path, help="run folder with trolley.csv")
    parser.add_argument("--stretch", required=True, metavar="A:B", help="calibration stretch, mileposts [m], e.g. 38000:38156.5")
    parser.add_argument("--out", required=True, type=Path, metavar="PARAMS.yaml", help="parameter file to write")
    parser.add_argument("--rails", default=",".join(DEFAULT_RAILS), help="rails to calibrate (default left,right)")
    parser.add_argument("--variant", default=DEFAULT_VARIANT, choices=tuple(VARIANTS),
                        help=f"model variant (default {DEFAULT_VARIANT}; 'paper' is the paper's L(k), P(k))")
    parser.add_argument("--free", default=None, metavar="NAMES",
                        help="comma-separated free parameters (default: the variant's); others stay frozen")
    parser.add_argument("--fit-offset", dest="fit_offset", action="store_true", default=None,
                        help="fit the GPS position offset (default: as the variant)")
    parser.add_argument("--no-fit-offset", dest="fit_offset", action="store_false", help="do not fit the offset")
    parser.add_argument("--method", default="hybrid", choices=METHODS, help="search (default hybrid: Optuna then IPOPT)")
    parser.add_argument("--sampler", default="cmaes", choices=SAMPLERS, help="Optuna sampler (default cmaes)")
    parser.add_argument("--trials", type=int, default=None, metavar="N", help="global trials per rail (default 100)")
    parser.add_argument("--starts", type=int, default=3, metavar="N", help="IPOPT starts per rail (default 3)")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="seed (default 0; recorded)")
    parser.add_argument("--storage", default=None, metavar="URL|FILE.log",
                        help="Optuna storage: sqlite:///study.db, or a journal file ending in .log (default in memory)")
    parser.add_argument("--band", default="3:70", metavar="SHORT:LONG", help="wavelengths of the misfit [m] (default 3:70)")
    parser.add_argument("--context", type=float, default=100.0, metavar="M",
                        help="FFT context on each side of the stretch [m] (default 100; 0 = window is the stretch)")
    parser.add_argument("--smoothing-width", type=float, default=0.02, metavar="RAD_PER_M",
                        help="smoothing width of L(k), P(k) [rad/m] (default 0.02)")
    parser.add_argument("--holdout", type=float, default=0.2, metavar="FRACTION",
                        help="share of the stretch held out for the hold-out error (default 0.2; 0 = none)")
    parser.add_argument("--validate", action="append", default=[], metavar="A:B",
                        help="validation window(s), mileposts [m], not overlapping the stretch (repeatable)")
    parser.add_argument("--no-identifiability", action="store_true", help="skip standard errors and profiles")
    parser.add_argument("--latency", type=float, default=0.0, metavar="S", help="GPS latency [s] for positioning (default 0)")
    parser.add_argument("--grid-spacing", type=float, default=0.25, metavar="M", help="milepost grid spacing [m] (default 0.25)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def parse_range(text: str, option: str) -> tuple[float, float]:
    """``"A:B"`` -> (A, B) with A < B, else a ConfigError naming the option."""
    from trackcal.errors import ConfigError

    parts = str(text).split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        low, high = float(parts[0]), float(parts[1])
    except ValueError:
        raise ConfigError(f"{option} {text!r}: expected A:B with two numbers, e.g. 38000:38156.5") from None
    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise ConfigError(f"{option} {text!r}: need A < B")
    return low, high


def build_problems(
    run_data: Any,
    rails: tuple[str, ...],
    stretch_m: tuple[float, float],
    *,
    latency_s: float = 0.0,
    grid_spacing_m: float = 0.25,
    **problem_options: Any,
) -> tuple[dict[str, Any], list[str]]:
    """Per rail a :class:`calib.problem.CalibrationProblem` from a read run; and notes."""
    import numpy as np

    from calib.problem import CalibrationProblem
    from model.chain import ChainOptions, axle_box_displacement
    from model.positioning import survey_mileposts_from_reference
    from trackcal.errors import ConfigError, InputError
    from trackcal.positioning import locate_samples

    if run_data.trolley is None:
        raise InputError(run_data.path or "run", "calibration needs trolley.csv in the run folder", column="trolley.csv")
    positions = locate_samples(run_data, latency_s=latency_s)
    notes = list(positions.notes)
    trolley = run_data.trolley
    survey_milepost = trolley.milepost_m
    if survey_milepost is None:
        reference = run_data.metadata.reference
        survey_milepost, survey_notes = survey_mileposts_from_reference(trolley.x_m, trolley.y_m, reference.x, reference.y, reference.milepost_m)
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
                offset_along_travel_m=-(c.axle - 1) * float(vehicle.wheelbase_m),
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


def run(args: argparse.Namespace) -> int:
    from calib.generalisation import holdout_errors
    from calib.identifiability import analyse
    from calib.optimise import DEFAULT_LOCAL_STARTS, DEFAULT_TRIALS, calibrate
    from trackcal.atomic import run_sha256
    from trackcal.errors import ConfigError
    from trackcal.paramfile import from_calibration, save_parameters
    from trackcal.runio import read_run

    started = time.perf_counter()
    stretch = parse_range(args.stretch, "--stretch")
    band = parse_range(args.band, "--band")
    validations = [parse_range(text, "--validate") for text in args.validate]
    for window in validations:
        if window[0] < stretch[1] and stretch[0] < window[1]:
            raise ConfigError(f"--validate {window[0]:g}:{window[1]:g} overlaps the stretch {stretch[0]:g}:{stretch[1]:g}")
    rails = tuple(r.strip() for r in args.rails.split(",") if r.strip())
    if not rails:
        raise ConfigError("--rails: give at least one rail, e.g. left,right")
    if not 0 <= args.holdout < 1:
        raise ConfigError(f"--holdout {args.holdout}: must be in [0, 1)")
    if not args.out.parent.exists():
        raise ConfigError(f"--out {args.out}: folder {args.out.parent} does not exist")
    free = tuple(n.strip() for n in args.free.split(",") if n.strip()) if args.free else None

    run_data = read_run(args.run, require_trolley=True)
    try:
        problems, notes = build_problems(
            run_data, rails, stretch, latency_s=args.latency, grid_spacing_m=args.grid_spacing, variant=args.variant,
            free=free, fit_offset=args.fit_offset, band_m=band, window_margin_m=args.context,
            smoothing_width_rad_per_m=args.smoothing_width,
        )
    except ValueError as error:  # unknown names, bad bounds: one line
        raise ConfigError(str(error)) from None
    for rail, problem in problems.items():
        print(problem.describe())

    trials = DEFAULT_TRIALS[args.method] if args.trials is None else args.trials
    steps = len(problems) * ((trials if args.method != "casadi" else 0) + (args.starts if args.method in ("hybrid", "casadi") else 0))
    if args.method == "scipy":
        steps = 0
    bar = None
    if not args.no_progress and steps > 0:
        from tqdm import tqdm

        bar = tqdm(total=steps, desc="calibrating", unit="step", file=sys.stderr, leave=False)
    try:
        result = calibrate(
            problems, method=args.method, trials=trials, seed=args.seed, sampler=args.sampler,
            local_starts=args.starts if args.starts is not None else DEFAULT_LOCAL_STARTS, storage=args.storage,
            study_name=f"calibrate-{run_data.metadata.name}" if args.storage else None, progress=bar.update if bar else None,
        )
    finally:
        if bar is not None:
            bar.close()

    rail_extra: dict[str, dict[str, Any]] = {}
    for rail, problem in problems.items():
        rail_result = result[rail]
        extra: dict[str, Any] = {}
        print(rail_result.summary())
        if args.holdout > 0:
            errors = holdout_errors(problem, fraction=args.holdout, local_starts=1)
            extra["holdout"] = {"fraction": args.holdout, "calibration_rms_mm": errors.calibration_rms_mm, "holdout_rms_mm": errors.holdout_rms_mm}
            print(f"  hold-out (last {100 * args.holdout:.0f} % of the stretch): calibrated on the rest {errors.calibration_rms_mm:.3f} mm, "
                  f"held out {errors.holdout_rms_mm:.3f} mm RMS")
        if validations:
            direction = problem.options.get("travel_direction", 1)
            extra["validation_rms_mm"] = {}
            for window in validations:
                coordinate = window if direction == 1 else (-window[1], -window[0])
                try:
                    rms = problem.with_stretch(coordinate).values_misfit_rms_mm(rail_result.values)
                    start = problem.with_stretch(coordinate).values_misfit_rms_mm({})
                except ValueError as error:
                    raise ConfigError(f"--validate {window[0]:g}:{window[1]:g}, {rail} rail: {error}") from None
                extra["validation_rms_mm"][f"{window[0]:g}:{window[1]:g}"] = rms
                print(f"  validation {window[0]:g}-{window[1]:g} m: {rms:.3f} mm RMS (start values: {start:.3f})")
        if not args.no_identifiability:
            report = analyse(problem, rail_result)
            extra["identifiability"] = {name: report.levels[name] for name in report.names}
            extra["standard_errors"] = {name: float(value) for name, value in report.standard_errors.items()}
            for line in report.text().splitlines()[-len(report.names):]:
                print(" " + line)
        rail_extra[rail] = extra
    parameters = from_calibration(
        result, problems, run=str(run_data.path or args.run), data_sha256=run_sha256(run_data.path or args.run),
        extra={"command": "trackcal calibrate " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else "trackcal calibrate",
               "run_name": run_data.metadata.name},
        rail_extra=rail_extra,
    )
    save_parameters(args.out, parameters)
    print(f"wrote {args.out} ({result.method}, seed {result.seed}, objective {result.cost:.4g} mm^2, "
          f"{time.perf_counter() - started:.1f} s)")
    return 0
