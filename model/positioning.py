"""Position, speed and milepost of every accelerometer sample from GPS fixes.

Pure array functions (no I/O). Coordinates are in a projected CRS [m]
(the survey CRS), times on the accelerometer clock [s].

Method
------
The paper (section 4) resamples the 5 Hz fixes linearly to the 100 Hz
accelerometer clock (:func:`resample_linear`) and takes the speed from
successive positions, eq. (1) (:func:`speed_eq1`). On raw fixes with 1-3 m
of noise this turns metres of position noise into metres-per-second of speed
noise, and the sum of the distances between noisy fixes overstates the
distance travelled by tens of per cent at 5 Hz and tram speeds
(:func:`path_length`). Here instead:

1. :func:`smooth_track`: a Rauch-Tung-Striebel smoother (forward Kalman
   filter and backward pass) with a white-jerk (constant-acceleration)
   kinematic model on x and y, on the irregular fix times; gaps get
   prediction only. x and y share the model, the noise and the fix times,
   so they share one 3x3 covariance recursion (two state columns).
2. :meth:`SmoothedTrack.at`: states between fixes by quintic Hermite
   interpolation of the smoothed position, velocity and acceleration. For
   the white-jerk model this is exact: given the two neighbouring states,
   the conditional mean of a triply integrated white noise is the quintic
   Hermite interpolant, and by the Markov property the smoothed estimate
   between fixes is that interpolant of the smoothed states.
3. Speed = |v| of the smoothed velocity: eq. (1) made robust. Standstills
   (speed below 0.3 m/s for at least 1 s, :func:`find_standstills`) get
   speed 0.
4. Along-track distance s(t) = integral of that speed
   (:func:`along_track_distance`): no distance accrues while stopped.
5. Milepost. Without a survey (:func:`anchor_reference`): find where the
   smoothed track passes the reference point (closest approach, refined by
   a local quadratic fit of x(s), y(s) over +-30 m, or extrapolation along
   the end direction when the run does not reach it), then
   milepost = milepost_ref +/- (s - s_ref). With a survey
   (:func:`milepost_from_survey`): project the track onto the surveyed
   centreline where they overlap, after estimating the slowly varying GPS
   bias from how the track's shape fits the centreline's (observable
   across the track everywhere, along it only where the line curves), and
   continue by integrated distance outside the surveyed stretch,
   continuously at its ends.

What limits the milepost
------------------------
White noise averages out in the smoother (what remains, ~0.35 m per axis
at 1.5 m and 5 Hz, is the floor: 0.4 m rms of milepost on simulated runs).
A bias b(t) that wanders slowly (GPS error correlated over ~100 s, ~1 m rms)
does not: it looks exactly like motion. The smoothed track is the true one
moved by b(t); it passes the reference point at the wrong instant, and from
there its length grows by d(b_along) - kappa b_across ds (an offset curve).
The two effects cancel at the anchor, and the milepost of the sample taken
at time t is off by

    b_along(t) - integral from the reference to t of kappa b_across ds,

i.e. by the along-track bias of that very moment: where the GPS put the
antenna along the track when the sample was taken. No choice of anchor
removes it; anchoring on many points near the reference only keeps the
anchor's own white noise out. With 1 m rms of bias per axis that is 1 m rms
of milepost, and it is what the tests measure (1.1 m rms, of which all but
the 0.4-0.45 m floor is the bias term above). A surveyed stretch that curves
makes part of the along-track bias observable (the GPS track's shape must
fit the centreline's); on a straight it is not, whatever the survey.

References
----------
.. [1] Real et al., Journal of Vibroengineering (the Alicante tram paper),
   section 4, eq. (1).
.. [2] H. E. Rauch, F. Tung, C. T. Striebel, "Maximum likelihood estimates
   of linear dynamic systems", AIAA Journal 3 (1965) 1445-1450.
.. [3] Y. Bar-Shalom, X. R. Li, T. Kirubarajan, Estimation with
   Applications to Tracking and Navigation, Wiley (2001), sec. 6.2
   (white-jerk / continuous Wiener process acceleration model).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

__all__ = [
    "DEFAULT_JERK_PSD_M2_PER_S5",
    "STANDSTILL_SPEED_M_PER_S",
    "STANDSTILL_MIN_DURATION_S",
    "Gap",
    "Standstill",
    "SmoothedTrack",
    "PolylineProjection",
    "ReferenceAnchor",
    "SurveyAnchor",
    "PositionSolution",
    "resample_linear",
    "find_gaps",
    "speed_eq1",
    "path_length",
    "smooth_track",
    "find_standstills",
    "detect_standstill_fixes",
    "along_track_distance",
    "polyline_chainage",
    "project_onto_polyline",
    "anchor_reference",
    "milepost_from_reference",
    "survey_mileposts_from_reference",
    "milepost_from_survey",
    "milepost_shift_by_correlation",
    "locate",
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
    """An interval without GPS fixes [s], bridged by the smoother's prediction."""

    start_s: float
    end_s: float
    duration_s: float


@dataclass(frozen=True)
class Standstill:
    """An interval where the vehicle stands still [s]: speed 0, no distance accrues."""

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
    _check_times(fix_time_s, "fix_time_s")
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
    """Sum of the distances between successive points [m] (the naive distance travelled)."""
    return float(np.sum(np.hypot(np.diff(np.asarray(x_m, float)), np.diff(np.asarray(y_m, float)))))


# ---------------------------------------------------------------------------
# Kinematic smoother


def _check_times(t: np.ndarray, name: str) -> None:
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{name} contains NaN or infinite values")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        bad = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
        raise ValueError(f"{name} must increase strictly (index {bad})")


def _transition(h: np.ndarray) -> np.ndarray:
    """F(h) of the constant-acceleration model, shape (len(h), 3, 3)."""
    F = np.zeros((h.size, 3, 3))
    F[:, 0, 0] = F[:, 1, 1] = F[:, 2, 2] = 1.0
    F[:, 0, 1] = F[:, 1, 2] = h
    F[:, 0, 2] = 0.5 * h * h
    return F


def _process_noise(h: np.ndarray, q: float) -> np.ndarray:
    """Q(h) of white jerk with PSD q [m^2/s^5] (Bar-Shalom et al. 2001, eq. 6.2.3-8)."""
    h2, h3 = h * h, h * h * h
    Q = np.empty((h.size, 3, 3))
    Q[:, 0, 0] = h3 * h2 / 20
    Q[:, 0, 1] = Q[:, 1, 0] = h2 * h2 / 8
    Q[:, 0, 2] = Q[:, 2, 0] = h3 / 6
    Q[:, 1, 1] = h3 / 3
    Q[:, 1, 2] = Q[:, 2, 1] = h2 / 2
    Q[:, 2, 2] = h
    return q * Q


