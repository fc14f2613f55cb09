"""Position, speed and milepost of every accelerometer sample: the stages of this package in order.

Part of :mod:`trackcal.model.positioning` (the method is described there).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from trackcal.model.positioning.fixes import (
    check_times,
    DEFAULT_JERK_PSD_M2_PER_S5,
    Gap,
    STANDSTILL_MIN_DURATION_S,
    STANDSTILL_SPEED_M_PER_S,
    Standstill,
    Travel,
    find_gaps,
)
from trackcal.model.positioning.smoother import (
    SmoothedTrack,
    along_track_distance,
    detect_standstill_fixes,
    find_standstills,
    smooth_track,
)
from trackcal.model.positioning.reference import ReferenceAnchor, travel_sign, anchor_reference, milepost_from_reference
from trackcal.model.positioning.survey import SurveyAnchor, milepost_from_survey, survey_mileposts_from_reference

__all__ = ["PositionSolution", "locate"]


@dataclass
class PositionSolution:
    """Position of every accelerometer sample.

    Attributes
    ----------
    time_s
        Accelerometer sample times [s].
    x_m, y_m
        Smoothed position [m] in the projected CRS of the inputs.
    speed_m_per_s
        |v| of the smoothed velocity, 0 at standstills [m/s].
    moving
        False at standstills.
    distance_m
        Along-track distance travelled since the first sample [m].
    milepost_m
        Milepost of the sample [m] (of axle 1: the GPS antenna's moved
        forward by ``antenna_from_axle1_m``).
    direction
        'increasing' if mileposts grow with time, else 'decreasing'.
    gaps, standstills
        Bridged gaps and standstill intervals.
    notes
        Human-readable lines for the processing log.
    track
        The smoothed states at the fixes.
    reference_anchor, survey_anchor
        How the milepost was tied (survey_anchor None without overlap).
    extra
        Room for a caller's own entries; :func:`locate` leaves it empty.
    """

    time_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    speed_m_per_s: np.ndarray
    moving: np.ndarray
    distance_m: np.ndarray
    milepost_m: np.ndarray
    direction: Travel
    gaps: list[Gap]
    standstills: list[Standstill]
    notes: list[str]
    track: SmoothedTrack
    reference_anchor: ReferenceAnchor | None
    survey_anchor: SurveyAnchor | None = None
    extra: dict = field(default_factory=dict)


def locate(
    fix_time_s: np.ndarray,
    fix_x_m: np.ndarray,
    fix_y_m: np.ndarray,
    sample_time_s: np.ndarray,
    *,
    reference_x_m: float,
    reference_y_m: float,
    reference_milepost_m: float,
    travel: Travel = "increasing",
    travel_given: bool = True,
    survey_x_m: np.ndarray | None = None,
    survey_y_m: np.ndarray | None = None,
    survey_milepost_m: np.ndarray | None = None,
    latency_s: float = 0.0,
    noise_m: float = 2.0,
    jerk_psd_m2_per_s5: float = DEFAULT_JERK_PSD_M2_PER_S5,
    standstill_speed_m_per_s: float = STANDSTILL_SPEED_M_PER_S,
    standstill_min_duration_s: float = STANDSTILL_MIN_DURATION_S,
    gap_factor: float = 2.5,
    bias_prior_m: float | None = None,
    antenna_from_axle1_m: float = 0.0,
    standing: np.ndarray | None = None,
) -> PositionSolution:
    """Smooth the fixes, evaluate at the samples, and give each sample a milepost.

    Parameters
    ----------
    fix_time_s, fix_x_m, fix_y_m
        GPS fixes on the accelerometer clock [s] and in the projected CRS [m].
    sample_time_s
        Accelerometer sample times [s].
    reference_x_m, reference_y_m, reference_milepost_m
        The reference point (projected CRS [m]) and its milepost [m].
    travel
        Without a survey: 'increasing' if mileposts grow along the direction
        of travel. With a survey the direction comes from the survey (rows in
        order of growing milepost) and ``travel`` is only checked if given.
    travel_given
        Whether ``travel`` was stated (run.yaml) or defaulted.
    survey_x_m, survey_y_m, survey_milepost_m
        Optional surveyed centreline (rows in order of growing milepost);
        ``survey_milepost_m`` None: computed from the reference point.
    latency_s
        System delay [s]: the fixes lag the accelerations by it (receiver
        latency minus the acquisition's filter and clock delays); true time
        of a fix = fix time - latency_s.
    noise_m
        GPS noise per coordinate [m] for the smoother.
    jerk_psd_m2_per_s5
        Process noise of the smoother.
    standstill_speed_m_per_s, standstill_min_duration_s
        Standstill detection.
    gap_factor
        Gaps are intervals longer than ``gap_factor`` times the median interval.
    bias_prior_m
        Expected rms of the slowly varying GPS bias per axis [m] (prior of
        the survey anchoring); None: estimated from the track's distance to
        the surveyed line.
    antenna_from_axle1_m
        The GPS antenna's place from axle 1 towards axle 2 [m] (axle 1 leads
        in the direction of travel): axle 1 is this far ahead of the antenna
        along the travel, so it is added to the milepost with the
        direction's sign.
    standing
        Optional boolean per sample: where the accelerations say the vehicle
        stands (:func:`trackcal.model.positioning.standstill.standstill_from_acceleration`).
        Where given, it is the standstill of the samples (speed 0, distance
        frozen) and its fixes get the smoother's zero-velocity update, with
        or without fixes of their own in the GPS's eyes; the GPS's own
        detection is used where it is None.

    Returns
    -------
    PositionSolution
        Per sample: smoothed position [m], speed [m/s], moving flag, distance [m] and milepost of axle 1 [m];
        the direction, gaps, standstills, notes, the smoothed track and how the milepost was anchored.
    """
    sample_time_s = np.asarray(sample_time_s, dtype=float)
    check_times(sample_time_s, "sample_time_s")
    notes: list[str] = []
    standing = _checked_standing(standing, sample_time_s)
    motion = _motion_at_samples(
        fix_time_s,
        fix_x_m,
        fix_y_m,
        sample_time_s,
        noise_m=noise_m,
        jerk_psd_m2_per_s5=jerk_psd_m2_per_s5,
        latency_s=latency_s,
        standstill_speed_m_per_s=standstill_speed_m_per_s,
        standstill_min_duration_s=standstill_min_duration_s,
        gap_factor=gap_factor,
        notes=notes,
        standing=standing,
    )
    return _tied_solution(
        motion,
        sample_time_s,
        survey_x_m,
        survey_y_m,
        survey_milepost_m,
        reference_x_m=reference_x_m,
        reference_y_m=reference_y_m,
        reference_milepost_m=reference_milepost_m,
        travel=travel,
        travel_given=travel_given,
        bias_prior_m=bias_prior_m,
        antenna_from_axle1_m=antenna_from_axle1_m,
        notes=notes,
    )


class _Motion(NamedTuple):
    """The smoothed track, its gaps and the samples' position, speed, distance, moving flags and standstills."""

    track: SmoothedTrack
    gaps: list[Gap]
    position: np.ndarray
    speed: np.ndarray
    distance: np.ndarray
    moving: np.ndarray
    standstills: list[Standstill]


