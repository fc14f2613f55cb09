"""Stage d of the signal chain (:mod:`trackcal.model.chain`): the wavenumber-domain correction.

The gridded displacement in FFT windows (:func:`spectral_windows`), each
closed by a raised-cosine bridge, corrected by a :data:`SpectrumOperator`
(``Z = H1(v k) L(k) P(k) X1`` of the filter parameters, or another model
variant's) and assembled back onto the grid (:func:`assemble_windows`);
:func:`paper_profile` is the paper's time-domain mode, and
:func:`mean_speed_h1_error` bounds the error of evaluating H1 at the mean
speed.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
import scipy.fft

from trackcal.model.chain_types import ChainOptions, GriddedDisplacement, SpectralWindow
from trackcal.model.gridding import SegmentGrid, assemble_grid, axle_milepost, grid_samples
from trackcal.model.integration import integrate_acceleration
from trackcal.model.moving_segments import impose_zero_velocity, segmented_channel
from trackcal.model.parameters import FilterParameters, VehicleParameters
from trackcal.model.spectral import correct_spectrum, rfft_wavenumbers
from trackcal.model.vehicle import h1

__all__ = [
    "SpectrumOperator",
    "assemble_windows",
    "closed_fft_input",
    "correct_in_time",
    "correct_displacement",
    "mean_speed_h1_error",
    "paper_profile",
    "spectral_windows",
    "spectrum_operator",
    "window_values",
]


def _bridge(first: float, last: float, count: int) -> np.ndarray:
    """Raised cosine from ``last`` back to ``first`` over ``count`` samples (exclusive ends)."""
    if count <= 0:
        return np.empty(0)
    u = np.arange(1, count + 1) / (count + 1)
    return last + (first - last) * 0.5 * (1.0 - np.cos(np.pi * u))


def closed_fft_input(values: np.ndarray, padding_samples: int) -> np.ndarray:
    """``values`` followed by a raised-cosine bridge back to their first value,
    to a fast FFT length of at least ``padding_samples`` more.

    The periodic extension the FFT assumes is then continuous (no step to
    leak into every bin) while the data themselves are left untapered.

    Parameters
    ----------
    values : numpy.ndarray
        (n,) samples in travel order, any unit, all finite.
    padding_samples : int
        Least number of bridge samples to append (>= 0).

    Returns
    -------
    numpy.ndarray
        (N,) ``values`` then the bridge, with ``N = scipy.fft.next_fast_len(n + padding_samples, real=True)``;
        same unit as ``values``.
    """
    return _closed_fft_input(values, padding_samples)


def _closed_fft_input(values: np.ndarray, padding_samples: int) -> np.ndarray:
    total = scipy.fft.next_fast_len(values.size + padding_samples, real=True)
    return np.concatenate([values, _bridge(values[0], values[-1], total - values.size)])


def correct_in_time(
    displacement_m: np.ndarray,
    padding_samples: int,
    step_s: float,
    operator: Callable[[np.ndarray, np.ndarray], np.ndarray],
) -> np.ndarray:
    """One segment's displacement corrected in time: closed by the bridge, FFT, ``operator``, inverse FFT.

    The time-domain correction of the paper's order (:func:`paper_profile`) and of the local-speed chain's time
    part (:mod:`trackcal.model.local_speed`).

    Parameters
    ----------
    displacement_m : numpy.ndarray
        (n,) the segment's displacement [m], uniformly sampled, all finite.
    padding_samples : int
        Least number of bridge samples (:func:`closed_fft_input`).
    step_s : float
        Sampling step [s].
    operator : callable
        ``operator(spectrum, omega_rad_per_s)``: the correction of the rfft of the closed signal at angular
        frequencies ``omega`` [rad/s].

    Returns
    -------
    numpy.ndarray
        (n,) the corrected signal [m], the bridge cut off.
    """
    signal = _closed_fft_input(displacement_m, padding_samples)
    omega = 2.0 * np.pi * np.fft.rfftfreq(signal.size, d=step_s)
    corrected = np.fft.irfft(operator(np.fft.rfft(signal), omega), n=signal.size)
    return corrected[: displacement_m.size]


def _window_starts(count: int, window_samples: int) -> list[int]:
    if window_samples >= count:
        return [0]
    hop = max(1, window_samples // 2)
    starts = list(range(0, count - window_samples + 1, hop))
    if starts[-1] != count - window_samples:
        starts.append(count - window_samples)
    return starts


def spectral_windows(gridded: GriddedDisplacement, options: ChainOptions | None = None) -> list[SpectralWindow]:
    """The FFT windows of a gridded channel (stage d, analysis).

    One window per segment by default; with ``options.window_length_m``,
    overlapping windows of that length. Each window takes the data in the
    direction of travel, closes them with the raised-cosine bridge of
    ``options.padding_m`` and transforms with ``numpy.fft.rfft``. The
    correction of a window is ``forward_parts(spectrum, k, speed, ...)``;
    :func:`window_values` and :func:`assemble_windows` bring it back.

    Parameters
    ----------
    gridded : GriddedDisplacement
        One channel's gridded axle-box displacement, with its segments.
    options : ChainOptions, optional
        ``window_length_m`` and ``padding_m`` are read; default :class:`ChainOptions`.

    Returns
    -------
    list of SpectralWindow
        The windows of all segments in segment order (segments of fewer than 2 grid points give none).
    """
    options = options or ChainOptions()
    h = gridded.grid_spacing_m
    padding_samples = int(np.ceil(options.padding_m / h))
    windows: list[SpectralWindow] = []
    for segment in gridded.segments:
        count = segment.index.size
        if count < 2:
            continue
        window_samples = count if options.window_length_m is None else int(round(options.window_length_m / h))
        starts = _window_starts(count, window_samples)
        length = min(window_samples, count)
        raw_weights = []
        for start in starts:
            if len(starts) == 1:
                raw_weights.append(np.ones(length))
            else:
                raw_weights.append(np.sin(np.pi * (np.arange(length) + 0.5) / length) ** 2)
        total = np.zeros(count)
        for start, weight in zip(starts, raw_weights):
            total[start : start + length] += weight
        for start, weight in zip(starts, raw_weights):
            part = slice(start, start + length)
            values = segment.values[part]
            signal = _closed_fft_input(values, padding_samples)
            windows.append(
                SpectralWindow(
                    segment_id=segment.segment_id,
                    index=segment.index[part],
                    direction=segment.direction,
                    speed_m_per_s=float(np.mean(segment.speed_m_per_s[part])),
                    wavenumber_rad_per_m=rfft_wavenumbers(signal.size, h),
                    spectrum=np.fft.rfft(signal),
                    sample_count=signal.size,
                    synthesis_weight=weight / total[part],
                )
            )
    return windows


def window_values(window: SpectralWindow, corrected_spectrum: np.ndarray) -> np.ndarray:
    """Inverse FFT of a window's corrected spectrum, bridge discarded [m] (travel order).

    Parameters
    ----------
    window : SpectralWindow
        The window the spectrum belongs to (its FFT length and grid positions).
    corrected_spectrum : numpy.ndarray of complex
        Corrected rfft spectrum [m * samples], shape of ``window.spectrum``.

    Returns
    -------
    numpy.ndarray
        (len(window.index),) profile values [m] at ``window.index``, in travel order.
    """
    return np.fft.irfft(corrected_spectrum, n=window.sample_count)[: window.index.size]


def assemble_windows(
    gridded: GriddedDisplacement, windows: Sequence[SpectralWindow], values: Sequence[np.ndarray]
) -> np.ndarray:
    """Weighted sum of window values on the grid of ``gridded`` (NaN where none).

    Parameters
    ----------
    gridded : GriddedDisplacement
        The channel the windows were taken from (its grid).
    windows : sequence of SpectralWindow
        The windows, as :func:`spectral_windows` returns them.
    values : sequence of numpy.ndarray
        Per window, its values at ``window.index`` [m] (:func:`window_values`).

    Returns
    -------
    numpy.ndarray
        (len(gridded.milepost_m),) profile [m], weighted by the synthesis weights, NaN where no window covers.
    """
    accumulated = np.zeros(gridded.milepost_m.size)
    weight = np.zeros(gridded.milepost_m.size)
    for window, value in zip(windows, values):
        np.add.at(accumulated, window.index, window.synthesis_weight * value)
        np.add.at(weight, window.index, window.synthesis_weight)
    out = np.full(gridded.milepost_m.size, np.nan)
    covered = weight > 0
    out[covered] = accumulated[covered] / weight[covered]
    return out


#: A wavenumber-domain correction other than the paper's: called as
#: ``operator(spectrum, wavenumber_rad_per_m, speed_m_per_s)`` on a window's
#: rfft spectrum (numpy convention) and returning the rail-profile spectrum.
SpectrumOperator = Callable[[np.ndarray, np.ndarray, float], np.ndarray]


def spectrum_operator(
    correction: "FilterParameters | SpectrumOperator",
    vehicle: VehicleParameters | None,
    smoothing_width_rad_per_m: float | None = None,
) -> SpectrumOperator:
    """The correction of one rail as a spectrum operator.

    ``FilterParameters`` give the paper's ``H1(v k) L(k) P(k)`` through
    :func:`trackcal.model.spectral.correct_spectrum`; a callable is used as it is
    (it carries its own vehicle model).

    Parameters
    ----------
    correction : FilterParameters or SpectrumOperator
        The paper's filter and phase parameters, or an operator of another model variant.
    vehicle : VehicleParameters or None
        Quarter-bogie for H1 with ``FilterParameters``; ``None`` skips H1. Ignored for an operator.
    smoothing_width_rad_per_m : float, optional
        Smoothing width of L and P [rad/m]; ``None`` for the exact model.

    Returns
    -------
    SpectrumOperator
        ``operator(spectrum, wavenumber_rad_per_m, speed_m_per_s)`` -> corrected spectrum; ``TypeError`` for
        anything else.
    """
    if isinstance(correction, FilterParameters):
        return lambda spectrum, k, speed: correct_spectrum(
            spectrum, k, speed, correction, vehicle, smoothing_width_rad_per_m
        )
    if callable(correction):
        return correction
    raise TypeError(f"a correction must be FilterParameters or a spectrum operator, got {type(correction).__name__}")


def correct_displacement(
    gridded: GriddedDisplacement,
    filter_parameters: "FilterParameters | SpectrumOperator",
    vehicle: VehicleParameters | None,
    options: ChainOptions | None = None,
) -> np.ndarray:
    """Stage d: the rail profile [m] from a gridded X1, on ``gridded.milepost_m``.

    Exactly ``forward_parts`` (through :func:`trackcal.model.spectral.correct_spectrum`)
    applied to each window of :func:`spectral_windows` at the window's mean
    speed, inverse-transformed and assembled. ``vehicle=None`` skips H1.
    ``filter_parameters`` may instead be a :data:`SpectrumOperator` (another
    model variant), applied to the same windows.

    Parameters
    ----------
    gridded : GriddedDisplacement
        One channel's gridded axle-box displacement X1 [m].
    filter_parameters : FilterParameters or SpectrumOperator
        The rail's correction.
    vehicle : VehicleParameters or None
        Quarter-bogie for H1; ``None`` skips it.
    options : ChainOptions, optional
        Windows, padding and smoothing; ``mode='paper'`` is refused. Default :class:`ChainOptions`.

    Returns
    -------
    numpy.ndarray
        (len(gridded.milepost_m),) rail profile [m], NaN where no segment covers the grid.
    """
    options = options or ChainOptions()
    if options.mode not in ("spatial", "auto", "local_speed"):
        raise ValueError(
            "correct_displacement works on the milepost grid (mode='spatial'); "
            "mode='paper' corrects in time: use paper_profile"
        )
    operator = spectrum_operator(filter_parameters, vehicle, options.smoothing_width_rad_per_m)
    windows = spectral_windows(gridded, options)
    values = [window_values(w, operator(w.spectrum, w.wavenumber_rad_per_m, w.speed_m_per_s)) for w in windows]
    return assemble_windows(gridded, windows, values)


def paper_profile(
    time_s: np.ndarray,
    acceleration_m_per_s2: np.ndarray,
    milepost_m: np.ndarray,
    speed_m_per_s: np.ndarray,
    filter_parameters: FilterParameters,
    vehicle: VehicleParameters | None,
    options: ChainOptions | None = None,
    *,
    offset_along_travel_m: float = 0.0,
) -> GriddedDisplacement:
    """The paper's order, for reference: correction in time, then to the grid.

    Per segment: double integration, FFT in time (uniform sampling needed),
    ``k = omega / v_mean``, :func:`trackcal.model.spectral.correct_spectrum` with
    ``v_mean`` (so H1 sees ``omega`` exactly while L and P see an
    approximate k when the speed varies), inverse FFT, then the milepost grid.
    The returned ``displacement_m`` is the rail profile [m].

    Parameters
    ----------
    time_s : numpy.ndarray
        (N,) sample times [s], uniformly spaced within each moving segment.
    acceleration_m_per_s2 : numpy.ndarray
        (N,) vertical axle-box acceleration [m/s^2], positive up.
    milepost_m : numpy.ndarray
        (N,) milepost of the leading axle [m].
    speed_m_per_s : numpy.ndarray
        (N,) speed [m/s].
    filter_parameters : FilterParameters
        The rail's filter and phase parameters.
    vehicle : VehicleParameters or None
        Quarter-bogie for H1; ``None`` skips it.
    options : ChainOptions, optional
        Segmenting, baselines, padding, grid; default :class:`ChainOptions`.
    offset_along_travel_m : float
        Distance of this channel's axle behind the leading axle, along the travel [m] (0 for axle 1).

    Returns
    -------
    GriddedDisplacement
        The rail profile [m] in ``displacement_m`` on the milepost grid, with speeds, segments and notes.
    """
    options = options or ChainOptions()
    channel = segmented_channel(time_s, acceleration_m_per_s2, milepost_m, speed_m_per_s, options)
    time_s, acceleration, milepost_m, speed = (
        channel.time_s,
        channel.acceleration_m_per_s2,
        channel.milepost_m,
        channel.speed_m_per_s,
    )
    segments, notes = channel.segments, channel.notes
    if options.window_length_m is not None:
        notes.append("mode='paper' transforms whole segments; window_length_m ignored")
    pieces = []
    for segment in segments:
        window = slice(segment.start, segment.stop)
        t = time_s[window]
        steps = np.diff(t)
        if not np.allclose(steps, steps[0], rtol=1e-6, atol=0.0):
            raise ValueError("mode='paper' needs uniformly sampled time_s")
        impose = impose_zero_velocity(segment, options)
        result = integrate_acceleration(t, acceleration[window], options.baseline_degree, zero_initial_velocity=impose)
        mean_speed = float(np.mean(speed[window]))
        padding_samples = int(np.ceil(options.padding_m / mean_speed / steps[0]))
        profile_time = correct_in_time(
            result.displacement,
            padding_samples,
            float(np.mean(steps)),
            lambda spectrum, omega: correct_spectrum(
                spectrum, omega / mean_speed, mean_speed, filter_parameters, vehicle, options.smoothing_width_rad_per_m
            ),
        )
        grid_j, values, grid_speed = grid_samples(
            segment, axle_milepost(milepost_m, segment, offset_along_travel_m), profile_time, speed, options
        )
        pieces.append(SegmentGrid(segment, grid_j, values, grid_speed, impose))
    return assemble_grid(pieces, time_s, options, notes)


def mean_speed_h1_error(
    speed_m_per_s: np.ndarray,
    vehicle: VehicleParameters,
    shortest_m: float = 3.0,
    longest_m: float = 150.0,
) -> float:
    """Largest ``|H1(v k) / H1(v_mean k) - 1|`` over the speeds of a window and k in a band.

    The cost of evaluating H1 at the window's mean speed (stage d), as a
    relative error of the profile spectrum [-].

    Parameters
    ----------
    speed_m_per_s : array_like
        Speeds of the window [m/s] (sign and non-finite values ignored); probed at 9 quantiles.
    vehicle : VehicleParameters
        Quarter-bogie.
    shortest_m, longest_m : float
        Wavelength band over which the worst case is taken [m] (200 log-spaced wavelengths).

    Returns
    -------
    float
        The largest relative error [-]; NaN when no speed is finite.
    """
    speed = np.abs(np.asarray(speed_m_per_s, dtype=float))
    speed = speed[np.isfinite(speed)]
    if speed.size == 0:
        return float("nan")
    mean = float(np.mean(speed))
    k = 2.0 * np.pi / np.geomspace(shortest_m, longest_m, 200)
    probe = np.unique(np.quantile(speed, np.linspace(0.0, 1.0, 9)))
    reference = h1(mean * k, vehicle)
    # all probe speeds at once (rows): the same elementwise H1, one call instead of one per speed
    return float(np.max(np.abs(h1(probe[:, None] * k[None, :], vehicle) / reference - 1.0)))
