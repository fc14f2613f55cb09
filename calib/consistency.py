"""The passes' mutual consistency over the whole line: what calibrates the sensor without a survey.

Passes over the same track at other speeds see the same rail profile (it
acts in wavenumber) through the same sensor chain (it acts in Hz, at
``omega = v k``). A chain whose sensor part is right turns every pass into
the same profile; a wrong corner frequency turns each pass into a
different one, because it distorts each at other wavelengths. So the
differences between the passes' corrected profiles constrain the sensor's
frequency response at every wavelength along their whole common length,
kilometres where the trolley covers 156.5 m, with no survey at all. They
cannot fix the absolute gain (it scales every pass alike) nor an offset
common to every pass: the survey does that.

This module cuts the passes' axle-box displacements X1 into blocks of
common track (:func:`consistency_blocks`): a block is a milepost window
that every pass in it covers at a near-constant speed, within one moving
segment, with each pass's X1 tapered alike, transformed in the pass's own
travel coordinate (so that time and the FFT run the same way, as in the
processing) and registered to the block's first pass on the short
wavelengths (:func:`register_lag_m`). The calibration problem
(:func:`trackcal.calib.pooling.joint`) then compares
the passes' model spectra on each block, turned to the milepost direction.

Pure array functions and small dataclasses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Sequence

import numpy as np

from trackcal.calib.windows import band_bins, margin_taper, without_line
from trackcal.model.ops import NUMPY

__all__ = [
    "PassDisplacement",
    "BlockPass",
    "ConsistencyBlock",
    "DEFAULT_BLOCK_LENGTH_M",
    "DEFAULT_REGISTRATION_BAND_M",
    "DEFAULT_MAX_SPEED_VARIATION",
    "DEFAULT_MIN_SPEED_M_PER_S",
    "consistency_blocks",
    "register_lag_m",
    "block_windows",
]

#: Length of a block [m]: long enough for 70 m waves (2 bins and more), short enough
#: that a pass's speed is near-constant on it (omega = v k with one v per block).
DEFAULT_BLOCK_LENGTH_M = 300.0
#: Wavelengths [m] on which passes are registered to one another: short, so that the
#: sensor's phase (a lead near its corner, far below these frequencies) hardly moves them.
DEFAULT_REGISTRATION_BAND_M = (3.0, 12.0)
#: A pass whose speed varies by more than this share (std / mean) on a block is left out there.
DEFAULT_MAX_SPEED_VARIATION = 0.08
#: ... and below this mean speed [m/s] (stops and starts: omega = v k does not hold).
DEFAULT_MIN_SPEED_M_PER_S = 3.0
#: Tapered share of a block at each end (raised cosine).
TAPER_SHARE = 0.1


@dataclass(frozen=True)
class PassDisplacement:
    """One pass's axle-box displacement X1 of one rail on a uniform, increasing milepost grid.

    Attributes
    ----------
    name
        The pass (run) name.
    milepost_m
        Uniform increasing grid [m].
    displacement_m
        X1 [m] (NaN where the pass gives none).
    speed_m_per_s
        Speed per sample [m/s].
    segment_id
        Moving segment per sample (-1: none).
    direction
        +1 if the pass travels towards growing mileposts, -1 if not.
    """

    name: str
    milepost_m: np.ndarray
    displacement_m: np.ndarray
    speed_m_per_s: np.ndarray
    segment_id: np.ndarray
    direction: int


@dataclass(frozen=True)
class BlockPass:
    """A pass on a block: its band spectrum in its own travel coordinate and its registration.

    Attributes
    ----------
    pass_index
        Index of the pass in the list given to :func:`consistency_blocks`.
    spectrum
        rfft of the tapered X1 on the block, band bins, in the pass's travel
        coordinate [m * samples].
    speed_m_per_s
        Mean speed on the block [m/s].
    direction
        +1 or -1 (see :class:`PassDisplacement`).
    lag_m
        Where the pass's X1 lies against the block's first pass's [m of
        milepost]: its spectrum is moved back by it before comparing.
    """

    pass_index: int
    spectrum: np.ndarray
    speed_m_per_s: float
    direction: int
    lag_m: float


@dataclass(frozen=True)
class ConsistencyBlock:
    """A milepost window of common track and the passes over it.

    Attributes
    ----------
    window_m
        ``(start, end)`` [m of milepost].
    size
        Samples in the window.
    spacing_m
        Grid spacing [m].
    wavenumber_rad_per_m, bin_weight
        The band bins' k [rad/m] and one-sided weights.
    passes
        The :class:`BlockPass` of each pass on the block (two or more).
    """

    window_m: tuple[float, float]
    size: int
    spacing_m: float
    wavenumber_rad_per_m: np.ndarray
    bin_weight: np.ndarray
    passes: tuple[BlockPass, ...] = field(default_factory=tuple)

    @property
    def length_m(self) -> float:
        """Length of the block [m]."""
        return self.size * self.spacing_m


def block_windows(start_m: float, end_m: float, block_length_m: float) -> list[tuple[float, float]]:
    """Equal, adjacent windows of about ``block_length_m`` [m] over ``[start_m, end_m)``.

    Parameters
    ----------
    start_m, end_m : float
        The span to cover [m of milepost].
    block_length_m : float
        Wanted length of a window [m].

    Returns
    -------
    list of tuple of float
        ``(start, end)`` of each window [m], in order; empty when the span is shorter than half a block.
    """
    length = end_m - start_m
    if length < 0.5 * block_length_m:
        return []
    count = max(1, int(round(length / block_length_m)))
    edges = np.linspace(start_m, end_m, count + 1)
    return [(float(a), float(b)) for a, b in zip(edges[:-1], edges[1:])]


def register_lag_m(
    reference: np.ndarray,
    other: np.ndarray,
    spacing_m: float,
    band_m: tuple[float, float] = DEFAULT_REGISTRATION_BAND_M,
    max_lag_m: float = 8.0,
) -> tuple[float, float]:
    """Where ``other`` lies against ``reference`` [m], and the correlation there.

    Both on one grid; band-limited to ``band_m`` (circular, on their
    tapered copies); the lag maximises the cross-correlation within
    ``max_lag_m``, refined between samples by a parabola. A positive lag
    means ``other`` shows a feature ``lag`` metres further than
    ``reference`` does.

    Parameters
    ----------
    reference, other : numpy.ndarray
        (n,) signals on one uniform grid, same unit (tapered X1 [m]).
    spacing_m : float
        Grid spacing [m].
    band_m : tuple of float
        ``(shortest, longest)`` wavelength the correlation is taken on [m].
    max_lag_m : float
        Largest lag searched either way [m].

    Returns
    -------
    lag_m : float
        The lag [m].
    correlation : float
        The normalised band-limited cross-correlation at the best whole-sample lag [-], in [-1, 1].
    """
    n = reference.size
    k = 2.0 * np.pi * np.fft.rfftfreq(n, d=spacing_m)
    keep = (k >= 2.0 * np.pi / band_m[1]) & (k <= 2.0 * np.pi / band_m[0])
    a = np.fft.rfft(reference) * keep
    b = np.fft.rfft(other) * keep
    correlation = np.fft.irfft(np.conj(a) * b, n=n)
    scale = math.sqrt(float(np.sum(np.abs(a) ** 2) * np.sum(np.abs(b) ** 2))) * 2.0 / n
    reach = min(int(round(max_lag_m / spacing_m)), n // 2 - 1)
    lags = np.arange(-reach, reach + 1)
    values = correlation[lags % n]
    best = int(np.argmax(values))
    shift = 0.0
    if 0 < best < values.size - 1:
        left, centre, right = values[best - 1], values[best], values[best + 1]
        curvature = left - 2.0 * centre + right
        if curvature < 0:
            shift = 0.5 * (left - right) / curvature
    r = float(values[best] / scale) if scale > 0 else 0.0
    return float((lags[best] + shift) * spacing_m), r


def _common_grid(passes: Sequence[PassDisplacement]) -> tuple[float, float]:
    spacing = float(passes[0].milepost_m[1] - passes[0].milepost_m[0])
    for item in passes[1:]:
        other = float(item.milepost_m[1] - item.milepost_m[0])
        if abs(other - spacing) > 1e-9 * max(spacing, 1.0):
            raise ValueError(f"pass {item.name}: grid spacing {other} m differs from the first pass's {spacing} m")
        phase = (float(item.milepost_m[0]) - float(passes[0].milepost_m[0])) / spacing
        if abs(phase - round(phase)) > 1e-6:
            raise ValueError(f"pass {item.name}: its grid is not the first pass's grid shifted by whole samples")
    return spacing, float(passes[0].milepost_m[0])


def _pass_on_window(item: PassDisplacement, origin: float, spacing: float, first: int, size: int):
    """X1, speed and segment of a pass on grid samples
    ``first .. first + size`` of the common grid (None if not all there)."""
    offset = int(round((float(item.milepost_m[0]) - origin) / spacing))
    start = first - offset
    if start < 0 or start + size > item.milepost_m.size:
        return None
    window = slice(start, start + size)
    return item.displacement_m[window], item.speed_m_per_s[window], item.segment_id[window]


def consistency_blocks(
    passes: Sequence[PassDisplacement],
    *,
    band_m: tuple[float, float],
    block_length_m: float = DEFAULT_BLOCK_LENGTH_M,
    registration_band_m: tuple[float, float] = DEFAULT_REGISTRATION_BAND_M,
    max_speed_variation: float = DEFAULT_MAX_SPEED_VARIATION,
    min_speed_m_per_s: float = DEFAULT_MIN_SPEED_M_PER_S,
    min_registration_r: float = 0.5,
) -> list[ConsistencyBlock]:
    """The blocks of common track of two or more passes (see the module docstring).

    Parameters
    ----------
    passes
        The passes of one rail, on one grid (shifted by whole samples).
    band_m
        Wavelengths compared [m] (the calibration's band).
    block_length_m
        Length of a block [m].
    registration_band_m
        Wavelengths on which passes are registered [m].
    max_speed_variation, min_speed_m_per_s
        A pass is left out of a block where its speed varies more (std /
        mean) or is lower: there omega = v k with one v does not hold.
    min_registration_r
        A pass whose registration correlation with the block's first pass
        is lower is left out of the block (another track, or no signal).

    Returns
    -------
    list of ConsistencyBlock
        Blocks with at least two passes, in milepost order.
    """
    if len(passes) < 2:
        return []
    spacing, origin = _common_grid(passes)
    starts = [float(p.milepost_m[0]) for p in passes]
    ends = [float(p.milepost_m[-1]) + spacing for p in passes]
    blocks = []
    for window in block_windows(min(starts), max(ends), block_length_m):
        first = int(round((window[0] - origin) / spacing))
        size = int(round((window[1] - window[0]) / spacing))
        if size < 32:
            continue
        try:
            bins, weight, k = band_bins(size, spacing, band_m)
        except ValueError:
            continue
        taper = margin_taper(size, int(TAPER_SHARE * size), int(TAPER_SHARE * size))
        members = []
        for index, item in enumerate(passes):
            cut = _pass_on_window(item, origin, spacing, first, size)
            if cut is None:
                continue
            x1, speed, segment = cut
            if not np.all(np.isfinite(x1)) or np.unique(segment).size != 1 or segment[0] < 0:
                continue
            mean_speed = float(np.mean(speed))
            if not mean_speed >= min_speed_m_per_s or float(np.std(speed)) > max_speed_variation * mean_speed:
                continue
            members.append((index, without_line(x1) * taper, mean_speed, int(item.direction)))
        if len(members) < 2:
            continue
        reference = members[0][1]
        block_passes = []
        for index, x1, speed, direction in members:
            lag, r = (0.0, 1.0) if x1 is reference else register_lag_m(reference, x1, spacing, registration_band_m)
            if r < min_registration_r:
                continue
            # the spectrum in the pass's own travel coordinate: reversed for a pass towards falling mileposts
            travel = x1 if direction == 1 else x1[::-1]
            block_passes.append(BlockPass(index, np.fft.rfft(travel)[bins], speed, direction, lag))
        if len(block_passes) < 2:
            continue
        blocks.append(
            ConsistencyBlock(
                (float(origin + first * spacing), float(origin + (first + size) * spacing)),
                size,
                spacing,
                k,
                weight,
                tuple(block_passes),
            )
        )
    return blocks


#: Weight of a metre of consistency against a metre of survey (each pass on a block
#: counts like a pass over the survey, times this).
DEFAULT_CONSISTENCY_WEIGHT = 1.0


@dataclass(frozen=True)
class LineConsistency:
    """The consistency term of a joint calibration problem: arrays over every (block, pass, band bin).

    For a block ``b`` with passes ``p`` the model spectrum of each pass
    (:meth:`trackcal.calib.variants.Variant.forward` at the pass's speed, in
    its travel coordinate) is turned to the milepost direction (a pass
    towards falling mileposts: conjugated and moved by one sample) and
    moved back by its registration lag: ``N_p``. Its deviation from the
    block's mean over the passes, ``d_p = N_p - mean_q N_q``, is what a
    wrong sensor leaves. The term of the block is

    ``weight * (n_b P_b / n_survey) * MS_0 * sum_j s_j (sum_p w_j |d_pj|^2) / (sum_p w_j |N_pj|^2)``

    with ``n_b`` the block's samples, ``P_b`` its passes, ``n_survey`` the
    survey's misfit samples (so that a pass's metre on a block counts like
    a metre of survey, times ``weight``), ``w_j`` the one-sided bin weights,
    ``MS_0`` the block's mean square band power [mm^2] at the start values
    and ``s_j`` bin ``j``'s share of the block's power there (fixed): a
    relative misfit per bin, blind to the gain (the survey fixes it) and to
    a corner that merely amplifies every pass alike, scaled to mm^2.

    Each bin is normalised by its own power, not by the block's: with one
    normaliser for the block, a chain that turned down the bins where the
    passes disagree most (the long waves, where a slow pass's sensor noise
    is amplified most) lowered the term without being any truer, and the
    fitted chain read D2 low. Per bin, turning a bin down scales its
    disagreement and its power alike; the fixed shares keep each bin's
    weight what its signal gave it at the start.

    Attributes
    ----------
    blocks
        The :class:`ConsistencyBlock` behind it.
    weight
        ``weight`` above.
    wavenumber_rad_per_m, spectrum, speed_m_per_s
        Per entry (block, pass, bin): k [rad/m], the pass's X1 spectrum in
        its travel coordinate, its speed [m/s].
    conjugate
        Per entry: True for a pass towards falling mileposts.
    phase_rad
        Per entry: the turn to the milepost frame and the registration, ``k (spacing + lag)`` or ``k lag``.
    bin_weight
        Per entry: ``w_j``.
    entry_block, entry_pass
        Per entry: its block and its pass's position within the block.
    block_scale
        Per block: ``weight * n_b P_b / n_survey * MS_0``.
    block_norm
        Per block: ``1e6 / (N_b^2 P_b)`` (band spectrum power to mean square [mm^2]).
    bin_share
        Per entry: ``s_j`` of its block and bin (1 / bins until :meth:`with_reference` sets it).
    """

    blocks: tuple[ConsistencyBlock, ...]
    weight: float
    wavenumber_rad_per_m: np.ndarray
    spectrum: np.ndarray
    speed_m_per_s: np.ndarray
    conjugate: np.ndarray
    phase_rad: np.ndarray
    bin_weight: np.ndarray
    entry_block: np.ndarray
    entry_pass: np.ndarray
    block_scale: np.ndarray
    block_norm: np.ndarray
    bin_share: np.ndarray

    @classmethod
    def from_blocks(
        cls,
        blocks: Sequence[ConsistencyBlock],
        *,
        survey_samples: int,
        weight: float = DEFAULT_CONSISTENCY_WEIGHT,
    ) -> "LineConsistency":
        """Flatten ``blocks``; ``block_scale`` still lacks ``MS_0`` (set by :meth:`with_reference`).

        Parameters
        ----------
        blocks : sequence of ConsistencyBlock
            The blocks of common track (at least one).
        survey_samples : int
            Misfit samples of the survey windows, ``n_survey`` in the class docstring.
        weight : float
            Weight of a metre of consistency against a metre of survey (> 0).

        Returns
        -------
        LineConsistency
            The term with one entry per (block, pass, band bin).
        """
        if not blocks:
            raise ValueError("no block of common track: the passes share no stretch at a near-constant speed")
        if not (math.isfinite(weight) and weight > 0):
            raise ValueError(f"consistency weight must be positive, got {weight}")
        k, spectrum, speed, conjugate, phase, w, entry_block, entry_pass, scale, norm, share = ([] for _ in range(11))
        for number, block in enumerate(blocks):
            count = len(block.passes)
            for position, item in enumerate(block.passes):
                size = block.wavenumber_rad_per_m.size
                k.append(block.wavenumber_rad_per_m)
                spectrum.append(item.spectrum)
                speed.append(np.full(size, item.speed_m_per_s))
                conjugate.append(np.full(size, item.direction == -1))
                turn = block.spacing_m if item.direction == -1 else 0.0
                phase.append(block.wavenumber_rad_per_m * (turn + item.lag_m))
                w.append(block.bin_weight)
                entry_block.append(np.full(size, number))
                entry_pass.append(np.full(size, position))
                share.append(np.full(size, 1.0 / size))
            scale.append(weight * block.size * count / max(int(survey_samples), 1))
            norm.append(1e6 / (block.size**2 * count))
        return cls(
            tuple(blocks),
            float(weight),
            np.concatenate(k),
            np.concatenate(spectrum),
            np.concatenate(speed),
            np.concatenate(conjugate),
            np.concatenate(phase),
            np.concatenate(w),
            np.concatenate(entry_block),
            np.concatenate(entry_pass),
            np.asarray(scale, dtype=float),
            np.asarray(norm, dtype=float),
            np.concatenate(share),
        )

    def with_reference(self, values, variant, vehicle, width) -> "LineConsistency":
        """The same term with ``MS_0`` and the bin shares ``s_j`` of each block taken at ``values`` (the start).

        Parameters
        ----------
        values : mapping of str to float or CasADi expression
            Physical parameter values of the variant by name (with ``k1_N_per_m`` and ``c2_N_s_per_m``).
        variant : Variant
            The model variant (its ``forward``).
        vehicle : VehicleParameters
            Quarter-bogie.
        width : float or None
            Smoothing width of L and P [rad/m] (paper variant).

        Returns
        -------
        LineConsistency
            A copy with ``block_scale`` multiplied by each block's mean square band power at ``values`` [mm^2] and
            ``bin_share`` each bin's share of it.
        """
        re, im = self._milepost_spectra(values, variant, vehicle, width, NUMPY)
        entry_power = self.bin_weight * (re**2 + im**2)
        power = np.bincount(self.entry_block, entry_power, minlength=self.block_norm.size)
        reference = self.block_norm * power
        share = np.empty_like(entry_power)
        for number, block in enumerate(self.blocks):
            index = np.flatnonzero(self.entry_block == number)
            size = block.wavenumber_rad_per_m.size
            per_bin = entry_power[index].reshape(len(block.passes), size).sum(axis=0)
            total = per_bin.sum()
            share[index] = np.tile(per_bin / total if total > 0 else np.full(size, 1.0 / size), len(block.passes))
        return replace(self, block_scale=self.block_scale * np.where(reference > 0, reference, 1.0), bin_share=share)

    def reregistered(
        self,
        values,
        variant,
        vehicle,
        width,
        *,
        band_m: tuple[float, float] = DEFAULT_REGISTRATION_BAND_M,
        max_lag_m: float = 8.0,
        step_m: float = 0.01,
    ) -> "LineConsistency":
        """The same blocks with each pass registered again, on its profile corrected with ``values``.

        The first registration (:func:`consistency_blocks`) compares raw X1,
        whose sensor phase differs between speeds (a lead near the corner):
        the corrected profiles are free of it as far as ``values`` are right.
        The lag maximises the band-limited cross-correlation with the
        block's first pass (evaluated from the band bins on a ``step_m``
        grid); the block's reference power ``MS_0`` is kept.

        Parameters
        ----------
        values : mapping of str to float or CasADi expression
            Physical parameter values of the variant by name (with ``k1_N_per_m`` and ``c2_N_s_per_m``).
        variant : Variant
            The model variant (its ``forward``).
        vehicle : VehicleParameters
            Quarter-bogie.
        width : float or None
            Smoothing width of L and P [rad/m] (paper variant).
        band_m : tuple of float
            ``(shortest, longest)`` wavelength of the registration [m].
        max_lag_m : float
            Largest lag searched either way [m].
        step_m : float
            Step of the lags tried [m].

        Returns
        -------
        LineConsistency
            A copy with new lags in its blocks' passes and in ``phase_rad``.
        """
        re, im = self._milepost_spectra(values, variant, vehicle, width, NUMPY, registered=False)
        spectra = re + 1j * im
        lags = np.arange(-max_lag_m, max_lag_m + 0.5 * step_m, step_m)
        phase = self.phase_rad.copy()
        blocks = []
        for number, block in enumerate(self.blocks):
            size = block.wavenumber_rad_per_m.size
            k = block.wavenumber_rad_per_m
            keep = (k >= 2.0 * np.pi / band_m[1]) & (k <= 2.0 * np.pi / band_m[0])
            index = np.flatnonzero(self.entry_block == number)
            reference = spectra[index[:size]]
            turn = np.exp(1j * np.outer(lags, k[keep]))
            new_passes = []
            for position, item in enumerate(block.passes):
                rows = index[position * size : (position + 1) * size]
                lag = 0.0
                if position > 0:
                    scores = (turn @ (block.bin_weight[keep] * np.conj(reference[keep]) * spectra[rows][keep])).real
                    lag = float(lags[int(np.argmax(scores))])
                turn_back = block.spacing_m if item.direction == -1 else 0.0
                phase[rows] = k * (turn_back + lag)
                new_passes.append(replace(item, lag_m=lag))
            blocks.append(replace(block, passes=tuple(new_passes)))
        return replace(self, blocks=tuple(blocks), phase_rad=phase)

    def _milepost_spectra(self, values, variant, vehicle, width, ops, registered: bool = True):
        spectrum = self.spectrum
        if ops is NUMPY:
            x_re, x_im, k, speed = spectrum.real, spectrum.imag, self.wavenumber_rad_per_m, self.speed_m_per_s
            phase = self.phase_rad if registered else self._turn_phase()
            sign, c, s = np.where(self.conjugate, -1.0, 1.0), np.cos(phase), np.sin(phase)
        else:
            import casadi as ca  # CasADi only where the CasADi model is built

            x_re, x_im = ca.DM(spectrum.real), ca.DM(spectrum.imag)
            k, speed = ca.DM(self.wavenumber_rad_per_m), ca.DM(self.speed_m_per_s)
            sign = ca.DM(np.where(self.conjugate, -1.0, 1.0))
            c, s = ca.DM(np.cos(self.phase_rad)), ca.DM(np.sin(self.phase_rad))
        re, im = variant.forward(x_re, x_im, k, speed, values, vehicle, width, ops)
        im = sign * im
        return re * c - im * s, re * s + im * c

    def _turn_phase(self) -> np.ndarray:
        """The phase of the turn to the milepost frame alone (no registration)."""
        spacing = np.array([b.spacing_m for b in self.blocks])[self.entry_block]
        return np.where(self.conjugate, self.wavenumber_rad_per_m * spacing, 0.0)

    def residuals(self, values, variant, vehicle, width, ops) -> Any:
        """Residuals whose squares sum to the consistency term (numpy or CasADi, as ``ops``).

        Parameters
        ----------
        values : mapping of str to float or CasADi expression
            Physical parameter values of the variant by name (with ``k1_N_per_m`` and ``c2_N_s_per_m``).
        variant : Variant
            The model variant (its ``forward``).
        vehicle : VehicleParameters
            Quarter-bogie.
        width : float or None
            Smoothing width of L and P [rad/m] (paper variant).
        ops : Ops
            Array backend.

        Returns
        -------
        numpy.ndarray or CasADi expression
            Per block the real then imaginary parts of its scaled deviations [mm], blocks in order.
        """
        re, im = self._milepost_spectra(values, variant, vehicle, width, ops)
        numpy = ops is NUMPY
        pieces = []
        for number, block in enumerate(self.blocks):
            index = np.flatnonzero(self.entry_block == number)
            size = block.wavenumber_rad_per_m.size
            count = len(block.passes)
            b_re, b_im = (re[index], im[index]) if numpy else (re[index.tolist()], im[index.tolist()])
            w = np.tile(block.bin_weight, count)
            share = self.bin_share[index]
            if numpy:
                mean_re = b_re.reshape(count, size).mean(axis=0)
                mean_im = b_im.reshape(count, size).mean(axis=0)
                d_re, d_im = b_re - np.tile(mean_re, count), b_im - np.tile(mean_im, count)
                bin_power = (w * (b_re**2 + b_im**2)).reshape(count, size).sum(axis=0)
                factor = np.sqrt(self.block_scale[number] * w * share / np.tile(np.maximum(bin_power, 1e-300), count))
                pieces.append(np.concatenate([factor * d_re, factor * d_im]))
            else:
                import casadi as ca  # CasADi only where the CasADi model is built

                mean_re = sum(b_re[p * size : (p + 1) * size] for p in range(count)) / count
                mean_im = sum(b_im[p * size : (p + 1) * size] for p in range(count)) / count
                d_re = b_re - ca.vertcat(*([mean_re] * count))
                d_im = b_im - ca.vertcat(*([mean_im] * count))
                entry_power = ca.DM(w) * (b_re**2 + b_im**2)
                bin_power = sum(entry_power[p * size : (p + 1) * size] for p in range(count))
                factor = ca.sqrt(ca.DM(self.block_scale[number] * w * share) / ca.vertcat(*([bin_power] * count)))
                pieces.append(ca.vertcat(factor * d_re, factor * d_im))
        if numpy:
            return np.concatenate(pieces)
        import casadi as ca  # CasADi only where the CasADi model is built

        return ca.vertcat(*pieces)

    @property
    def residual_count(self) -> float:
        """Independent real residuals behind the term
        (2 per bin and pass, less one pass per block), times the weight."""
        total = sum(2 * b.wavenumber_rad_per_m.size * (len(b.passes) - 1) for b in self.blocks)
        return self.weight * total

    @property
    def length_m(self) -> float:
        """Metres of common track compared (blocks, each counted once)."""
        return float(sum(b.length_m for b in self.blocks))
