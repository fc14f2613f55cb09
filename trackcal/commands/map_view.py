"""``trackcal map view MAP --out line.html``: the line map as one interactive, self-contained page.

:mod:`trackcal.commands.map` adds ``view`` to its actions with
:func:`add_view_parser` and hands it to :func:`run_view`. The map is read by
:func:`trackcal.linemap.store.load_snapshot`.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

__all__ = ["add_view_parser", "run_view", "load_map"]


def add_view_parser(map_subparsers: argparse._SubParsersAction) -> None:
    """Add ``view`` to the subcommands of ``trackcal map``."""
    parser = map_subparsers.add_parser(
        "view",
        help="the map as one interactive HTML page (works offline)",
        description=(
            "Write the line map as one self-contained HTML page (Bokeh, its JavaScript inside the file): the "
            "fused profile of each rail with its uncertainty band, every registered run (click the legend to "
            "hide or show one), the trolley where surveyed, the NRV defects with a table that jumps to each, "
            "the position correction of every run, the EN 13848-6 standard deviation per 200 m and its trend. "
            "Curves are min-max decimated for display (no peak is lost); finer copies are shown on zoom."
        ),
    )
    parser.add_argument("map", type=Path, metavar="MAP", help="line map file")
    parser.add_argument("--out", type=Path, required=True, metavar="FILE", help="HTML file to write")
    parser.add_argument("--title", default=None, help="title of the page (default: 'line map: LINE')")
    parser.add_argument(
        "--overview-bins",
        type=int,
        default=3000,
        metavar="N",
        help="display bins per curve over the whole line (default 3000)",
    )
    parser.add_argument(
        "--detail-budget",
        type=float,
        default=18.0,
        metavar="MB",
        help="megabytes the finer copies for zooming may take in the file (default 18)",
    )
    parser.set_defaults(func=run_view)


def load_map(path: Path) -> Any:
    """The map's :class:`~trackcal.linemap.snapshot.MapSnapshot`; a bad map is one InputError naming the file."""
    from trackcal.linemap.store import load_snapshot

    return load_snapshot(path)


def run_view(args: argparse.Namespace) -> int:
    from trackcal.errors import ConfigError, InputError
    from trackcal.report.line_view import write_line_view

    if args.overview_bins < 10:
        raise ConfigError(f"--overview-bins must be at least 10, got {args.overview_bins}")
    if not args.detail_budget >= 0:
        raise ConfigError(f"--detail-budget must be >= 0 MB, got {args.detail_budget}")
    snapshot = load_map(args.map)
    if not snapshot.runs:
        raise InputError(args.map, "the map holds no run: nothing to view")
    summary = write_line_view(
        snapshot,
        args.out,
        title=args.title,
        overview_bins=args.overview_bins,
        detail_budget_bytes=args.detail_budget * 1e6,
    )
    print(
        f"line map {snapshot.line!r}: {len(snapshot.runs)} runs, {snapshot.milepost_m[0]:.1f} to "
        f"{snapshot.milepost_m[-1]:.1f} m, {len(snapshot.defects)} NRV defects"
    )
    print(
        f"display: min-max bins of {summary.overview_bin_m:g} m over the line; fused profiles at "
        f"{summary.fused_detail_bin_m:g} m in views up to {summary.fused_detail_span_m:.0f} m wide, runs at "
        f"{summary.run_detail_bin_m:g} m in views up to {summary.run_detail_span_m:.0f} m wide"
    )
    print(f"wrote {summary.path} ({summary.size_bytes / 1e6:.1f} MB)")
    return 0
