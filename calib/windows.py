"""The FFT window of a calibration problem:
where it lies around the stretch, its signals, band bins and misfit synthesis.

Pure array functions used by :class:`trackcal.calib.problem.CalibrationProblem`:
a rail's channels stacked on one grid (:func:`stack_gridded`), the window
around the stretch (:func:`window_around`), X1 and the trolley on
it (:func:`window_signals`), the band's rfft bins (:func:`band_bins`), the
partial inverse DFT of the spatial form (:func:`synthesis_matrix`), and,
where the survey covers only the stretch, the misfit's synthesis and the
trolley's band spectrum (:func:`survey_band_fit`).
"""

from __future__ import annotations

import functools
import math
from typing import Any, Sequence

import numpy as np

from trackcal.model.bands import WavelengthBand, bandpass
from trackcal.model.masks import true_runs

__all__ = [
    "SURVEY_FIT_RCOND",
    "stack_gridded",
    "window_around",
    "window_signals",
    "survey_band_fit",
    "stretch_band_operator",
    "long_wave_degree",
    "synthesis_band_m",
    "survey_defects",
    "DEFECT_THRESHOLD_SD",
    "DEFECT_MARGIN_M",
    "band_bins",
    "synthesis_matrix",
    "margin_taper",
    "without_line",
]

#: Relative singular-value cut-off of the band-limited fit to a survey shorter than the window.
SURVEY_FIT_RCOND = 1e-6
#: A survey sample is part of a clear defect where its band-passed value exceeds this many robust standard
#: deviations (1.4826 MAD) of the survey's band-passed profile, on either rail.
DEFECT_THRESHOLD_SD = 5.0
#: ... and the misfit leaves out this much more on each side of it [m] (the dip's flanks and the band-pass's ringing).
DEFECT_MARGIN_M = 15.0


def window_around(
    data: Any, stretch_m: tuple[float, float], window_margin_m: float, spacing: float
) -> tuple[np.ndarray, int, int]:
    """The stretch's sample indices and the FFT window ``[first, last)`` around it.

    The window reaches ``window_margin_m`` beyond the stretch on each side,
    within the stretch's moving segment and up to where X1 stops. It does
    not stop where the trolley survey ends: X1 around the stretch is the
    context that keeps the correction's wrap-around away from it, and the
    survey is needed on the misfit samples only (see
    :func:`survey_band_fit`).

    Parameters
    ----------
    data : object
        The problem's arrays (``milepost_m`` [m] on a uniform grid, ``displacement_m`` [m], ``segment_id`` or
        None), duck-typed.
    stretch_m : tuple of float
        ``(start, end)`` mileposts of the misfit stretch [m], end excluded.
    window_margin_m : float
        Context wanted on each side of the stretch [m].
    spacing : float
        Grid spacing [m].

    Returns
    -------
    stretch_index : numpy.ndarray
        Indices of the stretch's samples in ``data`` (at least 16).
    first, last : int
        The window ``[first, last)`` in sample indices of ``data``.
    """
    milepost = data.milepost_m
    tolerance = 1e-9 * max(1.0, abs(milepost[-1]))
    stretch_index = np.flatnonzero((milepost >= stretch_m[0] - tolerance) & (milepost < stretch_m[1] - tolerance))
    if stretch_index.size < 16:
        raise ValueError(
            f"stretch {stretch_m[0]}:{stretch_m[1]} m holds {stretch_index.size} samples of the data "
            f"({milepost[0]:.2f} to {milepost[-1]:.2f} m); need at least 16"
        )
    margin = int(round(window_margin_m / spacing))
    finite = np.isfinite(data.displacement_m)
    if data.segment_id is not None:
        segments = np.unique(data.segment_id[stretch_index])
        if segments.size != 1 or segments[0] < 0:
            raise ValueError(
                f"stretch {stretch_m[0]}:{stretch_m[1]} m spans moving "
                f"segments {', '.join(str(int(v)) for v in segments)} "
                "(a standstill or a gap lies inside it): choose a stretch within one segment"
            )
        finite &= data.segment_id == segments[0]
    first = max(0, stretch_index[0] - margin)
    gaps = np.flatnonzero(~finite[first : stretch_index[0]])
    if gaps.size:
        first += int(gaps[-1]) + 1
    last = min(milepost.size, stretch_index[-1] + 1 + margin)
    gaps = np.flatnonzero(~finite[stretch_index[-1] + 1 : last])
    if gaps.size:
        last = stretch_index[-1] + 1 + int(gaps[0])
    return stretch_index, first, last


