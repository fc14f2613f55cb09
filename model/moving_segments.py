"""Stage a of the signal chain (:mod:`trackcal.model.chain`): a run split into moving segments.

Samples with speed above ``min_speed_m_per_s`` and finite data form
contiguous segments, each integrated on its own; a segment starts from rest
where the sample before it is at standstill.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from trackcal.model.chain_types import ChainOptions
from trackcal.model.masks import true_runs

__all__ = ["MovingSegment", "SegmentedChannel", "as_1d", "impose_zero_velocity", "moving_segments", "segmented_channel"]


@dataclass(frozen=True)
class MovingSegment:
    """A contiguous range of moving samples (stage a).

    Attributes
    ----------
    segment_id
        Number of the segment in the run (0, 1, ...).
    start, stop
        Sample range ``[start, stop)``.
    direction
        +1 where mileposts grow with time, -1 where they fall.
    from_rest
        The sample before the segment is at standstill (so v(t0) = 0 holds).
    to_rest
        The sample after the segment is at standstill (braking to rest: the
        vertical velocity is 0 at its end too).
    """

    segment_id: int
    start: int
    stop: int
    direction: int
    from_rest: bool
    to_rest: bool = False


def as_1d(name: str, values: Any, size: int | None = None) -> np.ndarray:
    """``values`` as a 1-D float array, or ``ValueError`` naming the input and its shape or length.

    Parameters
    ----------
    name : str
        The input's name, for the message.
    values : array_like
        The samples, any unit.
    size : int, optional
        The length it must have (that of ``time_s``); ``None`` accepts any length.

    Returns
    -------
    numpy.ndarray
        (size,) float array, same unit as ``values``.
    """
    array = np.asarray(values, dtype=float)
    if array.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {array.shape}")
    if size is not None and array.size != size:
        raise ValueError(f"{name} has {array.size} samples, time_s has {size}")
    return array


def moving_segments(
    time_s: np.ndarray,
    milepost_m: np.ndarray,
    speed_m_per_s: np.ndarray,
    options: ChainOptions | None = None,
    valid: np.ndarray | None = None,
) -> tuple[list[MovingSegment], list[str]]:
    """Split a run into moving segments (stage a).

    Parameters
    ----------
    time_s, milepost_m, speed_m_per_s
        Per sample [s], [m], [m/s] (speed's sign is ignored).
    options
        Chain options (``min_speed_m_per_s``, ``min_segment_length_m``).
    valid
        Optional per-sample mask of usable data (e.g. finite acceleration).

    Returns
    -------
    (segments, notes)
        Segments as sample ranges with their direction of travel, and notes
        about dropped segments.

    Raises
    ------
    ValueError
        If the milepost is not strictly monotonic within a moving segment:
        positioning must be consistent with the speed.
    """
    options = options or ChainOptions()
    time_s = as_1d("time_s", time_s)
    n = time_s.size
    milepost_m = as_1d("milepost_m", milepost_m, n)
    speed = np.abs(as_1d("speed_m_per_s", speed_m_per_s, n))
    if n and not np.all(np.diff(time_s) > 0):
        raise ValueError("time_s must increase strictly")
    finite = np.isfinite(time_s) & np.isfinite(milepost_m) & np.isfinite(speed)
    moving = finite & (speed > options.min_speed_m_per_s)
    if valid is not None:
        moving &= np.asarray(valid, dtype=bool)
    segments: list[MovingSegment] = []
    notes: list[str] = []
    minimum_samples = (options.baseline_degree or 1) + 2
    for start, stop in true_runs(moving):
        length = abs(milepost_m[stop - 1] - milepost_m[start])
        if length < options.min_segment_length_m or stop - start < minimum_samples:
            notes.append(
                f"moving stretch t = {time_s[start]:.2f}-{time_s[stop - 1]:.2f} s dropped: "
                f"{length:.1f} m is shorter than min_segment_length_m = {options.min_segment_length_m:g} m"
            )
            continue
        direction = 1 if milepost_m[stop - 1] > milepost_m[start] else -1
        steps = np.diff(milepost_m[start:stop]) * direction
        if not np.all(steps > 0):
            bad = start + int(np.flatnonzero(steps <= 0)[0]) + 1
            raise ValueError(
                f"milepost_m is not strictly monotonic within the moving stretch t = "
                f"{time_s[start]:.2f}-{time_s[stop - 1]:.2f} s (first at sample {bad}, t = {time_s[bad]:.2f} s): "
                "positioning is inconsistent with the speed"
            )
        from_rest = start > 0 and finite[start - 1] and speed[start - 1] <= options.min_speed_m_per_s
        to_rest = stop < n and finite[stop] and speed[stop] <= options.min_speed_m_per_s
        segments.append(MovingSegment(len(segments), int(start), int(stop), direction, bool(from_rest), bool(to_rest)))
    return segments, notes


def impose_zero_velocity(segment: MovingSegment, options: ChainOptions) -> bool:
    """Whether the integration of a segment imposes v(t0) = 0.

    Parameters
    ----------
    segment : MovingSegment
        The moving segment, for whether it starts from rest (``from_rest``).
    options : ChainOptions
        ``zero_initial_velocity``: ``'always'``, ``'never'`` or ``'auto'`` (where the segment starts from rest).

    Returns
    -------
    bool
        True to impose a zero initial vertical velocity.
    """
    if options.zero_initial_velocity == "always":
        return True
    if options.zero_initial_velocity == "never":
        return False
    return segment.from_rest


@dataclass(frozen=True)
class SegmentedChannel:
    """One channel's samples as checked 1-D arrays and its moving segments (with the notes of stage a).

    Attributes
    ----------
    time_s : numpy.ndarray
        (N,) sample times [s].
    acceleration_m_per_s2 : numpy.ndarray
        (N,) vertical axle-box acceleration [m/s^2].
    milepost_m : numpy.ndarray
        (N,) milepost of the leading axle [m].
    speed_m_per_s : numpy.ndarray
        (N,) speed magnitude [m/s].
    segments : list of MovingSegment
        The moving segments found in the samples (stage a), in time order.
    notes : list of str
        What stage a did (segments dropped as too short).
    """

    time_s: np.ndarray
    acceleration_m_per_s2: np.ndarray
    milepost_m: np.ndarray
    speed_m_per_s: np.ndarray
    segments: list[MovingSegment]
    notes: list[str] = field(default_factory=list)


def segmented_channel(
    time_s: Any, acceleration_m_per_s2: Any, milepost_m: Any, speed_m_per_s: Any, options: ChainOptions
) -> SegmentedChannel:
    """Check one channel's inputs (speed taken as its magnitude [m/s]) and split it into moving segments.

    Samples whose acceleration is not finite do not belong to a segment.

    Parameters
    ----------
    time_s : array_like
        (N,) sample times [s], strictly increasing.
    acceleration_m_per_s2 : array_like
        (N,) vertical axle-box acceleration [m/s^2].
    milepost_m : array_like
        (N,) milepost of the leading axle [m].
    speed_m_per_s : array_like
        (N,) speed [m/s], either sign.
    options : ChainOptions
        ``min_speed_m_per_s``, ``min_segment_length_m`` and ``baseline_degree`` are read.

    Returns
    -------
    SegmentedChannel
        The checked arrays and the segments; ``ValueError`` for inputs of the wrong shape or mileposts not
        monotonic within a segment.
    """
    time_s = as_1d("time_s", time_s)
    acceleration = as_1d("acceleration_m_per_s2", acceleration_m_per_s2, time_s.size)
    milepost_m = as_1d("milepost_m", milepost_m, time_s.size)
    speed = np.abs(as_1d("speed_m_per_s", speed_m_per_s, time_s.size))
    segments, notes = moving_segments(time_s, milepost_m, speed, options, valid=np.isfinite(acceleration))
    return SegmentedChannel(time_s, acceleration, milepost_m, speed, segments, notes)