def _motion_at_samples(
    fix_time_s,
    fix_x_m,
    fix_y_m,
    sample_time_s: np.ndarray,
    *,
    noise_m: float,
    jerk_psd_m2_per_s5: float,
    latency_s: float,
    standstill_speed_m_per_s: float,
    standstill_min_duration_s: float,
    gap_factor: float,
    notes: list[str],
    standing: np.ndarray | None,
) -> _Motion:
    """Smooth the fixes and evaluate the track's motion at the samples (notes appended)."""
    track, at_rest, gaps = _smooth_fixes(
        np.asarray(fix_time_s, dtype=float),
        np.asarray(fix_x_m, dtype=float),
        np.asarray(fix_y_m, dtype=float),
        sample_time_s,
        noise_m=noise_m,
        jerk_psd_m2_per_s5=jerk_psd_m2_per_s5,
        latency_s=latency_s,
        standstill_speed_m_per_s=standstill_speed_m_per_s,
        gap_factor=gap_factor,
        notes=notes,
        standing=standing,
    )
    position, speed, distance, moving, standstills = _sample_motion(
        track,
        at_rest,
        sample_time_s,
        standstill_speed_m_per_s=standstill_speed_m_per_s,
        standstill_min_duration_s=standstill_min_duration_s,
        notes=notes,
        standing=standing,
    )
    return _Motion(track, gaps, position, speed, distance, moving, standstills)


