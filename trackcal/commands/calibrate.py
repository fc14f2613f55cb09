"""``trackcal calibrate RUN [RUN ...] --stretch A:B --out PARAMS.yaml``: fit the chain to the trolley survey.

With several runs (passes over the surveyed stretch at other speeds and/or
in both directions) the first calibrates the chain and all of them the
acquisition system's delay, separated from each pass's GPS bias
(:mod:`trackcal.workflows.timing`); the delay goes to the parameter file's
``timing`` block and is applied on every run processed with it. A later
run without trolley.csv is compared with the first run's survey.

Reads the run folder (trolley.csv required), locates the samples
(:func:`trackcal.positioning.samples.locate_samples`), integrates each channel to the
baseline-corrected axle-box displacement on the milepost grid
(:func:`trackcal.model.gridding.axle_box_displacement`), averages the axles of each
rail, and calibrates the chosen model variant per rail against the trolley
on the stretch (:mod:`calib`). Writes the parameter file (atomic, with
provenance) and prints, per rail, the calibration, hold-out and validation
errors and the identifiability verdicts.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from trackcal.commands.arguments import add_antenna_argument
from trackcal.model.rails import RAILS

__all__ = ["register", "run", "parse_range"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``trackcal calibrate`` and its arguments to the command line's sub-parsers."""
    parser = subparsers.add_parser(
        "calibrate",
        help="calibrate the filter/sensor and vehicle parameters of each rail against the trolley",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_input_arguments(parser)
    _add_search_arguments(parser)
    _add_misfit_arguments(parser)
    _add_timing_arguments(parser)
    _add_chain_arguments(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def _add_input_arguments(parser: argparse.ArgumentParser) -> None:
    """The runs, the stretch, the parameter file, the rails and the model variant with its free parameters."""
    from trackcal.calib.variants import DEFAULT_VARIANT, VARIANTS

    parser.add_argument(
        "runs",
        type=Path,
        nargs="+",
        metavar="RUN",
        help="run folder(s): the first with trolley.csv; more passes over the stretch measure the system delay",
    )
    parser.add_argument(
        "--stretch", required=True, metavar="A:B", help="calibration stretch, mileposts [m], e.g. 38000:38156.5"
    )
    parser.add_argument("--out", required=True, type=Path, metavar="PARAMS.yaml", help="parameter file to write")
    parser.add_argument("--rails", default=",".join(RAILS), help="rails to calibrate (default left,right)")
    parser.add_argument(
        "--variant",
        default=DEFAULT_VARIANT,
        choices=tuple(VARIANTS),
        help=f"model variant (default {DEFAULT_VARIANT}; 'paper' is the paper's L(k), P(k))",
    )
    parser.add_argument(
        "--free",
        default=None,
        metavar="NAMES",
        help="comma-separated free parameters (default: the variant's); others stay frozen",
    )
    parser.add_argument(
        "--fit-offset",
        dest="fit_offset",
        action="store_true",
        default=None,
        help="fit the GPS position offset (default: as the variant)",
    )
    parser.add_argument("--no-fit-offset", dest="fit_offset", action="store_false", help="do not fit the offset")


def _add_search_arguments(parser: argparse.ArgumentParser) -> None:
    """The search: method, sampler, budget, seed and Optuna storage."""
    from trackcal.calib.optimise import METHODS, SAMPLERS

    parser.add_argument(
        "--method", default="hybrid", choices=METHODS, help="search (default hybrid: Optuna then IPOPT)"
    )
    parser.add_argument("--sampler", default="cmaes", choices=SAMPLERS, help="Optuna sampler (default cmaes)")
    parser.add_argument("--trials", type=int, default=None, metavar="N", help="global trials per rail (default 100)")
    parser.add_argument("--starts", type=int, default=3, metavar="N", help="IPOPT starts per rail (default 3)")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="seed (default 0; recorded)")
    parser.add_argument(
        "--storage",
        default=None,
        metavar="URL|FILE.log",
        help="Optuna storage: sqlite:///study.db, or a journal file ending in .log (default in memory)",
    )


def _add_misfit_arguments(parser: argparse.ArgumentParser) -> None:
    """The misfit: band, FFT context, smoothing, hold-out and validation windows, identifiability."""
    parser.add_argument(
        "--band", default="3:70", metavar="SHORT:LONG", help="wavelengths of the misfit [m] (default 3:70)"
    )
    parser.add_argument(
        "--context",
        type=float,
        default=100.0,
        metavar="M",
        help="FFT context on each side of the stretch [m] (default 100; 0 = window is the stretch)",
    )
    parser.add_argument(
        "--smoothing-width",
        type=float,
        default=0.02,
        metavar="RAD_PER_M",
        help="smoothing width of L(k), P(k) [rad/m] (default 0.02)",
    )
    parser.add_argument(
        "--holdout",
        type=float,
        default=0.2,
        metavar="FRACTION",
        help="share of the stretch held out for the hold-out error (default 0.2; 0 = none)",
    )
    parser.add_argument(
        "--validate",
        action="append",
        default=[],
        metavar="A:B",
        help="validation window(s), mileposts [m], not overlapping the stretch (repeatable)",
    )
    parser.add_argument("--no-identifiability", action="store_true", help="skip standard errors and profiles")


def _add_timing_arguments(parser: argparse.ArgumentParser) -> None:
    """The system delay, the GPS bias, the antenna's place and the milepost grid."""
    parser.add_argument(
        "--delay",
        "--latency",
        dest="delay",
        type=float,
        default=None,
        metavar="S",
        help="a known system delay [s] (GPS positions lag the accelerations by it): applied and recorded, "
        "not measured (default: measured on the runs)",
    )
    parser.add_argument(
        "--delay-prior",
        type=float,
        default=0.0,
        metavar="S",
        help="system delay recorded where the runs cannot separate it from their GPS biases [s] (default 0)",
    )
    parser.add_argument(
        "--bias-prior",
        type=float,
        default=None,
        metavar="M",
        help="rms of a pass's along-track GPS bias [m] (default: from each pass's survey tie)",
    )
    add_antenna_argument(parser)
    parser.add_argument(
        "--grid-spacing", type=float, default=0.25, metavar="M", help="milepost grid spacing [m] (default 0.25)"
    )


def _add_chain_arguments(parser: argparse.ArgumentParser) -> None:
    """The chain and passes: which runs fit the chain, the priors, the gain, and the line's options."""
    parser.add_argument(
        "--chain-passes",
        default="line",
        choices=("line", "all", "first"),
        help="line (default): every run given, over its whole length: its survey wherever it lies and "
        "the passes' consistency on blocks of common track (passes at other speeds separate the "
        "sensor from the track); all: every run on the stretch alone; first: the first run on the "
        "stretch (the paper's single-stretch fit)",
    )
    parser.add_argument(
        "--priors",
        default="datasheet",
        metavar="datasheet|none|FILE.yaml",
        help="priors of the sensor variant where the data cannot decide: the accelerometer's datasheet "
        "(default, data/sensors/pcb_354c02_datasheet.yaml), none, or a file of that form",
    )
    parser.add_argument(
        "--gain-by",
        default="misfit",
        choices=("misfit", "amplitude"),
        help="sensor variant: keep the least-squares gain (default), or set it so that the band amplitude "
        "on the survey matches the survey's (a least-squares gain shrinks by the fit's correlation)",
    )
    parser.add_argument(
        "--consistency-weight",
        type=float,
        default=1.0,
        metavar="W",
        help="line: a pass's metre of common track against a metre of survey (default 1)",
    )
    parser.add_argument(
        "--survey-window",
        type=float,
        default=400.0,
        metavar="M",
        help="line: longest window of survey with one mean speed [m] (default 400)",
    )
    parser.add_argument(
        "--block-length",
        type=float,
        default=300.0,
        metavar="M",
        help="line: length of a block of common track [m] (default 300)",
    )
    parser.add_argument(
        "--defect-threshold",
        type=float,
        default=5.0,
        metavar="SD",
        help="line: leave the survey's clear defects out of the misfit, where the band-passed survey "
        "exceeds SD robust standard deviations on either rail, and 15 m on each side (default 5; "
        "0 keeps them): the linear chain holds least there, and on a short stretch they decide the gain",
    )
    parser.add_argument(
        "--map",
        type=Path,
        default=None,
        metavar="MAP",
        help="line: also every run of this line map whose recording is found (by its hash) under "
        "--recordings; the map keeps profiles, not recordings",
    )
    parser.add_argument(
        "--recordings",
        type=Path,
        action="append",
        default=[],
        metavar="DIR",
        help="with --map: a folder holding run folders, searched two levels deep (repeatable; default: "
        "the folder of the first run and the map's folder)",
    )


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


def run(args: argparse.Namespace) -> int:
    from trackcal.calib.optimise import SearchOptions
    from trackcal.workflows.calibrate import calibrate_runs
    from trackcal.workflows.calibration_options import CalibrationOptions
    from trackcal.errors import ConfigError
    from trackcal.io.paramfile import save_parameters
    from trackcal.io.run_reader import read_run

    stretch = parse_range(args.stretch, "--stretch")
    band = parse_range(args.band, "--band")
    validations = [parse_range(text, "--validate") for text in args.validate]
    rails = tuple(r.strip() for r in args.rails.split(",") if r.strip())
    if not args.out.parent.exists():
        raise ConfigError(f"--out {args.out}: folder {args.out.parent} does not exist")
    free = tuple(n.strip() for n in args.free.split(",") if n.strip()) or None if args.free else None
    folders = list(args.runs)
    if args.recordings and args.map is None:
        raise ConfigError("--recordings is for --map: give the line map whose runs to look for")
    if args.map is not None:
        from trackcal.workflows.map_recordings import find_map_recordings

        recordings = find_map_recordings(
            args.map, args.recordings or sorted({args.runs[0].parent, args.map.parent}), exclude=args.runs
        )
        print(recordings.summary())
        folders += [folder for _, folder in recordings.found]
    runs = [read_run(folders[0], require_trolley=True)] + [read_run(folder) for folder in folders[1:]]
    options = CalibrationOptions(
        rails=rails,
        variant=args.variant,
        free=free,
        fit_offset=args.fit_offset,
        band_m=band,
        context_m=args.context,
        smoothing_width_rad_per_m=args.smoothing_width,
        search=SearchOptions(
            method=args.method,
            trials=args.trials,
            seed=args.seed,
            sampler=args.sampler,
            local_starts=args.starts,
            storage=args.storage,
        ),
        holdout_fraction=args.holdout,
        validation_windows_m=tuple(validations),
        identifiability=not args.no_identifiability,
        delay_s=args.delay,
        delay_prior_s=args.delay_prior,
        bias_prior_m=args.bias_prior,
        antenna_from_axle1_m=args.antenna_from_axle1,
        grid_spacing_m=args.grid_spacing,
        chain_passes=args.chain_passes,
        consistency_weight=args.consistency_weight,
        priors_file=args.priors,
        gain_by=args.gain_by,
        survey_window_m=args.survey_window,
        block_length_m=args.block_length,
        defect_threshold_sd=args.defect_threshold,
        progress=not args.no_progress,
        command="trackcal calibrate " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else "trackcal calibrate",
    )
    outcome = calibrate_runs(runs, stretch, options)
    save_parameters(args.out, outcome.parameters)
    result = outcome.result
    timing = outcome.parameters.timing
    print(
        f"wrote {args.out} ({result.method}, seed {result.seed}, "
        f"objective {result.cost:.4g} mm^2, {outcome.wall_time_s:.1f} s; "
        f"system delay {timing.delay_s:+.4f} s, {timing.method})"
    )
    return 0
