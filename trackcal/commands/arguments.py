"""Options that several subcommands take alike (argparse only).

:func:`add_positioning_arguments` adds ``--delay`` and ``--antenna-from-axle1``, the two corrections of where the
GPS puts the accelerations, to ``trackcal process`` and ``trackcal validate`` (``trackcal calibrate`` measures the
delay and words its own, and takes the antenna's option alone, :func:`add_antenna_argument`).
"""

from __future__ import annotations

import argparse

__all__ = ["add_antenna_argument", "add_positioning_arguments"]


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
    add_antenna_argument(parser, note=antenna_note)


def add_antenna_argument(parser: argparse.ArgumentParser, *, note: str = "") -> None:
    """Add ``--antenna-from-axle1`` (alias ``--axle-ahead-of-antenna``), the GPS antenna's place on the bogie.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    note : str
        Said after the default in the help.

    Returns
    -------
    None
        ``args.antenna_from_axle1`` is the antenna's place from axle 1 towards axle 2 [m], None when not given.
    """
    parser.add_argument(
        "--antenna-from-axle1",
        "--axle-ahead-of-antenna",
        dest="antenna_from_axle1",
        type=float,
        default=None,
        metavar="M",
        help="GPS antenna's place from axle 1 (the leading axle) towards axle 2 [m] "
        f"(default: run.yaml's vehicle.antenna_from_axle1_m, 0 without it{note})",
    )
