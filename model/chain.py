"""The signal chain: axle-box accelerations to rail profiles on a milepost grid.

Input per sample: time [s], vertical acceleration of each axle-box [m/s^2],
milepost of the leading axle [m] and speed [m/s], all already known
(positioning is upstream). Output: the vertical profile of each rail on a
uniform milepost grid. The stages and why they are done this way:

a. **Moving segments.** Samples with speed above ``min_speed_m_per_s``
   (default 1 m/s) and finite data form contiguous segments; a standstill
   carries no track information (no distance is covered) but makes the
   double integral drift, so each segment is integrated on its own. Segments
   shorter than ``min_segment_length_m`` are dropped (and said so).
b. **Double integration in time** per segment and channel
   (:func:`trackcal.model.integration.integrate_acceleration`): trapezoidal rule and
   the 6th-degree least-squares baseline on velocity and on displacement.
   The zero-initial-velocity condition of the paper is imposed where the
   segment starts from rest (``zero_initial_velocity='auto'``); a segment
   that starts while already moving (the record began mid-run) has an
   unknown initial velocity ``v dz/ds`` and gets the unconstrained fit.
c. **Map to distance.** Each sample's displacement sits at the milepost of
   its axle (the trailing axle ``wheelbase_m`` behind the leading one, i.e.
   at ``milepost - direction * wheelbase_m``); within a segment mileposts
   are strictly monotonic (either direction). Values are resampled to a
   uniform grid ``grid_origin_m + j * grid_spacing_m`` shared by all
   channels; with ``resampling='average'`` (default) each grid value is the
   mean over its cell of the piecewise-linear interpolant of the samples,
   a box anti-alias filter that matters at low speed where samples are much
   denser than the grid (its gain is ``sinc(h / lambda)``: 0.989 at 3 m,
   0.999 at 10 m for h = 0.25 m).
d. **Wavenumber-domain correction** with exact k: the spatial FFT of the
   gridded displacement, in the direction of travel, through the single
   forward operator :func:`trackcal.model.spectral.forward_parts`
   ``Z = H1(v k) L(k) P(k) X1``. H1 is a function of time frequency
   ``omega = v k``; it is evaluated at the mean speed of the window. Since
   ``|H1|`` is within a few per cent of 1 in the band, the cost is small:
   for Table 3 and a speed spanning 40-70 km/h around a 55 km/h mean the
   worst-case bound ``|H1(v k) / H1(v_mean k) - 1|`` over 3-150 m is 5.9 %
   (at the short end of D1; 2.6 % for 45-55 km/h), and on a simulated 2 km
   run accelerating from 40 to 70 km/h the profile differs from the one with
   H1 exact in time by 1.2 % rms in 3-70 m (2.2 % in D1, 0.1 % in D2,
   0.05 mm at most on a 2 mm rms profile); 200 m windows remove it. The
   notes report the bound per segment. L(k) and P(k), functions of k, are
   exact in this mode whatever the speed.
   Windows: by default each segment is one FFT window
   (``window_length_m=None``): fine k resolution (``dk = 2 pi / length``;
   Table 2's ``kA = 0.040`` and ``kB = 0.042 rad/m`` are only resolved by
   windows longer than ~3 km) and P(k)'s imposed phase referred, as in the
   paper, to the start of the record (here: of the segment).
   ``window_length_m`` gives overlapping windows instead (50 %, Hann
   synthesis weights, a partition of unity) each with its own mean speed,
   trading k resolution for H1 accuracy when the speed varies a lot. P(k)
   discards the measured phase beyond ``k_phi0`` and so depends on the
   window by nature: with Table 2 a 300 m window changes the profile by 40 %
   rms on the left rail (``k_phi0 = 0.251``) and 18 % on the right, against
   one window per segment. The calibration must therefore use these same
   windows (:func:`spectral_windows`, :func:`window_values`,
   :func:`assemble_windows`).
   Wrap-around: each window, in the direction of travel, is extended by
   ``padding_m`` of a raised-cosine bridge from its last value back to its
   first, so that the periodic extension the FFT assumes is continuous (no
   step to leak into every k) while the data themselves are left untapered;
   the FFT length is a fast length and the bridge is discarded after the
   inverse. ``mode='paper'`` instead transforms each segment in time and uses
   ``k = omega / v_mean`` exactly as the paper (H1 then exact, L and P
   approximate when the speed varies), for reference; at constant speed the
   two modes agree to 0.014 mm. Where mileposts fall along the travel, the
   window is still taken in travel (time) order, so that H1 sees
   ``omega = +v k`` and P(k) its phase in the same sense as the paper's
   time-ordered record.
e. **Stitching and fusion.** Segments are placed on one grid; the axles of a
   rail are averaged where both exist (``fuse_axles``) or the leading axle
   is used alone; a missing channel degrades to what remains, and the notes
   say so.

Accuracy and limits (simulated, L = 1, P inactive, Table 3 vehicle): at
constant speed on a 1.2 km segment the profile comes back within 0.4-1 %
rms in 3-70 m away from the segment ends; within ~100 m of a segment's ends
the 6th-degree baselines' end effect raises it to several per cent
(degree 3 halves it: ``baseline_degree`` is an option). While accelerating
from and braking to a stop the time-domain baseline removes what is slow in
time, i.e. ever shorter waves at lower speed: 9-12 % above 5 m/s on a
run with a stop against 2 % at cruise. Fitting the baselines against
distance instead would keep those waves but not remove an accelerometer
offset (a parabola in time), so time it is; ``ProfileResult.speed_m_per_s``
lets a caller mask the slow stretches.

Conventions: numpy's DFT throughout (see :mod:`trackcal.model.spectral`); positive
displacement is up; ``milepost_m`` is the milepost of the leading axle
(axle 1) at each sample.

References
----------
.. [1] Real et al., Journal of Vibroengineering, sections 5.1-5.3, eqs. (2)-(13).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, Callable, Iterable, Literal, Mapping, Protocol, Sequence

import numpy as np
import scipy.fft

from trackcal.model.integration import integrate_acceleration
from trackcal.model.names import did_you_mean, reject_unknown
from trackcal.model.parameters import FilterParameters, VehicleParameters
from trackcal.model.spectral import correct_spectrum, rfft_wavenumbers
from trackcal.model.vehicle import h1

__all__ = [
    "ChainOptions",
    "ChannelLike",
    "MovingSegment",
    "GridSegment",
    "GriddedDisplacement",
    "SpectralWindow",
    "ProfileResult",
    "moving_segments",
    "axle_offset_along_travel_m",
    "axle_box_displacement",
    "crop",
    "spectral_windows",
    "window_values",
    "assemble_windows",
    "correct_displacement",
    "paper_profile",
    "rail_profiles",
    "SpectrumOperator",
    "spectrum_operator",
    "mean_speed_h1_error",
]

Mode = Literal["spatial", "paper"]
InitialVelocity = Literal["auto", "always", "never"]
Resampling = Literal["average", "linear"]


@dataclass(frozen=True)
class ChainOptions:
    """Options of the signal chain.

    Parameters
    ----------
    baseline_degree
        Degree of the least-squares baselines on velocity and displacement;
        ``None`` disables them.
    grid_spacing_m
        Spacing of the output milepost grid [m].
    grid_origin_m
        Grid points are ``grid_origin_m + j * grid_spacing_m`` [m], so that
        all channels and runs share one grid.
    min_speed_m_per_s
        Samples at or below this speed are standstill [m/s].
    min_segment_length_m
        Moving segments shorter than this are dropped [m].
    mode
        ``'spatial'`` (FFT over the milepost grid, exact k) or ``'paper'``
        (FFT in time, ``k = omega / v_mean``).
    fuse_axles
        Average the axles of a rail where both exist; otherwise the leading
        axle alone.
    smoothing_width_rad_per_m
        Smoothing width of L and P [rad/m]; ``None`` for the exact model.
    zero_initial_velocity
        ``'auto'``: impose v(t0) = 0 where a segment starts from rest (the
        sample before it is at standstill); ``'always'`` / ``'never'``.
    resampling
        ``'average'`` (cell mean, anti-aliased) or ``'linear'`` (point
        interpolation) from samples to the grid.
    window_length_m
        ``None``: one FFT per segment; else overlapping windows of this
        length [m] (50 % overlap), each with its own mean speed.
    padding_m
        Length of the raised-cosine bridge that closes each FFT window [m]
        (in ``'paper'`` mode converted to time at the mean speed).
    """

    baseline_degree: int | None = 6
    grid_spacing_m: float = 0.25
    grid_origin_m: float = 0.0
    min_speed_m_per_s: float = 1.0
    min_segment_length_m: float = 50.0
    mode: Mode = "spatial"
    fuse_axles: bool = True
    smoothing_width_rad_per_m: float | None = None
    zero_initial_velocity: InitialVelocity = "auto"
    resampling: Resampling = "average"
    window_length_m: float | None = None
    padding_m: float = 200.0

    def __post_init__(self) -> None:
        if self.baseline_degree is not None and int(self.baseline_degree) < 1:
            raise ValueError(f"baseline_degree must be >= 1 or None, got {self.baseline_degree}")
        if not self.grid_spacing_m > 0:
            raise ValueError(f"grid_spacing_m must be positive, got {self.grid_spacing_m}")
        if not self.min_speed_m_per_s >= 0:
            raise ValueError(f"min_speed_m_per_s must be >= 0, got {self.min_speed_m_per_s}")
        if not self.min_segment_length_m >= 0:
            raise ValueError(f"min_segment_length_m must be >= 0, got {self.min_segment_length_m}")
        _check_choice("mode", self.mode, ("spatial", "paper"))
        _check_choice("zero_initial_velocity", self.zero_initial_velocity, ("auto", "always", "never"))
        _check_choice("resampling", self.resampling, ("average", "linear"))
        if self.smoothing_width_rad_per_m is not None and not self.smoothing_width_rad_per_m > 0:
            raise ValueError(f"smoothing_width_rad_per_m must be positive or None, got {self.smoothing_width_rad_per_m}")
        if self.window_length_m is not None and not self.window_length_m >= 4 * self.grid_spacing_m:
            raise ValueError(f"window_length_m must be None or at least 4 grid spacings, got {self.window_length_m}")
        if not self.padding_m >= 0:
            raise ValueError(f"padding_m must be >= 0, got {self.padding_m}")

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> "ChainOptions":
        """Build from a mapping; unknown keys are errors that suggest the right name."""
        reject_unknown(values, tuple(f.name for f in fields(cls)), "chain option")
        return cls(**dict(values))


def _check_choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(choices)}, got {value!r}{did_you_mean(value, choices)}")


class ChannelLike(Protocol):
    """Anything with the ``name``, ``axle`` and ``rail`` of a channel (e.g. trackcal.io.run.ChannelSpec)."""

    name: str
    axle: int
    rail: str


@dataclass(frozen=True)
class GridSegment:
    """One moving segment of one channel on the milepost grid.

    Attributes
    ----------
    segment_id
        Number of the moving segment in the run (0, 1, ...).
    index
        Positions in the :class:`GriddedDisplacement` arrays, ordered in the
        direction of travel.
    direction
        +1 where mileposts grow along the travel, -1 where they fall.
    values
        The gridded quantity at ``index`` (travel order) [m].
    speed_m_per_s
        Speed at ``index`` (travel order) [m/s].
    start_time_s, end_time_s
        Time span of the segment [s].
    zero_initial_velocity
        Whether v(t0) = 0 was imposed.
    """

    segment_id: int
    index: np.ndarray
    direction: int
    values: np.ndarray
    speed_m_per_s: np.ndarray
    start_time_s: float
    end_time_s: float
    zero_initial_velocity: bool

    @property
    def mean_speed_m_per_s(self) -> float:
        return float(np.mean(self.speed_m_per_s))


@dataclass
class GriddedDisplacement:
    """One channel's baseline-corrected axle-box displacement on the milepost grid.

    Attributes
    ----------
    milepost_m
        Uniform, increasing grid [m].
    displacement_m
        Displacement at each grid point [m], NaN where there is no data.
        (From :func:`paper_profile` this holds the corrected rail profile.)
    speed_m_per_s
        Speed at each grid point [m/s], NaN where there is no data.
    segment_id
        Moving segment of each grid point, -1 where none.
    segments
        The per-segment pieces in travel order, which the correction works
        on (where segments overlap on the grid, the arrays above hold the
        later one).
    grid_spacing_m
        Grid spacing [m].
    notes
        What happened (segments dropped, constraints imposed, ...).
    """

    milepost_m: np.ndarray
    displacement_m: np.ndarray
    speed_m_per_s: np.ndarray
    segment_id: np.ndarray
    segments: tuple[GridSegment, ...] = ()
    grid_spacing_m: float = 0.25
    notes: list[str] = field(default_factory=list)

    def grid_start_index(self, origin_m: float = 0.0) -> int:
        """Integer j of the first grid point, ``milepost_m[0] = origin + j h``."""
        if self.milepost_m.size == 0:
            return 0
        return int(round((self.milepost_m[0] - origin_m) / self.grid_spacing_m))


@dataclass(frozen=True)
class SpectralWindow:
    """One FFT window of a gridded channel, as the correction sees it.

    Attributes
    ----------
    segment_id
        Moving segment the window belongs to.
    index
        Positions in the :class:`GriddedDisplacement` arrays, in travel order;
        the window's data are ``gridded.displacement_m[index]``.
    direction
        +1 / -1: mileposts grow / fall along the travel.
    speed_m_per_s
        Mean speed of the window, used for ``omega = v k`` in H1 [m/s].
    wavenumber_rad_per_m
        k of each rfft bin [rad/m], for a distance that grows along the travel.
    spectrum
        ``numpy.fft.rfft`` of the window's data followed by the closing
        bridge, ``sample_count`` samples [m * samples].
    sample_count
        FFT length (data plus bridge).
    synthesis_weight
        Weight of each value in the assembly (sums to 1 over the windows of
        a segment at every grid point).
    """

    segment_id: int
    index: np.ndarray
    direction: int
    speed_m_per_s: float
    wavenumber_rad_per_m: np.ndarray
    spectrum: np.ndarray
    sample_count: int
    synthesis_weight: np.ndarray


@dataclass
class ProfileResult:
    """Rail profiles on one milepost grid.

    Attributes
    ----------
    milepost_m
        Uniform, increasing grid [m].
    z_m
        Rail profile per rail [m], positive up, NaN where there is no data.
    notes
        What was done and what was missing, in words.
    per_channel
        Corrected profile of each channel on the same grid [m] (before fusion).
    axle_count
        Per rail, how many axles contributed at each grid point.
    gridded
        Per channel, the gridded axle-box displacement X1 (spatial mode).
    speed_m_per_s
        Speed at each grid point [m/s] (mean over the channels), NaN where
        there is no data: where it is low, the time-domain baseline has
        removed short wavelengths too (see :mod:`trackcal.model.chain`).
    """

    milepost_m: np.ndarray
    z_m: dict[str, np.ndarray]
    notes: list[str]
    per_channel: dict[str, np.ndarray]
    axle_count: dict[str, np.ndarray] = field(default_factory=dict)
    gridded: dict[str, GriddedDisplacement] = field(default_factory=dict)
    speed_m_per_s: np.ndarray | None = None


# ----------------------------------------------------------------------------
# a. moving segments


@dataclass(frozen=True)
class MovingSegment:
    """A contiguous range of moving samples (stage a).

    Attributes
    ----------
    segment_id
        Number of the segment in the run (0, 1, ...).
    start, stop
        Sample range ``[start, stop)``.
    direction
        +1 where mileposts grow with time, -1 where they fall.
    from_rest
        The sample before the segment is at standstill (so v(t0) = 0 holds).
    """

    segment_id: int
    start: int
    stop: int
    direction: int
    from_rest: bool


def _as_1d(name: str, values: Any, size: int | None = None) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {array.shape}")
    if size is not None and array.size != size:
        raise ValueError(f"{name} has {array.size} samples, time_s has {size}")
    return array


def moving_segments(
    time_s: np.ndarray,
    milepost_m: np.ndarray,
    speed_m_per_s: np.ndarray,
    options: ChainOptions | None = None,
    valid: np.ndarray | None = None,
) -> tuple[list[MovingSegment], list[str]]:
    """Split a run into moving segments (stage a).

    Parameters
    ----------
    time_s, milepost_m, speed_m_per_s
        Per sample [s], [m], [m/s] (speed's sign is ignored).
    options
        Chain options (``min_speed_m_per_s``, ``min_segment_length_m``).
    valid
        Optional per-sample mask of usable data (e.g. finite acceleration).

    Returns
    -------
    (segments, notes)
        Segments as sample ranges with their direction of travel, and notes
        about dropped segments.

    Raises
    ------
    ValueError
        If the milepost is not strictly monotonic within a moving segment:
        positioning must be consistent with the speed.
    """
    options = options or ChainOptions()
    time_s = _as_1d("time_s", time_s)
    n = time_s.size
    milepost_m = _as_1d("milepost_m", milepost_m, n)
    speed = np.abs(_as_1d("speed_m_per_s", speed_m_per_s, n))
    if n and not np.all(np.diff(time_s) > 0):
        raise ValueError("time_s must increase strictly")
    finite = np.isfinite(time_s) & np.isfinite(milepost_m) & np.isfinite(speed)
    moving = finite & (speed > options.min_speed_m_per_s)
    if valid is not None:
        moving &= np.asarray(valid, dtype=bool)
    edges = np.diff(np.concatenate([[0], moving.astype(np.int8), [0]]))
    starts = np.flatnonzero(edges == 1)
    stops = np.flatnonzero(edges == -1)
    segments: list[MovingSegment] = []
    notes: list[str] = []
    minimum_samples = (options.baseline_degree or 1) + 2
    for start, stop in zip(starts, stops):
        length = abs(milepost_m[stop - 1] - milepost_m[start])
        if length < options.min_segment_length_m or stop - start < minimum_samples:
            notes.append(
                f"moving stretch t = {time_s[start]:.2f}-{time_s[stop - 1]:.2f} s dropped: "
                f"{length:.1f} m is shorter than min_segment_length_m = {options.min_segment_length_m:g} m"
            )
            continue
        direction = 1 if milepost_m[stop - 1] > milepost_m[start] else -1
        steps = np.diff(milepost_m[start:stop]) * direction
        if not np.all(steps > 0):
            bad = start + int(np.flatnonzero(steps <= 0)[0]) + 1
            raise ValueError(
                f"milepost_m is not strictly monotonic within the moving stretch t = "
                f"{time_s[start]:.2f}-{time_s[stop - 1]:.2f} s (first at sample {bad}, t = {time_s[bad]:.2f} s): "
                "positioning is inconsistent with the speed"
            )
        from_rest = start > 0 and finite[start - 1] and speed[start - 1] <= options.min_speed_m_per_s
        segments.append(MovingSegment(len(segments), int(start), int(stop), direction, bool(from_rest)))
    return segments, notes


def _impose_zero_velocity(segment: MovingSegment, options: ChainOptions) -> bool:
    if options.zero_initial_velocity == "always":
        return True
    if options.zero_initial_velocity == "never":
        return False
    return segment.from_rest


# ----------------------------------------------------------------------------
# c. samples to the milepost grid


def _grid_range(lower_m: float, upper_m: float, options: ChainOptions) -> tuple[int, int]:
    """Integer grid indices [j0, j1] whose value is fully supported by [lower, upper]."""
    h, origin = options.grid_spacing_m, options.grid_origin_m
    half = 0.5 * h if options.resampling == "average" else 0.0
    eps = 1e-9 * h
    j0 = int(np.ceil((lower_m + half - origin) / h - eps))
    j1 = int(np.floor((upper_m - half - origin) / h + eps))
    return j0, j1


def _to_grid(position_m: np.ndarray, values: np.ndarray, grid_m: np.ndarray, options: ChainOptions) -> np.ndarray:
    """Resample ``values`` at increasing ``position_m`` onto ``grid_m``."""
    if options.resampling == "linear":
        return np.interp(grid_m, position_m, values)
    # Cell mean of the piecewise-linear interpolant: the exact integral of the
    # interpolant between cell edges, divided by the cell width.
    h = options.grid_spacing_m
    increments = 0.5 * (values[1:] + values[:-1]) * np.diff(position_m)
    primitive = np.concatenate([[0.0], np.cumsum(increments)])
    edges = np.concatenate([grid_m - 0.5 * h, [grid_m[-1] + 0.5 * h]]) if grid_m.size else grid_m
    index = np.clip(np.searchsorted(position_m, edges, side="right") - 1, 0, position_m.size - 2)
    fraction = edges - position_m[index]
    slope = (values[index + 1] - values[index]) / (position_m[index + 1] - position_m[index])
    at_edges = primitive[index] + fraction * (values[index] + 0.5 * slope * fraction)
    return np.diff(at_edges) / h


@dataclass(frozen=True)
class _SegmentGrid:
    segment: MovingSegment
    grid_j: np.ndarray  # integer grid indices, increasing milepost
    values: np.ndarray  # at grid_j
    speed: np.ndarray
    zero_initial_velocity: bool


def _grid_samples(
    segment: MovingSegment,
    axle_milepost_m: np.ndarray,
    values: np.ndarray,
    speed: np.ndarray,
    options: ChainOptions,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    position = axle_milepost_m[segment.start : segment.stop]
    vals = values
    spd = speed[segment.start : segment.stop]
    if segment.direction < 0:
        position, vals, spd = position[::-1], vals[::-1], spd[::-1]
    j0, j1 = _grid_range(position[0], position[-1], options)
    grid_j = np.arange(j0, j1 + 1)
    if grid_j.size == 0:
        return grid_j, np.empty(0), np.empty(0)
    grid_m = options.grid_origin_m + grid_j * options.grid_spacing_m
    return grid_j, _to_grid(position, vals, grid_m, options), _to_grid(position, spd, grid_m, options)


def _assemble_grid(
    pieces: list[_SegmentGrid],
    time_s: np.ndarray,
    options: ChainOptions,
    notes: list[str],
) -> GriddedDisplacement:
    h = options.grid_spacing_m
    pieces = [p for p in pieces if p.grid_j.size]
    if not pieces:
        empty = np.empty(0)
        return GriddedDisplacement(empty, empty, empty, np.empty(0, dtype=int), (), h, notes)
    j_min = min(int(p.grid_j[0]) for p in pieces)
    j_max = max(int(p.grid_j[-1]) for p in pieces)
    count = j_max - j_min + 1
    milepost = options.grid_origin_m + np.arange(j_min, j_max + 1) * h
    displacement = np.full(count, np.nan)
    speed = np.full(count, np.nan)
    segment_id = np.full(count, -1, dtype=int)
    segments = []
    for piece in pieces:
        local = piece.grid_j - j_min
        if np.any(segment_id[local] >= 0):
            notes.append(f"segment {piece.segment.segment_id} overlaps an earlier segment on the grid (the track was passed twice)")
        displacement[local] = piece.values
        speed[local] = piece.speed
        segment_id[local] = piece.segment.segment_id
        order = slice(None) if piece.segment.direction > 0 else slice(None, None, -1)
        segments.append(
            GridSegment(
                segment_id=piece.segment.segment_id,
                index=local[order].copy(),
                direction=piece.segment.direction,
                values=piece.values[order].copy(),
                speed_m_per_s=piece.speed[order].copy(),
                start_time_s=float(time_s[piece.segment.start]),
                end_time_s=float(time_s[piece.segment.stop - 1]),
                zero_initial_velocity=piece.zero_initial_velocity,
            )
        )
    return GriddedDisplacement(milepost, displacement, speed, segment_id, tuple(segments), h, notes)


def _axle_milepost(milepost_m: np.ndarray, segment: MovingSegment, offset_along_travel_m: float) -> np.ndarray:
    return milepost_m + segment.direction * offset_along_travel_m


def axle_offset_along_travel_m(axle: int, wheelbase_m: float) -> float:
    """Where axle ``axle`` (1 = leading) sits relative to the leading axle along the direction of travel [m].

    0 for axle 1, ``-wheelbase_m`` for axle 2: the trailing axle passes each
    point ``wheelbase_m`` later in distance.
    """
    return -(int(axle) - 1) * float(wheelbase_m)


def axle_box_displacement(
    time_s: np.ndarray,
    acceleration_m_per_s2: np.ndarray,
    milepost_m: np.ndarray,
    speed_m_per_s: np.ndarray,
    options: ChainOptions | None = None,
    *,
    offset_along_travel_m: float = 0.0,
) -> GriddedDisplacement:
    """Stages a-c for one channel: segments, double integration, milepost grid.

    Parameters
    ----------
    time_s
        Sample times [s], strictly increasing.
    acceleration_m_per_s2
        Vertical axle-box acceleration [m/s^2], positive up; NaN samples are
        left out (they split segments).
    milepost_m
        Milepost of the leading axle at each sample [m].
    speed_m_per_s
        Speed at each sample [m/s].
    options
        Chain options.
    offset_along_travel_m
        Where this axle sits relative to the leading axle, along the
        direction of travel [m] (:func:`axle_offset_along_travel_m`).

    Returns
    -------
    GriddedDisplacement
        X1 on the grid, with the per-segment pieces in travel order.
    """
    options = options or ChainOptions()
    time_s = _as_1d("time_s", time_s)
    acceleration = _as_1d("acceleration_m_per_s2", acceleration_m_per_s2, time_s.size)
    milepost_m = _as_1d("milepost_m", milepost_m, time_s.size)
    speed = np.abs(_as_1d("speed_m_per_s", speed_m_per_s, time_s.size))
    segments, notes = moving_segments(time_s, milepost_m, speed, options, valid=np.isfinite(acceleration))
    pieces = []
    for segment in segments:
        window = slice(segment.start, segment.stop)
        impose = _impose_zero_velocity(segment, options)
        result = integrate_acceleration(
            time_s[window], acceleration[window], options.baseline_degree, zero_initial_velocity=impose
        )
        grid_j, values, grid_speed = _grid_samples(
            segment, _axle_milepost(milepost_m, segment, offset_along_travel_m), result.displacement, speed, options
        )
        pieces.append(_SegmentGrid(segment, grid_j, values, grid_speed, impose))
    return _assemble_grid(pieces, time_s, options, notes)


def crop(gridded: GriddedDisplacement, start_m: float, end_m: float) -> GriddedDisplacement:
    """The part of a gridded channel with ``start_m <= milepost <= end_m`` (e.g. a surveyed stretch).

    Segments keep their travel order; segments left empty are dropped. The
    correction of a cropped channel differs from the crop of a corrected one
    near the cut (new FFT windows; P(k) refers to the window start).
    """
    if not start_m <= end_m:
        raise ValueError(f"crop needs start_m <= end_m, got {start_m}, {end_m}")
    keep = (gridded.milepost_m >= start_m) & (gridded.milepost_m <= end_m)
    where = np.flatnonzero(keep)
    first = int(where[0]) if where.size else 0
    segments = []
    for segment in gridded.segments:
        inside = keep[segment.index]
        if not np.any(inside):
            continue
        segments.append(
            GridSegment(
                segment_id=segment.segment_id,
                index=segment.index[inside] - first,
                direction=segment.direction,
                values=segment.values[inside],
                speed_m_per_s=segment.speed_m_per_s[inside],
                start_time_s=segment.start_time_s,
                end_time_s=segment.end_time_s,
                zero_initial_velocity=segment.zero_initial_velocity,
            )
        )
    return GriddedDisplacement(
        milepost_m=gridded.milepost_m[keep],
        displacement_m=gridded.displacement_m[keep],
        speed_m_per_s=gridded.speed_m_per_s[keep],
        segment_id=gridded.segment_id[keep],
        segments=tuple(segments),
        grid_spacing_m=gridded.grid_spacing_m,
        notes=list(gridded.notes) + [f"cropped to {start_m:g}-{end_m:g} m"],
    )


# ----------------------------------------------------------------------------
# d. wavenumber-domain correction


def _bridge(first: float, last: float, count: int) -> np.ndarray:
    """Raised cosine from ``last`` back to ``first`` over ``count`` samples (exclusive ends)."""
    if count <= 0:
        return np.empty(0)
    u = np.arange(1, count + 1) / (count + 1)
    return last + (first - last) * 0.5 * (1.0 - np.cos(np.pi * u))


def _closed_fft_input(values: np.ndarray, padding_samples: int) -> np.ndarray:
    total = scipy.fft.next_fast_len(values.size + padding_samples, real=True)
    return np.concatenate([values, _bridge(values[0], values[-1], total - values.size)])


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
    """Inverse FFT of a window's corrected spectrum, bridge discarded [m] (travel order)."""
    return np.fft.irfft(corrected_spectrum, n=window.sample_count)[: window.index.size]


def assemble_windows(gridded: GriddedDisplacement, windows: Sequence[SpectralWindow], values: Sequence[np.ndarray]) -> np.ndarray:
    """Weighted sum of window values on the grid of ``gridded`` (NaN where none)."""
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
    """
    if isinstance(correction, FilterParameters):
        return lambda spectrum, k, speed: correct_spectrum(spectrum, k, speed, correction, vehicle, smoothing_width_rad_per_m)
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
    """
    options = options or ChainOptions()
    if options.mode != "spatial":
        raise ValueError("correct_displacement works on the milepost grid (mode='spatial'); mode='paper' corrects in time: use paper_profile")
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
    """
    options = options or ChainOptions()
    time_s = _as_1d("time_s", time_s)
    acceleration = _as_1d("acceleration_m_per_s2", acceleration_m_per_s2, time_s.size)
    milepost_m = _as_1d("milepost_m", milepost_m, time_s.size)
    speed = np.abs(_as_1d("speed_m_per_s", speed_m_per_s, time_s.size))
    segments, notes = moving_segments(time_s, milepost_m, speed, options, valid=np.isfinite(acceleration))
    if options.window_length_m is not None:
        notes.append("mode='paper' transforms whole segments; window_length_m ignored")
    pieces = []
    for segment in segments:
        window = slice(segment.start, segment.stop)
        t = time_s[window]
        steps = np.diff(t)
        if not np.allclose(steps, steps[0], rtol=1e-6, atol=0.0):
            raise ValueError("mode='paper' needs uniformly sampled time_s")
        impose = _impose_zero_velocity(segment, options)
        result = integrate_acceleration(t, acceleration[window], options.baseline_degree, zero_initial_velocity=impose)
        mean_speed = float(np.mean(speed[window]))
        padding_samples = int(np.ceil(options.padding_m / mean_speed / steps[0]))
        signal = _closed_fft_input(result.displacement, padding_samples)
        omega = 2.0 * np.pi * np.fft.rfftfreq(signal.size, d=float(np.mean(steps)))
        corrected = correct_spectrum(
            np.fft.rfft(signal), omega / mean_speed, mean_speed, filter_parameters, vehicle, options.smoothing_width_rad_per_m
        )
        profile_time = np.fft.irfft(corrected, n=signal.size)[: t.size]
        grid_j, values, grid_speed = _grid_samples(
            segment, _axle_milepost(milepost_m, segment, offset_along_travel_m), profile_time, speed, options
        )
        pieces.append(_SegmentGrid(segment, grid_j, values, grid_speed, impose))
    return _assemble_grid(pieces, time_s, options, notes)


def mean_speed_h1_error(
    speed_m_per_s: np.ndarray,
    vehicle: VehicleParameters,
    shortest_m: float = 3.0,
    longest_m: float = 150.0,
) -> float:
    """Largest ``|H1(v k) / H1(v_mean k) - 1|`` over the speeds of a window and k in a band.

    The cost of evaluating H1 at the window's mean speed (stage d), as a
    relative error of the profile spectrum [-].
    """
    speed = np.abs(np.asarray(speed_m_per_s, dtype=float))
    speed = speed[np.isfinite(speed)]
    if speed.size == 0:
        return float("nan")
    mean = float(np.mean(speed))
    k = 2.0 * np.pi / np.geomspace(shortest_m, longest_m, 200)
    probe = np.unique(np.quantile(speed, np.linspace(0.0, 1.0, 9)))
    reference = h1(mean * k, vehicle)
    return float(max(np.max(np.abs(h1(v * k, vehicle) / reference - 1.0)) for v in probe))


# ----------------------------------------------------------------------------
# e. both rails, stitching and fusion


@dataclass(frozen=True)
class _Spec:
    name: str
    axle: int
    rail: str


def _normalise_specs(specs: Iterable[Any]) -> list[_Spec]:
    out = []
    for spec in specs:
        if isinstance(spec, tuple):
            if len(spec) != 3:
                raise ValueError(f"a channel tuple must be (name, axle, rail), got {spec!r}")
            name, axle, rail = spec
        else:
            try:
                name, axle, rail = spec.name, spec.axle, spec.rail
            except AttributeError:
                raise ValueError(f"a channel spec needs name, axle and rail, got {spec!r}") from None
        if int(axle) < 1:
            raise ValueError(f"channel {name!r}: axle must be >= 1, got {axle}")
        out.append(_Spec(str(name), int(axle), str(rail)))
    names = [s.name for s in out]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ValueError(f"channel(s) listed twice: {', '.join(duplicates)}")
    return out


def _place(values: np.ndarray, source_start_j: int, target_start_j: int, target_size: int) -> np.ndarray:
    out = np.full(target_size, np.nan)
    offset = source_start_j - target_start_j
    out[offset : offset + values.size] = values
    return out


def rail_profiles(
    time_s: np.ndarray,
    channels: Mapping[str, np.ndarray],
    specs: Sequence[ChannelLike] | Sequence[tuple[str, int, str]],
    milepost_m: np.ndarray,
    speed_m_per_s: np.ndarray,
    filters: Mapping[str, "FilterParameters | SpectrumOperator"],
    vehicle: VehicleParameters,
    options: ChainOptions | None = None,
) -> ProfileResult:
    """The whole chain for every rail: accelerations to profiles on one grid.

    Parameters
    ----------
    time_s
        Sample times [s].
    channels
        Acceleration per channel name [m/s^2], positive up.
    specs
        Where each channel sits: objects with ``name``, ``axle`` (1 =
        leading) and ``rail``, or ``(name, axle, rail)`` tuples.
    milepost_m
        Milepost of the leading axle at each sample [m].
    speed_m_per_s
        Speed at each sample [m/s].
    filters
        Filter and phase parameters per rail, or per rail a
        :data:`SpectrumOperator` of another model variant (spatial mode).
    vehicle
        Quarter-bogie parameters (``wheelbase_m`` places the trailing axle).
    options
        Chain options.

    Returns
    -------
    ProfileResult
    """
    options = options or ChainOptions()
    spec_list = _normalise_specs(specs)
    time_s = _as_1d("time_s", time_s)
    milepost_m = _as_1d("milepost_m", milepost_m, time_s.size)
    speed = _as_1d("speed_m_per_s", speed_m_per_s, time_s.size)
    rails = sorted({s.rail for s in spec_list})
    for rail in rails:
        if rail not in filters:
            hint = did_you_mean(rail, filters) or f"; filters are given for: {', '.join(filters) or 'none'}"
            raise ValueError(f"no filter parameters for rail {rail!r}{hint}")
    notes: list[str] = []
    for name in channels:
        if name not in {s.name for s in spec_list}:
            notes.append(f"channel {name} is not in the channel list and was ignored")
    per_channel_grid, per_channel_profile, gridded_x1 = _channel_profiles(
        time_s, channels, spec_list, milepost_m, speed, filters, vehicle, options, notes
    )
    usable = {name: value for name, value in per_channel_profile.items() if value[1].size}
    if usable:
        j_min = min(start for start, _ in usable.values())
        j_max = max(start + values.size - 1 for start, values in usable.values())
    else:
        j_min, j_max = 0, -1
        notes.append("no moving segment with data: the profiles are empty")
    size = j_max - j_min + 1
    grid = options.grid_origin_m + np.arange(j_min, j_max + 1) * options.grid_spacing_m
    per_channel = {name: _place(values, start, j_min, size) for name, (start, values) in usable.items()}
    speeds = [
        _place(per_channel_grid[name].speed_m_per_s, start, j_min, size) for name, (start, _) in usable.items()
    ]
    grid_speed = _nanmean(speeds, size)
    z_m: dict[str, np.ndarray] = {}
    axle_count: dict[str, np.ndarray] = {}
    for rail in rails:
        rail_specs = sorted((s for s in spec_list if s.rail == rail), key=lambda s: s.axle)
        z_m[rail], axle_count[rail] = _rail_profile(rail, rail_specs, per_channel, size, options.fuse_axles, notes)
    return ProfileResult(grid, z_m, notes, per_channel, axle_count, gridded_x1, grid_speed)


def _channel_profiles(
    time_s: np.ndarray,
    channels: Mapping[str, np.ndarray],
    spec_list: list[Any],
    milepost_m: np.ndarray,
    speed: np.ndarray,
    filters: Mapping[str, Any],
    vehicle: VehicleParameters,
    options: ChainOptions,
    notes: list[str],
) -> tuple[dict[str, GriddedDisplacement], dict[str, tuple[int, np.ndarray]], dict[str, GriddedDisplacement]]:
    """Each channel's corrected profile on its own part of the grid (start index, values); notes appended.

    Returns the gridded result per channel, (grid start index, profile) per
    channel, and X1 per channel (spatial mode).
    """
    per_channel_grid: dict[str, GriddedDisplacement] = {}
    per_channel_profile: dict[str, tuple[int, np.ndarray]] = {}
    gridded_x1: dict[str, GriddedDisplacement] = {}
    segment_notes_done = False
    for spec in spec_list:
        data = channels.get(spec.name)
        if data is None:
            notes.append(f"channel {spec.name} ({spec.rail} rail, axle {spec.axle}) is missing")
            continue
        data = _as_1d(f"channel {spec.name}", data, time_s.size)
        if not np.any(np.isfinite(data)):
            notes.append(f"channel {spec.name} ({spec.rail} rail, axle {spec.axle}) has no finite sample: treated as missing")
            continue
        offset = axle_offset_along_travel_m(spec.axle, vehicle.wheelbase_m)
        if options.mode == "spatial":
            gridded = axle_box_displacement(time_s, data, milepost_m, speed, options, offset_along_travel_m=offset)
            profile = correct_displacement(gridded, filters[spec.rail], vehicle, options) if gridded.milepost_m.size else gridded.displacement_m
            gridded_x1[spec.name] = gridded
        else:
            if not isinstance(filters[spec.rail], FilterParameters):
                raise ValueError("mode='paper' corrects in time with the paper's L(k), P(k): it needs FilterParameters, not another variant")
            gridded = paper_profile(time_s, data, milepost_m, speed, filters[spec.rail], vehicle, options, offset_along_travel_m=offset)
            profile = gridded.displacement_m
        per_channel_grid[spec.name] = gridded
        per_channel_profile[spec.name] = (gridded.grid_start_index(options.grid_origin_m), profile)
        if not segment_notes_done:
            notes.extend(gridded.notes)
            notes.extend(_segment_notes(gridded, vehicle))
            segment_notes_done = True
    return per_channel_grid, per_channel_profile, gridded_x1


def _rail_profile(
    rail: str, rail_specs: list[Any], per_channel: Mapping[str, np.ndarray], size: int, fuse_axles: bool, notes: list[str]
) -> tuple[np.ndarray, np.ndarray]:
    """One rail's profile on the common grid and how many axles cover each point; notes appended.

    Fused: the mean of the rail's axles where several cover a point.
    Otherwise the leading axle's (the next one when it is missing).
    """
    present = [s for s in rail_specs if s.name in per_channel]
    absent = [s for s in rail_specs if s.name not in per_channel]
    if not present:
        notes.append(f"{rail} rail: no usable channel; its profile is empty")
        return np.full(size, np.nan), np.zeros(size, dtype=int)
    if fuse_axles:
        arrays = [per_channel[s.name] for s in present]
        used = ", ".join(f"axle {s.axle}" for s in present)
        if absent:
            notes.append(f"{rail} rail: {', '.join(s.name for s in absent)} missing; profile from {used} only")
        elif len(present) > 1:
            notes.append(f"{rail} rail: {used} fused (mean where both cover a point; one axle alone near the ends)")
        return _nanmean(arrays, size), np.isfinite(np.vstack(arrays)).sum(axis=0)
    chosen = present[0]
    z = per_channel[chosen.name].copy()
    if chosen is not rail_specs[0]:
        notes.append(f"{rail} rail: leading channel {rail_specs[0].name} missing; profile from axle {chosen.axle} ({chosen.name})")
    else:
        notes.append(f"{rail} rail: leading axle alone ({chosen.name})")
    return z, np.isfinite(z).astype(int)


def _nanmean(arrays: list[np.ndarray], size: int) -> np.ndarray:
    """Mean of the finite values at each point; NaN where none (no warning)."""
    if not arrays:
        return np.full(size, np.nan)
    stack = np.vstack(arrays)
    finite = np.isfinite(stack)
    count = finite.sum(axis=0)
    total = np.where(finite, stack, 0.0).sum(axis=0)
    out = np.full(size, np.nan)
    out[count > 0] = total[count > 0] / count[count > 0]
    return out


def _segment_notes(gridded: GriddedDisplacement, vehicle: VehicleParameters) -> list[str]:
    notes = []
    for segment in gridded.segments:
        speed = segment.speed_m_per_s
        length = segment.index.size * gridded.grid_spacing_m
        direction = "increasing" if segment.direction > 0 else "decreasing"
        notes.append(
            f"segment {segment.segment_id}: t = {segment.start_time_s:.2f}-{segment.end_time_s:.2f} s, "
            f"{length:.0f} m, mileposts {direction}, speed {3.6 * speed.min():.1f}-{3.6 * speed.max():.1f} km/h "
            f"(mean {3.6 * speed.mean():.1f}); H1 at the mean speed costs up to "
            f"{100 * mean_speed_h1_error(speed, vehicle):.1f} % in 3-150 m"
            + ("; zero initial velocity imposed" if segment.zero_initial_velocity else "")
        )
    return notes
