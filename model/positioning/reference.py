"""Mileposts from the reference point of run.yaml: where the track passes it, then +- the distance travelled.

Part of :mod:`trackcal.model.positioning` (the method is described there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trackcal.model.positioning.fixes import Travel
from trackcal.model.positioning.polyline import project_onto_polyline

__all__ = ["ReferenceAnchor", "anchor_reference", "milepost_from_reference"]


@dataclass(frozen=True)
class ReferenceAnchor:
    """Where the track meets the reference point.

    Attributes
    ----------
    distance_at_reference_m
        Along-track distance s at which the vehicle is at the reference [m].
    passed
        True if the run passes the reference; False if it was extrapolated
        along the direction at the nearer end of the track.
    lateral_offset_m
        Distance of the reference from the (fitted) track [m]: GPS bias
        across the track plus any error of the reference coordinates.
    extrapolated_m
        How far beyond the end of the track the reference lies [m] (0 if passed).
    points_used
        Samples in the local fit.
    """

    distance_at_reference_m: float
    passed: bool
    lateral_offset_m: float
    extrapolated_m: float
    points_used: int


def anchor_reference(
    x_m: np.ndarray,
    y_m: np.ndarray,
    distance_m: np.ndarray,
    reference_x_m: float,
    reference_y_m: float,
    *,
    moving: np.ndarray | None = None,
    window_m: float = 30.0,
    extrapolation_window_m: float = 100.0,
) -> ReferenceAnchor:
    """Find s at the reference point from the smoothed track at the samples.

    The closest approach of the track polyline gives s_ref, refined by
    fitting x(s) and y(s) with quadratics to the moving samples within
    ``window_m`` and solving for the s nearest the reference on that fit.
    When the run does not reach the reference, a straight line fitted to the
    last (or first) ``extrapolation_window_m`` of the track is extrapolated.

    Why one point is enough here: s is the length along the smoothed curve
    itself, so the smoother's along-track error moves points along the curve
    without changing where the curve meets the reference; the anchor is a
    geometric intersection, already averaged over the smoother's span.
    Measured on 30 simulated runs without bias (milepost rms): 0.437 m with
    a 0.5 m window, 0.437 m at 25 m, 0.445 m at 100 m, 1.54 m at 300 m
    (a quadratic no longer follows the alignment). What is left is the
    smoother's along-track error at each sample's own time, and with a
    slowly varying GPS bias, that bias (module notes): no anchor removes it.

    Parameters
    ----------
    x_m, y_m : numpy.ndarray
        (n,) smoothed track at the samples, projected coordinates [m].
    distance_m : numpy.ndarray
        (n,) along-track distance s at the samples [m], non-decreasing.
    reference_x_m, reference_y_m : float
        The reference point in the same projection [m].
    moving : numpy.ndarray of bool, optional
        (n,) samples where the vehicle moves (the fits use those); default all.
    window_m : float
        Half-width in s of the local quadratic fit around the closest approach [m].
    extrapolation_window_m : float
        Length of track at the nearer end fitted by a line when the run does not pass the reference [m].

    Returns
    -------
    ReferenceAnchor
        s at the reference [m], whether it was passed, its lateral offset [m], how far it was extrapolated
        [m] and the samples used; ``ValueError`` when the vehicle covers less than 1 m.
    """
    x = np.asarray(x_m, dtype=float)
    y = np.asarray(y_m, dtype=float)
    s = np.asarray(distance_m, dtype=float)
    moving = np.ones(s.size, dtype=bool) if moving is None else np.asarray(moving, dtype=bool)
    if s[-1] - s[0] < 1.0:
        raise ValueError("the vehicle does not move during the run: no milepost can be anchored")
    # Thin the track for the coarse search (keeps it fast on 10^5 samples).
    stride = max(1, s.size // 5000)
    index = np.unique(np.concatenate([np.arange(0, s.size, stride), [s.size - 1]]))
    projection = project_onto_polyline(reference_x_m, reference_y_m, x[index], y[index])
    seg, frac = int(projection.segment[0]), float(projection.fraction[0])
    s_coarse = float(s[index[seg]] + frac * (s[index[seg + 1]] - s[index[seg]]))
    passed = bool(projection.inside[0]) and s[0] + 1e-6 < s_coarse < s[-1] - 1e-6
    reference = np.array([reference_x_m, reference_y_m], dtype=float)

    if passed:
        near = moving & (np.abs(s - s_coarse) <= window_m)
        if np.count_nonzero(near) >= 10 and np.ptp(s[near]) > 0.2 * window_m:
            ds = s[near] - s_coarse
            cx = np.polyfit(ds, x[near], 2)
            cy = np.polyfit(ds, y[near], 2)
            d = 0.0
            # Newton on |p(d) - r|^2; two or three iterations suffice.
            for _ in range(8):
                p = np.array([np.polyval(cx, d), np.polyval(cy, d)]) - reference
                dp = np.array([np.polyval(np.polyder(cx), d), np.polyval(np.polyder(cy), d)])
                ddp = np.array([np.polyval(np.polyder(cx, 2), d), np.polyval(np.polyder(cy, 2), d)])
                step = (p @ dp) / (dp @ dp + p @ ddp)
                d -= step
                if abs(step) < 1e-6:
                    break
            d = float(np.clip(d, -window_m, window_m))
            p = np.array([np.polyval(cx, d), np.polyval(cy, d)]) - reference
            return ReferenceAnchor(s_coarse + d, True, float(np.hypot(*p)), 0.0, int(np.count_nonzero(near)))
        return ReferenceAnchor(s_coarse, True, float(abs(projection.lateral_m[0])), 0.0, 1)

    # Not passed: a line through the end of the track, extrapolated.
    at_end = abs(s_coarse - s[-1]) <= abs(s_coarse - s[0])
    s_end = s[-1] if at_end else s[0]
    near = moving & (np.abs(s - s_end) <= extrapolation_window_m)
    if np.count_nonzero(near) < 3 or np.ptp(s[near]) < 1.0:
        near = np.abs(s - s_end) <= extrapolation_window_m
    ds = s[near] - s_end
    cx = np.polyfit(ds, x[near], 1)
    cy = np.polyfit(ds, y[near], 1)
    end_point = np.array([cx[1], cy[1]])
    tangent = np.array([cx[0], cy[0]])
    tangent /= np.hypot(*tangent)
    rel = reference - end_point
    along = float(rel @ tangent)
    lateral = float(abs(tangent[0] * rel[1] - tangent[1] * rel[0]))
    return ReferenceAnchor(float(s_end + along), False, lateral, abs(along), int(np.count_nonzero(near)))


def milepost_from_reference(
    distance_m: np.ndarray, anchor: ReferenceAnchor, reference_milepost_m: float, travel: Travel
) -> np.ndarray:
    """milepost = milepost_ref + (s - s_ref) if mileposts grow along the travel, else - (s - s_ref).

    Parameters
    ----------
    distance_m : array_like
        Along-track distance s [m].
    anchor : ReferenceAnchor
        Where s meets the reference point (``distance_at_reference_m`` [m]).
    reference_milepost_m : float
        Milepost of the reference point [m].
    travel : {'increasing', 'decreasing'}
        Whether mileposts grow or fall along the travel.

    Returns
    -------
    numpy.ndarray
        Milepost [m], shape of ``distance_m``.
    """
    sign = travel_sign(travel)
    return reference_milepost_m + sign * (np.asarray(distance_m, dtype=float) - anchor.distance_at_reference_m)


def travel_sign(travel: str) -> int:
    """+1 where mileposts grow along the travel, -1 where they fall.

    Parameters
    ----------
    travel : {'increasing', 'decreasing'}
        The direction of the mileposts along the travel; anything else raises ``ValueError``.

    Returns
    -------
    int
        +1 or -1.
    """
    if travel == "increasing":
        return 1
    if travel == "decreasing":
        return -1
    raise ValueError(f"travel must be 'increasing' or 'decreasing', got {travel!r}")


# ---------------------------------------------------------------------------
