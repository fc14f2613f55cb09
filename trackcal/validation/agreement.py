"""Comparison of an inertial profile with the trolley survey: the figures that
say whether the profile can be trusted and where the track must be repaired.

Everything here is a pure function of arrays (no file I/O, no plotting); the
result dataclasses serialise to the documented JSON of ``metrics.json``
(:meth:`ValidationResult.to_json_dict`, fields described in
``docs/metrics.md``).

What is computed, per rail, over a validation window:

- the paper's Student t-test on the means (``scipy.stats.ttest_ind``, equal
  variances) with its assumptions checked: normality (Shapiro-Wilk on a
  decorrelated subsample), equal variances (Levene, median-centred), and
  independence, which track profiles violate: neighbouring samples of a
  profile dominated by 30-50 m wavelengths are nearly equal. The effective
  sample size from the autocorrelation is reported and the t-test repeated
  with it, beside the naive p-value, plus a paired test of the mean
  difference (the bias), which is what the question "are the means equal"
  really asks of two measurements of the same rail;
- agreement figures for the unfiltered profiles and in each EN 13848 band
  (D1 3-25 m, D2 25-70 m, D3 70-150 m, D1+D2; both signals through
  :func:`trackcal.model.bands.bandpass`): Pearson r, RMSE, maximum absolute error,
  standard deviations and their ratio, Bland-Altman bias and 95 % limits of
  agreement, and the lag of maximum cross-correlation;
- track quality: the standard deviation of the D1 longitudinal level per
  200 m segment (EN 13848-6 style), inertial against trolley.

Defect location (:func:`match_defects`) pairs the NRV defects found by each
method by optimal assignment, and :func:`check_overlap` guards against
judging on the stretch that was used to calibrate.

Conventions
-----------
- Differences are always ``inertial - trolley`` [mm].
- Lag: ``lag_m > 0`` means the inertial profile lies *ahead* of the trolley
  profile in the direction of increasing milepost: a feature at milepost s
  in the trolley profile appears at s + lag_m in the inertial profile,
  ``inertial(s) ~ trolley(s - lag_m)``. Shifting the inertial profile by
  ``-lag_m`` (evaluating it at ``s + lag_m``) aligns the two.

References
----------
.. [1] Real et al., Journal of Vibroengineering, section 6 (t-test p =
   0.9992; defects located within 6 m over 1500 m, 0.4 %).
.. [2] EN 13848-1:2019 (wavelength ranges D1, D2, D3); EN 13848-6:2014
   (standard deviation of longitudinal level per 200 m).
.. [3] Bland, J. M., Altman, D. G. (1986), Statistical methods for assessing
   agreement between two methods of clinical measurement, Lancet 327,
   307-310.
.. [4] Bretherton, C. S., Widmann, M., Dymnikov, V. P., Wallace, J. M.,
   Blade, I. (1999), The effective number of spatial degrees of freedom of a
   time-varying field, J. Climate 12, 1990-2009; Zwiers, F. W., von Storch,
   H. (1995), Taking serial correlation into account in tests of the mean,
   J. Climate 8, 336-351 (``n_eff = n / (1 + 2 sum_k (1 - k/n) rho_k)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Protocol, Sequence

import numpy as np

from trackcal.model.bands import EN13848_BANDS, WavelengthBand, bandpass
from trackcal.model.milepost import format_milepost
from trackcal.errors import TrackcalError

__all__ = [
    "JSON_FORMAT",
    "DefectLike",
    "OverlapError",
    "OverlapCheck",
    "check_overlap",
    "BlandAltman",
    "bland_altman",
    "pearson_r",
    "rmse",
    "max_abs_error",
    "LagEstimate",
    "cross_correlation_lag",
    "effective_sample_size",
    "MeanTest",
    "mean_test",
    "AgreementStatistics",
    "agreement",
    "SegmentQuality",
    "track_quality_sd",
    "ProfileComparison",
    "compare_profiles",
    "DefectPair",
    "DefectMatching",
    "match_defects",
    "ValidationResult",
]

JSON_FORMAT = "trackcal-metrics/1"
"""Value of the ``format`` field of :meth:`ValidationResult.to_json_dict`."""

RAW = "raw"
"""Name of the unfiltered entry beside the EN 13848 bands."""


class DefectLike(Protocol):
    """What :func:`match_defects` needs of a defect (e.g. ``trackcal.model.defects.Defect``)."""

    rail: str
    kind: str
    start_m: float
    end_m: float
    peak_milepost_m: float
    value_mm: float


class OverlapError(TrackcalError):
    """The validation window overlaps the calibration stretch."""


# --------------------------------------------------------------------------
# helpers


def _finite_or_none(value: Any) -> Any:
    """JSON has no NaN: non-finite floats become ``None``."""
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    value = float(value)
    return value if math.isfinite(value) else None


def _as_profile(values: Any, name: str) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {array.shape}")
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise ValueError(f"{name} has {bad.size} NaN or infinite values (first at index {bad[0]})")
    return array


def _pair(a: Any, b: Any, names: tuple[str, str] = ("inertial_mm", "trolley_mm")) -> tuple[np.ndarray, np.ndarray]:
    a = _as_profile(a, names[0])
    b = _as_profile(b, names[1])
    if a.shape != b.shape:
        raise ValueError(f"{names[0]} and {names[1]} differ in length: {a.size} and {b.size}")
    if a.size < 2:
        raise ValueError(f"need at least 2 samples, got {a.size}")
    return a, b


# --------------------------------------------------------------------------
# window / calibration stretch


@dataclass(frozen=True)
class OverlapCheck:
    """Outcome of :func:`check_overlap`.

    Attributes
    ----------
    window_m
        Validation window ``(start, end)`` [m of milepost].
    calibration_stretch_m
        Calibration stretch ``(start, end)`` [m], or None if there was none.
    overlap_m
        Length of the common part [m] (0 when they only touch or are apart).
    overlaps
        ``overlap_m > 0``.
    allowed
        True when the user insisted on an overlapping window (``allow=True``).
    """

    window_m: tuple[float, float]
    calibration_stretch_m: tuple[float, float] | None
    overlap_m: float
    overlaps: bool
    allowed: bool

    def message(self) -> str:
        """One sentence for the report."""
        if self.calibration_stretch_m is None:
            return "No calibration stretch given: overlap not checked."
        w0, w1 = self.window_m
        c0, c1 = self.calibration_stretch_m
        if not self.overlaps:
            return f"Validation window {w0:.1f}-{w1:.1f} m does not overlap the calibration stretch {c0:.1f}-{c1:.1f} m."
        return (
            f"WARNING: validation window {w0:.1f}-{w1:.1f} m overlaps the calibration stretch {c0:.1f}-{c1:.1f} m "
            f"by {self.overlap_m:.1f} m (allowed by the user): the figures are flattered by judging on fitted data."
        )

    def to_json_dict(self) -> dict[str, Any]:
        return {
            "window_m": [float(v) for v in self.window_m],
            "calibration_stretch_m": None if self.calibration_stretch_m is None else [float(v) for v in self.calibration_stretch_m],
            "overlap_m": float(self.overlap_m),
            "overlaps": bool(self.overlaps),
            "allowed": bool(self.allowed),
        }


def _interval(value: Sequence[float], name: str) -> tuple[float, float]:
    try:
        start, end = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (start_m, end_m), got {value!r}") from None
    if not (math.isfinite(start) and math.isfinite(end) and start < end):
        raise ValueError(f"{name} must satisfy start < end (finite), got {start}, {end}")
    return start, end


def check_overlap(
    window: Sequence[float], stretch: Sequence[float] | None, allow: bool = False
) -> OverlapCheck:
    """Check that the validation window does not overlap the calibration stretch.

    Parameters
    ----------
    window
        Validation window ``(start_m, end_m)`` [m of milepost].
    stretch
        Calibration stretch ``(start_m, end_m)`` [m], or None (nothing to check).
    allow
        Accept an overlap (the user insists); it is recorded in the result so
        that the report can say so.

    Returns
    -------
    OverlapCheck

    Raises
    ------
    OverlapError
        If the two share more than a point and ``allow`` is False.
    """
    window_m = _interval(window, "window")
    if stretch is None:
        return OverlapCheck(window_m, None, 0.0, False, bool(allow))
    stretch_m = _interval(stretch, "calibration stretch")
    overlap_m = max(0.0, min(window_m[1], stretch_m[1]) - max(window_m[0], stretch_m[0]))
    result = OverlapCheck(window_m, stretch_m, overlap_m, overlap_m > 0, bool(allow))
    if result.overlaps and not allow:
        raise OverlapError(
            f"validation window {window_m[0]:g}-{window_m[1]:g} m overlaps the calibration stretch "
            f"{stretch_m[0]:g}-{stretch_m[1]:g} m by {overlap_m:g} m: judging on fitted data flatters every figure. "
            "Choose a window outside the stretch, or allow the overlap explicitly (it is then stated in the report)."
        )
    return result


# --------------------------------------------------------------------------
# elementary agreement figures


def pearson_r(a: Any, b: Any) -> float:
    """Pearson correlation coefficient; NaN if either series is constant."""
    a, b = _pair(a, b, ("a", "b"))
    da, db = a - a.mean(), b - b.mean()
    denominator = math.sqrt(float(np.dot(da, da)) * float(np.dot(db, db)))
    if denominator == 0.0:
        return float("nan")
    return float(np.dot(da, db) / denominator)


def rmse(a: Any, b: Any) -> float:
    """Root-mean-square of ``a - b`` (same unit as the inputs)."""
    a, b = _pair(a, b, ("a", "b"))
    return float(np.sqrt(np.mean((a - b) ** 2)))


def max_abs_error(a: Any, b: Any) -> float:
    """Largest ``|a - b|`` (same unit as the inputs)."""
    a, b = _pair(a, b, ("a", "b"))
    return float(np.max(np.abs(a - b)))


@dataclass(frozen=True)
class BlandAltman:
    """Bland-Altman agreement of two methods [3]_.

    Attributes
    ----------
    bias
        Mean of ``a - b`` (inertial - trolley) [unit of the inputs].
    sd
        Sample standard deviation (ddof=1) of ``a - b``.
    lower, upper
        95 % limits of agreement ``bias -/+ 1.96 sd``.
    """

    bias: float
    sd: float
    lower: float
    upper: float


def bland_altman(a: Any, b: Any) -> BlandAltman:
    """Bias and 95 % limits of agreement of ``a`` against ``b`` (difference ``a - b``)."""
    a, b = _pair(a, b, ("a", "b"))
    difference = a - b
    bias = float(difference.mean())
    sd = float(difference.std(ddof=1))
    return BlandAltman(bias, sd, bias - 1.96 * sd, bias + 1.96 * sd)


@dataclass(frozen=True)
class LagEstimate:
    """Lag of maximum cross-correlation.

    Attributes
    ----------
    lag_m
        Lag [m], sub-sample by parabolic interpolation; positive = inertial
        ahead (``inertial(s) ~ trolley(s - lag_m)``).
    correlation
        Pearson r of the overlapping parts at the best whole-sample lag.
    at_search_limit
        True if the maximum sits at ``+-max_lag_m``: the true lag may lie beyond.
    """

    lag_m: float
    correlation: float
    at_search_limit: bool


def cross_correlation_lag(inertial: Any, trolley: Any, spacing_m: float, max_lag_m: float = 15.0) -> LagEstimate:
    """Lag of maximum cross-correlation of two profiles on the same grid.

    For each whole-sample lag j in ``[-J, J]`` (``J = max_lag_m / spacing_m``)
    the Pearson r of ``inertial[i + j]`` against ``trolley[i]`` over their
    overlap is computed (normalising each lag by its own overlap avoids the
    pull towards zero lag of the biased estimator); the largest r and its
    two neighbours give the sub-sample peak by a parabola through three
    points.

    Parameters
    ----------
    inertial, trolley
        Profiles on the same uniform grid [mm].
    spacing_m
        Grid spacing [m].
    max_lag_m
        Largest lag searched, each way [m].

    Returns
    -------
    LagEstimate
        ``lag_m > 0``: inertial lies ahead (towards increasing milepost).
    """
    x, y = _pair(inertial, trolley)
    if not spacing_m > 0:
        raise ValueError(f"spacing_m must be positive, got {spacing_m}")
    n = x.size
    max_lag = int(min(round(max_lag_m / spacing_m), n // 2))
    lags = np.arange(-max_lag, max_lag + 1)
    r = np.empty(lags.size)
    for index, j in enumerate(lags):
        if j >= 0:
            a, b = x[j:], y[: n - j]
        else:
            a, b = x[: n + j], y[-j:]
        da, db = a - a.mean(), b - b.mean()
        denominator = math.sqrt(float(np.dot(da, da)) * float(np.dot(db, db)))
        r[index] = float(np.dot(da, db)) / denominator if denominator > 0 else -np.inf
    if not np.any(np.isfinite(r)):
        return LagEstimate(float("nan"), float("nan"), False)
    best = int(np.argmax(r))
    offset = 0.0
    at_limit = best == 0 or best == lags.size - 1
    if not at_limit:
        left, centre, right = r[best - 1], r[best], r[best + 1]
        curvature = left - 2.0 * centre + right
        if curvature < 0:
            offset = 0.5 * (left - right) / curvature
    return LagEstimate(float((lags[best] + offset) * spacing_m), float(r[best]), bool(at_limit))


# --------------------------------------------------------------------------
# the paper's t-test and its assumptions


def effective_sample_size(values: Any) -> float:
    """Effective number of independent samples of an autocorrelated series [4]_.

    ``n_eff = n / (1 + 2 sum_{k=1}^{K} (1 - k/n) rho_k)`` with the biased
    sample autocorrelation ``rho_k`` summed up to the lag before its first
    non-positive value (at most ``n // 2``). For an AR(1) series of
    coefficient phi this tends to Bretherton's ``n (1 - phi) / (1 + phi)``;
    unlike that lag-1 formula it does not collapse when a smooth profile is
    sampled finely. Clipped to ``[2, n]``; a constant series gives ``n``.
    """
    x = _as_profile(values, "values")
    n = x.size
    if n < 3:
        return float(n)
    x = x - x.mean()
    variance = float(np.dot(x, x)) / n
    if variance == 0.0:
        return float(n)
    size = 1 << (2 * n - 1).bit_length()
    spectrum = np.fft.rfft(x, size)
    autocovariance = np.fft.irfft(spectrum.real**2 + spectrum.imag**2, size)[: n // 2 + 1] / n
    rho = autocovariance[1:] / autocovariance[0]
    nonpositive = np.flatnonzero(rho <= 0)
    count = int(nonpositive[0]) if nonpositive.size else rho.size
    k = np.arange(1, count + 1)
    total = float(np.sum((1.0 - k / n) * rho[:count]))
    return float(min(max(n / (1.0 + 2.0 * total), 2.0), n))


def _two_sample_p(mean_a: float, var_a: float, n_a: float, mean_b: float, var_b: float, n_b: float) -> tuple[float, float, float]:
    """Pooled-variance two-sample t-test with (possibly non-integer) sample sizes."""
    from scipy import stats

    dof = n_a + n_b - 2.0
    pooled = ((n_a - 1.0) * var_a + (n_b - 1.0) * var_b) / dof
    scale = math.sqrt(pooled * (1.0 / n_a + 1.0 / n_b))
    if scale == 0.0:
        return float("nan"), float("nan"), dof
    t = (mean_a - mean_b) / scale
    return float(t), float(2.0 * stats.t.sf(abs(t), dof)), dof


@dataclass(frozen=True)
class MeanTest:
    """The paper's t-test on the means, its assumptions, and its honest variants.

    Attributes
    ----------
    mean_inertial_mm, mean_trolley_mm
        Means of the two profiles [mm].
    sample_count
        Samples per profile.
    t_statistic, p_value, degrees_of_freedom
        Student's two-sample t-test with equal variances
        (``scipy.stats.ttest_ind(equal_var=True)``), every sample taken as
        independent: the paper's test.
    effective_sample_size_inertial, effective_sample_size_trolley
        :func:`effective_sample_size` of each profile.
    t_statistic_effective, p_value_effective, degrees_of_freedom_effective
        The same test with the effective sample sizes
        (dof = n_eff,i + n_eff,t - 2).
    mean_difference_mm
        Mean of ``inertial - trolley`` [mm] (the Bland-Altman bias).
    effective_sample_size_difference
        :func:`effective_sample_size` of the difference series.
    p_value_paired_effective
        Two-sided p of the one-sample t-test of ``mean_difference_mm = 0``
        with ``n_eff`` of the difference (dof = n_eff - 1): the test that
        uses the pairing of the two measurements of one rail.
    normality_subsample_stride
        Every how many samples the normality and variance tests keep:
        ``round(n / min(n_eff))``, so that the kept samples are roughly
        independent (and at most 5000, the limit of Shapiro-Wilk's p).
    normality_subsample_count
        Samples kept per profile.
    shapiro_w_inertial, shapiro_p_inertial, shapiro_w_trolley, shapiro_p_trolley
        Shapiro-Wilk W and p of each subsampled profile (NaN if fewer than 3).
    levene_statistic, levene_p
        Levene's test (median-centred, i.e. Brown-Forsythe) of equal
        variances on the subsamples.
    """

    mean_inertial_mm: float
    mean_trolley_mm: float
    sample_count: int
    t_statistic: float
    p_value: float
    degrees_of_freedom: float
    effective_sample_size_inertial: float
    effective_sample_size_trolley: float
    t_statistic_effective: float
    p_value_effective: float
    degrees_of_freedom_effective: float
    mean_difference_mm: float
    effective_sample_size_difference: float
    p_value_paired_effective: float
    normality_subsample_stride: int
    normality_subsample_count: int
    shapiro_w_inertial: float
    shapiro_p_inertial: float
    shapiro_w_trolley: float
    shapiro_p_trolley: float
    levene_statistic: float
    levene_p: float

    def assumption_warnings(self, significance: float = 0.05) -> list[str]:
        """Plain-language notes where an assumption of the paper's test fails."""
        notes = []
        for name, p in (("inertial", self.shapiro_p_inertial), ("trolley", self.shapiro_p_trolley)):
            if math.isfinite(p) and p < significance:
                notes.append(f"Shapiro-Wilk rejects normality of the {name} profile (p = {p:.3g}).")
            if not math.isfinite(p):
                notes.append(f"normality of the {name} profile not tested (too few independent samples).")
        if math.isfinite(self.levene_p) and self.levene_p < significance:
            notes.append(f"Levene rejects equal variances (p = {self.levene_p:.3g}).")
        smallest = min(self.effective_sample_size_inertial, self.effective_sample_size_trolley)
        if smallest < 0.5 * self.sample_count:
            notes.append(
                f"samples are autocorrelated: {self.sample_count} samples count as about {smallest:.0f} independent ones; "
                f"the paper's t-test takes them as independent (p = {self.p_value:.4g}), with n_eff p = {self.p_value_effective:.4g}."
            )
        return notes

    def to_json_dict(self) -> dict[str, Any]:
        return {name: _finite_or_none(getattr(self, name)) for name in self.__dataclass_fields__}


def mean_test(inertial_mm: Any, trolley_mm: Any) -> MeanTest:
    """The paper's t-test on the means with its assumptions checked (see :class:`MeanTest`)."""
    from scipy import stats

    x, y = _pair(inertial_mm, trolley_mm)
    n = x.size
    if np.ptp(x) == 0 and np.ptp(y) == 0:
        # scipy warns on zero variance; the test is meaningless there anyway
        t_naive, p_naive = float("nan"), float("nan")
    else:
        outcome = stats.ttest_ind(x, y, equal_var=True)
        t_naive, p_naive = float(outcome.statistic), float(outcome.pvalue)
    n_x, n_y = effective_sample_size(x), effective_sample_size(y)
    t_eff, p_eff, dof_eff = _two_sample_p(float(x.mean()), float(x.var(ddof=1)), n_x, float(y.mean()), float(y.var(ddof=1)), n_y)

    difference = x - y
    n_d = effective_sample_size(difference)
    sd_d = float(difference.std(ddof=1))
    if sd_d > 0:
        t_paired = float(difference.mean()) / (sd_d / math.sqrt(n_d))
        p_paired = float(2.0 * stats.t.sf(abs(t_paired), n_d - 1.0))
    else:
        p_paired = float("nan")

    stride = max(1, int(round(n / min(n_x, n_y))), int(math.ceil(n / 5000)))
    sub_x, sub_y = x[::stride], y[::stride]
    w_x = p_x = w_y = p_y = levene_stat = levene_p = float("nan")
    if sub_x.size >= 3:
        if np.ptp(sub_x) > 0:
            w_x, p_x = (float(v) for v in stats.shapiro(sub_x))
        if np.ptp(sub_y) > 0:
            w_y, p_y = (float(v) for v in stats.shapiro(sub_y))
        if np.ptp(sub_x) > 0 and np.ptp(sub_y) > 0:
            levene_stat, levene_p = (float(v) for v in stats.levene(sub_x, sub_y, center="median"))
    return MeanTest(
        mean_inertial_mm=float(x.mean()),
        mean_trolley_mm=float(y.mean()),
        sample_count=n,
        t_statistic=t_naive,
        p_value=p_naive,
        degrees_of_freedom=float(2 * n - 2),
        effective_sample_size_inertial=n_x,
        effective_sample_size_trolley=n_y,
        t_statistic_effective=t_eff,
        p_value_effective=p_eff,
        degrees_of_freedom_effective=dof_eff,
        mean_difference_mm=float(difference.mean()),
        effective_sample_size_difference=n_d,
        p_value_paired_effective=p_paired,
        normality_subsample_stride=stride,
        normality_subsample_count=int(sub_x.size),
        shapiro_w_inertial=w_x,
        shapiro_p_inertial=p_x,
        shapiro_w_trolley=w_y,
        shapiro_p_trolley=p_y,
        levene_statistic=levene_stat,
        levene_p=levene_p,
    )


# --------------------------------------------------------------------------
# agreement per band


@dataclass(frozen=True)
class AgreementStatistics:
    """Agreement of the two profiles, unfiltered or in one wavelength band.

    Attributes
    ----------
    band
        ``"raw"`` (unfiltered) or the EN 13848 band name (D1, D2, D3, D1+D2).
    shortest_m, longest_m
        Wavelength range of the band [m]; None for ``"raw"``.
    pearson_r
        Pearson correlation [-].
    rmse_mm
        Root-mean-square of inertial - trolley [mm].
    max_abs_error_mm
        Largest absolute difference [mm].
    sd_inertial_mm, sd_trolley_mm
        Standard deviations (ddof=1) [mm].
    sd_ratio
        ``sd_inertial_mm / sd_trolley_mm`` [-] (1 = right amplitude).
    bias_mm, loa_lower_mm, loa_upper_mm
        Bland-Altman bias and 95 % limits of agreement [mm].
    lag_m, lag_correlation, lag_at_search_limit
        Lag of maximum cross-correlation [m] (positive: inertial ahead),
        the correlation at that lag, and whether it hit the search limit.
    """

    band: str
    shortest_m: float | None
    longest_m: float | None
    pearson_r: float
    rmse_mm: float
    max_abs_error_mm: float
    sd_inertial_mm: float
    sd_trolley_mm: float
    sd_ratio: float
    bias_mm: float
    loa_lower_mm: float
    loa_upper_mm: float
    lag_m: float
    lag_correlation: float
    lag_at_search_limit: bool

    def to_json_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"band": self.band}
        out.update({name: _finite_or_none(getattr(self, name)) for name in self.__dataclass_fields__ if name != "band"})
        return out


def agreement(
    inertial_mm: Any,
    trolley_mm: Any,
    spacing_m: float,
    wavelength_band: WavelengthBand | None = None,
    max_lag_m: float = 15.0,
) -> AgreementStatistics:
    """Agreement figures of two profiles on one grid, optionally in one band.

    Parameters
    ----------
    inertial_mm, trolley_mm
        Profiles on the same uniform grid [mm].
    spacing_m
        Grid spacing [m].
    wavelength_band
        Band to compare in (both signals through :func:`trackcal.model.bands.bandpass`),
        or None for the unfiltered profiles.
    max_lag_m
        Search range of the cross-correlation lag [m].
    """
    x, y = _pair(inertial_mm, trolley_mm)
    if wavelength_band is not None:
        x = bandpass(x, spacing_m, wavelength_band)
        y = bandpass(y, spacing_m, wavelength_band)
    sd_x, sd_y = float(x.std(ddof=1)), float(y.std(ddof=1))
    limits = bland_altman(x, y)
    lag = cross_correlation_lag(x, y, spacing_m, max_lag_m)
    return AgreementStatistics(
        band=RAW if wavelength_band is None else wavelength_band.name,
        shortest_m=None if wavelength_band is None else wavelength_band.shortest_m,
        longest_m=None if wavelength_band is None else wavelength_band.longest_m,
        pearson_r=pearson_r(x, y),
        rmse_mm=rmse(x, y),
        max_abs_error_mm=max_abs_error(x, y),
        sd_inertial_mm=sd_x,
        sd_trolley_mm=sd_y,
        sd_ratio=sd_x / sd_y if sd_y > 0 else float("nan"),
        bias_mm=limits.bias,
        loa_lower_mm=limits.lower,
        loa_upper_mm=limits.upper,
        lag_m=lag.lag_m,
        lag_correlation=lag.correlation,
        lag_at_search_limit=lag.at_search_limit,
    )


# --------------------------------------------------------------------------
# track quality per segment


@dataclass(frozen=True)
class SegmentQuality:
    """Standard deviation of longitudinal level over one segment.

    Attributes
    ----------
    start_m, end_m
        Segment ``[start, end)`` [m of milepost].
    sample_count
        Samples in the segment.
    sd_inertial_mm, sd_trolley_mm
        Standard deviation (ddof=0, about the segment's mean) of the
        band-filtered profile [mm].
    difference_mm
        ``sd_inertial_mm - sd_trolley_mm`` [mm].
    """

    start_m: float
    end_m: float
    sample_count: int
    sd_inertial_mm: float
    sd_trolley_mm: float
    difference_mm: float

    def to_json_dict(self) -> dict[str, Any]:
        return {name: _finite_or_none(getattr(self, name)) for name in self.__dataclass_fields__}


def track_quality_sd(
    milepost_m: Any,
    inertial_mm: Any,
    trolley_mm: Any,
    spacing_m: float,
    segment_length_m: float = 200.0,
    wavelength_band: WavelengthBand | None = EN13848_BANDS["D1"],
    min_segment_fraction: float = 0.5,
) -> list[SegmentQuality]:
    """Standard deviation of longitudinal level per segment (EN 13848-6 style).

    Both profiles are band-filtered over the whole window first (D1 by
    default; None keeps them as given), then cut into segments
    ``[m0 + i L, m0 + (i + 1) L)`` from the first milepost m0; a last,
    shorter segment is kept if it holds at least ``min_segment_fraction`` of
    a full one.

    Parameters
    ----------
    milepost_m
        Uniform milepost grid [m], increasing.
    inertial_mm, trolley_mm
        Profiles on that grid [mm].
    spacing_m
        Grid spacing [m].
    segment_length_m
        Segment length L [m] (EN 13848-6: 200 m).
    wavelength_band
        Band filtered before the SD is taken (None: no filter).
    min_segment_fraction
        Shortest last segment kept, as a fraction of L.
    """
    milepost = _as_profile(milepost_m, "milepost_m")
    x, y = _pair(inertial_mm, trolley_mm)
    if milepost.shape != x.shape:
        raise ValueError(f"milepost_m has {milepost.size} samples, the profiles {x.size}")
    if not segment_length_m > 0:
        raise ValueError(f"segment_length_m must be positive, got {segment_length_m}")
    if wavelength_band is not None:
        x = bandpass(x, spacing_m, wavelength_band)
        y = bandpass(y, spacing_m, wavelength_band)
    origin = milepost[0]
    # half a sample of slack so that a grid point on a boundary is not lost to rounding
    index = np.floor((milepost - origin + 1e-9 * spacing_m) / segment_length_m).astype(int)
    segments = []
    full_count = max(1, int(round(segment_length_m / spacing_m)))
    for segment in range(int(index.max()) + 1):
        inside = index == segment
        count = int(inside.sum())
        if count == 0 or count < min_segment_fraction * full_count:
            continue
        sd_x, sd_y = float(x[inside].std()), float(y[inside].std())
        segments.append(
            SegmentQuality(
                start_m=float(origin + segment * segment_length_m),
                end_m=float(min(origin + (segment + 1) * segment_length_m, milepost[inside][-1] + spacing_m)),
                sample_count=count,
                sd_inertial_mm=sd_x,
                sd_trolley_mm=sd_y,
                difference_mm=sd_x - sd_y,
            )
        )
    return segments


# --------------------------------------------------------------------------
# one rail


@dataclass(frozen=True)
class ProfileComparison:
    """Everything that compares the two profiles of one rail over a window.

    Attributes
    ----------
    rail
        ``"left"`` or ``"right"`` (free text).
    start_m, end_m
        First and last milepost of the grid [m].
    spacing_m
        Grid spacing [m].
    sample_count
        Samples per profile.
    mean_test
        The paper's t-test and its assumption checks (:class:`MeanTest`).
    agreement
        :class:`AgreementStatistics` keyed ``"raw"``, ``"D1"``, ``"D2"``,
        ``"D3"``, ``"D1+D2"``.
    track_quality
        :class:`SegmentQuality` per segment (D1 SD per 200 m by default).
    warnings
        Plain-language notes (failed assumptions, lag at search limit).
    """

    rail: str
    start_m: float
    end_m: float
    spacing_m: float
    sample_count: int
    mean_test: MeanTest
    agreement: dict[str, AgreementStatistics]
    track_quality: list[SegmentQuality]
    warnings: list[str] = field(default_factory=list)

    @property
    def length_m(self) -> float:
        """Window length ``end_m - start_m`` [m]."""
        return self.end_m - self.start_m

    def to_json_dict(self) -> dict[str, Any]:
        return {
            "rail": self.rail,
            "start_m": float(self.start_m),
            "end_m": float(self.end_m),
            "spacing_m": float(self.spacing_m),
            "sample_count": int(self.sample_count),
            "mean_test": self.mean_test.to_json_dict(),
            "agreement": {name: stats.to_json_dict() for name, stats in self.agreement.items()},
            "track_quality": [segment.to_json_dict() for segment in self.track_quality],
            "warnings": list(self.warnings),
        }


def compare_profiles(
    milepost_m: Any,
    inertial_mm: Any,
    trolley_mm: Any,
    *,
    rail: str,
    spacing_m: float,
    bands: Mapping[str, WavelengthBand] = EN13848_BANDS,
    max_lag_m: float = 15.0,
    segment_length_m: float = 200.0,
    quality_band: str | None = "D1",
) -> ProfileComparison:
    """Compare the inertial profile of one rail with the trolley over a window.

    Parameters
    ----------
    milepost_m
        Uniform milepost grid of the window [m], increasing.
    inertial_mm
        Inertial (estimated) profile on that grid [mm], positive up.
    trolley_mm
        Trolley profile interpolated onto the same grid [mm], positive up.
    rail
        Rail name, stored in the result.
    spacing_m
        Grid spacing [m]; the grid must match it (relative 1e-6).
    bands
        Wavelength bands to compare in (default the four EN 13848 bands).
    max_lag_m
        Search range of the cross-correlation lag [m].
    segment_length_m
        Track-quality segment length [m] (EN 13848-6: 200 m).
    quality_band
        Band of the per-segment SD (key of ``bands``; None: unfiltered).

    Returns
    -------
    ProfileComparison
    """
    milepost = _as_profile(milepost_m, "milepost_m")
    x, y = _pair(inertial_mm, trolley_mm)
    if milepost.shape != x.shape:
        raise ValueError(f"milepost_m has {milepost.size} samples, the profiles {x.size}")
    if x.size < 8:
        raise ValueError(f"need at least 8 samples to compare profiles, got {x.size}")
    if not spacing_m > 0:
        raise ValueError(f"spacing_m must be positive, got {spacing_m}")
    steps = np.diff(milepost)
    worst = int(np.argmax(np.abs(steps - spacing_m)))
    if abs(steps[worst] - spacing_m) > 1e-6 * spacing_m:
        raise ValueError(
            f"milepost_m must be a uniform increasing grid of spacing {spacing_m} m; step {worst} "
            f"({milepost[worst]} -> {milepost[worst + 1]}) is {steps[worst]} m"
        )
    if quality_band is not None and quality_band not in bands:
        raise ValueError(f"quality_band {quality_band!r} is not one of the bands {list(bands)}")

    test = mean_test(x, y)
    results = {RAW: agreement(x, y, spacing_m, None, max_lag_m)}
    for name, wavelength_band in bands.items():
        results[name] = agreement(x, y, spacing_m, wavelength_band, max_lag_m)
    quality = track_quality_sd(
        milepost, x, y, spacing_m, segment_length_m, None if quality_band is None else bands[quality_band]
    )
    notes = test.assumption_warnings()
    for name, stats in results.items():
        if stats.lag_at_search_limit:
            notes.append(f"{name}: the cross-correlation peaks at the search limit +-{max_lag_m:g} m; the lag may lie beyond.")
    return ProfileComparison(
        rail=rail,
        start_m=float(milepost[0]),
        end_m=float(milepost[-1]),
        spacing_m=float(spacing_m),
        sample_count=int(x.size),
        mean_test=test,
        agreement=results,
        track_quality=quality,
        warnings=notes,
    )


# --------------------------------------------------------------------------
# defect location


def _defect_json(defect: Any) -> dict[str, Any]:
    out = {
        "rail": str(defect.rail),
        "kind": str(defect.kind),
        "start_m": _finite_or_none(defect.start_m),
        "end_m": _finite_or_none(defect.end_m),
        "peak_milepost_m": _finite_or_none(defect.peak_milepost_m),
        "value_mm": _finite_or_none(defect.value_mm),
    }
    limit = getattr(defect, "limit_mm", None)
    if limit is not None:
        out["limit_mm"] = _finite_or_none(limit)
    return out


@dataclass(frozen=True)
class DefectPair:
    """A defect found by the inertial method matched to one in the trolley survey.

    Attributes
    ----------
    found
        The inertial defect.
    reference
        The trolley defect.
    distance_m
        ``found.peak_milepost_m - reference.peak_milepost_m`` [m] (signed).
    """

    found: Any
    reference: Any
    distance_m: float

    @property
    def rail(self) -> str:
        return str(self.reference.rail)

    @property
    def kind(self) -> str:
        return str(self.reference.kind)

    def to_json_dict(self) -> dict[str, Any]:
        return {
            "rail": self.rail,
            "kind": self.kind,
            "distance_m": _finite_or_none(self.distance_m),
            "found": _defect_json(self.found),
            "reference": _defect_json(self.reference),
        }


@dataclass(frozen=True)
class DefectMatching:
    """Outcome of :func:`match_defects`.

    Attributes
    ----------
    pairs
        Matched pairs, sorted by rail, kind and reference peak.
    missed
        Reference (trolley) defects with no inertial counterpart.
    invented
        Inertial defects with no trolley counterpart.
    found_count, reference_count
        Defects of each method considered.
    max_distance_m
        Largest peak distance that still counts as a match [m].
    window_length_m
        Length of the window the defects come from [m], or None.
    """

    pairs: list[DefectPair]
    missed: list[Any]
    invented: list[Any]
    found_count: int
    reference_count: int
    max_distance_m: float
    window_length_m: float | None = None

    @property
    def largest_distance_m(self) -> float:
        """Largest ``|distance|`` over the pairs [m]; NaN without pairs."""
        if not self.pairs:
            return float("nan")
        return float(max(abs(pair.distance_m) for pair in self.pairs))

    @property
    def largest_share_of_window(self) -> float:
        """``largest_distance_m / window_length_m`` [-] (paper: 6 / 1500 = 0.004)."""
        if self.window_length_m is None or not self.window_length_m > 0:
            return float("nan")
        return self.largest_distance_m / self.window_length_m

    def for_rail(self, rail: str) -> "DefectMatching":
        """The part of this matching that concerns one rail."""
        pairs = [pair for pair in self.pairs if pair.rail == rail]
        missed = [d for d in self.missed if str(d.rail) == rail]
        invented = [d for d in self.invented if str(d.rail) == rail]
        return DefectMatching(
            pairs, missed, invented, len(pairs) + len(invented), len(pairs) + len(missed), self.max_distance_m, self.window_length_m
        )

    def to_json_dict(self) -> dict[str, Any]:
        return {
            "found_count": self.found_count,
            "reference_count": self.reference_count,
            "matched_count": len(self.pairs),
            "missed_count": len(self.missed),
            "invented_count": len(self.invented),
            "max_distance_m": float(self.max_distance_m),
            "window_length_m": _finite_or_none(self.window_length_m),
            "largest_distance_m": _finite_or_none(self.largest_distance_m),
            "largest_share_of_window": _finite_or_none(self.largest_share_of_window),
            "pairs": [pair.to_json_dict() for pair in self.pairs],
            "missed": [_defect_json(d) for d in self.missed],
            "invented": [_defect_json(d) for d in self.invented],
        }


def match_defects(
    found: Iterable[Any],
    reference: Iterable[Any],
    max_distance_m: float = 10.0,
    window_length_m: float | None = None,
) -> DefectMatching:
    """Pair the defects found by the inertial method with the trolley's.

    Within each (rail, kind) group, the assignment that first maximises the
    number of pairs whose peaks lie within ``max_distance_m`` and then
    minimises the sum of their peak distances is found by
    ``scipy.optimize.linear_sum_assignment`` (pairs beyond the limit cost a
    penalty larger than any sum of admissible distances, and are dropped).

    Parameters
    ----------
    found
        Inertial defects: objects with ``rail``, ``kind``, ``start_m``,
        ``end_m``, ``peak_milepost_m`` [m], ``value_mm`` [mm] (e.g.
        ``trackcal.model.defects.Defect``).
    reference
        Trolley defects, same attributes.
    max_distance_m
        Largest peak distance of a match [m].
    window_length_m
        Window length [m], for the largest error as a share of it.

    Returns
    -------
    DefectMatching
    """
    from scipy.optimize import linear_sum_assignment

    if not max_distance_m > 0:
        raise ValueError(f"max_distance_m must be positive, got {max_distance_m}")
    found = list(found)
    reference = list(reference)
    for name, defects in (("found", found), ("reference", reference)):
        for index, defect in enumerate(defects):
            for attribute in ("rail", "kind", "start_m", "end_m", "peak_milepost_m", "value_mm"):
                if not hasattr(defect, attribute):
                    raise TypeError(f"{name}[{index}] has no attribute {attribute!r}: {defect!r}")
    groups = sorted({(str(d.rail), str(d.kind)) for d in found + reference})
    pairs: list[DefectPair] = []
    missed: list[Any] = []
    invented: list[Any] = []
    for rail, kind in groups:
        ours = [d for d in found if (str(d.rail), str(d.kind)) == (rail, kind)]
        theirs = [d for d in reference if (str(d.rail), str(d.kind)) == (rail, kind)]
        if not ours or not theirs:
            invented.extend(ours)
            missed.extend(theirs)
            continue
        distance = np.abs(
            np.array([float(d.peak_milepost_m) for d in ours])[:, None]
            - np.array([float(d.peak_milepost_m) for d in theirs])[None, :]
        )
        admissible = distance <= max_distance_m
        penalty = max_distance_m * (min(len(ours), len(theirs)) + 1) + 1.0
        rows, columns = linear_sum_assignment(np.where(admissible, distance, penalty))
        used_ours, used_theirs = set(), set()
        for row, column in zip(rows, columns):
            if admissible[row, column]:
                pairs.append(
                    DefectPair(ours[row], theirs[column], float(ours[row].peak_milepost_m) - float(theirs[column].peak_milepost_m))
                )
                used_ours.add(row)
                used_theirs.add(column)
        invented.extend(d for i, d in enumerate(ours) if i not in used_ours)
        missed.extend(d for j, d in enumerate(theirs) if j not in used_theirs)
    pairs.sort(key=lambda pair: (pair.rail, pair.kind, float(pair.reference.peak_milepost_m)))
    return DefectMatching(pairs, missed, invented, len(found), len(reference), float(max_distance_m), window_length_m)


# --------------------------------------------------------------------------
# the whole validation


@dataclass
class ValidationResult:
    """All validation figures of a run, per rail, and their JSON form.

    Attributes
    ----------
    rails
        :class:`ProfileComparison` per rail name.
    defects
        :class:`DefectMatching` over both rails, or None if not assessed.
    overlap
        :class:`OverlapCheck` of window against calibration stretch, or None.
    provenance
        Free JSON-serialisable facts: run name, parameter file, seed,
        versions, command line.

    JSON (:meth:`to_json_dict`, written as ``metrics.json``)
    --------------------------------------------------------
    format
        ``"trackcal-metrics/1"``.
    headline
        :meth:`headline`: flat ``{label: value}`` of the figures quoted first.
    window_m
        ``[start, end]`` of the validation window [m].
    overlap
        :meth:`OverlapCheck.to_json_dict`: window_m, calibration_stretch_m,
        overlap_m, overlaps, allowed.
    rails
        Per rail: rail, start_m, end_m, spacing_m, sample_count;
        ``mean_test`` (fields of :class:`MeanTest`); ``agreement`` keyed by
        band (raw, D1, D2, D3, D1+D2; fields of :class:`AgreementStatistics`);
        ``track_quality`` (list of :class:`SegmentQuality`); ``warnings``.
    defects
        found_count, reference_count, matched_count, missed_count,
        invented_count, max_distance_m, window_length_m, largest_distance_m,
        largest_share_of_window, pairs (rail, kind, distance_m, found,
        reference), missed, invented (defects as rail, kind, start_m, end_m,
        peak_milepost_m, value_mm and limit_mm where known); or null.
    warnings
        All warnings, each prefixed by its rail.
    provenance
        As given.

    Non-finite numbers are written as ``null``. Full description:
    ``docs/metrics.md``.
    """

    rails: dict[str, ProfileComparison]
    defects: DefectMatching | None = None
    overlap: OverlapCheck | None = None
    provenance: dict[str, Any] = field(default_factory=dict)

    HEADLINE_BANDS = ("D1", "D2", "D3", "D1+D2")

    @property
    def window_m(self) -> tuple[float, float]:
        """Common extent of the rails' windows [m]."""
        if self.overlap is not None:
            return self.overlap.window_m
        starts = [c.start_m for c in self.rails.values()]
        ends = [c.end_m for c in self.rails.values()]
        return (min(starts), max(ends))

    def warnings(self) -> list[str]:
        """Every warning, each prefixed by its rail; the overlap first if allowed."""
        notes = []
        if self.overlap is not None and self.overlap.overlaps:
            notes.append(self.overlap.message())
        for rail, comparison in self.rails.items():
            notes.extend(f"{rail} rail: {note}" for note in comparison.warnings)
        return notes

    def headline(self) -> dict[str, Any]:
        """The figures to quote first, as a flat ``{label: value}`` (units in labels).

        Per rail: the paper's t-test p, the same with n_eff, and Pearson r
        and RMSE [mm] in D1, D2, D3 and D1+D2; then the defect figures:
        largest location error [m] and as % of the window, defects found by
        the inertial method, in the trolley survey, matched, missed and
        invented; and whether the window overlaps the calibration stretch.
        """
        out: dict[str, Any] = {}
        for rail, comparison in self.rails.items():
            out[f"{rail}: t-test p (paper)"] = comparison.mean_test.p_value
            out[f"{rail}: t-test p (effective n)"] = comparison.mean_test.p_value_effective
            for name in self.HEADLINE_BANDS:
                if name in comparison.agreement:
                    stats = comparison.agreement[name]
                    out[f"{rail}: r {name}"] = stats.pearson_r
                    out[f"{rail}: RMSE {name} [mm]"] = stats.rmse_mm
        if self.defects is not None:
            d = self.defects
            out["largest defect location error [m]"] = d.largest_distance_m
            out["largest defect location error [% of window]"] = 100.0 * d.largest_share_of_window
            out["defects found (inertial)"] = d.found_count
            out["defects in trolley survey"] = d.reference_count
            out["defects matched"] = len(d.pairs)
            out["defects missed"] = len(d.missed)
            out["defects invented"] = len(d.invented)
        if self.overlap is not None and self.overlap.calibration_stretch_m is not None:
            out["window overlaps calibration stretch"] = (
                f"yes, {self.overlap.overlap_m:.1f} m (allowed by the user)" if self.overlap.overlaps else "no"
            )
        return out

    def agreement_rows(self) -> list[dict[str, Any]]:
        """One row per rail and band (for report tables)."""
        rows = []
        for rail, comparison in self.rails.items():
            for stats in comparison.agreement.values():
                rows.append(
                    {
                        "rail": rail,
                        "band": stats.band,
                        "r": stats.pearson_r,
                        "RMSE [mm]": stats.rmse_mm,
                        "max |error| [mm]": stats.max_abs_error_mm,
                        "SD ratio": stats.sd_ratio,
                        "bias [mm]": stats.bias_mm,
                        "LoA [mm]": f"{stats.loa_lower_mm:.2f} / {stats.loa_upper_mm:.2f}",
                        "lag [m]": stats.lag_m,
                    }
                )
        return rows

    def track_quality_rows(self) -> list[dict[str, Any]]:
        """One row per rail and segment (for report tables)."""

        return [
            {
                "rail": rail,
                "segment [km+m]": f"{format_milepost(s.start_m)} - {format_milepost(s.end_m)}",
                "SD inertial [mm]": s.sd_inertial_mm,
                "SD trolley [mm]": s.sd_trolley_mm,
                "difference [mm]": s.difference_mm,
            }
            for rail, comparison in self.rails.items()
            for s in comparison.track_quality
        ]

    def defect_rows(self) -> list[dict[str, Any]]:
        """One row per matched pair, missed and invented defect (for report tables)."""

        if self.defects is None:
            return []
        trolley, inertial = "trolley peak [km+m]", "inertial peak [km+m]"
        rows = [
            {
                "rail": p.rail,
                "kind": p.kind,
                "status": "matched",
                trolley: format_milepost(float(p.reference.peak_milepost_m), 1),
                inertial: format_milepost(float(p.found.peak_milepost_m), 1),
                "distance [m]": p.distance_m,
            }
            for p in self.defects.pairs
        ]
        for status, defects, column in (("missed", self.defects.missed, trolley), ("invented", self.defects.invented, inertial)):
            for d in defects:
                row = {"rail": str(d.rail), "kind": str(d.kind), "status": status, trolley: None, inertial: None, "distance [m]": None}
                row[column] = format_milepost(float(d.peak_milepost_m), 1)
                rows.append(row)
        return rows

    def to_json_dict(self) -> dict[str, Any]:
        """The documented JSON of ``metrics.json`` (see the class docstring)."""
        return {
            "format": JSON_FORMAT,
            "headline": {label: (value if isinstance(value, str) else _finite_or_none(value)) for label, value in self.headline().items()},
            "window_m": [float(v) for v in self.window_m],
            "overlap": None if self.overlap is None else self.overlap.to_json_dict(),
            "rails": {rail: comparison.to_json_dict() for rail, comparison in self.rails.items()},
            "defects": None if self.defects is None else self.defects.to_json_dict(),
            "warnings": self.warnings(),
            "provenance": dict(self.provenance),
        }
