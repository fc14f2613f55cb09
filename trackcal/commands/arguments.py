"""Options that several subcommands take alike (argparse only).

:func:`add_positioning_arguments` adds ``--delay`` and ``--antenna-from-axle1``, the two corrections of where the
GPS puts the accelerations, to ``trackcal process`` and ``trackcal validate`` (``trackcal calibrate`` measures the
delay and words its own).
"""

from __future__ import annotations

import argparse

__all__ = ["add_positioning_arguments"]


def add_positioning_arguments(parser: argparse.ArgumentParser, *, antenna_note: str = "") -> None:
    """Add ``--delay`` (alias ``--latency``) and ``--antenna-from-axle1`` (alias ``--axle-ahead-of-antenna``).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    antenna_note : str
        Said after the antenna's default in its help (e.g. ``"; for a day of service, from the physical axle 1"``).

    Returns
    -------
    None
        ``args.delay`` (system delay [s]: GPS positions lag the accelerations by this) and ``args.antenna_from_axle1``
        (the antenna's place from axle 1 towards axle 2 [m]) are floats, None when not given.
    """
    parser.add_argument(
        "--delay",
        "--latency",
        dest="delay",
        type=float,
        default=None,
        metavar="S",
        help="system delay [s]: GPS positions lag the accelerations by this (default: the parameter file's "
        "timing block, 0 without one)",
    )
    parser.add_argument(
        "--antenna-from-axle1",
        "--axle-ahead-of-antenna",
        dest="antenna_from_axle1",
        type=float,
        default=None,
        metavar="M",
        help="GPS antenna's place from axle 1 (the leading axle) towards axle 2 [m] "
        f"(default: run.yaml's vehicle.antenna_from_axle1_m, 0 without it{antenna_note})",
    )