def _tied_solution(
    motion: _Motion,
    sample_time_s: np.ndarray,
    survey_x_m,
    survey_y_m,
    survey_milepost_m,
    *,
    reference_x_m: float,
    reference_y_m: float,
    reference_milepost_m: float,
    travel: Travel,
    travel_given: bool,
    bias_prior_m: float | None,
    antenna_from_axle1_m: float,
    notes: list[str],
) -> PositionSolution:
    """Tie the motion to the reference point and the survey, move it to axle 1, and bundle the solution."""
    track, gaps, position, speed, distance, moving, standstills = motion
    reference_anchor = _reference_anchor(position, distance, moving, reference_x_m, reference_y_m, notes)
    anchors = _Anchors(
        survey_x_m,
        survey_y_m,
        survey_milepost_m,
        reference_anchor,
        reference_x_m,
        reference_y_m,
        reference_milepost_m,
        travel,
        travel_given,
        bias_prior_m,
    )
    milepost, survey_anchor, direction_sign = _tie_milepost(motion, sample_time_s, anchors, notes)
    milepost, direction = _axle1_milepost(milepost, moving, direction_sign, antenna_from_axle1_m, notes)

    return PositionSolution(
        time_s=sample_time_s,
        x_m=position[:, 0],
        y_m=position[:, 1],
        speed_m_per_s=speed,
        moving=moving,
        distance_m=distance,
        milepost_m=milepost,
        direction=direction,
        gaps=gaps,
        standstills=standstills,
        notes=notes,
        track=track,
        reference_anchor=reference_anchor,
        survey_anchor=survey_anchor,
    )


def _checked_standing(standing: np.ndarray | None, sample_time_s: np.ndarray) -> np.ndarray | None:
    """``standing`` as booleans, one per sample (ValueError otherwise); None stays None."""
    if standing is None:
        return None
    standing = np.asarray(standing, dtype=bool)
    if standing.shape != sample_time_s.shape:
        raise ValueError(f"standing must have one flag per sample ({sample_time_s.size}), got shape {standing.shape}")
    return standing


def _reference_anchor(
    position: np.ndarray,
    distance: np.ndarray,
    moving: np.ndarray,
    reference_x_m: float,
    reference_y_m: float,
    notes: list[str],
) -> ReferenceAnchor | None:
    """Where the track passes the reference point; None (and a note why) where it cannot be found."""
    try:
        return anchor_reference(position[:, 0], position[:, 1], distance, reference_x_m, reference_y_m, moving=moving)
    except ValueError as error:
        notes.append(f"reference: {error}")
        return None


class _Anchors(NamedTuple):
    """What ties the run to mileposts: the surveyed centreline (or None), the reference point and the travel."""

    survey_x_m: Any
    survey_y_m: Any
    survey_milepost_m: Any
    reference_anchor: ReferenceAnchor | None
    reference_x_m: float
    reference_y_m: float
    reference_milepost_m: float
    travel: Travel
    travel_given: bool
    bias_prior_m: float | None


