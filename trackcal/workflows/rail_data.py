"""A run's rail data for the calibration: the gridded axle-box displacement per rail, the survey, start values.

Shared by the single-stretch calibration (:mod:`trackcal.workflows.calibrate`)
and the line calibration (:mod:`trackcal.workflows.line_calibration`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from trackcal.calib.variants import DEFAULT_VARIANT, get_variant
from trackcal.errors import ConfigError, InputError
from trackcal.io.paramfile import start_values
from trackcal.io.run import Run
from trackcal.model.chain_types import ChainOptions
from trackcal.model.gridding import axle_box_displacement, axle_offset_along_travel_m
from trackcal.positioning.samples import locate_samples

__all__ = ["rail_displacements", "survey_of", "problem_start"]


def rail_displacements(
    run_data: Run,
    rails: tuple[str, ...],
    *,
    delay_s: float = 0.0,
    antenna_from_axle1_m: float | None = None,
    grid_spacing_m: float = 0.25,
) -> tuple[dict[str, list[Any]], int, list[str]]:
    """Per rail the gridded axle-box displacement of each of its channels, the travel direction (+1/-1), and notes.

    Positions from :func:`trackcal.positioning.samples.locate_samples` with
    the given delay; each channel through
    :func:`trackcal.model.gridding.axle_box_displacement` onto one milepost grid.
    """
    positions = locate_samples(run_data, delay_s=delay_s, antenna_from_axle1_m=antenna_from_axle1_m)
    notes = list(positions.notes)
    options = ChainOptions(grid_spacing_m=grid_spacing_m)
    vehicle = run_data.metadata.vehicle
    direction = 1 if positions.direction == "increasing" else -1
    displacements = {}
    for rail in rails:
        channels = run_data.metadata.accelerometers.channels_of(rail)
        if not channels:
            known = sorted({c.rail for c in run_data.metadata.accelerometers.channels})
            raise ConfigError(f"--rails: the run has no channel on the {rail!r} rail (it has: {', '.join(known)})")
        gridded = [
            axle_box_displacement(
                run_data.accel.time_s,
                run_data.accel.channels[c.name],
                positions.milepost_m,
                positions.speed_m_per_s,
                options,
                offset_along_travel_m=axle_offset_along_travel_m(c.axle, vehicle.wheelbase_m),
            )
            for c in channels
            if c.name in run_data.accel.channels
        ]
        if not any(np.size(g.milepost_m) for g in gridded):
            dropped = [note for note in notes if "dropped" in note or "milepost:" in note]
            raise InputError(
                Path(run_data.path or "run") / "accel.csv",
                f"the {rail} rail gives no displacement on the milepost grid: "
                f"no moving segment of the run is long enough "
                f"to integrate (positions from gps.csv and trolley.csv: {'; '.join(dropped) or 'none'})",
            )
        displacements[rail] = gridded
    return displacements, direction, notes


def survey_of(run_data: Run, rail: str) -> tuple[np.ndarray, np.ndarray]:
    """A rail's trolley survey: (milepost [m], z [m]) of every row."""
    if run_data.trolley is None:
        raise InputError(
            run_data.path or "run", "calibration needs trolley.csv in the run folder", column="trolley.csv"
        )
    milepost, _ = run_data.survey_mileposts
    z_mm = run_data.trolley.z_left_mm if rail == "left" else run_data.trolley.z_right_mm
    return np.asarray(milepost, dtype=float), np.asarray(z_mm, dtype=float) * 1e-3


def problem_start(problem_options: dict[str, Any], rail: str) -> dict[str, Any]:
    """The problem options with the rail's starting values (the paper variant's from Table 2)."""
    variant = get_variant(problem_options.get("variant") or DEFAULT_VARIANT).name
    return {**problem_options, "initial": start_values(variant, rail, problem_options.get("initial"))}