def window_signals(
    data: Any, first: int, last: int, stretch_index: np.ndarray, mask: np.ndarray, *, detrend: bool, taper: bool
) -> tuple[np.ndarray, np.ndarray]:
    """X1 and the trolley profile on the window [m], detrended and tapered as asked.

    X1 must be finite on the whole window and the trolley on the misfit
    samples (``mask``); the trolley is NaN where the survey does not reach.

    Parameters
    ----------
    data : object
        The problem's arrays (``milepost_m``, ``displacement_m``, ``trolley_z_m``, all [m]), duck-typed.
    first, last : int
        The window ``[first, last)`` in sample indices.
    stretch_index : numpy.ndarray
        Indices of the stretch's samples (the taper is 1 there).
    mask : numpy.ndarray of bool
        (last - first,) misfit samples of the window.
    detrend : bool
        Remove the least-squares line from both signals first.
    taper : bool
        Multiply by :func:`margin_taper` over the margins (the trolley only where it covers the whole window).

    Returns
    -------
    x1, trolley : numpy.ndarray
        (last - first,) each [m]; ``ValueError`` naming the milepost where X1, or the trolley on a misfit
        sample, is not finite.
    """
    window = slice(first, last)
    x1 = data.displacement_m[window]
    trolley = data.trolley_z_m[window]
    for name, values in (("displacement_m", x1), ("trolley_z_m", np.where(mask, trolley, 0.0))):
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise ValueError(
                f"{name} is not finite at milepost {data.milepost_m[first + bad[0]]:.2f} m inside the FFT window"
            )
    surveyed = np.isfinite(trolley)
    if detrend:
        x1 = without_line(x1)
        trolley = without_line(trolley, surveyed)
    if taper:
        weight_in_space = margin_taper(last - first, stretch_index[0] - first, last - 1 - stretch_index[-1])
        x1 = x1 * weight_in_space
        if surveyed.all():
            trolley = trolley * weight_in_space
    return x1, trolley


def survey_band_fit(
    n: int,
    bins: np.ndarray,
    weight: np.ndarray,
    mask: np.ndarray,
    survey_m: np.ndarray,
    spacing_m: float,
    band_m: tuple[float, float],
) -> tuple[np.ndarray, np.ndarray]:
    """The misfit's synthesis and the trolley's band spectrum where the survey is shorter than the window.

    The misfit of the spatial form is ``A (Z_model - Z_trolley)``, with
    ``A`` the band-limited synthesis on the misfit samples
    (:func:`synthesis_matrix`). Where the survey covers only the stretch,
    the trolley's DFT over the window does not exist, and no band-limited
    signal of the window can be told from the survey on the stretch alone:
    on 156.5 m, waves longer than the band are as well explained by
    combinations of the band's bins. The misfit is then ``G (A Z_model -
    t)``: the model on the stretch against the survey ``t`` there, both
    through the same linear operator ``G`` (:func:`stretch_band_operator`:
    the long waves' polynomials removed (:func:`long_wave_degree`), then the band-pass of
    :func:`trackcal.model.bands.bandpass` on the stretch alone). What ``G``
    does at the ends of the stretch it does to the model and the survey
    alike. With ``Z_trolley`` the least-squares solution of ``G A Z = G t``
    the misfit is ``G A (Z_model - Z_trolley)`` up to a constant of the
    cost. The minimum-norm solution is taken, without the directions the
    stretch sees less than :data:`SURVEY_FIT_RCOND` times as well as the
    best one: the misfit cannot tell them.

    Parameters
    ----------
    n : int
        Samples in the FFT window.
    bins : numpy.ndarray
        rfft bin numbers of the band (:func:`band_bins`).
    weight : numpy.ndarray
        Their one-sided weights (2, or 1 for DC and Nyquist).
    mask : numpy.ndarray of bool
        (n,) misfit samples: the surveyed stretch.
    survey_m : numpy.ndarray
        The trolley profile on the misfit samples [m], ``mask.sum()`` values.
    spacing_m : float
        Grid spacing [m].
    band_m : tuple of float
        ``(shortest, longest)`` wavelength of the misfit [m].

    Returns
    -------
    synthesis, spectrum
        ``G A`` (misfit samples x 2 band bins) and the complex band spectrum
        [m * samples], one value per bin of ``bins``.
    """
    operator = stretch_band_operator(int(mask.sum()), spacing_m, band_m)
    synthesis = operator @ synthesis_matrix(n, bins, weight, mask)
    solution, *_ = np.linalg.lstsq(synthesis, operator @ np.asarray(survey_m, dtype=float), rcond=SURVEY_FIT_RCOND)
    size = bins.size
    return synthesis, solution[:size] + 1j * solution[size:]


