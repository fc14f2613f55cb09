"""Mileposts by projection onto a trolley survey, with the slowly varying GPS bias estimated from the track's shape.

Part of :mod:`trackcal.model.positioning` (the method is described there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trackcal.model.positioning.polyline import polyline_chainage, project_onto_polyline
from trackcal.model.positioning.smoother import backward_covariance_recursion, backward_recursion

__all__ = ["SurveyAnchor", "survey_mileposts_from_reference", "milepost_from_survey", "milepost_shift_by_correlation"]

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

    Parameters
    ----------
    survey_x_m, survey_y_m : numpy.ndarray
        (r,) surveyed centreline rows, projected coordinates [m], in order of growing milepost.
    reference_x_m, reference_y_m : float
        The reference point of run.yaml in the same projection [m].
    reference_milepost_m : float
        Its milepost [m].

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
        notes.append(
            f"reference point lies {beyond:.1f} m beyond the surveyed stretch; "
            f"survey mileposts extrapolated along its end direction"
        )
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
        # The smoother gains do not depend on the smoothed states: all at once. The backward pass
        # is linear in the corrections mean_s - mean_f and cov_s - cov_f (zero at the end): one
        # banded back-substitution each (see trackcal.model.positioning.smoother._rts_backward).
        C = phi[:, None, None] * np.matmul(cov_f[:-1], np.linalg.inv(cov_p[1:]))
        Ct = np.swapaxes(C, 1, 2)
        mean_s[:-1] += backward_recursion(C, (C @ (mean_f[1:] - mean_p[1:])[:, :, None]))[:, :, 0]
        cov_s[:-1] += backward_covariance_recursion(C, C @ (cov_f[1:] - cov_p[1:]) @ Ct)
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

    The bias level (``bias_prior_m=None``): the track's distance from the line is the cross-track bias plus the
    smoother's noise, so the prior rms is sqrt(mean(lateral^2) - track_noise^2), clipped to 0.1-3 m (the GPS error
    taken as large along the track as across it). A prior much larger than the real bias makes the smoother read
    noise as along-track bias (measured without bias: 0.57 m rms on the stretch with a fixed 1 m prior against
    0.41 m with no survey at all). Only ``observed`` samples are compared with the line: inside a GPS gap the
    smoothed track is a bridge whose sag on a curve would read as along-track bias (measured: a 6 s gap in a 300 m
    curved stretch took the along-track bias error from 0.77 to 1.12 m rms).

    Parameters
    ----------
    time_s : numpy.ndarray
        (n,) sample times [s].
    x_m, y_m : numpy.ndarray
        (n,) smoothed track at the samples, projected coordinates [m].
    distance_m : numpy.ndarray
        (n,) along-track distance s [m].
    moving : numpy.ndarray of bool
        (n,) samples where the vehicle moves (only those are compared with the line).
    survey_x_m, survey_y_m : numpy.ndarray
        (r,) surveyed centreline, projected [m], rows in order of growing milepost.
    survey_milepost_m : numpy.ndarray
        (r,) milepost of each row [m].
    max_lateral_m : float
        Samples farther than this from the line are not on the overlap [m].
    bias_prior_m : float, optional
        Prior rms of the GPS bias per axis [m]; None: estimated from the lateral distances, clipped to 0.1-3 m.
    bias_correlation_s : float
        Correlation time of the Gauss-Markov bias [s].
    comparison_interval_s : float
        Time between two comparisons of the track with the line [s].
    track_noise_m : float
        rms of the smoothed track's own error, per comparison [m].
    min_overlap_m : float
        Least distance travelled on the survey for it to be used [m].
    observed : numpy.ndarray of bool, optional
        (n,) samples near a fix; default all.
    sample_step_s : float
        Time between the samples that are projected (a subsample of the run) [s]; 0 projects every sample.

    Returns
    -------
    (milepost_m, SurveyAnchor), or None when the track overlaps the survey by
    less than ``min_overlap_m`` (the caller falls back on the reference point).
    """
    t, x, y, s, sx, sy, sm = (
        np.asarray(a, dtype=float) for a in (time_s, x_m, y_m, distance_m, survey_x_m, survey_y_m, survey_milepost_m)
    )
    moving = np.asarray(moving, dtype=bool)

    sub, projection, overlap, use = _survey_overlap(
        t, x, y, moving, sx, sy, max_lateral_m=max_lateral_m, observed=observed, sample_step_s=sample_step_s
    )
    s_use = s[sub][use]
    if np.count_nonzero(use) < 10 or np.ptp(s_use) < min_overlap_m:
        return None
    points = np.column_stack([x[sub][use], y[sub][use]])
    t_use = t[sub][use]

    bias_time, bias, along_std, bias_prior_m = _survey_bias(
        t_use,
        points,
        projection.lateral_m[use],
        sx,
        sy,
        prior_m=bias_prior_m,
        correlation_s=bias_correlation_s,
        interval_s=comparison_interval_s,
        track_noise_m=track_noise_m,
    )
    milepost, direction, feet = _milepost_of_feet(s, s_use, t_use, points, bias_time, bias, sx, sy, sm)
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


def _milepost_of_feet(
    s: np.ndarray,
    s_use: np.ndarray,
    t_use: np.ndarray,
    points: np.ndarray,
    bias_time: np.ndarray,
    bias: np.ndarray,
    sx: np.ndarray,
    sy: np.ndarray,
    sm: np.ndarray,
):
    """Step 3: the milepost of every sample from the bias-corrected feet, its direction and the feet."""
    bias_of_sample = np.column_stack([np.interp(t_use, bias_time, bias[:, 0]), np.interp(t_use, bias_time, bias[:, 1])])
    shifted = points - bias_of_sample
    feet = project_onto_polyline(shifted[:, 0], shifted[:, 1], sx, sy)
    milepost_feet = feet.interpolate(sm)
    slope = np.polyfit(s_use - s_use[0], milepost_feet, 1)[0]
    direction = 1 if slope >= 0 else -1
    milepost = direction * s + _survey_correction(s, s_use, milepost_feet - direction * s_use)
    return milepost, direction, feet


def _survey_overlap(
    t: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    moving: np.ndarray,
    sx: np.ndarray,
    sy: np.ndarray,
    *,
    max_lateral_m: float,
    observed: np.ndarray | None,
    sample_step_s: float,
):
    """Step 1 of :func:`milepost_from_survey`: the track projected onto the line, and which samples overlap it.

    Returns the indices of the samples compared (every ``sample_step_s``),
    their projection, the overlap per sample (all samples), and which of
    the compared ones are used (moving, observed, on the overlap).
    """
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
    return sub, projection, overlap, use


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
        bias, covariance = _smooth_bias(
            bias_time, normal, lateral_raw, prior_m=prior_m, correlation_s=correlation_s, noise_m=track_noise_m
        )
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
        raise ValueError(
            f"the signals overlap by {hi - lo + 2 * max_shift_m:.1f} m: "
            f"too little to search shifts of +-{max_shift_m:g} m"
        )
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
