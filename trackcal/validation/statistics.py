"""Agreement figures of two equally sampled series: r, RMSE, Bland-Altman, lag, the paper's t-test with an effective n.

Pure functions of arrays. The t-test on the means ([1]_, equal variances)
is repeated with the effective sample size of the autocorrelated profiles
([4]_ of :mod:`trackcal.validation`) beside the naive one, with its
assumptions checked (Shapiro-Wilk on a decorrelated subsample, Levene) and
a paired test of the bias.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "pearson_r",
    "rmse",
    "max_abs_error",
    "BlandAltman",
    "bland_altman",
    "LagEstimate",
    "cross_correlation_lag",
    "effective_sample_size",
    "MeanTest",
    "mean_test",
]


def finite_or_none(value: Any) -> Any:
    """JSON has no NaN: non-finite floats become ``None``.

    Parameters
    ----------
    value : object
        ``None``, a bool, an integer or anything ``float`` takes (numpy scalars too).

    Returns
    -------
    bool, int, float or None
        Bools and integers as Python's, floats as ``float``, NaN and infinities as ``None``.
    """
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    value = float(value)
    return value if math.isfinite(value) else None


def as_profile(values: Any, name: str) -> np.ndarray:
    """``values`` as a 1-D float array, or ``ValueError`` naming the input and the first non-finite index.

    Parameters
    ----------
    values : array_like
        A profile, any unit (mm here).
    name : str
        The input's name, for the message.

    Returns
    -------
    numpy.ndarray
        1-D float array, all finite, same unit.
    """
    array = np.asarray(values, dtype=float)
    if array.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {array.shape}")
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise ValueError(f"{name} has {bad.size} NaN or infinite values (first at index {bad[0]})")
    return array


def finite_pair(
    a: Any, b: Any, names: tuple[str, str] = ("inertial_mm", "trolley_mm")
) -> tuple[np.ndarray, np.ndarray]:
    """Two profiles checked by :func:`as_profile`, of equal length and at least 2 samples.

    Parameters
    ----------
    a, b : array_like
        The two series, same unit.
    names : tuple of str
        Their names, for the messages.

    Returns
    -------
    a, b : numpy.ndarray
        1-D float arrays of equal length.
    """
    a = as_profile(a, names[0])
    b = as_profile(b, names[1])
    if a.shape != b.shape:
        raise ValueError(f"{names[0]} and {names[1]} differ in length: {a.size} and {b.size}")
    if a.size < 2:
        raise ValueError(f"need at least 2 samples, got {a.size}")
    return a, b


def pearson_r(a: Any, b: Any) -> float:
    """Pearson correlation coefficient; NaN if either series is constant.

    Parameters
    ----------
    a, b : array_like
        Two equally sampled series of equal length (at least 2), same unit, finite.

    Returns
    -------
    float
        r in [-1, 1] [-].
    """
    a, b = finite_pair(a, b, ("a", "b"))
    da, db = a - a.mean(), b - b.mean()
    denominator = math.sqrt(float(np.dot(da, da)) * float(np.dot(db, db)))
    if denominator == 0.0:
        return float("nan")
    return float(np.dot(da, db) / denominator)


def rmse(a: Any, b: Any) -> float:
    """Root-mean-square of ``a - b`` (same unit as the inputs).

    Parameters
    ----------
    a, b : array_like
        Two equally sampled series of equal length (at least 2), same unit, finite.

    Returns
    -------
    float
        The RMS difference, unit of the inputs.
    """
    a, b = finite_pair(a, b, ("a", "b"))
    return float(np.sqrt(np.mean((a - b) ** 2)))


def max_abs_error(a: Any, b: Any) -> float:
    """Largest ``|a - b|`` (same unit as the inputs).

    Parameters
    ----------
    a, b : array_like
        Two equally sampled series of equal length (at least 2), same unit, finite.

    Returns
    -------
    float
        The largest absolute difference, unit of the inputs.
    """
    a, b = finite_pair(a, b, ("a", "b"))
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
    """Bias and 95 % limits of agreement of ``a`` against ``b`` (difference ``a - b``).

    Parameters
    ----------
    a, b : array_like
        Two equally sampled series of equal length (at least 2), same unit, finite.

    Returns
    -------
    BlandAltman
        Bias, standard deviation and limits of agreement, unit of the inputs.
    """
    a, b = finite_pair(a, b, ("a", "b"))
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
    x, y = finite_pair(inertial, trolley)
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


def effective_sample_size(values: Any) -> float:
    """Effective number of independent samples of an autocorrelated series [4]_.

    ``n_eff = n / (1 + 2 sum_{k=1}^{K} (1 - k/n) rho_k)`` with the biased
    sample autocorrelation ``rho_k`` summed up to the lag before its first
    non-positive value (at most ``n // 2``). For an AR(1) series of
    coefficient phi this tends to Bretherton's ``n (1 - phi) / (1 + phi)``;
    unlike that lag-1 formula it does not collapse when a smooth profile is
    sampled finely. Clipped to ``[2, n]``; a constant series gives ``n``.

    Parameters
    ----------
    values : array_like
        An equally sampled series, 1-D and finite, any unit.

    Returns
    -------
    float
        n_eff (not rounded); ``n`` itself for fewer than 3 samples.
    """
    x = as_profile(values, "values")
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


def _two_sample_p(
    mean_a: float, var_a: float, n_a: float, mean_b: float, var_b: float, n_b: float
) -> tuple[float, float, float]:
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
        """Plain-language notes where an assumption of the paper's test fails.

        Parameters
        ----------
        significance : float
            Level below which a Shapiro-Wilk or Levene p rejects its hypothesis.

        Returns
        -------
        list of str
            One sentence per failed (or untested) assumption; empty when all hold.
        """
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
                f"samples are autocorrelated: {self.sample_count} "
                f"samples count as about {smallest:.0f} independent ones; "
                f"the paper's t-test takes them as independent "
                f"(p = {self.p_value:.4g}), with n_eff p = {self.p_value_effective:.4g}."
            )
        return notes

    def to_json_dict(self) -> dict[str, Any]:
        """Every field by name for JSON, non-finite values as ``None``.

        Returns
        -------
        dict of str to object
            Field name -> value (:func:`finite_or_none`).
        """
        return {name: finite_or_none(getattr(self, name)) for name in self.__dataclass_fields__}


def mean_test(inertial_mm: Any, trolley_mm: Any) -> MeanTest:
    """The paper's t-test on the means with its assumptions checked (see :class:`MeanTest`).

    Parameters
    ----------
    inertial_mm : array_like
        The inertial profile [mm], finite.
    trolley_mm : array_like
        The trolley profile on the same samples [mm], finite, same length.

    Returns
    -------
    MeanTest
        The naive, effective-n and paired tests, the effective sample sizes and the normality and variance tests.
    """
    from scipy import stats

    x, y = finite_pair(inertial_mm, trolley_mm)
    n = x.size
    if np.ptp(x) == 0 and np.ptp(y) == 0:
        # scipy warns on zero variance; the test is meaningless there anyway
        t_naive, p_naive = float("nan"), float("nan")
    else:
        outcome = stats.ttest_ind(x, y, equal_var=True)
        t_naive, p_naive = float(outcome.statistic), float(outcome.pvalue)
    n_x, n_y = effective_sample_size(x), effective_sample_size(y)
    t_eff, p_eff, dof_eff = _two_sample_p(
        float(x.mean()), float(x.var(ddof=1)), n_x, float(y.mean()), float(y.var(ddof=1)), n_y
    )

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
