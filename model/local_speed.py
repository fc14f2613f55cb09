"""The chain at every speed: what acts in time inverted in time, what acts in space in space.

The paper's chain (and ``mode='spatial'``) relies on ``omega = v k`` with one
speed per FFT window. That holds at constant speed only. Here
(``ChainOptions(mode='local_speed')``, the default where the speed varies):

1. **Moving segments down to the stop** (speed above
   ``standstill_speed_m_per_s``, 0.05 m/s: the positioning sets 0 at
   standstills). Samples at standstill carry no track and get no grid value.
2. **Double integration per segment with the standstill's boundary
   conditions**: the vertical velocity is 0 where a segment starts from rest
   and where it ends at rest (the velocity baseline passes through both
   ends, :func:`trackcal.model.integration.integrate_acceleration`), with
   baselines of degree ``local_speed_baseline_degree`` (1: they remove the
   integration constants and an accelerometer offset, nothing of the
   track; the paper's 6th degree also removes what is slow in time, and
   near a stop that is the track's short waves).
3. **What acts in time, inverted in time**: the FFT *in time* of each
   segment's displacement (closed by a raised-cosine bridge), multiplied by
   the correction's time part (the sensor's high-pass corners in Hz, the
   quarter-bogie H1(omega); the time axis is exact whatever the speed, since
   the vehicle and the sensor are time-invariant systems driven by the rail
   height under the wheel at each instant), inverse FFT.
4. **Map to distance**: each sample at its axle's milepost, cell means onto
   the grid (:func:`trackcal.model.gridding.grid_samples`): per sample, at
   its own local speed.
5. **Joined at the stops**: a segment that ends at rest and the next that
   starts from rest at the same place (within ``JOIN_GAP_M``) are one
   record in space; the later is shifted to meet the earlier at the stop
   (the same wheel on the same rail point: their means over the metre on
   each side, ``JOIN_MATCH_M``, are made equal), a gap of a cell or two (the
   last centimetres below the standstill speed) is bridged by the value there.
6. **What acts in space, in space**: the FFT over the milepost grid of each
   joined record and the correction's space part (L(k), P(k) of the paper
   variant; the sensitivity and the 150 m fade of the sensor variant).

At constant speed the time part at ``omega`` and the space part at ``k``
compose to the same operator as ``mode='spatial'`` (``omega = v k`` exactly);
the profiles agree to resampling (``tests/unit/test_local_speed.py``). For the
paper variant one difference remains by construction: P(k) replaces the
phase of ``H1 X1`` here and of ``X1`` in the paper's order, which moves the
bins beyond ``k_phi0`` by ``arg H1`` (within 4 degrees for Table 3 from 0.1
to 10 Hz).

:class:`SplitCorrection` carries the two parts and, for the other modes and
the calibration, the combined operator at one speed; :func:`split_correction`
builds it for a variant, :func:`integrate_segments` and
:func:`correct_integrated` are the chain in two steps (the integration once,
the correction per parameter set: what a calibration on a stretch where the
speed changes calls, :func:`local_speed_forward`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np

from trackcal.model.chain_types import ChainOptions, GriddedDisplacement
from trackcal.model.correction import (
    SpectrumOperator,
    assemble_windows,
    correct_in_time,
    spectral_windows,
    spectrum_operator,
    window_values,
)
from trackcal.model.gridding import SegmentGrid, assemble_grid, axle_milepost, grid_samples
from trackcal.model.integration import integrate_acceleration
from trackcal.model.moving_segments import MovingSegment, impose_zero_velocity, segmented_channel
from trackcal.model.names import unknown_name_message
from trackcal.model.parameters import FILTER_FIELDS, FilterParameters, VehicleParameters
from trackcal.model.spectral import gain, phase_corrected_parts
from trackcal.model.variants import SENSOR_DEFAULTS, apply_variant, sensor_space_gain, sensor_time_parts, vehicle_with
from trackcal.model.vehicle import h1

__all__ = [
    "JOIN_GAP_M",
    "JOIN_MATCH_M",
    "SPLIT_VARIANTS",
    "SENSOR_INVERSE_LIMIT",
    "SENSOR_INVERSE_POWER",
    "limited_inverse_weight",
    "TimeOperator",
    "SpaceOperator",
    "SplitCorrection",
    "IntegratedSegment",
    "IntegratedChannel",
    "split_correction",
    "split_filter",
    "speed_varies",
    "integrate_segments",
    "correct_integrated",
    "local_speed_profile",
    "local_speed_forward",
    "describe_channel",
]

#: The model variants whose correction :func:`split_correction` splits into time and space parts.
SPLIT_VARIANTS = ("paper", "sensor")

#: Largest amplification of the inverse of the sensor's corners in time, 5-fold (SENSOR_INVERSE_POWER): near a stop
#: the track's D2 waves sit at 0.05-0.2 Hz, where an exact inverse of 0.1-0.5 Hz corners amplifies the sensor noise
#: 10-50-fold. Below 60 % of the limit the inverse is exact to 0.2 %: at cruise (|S^-1| up to 2-3 in D2 at 35-50 km/h)
#: nothing is taken off. The Tikhonov weight 1 / (1 + 0.01 |S^-1|^2) that it replaces (the same 5-fold peak) took
#: 4-8 % off D2 at cruise on trackcal's simulator (D2 std ratio 0.903 / 0.938 against 0.944 / 0.975 now, the same run
#: and parameter file), with r at the best lag within 0.002 of it on every run of benchmarks/bench_stops.py.
SENSOR_INVERSE_LIMIT = 5.0

#: Sharpness of the limit: weight ``(1 + (|S^-1| / limit)^p)^(-1/p)``, 1 well below the limit, ``limit / |S^-1|`` well
#: above it.
SENSOR_INVERSE_POWER = 8.0

#: Segments that meet at a standstill are joined when the second starts within this distance of the first's end [m].
JOIN_GAP_M = 2.0

#: ``operator(spectrum, omega_rad_per_s)``: the part of a correction that acts in time, on an rfft in time.
TimeOperator = Callable[[np.ndarray, np.ndarray], np.ndarray]
#: ``operator(spectrum, wavenumber_rad_per_m)``: the part that acts in space, on an rfft over the milepost grid.
SpaceOperator = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class SplitCorrection:
    """A rail's correction split by where each part acts.

    Attributes
    ----------
    time_part
        Acts in time frequency [rad/s] (sensor, acquisition, vehicle).
    space_part
        Acts in wavenumber [rad/m] (L, P, band limits, position offset).
    combined
        The whole correction at one speed, ``combined(spectrum, k, v)``: what
        ``mode='spatial'`` and the calibration apply. Calling the object
        calls it, so a SplitCorrection is also a :data:`SpectrumOperator`.
    description
        In words, for the notes.
    """

    time_part: TimeOperator
    space_part: SpaceOperator
    combined: SpectrumOperator
    description: str = ""

    def __call__(self, spectrum: np.ndarray, wavenumber_rad_per_m: np.ndarray, speed_m_per_s: float) -> np.ndarray:
        """The combined correction at one speed (``self.combined``).

        Parameters
        ----------
        spectrum : numpy.ndarray of complex
            rfft of a window of the gridded axle-box displacement [m * samples].
        wavenumber_rad_per_m : numpy.ndarray
            k of each bin [rad/m], shape of ``spectrum``.
        speed_m_per_s : float
            The window's mean speed [m/s], for ``omega = v k``.

        Returns
        -------
        numpy.ndarray of complex
            The rail profile spectrum [m * samples], shape of ``spectrum``.
        """
        return self.combined(spectrum, wavenumber_rad_per_m, speed_m_per_s)


def sensor_inverse_gain(omega: np.ndarray, values: Mapping[str, float]) -> np.ndarray:
    """``|S1^-1 S2^-1|`` of the sensor variant's corners at ``omega`` [rad/s] (nonzero): the inverse's amplification.

    Parameters
    ----------
    omega : numpy.ndarray
        Angular frequencies [rad/s], none zero.
    values : mapping of str to float
        The sensor variant's values; ``sensor_corner_hz`` [Hz] and ``second_corner_ratio`` [-] are read.

    Returns
    -------
    numpy.ndarray
        The inverse's gain [-] (>= 1), shape of ``omega``.
    """
    first = 2.0 * np.pi * float(values["sensor_corner_hz"])
    second = first * float(values["second_corner_ratio"])
    return np.sqrt((1.0 + (first / omega) ** 2) * (1.0 + (second / omega) ** 2))


def limited_inverse_weight(inverse_gain: np.ndarray, limit: float = SENSOR_INVERSE_LIMIT) -> np.ndarray:
    """The weight that limits an inverse's amplification to ``limit``: ``(1 + (g / limit)^p)^(-1/p)``.

    ``p`` is :data:`SENSOR_INVERSE_POWER`. The weighted inverse ``g w`` is at most ``limit`` everywhere, equals
    ``g`` to 0.2 % where ``g <= 0.6 limit`` and tends to ``limit`` where ``g`` grows beyond it.

    Parameters
    ----------
    inverse_gain : numpy.ndarray
        ``|S^-1|``, the exact inverse's amplification [-] (:func:`sensor_inverse_gain`).
    limit : float
        The largest amplification [-]; ``numpy.inf``: no limit (weight 1).

    Returns
    -------
    numpy.ndarray
        The weight [-], in (0, 1], shape of ``inverse_gain``.
    """
    gain = np.asarray(inverse_gain, dtype=float)
    if np.isinf(limit):
        return np.ones_like(gain)
    return (1.0 + (gain / float(limit)) ** SENSOR_INVERSE_POWER) ** (-1.0 / SENSOR_INVERSE_POWER)


def _nonzero(values: np.ndarray) -> np.ndarray:
    return np.where(values == 0, 1.0, values)


def split_correction(
    variant: str,
    values: Mapping[str, float],
    vehicle: VehicleParameters,
    width_rad_per_m: float | None = None,
    position_offset_m: float = 0.0,
    combined: SpectrumOperator | None = None,
    inverse_limit: float | None = None,
) -> SplitCorrection:
    """The correction of a model variant, split into its time and space parts.

    Parameters
    ----------
    variant
        ``'paper'`` (time: H1; space: P(k) then L(k)) or ``'sensor'`` (time:
        the sensor's inverse corners, H1 and the low-frequency fade; space:
        the gain and the long-wavelength fade).
    values
        The variant's values by name (k1, c2 default to ``vehicle``'s).
    vehicle
        Quarter-bogie.
    width_rad_per_m
        Smoothing width of L and P [rad/m] (paper variant).
    position_offset_m
        Recorded minus true milepost [m]: the output is advanced by it.
    combined
        The operator at one speed for the other modes; None: that of
        :func:`trackcal.model.variants.apply_variant`.
    inverse_limit
        Sensor variant: the largest amplification of the inverse of its corners in time
        (:func:`limited_inverse_weight`); None: :data:`SENSOR_INVERSE_LIMIT`; ``numpy.inf``: the exact inverse.

    Returns
    -------
    SplitCorrection
        The time part (on an rfft in time, omega [rad/s]), the space part (on an rfft over the grid, k [rad/m]),
        the combined operator at one speed and a description; an unknown variant raises ``ValueError``.
    """
    limit = SENSOR_INVERSE_LIMIT if inverse_limit is None else float(inverse_limit)
    defaults = SENSOR_DEFAULTS if variant == "sensor" else {}
    vehicle_values = {"k1_N_per_m": float(vehicle.k1_N_per_m), "c2_N_s_per_m": float(vehicle.c2_N_s_per_m)}
    full = {**defaults, **vehicle_values, **dict(values)}
    if variant == "paper":
        filter_parameters = FilterParameters(**{name: full[name] for name in FILTER_FIELDS})
        inverted = vehicle_with(full, vehicle)

        def time_part(spectrum: np.ndarray, omega: np.ndarray) -> np.ndarray:
            return np.where(omega == 0, 0.0, spectrum * h1(omega, inverted))

        def space_part(spectrum: np.ndarray, k: np.ndarray) -> np.ndarray:
            re, im = phase_corrected_parts(spectrum.real, spectrum.imag, k, filter_parameters, width_rad_per_m)
            g = gain(k, filter_parameters, width_rad_per_m)
            return np.where(k == 0, 0.0, g * (re + 1j * im) * np.exp(1j * k * position_offset_m))

        description = "H1 in time; P(k), L(k) in space"
    elif variant == "sensor":

        def time_part(spectrum: np.ndarray, omega: np.ndarray) -> np.ndarray:
            safe = _nonzero(omega)
            re, im = sensor_time_parts(safe, full, vehicle)
            inverse = sensor_inverse_gain(safe, full)
            # exact where the sensor passes well, at most `limit`-fold where it passes little (near a stop)
            weight = limited_inverse_weight(inverse, limit)
            return np.where(omega == 0, 0.0, spectrum * (re + 1j * im) * weight)

        def space_part(spectrum: np.ndarray, k: np.ndarray) -> np.ndarray:
            return np.where(k == 0, 0.0, spectrum * sensor_space_gain(k, full) * np.exp(1j * k * position_offset_m))

        description = "sensor corners and H1 in time; gain and long-wavelength fade in space"
    else:
        raise ValueError(unknown_name_message(variant, SPLIT_VARIANTS, "model variant split into time and space"))

    if combined is None:

        def combined(spectrum, k, speed):
            return apply_variant(spectrum, k, speed, variant, values, vehicle, width_rad_per_m, position_offset_m)

    return SplitCorrection(time_part, space_part, combined, description)


def split_filter(
    filter_parameters: FilterParameters, vehicle: VehicleParameters | None, width_rad_per_m: float | None = None
) -> SplitCorrection:
    """The paper variant's split for plain filter parameters (``combined`` exactly :func:`spectrum_operator`'s).

    Parameters
    ----------
    filter_parameters : FilterParameters
        The rail's filter and phase parameters (numbers).
    vehicle : VehicleParameters or None
        Quarter-bogie for H1, which acts in time; ``None`` is refused with ``ValueError``.
    width_rad_per_m : float, optional
        Smoothing width of L and P [rad/m]; ``None`` for the exact model.

    Returns
    -------
    SplitCorrection
        H1 in time; P(k) then L(k) in space.
    """
    combined = spectrum_operator(filter_parameters, vehicle, width_rad_per_m)
    if vehicle is None:
        raise ValueError("the local-speed chain needs the vehicle (H1 acts in time)")
    return split_correction("paper", filter_parameters.as_dict(), vehicle, width_rad_per_m, combined=combined)


def speed_varies(time_s: np.ndarray, speed_m_per_s: np.ndarray, options: ChainOptions) -> tuple[bool, str]:
    """Whether a run's speed varies enough for ``mode='auto'`` to take the local-speed chain, and why.

    It does where the run holds a standstill between moving samples or at
    either end (a start from rest, a stop, braking to rest), or where the
    5-95 % spread of its moving speeds exceeds ``speed_variation_limit``
    times their median.

    Parameters
    ----------
    time_s : numpy.ndarray
        (N,) sample times [s] (not read: the decision rests on the speeds alone).
    speed_m_per_s : numpy.ndarray
        (N,) speed [m/s], either sign; non-finite samples are ignored.
    options : ChainOptions
        ``min_speed_m_per_s``, ``standstill_speed_m_per_s`` and ``speed_variation_limit`` are read.

    Returns
    -------
    varies : bool
        True where the local-speed chain should be used.
    why : str
        The reason in words, for the notes.
    """
    speed = np.abs(np.asarray(speed_m_per_s, dtype=float))
    finite = np.isfinite(speed)
    moving = finite & (speed > options.min_speed_m_per_s)
    if not np.any(moving):
        return False, "no moving sample"
    standing = finite & (speed <= options.standstill_speed_m_per_s)
    if np.any(standing):
        return True, "the run holds a standstill (a start from rest, a stop or braking to rest)"
    low, median, high = np.quantile(speed[moving], [0.05, 0.5, 0.95])
    spread = (high - low) / median
    if spread > options.speed_variation_limit:
        return True, f"its speed spreads by {100 * spread:.0f} % of the median (5-95 %)"
    limit = 100 * options.speed_variation_limit
    return False, f"its speed spreads by {100 * spread:.0f} % of the median (5-95 %), within {limit:.0f} %"


@dataclass(frozen=True)
class IntegratedSegment:
    """One moving segment of one channel, ready for the correction (stage 1 done).

    Attributes
    ----------
    segment
        The segment (sample range, direction, from_rest, to_rest).
    time_s, acceleration_m_per_s2
        Its samples [s], [m/s^2].
    step_s
        Sample interval [s] (uniform within the segment).
    padding_samples
        Length of the closing bridge of its FFT in time.
    zero_velocity_start, zero_velocity_end
        Which standstill conditions are imposed.
    """

    segment: MovingSegment
    time_s: np.ndarray
    acceleration_m_per_s2: np.ndarray
    step_s: float
    padding_samples: int
    zero_velocity_start: bool
    zero_velocity_end: bool


@dataclass(frozen=True)
class IntegratedChannel:
    """One channel after stages 1-2: what :func:`correct_integrated` needs, computed once per run.

    Attributes
    ----------
    time_s : numpy.ndarray
        (N,) sample times [s].
    axle_milepost_m : numpy.ndarray
        (N,) milepost of this channel's axle [m] (inside the segments; the leading axle's elsewhere).
    speed_m_per_s : numpy.ndarray
        (N,) speed magnitude [m/s].
    segments : tuple of IntegratedSegment
        The moving segments down to the stop.
    options : ChainOptions
        The options the channel was integrated with.
    notes : list of str
        What stage 1 did.
    """

    time_s: np.ndarray
    axle_milepost_m: np.ndarray
    speed_m_per_s: np.ndarray
    segments: tuple[IntegratedSegment, ...]
    options: ChainOptions
    notes: list[str] = field(default_factory=list)


def _segment_options(options: ChainOptions) -> ChainOptions:
    return dataclasses.replace(options, min_speed_m_per_s=options.standstill_speed_m_per_s, baseline_degree=None)


def integrate_segments(
    time_s: np.ndarray,
    acceleration_m_per_s2: np.ndarray,
    milepost_m: np.ndarray,
    speed_m_per_s: np.ndarray,
    options: ChainOptions | None = None,
    *,
    offset_along_travel_m: float = 0.0,
) -> IntegratedChannel:
    """Stage 1 of the local-speed chain for one channel: moving segments down to the stop (the rest, from the
    integration on, depends on the correction's corners: :func:`correct_integrated`).

    Parameters
    ----------
    time_s : numpy.ndarray
        (N,) sample times [s], strictly increasing and uniformly spaced within each segment.
    acceleration_m_per_s2 : numpy.ndarray
        (N,) vertical axle-box acceleration [m/s^2], positive up; NaN samples split segments.
    milepost_m : numpy.ndarray
        (N,) milepost of the leading axle [m].
    speed_m_per_s : numpy.ndarray
        (N,) speed [m/s].
    options : ChainOptions, optional
        ``standstill_speed_m_per_s`` (the segments' lowest speed), ``padding_m``, ``zero_initial_velocity``,
        the grid; default :class:`ChainOptions`.
    offset_along_travel_m : float
        Where this axle sits relative to the leading axle, along the direction of travel [m]
        (:func:`trackcal.model.gridding.axle_offset_along_travel_m`).

    Returns
    -------
    IntegratedChannel
        The checked samples, this axle's milepost at each of them, and per segment its samples, time step,
        bridge length and standstill conditions.
    """
    options = options or ChainOptions()
    segment_options = _segment_options(options)
    channel = segmented_channel(time_s, acceleration_m_per_s2, milepost_m, speed_m_per_s, segment_options)
    notes = list(channel.notes)
    pieces = []
    axle_mileposts = channel.milepost_m.copy()
    for segment in channel.segments:
        window = slice(segment.start, segment.stop)
        t = channel.time_s[window]
        steps = np.diff(t)
        if not np.allclose(steps, steps[0], rtol=1e-6, atol=0.0):
            raise ValueError("mode='local_speed' transforms in time: it needs uniformly sampled time_s")
        start_at_rest = impose_zero_velocity(segment, segment_options)
        end_at_rest = segment.to_rest and options.zero_initial_velocity != "never"
        mean_speed = float(np.mean(channel.speed_m_per_s[window]))
        padding = int(np.ceil(options.padding_m / max(mean_speed, 1.0) / steps[0]))
        axle_mileposts[window] = axle_milepost(channel.milepost_m, segment, offset_along_travel_m)[window]
        acceleration = channel.acceleration_m_per_s2[window]
        step = float(np.mean(steps))
        pieces.append(IntegratedSegment(segment, t, acceleration, step, padding, start_at_rest, end_at_rest))
    return IntegratedChannel(channel.time_s, axle_mileposts, channel.speed_m_per_s, tuple(pieces), options, notes)


def _time_corrected(piece: IntegratedSegment, correction: SplitCorrection, baseline_degree: int) -> np.ndarray:
    """The rail profile in time of one segment: integrated with the standstill conditions, then the time part."""
    result = integrate_acceleration(
        piece.time_s,
        piece.acceleration_m_per_s2,
        baseline_degree,
        zero_initial_velocity=piece.zero_velocity_start,
        zero_final_velocity=piece.zero_velocity_end,
    )
    return correct_in_time(result.displacement, piece.padding_samples, piece.step_s, correction.time_part)


def _joins(previous: SegmentGrid, current: SegmentGrid, spacing_m: float) -> bool:
    """Whether ``current`` continues ``previous`` through a standstill at the same place and in the same direction."""
    a, b = previous.segment, current.segment
    if not (a.to_rest and b.from_rest and a.direction == b.direction and a.stop <= b.start):
        return False
    end = previous.grid_j[-1] if a.direction > 0 else previous.grid_j[0]
    start = current.grid_j[0] if b.direction > 0 else current.grid_j[-1]
    gap = a.direction * (start - end) * spacing_m
    return -JOIN_GAP_M <= gap <= JOIN_GAP_M


#: Length on each side of a stop over which the two records are matched [m]: the mean of each over its metre
#: at the stop, which averages the noise of single end values and is shorter than the shortest D1 wave (3 m).
JOIN_MATCH_M = 1.0


def _join_shift(before: np.ndarray, after: np.ndarray, spacing_m: float) -> float:
    """What to add to the record after a stop so that it meets the record before it there."""
    n = max(1, min(int(round(JOIN_MATCH_M / spacing_m)), before.size, after.size))
    return float(np.mean(before[-n:]) - np.mean(after[:n]))


def _join(chain: list[SegmentGrid], spacing_m: float) -> SegmentGrid:
    """One piece from segments that meet at standstills: each later one shifted to meet the earlier at the stop."""
    direction = chain[0].segment.direction
    travel_j: list[np.ndarray] = []
    travel_values: list[np.ndarray] = []
    travel_speed: list[np.ndarray] = []
    for piece in chain:
        order = slice(None) if direction > 0 else slice(None, None, -1)
        j, values, speed = piece.grid_j[order], piece.values[order], piece.speed[order]
        if travel_j:
            last_j, last_value = travel_j[-1][-1], travel_values[-1][-1]
            keep = direction * (j - last_j) > 0
            if not np.any(keep):
                continue
            first = int(np.flatnonzero(keep)[0])
            shift = _join_shift(travel_values[-1], values[first:], spacing_m)
            j, values, speed = j[first:], values[first:] + shift, speed[first:]
            missing = np.arange(last_j + direction, j[0], direction)
            if missing.size:  # the last centimetres below the standstill speed: the value at the stop
                travel_j.append(missing)
                travel_values.append(np.full(missing.size, last_value))
                travel_speed.append(np.zeros(missing.size))
        travel_j.append(j)
        travel_values.append(values)
        travel_speed.append(speed)
    j, values, speed = (np.concatenate(parts) for parts in (travel_j, travel_values, travel_speed))
    order = slice(None) if direction > 0 else slice(None, None, -1)
    first, last = chain[0].segment, chain[-1].segment
    joined = MovingSegment(first.segment_id, first.start, last.stop, direction, first.from_rest, last.to_rest)
    return SegmentGrid(joined, j[order], values[order], speed[order], chain[0].zero_initial_velocity)


def correct_integrated(channel: IntegratedChannel, correction: SplitCorrection) -> GriddedDisplacement:
    """Stages 2-6 of the local-speed chain: the rail profile of one channel on the grid.

    The returned ``displacement_m`` holds the rail profile [m] (as
    :func:`trackcal.model.correction.paper_profile`'s does); its segments
    are the joined records, in travel order.

    Parameters
    ----------
    channel : IntegratedChannel
        One channel after :func:`integrate_segments`.
    correction : SplitCorrection
        The rail's correction; its time part and space part are applied.

    Returns
    -------
    GriddedDisplacement
        The rail profile [m] in ``displacement_m`` on the milepost grid, speeds [m/s], the joined segments, and
        notes of the joins.
    """
    options = channel.options
    notes = list(channel.notes)
    pieces = []
    for piece in channel.segments:
        profile_time = _time_corrected(piece, correction, options.local_speed_baseline_degree)
        grid_j, values, grid_speed = grid_samples(
            piece.segment, channel.axle_milepost_m, profile_time, channel.speed_m_per_s, options
        )
        if grid_j.size:
            pieces.append(SegmentGrid(piece.segment, grid_j, values, grid_speed, piece.zero_velocity_start))
    chains: list[list[SegmentGrid]] = []
    for piece in pieces:
        if chains and _joins(chains[-1][-1], piece, options.grid_spacing_m):
            chains[-1].append(piece)
        else:
            chains.append([piece])
    for chain in chains:
        if len(chain) > 1:
            notes.append(
                f"segments {', '.join(str(p.segment.segment_id) for p in chain)} joined at their standstill(s) "
                "into one record in space (each later one meets the earlier at the stop)"
            )
    joined = [_join(chain, options.grid_spacing_m) if len(chain) > 1 else chain[0] for chain in chains]
    gridded = assemble_grid(joined, channel.time_s, options, notes)
    windows = spectral_windows(gridded, options)
    values = [window_values(w, correction.space_part(w.spectrum, w.wavenumber_rad_per_m)) for w in windows]
    gridded.displacement_m = assemble_windows(gridded, windows, values)
    return gridded


def local_speed_profile(
    time_s: np.ndarray,
    acceleration_m_per_s2: np.ndarray,
    milepost_m: np.ndarray,
    speed_m_per_s: np.ndarray,
    correction: SplitCorrection,
    options: ChainOptions | None = None,
    *,
    offset_along_travel_m: float = 0.0,
) -> GriddedDisplacement:
    """The whole local-speed chain for one channel: its rail profile on the grid (in ``displacement_m``) [m].

    Parameters
    ----------
    time_s : numpy.ndarray
        (N,) sample times [s], uniformly spaced within each segment.
    acceleration_m_per_s2 : numpy.ndarray
        (N,) vertical axle-box acceleration [m/s^2], positive up.
    milepost_m : numpy.ndarray
        (N,) milepost of the leading axle [m].
    speed_m_per_s : numpy.ndarray
        (N,) speed [m/s].
    correction : SplitCorrection
        The rail's correction.
    options : ChainOptions, optional
        Chain options; default :class:`ChainOptions`.
    offset_along_travel_m : float
        Where this axle sits relative to the leading axle, along the travel [m].

    Returns
    -------
    GriddedDisplacement
        As :func:`correct_integrated`.
    """
    channel = integrate_segments(
        time_s, acceleration_m_per_s2, milepost_m, speed_m_per_s, options, offset_along_travel_m=offset_along_travel_m
    )
    return correct_integrated(channel, correction)


def local_speed_forward(
    channels: Sequence[IntegratedChannel],
    variant: str,
    values: Mapping[str, float],
    vehicle: VehicleParameters,
    width_rad_per_m: float | None = None,
    position_offset_m: float = 0.0,
) -> list[GriddedDisplacement]:
    """The variable-speed forward model for a calibration: a rail's profile per channel for one parameter set.

    Pure: ``channels`` from :func:`integrate_segments` (once per run and
    channel), then per evaluation an FFT in time per segment, the grid and
    an FFT in space per joined record. A misfit against the trolley on the
    stretch is then taken on the returned grids (average the channels of a
    rail where both cover a point, as the chain does).

    Parameters
    ----------
    channels : sequence of IntegratedChannel
        The rail's channels, integrated once.
    variant : str
        Model variant, one of :data:`SPLIT_VARIANTS`.
    values : mapping of str to float
        The variant's parameter values by name, in the units of their names.
    vehicle : VehicleParameters
        Quarter-bogie (``k1_N_per_m`` and ``c2_N_s_per_m`` unless ``values`` give them).
    width_rad_per_m : float, optional
        Smoothing width of L and P [rad/m] (paper variant).
    position_offset_m : float
        Recorded minus true milepost [m].

    Returns
    -------
    list of GriddedDisplacement
        One per channel, in order, the rail profile [m] in ``displacement_m``.
    """
    correction = split_correction(variant, values, vehicle, width_rad_per_m, position_offset_m)
    return [correct_integrated(channel, correction) for channel in channels]


def describe_channel(channel: IntegratedChannel) -> list[str]:
    """One line per segment of an integrated channel (boundary conditions), for the notes.

    Parameters
    ----------
    channel : IntegratedChannel
        The channel after :func:`integrate_segments`.

    Returns
    -------
    list of str
        Per segment its time span [s], speed range [km/h] and the zero-velocity conditions imposed.
    """
    lines = []
    for piece in channel.segments:
        segment = piece.segment
        t0, t1 = channel.time_s[segment.start], channel.time_s[segment.stop - 1]
        flags = (("from rest", piece.zero_velocity_start), ("to rest", piece.zero_velocity_end))
        conditions = [name for name, on in flags if on]
        lines.append(
            f"local-speed segment {segment.segment_id}: t = {t0:.2f}-{t1:.2f} s, speed "
            f"{3.6 * channel.speed_m_per_s[segment.start : segment.stop].min():.1f}-"
            f"{3.6 * channel.speed_m_per_s[segment.start : segment.stop].max():.1f} km/h"
            + (f", zero vertical velocity {' and '.join(conditions)}" if conditions else "")
        )
    return lines
