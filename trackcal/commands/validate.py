"""``trackcal validate RUN --params PARAMS --window A:B --out DIR``: inertial against trolley."""

from __future__ import annotations

import argparse
from pathlib import Path

from trackcal.commands.arguments import add_positioning_arguments

__all__ = ["register", "run", "print_headline"]


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "validate",
        help="compare the inertial profile with the trolley over a window; metrics.json, figures, report",
        description=(
            "Process RUN with PARAMS and compare the profile of each rail with the trolley over the window: the "
            "paper's t-test (assumptions checked), r, RMSE and maximum error per EN 13848 band, lag, Bland-Altman, "
            "SD per 200 m and NRV defect location. Writes DIR/metrics.json, DIR/figures/*.png, DIR/report.html "
            "and DIR/report.pdf. The window must not overlap the calibration stretch unless --allow-overlap."
        ),
    )
    parser.add_argument("run", type=Path, help="run folder with trolley.csv")
    parser.add_argument(
        "--params",
        type=Path,
        default=None,
        metavar="FILE",
        help="parameter file (default: the paper's Table 2 and Table 3)",
    )
    parser.add_argument("--window", required=True, metavar="A:B", help="validation window, mileposts [m]")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    parser.add_argument(
        "--allow-overlap",
        action="store_true",
        help="accept a window that overlaps the calibration stretch (said in the report)",
    )
    add_positioning_arguments(parser)
    parser.add_argument(
        "--line-speed", type=float, default=None, metavar="KM_PER_H", help="line speed for the NRV limit"
    )
    parser.add_argument(
        "--map",
        type=Path,
        default=None,
        metavar="MAP",
        help="line map of the line: its runs, corrections and fused profile against this trolley go into "
        "the report, and its interactive page is written as DIR/line.html and linked from it",
    )
    parser.set_defaults(func=run)


def print_headline(headline: dict, indent: str = "  ") -> None:
    from trackcal.report.document import format_value

    for label, value in headline.items():
        print(f"{indent}{label}: {format_value(value)}")


def run(args: argparse.Namespace) -> int:
    from trackcal.model.chain_types import ChainOptions
    from trackcal.workflows.validate import gain_standard_error, validate_run, write_validation
    from trackcal.commands.calibrate import parse_range
    from trackcal.workflows.process import ProcessingOptions, resolve_parameters
    from trackcal.io.run_reader import read_run

    window = parse_range(args.window, "--window")
    line_map = None
    if args.map is not None:
        from trackcal.commands.map_view import load_map

        line_map = load_map(args.map)  # read first: a bad map stops the command before any work
    run_data = read_run(args.run, require_trolley=True)
    parameters = resolve_parameters(run_data, args.params)
    options = ProcessingOptions(
        chain=ChainOptions(smoothing_width_rad_per_m=parameters.smoothing_width_rad_per_m),
        delay_s=args.delay,
        antenna_from_axle1_m=args.antenna_from_axle1,
        line_speed_km_per_h=args.line_speed,
    )
    outcome = validate_run(run_data, parameters, window, allow_overlap=args.allow_overlap, options=options)
    sections = []
    if line_map is not None:
        from trackcal.linemap.store import trolley_mileposts
        from trackcal.report.linemap_figures import linemap_section

        trolley = run_data.trolley
        sections.append(
            linemap_section(
                line_map,
                window_m=(window[0], min(window[1], window[0] + 150.0)),
                trolley=(trolley_mileposts(run_data), {"left": trolley.z_left_mm, "right": trolley.z_right_mm}),
            )
        )
    paths = write_validation(
        outcome,
        args.out,
        title=f"trackcal validation: {run_data.metadata.name}",
        extra_sections=sections,
        line_map=line_map,
    )
    print(
        f"validated {run_data.metadata.name!r} over "
        f"{window[0]:.1f}-{window[1]:.1f} m with {outcome.processing.parameter_source}"
    )
    print_headline(outcome.result.headline())
    for rail in outcome.inertial_mm:
        se = gain_standard_error(outcome.processing.parameters, rail, None, bands=("D1",))
        if se is not None:
            table = outcome.processing.parameters.provenance["rails"][rail]["uncertainty"]["gain_standard_error"]
            print(
                f"  {rail}: calibrated chain gain standard error "
                + ", ".join(
                    f"{band} " + "/".join(f"{100 * v:.1f}" for v in row.values()) + " %" for band, row in table.items()
                )
                + f" at {'/'.join(k.split('_')[0] for k in next(iter(table.values())))} km/h "
                f"(the profile figure shows the band)"
            )
    for note in outcome.notes:
        print(f"note: {note}")
    print(
        f"wrote {paths['metrics']}, {paths['html']}, {paths['pdf']}"
        + (f", {paths['line_view']}" if "line_view" in paths else "")
    )
    return 0
