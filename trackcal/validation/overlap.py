"""The guard against judging on the stretch that was used to calibrate: does the window overlap it?"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

from trackcal.errors import TrackcalError

__all__ = ["OverlapError", "OverlapCheck", "check_overlap"]


class OverlapError(TrackcalError):
    """The validation window overlaps the calibration stretch."""


@dataclass(frozen=True)
class OverlapCheck:
    """Outcome of :func:`check_overlap`.

    Attributes
    ----------
    window_m
        Validation window ``(start, end)`` [m of milepost].
    calibration_stretch_m
        Calibration stretch ``(start, end)`` [m], or None if there was none.
    overlap_m
        Length of the common part [m] (0 when they only touch or are apart).
    overlaps
        ``overlap_m > 0``.
    allowed
        True when the user insisted on an overlapping window (``allow=True``).
    """

    window_m: tuple[float, float]
    calibration_stretch_m: tuple[float, float] | None
    overlap_m: float
    overlaps: bool
    allowed: bool

    def message(self) -> str:
        """One sentence for the report.

        Returns
        -------
        str
            That no stretch was given, that the window does not overlap it, or a warning giving the overlap [m]
            that the user allowed.
        """
        if self.calibration_stretch_m is None:
            return "No calibration stretch given: overlap not checked."
        w0, w1 = self.window_m
        c0, c1 = self.calibration_stretch_m
        if not self.overlaps:
            return (
                f"Validation window {w0:.1f}-{w1:.1f} m does not overlap the calibration stretch {c0:.1f}-{c1:.1f} m."
            )
        return (
            f"WARNING: validation window {w0:.1f}-{w1:.1f} m overlaps the calibration stretch {c0:.1f}-{c1:.1f} m "
            f"by {self.overlap_m:.1f} m (allowed by the user): the figures are flattered by judging on fitted data."
        )

    def to_json_dict(self) -> dict[str, Any]:
        """The check for JSON: window and stretch as ``[start, end]`` [m], overlap [m], and the two flags.

        Returns
        -------
        dict of str to object
            Plain floats, lists and bools (the stretch ``None`` when none was given).
        """
        return {
            "window_m": [float(v) for v in self.window_m],
            "calibration_stretch_m": None
            if self.calibration_stretch_m is None
            else [float(v) for v in self.calibration_stretch_m],
            "overlap_m": float(self.overlap_m),
            "overlaps": bool(self.overlaps),
            "allowed": bool(self.allowed),
        }


def _interval(value: Sequence[float], name: str) -> tuple[float, float]:
    try:
        start, end = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (start_m, end_m), got {value!r}") from None
    if not (math.isfinite(start) and math.isfinite(end) and start < end):
        raise ValueError(f"{name} must satisfy start < end (finite), got {start}, {end}")
    return start, end


def check_overlap(window: Sequence[float], stretch: Sequence[float] | None, allow: bool = False) -> OverlapCheck:
    """Check that the validation window does not overlap the calibration stretch.

    Parameters
    ----------
    window
        Validation window ``(start_m, end_m)`` [m of milepost].
    stretch
        Calibration stretch ``(start_m, end_m)`` [m], or None (nothing to check).
    allow
        Accept an overlap (the user insists); it is recorded in the result so
        that the report can say so.

    Returns
    -------
    OverlapCheck
        The window, the stretch, their overlap [m] and whether it was allowed.

    Raises
    ------
    OverlapError
        If the two share more than a point and ``allow`` is False.
    """
    window_m = _interval(window, "window")
    if stretch is None:
        return OverlapCheck(window_m, None, 0.0, False, bool(allow))
    stretch_m = _interval(stretch, "calibration stretch")
    overlap_m = max(0.0, min(window_m[1], stretch_m[1]) - max(window_m[0], stretch_m[0]))
    result = OverlapCheck(window_m, stretch_m, overlap_m, overlap_m > 0, bool(allow))
    if result.overlaps and not allow:
        raise OverlapError(
            f"validation window {window_m[0]:g}-{window_m[1]:g} m overlaps the calibration stretch "
            f"{stretch_m[0]:g}-{stretch_m[1]:g} m by {overlap_m:g} m: judging on fitted data flatters every figure. "
            "Choose a window outside the stretch, or allow the overlap explicitly (it is then stated in the report)."
        )
    return result
