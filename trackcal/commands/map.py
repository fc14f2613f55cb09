"""``trackcal map show|export|trend|defects|view MAP``:
read a line map (see docs/line-map.md; the page of ``view``: docs/line-view.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from trackcal.commands.map_view import add_view_parser, run_view

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "map",
        help="show, export, trend, list the defects of or view a line map",
        description="Read a line map made by `trackcal process RUN --params "
        "P --map MAP --out DIR` (an SQLite file, docs/line-map.md).",
    )
    actions = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    show = actions.add_parser("show", help="runs, coverage, registration quality and frame")
    show.add_argument("map", type=Path, help="line map file")
    export = actions.add_parser("export", help="fused profile.csv and defects.csv (run-format output format)")
    export.add_argument("map", type=Path, help="line map file")
    export.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    trend = actions.add_parser("trend", help="EN 13848-6 SD per 200 m per run, its trend, defect growth: CSV and plots")
    trend.add_argument("map", type=Path, help="line map file")
    trend.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    defects = actions.add_parser(
        "defects", help="the maintenance list: defect tracks, growth and forecast, most urgent first"
    )
    defects.add_argument("map", type=Path, help="line map file")
    defects.add_argument(
        "--out", type=Path, required=True, metavar="DIR", help="output folder (defects.csv, provenance.json)"
    )
    add_view_parser(actions)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from trackcal.linemap.store import load_snapshot
    from trackcal.workflows.linemap import export_map, map_summary, write_maintenance_list, write_trend

    if args.action == "view":
        return run_view(args)
    snapshot = load_snapshot(args.map)
    if args.action == "show":
        print(map_summary(snapshot), end="")
        return 0
    if args.action == "export":
        paths = export_map(snapshot, args.out)
        fused = sum(1 for d in snapshot.defects if d.run_id is None)
        print(
            f"fused profile of {len(snapshot.runs)} runs, {fused} NRV defects; "
            f"wrote {paths['profile']}, {paths['defects']}, {paths['uncertainty']}"
        )
        return 0
    if args.action == "defects":
        paths = write_maintenance_list(snapshot, args.out)
        dated = sum(1 for r in snapshot.runs if r.started_utc)
        print(
            f"{len(snapshot.defect_tracks)} defect tracks over {len(snapshot.runs)} runs "
            f"({dated} dated); wrote {paths['defects']}"
        )
        return 0
    paths = write_trend(snapshot, args.out)
    print(
        f"trend of {len(snapshot.runs)} runs over "
        f"{len({(t.segment_start_m, t.rail) for t in snapshot.trend})} rail segments of 200 m; "
        f"wrote {paths['trend']}, {paths['summary']}, {paths['defects']} and the figures"
    )
    return 0
