"""The Rauch-Tung-Striebel smoother of the fixes (white-jerk model), standstills and the along-track distance.

Part of :mod:`trackcal.model.positioning` (the method is described there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

from trackcal.model.masks import true_runs
from trackcal.model.positioning.fixes import (
    check_times,
    DEFAULT_JERK_PSD_M2_PER_S5,
    STANDSTILL_MIN_DURATION_S,
    STANDSTILL_SPEED_M_PER_S,
    Standstill,
)

__all__ = ["SmoothedTrack", "smooth_track", "find_standstills", "detect_standstill_fixes", "along_track_distance"]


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

        Parameters
        ----------
        time_s : array_like
            (m,) times on the track's clock [s] (latency-corrected, as ``self.time_s``).

        Returns
        -------
        position_m, velocity_m_per_s : numpy.ndarray
            (m, 2) x/y position [m] and velocity [m/s] at each time.
        """
        t = np.asarray(time_s, dtype=float)
        tk = self.time_s
        p, v, a = self.position_m, self.velocity_m_per_s, self.acceleration_m_per_s2
        if tk.size == 1:
            dt = (t - tk[0])[:, None]
            return p[0] + v[0] * dt, np.broadcast_to(v[0], (t.size, 2)).copy()
        k = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, tk.size - 2)
        step = np.diff(tk)
        # The quintic of each interval in powers of tau (its own end states
        # scaled by h and h^2), evaluated by Horner's rule: one gather of six
        # coefficients per sample instead of twelve basis polynomials, and the
        # large coordinate p_k added last to the small polynomial part.
        # Axis-major (2, m) arrays: numpy is several times faster on them than
        # on (m, 2) arrays broadcast against an (m, 1) tau.
        coefficients = _hermite_coefficients(p.T, v.T, a.T, step)
        c1, c2, c3, c4, c5 = (np.take(c, k, axis=1) for c in coefficients)
        h = step[k]
        tau = np.clip((t - tk[k]) / h, 0.0, 1.0)
        position = np.take(p.T, k, axis=1) + tau * (c1 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5))))
        velocity = (c1 + tau * (2.0 * c2 + tau * (3.0 * c3 + tau * (4.0 * c4 + tau * (5.0 * c5))))) / h
        position, velocity = np.ascontiguousarray(position.T), np.ascontiguousarray(velocity.T)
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


def _hermite_coefficients(p: np.ndarray, v: np.ndarray, a: np.ndarray, step: np.ndarray) -> tuple[np.ndarray, ...]:
    """c1..c5 of the quintic Hermite ``p(tau) = p_k + c1 tau + ... + c5 tau^5`` on each interval.

    ``p``, ``v``, ``a``: states at the n fixes along the last axis, shape
    (..., n); ``step``: the n - 1 intervals h [s]. Returns five arrays of
    shape (..., n - 1).

    It matches position, velocity and acceleration at both ends of the
    interval (tau = (t - t_k) / h in 0..1): the basis
    h0 = 1 - 10 tau^3 + 15 tau^4 - 6 tau^5, h1 = tau - 6 tau^3 + 8 tau^4 - 3 tau^5,
    h2 = (tau^2 - 3 tau^3 + 3 tau^4 - tau^5) / 2, h3 = (tau^3 - 2 tau^4 + tau^5) / 2,
    h4 = -4 tau^3 + 7 tau^4 - 3 tau^5, h5 = 1 - h0 written in powers of tau.
    """
    h = step
    rise = p[..., 1:] - p[..., :-1]
    v0, v1 = v[..., :-1] * h, v[..., 1:] * h
    a0, a1 = a[..., :-1] * (h * h), a[..., 1:] * (h * h)
    c3 = 10.0 * rise - 6.0 * v0 - 4.0 * v1 - 1.5 * a0 + 0.5 * a1
    c4 = -15.0 * rise + 8.0 * v0 + 7.0 * v1 + 1.5 * a0 - a1
    c5 = 6.0 * rise - 3.0 * v0 - 3.0 * v1 - 0.5 * a0 + 0.5 * a1
    return v0, 0.5 * a0, c3, c4, c5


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
    check_times(t, "fix_time_s")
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
    forward = _kalman_filter(
        z, F, Q, float(noise_m) ** 2, float(outlier_gate_sigma), zupt, float(zero_velocity_noise_m_per_s) ** 2
    )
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


def _kalman_filter(
    z: np.ndarray, F: np.ndarray, Q: np.ndarray, r: float, gate_sigma: float, zupt: np.ndarray, r_zupt: float
) -> _FilterPass:
    """Forward pass: predict, gate the fix (2-D Mahalanobis), update, and zero-velocity updates at rest."""
    return _FilterPass(*_kalman_forward(F[:, 0, 1], Q, z, r, gate_sigma**2, zupt, r_zupt))


