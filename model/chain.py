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
   windows (:func:`trackcal.model.correction.spectral_windows`,
   :func:`~trackcal.model.correction.window_values`,
   :func:`~trackcal.model.correction.assemble_windows`).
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
   Where the speed varies (a start from rest, a stop, braking to rest) the
   default ``mode='auto'`` takes ``mode='local_speed'`` instead
   (:mod:`trackcal.model.local_speed`, ``docs/variable-speed.md``): the
   sensor's corners and H1 inverted in time, L, P and the band limits in
   space, segments joined at their standstills.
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

Where each stage lives: the options and the data passed between stages in
:mod:`trackcal.model.chain_types`; a in :mod:`trackcal.model.moving_segments`;
b and c in :mod:`trackcal.model.gridding`; d in
:mod:`trackcal.model.correction`; e here (:func:`rail_profiles`, the whole
chain on both rails).

Conventions: numpy's DFT throughout (see :mod:`trackcal.model.spectral`); positive
displacement is up; ``milepost_m`` is the milepost of the leading axle
(axle 1) at each sample.

References
----------
.. [1] Real et al., Journal of Vibroengineering, sections 5.1-5.3, eqs. (2)-(13).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from trackcal.model.chain_types import ChainOptions, ChannelLike, GriddedDisplacement, ProfileResult
from trackcal.model.correction import SpectrumOperator, correct_displacement, mean_speed_h1_error, paper_profile
from trackcal.model.gridding import axle_box_displacement, axle_offset_along_travel_m
from trackcal.model.local_speed import (
    SplitCorrection,
    describe_channel,
    correct_integrated,
    integrate_segments,
    speed_varies,
    split_filter,
)
from trackcal.model.moving_segments import as_1d
from trackcal.model.names import did_you_mean
from trackcal.model.parameters import FilterParameters, VehicleParameters

__all__ = ["rail_profiles"]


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
    time_s = as_1d("time_s", time_s)
    milepost_m = as_1d("milepost_m", milepost_m, time_s.size)
    speed = as_1d("speed_m_per_s", speed_m_per_s, time_s.size)
    rails = sorted({s.rail for s in spec_list})
    for rail in rails:
        if rail not in filters:
            hint = did_you_mean(rail, filters) or f"; filters are given for: {', '.join(filters) or 'none'}"
            raise ValueError(f"no filter parameters for rail {rail!r}{hint}")
    notes: list[str] = []
    for name in channels:
        if name not in {s.name for s in spec_list}:
            notes.append(f"channel {name} is not in the channel list and was ignored")
    if options.mode == "auto":
        varies, why = speed_varies(time_s, speed, options)
        mode = "local_speed" if varies else "spatial"
        notes.append(f"chain: mode {mode} ({why}; mode='auto')")
        options = dataclasses.replace(options, mode=mode)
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
    speeds = [_place(per_channel_grid[name].speed_m_per_s, start, j_min, size) for name, (start, _) in usable.items()]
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
        data = as_1d(f"channel {spec.name}", data, time_s.size)
        if not np.any(np.isfinite(data)):
            notes.append(
                f"channel {spec.name} ({spec.rail} rail, axle {spec.axle}) has no finite sample: treated as missing"
            )
            continue
        offset = axle_offset_along_travel_m(spec.axle, vehicle.wheelbase_m)
        split = _split(filters[spec.rail], vehicle, options) if options.mode == "local_speed" else None
        if split is not None:
            integrated = integrate_segments(time_s, data, milepost_m, speed, options, offset_along_travel_m=offset)
            gridded = correct_integrated(integrated, split)
            profile = gridded.displacement_m
            gridded_x1[spec.name] = axle_box_displacement(
                time_s, data, milepost_m, speed, options, offset_along_travel_m=offset
            )
            if not segment_notes_done:
                notes.append(f"{spec.rail} rail: local-speed chain ({split.description})")
                notes.extend(describe_channel(integrated))
        elif options.mode in ("spatial", "local_speed"):
            if options.mode == "local_speed" and not segment_notes_done:
                notes.append(
                    f"{spec.rail} rail: its correction cannot be split into time and space parts: mode 'spatial' used"
                )
            gridded = axle_box_displacement(time_s, data, milepost_m, speed, options, offset_along_travel_m=offset)
            profile = (
                correct_displacement(gridded, filters[spec.rail], vehicle, options)
                if gridded.milepost_m.size
                else gridded.displacement_m
            )
            gridded_x1[spec.name] = gridded
        else:
            if not isinstance(filters[spec.rail], FilterParameters):
                raise ValueError(
                    "mode='paper' corrects in time with the paper's L(k), P(k): "
                    "it needs FilterParameters, not another variant"
                )
            gridded = paper_profile(
                time_s, data, milepost_m, speed, filters[spec.rail], vehicle, options, offset_along_travel_m=offset
            )
            profile = gridded.displacement_m
        per_channel_grid[spec.name] = gridded
        per_channel_profile[spec.name] = (gridded.grid_start_index(options.grid_origin_m), profile)
        if not segment_notes_done:
            notes.extend(gridded.notes)
            notes.extend(_segment_notes(gridded, vehicle))
            segment_notes_done = True
    return per_channel_grid, per_channel_profile, gridded_x1


def _split(correction: Any, vehicle: VehicleParameters, options: ChainOptions) -> SplitCorrection | None:
    """The correction split into its time and space parts, or None where it cannot be (an opaque operator)."""
    if isinstance(correction, SplitCorrection):
        return correction
    if isinstance(correction, FilterParameters):
        return split_filter(correction, vehicle, options.smoothing_width_rad_per_m)
    return None


def _rail_profile(
    rail: str,
    rail_specs: list[Any],
    per_channel: Mapping[str, np.ndarray],
    size: int,
    fuse_axles: bool,
    notes: list[str],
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
        notes.append(
            f"{rail} rail: leading channel {rail_specs[0].name} missing; "
            f"profile from axle {chosen.axle} ({chosen.name})"
        )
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
