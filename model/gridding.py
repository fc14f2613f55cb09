"""Stages b and c of the signal chain (:mod:`trackcal.model.chain`): a channel's displacement on the milepost grid.

:func:`axle_box_displacement` integrates each moving segment twice in time
(:func:`trackcal.model.integration.integrate_acceleration`) and resamples it
at its axle's mileposts onto the shared grid ``grid_origin_m + j *
grid_spacing_m`` (cell means with ``resampling='average'``);
:func:`crop` cuts a gridded channel to a stretch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trackcal.model.chain_types import ChainOptions, GriddedDisplacement, GridSegment
from trackcal.model.integration import integrate_acceleration
from trackcal.model.moving_segments import MovingSegment, impose_zero_velocity, segmented_channel

__all__ = [
    "SegmentGrid",
    "assemble_grid",
    "axle_box_displacement",
    "axle_milepost",
    "axle_offset_along_travel_m",
    "crop",
    "grid_samples",
]


def _grid_range(lower_m: float, upper_m: float, options: ChainOptions) -> tuple[int, int]:
    """Integer grid indices [j0, j1] whose value is fully supported by [lower, upper]."""
    h, origin = options.grid_spacing_m, options.grid_origin_m
    half = 0.5 * h if options.resampling == "average" else 0.0
    eps = 1e-9 * h
    j0 = int(np.ceil((lower_m + half - origin) / h - eps))
    j1 = int(np.floor((upper_m - half - origin) / h + eps))
    return j0, j1


def _to_grid(
    position_m: np.ndarray, columns: tuple[np.ndarray, ...], grid_m: np.ndarray, options: ChainOptions
) -> list[np.ndarray]:
    """Resample each of ``columns`` at increasing ``position_m`` onto ``grid_m`` (the cells located once for all)."""
    if options.resampling == "linear":
        return [np.interp(grid_m, position_m, values) for values in columns]
    # Cell mean of the piecewise-linear interpolant: the exact integral of the
    # interpolant between cell edges, divided by the cell width.
    h = options.grid_spacing_m
    steps = np.diff(position_m)
    edges = np.concatenate([grid_m - 0.5 * h, [grid_m[-1] + 0.5 * h]]) if grid_m.size else grid_m
    index = np.clip(np.searchsorted(position_m, edges, side="right") - 1, 0, position_m.size - 2)
    fraction = edges - position_m[index]
    width = position_m[index + 1] - position_m[index]
    resampled = []
    for values in columns:
        increments = 0.5 * (values[1:] + values[:-1]) * steps
        primitive = np.concatenate([[0.0], np.cumsum(increments)])
        slope = (values[index + 1] - values[index]) / width
        at_edges = primitive[index] + fraction * (values[index] + 0.5 * slope * fraction)
        resampled.append(np.diff(at_edges) / h)
    return resampled


@dataclass(frozen=True)
class SegmentGrid:
    """One moving segment's values resampled onto the grid, before :func:`assemble_grid` places them.

    Attributes
    ----------
    segment : MovingSegment
        The segment the values come from.
    grid_j : numpy.ndarray
        Integer grid indices covered, increasing milepost.
    values : numpy.ndarray
        Gridded values at ``grid_j`` [m].
    speed : numpy.ndarray
        Gridded speed at ``grid_j`` [m/s].
    zero_initial_velocity : bool
        Whether v(t0) = 0 was imposed in the integration.
    """

    segment: MovingSegment
    grid_j: np.ndarray  # integer grid indices, increasing milepost
    values: np.ndarray  # at grid_j
    speed: np.ndarray
    zero_initial_velocity: bool


def grid_samples(
    segment: MovingSegment,
    axle_milepost_m: np.ndarray,
    values: np.ndarray,
    speed: np.ndarray,
    options: ChainOptions,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One segment's samples resampled onto the grid points they fully support, in increasing milepost.

    Parameters
    ----------
    segment : MovingSegment
        The segment (its sample range and direction).
    axle_milepost_m : numpy.ndarray
        (N,) milepost of this channel's axle at every sample of the run [m] (:func:`axle_milepost`).
    values : numpy.ndarray
        (segment.stop - segment.start,) the quantity to resample at the segment's samples, any unit [m here].
    speed : numpy.ndarray
        (N,) speed at every sample of the run [m/s].
    options : ChainOptions
        Grid origin, spacing and ``resampling`` (``'average'`` cell means or ``'linear'``).

    Returns
    -------
    grid_j, values, speed : numpy.ndarray
        Integer grid indices (increasing), the resampled values (unit of ``values``) and speeds [m/s] there;
        all empty when the segment covers no full cell.
    """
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
    gridded_values, gridded_speed = _to_grid(position, (vals, spd), grid_m, options)
    return grid_j, gridded_values, gridded_speed