def _kalman_forward(h, Q, z, r, gate2, zupt, r_zupt):
    """The forward Kalman filter of :func:`smooth_track` in scalar arithmetic.

    x and y share the model, the noise and the fix times, so they share one
    symmetric 3x3 covariance (six numbers) and the recursion is written out
    for F = [[1, h, h^2/2], [0, 1, h], [0, 0, 1]]: Python floats instead of
    numpy calls on 3x3 arrays, whose overhead dominated (measured: 55 us per
    fix before, the same numbers to rounding after). The innovation gate
    makes each step depend on the previous ones, so this stays a loop; only
    the filtered states are kept in it, and the predictions are recomputed
    from them afterwards in numpy with the same operations in the same
    order (:func:`_predictions`, bitwise the loop's).
    """
    n = z.shape[0]
    rejected = np.zeros(n, dtype=bool)
    zx, zy = z[:, 0].tolist(), z[:, 1].tolist()
    flags = zupt.tolist()
    # Broad prior: position from the first fix, any speed a tram can have.
    prior = (zx[0], 0.0, 0.0, zy[0], 0.0, 0.0, r, 0.0, 0.0, 30.0**2, 0.0, 3.0**2)
    px0, px1, px2, py0, py1, py2, p00, p01, p02, p11, p12, p22 = prior
    in_a_row = 0
    filtered = []
    steps = zip(
        [0.0] + h.tolist(),
        *([0.0] + Q[:, i, j].tolist() for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))),
        zx,
        zy,
        flags,
    )
    for k, (a, q00, q01, q02, q11, q12, q22, fx, fy, at_rest) in enumerate(steps):
        if k > 0:
            b = 0.5 * a * a
            px0, px1 = px0 + a * px1 + b * px2, px1 + a * px2
            py0, py1 = py0 + a * py1 + b * py2, py1 + a * py2
            r00 = p00 + a * p01 + b * p02
            r01 = p01 + a * p11 + b * p12
            r02 = p02 + a * p12 + b * p22
            r11 = p11 + a * p12
            r12 = p12 + a * p22
            p00 = r00 + a * r01 + b * r02 + q00
            p01 = r01 + a * r02 + q01
            p02 = r02 + q02
            p11 = r11 + a * r12 + q11
            p12 = r12 + q12
            p22 = p22 + q22
        ix = fx - px0
        iy = fy - py0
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
        if at_rest:
            # Sequential scalar updates of velocity, then acceleration, towards 0.
            state = _toward_zero(1, r_zupt, px0, px1, px2, py0, py1, py2, p00, p01, p02, p11, p12, p22)
            px0, px1, px2, py0, py1, py2, p00, p01, p02, p11, p12, p22 = _toward_zero(2, r_zupt, *state)
        filtered.append((px0, px1, px2, py0, py1, py2, p00, p01, p02, p11, p12, p22))
    filt = np.asarray(filtered)
    pred = _predictions(filt, np.asarray(prior), h, Q)
    x_pred, P_pred = _unpack_states(pred)
    x_filt, P_filt = _unpack_states(filt)
    return x_pred, P_pred, x_filt, P_filt, rejected


def _toward_zero(j, r, px0, px1, px2, py0, py1, py2, p00, p01, p02, p11, p12, p22):
    """State and covariance after observing component ``j``
    (1 velocity, 2 acceleration) of x and y as 0 with variance ``r``.

    Only at standstills, so a call per update costs little; the moving
    steps keep their update written out in the loop.
    """
    c0, c1, c2 = (p01, p11, p12) if j == 1 else (p02, p12, p22)
    d = (p11 if j == 1 else p22) + r
    g0, g1, g2 = c0 / d, c1 / d, c2 / d
    ex, ey = (px1, py1) if j == 1 else (px2, py2)
    return (
        px0 - g0 * ex,
        px1 - g1 * ex,
        px2 - g2 * ex,
        py0 - g0 * ey,
        py1 - g1 * ey,
        py2 - g2 * ey,
        p00 - g0 * c0,
        p01 - g0 * c1,
        p02 - g0 * c2,
        p11 - g1 * c1,
        p12 - g1 * c2,
        p22 - g2 * c2,
    )