def synthesis_band_m(band_m: tuple[float, float]) -> tuple[float, float]:
    """The wavelengths [m] of the model's profile on a window whose survey is shorter: the misfit band widened.

    Where the survey covers only part of the window, the misfit is
    ``G (A Z_model - t)`` on the surveyed samples (:func:`survey_band_fit`):
    ``G`` band-passes the model and the survey alike, on the survey alone.
    Were the model's profile ``A Z_model`` limited to the misfit band on the
    whole window as well, a large feature in the window's context (a deep
    dip 50-90 m before the stretch) would ring through that brick-wall limit
    into the stretch, on the model's side only: on the independent line the
    gain then moved with the context's length (amplitude 1.13 / 1.27 / 1.36
    with 30 / 100 / 200 m of context). With the model synthesised over
    waves 1.5 times shorter and 3 times longer than the band, ``G`` alone
    sets the band on the stretch, and the context's length no longer matters
    (0.96-1.05 with 100 or 200 m there).

    Parameters
    ----------
    band_m : tuple of float
        The misfit band [m], (shortest, longest).

    Returns
    -------
    tuple of float
        (shortest, longest) wavelength of the model's synthesis [m].
    """
    return float(band_m[0]) / 1.5, float(band_m[1]) * 3.0


def long_wave_degree(length_m: float, longest_m: float) -> int:
    """Degree of the polynomials that stand for the waves longer than the band on a survey of ``length_m``.

    On a survey shorter than the FFT window the waves longer than the band's
    longest (D3 and beyond: 70-150 m, often larger than D2 on a tram line)
    are smooth curves that no band bin of the model carries. A wave of
    length ``longest_m`` makes ``2 length_m / longest_m`` half-cycles on
    the survey; the polynomials up to that degree (rounded up, at least 1)
    span the longer waves there, and are removed from model and survey alike.

    Parameters
    ----------
    length_m : float
        Length of the surveyed misfit samples [m].
    longest_m : float
        Longest wavelength of the misfit band [m].

    Returns
    -------
    int
        Polynomial degree (>= 1).
    """
    return max(1, int(math.ceil(2.0 * length_m / longest_m - 1e-9)))


def stretch_band_operator(size: int, spacing_m: float, band_m: tuple[float, float]) -> np.ndarray:
    """The matrix of: remove the long waves' polynomials,
    then band-pass (mirrored, as :func:`trackcal.model.bands.bandpass`).

    The polynomials (Legendre, degree :func:`long_wave_degree`) go first: on
    the survey alone the waves longer than the band are as well explained by
    combinations of the band's bins, and the mirrored extension turns a trend
    or a curvature into a periodic wave whose harmonics fall in the band. The
    model's band-limited profile carries none of that long-wave content, so a
    misfit that kept it would trade the chain's D2 gain against whatever D3
    the surveyed stretch happens to hold. What the polynomials remove of the
    band's own longest waves the stretch could not tell from D3 anyway.

    Parameters
    ----------
    size : int
        Samples of the stretch.
    spacing_m : float
        Grid spacing [m].
    band_m : tuple of float
        ``(shortest, longest)`` wavelength kept [m]; the longest also sets the polynomials' degree.

    Returns
    -------
    numpy.ndarray
        (size, size) real matrix G: ``G @ signal`` is the signal less its long-wave polynomials, band-passed,
        same unit.
    """
    return _stretch_band_operator(int(size), float(spacing_m), (float(band_m[0]), float(band_m[1])))


@functools.lru_cache(maxsize=16)
def _stretch_band_operator(size: int, spacing_m: float, band_m: tuple[float, float]) -> np.ndarray:
    """:func:`stretch_band_operator`, built once per size, spacing and band (read-only: the cache shares it)."""
    centred = np.linspace(-1.0, 1.0, size)
    degree = long_wave_degree(size * spacing_m, band_m[1])
    smooth, _ = np.linalg.qr(np.polynomial.legendre.legvander(centred, degree))
    columns = np.eye(size) - smooth @ smooth.T  # each column has zero mean already
    mirrored = np.concatenate([columns, columns[::-1]], axis=0)
    k = 2.0 * np.pi * np.fft.rfftfreq(mirrored.shape[0], d=spacing_m)
    keep = (k >= 2.0 * np.pi / band_m[1]) & (k <= 2.0 * np.pi / band_m[0])
    operator = np.fft.irfft(np.fft.rfft(mirrored, axis=0) * keep[:, None], n=mirrored.shape[0], axis=0)[:size]
    operator.setflags(write=False)  # shared by every caller through the cache
    return operator


