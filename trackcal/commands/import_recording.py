"""``trackcal import --accel FILE --gps FILE --meta META.yaml --out RUN [--clock-offset SECONDS]``: a logger's files.

Into one run folder (format run/1), with ``import-provenance.json``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "import",
        help="a logger's recording (TDMS, MDF4 or CSV accelerations; NMEA, GPX or CSV GPS) into a run folder",
        description=(
            "Read the accelerations (NI TDMS .tdms, ASAM MDF4 .mf4, or a CSV export with the columns named by "
            "META.yaml's sources) and the GPS log (NMEA 0183 .nmea/.txt/.log, GPX .gpx, or CSV), convert the units "
            "to the run format's, put the GPS times on the accelerometer clock (the files' absolute times, "
            "--clock-offset, or an estimate from the inter-axle delay against the GPS speed, with its uncertainty), "
            "and write RUN (format run/1, accel.parquet for long recordings) with RUN/import-provenance.json: every "
            "source file's sha256 and every choice made. Bad NMEA sentences, no-fix epochs and the like are counted "
            "and reported; a file that cannot give a run is refused with one error, and nothing is written."
        ),
    )
    parser.add_argument(
        "--accel", type=Path, required=True, metavar="FILE", help="accelerations: .tdms, .mf4 (.mdf) or .csv"
    )
    parser.add_argument(
        "--gps", type=Path, required=True, metavar="FILE", help="GPS log: .nmea (.txt, .log), .gpx or .csv"
    )
    parser.add_argument(
        "--meta",
        type=Path,
        required=True,
        metavar="META.yaml",
        help="run.yaml's schema, each channel with its source (see 'Import metadata' in docs/run-format.md)",
    )
    parser.add_argument(
        "--out", type=Path, required=True, metavar="RUN", help="the run folder to write (must not exist, or be empty)"
    )
    parser.add_argument(
        "--clock-offset",
        type=float,
        default=None,
        metavar="SECONDS",
        help="accelerometer-clock time [s] of the GPS log's first fix kept (default: from the files' absolute "
        "times, else estimated)",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from trackcal.workflows.recording_import import PROVENANCE_FILE, ImportOptions, import_recording

    result = import_recording(
        args.accel, args.gps, args.meta, args.out, ImportOptions(clock_offset_s=args.clock_offset)
    )
    clock = result.clock
    sigma = f" +- {clock['uncertainty_s']:.3f} s" if clock.get("uncertainty_s") is not None else ""
    print(f"imported {result.rows} samples and {result.fixes} GPS fixes into {result.path} ({result.accel_file})")
    print(f"clock offset {clock['offset_s']:.3f} s{sigma} ({clock['method']})")
    if "check" in clock:
        print(
            f"check: {clock['check']}"
            + ("" if clock.get("check_agrees") else " (note: more than the check's tolerance)")
        )
    elif "failed" in clock.get("estimate", {}):
        print(f"check: no estimate from the signals ({clock['estimate']['failed']})")
    if result.outside:
        print(f"note: {result.outside} GPS fix(es) outside the accelerations' time span left out")
    defects = {
        key: value
        for key, value in result.gps_counts.items()
        if key in ("truncated", "bad_checksum", "unparseable", "no_fix", "empty_fields", "non_monotonic", "no_time")
        and value
    }
    if defects:
        print(
            "GPS log: "
            + ", ".join(f"{key.replace('_', ' ')} {value}" for key, value in defects.items())
            + " (left out)"
        )
    print(f"wrote {result.path / 'run.yaml'}, {result.path / PROVENANCE_FILE}")
    return 0