def _predictions(filtered: np.ndarray, prior: np.ndarray, h: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """The loop's predictions from its filtered states, rows (x0, x1, x2, y0, y1, y2, p00, p01, p02, p11, p12, p22).

    Row 0 is the prior; row k the prediction from row k - 1 of ``filtered``
    over h[k - 1], written with the loop's operations in the loop's order,
    so the numbers are bitwise the ones the loop would have kept.
    """
    pred = np.empty_like(filtered)
    pred[0] = prior
    if filtered.shape[0] > 1:
        px0, px1, px2, py0, py1, py2, p00, p01, p02, p11, p12, p22 = filtered[:-1].T
        a = h
        b = 0.5 * a * a
        r00 = p00 + a * p01 + b * p02
        r01 = p01 + a * p11 + b * p12
        r02 = p02 + a * p12 + b * p22
        r11 = p11 + a * p12
        r12 = p12 + a * p22
        rows = pred[1:]
        rows[:, 0], rows[:, 1], rows[:, 2] = px0 + a * px1 + b * px2, px1 + a * px2, px2
        rows[:, 3], rows[:, 4], rows[:, 5] = py0 + a * py1 + b * py2, py1 + a * py2, py2
        rows[:, 6] = r00 + a * r01 + b * r02 + Q[:, 0, 0]
        rows[:, 7] = r01 + a * r02 + Q[:, 0, 1]
        rows[:, 8] = r02 + Q[:, 0, 2]
        rows[:, 9] = r11 + a * r12 + Q[:, 1, 1]
        rows[:, 10] = r12 + Q[:, 1, 2]
        rows[:, 11] = p22 + Q[:, 2, 2]
    return pred


def _unpack_states(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """States (n, 3, 2) and symmetric covariances (n, 3, 3) from rows of the twelve numbers."""
    n = rows.shape[0]
    states = np.empty((n, 3, 2))
    states[:, :, 0] = rows[:, 0:3]
    states[:, :, 1] = rows[:, 3:6]
    covariances = np.empty((n, 3, 3))
    c = rows[:, 6:]
    covariances[:, 0, 0], covariances[:, 1, 1], covariances[:, 2, 2] = c[:, 0], c[:, 3], c[:, 5]
    covariances[:, 0, 1] = covariances[:, 1, 0] = c[:, 1]
    covariances[:, 0, 2] = covariances[:, 2, 0] = c[:, 2]
    covariances[:, 1, 2] = covariances[:, 2, 1] = c[:, 4]
    return states, covariances


def _rts_backward(forward: _FilterPass, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rauch-Tung-Striebel backward pass: smoothed states and covariances.

    With the gains C_k = P_f F^T P_pred^-1 (they do not depend on the
    smoothed states), the recursions

        x_s[k] = x_f[k] + C_k (x_s[k+1] - x_pred[k+1])
        P_s[k] = P_f[k] + C_k (P_s[k+1] - P_pred[k+1]) C_k^T

    are linear in the smoothed quantities. Written for the corrections
    e_k = x_s[k] - x_f[k] and E_k = P_s[k] - P_f[k] (zero at the last fix),

        e_k = C_k e_{k+1} + C_k (x_f[k+1] - x_pred[k+1])
        E_k = C_k E_{k+1} C_k^T + C_k (P_f[k+1] - P_pred[k+1]) C_k^T,

    each is one block upper-bidiagonal system with identity diagonal blocks,
    solved by LAPACK's banded back-substitution (:func:`backward_recursion`,
    :func:`backward_covariance_recursion`) instead of a Python loop over the fixes. The corrections are small
    numbers (metres, not the projected coordinates of millions of metres),
    so nothing is lost to cancellation.
    """
    x_smooth = forward.x_filt.copy()
    P_smooth = forward.P_filt.copy()
    n = forward.x_filt.shape[0]
    if n > 1:
        C = np.swapaxes(np.linalg.solve(forward.P_pred[1:], F @ forward.P_filt[:-1]), 1, 2)
        Ct = np.swapaxes(C, 1, 2)
        update = forward.x_filt[1:] - forward.x_pred[1:]
        x_smooth[:-1] += backward_recursion(C, C @ update)
        P_smooth[:-1] += backward_covariance_recursion(C, C @ (forward.P_filt[1:] - forward.P_pred[1:]) @ Ct)
    return x_smooth, P_smooth


def backward_covariance_recursion(C: np.ndarray, G: np.ndarray) -> np.ndarray:
    """E_k = C_k E_{k+1} C_k^T + G_k for k = m-1 down to 0, with E_m = 0 and G_k symmetric; shapes (m, d, d).

    The map E -> C E C^T is linear on the d (d + 1) / 2 numbers of a
    symmetric E (its upper triangle u): u' = S u with
    S[(i, j), (p, q)] = C_ip C_jq + C_iq C_jp for p < q and C_ip C_jp for
    p = q, so the recursion is :func:`backward_recursion` in that space.

    Parameters
    ----------
    C : numpy.ndarray
        (m, d, d) smoother gains C_k.
    G : numpy.ndarray
        (m, d, d) symmetric terms G_k (covariance units, e.g. [m^2]).

    Returns
    -------
    numpy.ndarray
        (m, d, d) symmetric E_k, unit of ``G``.
    """
    m, d, _ = C.shape
    rows, columns = np.triu_indices(d)
    i, j = rows[:, None], columns[:, None]
    p, q = rows[None, :], columns[None, :]
    congruence = C[:, i, p] * C[:, j, q] + (p != q) * (C[:, i, q] * C[:, j, p])
    upper = backward_recursion(congruence, G[:, rows, columns][:, :, None])[:, :, 0]
    E = np.empty((m, d, d))
    E[:, rows, columns] = upper
    E[:, columns, rows] = upper
    return E


def backward_recursion(M: np.ndarray, g: np.ndarray) -> np.ndarray:
    """y_k = M_k y_{k+1} + g_k for k = m-1 down to 0, with y_m = 0; shapes M (m, d, d), g (m, d, c) -> (m, d, c).

    The recursion is the block upper-bidiagonal system y_k - M_k y_{k+1} =
    g_k with identity diagonal blocks (bandwidth 2d - 1), solved by one
    banded back-substitution (LAPACK ``dtbtrs``, unit diagonal): the same
    sums as the loop, in compiled code.

    Parameters
    ----------
    M : numpy.ndarray
        (m, d, d) matrices M_k.
    g : numpy.ndarray
        (m, d, c) terms g_k, any unit.

    Returns
    -------
    numpy.ndarray
        (m, d, c) y_k, unit of ``g``; ``ValueError`` if LAPACK reports a failure.
    """
    m, d, _ = M.shape
    if m == 0:
        return np.zeros_like(g)
    bandwidth = 2 * d - 1
    banded = np.zeros((bandwidth + 1, m * d))
    # A[d k + i, d (k + 1) + j] = -M_k[i, j], stored at banded[bandwidth + row - column, column]
    for i in range(d):
        for j in range(d):
            banded[d - 1 - j + i, d + j :: d] = -M[:-1, i, j]
    rhs = g.reshape(m * d, -1)
    solution, info = lapack.dtbtrs(banded, rhs, uplo="U", trans="N", diag="U")
    if info != 0:
        raise ValueError(f"banded back-substitution failed (LAPACK info {info})")
    return solution.reshape(g.shape)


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
    for start, stop in true_runs(slow):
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
    """Fixes at which the vehicle certainly stands:
    a least-squares line through the raw fixes of a centred window moves slower than the threshold.

    Why a long window: the speed of a line fitted to N fixes over T seconds
    with noise sigma has standard deviation sigma * sqrt(12 / (N T^2)); at
    5 Hz and 1.5 m that is 0.29 m/s for T = 3 s but 0.07 m/s for T = 8 s.
    Only stops longer than about the window are found this way, and only
    their core (the window must lie inside the stop); the zero-velocity
    update there lets the smoother settle the edges, and :func:`locate`
    adds samples where the smoothed speed stays below the threshold.

    Parameters
    ----------
    fix_time_s : numpy.ndarray
        (n,) fix times [s], increasing.
    x_m, y_m : numpy.ndarray
        (n,) raw fix positions, projected [m].
    window_s : float
        Length of the centred window [s].
    threshold_m_per_s : float
        Largest speed of the fitted line that counts as standing [m/s].
    min_fixes : int
        Fewest fixes a window needs (it must also span three quarters of ``window_s``).

    Returns
    -------
    numpy.ndarray
        (n,) bool: True at fixes where the vehicle stands.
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
    sums = {
        name: window_sums(v)
        for name, v in (
            ("t", tc),
            ("tt", tc * tc),
            ("x", x - x.mean()),
            ("y", y - y.mean()),
            ("tx", tc * (x - x.mean())),
            ("ty", tc * (y - y.mean())),
        )
    }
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
    """Distance travelled [m] since the first sample: trapezoidal integral of the speed.

    Parameters
    ----------
    time_s : array_like
        (n,) sample times [s].
    speed_m_per_s : array_like
        (n,) speed [m/s] (0 at standstills).

    Returns
    -------
    numpy.ndarray
        (n,) distance [m], 0 at the first sample.
    """
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(speed_m_per_s, dtype=float)
    return np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])


# ---------------------------------------------------------------------------
