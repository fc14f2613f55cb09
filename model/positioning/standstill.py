"""Standstills from the accelerations: the axle-box is quiet when the wheel does not roll.

Part of :mod:`trackcal.model.positioning`. A rolling wheel excites the
axle-box over a broad band (the track's short waves, the rail's roughness,
the wheel's); a standing one leaves the sensor with its own noise. So the
short-time rms of the vertical acceleration above ``highpass_hz`` falls, at
a standstill, to the noise floor of the recording: a drop by one to two
orders of magnitude, sharp in time (to the window), and known whether or not
the GPS has fixes then. The GPS finds a standstill only from fixes that stop
moving, which at 1-3 m of noise takes seconds and misses the first and last
of it (:func:`trackcal.model.positioning.smoother.detect_standstill_fixes`).

The floor is measured on the run itself: the lowest short-time rms
(``floor_quantile``) over all channels' maximum; a sample stands where the
rms stays below ``floor_factor`` times the floor for ``min_duration_s``. A
run whose quietest stretch is not much quieter than its typical level
(``max_floor_ratio``) has no standstill to find.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from trackcal.model.masks import true_runs

__all__ = ["AccelerationStandstill", "standstill_from_acceleration"]


@dataclass(frozen=True)
class AccelerationStandstill:
    """Where the accelerations say the vehicle stands.

    Attributes
    ----------
    standing
        Boolean per sample.
    intervals_s
        ``(start, end)`` of each standstill [s].
    floor_m_per_s2, typical_m_per_s2
        The noise floor and the median of the short-time rms [m/s^2].
    notes
        In words, for the processing log.
    """

    standing: np.ndarray
    intervals_s: list[tuple[float, float]] = field(default_factory=list)
    floor_m_per_s2: float = float("nan")
    typical_m_per_s2: float = float("nan")
    notes: list[str] = field(default_factory=list)


def _moving_mean(values: np.ndarray, count: int) -> np.ndarray:
    kernel = np.ones(count) / count
    padded = np.pad(values, (count // 2, count - 1 - count // 2), mode="edge")
    return np.convolve(padded, kernel, mode="valid")


def standstill_from_acceleration(
    time_s: np.ndarray,
    channels: Mapping[str, np.ndarray] | Sequence[np.ndarray],
    *,
    window_s: float = 0.5,
    highpass_hz: float = 2.0,
    floor_quantile: float = 0.01,
    floor_factor: float = 1.5,
    max_floor_ratio: float = 0.1,
    min_duration_s: float = 1.0,
) -> AccelerationStandstill:
    """Standstills of a run from its vertical accelerations.

    Parameters
    ----------
    time_s
        Sample times [s], uniform.
    channels
        Accelerations [m/s^2] (NaN allowed: such samples count as not quiet).
    window_s
        Length of the short-time rms [s].
    highpass_hz
        The rms is of what lies above this frequency (a moving mean over
        ``1 / highpass_hz`` removed first): the slow part carries the track's
        long waves and the sensor's recovery, not the rolling.
    floor_quantile, floor_factor, max_floor_ratio
        The floor is this quantile of the short-time rms; standing is below
        ``floor_factor`` times it; no standstill where the floor exceeds
        ``max_floor_ratio`` times the median.
    min_duration_s
        Shorter quiet stretches are not standstills [s].

    Returns
    -------
    AccelerationStandstill
    """
    t = np.asarray(time_s, dtype=float)
    arrays = list(channels.values()) if isinstance(channels, Mapping) else list(channels)
    if t.size < 4 or not arrays:
        note = "standstill from the accelerations: too few samples or no channel"
        return AccelerationStandstill(np.zeros(t.size, dtype=bool), notes=[note])
    step = float(np.median(np.diff(t)))
    window = max(3, int(round(window_s / step)))
    detrend = max(3, int(round(1.0 / highpass_hz / step)))
    levels = []
    for values in arrays:
        a = np.asarray(values, dtype=float)
        finite = np.isfinite(a)
        filled = np.where(finite, a, 0.0)
        fast = filled - _moving_mean(filled, detrend)
        rms = np.sqrt(_moving_mean(fast * fast, window))
        levels.append(np.where(_moving_mean(finite.astype(float), window) > 0.999, rms, np.inf))
    level = np.max(np.vstack(levels), axis=0)
    usable = np.isfinite(level)
    if not np.any(usable):
        note = "standstill from the accelerations: no finite data"
        return AccelerationStandstill(np.zeros(t.size, dtype=bool), notes=[note])
    floor = float(np.quantile(level[usable], floor_quantile))
    typical = float(np.median(level[usable]))
    if not floor < max_floor_ratio * typical:
        return AccelerationStandstill(
            np.zeros(t.size, dtype=bool),
            floor_m_per_s2=floor,
            typical_m_per_s2=typical,
            notes=[
                f"standstill from the accelerations: none (the quietest stretch, {floor:.4f} m/s^2 rms, "
                f"is not much quieter than the typical {typical:.4f} m/s^2)"
            ],
        )
    quiet = level < floor_factor * floor
    standing = np.zeros(t.size, dtype=bool)
    intervals = []
    for start, stop in true_runs(quiet):
        if t[stop - 1] - t[start] >= min_duration_s:
            standing[start:stop] = True
            intervals.append((float(t[start]), float(t[stop - 1])))
    notes = [
        f"standstill from the accelerations: {len(intervals)} interval(s) where the axle-box is quiet "
        f"(rms above {highpass_hz:g} Hz below {floor_factor:g} x the floor {floor:.4f} m/s^2; "
        f"moving typically {typical:.3f} m/s^2): " + ", ".join(f"{a:.1f}-{b:.1f} s" for a, b in intervals[:10])
    ]
    return AccelerationStandstill(standing, intervals, floor, typical, notes)