def assemble_grid(
    pieces: list[SegmentGrid],
    time_s: np.ndarray,
    options: ChainOptions,
    notes: list[str],
) -> GriddedDisplacement:
    """Place the segments' grid pieces on one grid (a later segment overwrites an earlier one where they overlap).

    Parameters
    ----------
    pieces : list of SegmentGrid
        The segments on the grid, in segment order (empty ones are skipped).
    time_s : numpy.ndarray
        (N,) sample times of the run [s], for each segment's time span.
    options : ChainOptions
        Grid origin and spacing.
    notes : list of str
        Notes so far; a note is appended for each overlap, and the list goes into the result.

    Returns
    -------
    GriddedDisplacement
        Displacement [m] and speed [m/s] on the grid spanning all pieces, NaN between them, and the
        per-segment pieces in travel order.
    """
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
            notes.append(
                f"segment {piece.segment.segment_id} overlaps an earlier "
                f"segment on the grid (the track was passed twice)"
            )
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


def axle_milepost(milepost_m: np.ndarray, segment: MovingSegment, offset_along_travel_m: float) -> np.ndarray:
    """Milepost of an axle at each sample, from the leading axle's and the segment's direction.

    Parameters
    ----------
    milepost_m : numpy.ndarray
        (N,) milepost of the leading axle [m].
    segment : MovingSegment
        The segment, for its direction (+1: mileposts grow along the travel).
    offset_along_travel_m : float
        Where the axle sits relative to the leading axle along the travel [m]
        (:func:`axle_offset_along_travel_m`).

    Returns
    -------
    numpy.ndarray
        (N,) the axle's milepost [m].
    """
    return milepost_m + segment.direction * offset_along_travel_m


def axle_offset_along_travel_m(axle: int, wheelbase_m: float) -> float:
    """Where axle ``axle`` (1 = leading) sits relative to the leading axle along the direction of travel [m].

    0 for axle 1, ``-wheelbase_m`` for axle 2: the trailing axle passes each
    point ``wheelbase_m`` later in distance.

    Parameters
    ----------
    axle : int
        Axle number, 1 = leading.
    wheelbase_m : float
        Axle spacing [m].

    Returns
    -------
    float
        ``-(axle - 1) * wheelbase_m`` [m].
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
    channel = segmented_channel(time_s, acceleration_m_per_s2, milepost_m, speed_m_per_s, options)
    time_s, acceleration, milepost_m, speed = (
        channel.time_s,
        channel.acceleration_m_per_s2,
        channel.milepost_m,
        channel.speed_m_per_s,
    )
    segments, notes = channel.segments, channel.notes
    pieces = []
    for segment in segments:
        window = slice(segment.start, segment.stop)
        impose = impose_zero_velocity(segment, options)
        result = integrate_acceleration(
            time_s[window], acceleration[window], options.baseline_degree, zero_initial_velocity=impose
        )
        grid_j, values, grid_speed = grid_samples(
            segment, axle_milepost(milepost_m, segment, offset_along_travel_m), result.displacement, speed, options
        )
        pieces.append(SegmentGrid(segment, grid_j, values, grid_speed, impose))
    return assemble_grid(pieces, time_s, options, notes)


def crop(gridded: GriddedDisplacement, start_m: float, end_m: float) -> GriddedDisplacement:
    """The part of a gridded channel with ``start_m <= milepost <= end_m`` (e.g. a surveyed stretch).

    Segments keep their travel order; segments left empty are dropped. The
    correction of a cropped channel differs from the crop of a corrected one
    near the cut (new FFT windows; P(k) refers to the window start).

    Parameters
    ----------
    gridded : GriddedDisplacement
        One channel's gridded displacement (or profile) [m] with its per-segment pieces.
    start_m, end_m : float
        Milepost limits, both included [m]; ``start_m <= end_m``.

    Returns
    -------
    GriddedDisplacement
        The cropped channel, segment indices renumbered to its arrays, with a note of the crop.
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