def _tie_milepost(
    motion: _Motion, sample_time_s: np.ndarray, anchors: _Anchors, notes: list[str]
) -> tuple[np.ndarray, SurveyAnchor | None, int]:
    """The GPS antenna's milepost per sample: on the survey where the run overlaps it, else from the reference point.

    Returns the milepost [m], the survey anchor (None without overlap) and
    the direction's sign (+1: mileposts grow along the travel; the
    survey's where it anchors the run, ``travel``'s otherwise).
    """
    survey_anchor = None
    milepost = None
    direction_sign = travel_sign(anchors.travel)
    if anchors.survey_x_m is not None:
        surveyed = anchors._replace(
            survey_x_m=np.asarray(anchors.survey_x_m, dtype=float),
            survey_y_m=np.asarray(anchors.survey_y_m, dtype=float),
        )
        milepost, survey_anchor = _milepost_on_survey(motion, sample_time_s, surveyed, notes)
        if survey_anchor is not None:
            direction_sign = survey_anchor.direction
    if milepost is None:
        if anchors.reference_anchor is None:
            raise ValueError("no milepost can be computed: the vehicle does not move and there is no survey overlap")
        milepost = _milepost_on_reference(
            motion.distance,
            anchors.reference_anchor,
            anchors.reference_milepost_m,
            anchors.travel,
            anchors.travel_given,
            notes,
        )
    return milepost, survey_anchor, direction_sign


def _axle1_milepost(
    milepost: np.ndarray, moving: np.ndarray, direction_sign: int, antenna_from_axle1_m: float, notes: list[str]
) -> tuple[np.ndarray, Travel]:
    """The antenna's milepost moved to axle 1 along the travel, and the direction of travel the mileposts show.

    ``direction_sign`` (+1: mileposts grow along the travel) moves the
    milepost; the direction returned is that of the moving samples'
    mileposts over time where there are two, ``direction_sign``'s otherwise
    (notes appended).
    """
    if antenna_from_axle1_m:
        milepost = milepost + direction_sign * antenna_from_axle1_m
        notes.append(
            f"milepost: moved {antenna_from_axle1_m:g} m forward along the travel, from the GPS antenna to axle 1"
        )
    moving_idx = np.flatnonzero(moving)
    if moving_idx.size >= 2:
        trend = milepost[moving_idx[-1]] - milepost[moving_idx[0]]
        direction_sign = 1 if trend >= 0 else -1
    direction: Travel = "increasing" if direction_sign > 0 else "decreasing"
    notes.append(f"milepost: {milepost.min():.1f}-{milepost.max():.1f} m, {direction} with time")
    return milepost, direction


def _smooth_fixes(
    fix_time_s,
    fix_x_m,
    fix_y_m,
    sample_time_s,
    *,
    noise_m,
    jerk_psd_m2_per_s5,
    latency_s,
    standstill_speed_m_per_s,
    gap_factor,
    notes: list[str],
    standing=None,
) -> tuple[SmoothedTrack, np.ndarray, list[Gap]]:
    """The smoothed track with zero-velocity updates at the stops, the stopped fixes and the gaps (notes appended)."""
    gaps = find_gaps(fix_time_s, factor=gap_factor)
    # Two passes: find the certain cores of the stops on the raw fixes, then
    # smooth with zero-velocity updates there.
    at_rest = detect_standstill_fixes(fix_time_s, fix_x_m, fix_y_m, threshold_m_per_s=standstill_speed_m_per_s)
    if standing is not None:
        # the accelerations know the whole of each stop, its first and last seconds too: a fix
        # (on the accelerometer clock, latency removed) at a quiet sample stands
        true_time = fix_time_s - latency_s
        nearest = np.clip(np.searchsorted(sample_time_s, true_time), 0, sample_time_s.size - 1)
        inside = (true_time >= sample_time_s[0]) & (true_time <= sample_time_s[-1])
        at_rest = np.where(inside, standing[nearest], at_rest)
    track = smooth_track(
        fix_time_s,
        fix_x_m,
        fix_y_m,
        noise_m=noise_m,
        jerk_psd_m2_per_s5=jerk_psd_m2_per_s5,
        latency_s=latency_s,
        zero_velocity=at_rest,
    )
    notes.append(
        f"GPS: {fix_time_s.size} fixes, RTS smoother (white jerk, q = {jerk_psd_m2_per_s5:g} m^2/s^5, "
        f"noise {noise_m:g} m), fixes moved {latency_s:g} s earlier (system delay)"
    )
    if np.any(track.rejected):
        notes.append(f"GPS: {int(np.count_nonzero(track.rejected))} fixes rejected as outliers (> 6 sigma)")
    if gaps:
        longest = max(g.duration_s for g in gaps)
        notes.append(
            f"GPS: {len(gaps)} gap(s) bridged by the smoother, {sum(g.duration_s for g in gaps):.1f} s in total, "
            f"longest {longest:.1f} s ("
            + ", ".join(f"{g.start_s:.1f}-{g.end_s:.1f} s" for g in gaps[:10])
            + (", ..." if len(gaps) > 10 else "")
            + ")"
        )
    lead = track.time_s[0] - sample_time_s[0]
    trail = sample_time_s[-1] - track.time_s[-1]
    if lead > 1.0 or trail > 1.0:
        notes.append(
            f"GPS: samples extend {max(lead, 0):.1f} s before the first and {max(trail, 0):.1f} s after the last fix: "
            "extrapolated at constant velocity"
        )
    return track, at_rest, gaps


