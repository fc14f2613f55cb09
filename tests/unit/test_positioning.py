"""Positioning: GPS smoothing, speed, standstills, milepost (trackcal.model.positioning, trackcal.positioning.samples).

Truth comes from outside the code under test: exact kinematics (linear and
circular motion), a batch least-squares solution of the same linear-Gaussian
model (for the RTS smoother and its interpolation), and a seeded simulated
run (tests/helpers/positioning_sim.py: a 2.25 km alignment of straights,
clothoids and arcs built from curvature, a jerk-limited speed profile with a
stop, 5 Hz fixes with 1.5 m white noise, a first-order Gauss-Markov bias of
1 m rms per axis with 100 s correlation, dropouts). Milepost errors are
pooled over fixed sets of seeds, because one realisation of a bias that is
correlated over 100 s says little about its rms.

Figures measured when the tests were written (printed with -s):

* speed, exact fixes: max relative error 0.18 % above 3 m/s; noisy fixes:
  0.19 m/s rms, mean error +0.007 m/s; eq. (1) on noisy fixes: 10 m/s rms.
* distance travelled over 2249 m: naive sum between fixes +53 %, smoother
  +0.06 %; an 18.5 s stop adds at most 0.2 m (4.3 m without standstill
  handling).
* milepost, 20 seeds, bias 1 m rms per axis: (a) 300 m survey on a curve:
  0.86 m rms on the stretch (0.91 m over the run; over 100 other seeds
  0.94 +- 0.05 m, so the 1 m target is met narrowly); (b) reference point only:
  1.08 m rms, of which 1.01 m is the along-track GPS bias at each sample's
  time and 0.43 m the rest; without bias 0.39 m. A profile alignment with
  the trolley brings the stretch to 0.54 m. 0.1 s latency: 1.95 m
  uncorrected, 0.79 m corrected (0.79 m without latency).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from trackcal.model import positioning as mp
from tests.helpers.positioning_sim import simulate_run
from trackcal.io.paramfile import table3_vehicle

SURVEY_STRETCH_M = (950.0, 1250.0)  # alignment chainage: R = 300 m arc, clothoid, straight
STRAIGHT_STRETCH_M = (1300.0, 1600.0)
HEADLINE_SEEDS = range(200, 220)


def rms(values) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def locate_sim(sim, *, survey=None, omit_survey_milepost=False, latency_s=0.0, noise_m=1.5, **kwargs):
    survey_kwargs = {}
    if survey is not None:
        sx, sy, sm = sim.survey(*survey)
        survey_kwargs = dict(survey_x_m=sx, survey_y_m=sy, survey_milepost_m=None if omit_survey_milepost else sm)
    return mp.locate(
        sim.fix_time_s,
        sim.fix_x_m,
        sim.fix_y_m,
        sim.sample_time_s,
        reference_x_m=sim.reference_x_m,
        reference_y_m=sim.reference_y_m,
        reference_milepost_m=sim.reference_milepost_m,
        travel=sim.travel,
        latency_s=latency_s,
        noise_m=noise_m,
        **survey_kwargs,
        **kwargs,
    )


def bias_explained_error(sim) -> np.ndarray:
    """Milepost error a perfect smoother would still make from the GPS bias alone.

    The biased track is the true one moved by b(t). Where it passes the
    reference, the anchor is right; from there its length grows by
    d(b_along) - kappa b_cross ds (the length of an offset curve), so the
    milepost at time t is off by b_along(t) - int_ref^t kappa b_cross ds,
    signed along the mileposts.
    """
    sign = 1 if sim.travel == "increasing" else -1
    heading = sim.alignment.heading(sim.true_path_s_m) + (0.0 if sign > 0 else np.pi)
    kappa = sign * np.interp(sim.true_path_s_m, sim.alignment.s_m, sim.alignment.curvature_per_m)
    t = sim.sample_time_s
    bx = np.interp(t, sim.fix_time_s, sim.fix_bias_m[:, 0])
    by = np.interp(t, sim.fix_time_s, sim.fix_bias_m[:, 1])
    along = bx * np.cos(heading) + by * np.sin(heading)
    across = -bx * np.sin(heading) + by * np.cos(heading)
    offset_length = np.cumsum(kappa * across * np.concatenate([[0.0], np.diff(sim.true_distance_m)]))
    at_reference = int(np.argmin(np.abs(sim.true_milepost_m - sim.reference_milepost_m)))
    return sign * (along - (offset_length - offset_length[at_reference]))


# ---------------------------------------------------------------------------
# The paper's literal steps


def test_resample_linear_reproduces_linear_motion_and_holds_the_ends():
    fix_t = np.array([0.0, 0.2, 0.4, 0.9, 1.1])  # irregular, with a gap
    values = np.column_stack([3.0 + 12.0 * fix_t, -2.0 * fix_t])
    sample_t = np.arange(-0.05, 1.2, 0.01)
    out = mp.resample_linear(fix_t, values, sample_t)
    inside = (sample_t >= 0) & (sample_t <= 1.1)
    np.testing.assert_allclose(out[inside, 0], 3.0 + 12.0 * sample_t[inside], atol=1e-12)
    np.testing.assert_allclose(out[inside, 1], -2.0 * sample_t[inside], atol=1e-12)
    assert out[0, 0] == values[0, 0] and out[-1, 1] == values[-1, 1]
    with pytest.raises(ValueError, match="increase"):
        mp.resample_linear(fix_t[::-1], values, sample_t)


def test_find_gaps_reports_intervals_longer_than_the_factor():
    t = np.concatenate([np.arange(0, 10, 0.2), np.arange(10.6, 20, 0.2), np.arange(23.0, 25, 0.2)])
    gaps = mp.find_gaps(t, nominal_interval_s=0.2)
    assert [(round(g.start_s, 1), round(g.end_s, 1)) for g in gaps] == [(9.8, 10.6), (19.8, 23.0)]
    assert gaps[1].duration_s == pytest.approx(3.2)
    assert mp.find_gaps(np.arange(0, 5, 0.2)) == []


def test_speed_eq1_is_the_paper_formula():
    dt = 0.01
    t = np.arange(0, 2, dt)
    x, y = 100 + 9.0 * t, 50 + 12.0 * t  # 15 m/s
    v = mp.speed_eq1(x, y, dt)
    np.testing.assert_allclose(v, 15.0, rtol=1e-9)
    assert v.shape == x.shape


# ---------------------------------------------------------------------------
# The smoother against the batch solution of the same model


def batch_smoother(t, z, r, q, extra_times=(), zero_velocity=None, r_zupt=0.02**2):
    """Posterior mean of the white-jerk model by one big least-squares solve (1 axis)."""
    times = np.concatenate([t, np.asarray(extra_times, float)])
    order = np.argsort(times, kind="stable")
    times = times[order]
    is_fix = order < t.size
    n = times.size
    rows, rhs, weights = [], [], []

    def add(row, value, variance):
        rows.append(row)
        rhs.append(value)
        weights.append(1 / variance)

    # Prior on the first state, as the smoother defines it.
    for j, (value, variance) in enumerate(zip([z[0], 0.0, 0.0], [r, 30.0**2, 3.0**2])):
        row = np.zeros(3 * n)
        row[j] = 1
        add(row, value, variance)
    # Process model: whitened x_{k+1} - F x_k.
    for k in range(n - 1):
        h = times[k + 1] - times[k]
        F = np.array([[1, h, h * h / 2], [0, 1, h], [0, 0, 1]])
        Q = q * np.array([[h**5 / 20, h**4 / 8, h**3 / 6], [h**4 / 8, h**3 / 3, h**2 / 2], [h**3 / 6, h**2 / 2, h]])
        L = np.linalg.cholesky(np.linalg.inv(Q))
        block = np.zeros((3, 3 * n))
        block[:, 3 * (k + 1) : 3 * (k + 2)] = np.eye(3)
        block[:, 3 * k : 3 * (k + 1)] = -F
        for row in L.T @ block:
            add(row, 0.0, 1.0)
    fix_index = np.flatnonzero(is_fix)
    for i, k in enumerate(fix_index):
        original = order[k]
        row = np.zeros(3 * n)
        row[3 * k] = 1
        add(row, z[original], r)
        if zero_velocity is not None and zero_velocity[original]:
            for j in (1, 2):
                row = np.zeros(3 * n)
                row[3 * k + j] = 1
                add(row, 0.0, r_zupt)
    A = np.array(rows)
    w = np.sqrt(np.array(weights))
    solution = np.linalg.lstsq(A * w[:, None], np.array(rhs) * w, rcond=None)[0].reshape(n, 3)
    return times, solution, is_fix


def test_rts_smoother_equals_the_batch_least_squares_solution_and_interpolates_exactly():
    rng = np.random.default_rng(7)
    t = np.cumsum(rng.uniform(0.15, 0.3, 40))
    t = np.delete(t, np.arange(15, 22))  # a gap
    moving_time = np.minimum(t, 6.0)  # at rest after 6 s
    truth_x = 5.0 * moving_time - 0.4 * moving_time**2
    truth_y = 20.0 * np.sin(0.1 * moving_time)
    x = truth_x + rng.normal(0, 1.5, t.size)
    y = truth_y + rng.normal(0, 1.5, t.size)
    zupt = t > 6.5  # exercise the zero-velocity update too
    q, r = 0.2, 1.5**2
    track = mp.smooth_track(t, x, y, noise_m=1.5, jerk_psd_m2_per_s5=q, zero_velocity=zupt, outlier_gate_sigma=np.inf)
    between = np.array([t[3] + 0.07, 0.5 * (t[14] + t[15]), t[15] - 0.01])
    for axis, z in enumerate((x, y)):
        times, states, is_fix = batch_smoother(t, z, r, q, extra_times=between, zero_velocity=zupt)
        np.testing.assert_allclose(track.position_m[:, axis], states[is_fix, 0], atol=1e-6)
        np.testing.assert_allclose(track.velocity_m_per_s[:, axis], states[is_fix, 1], atol=1e-6)
        np.testing.assert_allclose(track.acceleration_m_per_s2[:, axis], states[is_fix, 2], atol=1e-6)
        # Between fixes the quintic Hermite of the smoothed states is the
        # smoother's own estimate there (gap included).
        position, velocity = track.at(times[~is_fix])
        np.testing.assert_allclose(position[:, axis], states[~is_fix, 0], atol=1e-6)
        np.testing.assert_allclose(velocity[:, axis], states[~is_fix, 1], atol=1e-6)


def test_outlier_fix_is_rejected():
    t = np.arange(0, 30, 0.2)
    x = 10.0 * t
    y = np.zeros_like(t)
    x[75] += 40.0  # a multipath jump
    track = mp.smooth_track(t, x, y, noise_m=0.5)
    assert track.rejected[75] and track.rejected.sum() == 1
    assert abs(track.position_m[75, 0] - 10.0 * t[75]) < 0.5


# ---------------------------------------------------------------------------
# The vectorised recursions against the loops they replaced
#
# Reference implementations: the Python loops of the smoother's RTS backward
# pass, of the survey-bias smoother's backward pass and the forward filter
# that stored its predictions, the Hermite basis evaluation of
# SmoothedTrack.at and the (points, candidates, 2) projection, as they were
# before they were rewritten (backward passes as banded back-substitutions,
# Horner's rule, x/y arrays). Random inputs with fixed seeds, in a local
# frame (hundreds of metres: at projected coordinates of 4e6 m both versions
# carry the same ~1e-9 m of rounding of the large coordinates).


def _reference_kalman_forward(h, Q, z, r, gate2, zupt, r_zupt):
    n = z.shape[0]
    x_pred, P_pred, x_filt, P_filt = np.empty((n, 3, 2)), np.empty((n, 3, 3)), np.empty((n, 3, 2)), np.empty((n, 3, 3))
    rejected = np.zeros(n, dtype=bool)
    hs = h.tolist()
    q00, q01, q02, q11, q12, q22 = (Q[:, i, j].tolist() for i, j in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)))
    zx, zy = z[:, 0].tolist(), z[:, 1].tolist()
    flags = zupt.tolist()
    px0, px1, px2 = zx[0], 0.0, 0.0
    py0, py1, py2 = zy[0], 0.0, 0.0
    p00, p01, p02, p11, p12, p22 = r, 0.0, 0.0, 30.0**2, 0.0, 3.0**2
    in_a_row = 0
    pred_x, pred_p, filt_x, filt_p = [None] * n, [None] * n, [None] * n, [None] * n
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
        ix, iy = zx[k] - px0, zy[k] - py0
        s = p00 + r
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
        states[:, :, 0], states[:, :, 1] = values[:, :3], values[:, 3:]
        c = np.asarray(ps)
        covariances[:, 0, 0], covariances[:, 1, 1], covariances[:, 2, 2] = c[:, 0], c[:, 3], c[:, 5]
        covariances[:, 0, 1] = covariances[:, 1, 0] = c[:, 1]
        covariances[:, 0, 2] = covariances[:, 2, 0] = c[:, 2]
        covariances[:, 1, 2] = covariances[:, 2, 1] = c[:, 4]
    return x_pred, P_pred, x_filt, P_filt, rejected


def _reference_rts_backward(x_pred, P_pred, x_filt, P_filt, F):
    x_smooth, P_smooth = np.empty_like(x_filt), np.empty_like(P_filt)
    x_smooth[-1], P_smooth[-1] = x_filt[-1], P_filt[-1]
    n = x_filt.shape[0]
    if n > 1:
        C = np.swapaxes(np.linalg.solve(P_pred[1:], F @ P_filt[:-1]), 1, 2)
        Ct = np.swapaxes(C, 1, 2)
        for k in range(n - 2, -1, -1):
            x_smooth[k] = x_filt[k] + C[k] @ (x_smooth[k + 1] - x_pred[k + 1])
            P_smooth[k] = P_filt[k] + C[k] @ (P_smooth[k + 1] - P_pred[k + 1]) @ Ct[k]
    return x_smooth, P_smooth


def _reference_hermite_at(track, time_s):
    t, tk = np.asarray(time_s, float), track.time_s
    p, v, a = track.position_m, track.velocity_m_per_s, track.acceleration_m_per_s2
    k = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, tk.size - 2)
    h = (tk[k + 1] - tk[k])[:, None]
    tau = np.clip((t - tk[k]) / h[:, 0], 0.0, 1.0)[:, None]
    t2, t3 = tau * tau, tau * tau * tau
    t4, t5 = t3 * tau, t3 * t2
    h0, h1 = 1 - 10 * t3 + 15 * t4 - 6 * t5, tau - 6 * t3 + 8 * t4 - 3 * t5
    h2, h3 = 0.5 * (t2 - 3 * t3 + 3 * t4 - t5), 0.5 * (t3 - 2 * t4 + t5)
    h4, h5 = -4 * t3 + 7 * t4 - 3 * t5, 10 * t3 - 15 * t4 + 6 * t5
    d0, d1 = -30 * t2 + 60 * t3 - 30 * t4, 1 - 18 * t2 + 32 * t3 - 15 * t4
    d2, d3 = 0.5 * (2 * tau - 9 * t2 + 12 * t3 - 5 * t4), 0.5 * (3 * t2 - 8 * t3 + 5 * t4)
    d4, d5 = -12 * t2 + 28 * t3 - 15 * t4, 30 * t2 - 60 * t3 + 30 * t4
    pk, vk, ak, pn, vn, an = p[k], v[k], a[k], p[k + 1], v[k + 1], a[k + 1]
    position = pk * h0 + vk * h * h1 + ak * h * h * h2 + pn * h5 + vn * h * h4 + an * h * h * h3
    velocity = (pk * d0 + vk * h * d1 + ak * h * h * d2 + pn * d5 + vn * h * d4 + an * h * h * d3) / h
    for outside, end in ((t < tk[0], 0), (t > tk[-1], -1)):
        position[outside] = p[end] + v[end] * (t[outside] - tk[end])[:, None]
        velocity[outside] = v[end]
    return position, velocity


def _random_fixes(rng, n):
    """Irregular fix times with a gap, a curving noisy track, stops (zero-velocity flags) and multipath jumps."""
    t = np.cumsum(rng.uniform(0.15, 0.3, n))
    t[n // 2 :] += rng.uniform(3.0, 20.0)  # a gap
    x = 300.0 + 11.0 * t + 40.0 * np.sin(t / 25.0) + rng.normal(0, 1.5, n)
    y = -200.0 + 30.0 * np.cos(t / 30.0) + rng.normal(0, 1.5, n)
    zupt = np.zeros(n, bool)
    for start in rng.integers(0, n - 40, 3):
        zupt[start : start + int(rng.integers(5, 40))] = True
    jumps = rng.integers(1, n, max(1, n // 150))
    x[jumps] += rng.choice([-1, 1], jumps.size) * rng.uniform(20, 60, jumps.size)
    return t, x, y, zupt


def _assert_relative(actual, expected, tolerance=1e-9, scale=None):
    """max |actual - expected| within ``tolerance`` of the largest |expected| (or of ``scale``)."""
    scale = max(float(np.max(np.abs(expected))), 1e-300) if scale is None else scale
    assert float(np.max(np.abs(actual - expected))) <= tolerance * scale


def test_smoother_equals_the_loops_it_replaced_on_random_fixes():
    from trackcal.model.positioning import smoother as sm

    rng = np.random.default_rng(20240611)
    rejections = 0
    for n in (2, 3, 17, 400, 2500):
        t, x, y, zupt = _random_fixes(rng, max(n, 50))
        t, x, y, zupt = t[:n], x[:n], y[:n], zupt[:n]
        q, r, r_zupt = 0.2, 1.5**2, 0.02**2
        track = mp.smooth_track(t, x, y, noise_m=1.5, jerk_psd_m2_per_s5=q, zero_velocity=zupt)
        h = np.diff(t)
        F, Q = sm._transition(h), sm._process_noise(h, q)
        x_pred, P_pred, x_filt, P_filt, rejected = _reference_kalman_forward(
            h, Q, np.column_stack([x, y]), r, 36.0, zupt, r_zupt
        )
        # the forward filter keeps its loop: bitwise the same numbers
        for new, old in zip(
            sm._kalman_forward(h, Q, np.column_stack([x, y]), r, 36.0, zupt, r_zupt),
            (x_pred, P_pred, x_filt, P_filt, rejected),
        ):
            # exact: both are scalar IEEE operations (Python floats,
            # numpy elementwise ufuncs) in the same order, no BLAS, no FMA
            np.testing.assert_array_equal(new, old)
        x_smooth, P_smooth = _reference_rts_backward(x_pred, P_pred, x_filt, P_filt, F)
        # exact: booleans from the gate on bitwise-equal innovations (above)
        np.testing.assert_array_equal(track.rejected, rejected)
        rejections += int(rejected.sum())
        _assert_relative(track.position_m, x_smooth[:, 0, :])
        _assert_relative(track.velocity_m_per_s, x_smooth[:, 1, :])
        _assert_relative(track.acceleration_m_per_s2, x_smooth[:, 2, :])
        _assert_relative(track.position_std_m, np.sqrt(np.maximum(P_smooth[:, 0, 0], 0.0)))
        if n >= 2:
            samples = np.sort(np.concatenate([rng.uniform(t[0] - 2.0, t[-1] + 2.0, 3000), t]))
            position, velocity = track.at(samples)
            reference_position, reference_velocity = _reference_hermite_at(track, samples)
            _assert_relative(position, reference_position)
            # The basis form adds position-sized terms and divides by h: its own rounding is about
            # eps |p| / h, which sets the velocity scale where the vehicle stands (zero-velocity fixes).
            floor = 1e-6 * float(np.max(np.abs(track.position_m))) / float(np.min(np.diff(t)))
            _assert_relative(velocity, reference_velocity, scale=max(float(np.max(np.abs(reference_velocity))), floor))
    assert rejections > 0  # the gate was exercised


def _reference_smooth_bias_backward(mean_p, cov_p, mean_f, cov_f, phi):
    mean_s, cov_s = mean_f.copy(), cov_f.copy()
    C = phi[:, None, None] * np.matmul(cov_f[:-1], np.linalg.inv(cov_p[1:]))
    Ct = np.swapaxes(C, 1, 2)
    for k in range(mean_f.shape[0] - 2, -1, -1):
        mean_s[k] = mean_f[k] + C[k] @ (mean_s[k + 1] - mean_p[k + 1])
        cov_s[k] = cov_f[k] + C[k] @ (cov_s[k + 1] - cov_p[k + 1]) @ Ct[k]
    return mean_s, cov_s


def test_survey_bias_smoother_equals_the_loop_it_replaced():
    from trackcal.model.positioning import survey

    rng = np.random.default_rng(11)
    for w in (2, 5, 300):
        time_s = np.cumsum(rng.uniform(1.5, 4.0, w))
        angle = np.cumsum(rng.normal(0, 0.2, w))
        normal = np.column_stack([-np.sin(angle), np.cos(angle)])
        lateral = rng.normal(0, 0.8, w)
        prior, correlation, noise = 0.9, 100.0, 0.4
        mean_s, cov_s = survey._smooth_bias(
            time_s, normal, lateral, prior_m=prior, correlation_s=correlation, noise_m=noise
        )
        # the forward filter of the same model, written out with numpy (it is not what was replaced)
        phi = np.exp(-np.diff(time_s) / correlation)
        m, P = np.zeros(2), prior**2 * np.eye(2)
        mean_p, cov_p, mean_f, cov_f = [], [], [], []
        for k in range(w):
            if k > 0:
                m, P = phi[k - 1] * m, phi[k - 1] ** 2 * P + prior**2 * (1 - phi[k - 1] ** 2) * np.eye(2)
            mean_p.append(m), cov_p.append(P)
            gain = P @ normal[k] / (normal[k] @ P @ normal[k] + noise**2)
            m = m + gain * (lateral[k] - normal[k] @ m)
            P = P - np.outer(gain, normal[k] @ P)
            mean_f.append(m), cov_f.append(P)
        reference_mean, reference_cov = _reference_smooth_bias_backward(
            *(np.array(v) for v in (mean_p, cov_p, mean_f, cov_f)), phi
        )
        _assert_relative(mean_s, reference_mean)
        _assert_relative(cov_s, reference_cov)


def _reference_projection(px, py, lx, ly, neighbours=3):
    from scipy.spatial import cKDTree

    start = np.column_stack([lx[:-1], ly[:-1]])
    direction = np.diff(np.column_stack([lx, ly]), axis=0)
    length2 = np.maximum(np.einsum("ij,ij->i", direction, direction), 1e-18)
    points = np.column_stack([px, py])
    n_segments = start.shape[0]
    if points.shape[0] * n_segments <= 500_000:
        candidates = np.broadcast_to(np.arange(n_segments), (points.shape[0], n_segments))
    else:
        _, nearest = cKDTree(np.column_stack([lx, ly])).query(points, k=min(neighbours, lx.size))
        candidates = np.clip(np.concatenate([nearest - 1, nearest], axis=1), 0, n_segments - 1)
    rel = points[:, None, :] - start[candidates]
    seg_dir = direction[candidates]
    u = np.einsum("ijk,ijk->ij", rel, seg_dir) / length2[candidates]
    foot = start[candidates] + np.clip(u, 0.0, 1.0)[..., None] * seg_dir
    distance2 = np.sum((points[:, None, :] - foot) ** 2, axis=2)
    best = np.argmin(distance2, axis=1)
    rows = np.arange(points.shape[0])
    segment, fraction = candidates[rows, best], u[rows, best]
    at_start, at_end = (segment == 0) & (fraction < 0), (segment == n_segments - 1) & (fraction > 1)
    fraction = np.where(at_start | at_end, fraction, np.clip(fraction, 0.0, 1.0))
    tangent = direction[segment] / np.sqrt(length2[segment])[:, None]
    rel_best = points - start[segment]
    lateral = tangent[:, 0] * rel_best[:, 1] - tangent[:, 1] * rel_best[:, 0]
    inside = ~(at_start | at_end)
    lateral = np.where(inside, np.sign(lateral) * np.sqrt(distance2[rows, best]), lateral)
    return segment, fraction, lateral, inside, tangent


def test_polyline_projection_equals_the_version_it_replaced():
    rng = np.random.default_rng(5)
    s = np.cumsum(rng.uniform(0.3, 0.7, 3000))
    heading = np.cumsum(rng.normal(0, 0.01, s.size))
    lx = np.concatenate([[0.0], np.cumsum(np.cos(heading[1:]) * np.diff(s))])
    ly = np.concatenate([[0.0], np.cumsum(np.sin(heading[1:]) * np.diff(s))])
    for count in (1, 150, 4000):  # exhaustive and k-d tree paths, points beyond both ends included
        pick = rng.integers(0, lx.size, count)
        px, py = lx[pick] + rng.normal(0, 3.0, count), ly[pick] + rng.normal(0, 3.0, count)
        if count > 1:
            px[:2], py[:2] = [-30.0, lx[-1] + 40.0], [0.0, ly[-1]]
        projection = mp.project_onto_polyline(px, py, lx, ly)
        for _ in range(2):  # the second time with the line's k-d tree built before
            again = mp.project_onto_polyline(px, py, lx, ly)
            # exact: the same function on the same inputs, and segment indices are integers chosen by the same distances
            np.testing.assert_array_equal(again.segment, projection.segment)
        segment, fraction, lateral, inside, tangent = _reference_projection(px, py, lx, ly)
        # exact: integers (segment, inside) chosen by the same distance comparisons;
        # a tie within rounding has probability ~0 for random points
        np.testing.assert_array_equal(projection.segment, segment)
        # exact: booleans from the same comparisons
        np.testing.assert_array_equal(projection.inside, inside)
        _assert_relative(projection.fraction, fraction)
        _assert_relative(projection.lateral_m, lateral)
        _assert_relative(projection.tangent, tangent)
    moved = mp.project_onto_polyline(px, py, lx + 1.0, ly)  # another line, not the remembered one
    _assert_relative(moved.lateral_m, _reference_projection(px, py, lx + 1.0, ly)[2])


# ---------------------------------------------------------------------------
# Speed


def test_speed_of_exact_trajectory_on_clothoids_and_arcs_within_one_percent():
    # Exact positions (no noise, no bias, no dropouts), the smoother told so.
    sim = simulate_run(1, noise_m=0.0, bias_m=0.0, dropouts=())
    solution = locate_sim(sim, noise_m=0.05)
    fast = sim.true_speed_m_per_s > 3.0
    relative = np.abs(solution.speed_m_per_s[fast] - sim.true_speed_m_per_s[fast]) / sim.true_speed_m_per_s[fast]
    print(f"\nexact fixes: max relative speed error {100 * relative.max():.3f} % above 3 m/s")
    assert relative.max() < 0.01
    # Distance: the integral of that speed is the arc length, less what is
    # covered below the standstill threshold (0.3 m/s) next to the stops,
    # which is clamped to rest (about 0.09 m per stop edge at 0.8 m/s^3).
    slow = sim.true_speed_m_per_s < mp.STANDSTILL_SPEED_M_PER_S
    dt = np.diff(sim.sample_time_s)
    covered_slowly = float(
        np.sum((0.5 * (sim.true_speed_m_per_s[1:] + sim.true_speed_m_per_s[:-1]) * dt)[slow[1:] & slow[:-1]])
    )
    assert 0.1 < covered_slowly < 0.5
    assert abs(solution.distance_m[-1] - (sim.true_distance_m[-1] - covered_slowly)) < 0.05


def test_circular_motion_speed_and_radius():
    # Uniform circular motion, R = 150 m at 15 m/s (1.5 m/s^2 centripetal): exact.
    t = np.arange(0, 60, 0.2)
    omega = 15.0 / 150.0
    x = 1000 + 150 * np.cos(omega * t)
    y = 2000 + 150 * np.sin(omega * t)
    track = mp.smooth_track(t, x, y, noise_m=0.05)
    sample_t = np.arange(2, 58, 0.01)
    position, velocity = track.at(sample_t)
    speed = np.hypot(*velocity.T)
    assert np.max(np.abs(speed - 15.0)) / 15.0 < 0.001
    assert np.max(np.abs(np.hypot(position[:, 0] - 1000, position[:, 1] - 2000) - 150)) < 0.01


def test_smoothed_speed_beats_eq1_on_noisy_fixes():
    sim = simulate_run(3)
    solution = locate_sim(sim)
    # The paper's route: linear resampling to 100 Hz, then eq. (1).
    resampled = mp.resample_linear(sim.fix_time_s, np.column_stack([sim.fix_x_m, sim.fix_y_m]), sim.sample_time_s)
    eq1 = mp.speed_eq1(resampled[:, 0], resampled[:, 1], 0.01)
    moving = sim.true_speed_m_per_s > 1.0
    error_eq1 = rms(eq1[moving] - sim.true_speed_m_per_s[moving])
    error_smoothed = rms(solution.speed_m_per_s[moving] - sim.true_speed_m_per_s[moving])
    mean_error = float(np.mean(solution.speed_m_per_s[moving] - sim.true_speed_m_per_s[moving]))
    print(f"\nspeed rms error: eq. (1) {error_eq1:.2f} m/s, smoother {error_smoothed:.3f} m/s (mean {mean_error:+.3f})")
    assert error_eq1 > 5.0
    assert error_smoothed < 0.3
    # No systematic speed error (it would scale every wavelength).
    assert abs(mean_error) < 0.01 * np.mean(sim.true_speed_m_per_s[moving])


def test_naive_distance_is_inflated_and_the_smoothed_one_is_not():
    errors = []
    for seed in (11, 12, 13):
        sim = simulate_run(seed)
        true = sim.true_distance_m[-1]
        naive = mp.path_length(sim.fix_x_m, sim.fix_y_m)
        smoothed = locate_sim(sim).distance_m[-1]
        errors.append(((naive - true) / true, (smoothed - true) / true))
    errors = np.array(errors)
    print(
        f"\ndistance over {true:.0f} m: naive {100 * errors[:, 0].mean():+.1f} %, "
        f"smoothed {100 * errors[:, 1].mean():+.2f} %"
    )
    # 1.5 m per axis on 3 m steps: E|d + noise| ~ sqrt(d^2 + 4 sigma^2).
    assert np.all(errors[:, 0] > 0.3)
    assert np.all(np.abs(errors[:, 1]) < 0.003)


def test_standstill_adds_no_distance():
    accrued, accrued_without = [], []
    for seed in range(100, 106):
        sim = simulate_run(seed)
        solution = locate_sim(sim)
        stop = (sim.true_speed_m_per_s < 1e-3) & (sim.sample_time_s > 100)  # the 18.5 s station stop
        first, last = np.flatnonzero(stop)[[0, -1]]
        accrued.append(solution.distance_m[last] - solution.distance_m[first])
        assert np.ptp(solution.milepost_m[first : last + 1]) == pytest.approx(accrued[-1])
        covered = [
            s
            for s in solution.standstills
            if s.start_s < sim.sample_time_s[last] and s.end_s > sim.sample_time_s[first]
        ]
        assert len(covered) == 1 and covered[0].duration_s > 0.9 * (sim.sample_time_s[last] - sim.sample_time_s[first])
        assert np.all(solution.speed_m_per_s[~solution.moving] == 0)
        # Without standstill handling: |v| of a plain smoother integrated.
        plain = mp.smooth_track(sim.fix_time_s, sim.fix_x_m, sim.fix_y_m, noise_m=1.5)
        _, velocity = plain.at(sim.sample_time_s[first : last + 1])
        accrued_without.append(float(np.trapezoid(np.hypot(*velocity.T), sim.sample_time_s[first : last + 1])))
    print(
        f"\n18.5 s stop: distance accrued {max(accrued):.3f} m at most; "
        f"without standstill handling {np.mean(accrued_without):.1f} m"
    )
    assert max(accrued) < 0.3
    assert min(accrued_without) > 2.0


# ---------------------------------------------------------------------------
# Geometry


def test_polyline_projection_on_a_circle_and_tree_equals_brute_force():
    theta = np.linspace(0, np.pi, 2001)
    line_x, line_y = 200 * np.cos(theta), 200 * np.sin(theta)  # counter-clockwise, centre on the left
    rng = np.random.default_rng(3)
    angle = rng.uniform(0.05, np.pi - 0.05, 3000)
    offset = rng.uniform(-5, 5, 3000)  # positive = outside the circle = to the right
    px, py = (200 + offset) * np.cos(angle), (200 + offset) * np.sin(angle)
    projection = mp.project_onto_polyline(px, py, line_x, line_y)  # large: k-d tree path
    chainage = projection.interpolate(mp.polyline_chainage(line_x, line_y))
    step = theta[1] - theta[0]
    # A chord sags R step^2 / 8 inside the arc; a point d off the line at
    # angle phi from a chord's middle lands (R + d) sin(phi) along it, not
    # R phi along the arc: at most |d| step / 2.
    assert np.max(np.abs(projection.lateral_m + offset)) < 200 * step**2 / 8 + 1e-6
    polygon_scale = mp.polyline_chainage(line_x, line_y)[-1] / (200 * np.pi)
    assert np.max(np.abs(chainage - 200 * angle * polygon_scale)) < 5.0 * step / 2 + 1e-6
    assert projection.inside.all()
    small = mp.project_onto_polyline(px[:200], py[:200], line_x, line_y)  # brute-force path
    # exact: integers chosen by the same distance comparisons, brute force or k-d tree
    np.testing.assert_array_equal(small.segment, projection.segment[:200])
    np.testing.assert_allclose(small.lateral_m, projection.lateral_m[:200])


def test_survey_mileposts_from_reference_match_the_alignment():
    sim = simulate_run(5)
    for reference_s in (1100.0, 1400.0):  # inside the stretch, and 150 m beyond it on a straight
        x_ref, y_ref = sim.alignment.point(reference_s)
        # exact: a choice between two literals, not a computed value
        sx, sy, sm = sim.survey(*(SURVEY_STRETCH_M if reference_s == 1100.0 else (1000.0, 1250.0)))
        milepost, notes = mp.survey_mileposts_from_reference(
            sx, sy, float(x_ref), float(y_ref), sim.milepost_of_path(reference_s)
        )
        # Chord vs arc over 0.5 m rows on R = 300 m: negligible. But 5 mm of
        # row noise per axis lengthens each segment (L = 0.3-0.7 m) by about
        # sigma^2 / L: the rows' chainage exceeds the true length by a few
        # cm over 300 m; each row also sits up to 3 sigma = 15 mm off along
        # the track, and the reference's foot (or its extrapolation) a few mm.
        inflation = mp.polyline_chainage(sx, sy)[-1] - (sm[-1] - sm[0])
        assert 0 < inflation < 0.06
        assert np.max(np.abs(milepost - sm)) < inflation + 0.025
        # exact: a choice between two literals, not a computed value
        assert bool(notes) == (reference_s == 1400.0)


# ---------------------------------------------------------------------------
# The headline: milepost on a simulated run


def test_milepost_with_a_short_curved_survey_is_under_one_metre_rms():
    on_stretch, whole, bias_only, along_std = [], [], [], []
    for seed in HEADLINE_SEEDS:
        sim = simulate_run(seed)
        solution = locate_sim(sim, survey=SURVEY_STRETCH_M)
        assert solution.survey_anchor is not None and solution.direction == "increasing"
        error = solution.milepost_m - sim.true_milepost_m
        on = (sim.true_path_s_m >= SURVEY_STRETCH_M[0]) & (sim.true_path_s_m <= SURVEY_STRETCH_M[1])
        on_stretch.append(np.mean(error[on] ** 2))
        whole.append(np.mean(error**2))
        bias_only.append(np.mean(bias_explained_error(sim)[on] ** 2))
        along_std.append(np.mean(solution.survey_anchor.bias_along_std_m))
        # Continuous at the ends of the surveyed stretch, monotonic while moving.
        moving = solution.moving
        assert np.all(np.diff(solution.milepost_m[moving]) > -1e-9)
        assert np.max(np.abs(np.diff(solution.milepost_m))) < 0.25
    rms_on, rms_whole, rms_bias = (float(np.sqrt(np.mean(v))) for v in (on_stretch, whole, bias_only))
    print(
        f"\n(a) survey of {SURVEY_STRETCH_M[1] - SURVEY_STRETCH_M[0]:.0f} m on a curve, {len(on_stretch)} seeds: "
        f"milepost error {rms_on:.2f} m rms on the stretch, {rms_whole:.2f} m over the run; "
        f"the along-track bias alone would give {rms_bias:.2f} m; "
        f"along-track bias posterior std {np.mean(along_std):.2f} m"
    )
    assert rms_on < 1.0
    # The curve made part of the along-track bias observable, but only a
    # little of it (0.86 against 0.90 m): the bias wanders ~0.6 m in the
    # 20 s the tram spends on the stretch, and a 6 s dropout falls in it.
    assert rms_on < rms_bias
    assert np.mean(along_std) < 0.8


def test_along_track_bias_is_not_observable_on_a_straight_survey():
    sim = simulate_run(201)
    curve = locate_sim(sim, survey=SURVEY_STRETCH_M, bias_prior_m=1.0).survey_anchor
    straight = locate_sim(sim, survey=STRAIGHT_STRETCH_M, bias_prior_m=1.0).survey_anchor
    # Posterior std of the along-track bias: the prior (1 m) on a straight,
    # reduced where the line turns.
    assert np.min(straight.bias_along_std_m) > 0.9
    assert np.mean(curve.bias_along_std_m) < 0.8


def test_milepost_without_survey_is_limited_by_the_along_track_bias():
    total, unexplained, explained, no_bias = [], [], [], []
    for seed in HEADLINE_SEEDS:
        sim = simulate_run(seed)
        solution = locate_sim(sim)
        assert solution.survey_anchor is None and solution.reference_anchor.passed
        error = solution.milepost_m - sim.true_milepost_m
        predicted = bias_explained_error(sim)
        total.append(np.mean(error**2))
        unexplained.append(np.mean((error - predicted) ** 2))
        explained.append(np.mean(predicted**2))
        clean = simulate_run(seed, bias_m=0.0)
        no_bias.append(np.mean((locate_sim(clean).milepost_m - clean.true_milepost_m) ** 2))
    rms_total, rms_unexplained, rms_explained, rms_no_bias = (
        float(np.sqrt(np.mean(v))) for v in (total, unexplained, explained, no_bias)
    )
    print(
        f"\n(b) reference point only, {len(total)} seeds: milepost error {rms_total:.2f} m rms; the bias at each "
        f"sample's time explains {rms_explained:.2f} m, "
        f"the rest is {rms_unexplained:.2f} m; without bias {rms_no_bias:.2f} m"
    )
    # The smoother and the anchor add no more than the white-noise floor...
    assert rms_no_bias < 0.5
    assert rms_unexplained < 0.55
    # ...so what remains is the GPS bias, and 1 m of it cannot be anchored away.
    assert rms_total == pytest.approx(np.hypot(rms_explained, rms_unexplained), rel=0.15)


def test_gps_latency_is_corrected():
    uncorrected, corrected, reference = [], [], []
    for seed in range(200, 210):
        late = simulate_run(seed, latency_s=0.1)
        on = (late.true_path_s_m >= SURVEY_STRETCH_M[0]) & (late.true_path_s_m <= SURVEY_STRETCH_M[1])
        uncorrected.append(
            np.mean((locate_sim(late, survey=SURVEY_STRETCH_M).milepost_m - late.true_milepost_m)[on] ** 2)
        )
        corrected.append(
            np.mean(
                (locate_sim(late, survey=SURVEY_STRETCH_M, latency_s=0.1).milepost_m - late.true_milepost_m)[on] ** 2
            )
        )
        timely = simulate_run(seed)
        reference.append(
            np.mean((locate_sim(timely, survey=SURVEY_STRETCH_M).milepost_m - timely.true_milepost_m)[on] ** 2)
        )
    rms_late, rms_fixed, rms_timely = (float(np.sqrt(np.mean(v))) for v in (uncorrected, corrected, reference))
    print(
        f"\n0.1 s latency: milepost error {rms_late:.2f} m uncorrected, "
        f"{rms_fixed:.2f} m corrected (no latency: {rms_timely:.2f} m)"
    )
    assert rms_late > 1.0  # v * 0.1 s = 1.1-1.8 m at 40-66 km/h
    assert rms_fixed < 1.0
    assert abs(rms_fixed - rms_timely) < 0.05


def test_both_directions_of_travel():
    for survey in (None, SURVEY_STRETCH_M):
        errors = []
        for seed in range(230, 236):
            sim = simulate_run(seed, reverse=True)
            solution = locate_sim(sim, survey=survey, omit_survey_milepost=survey is not None)
            assert solution.direction == "decreasing"
            errors.append(np.mean((solution.milepost_m - sim.true_milepost_m) ** 2))
            moving = solution.moving
            assert np.all(np.diff(solution.milepost_m[moving]) < 1e-9)
        assert np.sqrt(np.mean(errors)) < 1.5
    # A survey that contradicts run.yaml's travel wins, and says so.
    sim = simulate_run(230, reverse=True)
    sx, sy, sm = sim.survey(*SURVEY_STRETCH_M)
    solution = mp.locate(
        sim.fix_time_s,
        sim.fix_x_m,
        sim.fix_y_m,
        sim.sample_time_s,
        reference_x_m=sim.reference_x_m,
        reference_y_m=sim.reference_y_m,
        reference_milepost_m=sim.reference_milepost_m,
        travel="increasing",
        travel_given=True,
        survey_x_m=sx,
        survey_y_m=sy,
        survey_milepost_m=sm,
        noise_m=1.5,
    )
    assert solution.direction == "decreasing"
    assert any("WARNING" in note and "survey" in note for note in solution.notes)


def test_reference_not_passed_is_extrapolated_and_reported():
    # The run ends 150 m before the reference, which lies ahead on the final straight.
    errors, errors_passed = [], []
    for seed in range(240, 246):
        sim = simulate_run(seed, reference_path_s_m=2150.0)
        keep_samples = sim.true_path_s_m < 2000.0
        keep_fixes = sim.fix_time_s < sim.sample_time_s[keep_samples][-1]
        solution = mp.locate(
            sim.fix_time_s[keep_fixes],
            sim.fix_x_m[keep_fixes],
            sim.fix_y_m[keep_fixes],
            sim.sample_time_s[keep_samples],
            reference_x_m=sim.reference_x_m,
            reference_y_m=sim.reference_y_m,
            reference_milepost_m=sim.reference_milepost_m,
            travel="increasing",
            noise_m=1.5,
        )
        anchor = solution.reference_anchor
        assert not anchor.passed and 140 < anchor.extrapolated_m < 160
        assert any("does not pass the reference" in note for note in solution.notes)
        errors.append(np.mean((solution.milepost_m - sim.true_milepost_m[keep_samples]) ** 2))
        passed = locate_sim(sim)
        errors_passed.append(np.mean((passed.milepost_m - sim.true_milepost_m)[keep_samples] ** 2))
    print(
        f"\nreference 150 m beyond the end: {np.sqrt(np.mean(errors)):.2f} m rms "
        f"(passed: {np.sqrt(np.mean(errors_passed)):.2f} m)"
    )
    # Extrapolating along the straight costs the direction error of the end fit only.
    assert np.sqrt(np.mean(errors)) < np.sqrt(np.mean(errors_passed)) + 0.5


def test_gaps_are_bridged_and_reported():
    sim = simulate_run(250, bias_m=0.0)
    solution = locate_sim(sim)
    # Fixes strictly inside each dropout are missing: from the fix before to the fix after.
    assert [round(g.duration_s, 1) for g in solution.gaps] == [3.0, 6.0, 1.6]
    in_gap = (sim.sample_time_s > 78.2) & (sim.sample_time_s < 84.0)  # 6 s at 66 km/h: 110 m without fixes
    position_error = np.hypot(solution.x_m - sim.true_x_m, solution.y_m - sim.true_y_m)
    assert position_error[in_gap].max() < 2.0
    assert any("gap(s) bridged" in note for note in solution.notes)


def test_locate_is_fast_enough_for_a_250_s_run():
    rng = np.random.default_rng(0)
    fix_t = np.arange(0, 250, 0.2)  # 1250 fixes
    x = 15.0 * fix_t + rng.normal(0, 1.5, fix_t.size)
    y = 0.002 * (15.0 * fix_t) ** 2 / 10 + rng.normal(0, 1.5, fix_t.size)
    sample_t = np.arange(0, 250, 0.01)  # 25000 samples
    theta = np.linspace(0, 1, 2000)
    survey_x, survey_y = 15.0 * 250 * theta, 0.002 * (15.0 * 250 * theta) ** 2 / 10
    start = time.perf_counter()
    mp.locate(
        fix_t,
        x,
        y,
        sample_t,
        reference_x_m=1500.0,
        reference_y_m=0.002 * 1500.0**2 / 10,
        reference_milepost_m=1000.0,
        survey_x_m=survey_x,
        survey_y_m=survey_y,
        noise_m=1.5,
    )
    elapsed = time.perf_counter() - start
    print(f"\nlocate, 1250 fixes, 25000 samples, survey of 2000 rows: {1000 * elapsed:.0f} ms")
    assert elapsed < 1.0


# ---------------------------------------------------------------------------
# The edge: a Run in, SamplePositions out


def _run_from_sim(sim, survey=None, crs="EPSG:23030"):
    from trackcal.positioning.geodesy import survey_to_wgs84
    from trackcal.io.run import (
        AccelerometerSpec,
        AccelRecording,
        ChannelSpec,
        GpsFixes,
        ReferencePoint,
        Run,
        RunMetadata,
        TrolleySurvey,
    )

    lon, lat, _ = survey_to_wgs84(sim.fix_x_m, sim.fix_y_m, crs)
    channels = (ChannelSpec("az_a1_left", 1, "left"),)
    metadata = RunMetadata(
        name="sim",
        vehicle=table3_vehicle(),
        vehicle_defaulted=(),
        accelerometers=AccelerometerSpec(100.0, "m/s^2", channels),
        survey_crs=crs,
        reference=ReferencePoint(sim.reference_milepost_m, sim.reference_x_m, sim.reference_y_m, sim.travel, True),
    )
    trolley = None
    if survey is not None:
        sx, sy, sm = sim.survey(*survey)
        trolley = TrolleySurvey(sx, sy, np.zeros_like(sx), np.zeros_like(sx), sm)
    return Run(
        metadata=metadata,
        accel=AccelRecording(sim.sample_time_s, {"az_a1_left": np.zeros_like(sim.sample_time_s)}),
        gps=GpsFixes(sim.fix_time_s, lat, lon, np.full(sim.fix_time_s.size, 40.0)),
        trolley=trolley,
    )


def test_locate_samples_binds_a_run_and_logs_the_pipeline():
    from trackcal.positioning.samples import SamplePositions, locate_samples

    sim = simulate_run(260)
    run = _run_from_sim(sim, survey=SURVEY_STRETCH_M)
    positions = locate_samples(run, gps_noise_m=1.5)
    assert isinstance(positions, SamplePositions)
    direct = locate_sim(sim, survey=SURVEY_STRETCH_M)
    # WGS84 round trip through the grid is sub-millimetre: same answer.
    assert np.max(np.abs(positions.milepost_m - direct.milepost_m)) < 0.01
    assert positions.transform_info.grid_used and positions.direction == "increasing"
    log = "\n".join(positions.notes)
    for expected in (
        "ED50 to WGS 84 (41)",
        "hgridshift",
        "stated accuracy 1 m",
        "gap(s) bridged",
        "speed:",
        "standstill:",
        "surveyed centreline",
    ):
        assert expected in log, expected
    assert positions.milepost_m.shape == positions.speed_m_per_s.shape == run.accel.time_s.shape


def test_locate_samples_on_the_handmade_run():
    from trackcal.positioning.samples import locate_samples
    from trackcal.io.run_reader import read_run
    from pathlib import Path

    folder = Path(__file__).resolve().parents[1] / "data" / "runs" / "handmade"
    run = read_run(folder)
    positions = locate_samples(run, gps_noise_m=0.05)
    # The handmade run: 12 m/s on a straight, reference passed at t = 10 s (see tests/data/make_test_runs.py).
    t = positions.time_s
    inner = (t > 1) & (t < 29)
    assert np.max(np.abs(positions.speed_m_per_s[inner] - 12.0)) < 0.12
    assert np.max(np.abs(positions.milepost_m[inner] - (40038.0 + 12.0 * (t[inner] - 10.0)))) < 0.3
    # Fixes 15.2-15.8 s are missing: the gap runs from 15.0 to 16.0 s.
    assert [(g.start_s, g.end_s) for g in positions.gaps] == [(15.0, 16.0)]


def test_locate_samples_rejects_a_gap_too_long_to_bridge():
    from trackcal.errors import InputError
    from trackcal.positioning.samples import locate_samples

    sim = simulate_run(261, dropouts=((50.0, 40.0),))
    run = _run_from_sim(sim)
    with pytest.raises(InputError, match=r"gps.csv, column 't', row \d+: a gap of 40"):
        locate_samples(run)


def test_profile_correlation_recovers_a_known_milepost_shift():
    # A rail profile (band-limited random, D1 wavelengths) on the trolley's
    # mileposts, and the same profile as the chain would give it on GPS
    # mileposts that are 0.83 m off, with noise: the shift comes back.
    rng = np.random.default_rng(11)
    wavelengths = rng.uniform(3.0, 25.0, 40)
    phases = rng.uniform(0, 2 * np.pi, 40)
    amplitudes = rng.uniform(0.2, 1.0, 40)

    def profile(position_m):
        return np.sum(
            amplitudes[:, None] * np.sin(2 * np.pi * position_m[None, :] / wavelengths[:, None] + phases[:, None]),
            axis=0,
        )

    trolley_m = np.arange(40000.0, 40300.0, 0.5) + rng.uniform(-0.1, 0.1, 600)
    true_position = np.arange(39990.0, 40310.0, 0.15)
    gps_milepost = true_position - 0.83  # GPS places the samples 0.83 m short
    measured = profile(true_position) + 0.1 * rng.standard_normal(true_position.size)
    shift, correlation = mp.milepost_shift_by_correlation(gps_milepost, measured, trolley_m, profile(trolley_m))
    assert shift == pytest.approx(0.83, abs=0.02)
    assert correlation > 0.95
    # Both directions: the same signal recorded travelling the other way.
    shift_back, _ = mp.milepost_shift_by_correlation(gps_milepost[::-1], measured[::-1], trolley_m, profile(trolley_m))
    assert shift_back == pytest.approx(shift, abs=1e-9)


def test_profile_alignment_brings_the_surveyed_stretch_below_the_gps_bias():
    # On the simulated runs, a rail profile seen at the GPS mileposts and the
    # trolley's profile of the stretch: one shift per run removes the mean
    # along-track bias over the stretch; its wander within the ~20 s on the
    # stretch and the smoother's floor remain.
    rng = np.random.default_rng(11)
    wavelengths, phases, amplitudes = (
        rng.uniform(3.0, 25.0, 40),
        rng.uniform(0, 2 * np.pi, 40),
        rng.uniform(0.2, 1.0, 40),
    )

    def profile(position_m):
        return np.sum(
            amplitudes[:, None] * np.sin(2 * np.pi * position_m[None, :] / wavelengths[:, None] + phases[:, None]),
            axis=0,
        )

    before, after = [], []
    for seed in range(200, 210):
        sim = simulate_run(seed)
        solution = locate_sim(sim, survey=SURVEY_STRETCH_M)
        on = (sim.true_path_s_m >= SURVEY_STRETCH_M[0]) & (sim.true_path_s_m <= SURVEY_STRETCH_M[1]) & solution.moving
        _, _, trolley_milepost = sim.survey(*SURVEY_STRETCH_M)
        shift, correlation = mp.milepost_shift_by_correlation(
            solution.milepost_m[on], profile(sim.true_milepost_m[on]), trolley_milepost, profile(trolley_milepost)
        )
        assert correlation > 0.8
        error = (solution.milepost_m - sim.true_milepost_m)[on]
        before.append(np.mean(error**2))
        after.append(np.mean((error + shift) ** 2))
    rms_before, rms_after = float(np.sqrt(np.mean(before))), float(np.sqrt(np.mean(after)))
    print(f"\nprofile alignment on the surveyed stretch: {rms_before:.2f} m -> {rms_after:.2f} m rms")
    assert rms_after < 0.6 < rms_before
