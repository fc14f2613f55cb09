"""What a line map computes from its stored runs (pure arrays): fused profile, absolute frame, trend, defects.

The store (:mod:`trackcal.linemap.store`) keeps every run in the map's
*internal frame*, the frame of the runs registered before it (the first run,
or its trolley survey, defines it). Everything here is recomputed on read
from those rows, so adding a run never rewrites anything.

Absolute frame
--------------
A run's correction ``c_i(s)`` (internal milepost minus the run's own
milepost) is ``e_F(s) - e_i(s)``: the internal frame's error minus the run's
own position error. The runs' own errors are independent (one GPS bias per
run; a trolley survey on its stretch), so the frame error is estimated by
their precision-weighted mean,

    e_F(s) = sum_i c_i(s) / sigma_i(s)^2 / sum_i 1 / sigma_i(s)^2,

with variance ``sum_i w_i^2 (sigma_i^2 + sd(c_i)^2) / (sum_i w_i)^2``: it
falls like ``1 / sqrt(n)`` with ``n`` GPS runs. ``sigma_i`` is the GPS error
of the run (estimated from the scatter of the corrections of the GPS runs
once three overlap, else the prior of the run), or, for a run that carries a
trolley survey, ``sqrt(sigma_0^2 + 2 sigma_g^2 (1 - exp(-d / L)))`` at a
distance ``d`` from the surveyed stretch (the survey fixes the run there; its
GPS bias wanders back in beyond, ``L`` = :data:`ANCHOR_DECORRELATION_M`).
The estimate is smoothed over :data:`FRAME_SMOOTHING_M` so that the frame
does not jump where runs start or end.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from trackcal.model.bands import EN13848_BANDS, WavelengthBand
from trackcal.model.defects import NrvLimits, find_defects
from trackcal.model.masks import true_runs
from trackcal.positioning.registration import bandpass_finite
from trackcal.model.rails import RAILS

__all__ = [
    "StoredRun",
    "FusedProfile",
    "Frame",
    "fuse",
    "estimate_frame",
    "segment_sd",
    "profile_defects",
    "ANCHOR_DECORRELATION_M",
    "FRAME_SMOOTHING_M",
]

ANCHOR_DECORRELATION_M = 800.0
FRAME_SMOOTHING_M = 100.0
OUTLIER_FLOOR_MM = 2.0
OUTLIER_MADS = 5.0
OUTLIER_MIN_RUNS = 4
OUTLIER_MARGIN_M = 2.0
DEFAULT_RUN_NOISE_MM = 1.0
OUTLIER_BAND = WavelengthBand("D1+D2", 3.0, 70.0)


@dataclass
class StoredRun:
    """One run as read from the map, on the map grid in the internal frame (NaN outside the run).

    Attributes
    ----------
    run_id : str
        Identifier in the map.
    status : str
        ``gps``, ``registered`` or ``anchored``: how the run was placed.
    z_mm : dict of str to numpy.ndarray or None
        Per rail the profile on the grid [mm]; None for a rail the run has no profile of.
    correction_m : numpy.ndarray
        Internal milepost minus the run's own milepost on the grid [m], ``c_i`` of the module notes.
    correction_sd_m : numpy.ndarray
        Standard deviation of that correction (the registration's) [m].
    gps_sd_m : float
        Prior standard deviation of the run's GPS position error [m].
    anchor_lag_m : float
        Lag of the run against its own trolley survey [m] (0 without one), taken off its correction in the frame.
    survey_m : tuple of float or None
        ``(start, end)`` of the run's trolley survey [m], or None.
    survey_sd_m : float
        Positioning error of the run on its survey, sigma_0 [m].
    direction : str
        ``increasing`` or ``decreasing``: the mileposts along the run's travel.
    """

    run_id: str
    status: str
    z_mm: dict[str, np.ndarray]
    correction_m: np.ndarray
    correction_sd_m: np.ndarray
    gps_sd_m: float
    anchor_lag_m: float
    survey_m: tuple[float, float] | None
    survey_sd_m: float
    direction: str = "increasing"


@dataclass
class FusedProfile:
    """Fused profile per rail on the grid (internal frame) and the outliers rejected.

    Attributes
    ----------
    z_mm : dict of str to numpy.ndarray
        Per rail the precision-weighted mean profile [mm], NaN where no run covers.
    sd_mm : dict of str to numpy.ndarray
        Per rail its standard deviation, ``1 / sqrt(sum of weights)`` [mm].
    n_runs : dict of str to numpy.ndarray
        Per rail the runs that enter each point.
    run_noise_mm : dict of str to dict of str to float
        Per rail, each run's noise [mm RMS] (its weight is one over its square).
    outliers : list of tuple
        ``(run_id, rail, first index, last index + 1)`` of each stretch left out.
    """

    z_mm: dict[str, np.ndarray]
    sd_mm: dict[str, np.ndarray]
    n_runs: dict[str, np.ndarray]
    run_noise_mm: dict[str, dict[str, float]]
    outliers: list[tuple[str, str, int, int]]  # run_id, rail, first index, last index + 1


@dataclass
class Frame:
    """Internal-frame error estimate: absolute milepost = internal milepost - ``error_m``.

    Attributes
    ----------
    error_m : numpy.ndarray
        The frame's error e_F on the grid [m], smoothed over :data:`FRAME_SMOOTHING_M`.
    error_sd_m : numpy.ndarray
        Its standard deviation [m].
    gps_sd_m : float
        The GPS runs' error used [m].
    gps_sd_source : str
        Where that came from: the runs' prior, or the scatter of the GPS runs' corrections.
    direction_split_m : float
        Mean correction of the GPS runs towards increasing minus towards decreasing mileposts [m] (about
        ``2 v tau`` for a delay ``tau`` left in the positions); NaN without runs both ways.
    """

    error_m: np.ndarray
    error_sd_m: np.ndarray
    gps_sd_m: float
    gps_sd_source: str
    direction_split_m: float = float("nan")


def fuse(grid_m: np.ndarray, runs: list[StoredRun], band: WavelengthBand = OUTLIER_BAND) -> FusedProfile:
    """Precision-weighted mean of the runs per rail, outliers rejected.

    Outliers are judged on the band-passed profiles (long waves differ
    between runs by their baselines, not by the track): where four or more
    runs cover a point, a run further than ``max(5 MAD, 2 mm)`` from the
    median there is left out of that point and 2 m either side. Each run's noise is the RMS of
    its distance to the mean of the other runs (corrected for their number;
    1 mm where fewer than two others overlap); its weight is one over its
    square, and the per-point uncertainty is ``1 / sqrt(sum of weights)``.

    Parameters
    ----------
    grid_m : numpy.ndarray
        (n,) the map's uniform grid [m].
    runs : list of StoredRun
        The runs on that grid.
    band : WavelengthBand
        Band the outliers are judged in (default 3-70 m).

    Returns
    -------
    FusedProfile
        Per rail the fused profile and its standard deviation [mm], the runs per point, each run's noise [mm],
        and the stretches left out.
    """
    spacing = float(grid_m[1] - grid_m[0])
    out_z, out_sd, out_n, noise = {}, {}, {}, {}
    outliers: list[tuple[str, str, int, int]] = []
    for rail in RAILS:
        members = [r for r in runs if r.z_mm.get(rail) is not None and np.any(np.isfinite(r.z_mm[rail]))]
        if not members:
            out_z[rail] = np.full(grid_m.size, np.nan)
            out_sd[rail] = np.full(grid_m.size, np.nan)
            out_n[rail] = np.zeros(grid_m.size, int)
            noise[rail] = {}
            continue
        stack = np.vstack([r.z_mm[rail] for r in members])
        banded = np.vstack([bandpass_finite(row, spacing, band) for row in stack])
        count = np.sum(np.isfinite(banded), axis=0)
        with np.errstate(all="ignore"):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                enough = count >= OUTLIER_MIN_RUNS
                median = (
                    np.nanmedian(np.where(enough, banded, np.nan), axis=0)
                    if enough.any()
                    else np.full(grid_m.size, np.nan)
                )
                mad = (
                    1.4826 * np.nanmedian(np.abs(banded - median), axis=0)
                    if enough.any()
                    else np.full(grid_m.size, np.nan)
                )
        limit = np.maximum(OUTLIER_MADS * np.nan_to_num(mad, nan=np.inf), OUTLIER_FLOOR_MM)
        deviation = np.abs(banded - median)
        outlier = np.isfinite(deviation) & (deviation > limit) & (count >= OUTLIER_MIN_RUNS)
        # a stretch, not single points: grow each flagged point by OUTLIER_MARGIN_M either side
        margin = max(1, int(round(OUTLIER_MARGIN_M / spacing)))
        grown = np.array(
            [np.convolve(row.astype(float), np.ones(2 * margin + 1), mode="same") > 0 for row in outlier]
        ).reshape(outlier.shape)
        outlier = grown & np.isfinite(stack)
        rail_noise = {}
        weights = []
        # each run's noise from its distance to the mean of the others (full band: baselines are uncertainty too)
        clean = np.where(outlier, np.nan, stack)
        finite = np.isfinite(clean)
        total_sum = np.nansum(clean, axis=0)
        total_count = finite.sum(axis=0)
        for row, run in enumerate(members):
            others = total_count - finite[row]
            usable = finite[row] & (others >= 2)
            sigma = DEFAULT_RUN_NOISE_MM
            if usable.sum() > 100:
                leave_one_out = (total_sum[usable] - clean[row][usable]) / others[usable]
                # var(z_i - mean of m others) = sigma^2 (1 + 1/m) for runs of equal noise
                sigma = float(
                    np.sqrt(np.mean((clean[row][usable] - leave_one_out) ** 2 / (1.0 + 1.0 / others[usable])))
                )
            sigma = max(sigma, 0.05)
            rail_noise[run.run_id] = sigma
            weights.append(1.0 / sigma**2)
            for first, last in true_runs(outlier[row]):
                outliers.append((run.run_id, rail, int(first), int(last)))
        w = np.array(weights)[:, None] * (np.isfinite(stack) & ~outlier)
        total = w.sum(axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            fused = np.where(total > 0, np.nansum(w * np.nan_to_num(stack), axis=0) / total, np.nan)
            sd = np.where(total > 0, 1.0 / np.sqrt(total), np.nan)
        out_z[rail], out_sd[rail], out_n[rail] = fused, sd, (w > 0).sum(axis=0)
        noise[rail] = rail_noise
    return FusedProfile(out_z, out_sd, out_n, noise, outliers)


def _moving_mean(values: np.ndarray, width: int) -> np.ndarray:
    finite = np.isfinite(values)
    if width <= 1 or not finite.any():
        return values
    kernel = np.ones(width)
    total = np.convolve(np.where(finite, values, 0.0), kernel, mode="same")
    count = np.convolve(finite.astype(float), kernel, mode="same")
    with np.errstate(invalid="ignore", divide="ignore"):
        out = total / count
    out[~finite] = np.nan
    return out


def estimate_frame(grid_m: np.ndarray, runs: list[StoredRun], default_gps_sd_m: float = 1.0) -> Frame:
    """The internal frame's absolute error per grid point and its standard deviation (module notes).

    Parameters
    ----------
    grid_m : numpy.ndarray
        (n,) the map's uniform grid [m].
    runs : list of StoredRun
        The runs on that grid.
    default_gps_sd_m : float
        The GPS error the frame reports [m] where fewer than three GPS runs overlap enough to estimate it from
        the scatter of their corrections; the weights then use each run's own prior ``gps_sd_m``.

    Returns
    -------
    Frame
        The frame's error and its standard deviation on the grid [m], the GPS error used [m] and its source,
        and the split between the directions [m].
    """
    n = grid_m.size
    gps_runs = [r for r in runs if r.survey_m is None]
    observations = [r.correction_m - r.anchor_lag_m for r in runs]
    gps_sd, source = default_gps_sd_m, "prior of the runs"
    if len(gps_runs) >= 3:
        stack = np.vstack([r.correction_m for r in gps_runs])
        count = np.sum(np.isfinite(stack), axis=0)
        enough = count >= 3
        if enough.sum() > 100:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                variance = np.nanvar(stack[:, enough], axis=0, ddof=1)
            gps_sd = float(np.sqrt(np.mean(variance)))
            gps_sd = max(gps_sd, 0.05)
            source = f"scatter of the corrections of {len(gps_runs)} GPS runs"
    numerator = np.zeros(n)
    weight_sum = np.zeros(n)
    variance_sum = np.zeros(n)
    for run, observation in zip(runs, observations):
        if run.survey_m is None:
            sigma = np.full(n, gps_sd if source != "prior of the runs" else run.gps_sd_m)
        else:
            a, b = run.survey_m
            distance = np.maximum(np.maximum(a - grid_m, grid_m - b), 0.0)
            sigma_g = gps_sd if source != "prior of the runs" else run.gps_sd_m
            sigma = np.sqrt(run.survey_sd_m**2 + 2.0 * sigma_g**2 * (1.0 - np.exp(-distance / ANCHOR_DECORRELATION_M)))
        finite = np.isfinite(observation)
        w = np.where(finite, 1.0 / sigma**2, 0.0)
        numerator += w * np.nan_to_num(observation)
        weight_sum += w
        registration_sd = np.nan_to_num(run.correction_sd_m, nan=0.0)
        variance_sum += w**2 * (sigma**2 + registration_sd**2)
    with np.errstate(invalid="ignore", divide="ignore"):
        error = np.where(weight_sum > 0, numerator / weight_sum, np.nan)
        error_sd = np.where(weight_sum > 0, np.sqrt(variance_sum) / weight_sum, np.nan)
    spacing = float(grid_m[1] - grid_m[0]) if n > 1 else 1.0
    width = max(1, int(round(FRAME_SMOOTHING_M / spacing)))
    return Frame(_moving_mean(error, width), error_sd, gps_sd, source, _direction_split(gps_runs))


def _direction_split(gps_runs: list[StoredRun]) -> float:
    """Mean correction of the GPS runs towards increasing minus towards decreasing mileposts [m].

    Independent GPS biases make it about zero; a delay left in the positions
    (latency, filter delay) moves the two directions oppositely by ``v tau``
    each, so it reads about ``2 v tau`` (positions lagging by ``tau``): a systematic error that averaging
    runs of one direction does not remove.
    """

    means = {}
    for direction in ("increasing", "decreasing"):
        stack = [r.correction_m for r in gps_runs if r.direction == direction]
        if not stack:
            return float("nan")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            means[direction] = np.nanmean(np.vstack(stack), axis=0)
    difference = means["increasing"] - means["decreasing"]
    return float(np.nanmean(difference)) if np.any(np.isfinite(difference)) else float("nan")


def segment_sd(
    grid_m: np.ndarray,
    z_mm: np.ndarray,
    segment_m: float = 200.0,
    band: WavelengthBand = EN13848_BANDS["D1"],
    min_fraction: float = 0.9,
) -> list[tuple[float, float, float]]:
    """EN 13848-6 standard deviation of the D1 longitudinal level per segment.

    Segments are ``[k L, (k + 1) L)`` of absolute milepost, so that every run
    and every date share them; a segment counts where at least
    ``min_fraction`` of it is covered.

    Parameters
    ----------
    grid_m : numpy.ndarray
        (n,) uniform grid of absolute milepost [m].
    z_mm : numpy.ndarray
        (n,) profile [mm], NaN where unknown.
    segment_m : float
        Segment length L [m].
    band : WavelengthBand
        Band filtered before the SD is taken (D1).
    min_fraction : float
        Least covered share of a segment.

    Returns
    -------
    list of tuple of float
        ``(start [m], end [m], standard deviation [mm])`` per segment counted, in milepost order.
    """
    spacing = float(grid_m[1] - grid_m[0])
    filtered = bandpass_finite(z_mm, spacing, band)
    finite = np.isfinite(filtered)
    if not finite.any():
        return []
    index = np.floor(grid_m / segment_m).astype(int)
    rows = []
    for k in np.unique(index[finite]):
        inside = index == k
        good = inside & finite
        if good.sum() < min_fraction * segment_m / spacing:
            continue
        rows.append((float(k * segment_m), float((k + 1) * segment_m), float(np.std(filtered[good]))))
    return rows


def profile_defects(grid_m: np.ndarray, z_mm: np.ndarray, rail: str, limits: NrvLimits, line_speed_km_per_h: float):
    """NRV defects of a profile with holes: each finite stretch of at least 10 m on its own.

    Parameters
    ----------
    grid_m : numpy.ndarray
        (n,) uniform milepost grid [m].
    z_mm : numpy.ndarray
        (n,) rail profile [mm], NaN where unknown.
    rail : str
        The rail, copied into each defect.
    limits : NrvLimits
        The NRV 7-3-5.5 limits.
    line_speed_km_per_h : float
        Line speed, which selects the variation limit [km/h].

    Returns
    -------
    list of Defect
        Per finite stretch its differences then variations (:func:`trackcal.model.defects.find_defects`).
    """
    defects = []
    spacing = float(grid_m[1] - grid_m[0])
    for first, last in true_runs(np.isfinite(z_mm)):
        if (last - first) * spacing < 10.0:
            continue
        defects.extend(find_defects(grid_m[first:last], z_mm[first:last], rail, limits, line_speed_km_per_h))
    return defects