def _sample_motion(
    track: SmoothedTrack,
    at_rest: np.ndarray,
    sample_time_s: np.ndarray,
    *,
    standstill_speed_m_per_s: float,
    standstill_min_duration_s: float,
    notes: list[str],
    standing=None,
):
    """Position, speed (0 at standstills), distance travelled, moving flags and standstills at the samples."""
    position, velocity = track.at(sample_time_s)
    raw_speed = np.hypot(velocity[:, 0], velocity[:, 1])
    # Standstill: |v| of the zero-velocity-updated smoother below the
    # threshold for a while, or inside a detected core.
    core = np.zeros(sample_time_s.size, dtype=bool)
    if np.any(at_rest):
        nearest_fix = np.clip(np.searchsorted(track.time_s, sample_time_s), 0, track.time_s.size - 1)
        core = at_rest[nearest_fix]
    stopped, standstills = find_standstills(
        sample_time_s,
        np.where(core, 0.0, raw_speed),
        threshold_m_per_s=standstill_speed_m_per_s,
        min_duration_s=standstill_min_duration_s,
    )
    if standing is not None:
        gps_only = sum(
            1 for st in standstills if not np.any(standing[(sample_time_s >= st.start_s) & (sample_time_s <= st.end_s)])
        )
        # the accelerations decide: quiet is standing, rolling is moving (the GPS speed near 0 is its noise)
        stopped, standstills = find_standstills(
            sample_time_s,
            np.where(standing, 0.0, np.inf),
            threshold_m_per_s=standstill_speed_m_per_s,
            min_duration_s=standstill_min_duration_s,
        )
        notes.append(
            "standstill: from the accelerations (the GPS's own detection, which finds a stop's core only, is overruled"
            + (f"; {gps_only} GPS standstill(s) where the axle-box was rolling ignored" if gps_only else "")
            + ")"
        )
    speed = np.where(stopped, 0.0, raw_speed)
    distance = along_track_distance(sample_time_s, speed)
    moving = ~stopped
    if np.any(moving):
        notes.append(
            f"speed: {speed[moving].min():.2f}-{speed.max():.2f} m/s "
            f"({3.6 * speed[moving].min():.1f}-{3.6 * speed.max():.1f} km/h) "
            f"while moving, {distance[-1]:.1f} m travelled"
        )
    if standstills:
        notes.append(
            f"standstill: {len(standstills)} interval(s), {sum(st.duration_s for st in standstills):.1f} s "
            "(speed set to 0, distance frozen): "
            + ", ".join(f"{st.start_s:.1f}-{st.end_s:.1f} s" for st in standstills[:10])
        )
    return position, speed, distance, moving, standstills


