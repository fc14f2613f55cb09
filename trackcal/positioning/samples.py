"""Where every accelerometer sample of a run was: the edge between a Run and trackcal.model.positioning.

:func:`locate_samples` converts the GPS fixes from WGS84 to the survey CRS
(:mod:`trackcal.positioning.geodesy`, with the shipped IGN grid for EPSG:23030), smooths
them, and gives each accelerometer sample a position, a speed and a
milepost, anchored on the trolley survey where there is one and on the
reference point of run.yaml otherwise. The notes it returns go into the
processing log.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trackcal.model import positioning as mp
from trackcal.model.positioning.standstill import standstill_from_acceleration
from trackcal.errors import ConfigError, InputError
from trackcal.positioning.geodesy import WGS84, TransformInfo, select_transformer, wgs84_to_survey
from trackcal.io.run import Run

__all__ = ["SamplePositions", "locate_samples", "fixes_in_survey_crs", "transform_fixes"]


@dataclass
class SamplePositions:
    """Position of every accelerometer sample of a run.

    Attributes
    ----------
    time_s
        Accelerometer sample times [s] (accel.csv ``t``).
    x_m, y_m
        Smoothed GPS antenna position in the survey CRS [m].
    milepost_m
        Milepost of the sample [m].
    speed_m_per_s
        Speed [m/s]: |v| of the smoothed track, 0 at standstills.
    moving
        False where the vehicle stands still.
    gaps
        GPS gaps bridged by the smoother.
    standstills
        Standstill intervals.
    transform_info
        The WGS84 -> survey CRS operation used.
    direction
        'increasing' if mileposts grow with time, else 'decreasing'.
    notes
        Lines for the processing log (pipeline and accuracy, gaps, speed
        range, standstills, how the milepost was anchored, warnings).
    distance_m
        Along-track distance travelled since the first sample [m].
    crs
        The survey CRS of x_m, y_m.
    delay_s
        System delay that was applied [s]: the fixes' times were moved
        earlier by it.
    antenna_from_axle1_m
        The antenna's place from axle 1 towards axle 2 that was used [m].
    along_track_std_m
        Where the track was tied to a survey: the mean posterior standard
        deviation of the along-track GPS bias there [m]; None otherwise.
    gps_bias_rms_m
        Where the track was tied to a survey: the rms of the GPS bias per
        axis that the tie estimated from the track's distance to the
        surveyed line (its prior) [m]; None otherwise.
    """

    time_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    milepost_m: np.ndarray
    speed_m_per_s: np.ndarray
    moving: np.ndarray
    gaps: list[mp.Gap]
    standstills: list[mp.Standstill]
    transform_info: TransformInfo
    direction: str
    notes: list[str]
    distance_m: np.ndarray
    crs: str
    delay_s: float
    antenna_from_axle1_m: float = 0.0
    along_track_std_m: float | None = None
    gps_bias_rms_m: float | None = None


def _file(run: Run, name: str) -> Path:
    return (run.path / name) if run.path is not None else Path(name)


def _antenna(run: Run, antenna_from_axle1_m: float | None) -> tuple[float, str]:
    """The GPS antenna's place from axle 1 towards axle 2 [m]
    (given, else run.yaml's, else 0) and the log's line on it."""
    if antenna_from_axle1_m is not None:
        return antenna_from_axle1_m, f"antenna: {antenna_from_axle1_m:g} m from axle 1 towards axle 2 (given)"
    if run.metadata.antenna_from_axle1_m is None:
        return 0.0, "antenna: run.yaml gives no vehicle.antenna_from_axle1_m; the antenna is taken to be above axle 1"
    antenna_from_axle1_m = run.metadata.antenna_from_axle1_m
    return antenna_from_axle1_m, f"antenna: {antenna_from_axle1_m:g} m from axle 1 towards axle 2 (run.yaml)"


def _check_fix_times(fix_time: np.ndarray, gps_file: Path, max_gap_s: float) -> None:
    """At least 4 fixes, in increasing time, none more than
    ``max_gap_s`` after the one before (InputError naming the row)."""
    if fix_time.size < 4:
        raise InputError(
            gps_file, f"{fix_time.size} GPS fixes; at least 4 are needed to locate the samples", column="t"
        )
    if np.any(np.diff(fix_time) <= 0):
        row = int(np.flatnonzero(np.diff(fix_time) <= 0)[0]) + 2
        raise InputError(gps_file, "time does not increase", column="t", row=row)
    steps = np.diff(fix_time)
    if steps.max() > max_gap_s:
        row = int(np.argmax(steps)) + 2  # 1-based data row of the fix after the gap
        raise InputError(
            gps_file,
            f"a gap of {steps.max():.1f} s without fixes "
            f"({fix_time[row - 2]:.2f}-{fix_time[row - 1]:.2f} s) is longer than "
            f"the {max_gap_s:g} s the smoother may bridge",
            column="t",
            row=row,
        )


def locate_samples(
    run: Run,
    *,
    delay_s: float = 0.0,
    gps_noise_m: float = 2.0,
    crs: str | None = None,
    antenna_from_axle1_m: float | None = None,
    max_gap_s: float = 30.0,
    bias_prior_m: float | None = None,
    standstill_from_accelerations: bool = True,
) -> SamplePositions:
    """Position, speed and milepost of every accelerometer sample of ``run``.

    Parameters
    ----------
    run
        A run read from a run folder.
    delay_s
        System delay [s]: the GPS positions lag the accelerations by it
        (receiver latency minus the acquisition's filter and clock delays),
        so the fix stamped t is taken as the position at t - delay_s. A
        time shift, so the milepost moves by speed times delay along the
        travel, with the direction's sign. The parameter file's ``timing``
        block holds the calibrated value.
    gps_noise_m
        Standard deviation of the fix noise per coordinate [m], for the
        smoother.
    crs
        Survey CRS; default ``run.metadata.survey_crs``.
    antenna_from_axle1_m
        The GPS antenna's place along the vehicle, from axle 1 towards
        axle 2 [m] (run-format ``vehicle.antenna_from_axle1_m``; axle 1
        leads in the direction of travel, so a positive value puts the
        antenna behind it and axle 1's milepost is the antenna's moved
        forward along the travel by this). None: run.yaml's value, 0 where
        it has none.
    max_gap_s
        A gap in the fixes longer than this is an input error (the smoother
        bridges shorter ones and reports them).
    bias_prior_m
        Expected rms of the slowly varying GPS bias per coordinate [m], used
        when tying the track to a survey; None (default): estimated from the
        track's distance to the surveyed line.
    standstill_from_accelerations
        Find the standstills from the accelerations (the axle-box is quiet
        when the wheel does not roll:
        :func:`trackcal.model.positioning.standstill.standstill_from_acceleration`)
        where the run has any; the GPS's own detection otherwise (and with False).

    Returns
    -------
    SamplePositions

    Raises
    ------
    InputError
        Too few fixes, a gap longer than ``max_gap_s``, or a CRS that cannot
        be used (named in run.yaml).
    """
    gps = run.gps
    gps_file = _file(run, "gps.csv")
    antenna_from_axle1_m, antenna_note = _antenna(run, antenna_from_axle1_m)
    crs = run.metadata.survey_crs if crs is None else crs
    fix_time = np.asarray(gps.time_s, dtype=float)
    _check_fix_times(fix_time, gps_file, max_gap_s)
    x, y, info = fixes_in_survey_crs(run, crs)

    sample_time = np.asarray(run.accel.time_s, dtype=float)
    standing, standstill_notes = None, []
    if standstill_from_accelerations:
        found = standstill_from_acceleration(sample_time, run.accel.channels)
        standstill_notes = list(found.notes)
        standing = found.standing if found.intervals_s else None
    reference = run.metadata.reference
    trolley = run.trolley
    try:
        solution = mp.locate(
            fix_time,
            x,
            y,
            sample_time,
            reference_x_m=reference.x,
            reference_y_m=reference.y,
            reference_milepost_m=reference.milepost_m,
            travel=reference.travel,
            travel_given=reference.travel_given,
            survey_x_m=None if trolley is None else trolley.x_m,
            survey_y_m=None if trolley is None else trolley.y_m,
            survey_milepost_m=None if trolley is None else trolley.milepost_m,
            latency_s=delay_s,
            noise_m=gps_noise_m,
            bias_prior_m=bias_prior_m,
            antenna_from_axle1_m=antenna_from_axle1_m,
            standing=standing,
        )
    except ValueError as error:
        raise InputError(gps_file, str(error)) from None

    notes = [f"CRS: {info.summary()}"]
    if info.warning:
        notes.append(f"WARNING: {info.warning}")
    notes.append(antenna_note)
    notes.extend(standstill_notes)
    notes.extend(solution.notes)
    return _sample_positions(solution, info, crs, notes, delay_s=delay_s, antenna_from_axle1_m=antenna_from_axle1_m)


def _sample_positions(
    solution: mp.PositionSolution,
    info: TransformInfo,
    crs: str,
    notes: list[str],
    *,
    delay_s: float,
    antenna_from_axle1_m: float,
) -> SamplePositions:
    """The positions of :func:`locate_samples` from the model's solution, with what was used to find them."""
    anchor = solution.survey_anchor
    return SamplePositions(
        time_s=solution.time_s,
        x_m=solution.x_m,
        y_m=solution.y_m,
        milepost_m=solution.milepost_m,
        speed_m_per_s=solution.speed_m_per_s,
        moving=solution.moving,
        gaps=solution.gaps,
        standstills=solution.standstills,
        transform_info=info,
        direction=solution.direction,
        notes=notes,
        distance_m=solution.distance_m,
        crs=crs,
        delay_s=float(delay_s),
        antenna_from_axle1_m=float(antenna_from_axle1_m),
        along_track_std_m=None if anchor is None else float(np.mean(anchor.bias_along_std_m)),
        gps_bias_rms_m=None if anchor is None else float(anchor.bias_prior_m),
    )


def fixes_in_survey_crs(run: Run, crs: str | None = None) -> tuple[np.ndarray, np.ndarray, TransformInfo]:
    """The GPS fixes of ``run`` in the survey CRS (run.yaml's, or ``crs``):
    easting, northing [m] and the transform used.

    Raises
    ------
    InputError
        Naming run.yaml where the CRS cannot be used, or gps.csv and the first
        fix that cannot be transformed (a fix far outside the CRS or its grid).
    """
    gps = run.gps
    crs = run.metadata.survey_crs if crs is None else crs
    return transform_fixes(
        gps.longitude_deg, gps.latitude_deg, crs, gps_file=_file(run, "gps.csv"), metadata_file=_file(run, "run.yaml")
    )


def transform_fixes(
    longitude_deg: np.ndarray,
    latitude_deg: np.ndarray,
    crs: str,
    *,
    gps_file: Path | str,
    metadata_file: Path | str,
    first_row: int | None = 1,
) -> tuple[np.ndarray, np.ndarray, TransformInfo]:
    """GPS fixes (WGS84) in ``crs``: easting, northing [m] and the transform; a fix that cannot be is an InputError.

    ``first_row``: the data row of gps.csv that holds the first fix given
    (1 for a whole file; a day's epoch starts further down); None where the
    fixes are a selection whose rows are not known (the error then gives
    the fix, not its row).
    """
    try:
        return wgs84_to_survey(longitude_deg, latitude_deg, crs)
    except ConfigError as error:
        raise InputError(metadata_file, str(error), column="survey.crs") from None
    except ValueError as error:
        raise InputError(gps_file, str(error), column="lat/lon") from None
    except RuntimeError as error:  # pyproj's ProjError: a fix outside the area of the grid or the CRS
        index = _first_untransformable_row(longitude_deg, latitude_deg, crs)
        row = None if index is None or first_row is None else index + first_row - 1
        where = "" if index is None else f" (lat {latitude_deg[index - 1]:.8g}, lon {longitude_deg[index - 1]:.8g})"
        where = f" at data row {row}{where}" if row is not None else where
        raise InputError(
            gps_file,
            f"a fix{where} cannot be transformed to {crs} ({error}): a fix far from the line?",
            column="lat/lon",
            row=row,
        ) from None


def _first_untransformable_row(longitude_deg, latitude_deg, crs: str) -> int | None:
    """1-based data row of the first fix that the transformation to ``crs`` rejects (None if none alone fails).

    The operation is the one chosen for all the fixes together (a grid over
    their area): a fix far away, alone, would get another one and pass.
    """
    lon, lat = np.asarray(longitude_deg, dtype=float), np.asarray(latitude_deg, dtype=float)
    try:
        transformer, _ = select_transformer(
            WGS84, crs, (float(lon.min()), float(lat.min()), float(lon.max()), float(lat.max()))
        )
        x, y = transformer.transform(lon, lat, errcheck=False)
        bad = np.flatnonzero(~(np.isfinite(x) & np.isfinite(y)))
        if bad.size:
            return int(bad[0]) + 1
    except (RuntimeError, ValueError):
        pass
    for index, (one_lon, one_lat) in enumerate(zip(lon, lat)):
        try:
            wgs84_to_survey(np.array([one_lon]), np.array([one_lat]), crs)
        except (RuntimeError, ValueError):
            return index + 1
    return None
