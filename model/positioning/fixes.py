"""GPS fixes as they come: gaps, linear resampling, the paper's eq. (1) speed and the raw path length.

Part of :mod:`trackcal.model.positioning` (the method is described there).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

__all__ = [
    "DEFAULT_JERK_PSD_M2_PER_S5",
    "STANDSTILL_SPEED_M_PER_S",
    "STANDSTILL_MIN_DURATION_S",
    "Gap",
    "Standstill",
    "resample_linear",
    "find_gaps",
    "speed_eq1",
    "path_length",
]

Travel = Literal["increasing", "decreasing"]

# Power spectral density q of the white jerk [m^2/s^5]. The model's
# acceleration is a random walk whose rms change over T seconds is
# sqrt(q T): with q = 0.2 it swings by ~1.3 m/s^2 (tram traction and
# braking, or the centripetal v^2/R of 19 m/s on R = 300 m) within ~8 s, and
# the two-sided smoother follows jerk-limited tram manoeuvres (0.5-1 m/s^3)
# without lag. Chosen on simulated runs (1.5 m noise, 5 Hz; see
# tests/unit/test_positioning.py): speed error rms 0.16, 0.17, 0.19, 0.22 m/s
# and milepost error (no bias) 0.43, 0.44, 0.45, 0.50 m for q = 0.05, 0.1,
# 0.2, 0.5; the model error on exact fixes falls the other way (0.09, 0.07,
# 0.06, 0.05 m/s), and real GPS noise is not white: 0.2 is the compromise.
DEFAULT_JERK_PSD_M2_PER_S5 = 0.2


STANDSTILL_SPEED_M_PER_S = 0.3
STANDSTILL_MIN_DURATION_S = 1.0


@dataclass(frozen=True)
class Gap:
    """An interval without GPS fixes [s], bridged by the smoother's prediction.

    Attributes
    ----------
    start_s, end_s : float
        Time of the last fix before and of the first fix after the gap [s].
    duration_s : float
        ``end_s - start_s`` [s].
    """

    start_s: float
    end_s: float
    duration_s: float


@dataclass(frozen=True)
class Standstill:
    """An interval where the vehicle stands still [s]: speed 0, no distance accrues.

    Attributes
    ----------
    start_s, end_s : float
        Start and end of the standstill [s].
    duration_s : float
        ``end_s - start_s`` [s].
    """

    start_s: float
    end_s: float
    duration_s: float


# ---------------------------------------------------------------------------
# The paper's steps, literally


def resample_linear(fix_time_s: np.ndarray, values: np.ndarray, sample_time_s: np.ndarray) -> np.ndarray:
    """Linear interpolation of fix values to the accelerometer clock (paper, section 4).

    Parameters
    ----------
    fix_time_s
        Fix times [s], strictly increasing, shape (n,).
    values
        Values at the fixes, shape (n,) or (n, k) (e.g. latitude and longitude).
    sample_time_s
        Accelerometer sample times [s], shape (m,).

    Returns
    -------
    numpy.ndarray
        Shape (m,) or (m, k). Outside the fix times the first/last value is held.
    """
    fix_time_s = np.asarray(fix_time_s, dtype=float)
    values = np.asarray(values, dtype=float)
    sample_time_s = np.asarray(sample_time_s, dtype=float)
    check_times(fix_time_s, "fix_time_s")
    if values.shape[0] != fix_time_s.shape[0]:
        raise ValueError(f"values has {values.shape[0]} rows for {fix_time_s.shape[0]} fix times")
    if values.ndim == 1:
        return np.interp(sample_time_s, fix_time_s, values)
    return np.column_stack([np.interp(sample_time_s, fix_time_s, values[:, j]) for j in range(values.shape[1])])


def find_gaps(fix_time_s: np.ndarray, nominal_interval_s: float | None = None, factor: float = 2.5) -> list[Gap]:
    """Intervals between consecutive fixes longer than ``factor`` nominal intervals.

    Parameters
    ----------
    fix_time_s
        Fix times [s], strictly increasing.
    nominal_interval_s
        Expected interval between fixes [s] (0.2 s at 5 Hz); default: the
        median interval.
    factor
        An interval longer than ``factor * nominal_interval_s`` is a gap.

    Returns
    -------
    list of Gap
        From the last fix before to the first fix after each gap.
    """
    t = np.asarray(fix_time_s, dtype=float)
    if t.size < 2:
        return []
    dt = np.diff(t)
    nominal = float(np.median(dt)) if nominal_interval_s is None else float(nominal_interval_s)
    if not nominal > 0:
        raise ValueError(f"nominal_interval_s must be > 0, got {nominal}")
    where = np.flatnonzero(dt > factor * nominal)
    return [Gap(float(t[i]), float(t[i + 1]), float(dt[i])) for i in where]


def speed_eq1(x_m: np.ndarray, y_m: np.ndarray, dt_s) -> np.ndarray:
    """The paper's eq. (1): v_i = sqrt((x_i - x_{i-1})^2 + (y_i - y_{i-1})^2) / dt.

    Kept for comparison: on positions linearly resampled from noisy fixes it
    is the fix-to-fix speed, piecewise constant and as noisy as the fixes'
    differences (1.5 m of noise at 5 Hz: about 10 m/s rms); use
    :func:`smooth_track` for processing.

    Parameters
    ----------
    x_m, y_m
        Positions [m], shape (n,), n >= 2.
    dt_s
        Sampling interval [s] (0.01 s in the paper), scalar or shape (n-1,).

    Returns
    -------
    numpy.ndarray
        Speed [m/s], shape (n,); v_0, undefined in eq. (1), repeats v_1.
    """
    x_m = np.asarray(x_m, dtype=float)
    y_m = np.asarray(y_m, dtype=float)
    if x_m.size < 2:
        raise ValueError("speed_eq1 needs at least two positions")
    v = np.hypot(np.diff(x_m), np.diff(y_m)) / np.asarray(dt_s, dtype=float)
    return np.concatenate([v[:1], v])


def path_length(x_m: np.ndarray, y_m: np.ndarray) -> float:
    """Sum of the distances between successive points [m] (the naive distance travelled).

    Parameters
    ----------
    x_m, y_m : array_like
        Positions in a projected plane [m], shape (n,).

    Returns
    -------
    float
        The length of the polyline through the points [m] (0 for fewer than two points).
    """
    return float(np.sum(np.hypot(np.diff(np.asarray(x_m, float)), np.diff(np.asarray(y_m, float)))))


# ---------------------------------------------------------------------------
# Kinematic smoother


def check_times(t: np.ndarray, name: str) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``t`` is a non-empty, finite, strictly increasing 1-D array.

    Parameters
    ----------
    t : numpy.ndarray
        Times [s].
    name : str
        The argument's name, for the message (which gives the first index that does not increase).
    """
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{name} contains NaN or infinite values")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        bad = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
        raise ValueError(f"{name} must increase strictly (index {bad})")
