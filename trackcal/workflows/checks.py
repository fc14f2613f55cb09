"""Checks of a command's ranges against its run, before anything is computed or written.

Pure functions: each takes numbers (and the file the numbers come from) and
either returns or raises one :class:`trackcal.errors.InputError` /
:class:`trackcal.errors.ConfigError` that says what is wrong, by how much,
and what would be valid. The workflows call them first, so that a bad range
costs no processing and leaves no output.

- :func:`survey_extent_m`: the milepost range a trolley survey covers.
- :func:`check_range_in_survey`: a calibration stretch or a validation
  window must lie inside that range.
- :func:`check_band`: a band of wavelengths ``SHORT:LONG`` [m].
- :func:`check_stretch_resolves_band`: a stretch of length ``Ls`` resolves
  wavelengths up to about ``Ls`` (the lowest non-zero wavenumber of a record
  of length ``Ls`` is ``2 pi / Ls``), so the band's longest wavelength needs a
  stretch at least that long.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from trackcal.errors import ConfigError, InputError
from trackcal.model.positioning import survey_mileposts_from_reference

#: A range may reach this far beyond the survey's first or last row [m] (at least).
DEFAULT_SLACK_M = 0.5

__all__ = [
    "survey_extent_m",
    "survey_slack_m",
    "DEFAULT_SLACK_M",
    "check_range_in_survey",
    "check_band",
    "check_stretch_resolves_band",
]


def survey_extent_m(run: Any) -> tuple[float, float]:
    """The milepost range [m] of a run's trolley survey, ``(lowest, highest)``.

    Uses the survey's ``milepost_m`` column where it has one, else the
    mileposts from projecting its points onto the line through the run's
    reference point (as calibration and validation do).

    Raises
    ------
    InputError
        If the run has no trolley survey, or no survey point has a finite milepost.
    """
    trolley_file = Path(run.path or "run") / "trolley.csv"
    trolley = run.trolley
    if trolley is None:
        raise InputError(
            trolley_file, "trolley.csv is missing: a trolley survey is needed to calibrate and to validate"
        )
    survey = getattr(run, "survey_mileposts", None)  # the run's cached survey mileposts, where it has them
    if survey is not None:
        milepost = survey[0]
    else:
        milepost = trolley.milepost_m
        if milepost is None:
            reference = run.metadata.reference
            milepost, _ = survey_mileposts_from_reference(
                trolley.x_m, trolley.y_m, reference.x, reference.y, reference.milepost_m
            )
    values = np.asarray(milepost, dtype=float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        raise InputError(trolley_file, "no point of the trolley survey has a finite milepost", column="milepost_m")
    return float(values.min()), float(values.max())


def survey_slack_m(run: Any) -> float:
    """How far a range may reach beyond the survey's first or last row [m]: half a metre, or 1.5 row spacings if wider.

    A survey cut "exactly" to a stretch ends up to one row spacing inside it
    (rows every 0.5 m or so); the misfit leaves out the unsurveyed samples
    at the ends (:func:`trackcal.calib.problem.CalibrationProblem.from_arrays`).
    """
    survey = getattr(run, "survey_mileposts", None)
    if survey is None or run.trolley is None:
        return DEFAULT_SLACK_M
    values = np.sort(np.asarray(survey[0], dtype=float))
    values = values[np.isfinite(values)]
    if values.size < 2:
        return DEFAULT_SLACK_M
    return max(DEFAULT_SLACK_M, 1.5 * float(np.median(np.diff(values))))


def check_range_in_survey(
    range_m: Sequence[float],
    survey_m: Sequence[float],
    *,
    path: str | Path,
    option: str = "--stretch",
    what: str = "stretch",
    slack_m: float | None = None,
) -> tuple[float, float]:
    """A stretch or window ``(A, B)`` [m] must lie inside the survey ``(S0, S1)`` [m].

    Parameters
    ----------
    range_m
        ``(A, B)``, mileposts [m], A < B.
    survey_m
        ``(S0, S1)``, the survey's extent (:func:`survey_extent_m`) [m].
    path
        The survey file, named in the error.
    option, what
        How the range was given (``--stretch``, ``--window``) and what it is
        (``stretch``, ``window``), for the message.
    slack_m
        How far the range may reach beyond the survey's ends [m] (default
        half a metre; :func:`survey_slack_m` gives a survey's own).

    Returns
    -------
    tuple
        ``(max(A, S0), min(B, S1))`` [m]: the part of the range that the
        survey covers (the range itself, less at most the half-metre slack
        at either end).

    Raises
    ------
    InputError
        Naming the file and its ``milepost_m`` column: where the survey is,
        and by how many metres the range lies outside it.
    """
    low, high = float(range_m[0]), float(range_m[1])
    start, end = float(survey_m[0]), float(survey_m[1])
    given = f"{option} {low:g}:{high:g}"
    survey = f"the trolley survey covers {start:.1f}-{end:.1f} m ({end - start:.1f} m)"
    # Some slack: the calibration grid is 0.25 m and the survey's ends rarely fall on it.
    slack = DEFAULT_SLACK_M if slack_m is None else float(slack_m)
    if low >= end or high <= start:
        if low >= end:
            where = f"it starts {low - end:.1f} m beyond the end of the survey"
        else:
            where = f"it ends {start - high:.1f} m before the start of the survey"
        raise InputError(
            path,
            f"{given}: the {what} lies outside the trolley survey; {survey}, {where}; "
            f"choose a {what} inside {start:.1f}-{end:.1f} m",
            column="milepost_m",
        )
    before = max(0.0, start - low)
    beyond = max(0.0, high - end)
    if before > slack or beyond > slack:
        parts = []
        if before > slack:
            parts.append(f"{before:.1f} m before its start")
        if beyond > slack:
            parts.append(f"{beyond:.1f} m beyond its end")
        inside = f"{max(low, start):.1f}:{min(high, end):.1f}"
        raise InputError(
            path,
            f"{given}: the {what} lies partly outside the trolley survey ({' and '.join(parts)}); {survey}; "
            f"the part inside it is {inside}",
            column="milepost_m",
        )
    return max(low, start), min(high, end)


def check_band(band_m: Sequence[float], *, option: str = "--band") -> tuple[float, float]:
    """A band of wavelengths ``(SHORT, LONG)`` [m]: finite, positive, SHORT < LONG.

    Returns
    -------
    tuple
        ``(short, long)`` as floats.
    """
    short, long = (float(v) for v in band_m)
    if not (math.isfinite(short) and math.isfinite(long) and 0 < short < long):
        raise ConfigError(
            f"{option} {short:g}:{long:g}: a band of wavelengths needs "
            f"0 < SHORT < LONG [m], e.g. 3:70 (EN 13848 D1 and D2)"
        )
    return short, long


def check_stretch_resolves_band(
    stretch_m: Sequence[float],
    band_m: Sequence[float],
    *,
    option: str = "--stretch",
    band_option: str = "--band",
) -> None:
    """A stretch of length ``Ls`` [m] resolves wavelengths up to about ``Ls``; the band must fit.

    Parameters
    ----------
    stretch_m
        ``(A, B)`` [m]; its length is ``B - A``.
    band_m
        ``(SHORT, LONG)`` wavelengths [m].

    Raises
    ------
    ConfigError
        If ``B - A < LONG``: says how long the stretch is, what it can
        resolve, and how much longer it must be.
    """
    low, high = float(stretch_m[0]), float(stretch_m[1])
    short, long = check_band(band_m, option=band_option)
    length = high - low
    if length >= long:
        return
    if length <= short:
        can = (
            f"it holds no wavelength of the band "
            f"(it resolves wavelengths up to about {length:.1f} m, shorter than {short:g} m)"
        )
        narrower = ""
    else:
        can = f"it resolves wavelengths up to about {length:.1f} m, i.e. {short:g}-{length:.1f} m of the band"
        narrower = (
            f", or narrow the band to what it resolves ({band_option} {short:g}:{math.floor(length * 10) / 10:g})"
        )
    raise ConfigError(
        f"{option} {low:g}:{high:g} is {length:.1f} m long and cannot resolve the band {short:g}-{long:g} m: "
        f"a stretch resolves wavelengths up to about its length, so the band's longest wavelength ({long:g} m) "
        f"needs a stretch of at least {long:g} m, {long - length:.1f} m more; {can}. "
        f"Lengthen the stretch to {long:g} m or more{narrower}"
    )


def with_borrowed_survey(run: Any, first: Any) -> Any:
    """``run`` with the first run's trolley survey where it has none of its own (a pass over the same stretch).

    Raises
    ------
    ConfigError
        Where the run's survey CRS differs from the first run's: the survey cannot be borrowed.
    """
    if run.trolley is not None:
        return run
    if run.metadata.survey_crs != first.metadata.survey_crs:
        raise ConfigError(
            f"{run.metadata.name}: survey CRS {run.metadata.survey_crs} "
            f"differs from the first run's; its survey cannot be borrowed"
        )
    return dataclasses.replace(run, trolley=first.trolley)
