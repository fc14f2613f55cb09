"""``trackcal process RUN [RUN ...] [--params FILE] [--map MAP] --out DIR``:
profiles, defects and a processing log; days of service; fleets.

With ``--map`` a single run is registered to the line map MAP (created if
absent) and added to it, and DIR holds the registered run (the map's frame);
every processed pass of a day, and every run of a fleet, is added the same
way (the store makes each add one transaction).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from trackcal.commands.arguments import add_positioning_arguments

from trackcal.model.rails import RAILS

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "process",
        help="vertical rail profiles and NRV defects from run folders (a run, a day of service, a fleet)",
        description=(
            "Process a run folder (format run/1): GPS to milepost, double integration with baseline "
            "correction, L(k) and P(k), quarter-bogie inversion. One pass: writes DIR/profile.csv, DIR/defects.csv and "
            "DIR/processing-log.{txt,json}. A day of service "
            "(reference.travel: both, or accel.parquet): finds the passes "
            "and writes DIR/passes.csv, DIR/passes/NNN/{profile,defects}.csv, DIR/day-summary.{txt,json} and "
            "DIR/day-timeline.png. Several RUNs (a fleet): each into DIR/<run-name>/ with a DONE marker, "
            "DIR/fleet-summary.csv; runs already done are skipped, broken ones reported. On an error nothing is "
            "written for that run; the exit status is 1 if any run failed, 2 for bad usage or a bad single run."
        ),
    )
    parser.add_argument("run", type=Path, nargs="+", help="run folder(s) (or their run.yaml)")
    parser.add_argument(
        "--params",
        type=Path,
        default=None,
        metavar="FILE",
        help="parameter file (calibrated, or a shipped set); default: the paper's Table 2 and Table 3",
    )
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    parser.add_argument(
        "--map",
        type=Path,
        default=None,
        metavar="MAP",
        help="line map (SQLite file, created if absent): register the run to it, add it, write the registered run; "
        "for a day of service every processed pass, for a fleet every run",
    )
    add_positioning_arguments(parser, antenna_note="; for a day of service, from the physical axle 1")
    parser.add_argument(
        "--line-speed",
        type=float,
        default=None,
        metavar="KM_PER_H",
        help="line speed for the NRV variation limit [km/h] (default: the run's highest speed)",
    )
    parser.add_argument("--grid-spacing", type=float, default=0.25, metavar="M", help="output grid spacing [m]")
    parser.add_argument("--leading-axle-only", action="store_true", help="do not fuse the trailing axle")
    parser.add_argument(
        "--chain",
        choices=("auto", "local_speed", "spatial", "paper"),
        default="auto",
        help="signal chain: 'auto' (default) the local-speed chain where the speed varies (a start, a stop, "
        "braking to rest; docs/variable-speed.md) and the spatial one otherwise; 'spatial' the paper's "
        "constant-speed form on the milepost grid; 'paper' the paper's order (FFT in time)",
    )
    parser.add_argument(
        "--passes",
        action="store_true",
        help="treat the run as a day of service (find passes) even if run.yaml does not say travel: both",
    )
    parser.add_argument(
        "--min-pass-length",
        type=float,
        default=200.0,
        metavar="M",
        help="a day's pass (or piece) shorter than this is skipped [m] (default 200)",
    )
    parser.add_argument("--jobs", type=int, default=1, metavar="N", help="fleet: worker processes (default 1)")
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="fleet: a Dask scheduler address, or 'local' / 'local:N' for a local Dask cluster",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from trackcal.errors import ConfigError

    if args.jobs < 1:
        raise ConfigError(f"--jobs must be at least 1, got {args.jobs}")
    if len(args.run) > 1 or args.scheduler is not None:
        return _fleet(args)
    return _one(args)


def _options(args, parameters):
    from trackcal.model.chain_types import ChainOptions
    from trackcal.workflows.process import ProcessingOptions

    return ProcessingOptions(
        chain=ChainOptions(
            grid_spacing_m=args.grid_spacing,
            fuse_axles=not args.leading_axle_only,
            smoothing_width_rad_per_m=parameters.smoothing_width_rad_per_m,
            mode=args.chain,
        ),
        delay_s=args.delay,
        antenna_from_axle1_m=args.antenna_from_axle1,
        line_speed_km_per_h=args.line_speed,
    )


def _one(args: argparse.Namespace) -> int:
    from trackcal.io.run_reader import read_run
    from trackcal.workflows.day import DayOptions, check_single_pass, day_summary_text, is_day_run, process_day
    from trackcal.workflows.process import process_run, resolve_parameters, write_outputs

    folder = args.run[0]
    parameters = resolve_parameters(None, args.params)
    options = _options(args, parameters)
    if args.passes or is_day_run(folder):
        day = process_day(
            folder,
            parameters,
            DayOptions(
                processing=options,
                min_pass_length_m=args.min_pass_length,
                progress=not args.no_progress,
                map_path=args.map,
                parameter_file=args.params,
            ),
            args.out,
        )
        print(day_summary_text(day.summary()), end="")
        print(
            f"wrote {args.out / 'passes.csv'}, {args.out / 'passes'}/NNN/, "
            f"{args.out / 'day-summary.txt'}, {args.out / 'day-timeline.png'}"
        )
        return 0
    run_data = read_run(folder)
    check_single_pass(run_data)
    result = process_run(run_data, parameters, options)
    if args.map is not None:
        return _into_map(args, run_data, result)
    paths = write_outputs(result, run_data, args.out)
    counts = {rail: sum(1 for d in result.defects if d.rail == rail) for rail in RAILS}
    print(f"processed {run_data.metadata.name!r} with {result.parameter_source}")
    print(
        f"milepost {result.milepost_m[0]:.1f} to {result.milepost_m[-1]:.1f} m, "
        f"NRV defects: left {counts['left']}, right {counts['right']}"
    )
    for note in result.notes:
        if note.lower().startswith(("warning", "no ", "missing")):
            print(f"note: {note}")
    print(f"wrote {paths['profile']}, {paths['defects']}, {paths['log_text']}")
    return 0


def _into_map(args: argparse.Namespace, run_data, result) -> int:
    from trackcal.linemap.store import AddedRun, add_run, load_snapshot
    from trackcal.positioning.registration import RegistrationRejected
    from trackcal.workflows.linemap import write_registered_outputs

    try:
        added = add_run(args.map, result, run_data, parameter_file=args.params)
    except RegistrationRejected as rejected:
        if rejected.reason != "duplicate":
            raise
        # the same data with the same parameters is in the map already (an earlier call whose outputs were
        # lost, say): nothing is added, and DIR gets the run as the map holds it
        added = AddedRun.stored(load_snapshot(args.map), rejected.run_id)
        paths = write_registered_outputs(added, result, run_data, args.out)
        print(
            f"{run_data.metadata.name!r} is already in {args.map} as {added.run_id} "
            f"(same data, same parameters): nothing added; "
            f"wrote {paths['profile']}, {paths['defects']}, {paths['log_text']} from the map"
        )
        return 0
    paths = write_registered_outputs(added, result, run_data, args.out)
    record = added.record
    quality = (
        f"correlation {record.correlation:.3f}"
        if record.status == "registered" or added.registration
        else "entered on its own positions"
    )
    print(f"processed {run_data.metadata.name!r} with {result.parameter_source}")
    print(
        f"added to {args.map} as {record.run_id} ({record.status}, "
        f"{quality}, correction {record.correction_rms_m:.2f} m rms); "
        f"the map holds {len(added.snapshot.runs)} runs"
    )
    print(f"wrote {paths['profile']}, {paths['defects']}, {paths['log_text']}")
    return 0


def _fleet(args: argparse.Namespace) -> int:
    from trackcal.sweep.fleet import process_fleet, summary_table_text

    result = process_fleet(
        args.run,
        args.out,
        jobs=args.jobs,
        scheduler=args.scheduler,
        params=args.params,
        options={
            "delay_s": args.delay,
            "antenna_from_axle1_m": args.antenna_from_axle1,
            "line_speed_km_per_h": args.line_speed,
        },
        chain={"grid_spacing_m": args.grid_spacing, "fuse_axles": not args.leading_axle_only},
        day={"min_pass_length_m": args.min_pass_length},
        force_day=args.passes,
        progress=not args.no_progress,
        map_path=args.map,
    )
    print(summary_table_text(result.rows))
    print(f"wrote {result.summary_path}")
    if result.failed:
        print(
            f"trackcal process: {len(result.failed)} of {len(result.rows)} run(s) failed (see above)", file=sys.stderr
        )
        return 1
    return 0
