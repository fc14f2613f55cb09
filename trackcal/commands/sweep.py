"""``trackcal sweep FILE``: run the cases of an experiment file, resumably.

Examples::

    trackcal sweep experiments/stretch-length.yaml --jobs 2
    trackcal sweep experiments/optimisers.yaml --list
    trackcal sweep experiments/vehicle-priors.yaml --scheduler tcp://head:8786 \\
        --storage postgresql://trackcal:trackcal@head:5432/trackcal

Run it again after an interruption (even kill -9): finished cases are
skipped, interrupted Optuna studies continue.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

DESCRIPTION = "run the cases of an experiment file (YAML): calibrate and validate each, resumably"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "sweep",
        help=DESCRIPTION,
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("file", type=Path, metavar="FILE", help="experiment file (YAML), see experiments/")
    parser.add_argument(
        "--jobs", "-j", type=int, default=1, metavar="N", help="cases in parallel: worker processes (default 1)"
    )
    parser.add_argument(
        "--out", type=Path, default=None, metavar="DIR", help="output folder (default out/sweeps/<name>)"
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run the cases on a Dask cluster (tcp://host:8786), or 'local' for a local one of N workers "
        "(extra: pip install 'trackcal[dask]')",
    )
    parser.add_argument(
        "--storage",
        default=None,
        metavar="URL",
        help="Optuna storage: sqlite:///FILE (default <out>/optuna.db), journal:FILE, "
        "postgresql://user:password@host:5432/db (extra 'postgres'), or memory",
    )
    parser.add_argument(
        "--shared-studies",
        action="store_true",
        help="other sweeps search the same studies in the same (PostgreSQL) storage at the same time",
    )
    parser.add_argument(
        "--runner",
        default=None,
        metavar="MODULE:FUNCTION",
        help="case runner (default trackcal.sweep:run_calibration_case; "
        "trackcal.sweep:synthetic_case_runner needs no data)",
    )
    parser.add_argument("--list", action="store_true", help="list the cases and exit")
    parser.add_argument("--no-plots", action="store_true", help="do not write the summary plots")
    parser.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from trackcal.sweep.experiments import load_experiment
    from trackcal.sweep.driver import run_sweep
    from trackcal.sweep.expand import expand_cases, swept_axes

    experiment = load_experiment(args.file)
    if args.list:
        cases = expand_cases(experiment)
        axes = swept_axes(cases)
        print(
            f"{experiment.name}: {len(cases)} case{'s' if len(cases) != 1 else ''}; "
            f"swept: {', '.join(axes) or '-'}; seeds: {experiment.seed_list()}"
        )
        for case in cases:
            values = ", ".join(f"{axis}={case.axes[axis]}" for axis in axes if axis in case.axes)
            print(f"  {case.index:4d}  {case.case_id}  seed={case.seed}  {values}")
        return 0
    try:
        result = run_sweep(
            experiment,
            args.out,
            jobs=args.jobs,
            scheduler=args.scheduler,
            storage=args.storage,
            runner=args.runner,
            shared_studies=args.shared_studies,
            progress=not args.quiet,
            plots=False if args.no_plots else None,
        )
    except KeyboardInterrupt:
        print("trackcal sweep: interrupted; run the same command again to continue", file=sys.stderr)
        return 130
    print(
        f"{experiment.name}: {len(result.table)}/{len(result.cases)} cases done "
        f"({len(result.ran)} run now, {len(result.skipped)} already done, {len(result.failed)} failed) "
        f"in {result.wall_time_s:.1f} s"
    )
    print(
        f"results: {result.results_csv}"
        + (f", {result.results_parquet}" if result.results_parquet else " (no pyarrow: no Parquet)")
    )
    if result.plots:
        print(f"plots: {result.plots[0].parent} ({len(result.plots)} files)")
    by_message: dict[str, list[str]] = {}
    for case_id, message in result.failed.items():
        by_message.setdefault(message, []).append(case_id)
    for message, case_ids in by_message.items():
        which = case_ids[0] if len(case_ids) == 1 else f"{len(case_ids)} cases ({case_ids[0]}, ...)"
        print(f"failed: {which}: {message}", file=sys.stderr)
    if result.failed:
        print(f"tracebacks: {result.out_dir / 'failed'}; run the same command again to retry them", file=sys.stderr)
    return 0 if not result.failed else 1
