"""Passes of a day of service: where a recording with reversals traverses the line, one direction at a time.

Pure array functions (no I/O). A tram in service shuttles between the
termini: it stops at every station, reverses at each terminus, stands in
the depot. A *pass* is one traversal in one direction between two
reversals; standstills at its ends (dwell, layover, depot) are not part of
it, station stops inside it are.

How passes are found (:func:`find_passes`), on the raw GPS fixes in a
projected CRS:

1. Standstills: :func:`trackcal.model.positioning.detect_standstill_fixes`
   (a straight line through the fixes of a centred 8 s window moves slower
   than 0.3 m/s).
2. Moving stretches: maximal runs of fixes between standstills, and between
   gaps in the fixes longer than ``max_gap_s`` (the smoother bridges only
   shorter ones). A stretch whose fixes span less than ``min_stretch_m``
   is GPS noise at rest and is dropped.
3. The heading at the end of a stretch (chord over its last
   ``heading_distance_m``) and at the start of the next (over its first
   ``heading_distance_m``): on one track at one place they are parallel if
   the tram carried on (a station stop, a tunnel) and opposite if it
   reversed. A negative dot product is a reversal.
4. A pass is a maximal chain of stretches without a reversal and without a
   gap in the fixes longer than ``max_gap_s`` (a tunnel cuts a pass into
   pieces, each reported). Its *heading class* (+1 / -1) is the direction
   of travel relative to the first pass, flipped at every reversal: which
   class grows the mileposts is decided by the survey or by which axle
   leads (:func:`leading_axle_from_lag`).

:func:`leading_axle_from_lag` tells from the accelerations which axle of a
bogie leads: the trailing axle meets each rail irregularity ``wheelbase / v``
seconds after the leading one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from trackcal.io.gps_epochs import split_epochs  # the clock epochs of a recording (where its reader splits them)
from trackcal.model.positioning import STANDSTILL_SPEED_M_PER_S, detect_standstill_fixes

__all__ = ["PassSpan", "find_passes", "path_length_decimated", "leading_axle_from_lag", "split_epochs"]


@dataclass(frozen=True)
class PassSpan:
    """One pass found in the GPS fixes of one clock epoch.

    Attributes
    ----------
    t_start_s, t_end_s
        Time of the first and the last moving fix of the pass [s].
    fix_start, fix_stop
        Range ``[fix_start, fix_stop)`` of the fixes of the pass.
    heading_class
        +1 if the pass runs the way the first pass of the recording runs, -1 if the other way.
    approximate_length_m
        Path length of the fixes, decimated to one every ``decimate_s``
        (the noise of 5 Hz fixes would inflate the full sum) [m].
    cut_before, cut_after
        Why the pass starts and ends where it does: 'reversal', 'start',
        'end' (of the fixes of the epoch), or 'gps gap a-b s'.
    """

    t_start_s: float
    t_end_s: float
    fix_start: int
    fix_stop: int
    heading_class: int
    approximate_length_m: float
    cut_before: str
    cut_after: str
    standstill_s: float = 0.0
    notes: tuple[str, ...] = field(default_factory=tuple)


def path_length_decimated(time_s: np.ndarray, x_m: np.ndarray, y_m: np.ndarray, decimate_s: float = 2.0) -> float:
    """Sum of the chords between fixes about ``decimate_s`` apart [m]."""
    t = np.asarray(time_s, dtype=float)
    if t.size < 2:
        return 0.0
    marks = np.arange(t[0], t[-1] + decimate_s, decimate_s)
    index = np.unique(np.clip(np.searchsorted(t, marks), 0, t.size - 1))
    return float(np.sum(np.hypot(np.diff(np.asarray(x_m)[index]), np.diff(np.asarray(y_m)[index]))))


def _chord(t: np.ndarray, x: np.ndarray, y: np.ndarray, a: int, b: int, distance_m: float, at_end: bool) -> np.ndarray:
    """Unit heading at one end of the stretch [a, b): from the end fix to the nearest fix ``distance_m`` away.

    By distance, not by time: the stretch's last seconds may be at rest (the
    standstill detector finds only the core of a stop), and a chord over
    time there would be GPS noise pointing anywhere.
    """
    end = b - 1 if at_end else a
    span = slice(a, b)
    away = np.hypot(x[span] - x[end], y[span] - y[end])
    far = np.flatnonzero(away >= distance_m)
    if far.size:
        j = a + (int(far[-1]) if at_end else int(far[0]))
    else:
        j = a + int(np.argmax(away))
    vector = np.array([x[end] - x[j], y[end] - y[j]]) if at_end else np.array([x[j] - x[end], y[j] - y[end]])
    norm = float(np.hypot(*vector))
    return vector / norm if norm > 0 else vector


def _moving_stretches(
    x: np.ndarray, y: np.ndarray, moving: np.ndarray, gap_after: np.ndarray, min_stretch_m: float
) -> list[tuple[int, int]]:
    """``(first, stop)`` fix indices of the runs of moving fixes
    between rest fixes and gaps, spanning ``min_stretch_m`` or more."""
    # stretch boundaries: rest fixes, and gaps
    size = moving.size
    boundary = np.zeros(size + 1, dtype=bool)
    boundary[1:-1] = gap_after
    stretches: list[tuple[int, int]] = []
    start = None
    for i in range(size):
        if start is not None and (not moving[i] or boundary[i]):
            stretches.append((start, i))
            start = None
        if moving[i] and start is None:
            start = i
    if start is not None:
        stretches.append((start, size))
    kept = []
    for a, b in stretches:
        span = float(np.hypot(np.ptp(x[a:b]), np.ptp(y[a:b]))) if b - a > 1 else 0.0
        if span >= min_stretch_m:
            kept.append((a, b))
    return kept


def find_passes(
    time_s: np.ndarray,
    x_m: np.ndarray,
    y_m: np.ndarray,
    *,
    max_gap_s: float = 30.0,
    min_stretch_m: float = 30.0,
    heading_distance_m: float = 30.0,
    standstill_speed_m_per_s: float = STANDSTILL_SPEED_M_PER_S,
    first_heading_class: int = 1,
    reference_heading: np.ndarray | None = None,
) -> tuple[list[PassSpan], list[tuple[float, float]], np.ndarray | None]:
    """The passes in the fixes of one clock epoch (see the module notes).

    Parameters
    ----------
    time_s, x_m, y_m
        Fixes [s] and their position in a projected CRS [m], time strictly increasing.
    max_gap_s
        A gap between fixes longer than this cuts a pass [s].
    min_stretch_m
        A moving stretch whose fixes span less than this is noise at rest [m].
    heading_distance_m
        Length of the chords that give the heading at either end of a stretch [m].
    standstill_speed_m_per_s
        Standstill threshold of :func:`detect_standstill_fixes`.
    first_heading_class, reference_heading
        Heading class of the first stretch, and the heading (unit vector at
        the end of the last stretch of an earlier epoch) it is compared
        with: a later epoch continues the classes of the one before.

    Returns
    -------
    passes
        In time order.
    standstills
        ``(start_s, end_s)`` of the standstills between stretches.
    last_heading
        Unit heading at the end of the last stretch (None without one), to
        carry the classes on to the next epoch.
    """
    t = np.asarray(time_s, dtype=float)
    x = np.asarray(x_m, dtype=float)
    y = np.asarray(y_m, dtype=float)
    if t.size < 2:
        return [], [], reference_heading
    if np.any(np.diff(t) <= 0):
        raise ValueError("time_s must increase strictly within an epoch (split it with split_epochs)")
    at_rest = detect_standstill_fixes(t, x, y, threshold_m_per_s=standstill_speed_m_per_s)
    gap_after = np.diff(t) > max_gap_s  # gap between fix i and i + 1
    kept = _moving_stretches(x, y, ~at_rest, gap_after, min_stretch_m)
    standstills: list[tuple[float, float]] = []
    passes: list[PassSpan] = []
    heading_class = first_heading_class
    previous_end_heading = reference_heading
    group: list[tuple[int, int]] = []
    cut_before = "start"

    def close(group: list[tuple[int, int]], cut_after: str) -> None:
        a, b = group[0][0], group[-1][1]
        rest = sum(t[c] - t[bb - 1] for (_, bb), (c, _) in zip(group[:-1], group[1:]))
        passes.append(
            PassSpan(
                t_start_s=float(t[a]),
                t_end_s=float(t[b - 1]),
                fix_start=int(a),
                fix_stop=int(b),
                heading_class=heading_class,
                approximate_length_m=sum(path_length_decimated(t[p:q], x[p:q], y[p:q]) for p, q in group),
                cut_before=cut_before,
                cut_after=cut_after,
                standstill_s=float(rest),
            )
        )

    for index, (a, b) in enumerate(kept):
        start_heading = _chord(t, x, y, a, b, heading_distance_m, at_end=False)
        reversed_ = previous_end_heading is not None and float(start_heading @ previous_end_heading) < 0
        gap_before = group and np.any(gap_after[group[-1][1] - 1 : a])
        if group:
            standstills.append((float(t[group[-1][1] - 1]), float(t[a])))
        if group and (reversed_ or gap_before):
            if reversed_:
                reason = "reversal"
            else:
                g = group[-1][1] - 1 + int(np.flatnonzero(gap_after[group[-1][1] - 1 : a])[0])
                reason = f"gps gap {t[g]:.1f}-{t[g + 1]:.1f} s"
            close(group, reason)
            cut_before = reason
            group = []
        elif not group and index == 0 and reversed_:
            pass  # an earlier epoch's last pass ran the other way: the class flips below
        if reversed_:
            heading_class = -heading_class
        group.append((a, b))
        previous_end_heading = _chord(t, x, y, a, b, heading_distance_m, at_end=True)
    if group:
        close(group, "end")
    return passes, standstills, previous_end_heading


def leading_axle_from_lag(
    time_s: np.ndarray,
    axle1_m_per_s2: np.ndarray,
    axle2_m_per_s2: np.ndarray,
    speed_m_per_s: np.ndarray,
    wheelbase_m: float,
    *,
    window_s: float = 10.0,
    min_speed_m_per_s: float = 3.0,
) -> tuple[int, float]:
    """Which axle leads, from the delay of the trailing axle's signal.

    Both axles of a rail run over the same irregularities; the trailing one
    meets each ``wheelbase_m / v`` later. Over windows of nearly constant
    speed, the normalised cross-correlation at ``+wheelbase/v`` (axle 2
    later: axle 1 leads) is compared with that at ``-wheelbase/v``.

    Parameters
    ----------
    time_s
        Uniform sample times [s]; NaN accelerations are left out.
    axle1_m_per_s2, axle2_m_per_s2
        The two axles' accelerations on one rail [m/s^2].
    speed_m_per_s
        Speed at each sample [m/s].
    wheelbase_m
        Axle spacing [m].

    Returns
    -------
    (axle, contrast)
        1 or 2, and the mean difference of the two correlations (its
        magnitude says how clear the answer is; 0 when no window was usable).
    """
    t = np.asarray(time_s, dtype=float)
    a1 = np.asarray(axle1_m_per_s2, dtype=float)
    a2 = np.asarray(axle2_m_per_s2, dtype=float)
    v = np.abs(np.asarray(speed_m_per_s, dtype=float))
    if t.size < 10:
        return 1, 0.0
    dt = float(np.median(np.diff(t)))
    width = max(int(round(window_s / dt)), 8)
    differences = []
    for start in range(0, t.size - width, width):
        window = slice(start, start + width)
        speed = v[window]
        if not np.all(np.isfinite(speed)) or speed.min() < min_speed_m_per_s or speed.max() > 1.2 * speed.min():
            continue
        lag = int(round(wheelbase_m / float(np.mean(speed)) / dt))
        if lag < 1 or lag >= width // 2:
            continue
        p, q = a1[window], a2[window]
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
            continue
        p = p - p.mean()
        q = q - q.mean()
        scale = float(np.sqrt(np.sum(p * p) * np.sum(q * q)))
        if scale <= 0:
            continue
        later = float(np.sum(p[:-lag] * q[lag:])) / scale  # axle 2 sees at t + lag what axle 1 saw at t
        earlier = float(np.sum(q[:-lag] * p[lag:])) / scale
        differences.append(later - earlier)
    if not differences:
        return 1, 0.0
    contrast = float(np.mean(differences))
    return (1 if contrast >= 0 else 2), contrast