@dataclass(frozen=True)
class SmoothedTrack:
    """RTS-smoothed kinematic states at the (latency-corrected) fix times.

    Attributes
    ----------
    time_s
        Fix times minus the latency [s], shape (n,).
    position_m, velocity_m_per_s, acceleration_m_per_s2
        Smoothed x/y states, shape (n, 2).
    position_std_m
        Smoothed standard deviation of each coordinate [m] from the model
        (white noise only: the slowly varying GPS bias is not in it), shape (n,).
    rejected
        Fixes rejected as outliers by the innovation gate, shape (n,).
    """

    time_s: np.ndarray
    position_m: np.ndarray
    velocity_m_per_s: np.ndarray
    acceleration_m_per_s2: np.ndarray
    position_std_m: np.ndarray
    rejected: np.ndarray

    def at(self, time_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Position [m] and velocity [m/s] at arbitrary times, shape (m, 2) each.

        Between fixes: quintic Hermite interpolation of the smoothed states
        (the smoother's own estimate there, see the module notes). Before the
        first and after the last fix: constant velocity from the end state.
        """
        t = np.asarray(time_s, dtype=float)
        tk = self.time_s
        p, v, a = self.position_m, self.velocity_m_per_s, self.acceleration_m_per_s2
        if tk.size == 1:
            dt = (t - tk[0])[:, None]
            return p[0] + v[0] * dt, np.broadcast_to(v[0], (t.size, 2)).copy()
        k = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, tk.size - 2)
        h = (tk[k + 1] - tk[k])[:, None]
        tau = np.clip((t - tk[k]) / h[:, 0], 0.0, 1.0)[:, None]
        t2, t3 = tau * tau, tau * tau * tau
        t4, t5 = t3 * tau, t3 * t2
        h0 = 1 - 10 * t3 + 15 * t4 - 6 * t5
        h1 = tau - 6 * t3 + 8 * t4 - 3 * t5
        h2 = 0.5 * (t2 - 3 * t3 + 3 * t4 - t5)
        h3 = 0.5 * (t3 - 2 * t4 + t5)
        h4 = -4 * t3 + 7 * t4 - 3 * t5
        h5 = 10 * t3 - 15 * t4 + 6 * t5
        d0 = -30 * t2 + 60 * t3 - 30 * t4
        d1 = 1 - 18 * t2 + 32 * t3 - 15 * t4
        d2 = 0.5 * (2 * tau - 9 * t2 + 12 * t3 - 5 * t4)
        d3 = 0.5 * (3 * t2 - 8 * t3 + 5 * t4)
        d4 = -12 * t2 + 28 * t3 - 15 * t4
        d5 = -d0
        pk, vk, ak = p[k], v[k], a[k]
        pn, vn, an = p[k + 1], v[k + 1], a[k + 1]
        position = pk * h0 + vk * h * h1 + ak * h * h * h2 + pn * h5 + vn * h * h4 + an * h * h * h3
        velocity = (pk * d0 + vk * h * d1 + ak * h * h * d2 + pn * d5 + vn * h * d4 + an * h * h * d3) / h
        before = t < tk[0]
        after = t > tk[-1]
        if np.any(before):
            dt = (t[before] - tk[0])[:, None]
            position[before] = p[0] + v[0] * dt
            velocity[before] = v[0]
        if np.any(after):
            dt = (t[after] - tk[-1])[:, None]
            position[after] = p[-1] + v[-1] * dt
            velocity[after] = v[-1]
        return position, velocity


def smooth_track(
    fix_time_s: np.ndarray,
    x_m: np.ndarray,
    y_m: np.ndarray,
    *,
    noise_m: float = 2.0,
    jerk_psd_m2_per_s5: float = DEFAULT_JERK_PSD_M2_PER_S5,
    latency_s: float = 0.0,
    outlier_gate_sigma: float = 6.0,
    zero_velocity: np.ndarray | None = None,
    zero_velocity_noise_m_per_s: float = 0.02,
) -> SmoothedTrack:
    """Rauch-Tung-Striebel smoother of GPS fixes with a white-jerk model on x and y.

    Parameters
    ----------
    fix_time_s
        Times at which the fixes were reported [s], strictly increasing.
    x_m, y_m
        Fix positions in a projected CRS [m].
    noise_m
        Standard deviation of the fix noise per coordinate [m] (R = noise^2).
    jerk_psd_m2_per_s5
        Power spectral density of the white jerk [m^2/s^5], the process noise
        (see :data:`DEFAULT_JERK_PSD_M2_PER_S5`).
    latency_s
        The receiver reports positions ``latency_s`` late: the true time of a
        fix is ``t_fix - latency_s`` [s]. Default 0.
    outlier_gate_sigma
        A fix whose innovation exceeds this many standard deviations (2-D
        Mahalanobis distance) is ignored, unless three in a row are (then the
        filter must be following the fixes, not the other way round).
    zero_velocity
        Optional boolean per fix: the vehicle is known to stand still there
        (:func:`detect_standstill_fixes`). Those fixes also update the state
        with velocity 0 and acceleration 0 (a zero-velocity update, ZUPT), so
        the position at rest is the mean of the fixes and the speed there is
        not the smoother's noise.
    zero_velocity_noise_m_per_s
        Standard deviation of that pseudo-measurement of velocity [m/s]
        (of acceleration: the same number in m/s^2).

    Returns
    -------
    SmoothedTrack
        States at ``fix_time_s - latency_s``.

    Notes
    -----
    A gap is just a longer prediction step: Q grows as h^5, so the smoother
    bridges it with the motion implied by both ends. The cost is linear in
    the number of fixes; 1250 fixes take a few tens of milliseconds.
    """
    t = np.asarray(fix_time_s, dtype=float) - float(latency_s)
    z = np.column_stack([np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float)])
    _check_times(t, "fix_time_s")
    if z.shape[0] != t.size:
        raise ValueError(f"{z.shape[0]} positions for {t.size} fix times")
    if not np.all(np.isfinite(z)):
        raise ValueError("fix positions contain NaN or infinite values")
    if not noise_m > 0 or not jerk_psd_m2_per_s5 > 0:
        raise ValueError("noise_m and jerk_psd_m2_per_s5 must be > 0")
    n = t.size
    zupt = np.zeros(n, dtype=bool) if zero_velocity is None else np.asarray(zero_velocity, dtype=bool)
    if zupt.shape != (n,):
        raise ValueError(f"zero_velocity must have one flag per fix ({n}), got shape {zupt.shape}")
    h = np.diff(t)
    F = _transition(h)
    Q = _process_noise(h, float(jerk_psd_m2_per_s5))
    forward = _kalman_filter(z, F, Q, float(noise_m) ** 2, float(outlier_gate_sigma), zupt, float(zero_velocity_noise_m_per_s) ** 2)
    x_smooth, P_smooth = _rts_backward(forward, F)
    return SmoothedTrack(
        time_s=t,
        position_m=x_smooth[:, 0, :].copy(),
        velocity_m_per_s=x_smooth[:, 1, :].copy(),
        acceleration_m_per_s2=x_smooth[:, 2, :].copy(),
        position_std_m=np.sqrt(np.maximum(P_smooth[:, 0, 0], 0.0)),
        rejected=forward.rejected,
    )


@dataclass(frozen=True)
class _FilterPass:
    """The forward Kalman filter's predicted and filtered states (x and y share one 3x3 covariance)."""

    x_pred: np.ndarray  # (n, 3, 2)
    P_pred: np.ndarray  # (n, 3, 3)
    x_filt: np.ndarray
    P_filt: np.ndarray
    rejected: np.ndarray  # (n,)


def _kalman_filter(z: np.ndarray, F: np.ndarray, Q: np.ndarray, r: float, gate_sigma: float, zupt: np.ndarray, r_zupt: float) -> _FilterPass:
    """Forward pass: predict, gate the fix (2-D Mahalanobis), update, and zero-velocity updates at rest."""
    return _FilterPass(*_kalman_forward(F[:, 0, 1], Q, z, r, gate_sigma**2, zupt, r_zupt))


def _kalman_forward(h, Q, z, r, gate2, zupt, r_zupt):
    """The forward Kalman filter of :func:`smooth_track` in scalar arithmetic.

    x and y share the model, the noise and the fix times, so they share one
    symmetric 3x3 covariance (six numbers) and the recursion is written out
    for F = [[1, h, h^2/2], [0, 1, h], [0, 0, 1]]: Python floats instead of
    numpy calls on 3x3 arrays, whose overhead dominated (measured: 55 us per
    fix before, the same numbers to rounding after).
    """
    n = z.shape[0]
    x_pred = np.empty((n, 3, 2))
    P_pred = np.empty((n, 3, 3))
    x_filt = np.empty((n, 3, 2))
    P_filt = np.empty((n, 3, 3))
    rejected = np.zeros(n, dtype=bool)
    hs = h.tolist()
    q00, q01, q02, q11, q12, q22 = (Q[:, i, j].tolist() for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)))
    zx, zy = z[:, 0].tolist(), z[:, 1].tolist()
    flags = zupt.tolist()
    # Broad prior: position from the first fix, any speed a tram can have.
    px0, px1, px2 = zx[0], 0.0, 0.0
    py0, py1, py2 = zy[0], 0.0, 0.0
    p00, p01, p02, p11, p12, p22 = r, 0.0, 0.0, 30.0**2, 0.0, 3.0**2
    in_a_row = 0
    pred_x = [None] * n
    pred_p = [None] * n
    filt_x = [None] * n
    filt_p = [None] * n
    for k in range(n):
        if k > 0:
            a = hs[k - 1]
            b = 0.5 * a * a
            px0, px1 = px0 + a * px1 + b * px2, px1 + a * px2
            py0, py1 = py0 + a * py1 + b * py2, py1 + a * py2
            r00 = p00 + a * p01 + b * p02
            r01 = p01 + a * p11 + b * p12
            r02 = p02 + a * p12 + b * p22
            r11 = p11 + a * p12
            r12 = p12 + a * p22
            p00 = r00 + a * r01 + b * r02 + q00[k - 1]
            p01 = r01 + a * r02 + q01[k - 1]
            p02 = r02 + q02[k - 1]
            p11 = r11 + a * r12 + q11[k - 1]
            p12 = r12 + q12[k - 1]
            p22 = p22 + q22[k - 1]
        pred_x[k] = (px0, px1, px2, py0, py1, py2)
        pred_p[k] = (p00, p01, p02, p11, p12, p22)
        ix = zx[k] - px0
        iy = zy[k] - py0
        s = p00 + r
        # x and y have the same variance s: the 2-D Mahalanobis distance.
        if k > 0 and (ix * ix + iy * iy) / s > gate2 and in_a_row < 2:
            rejected[k] = True
            in_a_row += 1
        else:
            in_a_row = 0
            k0, k1, k2 = p00 / s, p01 / s, p02 / s
            px0, px1, px2 = px0 + k0 * ix, px1 + k1 * ix, px2 + k2 * ix
            py0, py1, py2 = py0 + k0 * iy, py1 + k1 * iy, py2 + k2 * iy
            c0, c1, c2 = p00, p01, p02
            p00, p01, p02 = p00 - k0 * c0, p01 - k0 * c1, p02 - k0 * c2
            p11, p12 = p11 - k1 * c1, p12 - k1 * c2
            p22 = p22 - k2 * c2
        if flags[k]:
            # Sequential scalar updates of velocity, then acceleration, towards 0.
            d = p11 + r_zupt
            g0, g1, g2 = p01 / d, p11 / d, p12 / d
            vx, vy = px1, py1
            px0, px1, px2 = px0 - g0 * vx, px1 - g1 * vx, px2 - g2 * vx
            py0, py1, py2 = py0 - g0 * vy, py1 - g1 * vy, py2 - g2 * vy
            c0, c1, c2 = p01, p11, p12
            p00, p01, p02 = p00 - g0 * c0, p01 - g0 * c1, p02 - g0 * c2
            p11, p12 = p11 - g1 * c1, p12 - g1 * c2
            p22 = p22 - g2 * c2
            d = p22 + r_zupt
            g0, g1, g2 = p02 / d, p12 / d, p22 / d
            ax, ay = px2, py2
            px0, px1, px2 = px0 - g0 * ax, px1 - g1 * ax, px2 - g2 * ax
            py0, py1, py2 = py0 - g0 * ay, py1 - g1 * ay, py2 - g2 * ay
            c0, c1, c2 = p02, p12, p22
            p00, p01, p02 = p00 - g0 * c0, p01 - g0 * c1, p02 - g0 * c2
            p11, p12 = p11 - g1 * c1, p12 - g1 * c2
            p22 = p22 - g2 * c2
        filt_x[k] = (px0, px1, px2, py0, py1, py2)
        filt_p[k] = (p00, p01, p02, p11, p12, p22)
    for states, covariances, xs, ps in ((x_pred, P_pred, pred_x, pred_p), (x_filt, P_filt, filt_x, filt_p)):
        values = np.asarray(xs)
        states[:, :, 0] = values[:, :3]
        states[:, :, 1] = values[:, 3:]
        c = np.asarray(ps)
        covariances[:, 0, 0], covariances[:, 1, 1], covariances[:, 2, 2] = c[:, 0], c[:, 3], c[:, 5]
        covariances[:, 0, 1] = covariances[:, 1, 0] = c[:, 1]
        covariances[:, 0, 2] = covariances[:, 2, 0] = c[:, 2]
        covariances[:, 1, 2] = covariances[:, 2, 1] = c[:, 4]
    return x_pred, P_pred, x_filt, P_filt, rejected


