"""``trackcal demo --out DIR``: the main job on the embedded default line."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "demo",
        help="calibrate on the paper's 156.5 m stretch, validate over 1500 m, assess, report (default line)",
        description=(
            "On the embedded default line (a simulated recording of Alicante tram line 1, 37+642 to 40+038): "
            "calibrate both rails on the paper's 156.5 m stretch, validate over 1500 m that do not overlap it, "
            "assess the track by NRV 7-3-5.5 and write a report (HTML and PDF)."
        ),
    )
    parser.add_argument(
        "--out", type=Path, default=Path("out/demo"), metavar="DIR", help="output folder (default out/demo)"
    )
    parser.add_argument("--run", type=Path, default=None, metavar="RUN", help="another run folder with trolley.csv")
    parser.add_argument("--stretch", default="37800:37956.5", metavar="A:B", help="calibration stretch [m]")
    parser.add_argument("--window", default="38100:39600", metavar="A:B", help="validation window [m]")
    parser.add_argument("--seed", type=int, default=0, help="seed of the global search (default 0)")
    parser.add_argument("--trials", type=int, default=None, help="Optuna trials per rail")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from trackcal.commands.calibrate import parse_range
    from trackcal.commands.validate import print_headline
    from trackcal.workflows.demo import DemoSettings, run_demo

    settings = DemoSettings(
        run_folder=args.run,
        stretch_m=parse_range(args.stretch, "--stretch"),
        window_m=parse_range(args.window, "--window"),
        seed=args.seed,
        trials=args.trials,
    )
    outcome = run_demo(args.out, settings, progress=not args.no_progress)
    print("headline (sensor model calibrated on the stretch, judged on the window):")
    print_headline(outcome["headline"])
    print("the three parameter sets on the same window (r D2 | RMSE D1+D2 [mm] | defects matched/missed/invented):")
    for label, result in outcome["outcomes"].items():
        cells = []
        for rail, comparison in result.result.rails.items():
            matching = result.result.defects.for_rail(rail)
            cells.append(
                f"{rail} {comparison.agreement['D2'].pearson_r:.2f} | {comparison.agreement['D1+D2'].rmse_mm:.2f} | "
                f"{len(matching.pairs)}/{len(matching.missed)}/{len(matching.invented)}"
            )
        print(f"  {label:26s} " + ";  ".join(cells))
    print(f"report: {outcome['paths']['html']}")
    print(f"        {outcome['paths']['pdf']}")
    print(
        f"parameters: {Path(args.out) / 'parameters-sensor.yaml'}; "
        f"profile and defects of the whole run: {Path(args.out) / 'process'}"
    )
    return 0
