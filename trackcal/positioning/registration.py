"""Registration of a run to a line map by the run's own profile (pure arrays, no I/O).

GPS places a run to about a metre (its along-track bias at the instant of
each sample, plus the delay of the fixes times the speed); the vertical
profile places it to centimetres where the run and the map share their
shape. :func:`register_profile` combines the two:

1. Both profiles are band-passed, by default to EN 13848 D1 (3-25 m): long
   waves carry baseline differences between runs and the chain's phase
   errors, which move D2 content by metres with opposite signs for the two
   directions of travel (measured in ``benchmarks/bench_positions.py``,
   seed 901: registered in 3-70 m, runs going down landed 2.4-4 m off; in
   3-25 m within 0.1 m), short ones noise.
2. A global lag over the whole overlap, searched over +-``max_shift_m``;
   the peak maximises the profile log-likelihood plus the GPS prior
   (``-n_eff/2 log(1 - r^2) - lag^2 / (2 gps_sd_m^2)``): the GPS keeps the
   run from locking onto a wrong peak, the profile gives the precision.
3. Windowed lags, in two passes: windows of ``window_m`` every ``step_m``
   (cut to the overlap at the ends), searched over +-``local_search_m``
   around the global lag, then over +-``refine_search_m`` around the first
   pass's smooth correction; sub-sample peak by a parabola, each with its
   standard error from the curvature of the log-likelihood
   (``sd^2 = (1 - r^2) / (n_eff r |r''|)``).
4. A smooth correction: a random walk along the run (variance
   ``wander_m2_per_m`` per metre, the GPS bias wandering) observed by the
   accepted window lags, solved as one least-squares problem; its
   posterior standard deviation is the confidence of the correction.
5. The run is accepted only if the overlap is long enough and the
   band-passed correlation after alignment is high for its length
   (above ``min_correlation`` and above ``significance / sqrt(n_eff)``);
   otherwise :class:`RegistrationRejected` says why, and nothing is forced.

Sign: the correction ``c(s)`` is added to the run's milepost ``s``; the
run's sample at GPS milepost ``s`` sits at map milepost ``s + c(s)``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from trackcal.errors import TrackcalError
from trackcal.model.bands import WavelengthBand, bandpass
from trackcal.model.masks import true_runs

__all__ = [
    "RegistrationOptions",
    "RegistrationResult",
    "RegistrationRejected",
    "register_profile",
    "bandpass_finite",
    "correlation_length_m",
    "warp",
]

# D1: its waves place a run to centimetres, and the chain's phase errors, which move D2 content by metres in opposite
# directions for the two directions of travel where the sensor's high-pass is not fully undone, hardly touch it
REGISTRATION_BAND = WavelengthBand("D1", 3.0, 25.0)


class RegistrationRejected(TrackcalError):
    """A run that does not match the map (another line, wrong direction, too little overlap, too low a correlation)."""

    def __init__(
        self,
        message: str,
        *,
        reason: str,
        correlation: float = float("nan"),
        overlap_m: float = 0.0,
        run_id: str | None = None,
    ):
        super().__init__(message)
        self.reason = reason
        self.correlation = correlation
        self.overlap_m = overlap_m
        self.run_id = run_id  # the run already in the map, for reason "duplicate"


@dataclass(frozen=True)
class RegistrationOptions:
    """Options of :func:`register_profile` (lengths in metres).

    Parameters
    ----------
    band
        Wavelength band compared (default D1, 3-25 m).
    max_shift_m
        Largest global lag searched [m] (several times the GPS error).
    gps_sd_m
        Standard deviation of the run's GPS position error [m]: the prior.
    window_m, step_m
        Length and spacing of the windows of the local lags [m].
    local_search_m
        Lags searched around the global lag in each window, first pass [m].
    refine_search_m
        Lags searched around the first pass's smooth correction, second pass [m].
    wander_m2_per_m
        Variance rate of the random walk of the correction along the run
        [m^2 per m] (a GPS bias of 1 m rms over 60 s at 15 m/s wanders by
        about 2e-3 m^2/m).
    min_overlap_m
        Shortest overlap accepted [m]; below it the run is rejected.
    min_correlation
        Lowest band-passed correlation accepted after alignment.
    significance
        The correlation must also exceed ``significance / sqrt(n_eff)``,
        ``n_eff`` the number of independent samples in the overlap.
    min_window_correlation
        Windows whose peak correlation is below this are not used.
    """

    band: WavelengthBand = REGISTRATION_BAND
    max_shift_m: float = 8.0
    gps_sd_m: float = 2.0
    window_m: float = 120.0
    step_m: float = 30.0
    local_search_m: float = 4.0
    refine_search_m: float = 1.0
    wander_m2_per_m: float = 2e-3
    min_overlap_m: float = 200.0
    min_correlation: float = 0.5
    significance: float = 4.0
    min_window_correlation: float = 0.4


@dataclass
class RegistrationResult:
    """What :func:`register_profile` found.

    Attributes
    ----------
    milepost_m
        The run's grid (as given) [m].
    correction_m
        Position correction on that grid [m] (add to the milepost); NaN
        where the run has no profile.
    correction_sd_m
        Its posterior standard deviation [m].
    global_lag_m
        Single lag over the whole overlap [m].
    window_centre_m, window_lag_m, window_sd_m, window_correlation
        The windows (on the run's GPS mileposts): lag [m], its standard
        error [m], peak correlation; ``window_used`` says which entered.
    correlation_before, correlation
        Band-passed correlation with the map on GPS positions and after the
        correction.
    overlap_m
        Length of the overlap [m].
    effective_samples
        Independent samples in the overlap (overlap / correlation length).
    elapsed_s
        Wall time [s].
    """

    milepost_m: np.ndarray
    correction_m: np.ndarray
    correction_sd_m: np.ndarray
    global_lag_m: float
    window_centre_m: np.ndarray
    window_lag_m: np.ndarray
    window_sd_m: np.ndarray
    window_correlation: np.ndarray
    window_used: np.ndarray
    correlation_before: float
    correlation: float
    overlap_m: float
    effective_samples: float
    elapsed_s: float
    notes: list[str] = field(default_factory=list)

    @property
    def correction_rms_m(self) -> float:
        """RMS of the correction along the run [m]."""
        finite = np.isfinite(self.correction_m)
        return float(np.sqrt(np.mean(self.correction_m[finite] ** 2))) if finite.any() else float("nan")


def bandpass_finite(values: np.ndarray, spacing_m: float, band: WavelengthBand = REGISTRATION_BAND) -> np.ndarray:
    """Band-pass each contiguous finite stretch of ``values``;
    stretches shorter than the band's longest wavelength become NaN."""
    values = np.asarray(values, dtype=float)
    out = np.full(values.shape, np.nan)
    shortest = int(np.ceil(band.longest_m / spacing_m))
    for start, stop in true_runs(np.isfinite(values)):
        if stop - start >= shortest:
            out[start:stop] = bandpass(values[start:stop], spacing_m, band)
    return out


def correlation_length_m(values: np.ndarray, spacing_m: float) -> float:
    """Integral of the squared autocorrelation [m]: overlap / this = independent samples of a correlation."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size < 8:
        return float("nan")
    v = v - v.mean()
    n = v.size
    spectrum = np.fft.rfft(v, 2 * n)
    autocorrelation = np.fft.irfft(np.abs(spectrum) ** 2)[:n]
    rho = autocorrelation / autocorrelation[0]
    cut = min(n, int(200.0 / spacing_m))
    return float(spacing_m * (1.0 + 2.0 * np.sum(rho[1:cut] ** 2)))


def warp(milepost_m: np.ndarray, values: np.ndarray, correction_m: np.ndarray, grid_m: np.ndarray) -> np.ndarray:
    """Values of a run placed at ``milepost + correction``, sampled on ``grid_m`` (NaN outside)."""
    position = np.asarray(milepost_m, float) + np.asarray(correction_m, float)
    v = np.asarray(values, float)
    keep = np.isfinite(position) & np.isfinite(v)
    if keep.sum() < 2:
        return np.full(np.shape(grid_m), np.nan)
    position, v = position[keep], v[keep]
    order = np.argsort(position, kind="stable")
    position, v = position[order], v[order]
    out = np.interp(grid_m, position, v, left=np.nan, right=np.nan)
    # holes in the run stay holes: a grid point whose neighbours are far apart gets NaN
    index = np.clip(np.searchsorted(position, grid_m), 1, position.size - 1)
    gap = position[index] - position[index - 1]
    spacing = np.median(np.diff(position)) if position.size > 2 else 1.0
    out[gap > 4 * spacing] = np.nan
    return out


#: Lags x samples correlated per block in :func:`_correlations` (bounds its temporary arrays to a few MB).
_CORRELATION_BLOCK = 1 << 19
#: Samples above which :func:`_correlations` goes lag by lag.
_LONG_WINDOW = 4096


def _correlations(run: list[np.ndarray], ref: list[np.ndarray], lo: int, hi: int, lags: np.ndarray) -> np.ndarray:
    """Normalised correlation, both rails pooled, of run[i - lag] with ref[i] for i in [lo, hi) (NaN ignored).

    :func:`_pooled_correlation` at every lag, all lags at once: the run's
    windows for the lags are the rows of a sliding-window view, and the
    masked means and sums of products are row reductions (the same
    two-pass arithmetic). The windowed lags of :func:`register_profile`
    (hundreds of short windows, tens of lags each) were a Python loop over
    lags, most of the cost of registering a pass to a line map, which
    :func:`trackcal.linemap.store.add_run` does while the map is locked.
    """
    lags = np.asarray(lags, dtype=np.int64)
    width = hi - lo
    scores = np.full(lags.size, np.nan)
    if lags.size == 0 or width < 16:
        return scores  # fewer than 16 common samples at every lag: NaN, as in _pooled_correlation
    if width > _LONG_WINDOW:
        # a long stretch (the global lag over the whole overlap): per lag, where each call is long enough
        # for numpy and the lags-by-samples arrays would only add memory traffic (measured 2.5x slower)
        for k, lag in enumerate(lags):
            scores[k] = _pooled_correlation([(a[lo - lag : hi - lag], b[lo:hi]) for a, b in zip(run, ref)])
        return scores
    starts = lo - lags
    if np.any(starts < 0) or any(np.any(starts + width > a.size) for a in run):
        raise ValueError(f"lags {lags.min()}..{lags.max()} reach outside the run for samples {lo}-{hi}")
    rows = max(1, _CORRELATION_BLOCK // width)
    for first in range(0, lags.size, rows):
        block = slice(first, first + rows)
        numerator = np.zeros(starts[block].size)
        energy_run = np.zeros_like(numerator)
        energy_ref = np.zeros_like(numerator)
        for a, b in zip(run, ref):
            windows = np.lib.stride_tricks.sliding_window_view(a, width)[starts[block]]
            reference = b[lo:hi]
            keep = np.isfinite(windows) & np.isfinite(reference)
            count = np.count_nonzero(keep, axis=1)
            enough = count >= 16  # a rail with fewer common samples is left out at that lag
            safe = np.maximum(count, 1)
            run_centred = np.where(keep, windows - (np.where(keep, windows, 0.0).sum(axis=1) / safe)[:, None], 0.0)
            ref_centred = np.where(keep, reference - (np.where(keep, reference, 0.0).sum(axis=1) / safe)[:, None], 0.0)
            numerator += np.where(enough, np.einsum("ij,ij->i", run_centred, ref_centred), 0.0)
            energy_run += np.where(enough, np.einsum("ij,ij->i", run_centred, run_centred), 0.0)
            energy_ref += np.where(enough, np.einsum("ij,ij->i", ref_centred, ref_centred), 0.0)
        positive = (energy_run > 0) & (energy_ref > 0)
        with np.errstate(invalid="ignore", divide="ignore"):
            scores[block] = np.where(positive, numerator / np.sqrt(energy_run * energy_ref), np.nan)
    return scores


def _pooled_correlation(pairs: list[tuple[np.ndarray, np.ndarray]]) -> float:
    """Normalised correlation of several (run, map) pairs pooled (the rails), NaN ignored.

    A pair with fewer than 16 finite common samples is left out; NaN where
    nothing is left or a side has no energy.
    """
    numerator = energy_a = energy_b = 0.0
    for a, b in pairs:
        keep = np.isfinite(a) & np.isfinite(b)
        if keep.sum() < 16:
            continue
        a = a[keep] - a[keep].mean()
        b = b[keep] - b[keep].mean()
        numerator += float(a @ b)
        energy_a += float(a @ a)
        energy_b += float(b @ b)
    return numerator / np.sqrt(energy_a * energy_b) if energy_a > 0 and energy_b > 0 else float("nan")


def _peak(
    scores: np.ndarray, lags_m: np.ndarray, n_eff: float, prior_centre_m: float, prior_sd_m: float
) -> tuple[float, float, float]:
    """Lag of the posterior peak (sub-sample), its standard error and the correlation there."""
    r = np.clip(np.nan_to_num(scores, nan=-1.0), -0.999999, 0.999999)
    log_likelihood = -0.5 * n_eff * np.log1p(-(np.maximum(r, 0.0) ** 2))
    posterior = log_likelihood - 0.5 * ((lags_m - prior_centre_m) / prior_sd_m) ** 2
    best = int(np.argmax(posterior))
    spacing = float(lags_m[1] - lags_m[0]) if lags_m.size > 1 else 1.0
    if best == 0 or best == lags_m.size - 1:
        return float(lags_m[best]), float("inf"), float(r[best])
    left, centre, right = r[best - 1 : best + 2]
    curvature = (left - 2 * centre + right) / spacing**2
    fraction = 0.0
    if curvature < 0:
        fraction = float(np.clip(0.5 * (left - right) / (left - 2 * centre + right), -0.5, 0.5))
    peak_r = (
        float(centre - 0.125 * (left - right) ** 2 / (left - 2 * centre + right)) if curvature < 0 else float(centre)
    )
    peak_r = float(np.clip(peak_r, -0.999999, 0.999999))
    if curvature >= 0 or peak_r <= 0:
        return float(lags_m[best] + fraction * spacing), float("inf"), peak_r
    sd = float(np.sqrt((1.0 - peak_r**2) / (n_eff * peak_r * abs(curvature))))
    return float(lags_m[best] + fraction * spacing), sd, peak_r


def _smooth_correction(
    centres: np.ndarray,
    lags: np.ndarray,
    sds: np.ndarray,
    knots: np.ndarray,
    prior_m: float,
    prior_sd_m: float,
    wander: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Random-walk correction on ``knots`` observed by window lags: posterior mean and sd at the knots."""
    n = knots.size
    precision = np.zeros((n, n))
    rhs = np.zeros(n)
    # the GPS prior on the level of the correction, spread over the run
    precision[np.diag_indices(n)] += 1.0 / (prior_sd_m**2 * n)
    rhs += prior_m / (prior_sd_m**2 * n)
    for i in range(n - 1):
        weight = 1.0 / (wander * max(knots[i + 1] - knots[i], 1e-6))
        precision[i, i] += weight
        precision[i + 1, i + 1] += weight
        precision[i, i + 1] -= weight
        precision[i + 1, i] -= weight
    for centre, lag, sd in zip(centres, lags, sds):
        j = int(np.clip(np.searchsorted(knots, centre) - 1, 0, max(n - 2, 0)))
        if n == 1:
            row = np.array([1.0])
            cols = [0]
        else:
            t = float(np.clip((centre - knots[j]) / (knots[j + 1] - knots[j]), 0.0, 1.0))
            row = np.array([1.0 - t, t])
            cols = [j, j + 1]
        w = 1.0 / sd**2
        for a, ca in zip(row, cols):
            rhs[ca] += w * a * lag
            for b, cb in zip(row, cols):
                precision[ca, cb] += w * a * b
    covariance = np.linalg.inv(precision)
    mean = covariance @ rhs
    return mean, np.sqrt(np.clip(np.diag(covariance), 0.0, None))


def register_profile(
    milepost_m: np.ndarray,
    run_z_mm: dict[str, np.ndarray],
    map_milepost_m: np.ndarray,
    map_z_mm: dict[str, np.ndarray],
    options: RegistrationOptions | None = None,
) -> RegistrationResult:
    """Align a run's profile to the map's; see the module notes for the method.

    Parameters
    ----------
    milepost_m
        The run's uniform grid on its GPS mileposts [m], increasing.
    run_z_mm
        ``rail -> z`` on that grid [mm] (NaN where the run has no profile).
    map_milepost_m
        The map's uniform grid [m], increasing, same spacing or not.
    map_z_mm
        ``rail -> z`` of the map (fused) on its grid [mm], NaN where empty.
    options
        :class:`RegistrationOptions`.

    Returns
    -------
    RegistrationResult

    Raises
    ------
    RegistrationRejected
        Too little overlap, or too low a correlation for its length.
    """
    started = time.perf_counter()
    options = options or RegistrationOptions()
    overlap = _overlap(milepost_m, run_z_mm, map_milepost_m, map_z_mm, options)
    spacing, lo, hi, n_eff = overlap.spacing_m, overlap.lo, overlap.hi, overlap.effective_samples

    # 1. global lag under the GPS prior. A run sample at GPS milepost s sits at s + c: ref[i] ~ run[i - c].
    max_lag = int(np.ceil(options.max_shift_m / spacing))
    lags = np.arange(-max_lag, max_lag + 1)
    scores = _correlations(overlap.run_padded, overlap.ref_band, lo, hi, lags)
    correlation_before = float(scores[max_lag]) if np.isfinite(scores[max_lag]) else float("nan")
    global_lag, _, global_r = _peak(scores, lags * spacing, n_eff, 0.0, options.gps_sd_m)

    # 2. windowed lags, twice: around the global lag (wide), then around the first smooth correction (narrow)
    windows = _window_lags(overlap, global_lag, options)
    used = windows.used

    # 3. the smooth correction on the run's grid
    s = overlap.milepost_m
    finite_run = np.zeros(s.size, bool)
    for r in overlap.run_band:
        finite_run |= np.isfinite(r)
    correction = np.interp(s, windows.knots_m, windows.mean_m)
    correction_sd = np.interp(s, windows.knots_m, windows.sd_m)

    # 4. quality after the correction
    correlation = _pooled_correlation(
        [
            (warp(s, r, correction, overlap.extended_m[lo:hi]), overlap.ref_band[overlap.rails.index(rail)][lo:hi])
            for r, rail in zip(overlap.run_band, overlap.rails)
        ]
    )
    notes = [
        f"registration: overlap {overlap.overlap_m:.0f} m "
        f"({n_eff:.0f} independent samples), global lag {global_lag:+.2f} m, "
        f"{int(used.sum())} of {used.size} windows used, "
        f"correlation {correlation_before:.3f} on GPS positions, {correlation:.3f} after"
    ]
    _check_quality(correlation, used, overlap.overlap_m, n_eff, options)
    correction[~finite_run] = np.nan
    correction_sd[~finite_run] = np.nan
    return RegistrationResult(
        milepost_m=s,
        correction_m=correction,
        correction_sd_m=correction_sd,
        global_lag_m=float(global_lag),
        window_centre_m=windows.centre_m,
        window_lag_m=windows.lag_m,
        window_sd_m=windows.sd_lag_m,
        window_correlation=windows.correlation,
        window_used=used,
        correlation_before=correlation_before,
        correlation=float(correlation),
        overlap_m=overlap.overlap_m,
        effective_samples=float(n_eff),
        elapsed_s=time.perf_counter() - started,
        notes=notes,
    )


@dataclass
class _Overlap:
    """The band-passed run and map on one padded grid, index i of each at the same milepost, and their overlap."""

    milepost_m: np.ndarray  # the run's grid
    spacing_m: float
    rails: list[str]
    run_band: list[np.ndarray]  # on the run's grid
    run_padded: list[np.ndarray]  # on ``extended_m``
    ref_band: list[np.ndarray]  # the map on ``extended_m``
    extended_m: np.ndarray  # the run's grid extended by ``pad`` samples either side
    pad: int
    lo: int  # the overlap: extended_m[lo:hi]
    hi: int
    overlap_m: float
    correlation_length_m: float
    effective_samples: float


def _overlap(milepost_m, run_z_mm, map_milepost_m, map_z_mm, options: RegistrationOptions) -> _Overlap:
    """Band-pass both profiles and put them on the run's grid padded by the largest lag; reject too short an overlap."""
    s = np.asarray(milepost_m, dtype=float)
    spacing = float(np.median(np.diff(s)))
    rails = [
        rail for rail in run_z_mm if rail in map_z_mm and run_z_mm[rail] is not None and map_z_mm[rail] is not None
    ]
    if not rails:
        raise RegistrationRejected("the run and the map have no rail in common", reason="rails")
    run_band = [bandpass_finite(np.asarray(run_z_mm[rail], float), spacing, options.band) for rail in rails]
    # the map on the run's grid, extended by the largest lag so that every lag reads real map values
    pad = int(np.ceil((options.max_shift_m + options.local_search_m) / spacing)) + 2
    extended = s[0] + spacing * np.arange(-pad, s.size + pad)
    map_spacing = float(np.median(np.diff(map_milepost_m)))
    ref_band = []
    for rail in rails:
        filtered = bandpass_finite(np.asarray(map_z_mm[rail], float), map_spacing, options.band)
        ref_band.append(np.interp(extended, map_milepost_m, filtered, left=np.nan, right=np.nan))
    # run padded likewise so that index i of run and ref is the same milepost
    run_padded = [np.concatenate([np.full(pad, np.nan), r, np.full(pad, np.nan)]) for r in run_band]
    both = np.ones(extended.size, bool)
    for a, b in zip(run_padded, ref_band):
        both &= np.isfinite(a) & np.isfinite(b)
    overlap_m = float(both.sum() * spacing)
    if overlap_m < options.min_overlap_m:
        raise RegistrationRejected(
            f"the run overlaps the map by {overlap_m:.0f} m of band-passed profile, "
            f"less than the {options.min_overlap_m:.0f} m "
            "needed to register it",
            reason="overlap",
            overlap_m=overlap_m,
        )
    inside = np.flatnonzero(both)
    lo, hi = int(inside[0]), int(inside[-1]) + 1
    length_m = correlation_length_m(np.concatenate([r[np.isfinite(r)] for r in ref_band]), spacing)
    n_eff = max(overlap_m / length_m, 4.0)
    return _Overlap(
        s, spacing, rails, run_band, run_padded, ref_band, extended, pad, lo, hi, overlap_m, length_m, n_eff
    )


@dataclass
class _WindowLags:
    """The windows' lags (second pass) and the smooth correction they observe, on its knots."""

    centre_m: np.ndarray
    lag_m: np.ndarray
    sd_lag_m: np.ndarray  # inflated for the windows' overlap
    correlation: np.ndarray
    used: np.ndarray
    knots_m: np.ndarray
    mean_m: np.ndarray  # the correction at the knots
    sd_m: np.ndarray


def _window_lags(overlap: _Overlap, global_lag: float, options: RegistrationOptions) -> _WindowLags:
    """Lags of windows along the overlap, twice (around the global lag, then around the first smooth correction)."""
    s, spacing, lo, hi, pad = overlap.milepost_m, overlap.spacing_m, overlap.lo, overlap.hi, overlap.pad
    length_m = overlap.correlation_length_m
    half = int(round(0.5 * options.window_m / spacing))
    stride = max(1, int(round(options.step_m / spacing)))
    # windows every step; those at the ends are cut to the overlap (shorter) so that the ends are observed too
    quarter = max(half // 2, 1)
    centre_index = np.arange(lo + quarter, max(hi - quarter, lo + quarter + 1), stride)
    if centre_index[-1] < hi - quarter - stride // 2:
        centre_index = np.append(centre_index, hi - quarter)
    window_lo = np.maximum(centre_index - half, lo)
    window_hi = np.minimum(centre_index + half, hi)
    centres_a = overlap.extended_m[((window_lo + window_hi) // 2)]
    knots = np.arange(s[0], s[-1] + options.step_m, options.step_m)
    expected = np.full(centre_index.size, global_lag)
    search, prior_sd = options.local_search_m, options.local_search_m
    for attempt in range(2):
        lags_a = np.empty(centre_index.size)
        sds_a = np.empty(centre_index.size)
        r_a = np.empty(centre_index.size)
        edge = np.zeros(centre_index.size, bool)
        for j in range(centre_index.size):
            window_n_eff = max((window_hi[j] - window_lo[j]) * spacing / length_m, 2.0)
            middle = int(round(expected[j] / spacing))
            reach = int(np.ceil(search / spacing))
            local_lags = np.arange(middle - reach, middle + reach + 1)
            local_lags = local_lags[np.abs(local_lags) <= pad - 2]
            window_scores = _correlations(
                overlap.run_padded, overlap.ref_band, int(window_lo[j]), int(window_hi[j]), local_lags
            )
            lags_a[j], sds_a[j], r_a[j] = _peak(
                window_scores, local_lags * spacing, window_n_eff, expected[j], prior_sd
            )
            edge[j] = not np.isfinite(sds_a[j])
        # overlapping windows are not independent: inflate the standard error by sqrt(window / step)
        sds_a = np.maximum(sds_a * np.sqrt(np.maximum((window_hi - window_lo) * spacing / options.step_m, 1.0)), 0.01)
        used = ~edge & np.isfinite(sds_a) & (r_a >= options.min_window_correlation)
        if used.any():
            mean, sd = _smooth_correction(
                centres_a[used], lags_a[used], sds_a[used], knots, global_lag, options.gps_sd_m, options.wander_m2_per_m
            )
        else:
            mean, sd = np.full(knots.size, global_lag), np.full(knots.size, options.gps_sd_m)
        expected = np.interp(centres_a, knots, mean)
        search, prior_sd = options.refine_search_m, options.refine_search_m
    return _WindowLags(centres_a, lags_a, sds_a, r_a, used, knots, mean, sd)


def _check_quality(
    correlation: float, used: np.ndarray, overlap_m: float, n_eff: float, options: RegistrationOptions
) -> None:
    """Reject a registration that chance could explain, that does not match, or that too few windows place."""
    threshold = max(options.min_correlation, options.significance / np.sqrt(n_eff))
    if threshold >= 1.0:
        # no correlation could pass: say why, rather than ask for more than 1
        raise RegistrationRejected(
            f"the run overlaps the map by {overlap_m:.0f} m, only {n_eff:.1f} independent samples of the "
            f"{options.band.shortest_m:g}-{options.band.longest_m:g} m band: "
            f"a correlation cannot be told from chance with fewer "
            f"than {options.significance**2:.0f} (significance {options.significance:g} / sqrt(n) must stay below 1)",
            reason="overlap",
            correlation=float(correlation),
            overlap_m=overlap_m,
        )
    if not np.isfinite(correlation) or correlation < threshold:
        raise RegistrationRejected(
            f"the run does not match the map: band-passed "
            f"({options.band.shortest_m:g}-{options.band.longest_m:g} m) correlation "
            f"{correlation:.2f} after the best alignment over {overlap_m:.0f} m, "
            f"below the {threshold:.2f} required for that length "
            "(another line, the other direction of travel undeclared, or a failed recording)",
            reason="correlation",
            correlation=float(correlation),
            overlap_m=overlap_m,
        )
    if used.sum() < max(1, 0.5 * used.size):
        raise RegistrationRejected(
            f"the run matches the map in only {int(used.sum())} of {used.size} windows of {options.window_m:g} m "
            f"(correlation {correlation:.2f} overall): too little of it can be placed by its profile",
            reason="windows",
            correlation=float(correlation),
            overlap_m=overlap_m,
        )


def single_lag(
    milepost_m: np.ndarray,
    run_z_mm: dict[str, np.ndarray],
    reference_milepost_m: np.ndarray,
    reference_z_mm: dict[str, np.ndarray],
    *,
    band: WavelengthBand = WavelengthBand("D1", 3.0, 25.0),
    max_shift_m: float = 3.0,
) -> tuple[float, float, float]:
    """One lag over the whole overlap (e.g. a run against its own short trolley survey): lag [m], its sd [m], peak r.

    Same sign as :func:`register_profile`: the run's sample at ``s`` sits at ``s + lag``.
    """
    s = np.asarray(milepost_m, dtype=float)
    spacing = float(np.median(np.diff(s)))
    rails = [rail for rail in run_z_mm if rail in reference_z_mm]
    pad = int(np.ceil(max_shift_m / spacing)) + 2
    extended = s[0] + spacing * np.arange(-pad, s.size + pad)
    run_band = [
        np.concatenate([np.full(pad, np.nan), bandpass_finite(run_z_mm[r], spacing, band), np.full(pad, np.nan)])
        for r in rails
    ]
    ref_spacing = float(np.median(np.diff(reference_milepost_m)))
    ref_band = [
        np.interp(
            extended,
            reference_milepost_m,
            bandpass_finite(reference_z_mm[r], ref_spacing, band),
            left=np.nan,
            right=np.nan,
        )
        for r in rails
    ]
    both = np.zeros(extended.size, bool)
    for a, b in zip(run_band, ref_band):
        both |= np.isfinite(a) & np.isfinite(b)
    inside = np.flatnonzero(both)
    if inside.size < 32:
        return float("nan"), float("inf"), float("nan")
    lo, hi = int(inside[0]), int(inside[-1]) + 1
    lags = np.arange(-(pad - 2), pad - 1)
    scores = _correlations(run_band, ref_band, lo, hi, lags)
    length = correlation_length_m(np.concatenate([r[np.isfinite(r)] for r in ref_band]), spacing)
    n_eff = max((hi - lo) * spacing / length, 2.0)
    lag, sd, r = _peak(scores, lags * spacing, n_eff, 0.0, 10.0 * max_shift_m)
    return lag, sd, r
