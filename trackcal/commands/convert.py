"""``trackcal convert RUN --to parquet --out DIR``: a run folder with accel.parquet instead of accel.csv."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "convert",
        help="convert a run folder's accel.csv to accel.parquet (or back)",
        description=(
            "Write a copy of a run folder with accel.parquet (same columns as accel.csv, read by row groups) instead "
            "of accel.csv, or back to CSV. The accelerations are streamed (memory stays bounded), checked as "
            "trackcal process checks them, and the new folder appears "
            "whole or not at all; the original is never altered."
        ),
    )
    parser.add_argument("run", type=Path, help="run folder")
    parser.add_argument(
        "--to", choices=("parquet", "csv"), required=True, help="format of the accelerations in the copy"
    )
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="the new run folder (must not exist)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from trackcal.io.convert import convert_run

    result = convert_run(args.run, args.out, to=args.to)
    print(
        f"wrote {result.path} ({result.rows} rows, {result.accel_bytes / 1e6:.1f} MB of accelerations, "
        f"{result.seconds:.1f} s)"
    )
    return 0