def _rts_backward(forward: _FilterPass, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rauch-Tung-Striebel backward pass: smoothed states and covariances.

    The gains C_k = P_f F^T P_pred^-1 do not depend on the smoothed states,
    so they are solved all at once; only the recursion itself is sequential.
    """
    x_smooth = np.empty_like(forward.x_filt)
    P_smooth = np.empty_like(forward.P_filt)
    x_smooth[-1] = forward.x_filt[-1]
    P_smooth[-1] = forward.P_filt[-1]
    n = forward.x_filt.shape[0]
    if n > 1:
        C = np.swapaxes(np.linalg.solve(forward.P_pred[1:], F @ forward.P_filt[:-1]), 1, 2)
        Ct = np.swapaxes(C, 1, 2)
        matmul = np.matmul
        for k in range(n - 2, -1, -1):
            x_smooth[k] = forward.x_filt[k] + matmul(C[k], x_smooth[k + 1] - forward.x_pred[k + 1])
            P_smooth[k] = forward.P_filt[k] + matmul(matmul(C[k], P_smooth[k + 1] - forward.P_pred[k + 1]), Ct[k])
    return x_smooth, P_smooth


def find_standstills(
    time_s: np.ndarray,
    speed_m_per_s: np.ndarray,
    *,
    threshold_m_per_s: float = STANDSTILL_SPEED_M_PER_S,
    min_duration_s: float = STANDSTILL_MIN_DURATION_S,
) -> tuple[np.ndarray, list[Standstill]]:
    """Where the vehicle stands still: speed below the threshold for at least ``min_duration_s``.

    Parameters
    ----------
    time_s
        Sample times [s].
    speed_m_per_s
        A speed [m/s]; :func:`locate` passes the mean speed over a window
        (displacement / window), which at rest is far less noisy than |v|.
    threshold_m_per_s, min_duration_s
        Standstill: below the threshold for at least this long.

    Returns
    -------
    stopped
        Boolean mask over ``time_s``.
    standstills
        The intervals.
    """
    t = np.asarray(time_s, dtype=float)
    slow = np.asarray(speed_m_per_s, dtype=float) < threshold_m_per_s
    stopped = np.zeros(t.size, dtype=bool)
    intervals: list[Standstill] = []
    edges = np.diff(np.concatenate([[0], slow.astype(np.int8), [0]]))
    for start, stop in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
        duration = t[stop - 1] - t[start]
        if duration >= min_duration_s:
            stopped[start:stop] = True
            intervals.append(Standstill(float(t[start]), float(t[stop - 1]), float(duration)))
    return stopped, intervals


def detect_standstill_fixes(
    fix_time_s: np.ndarray,
    x_m: np.ndarray,
    y_m: np.ndarray,
    *,
    window_s: float = 8.0,
    threshold_m_per_s: float = STANDSTILL_SPEED_M_PER_S,
    min_fixes: int = 10,
) -> np.ndarray:
    """Fixes at which the vehicle certainly stands: a least-squares line through the raw fixes of a centred window moves slower than the threshold.

    Why a long window: the speed of a line fitted to N fixes over T seconds
    with noise sigma has standard deviation sigma * sqrt(12 / (N T^2)); at
    5 Hz and 1.5 m that is 0.29 m/s for T = 3 s but 0.07 m/s for T = 8 s.
    Only stops longer than about the window are found this way, and only
    their core (the window must lie inside the stop); the zero-velocity
    update there lets the smoother settle the edges, and :func:`locate`
    adds samples where the smoothed speed stays below the threshold.

    Returns
    -------
    numpy.ndarray
        Boolean per fix.
    """
    t = np.asarray(fix_time_s, dtype=float)
    x = np.asarray(x_m, dtype=float)
    y = np.asarray(y_m, dtype=float)
    tc = t - t.mean()

    def window_sums(values):
        return np.concatenate([[0.0], np.cumsum(values)])

    # Centred windows only: a window that slid or was extended past the
    # stop would take the first metres of a start for standing.
    lo = np.searchsorted(t, t - 0.5 * window_s, side="left")
    hi = np.searchsorted(t, t + 0.5 * window_s, side="right")
    count = (hi - lo).astype(float)
    sums = {name: window_sums(v) for name, v in (("t", tc), ("tt", tc * tc), ("x", x - x.mean()), ("y", y - y.mean()), ("tx", tc * (x - x.mean())), ("ty", tc * (y - y.mean())))}
    s_t = sums["t"][hi] - sums["t"][lo]
    s_tt = sums["tt"][hi] - sums["tt"][lo]
    denominator = count * s_tt - s_t**2
    with np.errstate(divide="ignore", invalid="ignore"):
        vx = (count * (sums["tx"][hi] - sums["tx"][lo]) - s_t * (sums["x"][hi] - sums["x"][lo])) / denominator
        vy = (count * (sums["ty"][hi] - sums["ty"][lo]) - s_t * (sums["y"][hi] - sums["y"][lo])) / denominator
    span = t[np.maximum(hi - 1, 0)] - t[lo]
    enough = (count >= min_fixes) & (span >= 0.75 * window_s) & (denominator > 0)
    return enough & (np.hypot(vx, vy) < threshold_m_per_s)


def along_track_distance(time_s: np.ndarray, speed_m_per_s: np.ndarray) -> np.ndarray:
    """Distance travelled [m] since the first sample: trapezoidal integral of the speed."""
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(speed_m_per_s, dtype=float)
    return np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])


# ---------------------------------------------------------------------------
# Geometry


def polyline_chainage(x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
    """Cumulative length along a polyline [m], 0 at the first vertex."""
    return np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x_m), np.diff(y_m)))])


@dataclass(frozen=True)
class PolylineProjection:
    """Feet of points projected onto a polyline.

    Attributes
    ----------
    segment
        Index i of the segment (vertex i to i+1) holding the foot, shape (m,).
    fraction
        Position of the foot on that segment, 0..1; below 0 / above 1 where
        the point lies before the first / beyond the last vertex
        (extrapolated along the end segment).
    lateral_m
        Signed distance from the line, positive to the left of its direction [m].
    inside
        True where the foot lies on the polyline (not beyond its ends).
    tangent
        Unit direction of the segment, shape (m, 2).
    """

    segment: np.ndarray
    fraction: np.ndarray
    lateral_m: np.ndarray
    inside: np.ndarray
    tangent: np.ndarray

    def interpolate(self, vertex_values: np.ndarray) -> np.ndarray:
        """A quantity given at the vertices (chainage, milepost), at the feet (linear, extrapolated at the ends)."""
        values = np.asarray(vertex_values, dtype=float)
        return values[self.segment] + self.fraction * (values[self.segment + 1] - values[self.segment])


def project_onto_polyline(point_x_m, point_y_m, line_x_m, line_y_m, *, neighbours: int = 3) -> PolylineProjection:
    """Project points onto a polyline (vectorised).

    Small problems are solved exactly against every segment. Large ones
    search only the segments next to the ``neighbours`` nearest vertices
    (k-d tree), which is exact for a densely and evenly sampled line such as
    a trolley survey (rows every ~0.5 m) or a 100 Hz track.
    """
    px = np.atleast_1d(np.asarray(point_x_m, dtype=float))
    py = np.atleast_1d(np.asarray(point_y_m, dtype=float))
    lx = np.asarray(line_x_m, dtype=float)
    ly = np.asarray(line_y_m, dtype=float)
    if lx.size < 2:
        raise ValueError("a polyline needs at least two vertices")
    start = np.column_stack([lx[:-1], ly[:-1]])
    direction = np.diff(np.column_stack([lx, ly]), axis=0)
    length2 = np.maximum(np.einsum("ij,ij->i", direction, direction), 1e-18)
    points = np.column_stack([px, py])
    n_segments = start.shape[0]

    if points.shape[0] * n_segments <= 500_000:
        candidates = np.broadcast_to(np.arange(n_segments), (points.shape[0], n_segments))
    else:
        from scipy.spatial import cKDTree

        _, nearest = cKDTree(np.column_stack([lx, ly])).query(points, k=min(neighbours, lx.size))
        nearest = np.atleast_2d(nearest.T).T if nearest.ndim == 1 else nearest
        candidates = np.concatenate([nearest - 1, nearest], axis=1)
        candidates = np.clip(candidates, 0, n_segments - 1)
    rel = points[:, None, :] - start[candidates]
    seg_dir = direction[candidates]
    u = np.einsum("ijk,ijk->ij", rel, seg_dir) / length2[candidates]
    u_clipped = np.clip(u, 0.0, 1.0)
    foot = start[candidates] + u_clipped[..., None] * seg_dir
    distance2 = np.sum((points[:, None, :] - foot) ** 2, axis=2)
    best = np.argmin(distance2, axis=1)
    rows = np.arange(points.shape[0])
    segment = candidates[rows, best]
    fraction = u[rows, best]
    # Beyond the ends: extrapolate along the end segment; inside: clip.
    at_start = (segment == 0) & (fraction < 0)
    at_end = (segment == n_segments - 1) & (fraction > 1)
    fraction = np.where(at_start | at_end, fraction, np.clip(fraction, 0.0, 1.0))
    tangent = direction[segment] / np.sqrt(length2[segment])[:, None]
    rel_best = points - start[segment]
    lateral = tangent[:, 0] * rel_best[:, 1] - tangent[:, 1] * rel_best[:, 0]
    inside = ~(at_start | at_end)
    # Inside, a point nearer a vertex than any segment interior: distance to it.
    lateral = np.where(inside, np.sign(lateral) * np.sqrt(distance2[rows, best]), lateral)
    return PolylineProjection(segment=segment, fraction=fraction, lateral_m=lateral, inside=inside, tangent=tangent)


# ---------------------------------------------------------------------------
# Milepost without a survey: the reference point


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


def milepost_from_reference(distance_m: np.ndarray, anchor: ReferenceAnchor, reference_milepost_m: float, travel: Travel) -> np.ndarray:
    """milepost = milepost_ref + (s - s_ref) if mileposts grow along the travel, else - (s - s_ref)."""
    sign = _travel_sign(travel)
    return reference_milepost_m + sign * (np.asarray(distance_m, dtype=float) - anchor.distance_at_reference_m)


def _travel_sign(travel: str) -> int:
    if travel == "increasing":
        return 1
    if travel == "decreasing":
        return -1
    raise ValueError(f"travel must be 'increasing' or 'decreasing', got {travel!r}")


# ---------------------------------------------------------------------------
# Milepost with a survey


def survey_mileposts_from_reference(
    survey_x_m: np.ndarray,
    survey_y_m: np.ndarray,
    reference_x_m: float,
    reference_y_m: float,
    reference_milepost_m: float,
) -> tuple[np.ndarray, list[str]]:
    """Mileposts of the survey rows when trolley.csv has none.

    Chainage along the rows (mileposts grow in row order), offset so that the
    reference point's foot on the centreline has the reference milepost. A
    reference outside the surveyed stretch is reached along the end segment.

    Returns
    -------
    milepost_m
        Per row [m].
    notes
        Human-readable remarks (reference off the line, extrapolation).
    """
    sx = np.asarray(survey_x_m, dtype=float)
    sy = np.asarray(survey_y_m, dtype=float)
    chainage = polyline_chainage(sx, sy)
    projection = project_onto_polyline(reference_x_m, reference_y_m, sx, sy)
    chainage_ref = float(projection.interpolate(chainage)[0])
    lateral = abs(float(projection.lateral_m[0]))
    notes = []
    if not projection.inside[0]:
        # Beyond the stretch: along a line fitted to its last end_fit_m of
        # rows, not the last segment, whose direction carries the rows' noise.
        end_fit_m = 20.0
        at_end = chainage_ref > chainage[-1]
        near = chainage >= chainage[-1] - end_fit_m if at_end else chainage <= end_fit_m
        ds = chainage[near] - (chainage[-1] if at_end else 0.0)
        cx = np.polyfit(ds, sx[near], 1)
        cy = np.polyfit(ds, sy[near], 1)
        tangent = np.array([cx[0], cy[0]]) / np.hypot(cx[0], cy[0])
        rel = np.array([reference_x_m - cx[1], reference_y_m - cy[1]])
        chainage_ref = float((chainage[-1] if at_end else 0.0) + rel @ tangent)
        lateral = abs(float(tangent[0] * rel[1] - tangent[1] * rel[0]))
        beyond = -chainage_ref if chainage_ref < 0 else chainage_ref - chainage[-1]
        notes.append(f"reference point lies {beyond:.1f} m beyond the surveyed stretch; survey mileposts extrapolated along its end direction")
    if lateral > 1.0:
        notes.append(f"reference point is {lateral:.2f} m off the surveyed centreline")
    return reference_milepost_m + chainage - chainage_ref, notes


@dataclass(frozen=True)
class SurveyAnchor:
    """How the track was tied to the surveyed centreline.

    Attributes
    ----------
    overlap
        Samples whose position projects onto the surveyed stretch, shape (m,).
    overlap_length_m
        Distance travelled on the surveyed stretch [m].
    bias_time_s, bias_m
        Estimated GPS bias (x, y) [m] at the times where the track was
        compared with the line, shapes (w,) and (w, 2).
    bias_along_std_m
        Posterior standard deviation of the along-track bias there [m]:
        near the prior on straights (not observable), lower on curves.
    direction
        +1 if mileposts grow with time, -1 if they fall.
    lateral_rms_m
        rms distance of the bias-corrected track from the centreline [m].
    bias_prior_m
        Prior rms of the bias per axis that was used [m].
    """

    overlap: np.ndarray
    overlap_length_m: float
    bias_time_s: np.ndarray
    bias_m: np.ndarray
    bias_along_std_m: np.ndarray
    direction: int
    lateral_rms_m: float
    bias_prior_m: float


def _smooth_bias(
    time_s: np.ndarray,
    normal: np.ndarray,
    lateral_m: np.ndarray,
    *,
    prior_m: float,
    correlation_s: float,
    noise_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """RTS smoother of a 2-D first-order Gauss-Markov bias b(t) seen only across the line.

    Measurement k: lateral_k = n_k . b(t_k) + noise. Returns the smoothed
    means (w, 2) and covariances (w, 2, 2).
    """
    w = time_s.size
    phi = np.exp(-np.diff(time_s) / correlation_s)
    prior = prior_m**2
    r = noise_m**2
    # Forward filter in scalars (the 2x2 symmetric covariance is three numbers): numpy calls on 2x2
    # arrays cost more than the arithmetic (measured 2.7x faster, the same numbers to 1e-15).
    phis = phi.tolist()
    nx, ny = normal[:, 0].tolist(), normal[:, 1].tolist()
    observed = np.asarray(lateral_m, dtype=float).tolist()
    m0 = m1 = 0.0
    p00, p01, p11 = prior, 0.0, prior
    predicted, filtered = [], []
    for k in range(w):
        if k > 0:
            f = phis[k - 1]
            q = prior * (1.0 - f * f)
            m0, m1 = f * m0, f * m1
            p00, p01, p11 = f * f * p00 + q, f * f * p01, f * f * p11 + q
        predicted.append((m0, m1, p00, p01, p11))
        h0, h1 = nx[k], ny[k]
        ph0 = p00 * h0 + p01 * h1  # P h
        ph1 = p01 * h0 + p11 * h1
        s = h0 * ph0 + h1 * ph1 + r
        g0, g1 = ph0 / s, ph1 / s
        innovation = observed[k] - (h0 * m0 + h1 * m1)
        m0, m1 = m0 + g0 * innovation, m1 + g1 * innovation
        p00, p01, p11 = p00 - g0 * ph0, p01 - g0 * ph1, p11 - g1 * ph1
        filtered.append((m0, m1, p00, p01, p11))

    def unpack(rows):
        values = np.asarray(rows)
        covariance = np.empty((w, 2, 2))
        covariance[:, 0, 0], covariance[:, 1, 1] = values[:, 2], values[:, 4]
        covariance[:, 0, 1] = covariance[:, 1, 0] = values[:, 3]
        return values[:, :2].copy(), covariance

    mean_p, cov_p = unpack(predicted)
    mean_f, cov_f = unpack(filtered)
    mean_s = mean_f.copy()
    cov_s = cov_f.copy()
    if w > 1:
        # the smoother gains do not depend on the smoothed states: all at once
        C = phi[:, None, None] * np.matmul(cov_f[:-1], np.linalg.inv(cov_p[1:]))
        Ct = np.swapaxes(C, 1, 2)
        for k in range(w - 2, -1, -1):
            mean_s[k] = mean_f[k] + C[k] @ (mean_s[k + 1] - mean_p[k + 1])
            cov_s[k] = cov_f[k] + C[k] @ (cov_s[k + 1] - cov_p[k + 1]) @ Ct[k]
    return mean_s, cov_s


def milepost_from_survey(
    time_s: np.ndarray,
    x_m: np.ndarray,
    y_m: np.ndarray,
    distance_m: np.ndarray,
    moving: np.ndarray,
    survey_x_m: np.ndarray,
    survey_y_m: np.ndarray,
    survey_milepost_m: np.ndarray,
    *,
    max_lateral_m: float = 10.0,
    bias_prior_m: float | None = None,
    bias_correlation_s: float = 100.0,
    comparison_interval_s: float = 2.0,
    track_noise_m: float = 0.4,
    min_overlap_m: float = 20.0,
    observed: np.ndarray | None = None,
    sample_step_s: float = 0.1,
) -> tuple[np.ndarray, SurveyAnchor] | None:
    """Milepost of every sample from a surveyed centreline (possibly a short stretch).

    1. Project the smoothed track onto the centreline; samples within
       ``max_lateral_m`` whose foot lies on the stretch form the overlap.
    2. Estimate the GPS bias b(t) on the overlap: a first-order Gauss-Markov
       process per axis (rms ``bias_prior_m``; None: estimated from the
       track's distance to the line, see below; correlation
       ``bias_correlation_s``) observed only across the line, once every
       ``comparison_interval_s`` (the smoothed track's own error,
       ``track_noise_m``, is correlated over a couple of seconds), by an RTS
       smoother; re-projected twice. Across the track b is determined to a
       few centimetres; along it only where the line turns faster than the
       bias wanders. The posterior along-track standard deviation says how
       much the survey helped.
    3. Milepost on the overlap: that of the bias-corrected feet, written as
       direction * s(t) + c(t), with c smoothed over 5 m of travel and held
       beyond the overlap, so that the milepost follows the survey on the
       stretch and continues by integrated distance outside it,
       continuously at its ends.

    The bias level: the track's distance from the line is the cross-track
    bias plus the smoother's own noise, so with ``bias_prior_m=None`` the
    prior rms is sqrt(mean(lateral^2) - track_noise^2), clipped to
    0.1-3 m, assuming the GPS error is as large along the track as across
    it. A prior much larger than the real bias makes the smoother read noise
    as along-track bias (measured without bias: 0.57 m rms on the stretch
    with a fixed 1 m prior against 0.41 m with no survey at all).

    ``observed`` (boolean per sample, default all) marks samples near a fix.
    Only those are compared with the line: inside a GPS gap the smoothed
    track is a bridge whose sag on a curve would read as along-track bias
    (measured: a 6 s gap in a 300 m curved stretch took the along-track bias
    error from 0.77 to 1.12 m rms).

    Returns
    -------
    (milepost_m, SurveyAnchor), or None when the track overlaps the survey by
    less than ``min_overlap_m`` (the caller falls back on the reference point).
    """
    t = np.asarray(time_s, dtype=float)
    x = np.asarray(x_m, dtype=float)
    y = np.asarray(y_m, dtype=float)
    s = np.asarray(distance_m, dtype=float)
    moving = np.asarray(moving, dtype=bool)
    sx = np.asarray(survey_x_m, dtype=float)
    sy = np.asarray(survey_y_m, dtype=float)
    sm = np.asarray(survey_milepost_m, dtype=float)

    # The track is compared with the line at most every ``sample_step_s``
    # (10 Hz by default, not at every 100 Hz sample): the smoothed track is a
    # quintic between 5 Hz fixes, the offset c is averaged over 5 m of travel,
    # and the projection was the cost of processing (measured: 0.9 s of 2.8 s
    # for four 7 km passes at every sample).
    stride = 1
    if t.size > 1 and sample_step_s > 0:
        stride = max(1, int(round(sample_step_s / float(np.median(np.diff(t))))))
    sub = np.arange(0, t.size, stride)
    projection = project_onto_polyline(x[sub], y[sub], sx, sy)
    overlap_sub = projection.inside & (np.abs(projection.lateral_m) <= max_lateral_m)
    overlap = np.repeat(overlap_sub, stride)[: t.size]
    use = overlap_sub & moving[sub]
    if observed is not None:
        use &= np.asarray(observed, dtype=bool)[sub]
    s_use = s[sub][use]
    if np.count_nonzero(use) < 10 or np.ptp(s_use) < min_overlap_m:
        return None
    points = np.column_stack([x[sub][use], y[sub][use]])
    t_use = t[sub][use]

    bias_time, bias, along_std, bias_prior_m = _survey_bias(
        t_use, points, projection.lateral_m[use], sx, sy, prior_m=bias_prior_m, correlation_s=bias_correlation_s,
        interval_s=comparison_interval_s, track_noise_m=track_noise_m,
    )
    bias_of_sample = np.column_stack([np.interp(t_use, bias_time, bias[:, 0]), np.interp(t_use, bias_time, bias[:, 1])])
    shifted = points - bias_of_sample
    feet = project_onto_polyline(shifted[:, 0], shifted[:, 1], sx, sy)
    milepost_feet = feet.interpolate(sm)
    slope = np.polyfit(s_use - s_use[0], milepost_feet, 1)[0]
    direction = 1 if slope >= 0 else -1
    milepost = direction * s + _survey_correction(s, s_use, milepost_feet - direction * s_use)
    anchor = SurveyAnchor(
        overlap=overlap,
        overlap_length_m=float(np.ptp(s_use)),
        bias_time_s=bias_time,
        bias_m=bias,
        bias_along_std_m=along_std,
        direction=direction,
        lateral_rms_m=float(np.sqrt(np.mean(feet.lateral_m**2))),
        bias_prior_m=float(bias_prior_m),
    )
    return milepost, anchor


def _survey_bias(
    time_s: np.ndarray,
    points: np.ndarray,
    lateral_m: np.ndarray,
    survey_x_m: np.ndarray,
    survey_y_m: np.ndarray,
    *,
    prior_m: float | None,
    correlation_s: float,
    interval_s: float,
    track_noise_m: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The GPS bias on the overlap, seen across the surveyed line (see :func:`milepost_from_survey`, step 2).

    Returns the comparison times, the bias (w, 2) there, its posterior
    along-track standard deviation (w,) and the prior rms used.
    """
    # Comparison instants: one sample per interval of the overlap.
    bins = np.floor((time_s - time_s[0]) / interval_s).astype(np.int64)
    picks = np.flatnonzero(np.diff(np.concatenate([[-1], bins])) != 0)
    bias_time = time_s[picks]
    if prior_m is None:
        lateral_ms = float(np.mean(lateral_m[picks] ** 2))
        prior_m = float(np.clip(np.sqrt(max(lateral_ms - track_noise_m**2, 0.0)), 0.1, 3.0))
    bias = np.zeros((picks.size, 2))
    covariance = np.repeat((prior_m**2 * np.eye(2))[None], picks.size, axis=0)
    for _ in range(3):
        shifted = points[picks] - bias
        feet = project_onto_polyline(shifted[:, 0], shifted[:, 1], survey_x_m, survey_y_m)
        normal = np.column_stack([-feet.tangent[:, 1], feet.tangent[:, 0]])
        lateral_raw = feet.lateral_m + np.einsum("ij,ij->i", normal, bias)
        bias, covariance = _smooth_bias(bias_time, normal, lateral_raw, prior_m=prior_m, correlation_s=correlation_s, noise_m=track_noise_m)
    along = feet.tangent
    along_std = np.sqrt(np.maximum(np.einsum("wi,wij,wj->w", along, covariance, along), 0.0))
    return bias_time, bias, along_std, float(prior_m)


def _survey_correction(s: np.ndarray, s_overlap: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """c(s) of ``milepost = direction s + c(s)`` from the feet on the overlap, held beyond it (step 3)."""
    # c as a function of s, not t, so that a standstill inside the stretch
    # cannot move it; averaged over 5 m of travel because the feet carry the
    # smoothed track's last decimetres of along-track noise and s does not.
    order = np.argsort(s_overlap, kind="stable")
    s_sorted = s_overlap[order]
    offset_sorted = offset[order]
    unique_s, first = np.unique(s_sorted, return_index=True)
    counts = np.diff(np.concatenate([first, [s_sorted.size]]))
    offset_mean = np.add.reduceat(offset_sorted, first) / counts
    c = _moving_average_in_s(unique_s, offset_mean, 5.0)
    # Keep the milepost strictly monotonic while moving (the signal chain
    # relies on it): c may change by at most half the distance travelled.
    if c.size > 1:
        step_limit = 0.5 * np.diff(unique_s)
        c = c[0] + np.concatenate([[0.0], np.cumsum(np.clip(np.diff(c), -step_limit, step_limit))])
    return np.interp(s, unique_s, c)


def _moving_average_in_s(s: np.ndarray, values: np.ndarray, width_m: float) -> np.ndarray:
    if s.size < 3 or s[-1] - s[0] <= width_m:
        return np.full_like(values, np.mean(values)) if s.size else values
    cumulative = np.concatenate([[0.0], np.cumsum(values)])
    lo = np.searchsorted(s, s - 0.5 * width_m, side="left")
    hi = np.searchsorted(s, s + 0.5 * width_m, side="right")
    return (cumulative[hi] - cumulative[lo]) / (hi - lo)


def milepost_shift_by_correlation(
    milepost_m: np.ndarray,
    values: np.ndarray,
    reference_milepost_m: np.ndarray,
    reference_values: np.ndarray,
    *,
    max_shift_m: float = 5.0,
    spacing_m: float = 0.05,
) -> tuple[float, float]:
    """The milepost shift that best aligns a signal with a surveyed one (e.g. a profile with the trolley's).

    GPS cannot place the samples better than its along-track bias (~1 m),
    a survey's geometry barely helps on straights, but the vertical profile
    itself can: the profile estimated from the accelerations and the
    trolley's profile of the same rail share their shape, so the shift that
    maximises their correlation is the along-track error of the milepost
    over the stretch. This is for calibration (where the trolley profile
    exists), after a first profile has been computed on GPS mileposts.

    Parameters
    ----------
    milepost_m, values
        The signal to align, on its (GPS) mileposts, increasing or decreasing.
    reference_milepost_m, reference_values
        The reference signal (e.g. trolley z of the same rail).
    max_shift_m
        Largest shift searched [m] (a few times the GPS bias).
    spacing_m
        Grid on which both are compared [m]; the peak is refined by a parabola.

    Returns
    -------
    shift_m, correlation
        Add ``shift_m`` to ``milepost_m``; ``correlation`` is the normalised
        cross-correlation at the peak (near 1: a trustworthy shift).

    Notes
    -----
    Band-pass both signals to the wavelengths they share (e.g. EN 13848 D1,
    3-25 m) before calling: long waves carry baseline differences and short
    ones noise. The shift is a constant over the compared stretch; the bias
    wanders by ~0.3 m rms over the 20 s of a 300 m stretch.
    """
    m = np.asarray(milepost_m, dtype=float)
    v = np.asarray(values, dtype=float)
    rm = np.asarray(reference_milepost_m, dtype=float)
    rv = np.asarray(reference_values, dtype=float)
    order, reference_order = np.argsort(m), np.argsort(rm)
    m, v, rm, rv = m[order], v[order], rm[reference_order], rv[reference_order]
    finite, reference_finite = np.isfinite(v), np.isfinite(rv)
    m, v, rm, rv = m[finite], v[finite], rm[reference_finite], rv[reference_finite]
    lo = max(m[0], rm[0]) + max_shift_m
    hi = min(m[-1], rm[-1]) - max_shift_m
    if hi - lo < 10 * max_shift_m:
        raise ValueError(f"the signals overlap by {hi - lo + 2 * max_shift_m:.1f} m: too little to search shifts of +-{max_shift_m:g} m")
    grid = np.arange(lo, hi, spacing_m)
    reference = np.interp(grid, rm, rv)
    reference = reference - reference.mean()
    lags = np.arange(-int(round(max_shift_m / spacing_m)), int(round(max_shift_m / spacing_m)) + 1)
    scores = np.empty(lags.size)
    for i, lag in enumerate(lags):
        # values at milepost (g - shift) are at true position g: compare
        # reference(g) with signal(g - shift).
        shifted = np.interp(grid - lag * spacing_m, m, v)
        shifted = shifted - shifted.mean()
        scores[i] = float(shifted @ reference / (np.linalg.norm(shifted) * np.linalg.norm(reference) + 1e-300))
    best = int(np.argmax(scores))
    fraction = 0.0
    if 0 < best < lags.size - 1:
        left, centre, right = scores[best - 1 : best + 2]
        denominator = left - 2 * centre + right
        fraction = 0.5 * (left - right) / denominator if denominator < 0 else 0.0
    return float((lags[best] + fraction) * spacing_m), float(scores[best])


# ---------------------------------------------------------------------------
# Everything together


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
    """
    sample_time_s = np.asarray(sample_time_s, dtype=float)
    _check_times(sample_time_s, "sample_time_s")
    notes: list[str] = []
    track, at_rest, gaps = _smooth_fixes(
        np.asarray(fix_time_s, dtype=float), np.asarray(fix_x_m, dtype=float), np.asarray(fix_y_m, dtype=float), sample_time_s,
        noise_m=noise_m, jerk_psd_m2_per_s5=jerk_psd_m2_per_s5, latency_s=latency_s,
        standstill_speed_m_per_s=standstill_speed_m_per_s, gap_factor=gap_factor, notes=notes,
    )
    position, speed, distance, moving, standstills = _sample_motion(
        track, at_rest, sample_time_s, standstill_speed_m_per_s=standstill_speed_m_per_s,
        standstill_min_duration_s=standstill_min_duration_s, notes=notes,
    )
    reference_anchor = None
    try:
        reference_anchor = anchor_reference(position[:, 0], position[:, 1], distance, reference_x_m, reference_y_m, moving=moving)
    except ValueError as error:
        notes.append(f"reference: {error}")

    survey_anchor = None
    milepost = None
    direction_sign = _travel_sign(travel)
    if survey_x_m is not None:
        milepost, survey_anchor = _milepost_on_survey(
            track, sample_time_s, position, distance, moving, np.asarray(survey_x_m, dtype=float), np.asarray(survey_y_m, dtype=float),
            survey_milepost_m, reference_anchor, reference_x_m=reference_x_m, reference_y_m=reference_y_m,
            reference_milepost_m=reference_milepost_m, travel=travel, travel_given=travel_given, bias_prior_m=bias_prior_m, notes=notes,
        )
        if survey_anchor is not None:
            direction_sign = survey_anchor.direction
    if milepost is None:
        if reference_anchor is None:
            raise ValueError("no milepost can be computed: the vehicle does not move and there is no survey overlap")
        milepost = _milepost_on_reference(distance, reference_anchor, reference_milepost_m, travel, travel_given, notes)

    if antenna_from_axle1_m:
        milepost = milepost + direction_sign * antenna_from_axle1_m
        notes.append(f"milepost: moved {antenna_from_axle1_m:g} m forward along the travel, from the GPS antenna to axle 1")
    moving_idx = np.flatnonzero(moving)
    if moving_idx.size >= 2:
        trend = milepost[moving_idx[-1]] - milepost[moving_idx[0]]
        direction_sign = 1 if trend >= 0 else -1
    direction: Travel = "increasing" if direction_sign > 0 else "decreasing"
    notes.append(f"milepost: {milepost.min():.1f}-{milepost.max():.1f} m, {direction} with time")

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


def _smooth_fixes(fix_time_s, fix_x_m, fix_y_m, sample_time_s, *, noise_m, jerk_psd_m2_per_s5, latency_s,
                  standstill_speed_m_per_s, gap_factor, notes: list[str]) -> tuple[SmoothedTrack, np.ndarray, list[Gap]]:
    """The smoothed track with zero-velocity updates at the stops, the stopped fixes and the gaps (notes appended)."""
    gaps = find_gaps(fix_time_s, factor=gap_factor)
    # Two passes: find the certain cores of the stops on the raw fixes, then
    # smooth with zero-velocity updates there.
    at_rest = detect_standstill_fixes(fix_time_s, fix_x_m, fix_y_m, threshold_m_per_s=standstill_speed_m_per_s)
    track = smooth_track(
        fix_time_s, fix_x_m, fix_y_m, noise_m=noise_m, jerk_psd_m2_per_s5=jerk_psd_m2_per_s5,
        latency_s=latency_s, zero_velocity=at_rest,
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
            f"longest {longest:.1f} s (" + ", ".join(f"{g.start_s:.1f}-{g.end_s:.1f} s" for g in gaps[:10]) + (", ..." if len(gaps) > 10 else "") + ")"
        )
    lead = track.time_s[0] - sample_time_s[0]
    trail = sample_time_s[-1] - track.time_s[-1]
    if lead > 1.0 or trail > 1.0:
        notes.append(
            f"GPS: samples extend {max(lead, 0):.1f} s before the first and {max(trail, 0):.1f} s after the last fix: "
            "extrapolated at constant velocity"
        )
    return track, at_rest, gaps


def _sample_motion(track: SmoothedTrack, at_rest: np.ndarray, sample_time_s: np.ndarray, *, standstill_speed_m_per_s: float,
                   standstill_min_duration_s: float, notes: list[str]):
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
    speed = np.where(stopped, 0.0, raw_speed)
    distance = along_track_distance(sample_time_s, speed)
    moving = ~stopped
    if np.any(moving):
        notes.append(
            f"speed: {speed[moving].min():.2f}-{speed.max():.2f} m/s ({3.6 * speed[moving].min():.1f}-{3.6 * speed.max():.1f} km/h) "
            f"while moving, {distance[-1]:.1f} m travelled"
        )
    if standstills:
        notes.append(
            f"standstill: {len(standstills)} interval(s), {sum(st.duration_s for st in standstills):.1f} s "
            "(speed set to 0, distance frozen): " + ", ".join(f"{st.start_s:.1f}-{st.end_s:.1f} s" for st in standstills[:10])
        )
    return position, speed, distance, moving, standstills


def _milepost_on_survey(track, sample_time_s, position, distance, moving, survey_x_m, survey_y_m, survey_milepost_m, reference_anchor, *,
                        reference_x_m, reference_y_m, reference_milepost_m, travel, travel_given, bias_prior_m, notes: list[str]):
    """Milepost tied to the surveyed centreline, or (None, None) where the track does not overlap it (notes appended)."""
    if survey_milepost_m is None:
        survey_milepost_m, survey_notes = survey_mileposts_from_reference(survey_x_m, survey_y_m, reference_x_m, reference_y_m, reference_milepost_m)
        notes.append("survey: trolley.csv has no milepost_m; mileposts computed from the reference point along the rows")
        notes.extend(f"survey: {n}" for n in survey_notes)
    # Samples near a fix: inside gaps the track is the smoother's bridge.
    nearest = np.clip(np.searchsorted(track.time_s, sample_time_s), 1, max(track.time_s.size - 1, 1))
    to_fix = np.minimum(np.abs(sample_time_s - track.time_s[nearest - 1]), np.abs(track.time_s[np.minimum(nearest, track.time_s.size - 1)] - sample_time_s))
    nominal = float(np.median(np.diff(track.time_s))) if track.time_s.size > 1 else 0.2
    observed = to_fix <= max(0.5, 1.5 * nominal)
    result = milepost_from_survey(
        sample_time_s, position[:, 0], position[:, 1], distance, moving,
        survey_x_m, survey_y_m, survey_milepost_m, bias_prior_m=bias_prior_m, observed=observed,
    )
    if result is None:
        notes.append("survey: the GPS track does not overlap the surveyed centreline; milepost from the reference point alone")
        return None, None
    milepost, survey_anchor = result
    notes.append(
        f"milepost: tied to the surveyed centreline over {survey_anchor.overlap_length_m:.0f} m of travel "
        f"(track {survey_anchor.lateral_rms_m:.2f} m rms from the line after removing a GPS bias of "
        f"{np.sqrt(np.mean(np.sum(survey_anchor.bias_m**2, axis=1))):.2f} m rms; along-track bias known to "
        f"{survey_anchor.bias_along_std_m.min():.2f}-{survey_anchor.bias_along_std_m.max():.2f} m, "
        f"prior {survey_anchor.bias_prior_m:.2f} m); continued by integrated distance outside it"
    )
    if travel_given and _travel_sign(travel) != survey_anchor.direction:
        notes.append(
            f"WARNING: run.yaml says mileposts are {travel} along the travel, the survey says "
            f"{'increasing' if survey_anchor.direction > 0 else 'decreasing'}; the survey is followed"
        )
    if reference_anchor is not None and reference_anchor.passed:
        from_reference = milepost_from_reference(distance, reference_anchor, reference_milepost_m, "increasing" if survey_anchor.direction > 0 else "decreasing")
        disagreement = float(np.median(milepost - from_reference))
        notes.append(f"milepost: survey and reference point agree within {abs(disagreement):.2f} m")
    return milepost, survey_anchor


def _milepost_on_reference(distance, reference_anchor: ReferenceAnchor, reference_milepost_m: float, travel: Travel, travel_given: bool,
                           notes: list[str]) -> np.ndarray:
    """Milepost from the reference point along the integrated distance (notes appended)."""
    milepost = milepost_from_reference(distance, reference_anchor, reference_milepost_m, travel)
    if not travel_given:
        notes.append("milepost: run.yaml gives no reference.travel; mileposts assumed to grow along the travel")
    if reference_anchor.passed:
        notes.append(
            f"milepost: from the reference point, passed at s = {reference_anchor.distance_at_reference_m:.1f} m "
            f"({reference_anchor.lateral_offset_m:.2f} m from the track; fit over {reference_anchor.points_used} samples); "
            "each milepost carries the along-track GPS bias of its moment (typically ~1 m), which no anchor removes"
        )
    else:
        notes.append(
            f"WARNING: the run does not pass the reference point; it lies {reference_anchor.extrapolated_m:.1f} m beyond "
            f"the {'end' if reference_anchor.distance_at_reference_m > distance[-1] else 'start'} of the track, "
            f"{reference_anchor.lateral_offset_m:.1f} m off its direction: milepost extrapolated along a straight line"
        )
    if reference_anchor.lateral_offset_m > 15.0:
        notes.append(
            f"WARNING: the reference point is {reference_anchor.lateral_offset_m:.1f} m from the GPS track: "
            "check its coordinates and survey.crs"
        )
    return milepost