def band_bins(n: int, spacing: float, band_m: tuple[float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rfft bins of an ``n``-sample window inside the band, their one-sided weights and wavenumbers [rad/m].

    Parameters
    ----------
    n : int
        Samples in the window.
    spacing : float
        Grid spacing [m].
    band_m : tuple of float
        ``(shortest, longest)`` wavelength [m]; the band must hold at least 2 bins (else ``ValueError``).

    Returns
    -------
    bins : numpy.ndarray of int
        rfft bin numbers in the band, increasing (DC excluded).
    weight : numpy.ndarray
        2 for one-sided bins, 1 for the Nyquist bin.
    wavenumber_rad_per_m : numpy.ndarray
        k of each bin [rad/m].
    """
    k_all = 2.0 * np.pi * np.fft.rfftfreq(n, d=spacing)
    k_low, k_high = 2.0 * np.pi / band_m[1], 2.0 * np.pi / band_m[0]
    in_band = (k_all >= k_low * (1 - 1e-12)) & (k_all <= k_high * (1 + 1e-12)) & (k_all > 0)
    if in_band.sum() < 2:
        raise ValueError(
            f"the band {band_m[0]}-{band_m[1]} m holds {in_band.sum()} bins of a {n * spacing:.1f} m window "
            f"(dk = {2 * np.pi / (n * spacing):.4f} rad/m): lengthen the window or widen the band"
        )
    bins = np.flatnonzero(in_band)
    weight = np.where((bins == 0) | ((n % 2 == 0) & (bins == n // 2)), 1.0, 2.0)
    return bins, weight, k_all[bins]


def synthesis_matrix(n: int, bins: np.ndarray, weight: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Partial inverse rfft: band bins (re, im) -> band-limited signal on the masked samples.

    Parameters
    ----------
    n : int
        Samples in the window.
    bins : numpy.ndarray of int
        rfft bin numbers of the band.
    weight : numpy.ndarray
        Their one-sided weights.
    mask : numpy.ndarray of bool
        (n,) samples to synthesise.

    Returns
    -------
    numpy.ndarray
        (mask.sum(), 2 len(bins)) matrix A: ``A @ concatenate([re, im])`` is ``irfft`` of the band bins at the
        masked samples (the spectrum's unit [m * samples] -> [m]).
    """
    positions = np.flatnonzero(mask).astype(float)
    phase = 2.0 * np.pi * np.outer(positions, bins) / n
    return np.hstack([np.cos(phase) * (weight / n), -np.sin(phase) * (weight / n)])


def margin_taper(n: int, before: int, after: int) -> np.ndarray:
    """1 on the stretch, raised-cosine to 0 at the window ends over the margins.

    Parameters
    ----------
    n : int
        Samples in the window.
    before, after : int
        Samples of the margin before and after the stretch.

    Returns
    -------
    numpy.ndarray
        (n,) weights in [0, 1] [-].
    """
    weight = np.ones(n)
    if before > 1:
        weight[:before] = 0.5 - 0.5 * np.cos(np.pi * np.arange(before) / before)
    if after > 1:
        weight[n - after :] = (0.5 - 0.5 * np.cos(np.pi * np.arange(after) / after))[::-1]
    return weight


def without_line(values: np.ndarray, where: np.ndarray | None = None) -> np.ndarray:
    """``values`` less their least-squares line (fitted on ``where``; NaN elsewhere stays NaN).

    Parameters
    ----------
    values : numpy.ndarray
        (n,) samples on a uniform grid, any unit.
    where : numpy.ndarray of bool, optional
        (n,) samples the line is fitted on; default the finite ones.

    Returns
    -------
    numpy.ndarray
        (n,) ``values`` minus the line, same unit.
    """
    x = np.arange(values.size, dtype=float)
    use = np.isfinite(values) if where is None else np.asarray(where, dtype=bool)
    slope, intercept = np.polyfit(x[use], values[use], 1)
    return values - (slope * x + intercept)


def survey_defects(
    milepost_m: np.ndarray,
    rails_z_m: Any,
    spacing_m: float,
    band_m: tuple[float, float],
    *,
    threshold_sd: float = DEFECT_THRESHOLD_SD,
    margin_m: float = DEFECT_MARGIN_M,
) -> list[tuple[float, float]]:
    """Milepost ranges of the survey's clear defects, widened by ``margin_m``, merged, in order.

    A deep dip, a dipped joint or a long sag is where the linear chain holds
    least (contact and suspension nonlinearity, and the bogie's roll that
    carries one rail's dip to the other rail's axle-boxes), and it is the
    largest thing on the stretch: left in, it decides the gain of a short
    calibration. Each rail's survey is put on a uniform grid, band-passed
    (``band_m``, mirrored), and its robust standard deviation taken as
    1.4826 times the median absolute deviation; a sample whose value on any
    rail exceeds ``threshold_sd`` of them belongs to a defect.

    Parameters
    ----------
    milepost_m : numpy.ndarray
        Survey rows' mileposts [m], increasing.
    rails_z_m : sequence of numpy.ndarray
        Each rail's survey heights on those rows [m] (NaN where a rail has none).
    spacing_m : float
        Grid spacing of the band-pass [m].
    band_m : tuple of float
        Wavelengths band-passed [m], (shortest, longest).
    threshold_sd : float
        Robust standard deviations beyond which a sample is a defect (0 or less: no defect is looked for).
    margin_m : float
        Added on each side of a defect [m].

    Returns
    -------
    list of tuple of float
        ``(start, end)`` [m] of each defect with its margins.
    """
    milepost = np.asarray(milepost_m, dtype=float)
    if threshold_sd <= 0 or milepost.size < 2:
        return []
    grid = np.arange(milepost[0], milepost[-1], spacing_m)
    if grid.size < 16:
        return []
    flagged = np.zeros(grid.size, dtype=bool)
    for z in rails_z_m:
        z = np.asarray(z, dtype=float)
        finite = np.isfinite(z)
        if finite.sum() < 16:
            continue
        values = np.interp(grid, milepost[finite], z[finite])
        band = bandpass(values - np.mean(values), spacing_m, WavelengthBand("misfit", *band_m))
        scale = 1.4826 * np.median(np.abs(band - np.median(band)))
        if scale > 0:
            flagged |= np.abs(band) > threshold_sd * scale
    ranges: list[tuple[float, float]] = []
    for first, last in true_runs(flagged):
        low, high = float(grid[first]) - margin_m, float(grid[last - 1]) + margin_m
        if ranges and low <= ranges[-1][1]:
            ranges[-1] = (ranges[-1][0], max(ranges[-1][1], high))
        else:
            ranges.append((low, high))
    return ranges


def stack_gridded(gridded: Sequence[Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A rail's channels on one grid: (milepost [m], X1 [m], speed [m/s], moving segment).

    ``gridded``: :class:`trackcal.model.chain_types.GriddedDisplacement` (duck-typed)
    on one grid. Where several axles cover a point their X1 are averaged
    (NaN where none does); the speed likewise (where none: the median, so
    that it stays positive); the segment is the leading axle's (first).

    Parameters
    ----------
    gridded : sequence of GriddedDisplacement
        The rail's channels (at least one), on one grid spacing.

    Returns
    -------
    milepost_m, x1_m, speed_m_per_s, segment_id : numpy.ndarray
        On the grid spanning every channel: milepost [m], mean X1 [m], mean speed [m/s] and moving segment
        (-1: none).
    """
    spacing = float(gridded[0].grid_spacing_m)
    origin = float(gridded[0].milepost_m[0])
    offsets = [int(round((float(g.milepost_m[0]) - origin) / spacing)) for g in gridded]
    first = min(offsets)
    size = max(o + g.milepost_m.size for o, g in zip(offsets, gridded)) - first
    milepost = origin + (first + np.arange(size)) * spacing

    def stack(attribute: str) -> np.ndarray:
        values = np.full((len(gridded), size), np.nan)
        for row, (offset, g) in enumerate(zip(offsets, gridded)):
            values[row, offset - first : offset - first + g.milepost_m.size] = np.asarray(
                getattr(g, attribute), dtype=float
            )
        return values

    x1_all = stack("displacement_m")
    finite = np.isfinite(x1_all)
    count = finite.sum(axis=0)
    x1 = np.where(count > 0, np.where(finite, x1_all, 0.0).sum(axis=0) / np.maximum(count, 1), np.nan)
    speed_all = stack("speed_m_per_s")
    speed_finite = np.isfinite(speed_all)
    speed = np.where(speed_finite, speed_all, 0.0).sum(axis=0) / np.maximum(speed_finite.sum(axis=0), 1)
    segments_all = stack("segment_id")
    segment = np.full(size, -1)
    for row in range(len(gridded) - 1, -1, -1):  # the leading axle (first) wins
        here = np.isfinite(segments_all[row]) & (segments_all[row] >= 0)
        segment[here] = segments_all[row][here].astype(int)
    speed = np.where(speed > 0, speed, np.nan)
    speed = np.where(
        np.isfinite(speed), speed, np.nanmedian(speed[np.isfinite(speed)]) if np.isfinite(speed).any() else 1.0
    )
    return milepost, x1, speed, segment
