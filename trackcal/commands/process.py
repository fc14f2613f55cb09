"""``trackcal process RUN [--params FILE] [--map MAP] --out DIR``: profiles, defects and a processing log.

With ``--map`` the run is registered to the line map MAP (created if absent)
and added to it, and DIR holds the registered run (the map's frame).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from trackcal.model.rails import RAILS

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "process",
        help="vertical rail profiles and NRV defects from a run folder",
        description=(
            "Process a run folder (format run/1): GPS to milepost, double integration with baseline "
            "correction, L(k) and P(k), quarter-bogie inversion. Writes DIR/profile.csv, DIR/defects.csv and "
            "DIR/processing-log.{txt,json}; on an error nothing is written and the exit status is non-zero."
        ),
    )
    parser.add_argument("run", type=Path, help="run folder (or its run.yaml)")
    parser.add_argument("--params", type=Path, default=None, metavar="FILE",
                        help="parameter file (calibrated, or a shipped set); default: the paper's Table 2 and Table 3")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    parser.add_argument("--map", type=Path, default=None, metavar="MAP",
                        help="line map (SQLite file, created if absent): register the run to it, add it, write the registered run")
    parser.add_argument("--delay", "--latency", dest="delay", type=float, default=None, metavar="S",
                        help="system delay [s]: GPS positions lag the accelerations by this (default: the parameter file's "
                             "timing block, 0 without one)")
    parser.add_argument("--antenna-from-axle1", "--axle-ahead-of-antenna", dest="antenna_from_axle1", type=float, default=None,
                        metavar="M", help="GPS antenna's place from axle 1 (the leading axle) towards axle 2 [m] "
                                          "(default: run.yaml's vehicle.antenna_from_axle1_m, 0 without it)")
    parser.add_argument("--line-speed", type=float, default=None, metavar="KM_PER_H",
                        help="line speed for the NRV variation limit [km/h] (default: the run's highest speed)")
    parser.add_argument("--grid-spacing", type=float, default=0.25, metavar="M", help="output grid spacing [m]")
    parser.add_argument("--leading-axle-only", action="store_true", help="do not fuse the trailing axle")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from trackcal.model.chain_types import ChainOptions
    from trackcal.workflows.process import ProcessingOptions, process_run, resolve_parameters, write_outputs
    from trackcal.io.run_reader import read_run

    run_data = read_run(args.run)
    parameters = resolve_parameters(run_data, args.params)
    options = ProcessingOptions(
        chain=ChainOptions(grid_spacing_m=args.grid_spacing, fuse_axles=not args.leading_axle_only,
                           smoothing_width_rad_per_m=parameters.smoothing_width_rad_per_m),
        delay_s=args.delay,
        antenna_from_axle1_m=args.antenna_from_axle1,
        line_speed_km_per_h=args.line_speed,
    )
    result = process_run(run_data, parameters, options)
    if args.map is not None:
        return _into_map(args, run_data, result)
    paths = write_outputs(result, run_data, args.out)
    counts = {rail: sum(1 for d in result.defects if d.rail == rail) for rail in RAILS}
    print(f"processed {run_data.metadata.name!r} with {result.parameter_source}")
    print(f"milepost {result.milepost_m[0]:.1f} to {result.milepost_m[-1]:.1f} m, "
          f"NRV defects: left {counts['left']}, right {counts['right']}")
    for note in result.notes:
        if note.lower().startswith(("warning", "no ", "missing")):
            print(f"note: {note}")
    print(f"wrote {paths['profile']}, {paths['defects']}, {paths['log_text']}")
    return 0


def _into_map(args: argparse.Namespace, run_data, result) -> int:
    from trackcal.linemap.store import add_run
    from trackcal.workflows.linemap import write_registered_outputs

    added = add_run(args.map, result, run_data, parameter_file=args.params)
    paths = write_registered_outputs(added, result, run_data, args.out)
    record = added.record
    quality = f"correlation {record.correlation:.3f}" if record.status == "registered" or added.registration else "entered on its own positions"
    print(f"processed {run_data.metadata.name!r} with {result.parameter_source}")
    print(f"added to {args.map} as {record.run_id} ({record.status}, {quality}, correction {record.correction_rms_m:.2f} m rms); "
          f"the map holds {len(added.snapshot.runs)} runs")
    print(f"wrote {paths['profile']}, {paths['defects']}, {paths['log_text']}")
    return 0