def _milepost_on_survey(motion: _Motion, sample_time_s: np.ndarray, anchors: _Anchors, notes: list[str]):
    """Milepost tied to the surveyed centreline, or
    (None, None) where the track does not overlap it (notes appended)."""
    track, position, distance, moving = motion.track, motion.position, motion.distance, motion.moving
    survey_x_m, survey_y_m, survey_milepost_m, reference_anchor = anchors[:4]
    reference_x_m, reference_y_m, reference_milepost_m, travel, travel_given, bias_prior_m = anchors[4:]
    if survey_milepost_m is None:
        survey_milepost_m, survey_notes = survey_mileposts_from_reference(
            survey_x_m, survey_y_m, reference_x_m, reference_y_m, reference_milepost_m
        )
        notes.append(
            "survey: trolley.csv has no milepost_m; mileposts computed from the reference point along the rows"
        )
        notes.extend(f"survey: {n}" for n in survey_notes)
    # Samples near a fix: inside gaps the track is the smoother's bridge.
    nearest = np.clip(np.searchsorted(track.time_s, sample_time_s), 1, max(track.time_s.size - 1, 1))
    to_fix = np.minimum(
        np.abs(sample_time_s - track.time_s[nearest - 1]),
        np.abs(track.time_s[np.minimum(nearest, track.time_s.size - 1)] - sample_time_s),
    )
    nominal = float(np.median(np.diff(track.time_s))) if track.time_s.size > 1 else 0.2
    observed = to_fix <= max(0.5, 1.5 * nominal)
    result = milepost_from_survey(
        sample_time_s,
        position[:, 0],
        position[:, 1],
        distance,
        moving,
        survey_x_m,
        survey_y_m,
        survey_milepost_m,
        bias_prior_m=bias_prior_m,
        observed=observed,
    )
    if result is None:
        notes.append(
            "survey: the GPS track does not overlap the surveyed centreline; milepost from the reference point alone"
        )
        return None, None
    milepost, survey_anchor = result
    notes.append(
        f"milepost: tied to the surveyed centreline over {survey_anchor.overlap_length_m:.0f} m of travel "
        f"(track {survey_anchor.lateral_rms_m:.2f} m rms from the line after removing a GPS bias of "
        f"{np.sqrt(np.mean(np.sum(survey_anchor.bias_m**2, axis=1))):.2f} m rms; along-track bias known to "
        f"{survey_anchor.bias_along_std_m.min():.2f}-{survey_anchor.bias_along_std_m.max():.2f} m, "
        f"prior {survey_anchor.bias_prior_m:.2f} m); continued by integrated distance outside it"
    )
    if travel_given and travel_sign(travel) != survey_anchor.direction:
        notes.append(
            f"WARNING: run.yaml says mileposts are {travel} along the travel, the survey says "
            f"{'increasing' if survey_anchor.direction > 0 else 'decreasing'}; the survey is followed"
        )
    if reference_anchor is not None and reference_anchor.passed:
        from_reference = milepost_from_reference(
            distance,
            reference_anchor,
            reference_milepost_m,
            "increasing" if survey_anchor.direction > 0 else "decreasing",
        )
        disagreement = float(np.median(milepost - from_reference))
        notes.append(f"milepost: survey and reference point agree within {abs(disagreement):.2f} m")
    return milepost, survey_anchor


def _milepost_on_reference(
    distance,
    reference_anchor: ReferenceAnchor,
    reference_milepost_m: float,
    travel: Travel,
    travel_given: bool,
    notes: list[str],
) -> np.ndarray:
    """Milepost from the reference point along the integrated distance (notes appended)."""
    milepost = milepost_from_reference(distance, reference_anchor, reference_milepost_m, travel)
    if not travel_given:
        notes.append("milepost: run.yaml gives no reference.travel; mileposts assumed to grow along the travel")
    if reference_anchor.passed:
        notes.append(
            f"milepost: from the reference point, passed at s = {reference_anchor.distance_at_reference_m:.1f} m "
            f"({reference_anchor.lateral_offset_m:.2f} m from the track; "
            f"fit over {reference_anchor.points_used} samples); "
            "each milepost carries the along-track GPS bias of its moment (typically ~1 m), which no anchor removes"
        )
    else:
        notes.append(
            f"WARNING: the run does not pass the reference point; "
            f"it lies {reference_anchor.extrapolated_m:.1f} m beyond "
            f"the {'end' if reference_anchor.distance_at_reference_m > distance[-1] else 'start'} of the track, "
            f"{reference_anchor.lateral_offset_m:.1f} m off its direction: milepost extrapolated along a straight line"
        )
    if reference_anchor.lateral_offset_m > 15.0:
        notes.append(
            f"WARNING: the reference point is {reference_anchor.lateral_offset_m:.1f} m from the GPS track: "
            "check its coordinates and survey.crs"
        )
    return milepost
