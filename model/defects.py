"""Vertical track defects by N.R.V. 7-3-5.5 and the spectral amplitude of eqs. (14)-(15).

N.R.V. 7-3-5.5 (Renfe, 1983; Table 1 of the paper) knows two kinds of
vertical defect: a *difference* is the deviation of the rail from its
design level, ``|z(s)| > 25 mm``; a *variation* is the change of level over
a 3 m base, ``|z(s) - z(s - 3 m)| > 8 mm`` below 120 km/h and 6 mm at and
above. The limits are data (``data/standards/nrv_7-3-5-5.yaml``), loaded by
the caller and passed as :class:`NrvLimits`.

Conventions
-----------
- The profile is on a uniform, increasing milepost grid, in mm, NaN where
  unknown (NaN breaks exceedance runs).
- Every contiguous run of grid points beyond the limit is one defect;
  ``merge_gap_m`` optionally joins runs separated by less than that gap.
  ``start_m`` / ``end_m`` are the first and last exceeding grid points,
  ``peak_milepost_m`` the point of largest ``|value|`` and ``value_mm`` the
  signed value there.
- A variation is placed at the centre of its 3 m chord:
  ``d(c) = z(c + 1.5 m) - z(c - 1.5 m)`` is the paper's ``z(s) - z(s - 3 m)``
  with ``s = c + 1.5 m``, so a short dip's variation sits on the dip's flank,
  not 1.5 m after it.
- Wavelength class (EN 13848-1, :mod:`trackcal.model.bands`): the band (D1 3-25 m,
  D2 25-70 m, D3 70-150 m) whose band-passed component contributes most to
  the peak, in the peak's direction, of the signal that defines the defect
  (``z`` for a difference, ``d`` for a variation), computed with
  :func:`trackcal.model.bands.bandpass` on the finite stretch within 300 m (twice the
  longest class wavelength) of the peak; ``None`` when
  no band contributes in that direction (e.g. a difference due to a level
  offset longer than 150 m).
- Dominant wavelength: the wavelength in 3-150 m contributing most per unit
  of log-wavelength to the peak value: each bin's contribution
  ``Re(Z_k e^{i k s_peak})``, weighted by k and taken in the peak's
  direction, of the profile seen through a Hann window of half-width 150 m
  centred on the peak (so that distant features do not interfere). For a
  sinusoid this is its wavelength; for a cosine dip of length L it is about
  1.18 L (the maximum of ``sin(pi u) / (1 - u^2)``, ``u = k L / 2 pi``).

References
----------
.. [1] Mantenimiento de Infraestructuras Renfe, N.R.V. 7-3-5.5, Calificacion
   de via. Nivelacion longitudinal. Madrid, 1983 (Table 1 of [2]).
.. [2] Real et al., Journal of Vibroengineering, Table 1, section 6, eqs. (14)-(15).
.. [3] EN 13848-1:2019, wavelength ranges D1, D2, D3.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Literal, Mapping

import numpy as np

from trackcal.model.bands import EN13848_BANDS, bandpass
from trackcal.model.masks import true_runs
from trackcal.model.names import reject_unknown

__all__ = [
    "NrvLimits",
    "LevelLimits",
    "Defect",
    "find_defects",
    "find_level_defects",
    "variation",
    "spectral_amplitude",
    "classify_peak",
]

Kind = Literal["difference", "variation", "level_d1"]


@dataclass(frozen=True)
class NrvLimits:
    """Limits of N.R.V. 7-3-5.5 for vertical geometry.

    Attributes
    ----------
    difference_mm
        Largest allowed ``|z|`` [mm].
    variation_below_120_mm
        Largest allowed variation below the speed threshold [mm].
    variation_at_or_above_120_mm
        Largest allowed variation at and above the speed threshold [mm].
    variation_base_m
        Base of the variation [m].
    speed_threshold_km_per_h
        Line speed separating the two variation limits [km/h].
    """

    difference_mm: float = 25.0
    variation_below_120_mm: float = 8.0
    variation_at_or_above_120_mm: float = 6.0
    variation_base_m: float = 3.0
    speed_threshold_km_per_h: float = 120.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"NRV limit {f.name} must be positive and finite, got {value!r}")

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> "NrvLimits":
        """From a mapping (e.g. the ``limits`` block of the YAML); unknown keys suggest the right name.

        Parameters
        ----------
        values : mapping of str to float
            Attribute name -> value in the unit of its name; names not given keep their defaults.

        Returns
        -------
        NrvLimits
            The limits, each checked positive and finite.
        """
        reject_unknown(values, tuple(f.name for f in fields(cls)), "NRV limit")
        return cls(**{name: float(value) for name, value in values.items()})

    def variation_limit_mm(self, line_speed_km_per_h: float) -> float:
        """8 mm below the threshold speed, 6 mm at and above (default limits).

        Parameters
        ----------
        line_speed_km_per_h : float
            Line speed [km/h].

        Returns
        -------
        float
            The variation limit that applies [mm].
        """
        if line_speed_km_per_h >= self.speed_threshold_km_per_h:
            return self.variation_at_or_above_120_mm
        return self.variation_below_120_mm


@dataclass(frozen=True)
class LevelLimits:
    """EN 13848-5 limits of the longitudinal level in D1 (isolated defects, mean to peak) for one speed class.

    Attributes
    ----------
    alert_limit_mm, intervention_limit_mm, immediate_action_limit_mm
        The three limits of ``|D1 level|`` [mm] (``data/standards/en_13848-5_longitudinal_level.yaml``).
    speed_class
        The class they belong to, as text (for instance ``"80 < V <= 120 km/h"``).
    """

    alert_limit_mm: float
    intervention_limit_mm: float
    immediate_action_limit_mm: float
    speed_class: str = ""

    def __post_init__(self) -> None:
        values = (self.alert_limit_mm, self.intervention_limit_mm, self.immediate_action_limit_mm)
        if not all(np.isfinite(v) and v > 0 for v in values):
            raise ValueError(f"EN 13848-5 limits must be positive and finite, got {values}")
        if not values[0] <= values[1] <= values[2]:
            raise ValueError(
                f"EN 13848-5 limits must grow from alert to intervention to immediate action, got {values}"
            )

    def named(self) -> dict[str, float]:
        """``{"alert": ..., "intervention": ..., "immediate_action": ...}`` [mm].

        Returns
        -------
        dict of str to float
            The three limits by their short names [mm], from the least to the most severe.
        """
        return {
            "alert": self.alert_limit_mm,
            "intervention": self.intervention_limit_mm,
            "immediate_action": self.immediate_action_limit_mm,
        }


@dataclass(frozen=True)
class Defect:
    """One NRV exceedance.

    Attributes
    ----------
    rail
        'left' or 'right'.
    kind
        'difference' or 'variation' (NRV 7-3-5.5), or 'level_d1' (EN 13848-5, :func:`find_level_defects`).
    start_m, end_m
        First and last exceeding grid point [m] (chord centres for a variation).
    peak_milepost_m
        Where ``|value|`` is largest [m].
    value_mm
        Signed value at the peak [mm]: ``z`` for a difference, ``z(c + b/2) - z(c - b/2)`` for a variation.
    limit_mm
        The limit exceeded [mm].
    wavelength_class
        'D1', 'D2', 'D3' or None (see the module notes).
    dominant_wavelength_m
        Wavelength contributing most to the peak [m], None if not determinable.
    """

    rail: str
    kind: Kind
    start_m: float
    end_m: float
    peak_milepost_m: float
    value_mm: float
    limit_mm: float
    wavelength_class: str | None
    dominant_wavelength_m: float | None


def _check_grid(milepost_m: np.ndarray, values: np.ndarray) -> float:
    milepost_m = np.asarray(milepost_m, dtype=float)
    if milepost_m.ndim != 1 or np.shape(values) != milepost_m.shape:
        raise ValueError(
            f"milepost_m and the profile must be 1-D of equal length, got {milepost_m.shape} and {np.shape(values)}"
        )
    if milepost_m.size < 2:
        raise ValueError("the profile needs at least 2 grid points")
    steps = np.diff(milepost_m)
    spacing = float(np.mean(steps))
    if not (spacing > 0 and np.allclose(steps, spacing, rtol=1e-6, atol=1e-9)):
        raise ValueError("milepost_m must be a uniform, increasing grid")
    return spacing


def variation(milepost_m: np.ndarray, z: np.ndarray, base_m: float = 3.0) -> np.ndarray:
    """``d(c) = z(c + base/2) - z(c - base/2)`` at every grid point [unit of z].

    Values between grid points are linearly interpolated (exact grid points
    when ``base_m / 2`` is a multiple of the spacing); NaN where either end
    is NaN or off the grid.

    Parameters
    ----------
    milepost_m : numpy.ndarray
        (n,) uniform, increasing grid [m].
    z : numpy.ndarray
        (n,) profile, any unit (mm in :func:`find_defects`), NaN where unknown.
    base_m : float
        Chord length b [m].

    Returns
    -------
    numpy.ndarray
        (n,) variation at each chord centre, unit of ``z``.
    """
    z = np.asarray(z, dtype=float)
    spacing = _check_grid(milepost_m, z)
    half = 0.5 * base_m / spacing  # in grid steps
    index = np.arange(z.size, dtype=float)
    return _shifted(z, index + half) - _shifted(z, index - half)


def _shifted(z: np.ndarray, position: np.ndarray) -> np.ndarray:
    """z at fractional grid positions, linear; NaN off the grid or next to NaN."""
    out = np.full(position.size, np.nan)
    tolerance = 1e-9
    inside = (position >= -tolerance) & (position <= z.size - 1 + tolerance)
    p = np.clip(position[inside], 0.0, z.size - 1)
    low = np.minimum(np.floor(p).astype(int), z.size - 2)
    fraction = p - low
    below, above = z[low], z[low + 1]
    # Exact grid points must not pick up a NaN neighbour through a zero weight.
    out[inside] = np.where(
        fraction < tolerance,
        below,
        np.where(fraction > 1 - tolerance, above, (1 - fraction) * below + fraction * above),
    )
    return out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """The runs of ``mask`` as (first, last) indices, both inside."""
    return [(start, stop - 1) for start, stop in true_runs(mask)]


def _merge(runs: list[tuple[int, int]], gap_samples: float) -> list[tuple[int, int]]:
    merged: list[tuple[int, int]] = []
    for start, end in runs:
        if merged and start - merged[-1][1] - 1 <= gap_samples:
            merged[-1] = (merged[-1][0], end)
        else:
            merged.append((start, end))
    return merged


def _finite_stretch(values: np.ndarray, index: int) -> tuple[int, int]:
    gaps = np.flatnonzero(~np.isfinite(values))
    before, after = gaps[gaps < index], gaps[gaps > index]
    start = int(before[-1]) + 1 if before.size else 0
    end = int(after[0]) - 1 if after.size else values.size - 1
    return start, end


def classify_peak(values: np.ndarray, spacing_m: float, index: int) -> tuple[str | None, float | None]:
    """EN 13848 class and dominant wavelength of the peak at ``values[index]``.

    Works on the finite stretch containing ``index``, within 300 m of it. See the module notes.

    Parameters
    ----------
    values : numpy.ndarray
        (n,) the signal defining the defect on a uniform grid (profile or variation), any unit, NaN allowed.
    spacing_m : float
        Grid spacing [m].
    index : int
        Grid index of the peak.

    Returns
    -------
    (wavelength_class, dominant_wavelength_m)
        ``'D1'``, ``'D2'``, ``'D3'`` or None, and the dominant wavelength [m] or None (fewer than 8 finite
        points around the peak give both None).
    """
    start, end = _finite_stretch(values, index)
    # Local: within two of the longest class wavelengths of the peak.
    reach = int(np.ceil(2 * EN13848_BANDS["D3"].longest_m / spacing_m))
    start, end = max(start, index - reach), min(end, index + reach)
    piece = np.asarray(values[start : end + 1], dtype=float)
    if piece.size < 8:
        return None, None
    local = index - start
    sign = 1.0 if piece[local] >= 0 else -1.0
    contributions = {}
    for name in ("D1", "D2", "D3"):
        contributions[name] = sign * bandpass(piece, spacing_m, EN13848_BANDS[name])[local]
    best = max(contributions, key=lambda name: contributions[name])
    wavelength_class = best if contributions[best] > 0 else None
    return wavelength_class, _dominant_wavelength(piece, spacing_m, local, sign)


def _dominant_wavelength(piece: np.ndarray, spacing_m: float, local: int, sign: float) -> float | None:
    """Wavelength of largest contribution per log-wavelength to the peak at ``piece[local]``.

    The stretch is seen through a Hann window of half-width 150 m (the
    longest class wavelength) centred on the peak, so that features farther
    away do not interfere; zero-padded for a fine k grid.
    """
    half_width_m = EN13848_BANDS["D3"].longest_m
    reach = int(np.ceil(half_width_m / spacing_m))
    low, high = max(0, local - reach), min(piece.size, local + reach + 1)
    piece, local = piece[low:high], local - low
    offset_m = (np.arange(piece.size) - local) * spacing_m
    window = np.where(np.abs(offset_m) < half_width_m, np.cos(0.5 * np.pi * offset_m / half_width_m) ** 2, 0.0)
    mean = np.sum(window * piece) / np.sum(window)
    weighted = window * (piece - mean)
    count = 1 << int(np.ceil(np.log2(max(8 * piece.size, int(16 * half_width_m / spacing_m)))))
    spectrum = np.fft.rfft(weighted, n=count)
    k = 2 * np.pi * np.fft.rfftfreq(count, d=spacing_m)
    # Each bin's share of the value at the peak, in the peak's direction.
    per_bin = sign * np.real(spectrum * np.exp(1j * k * local * spacing_m))
    wavelength = 2 * np.pi / np.maximum(k, 1e-300)
    in_band = (k > 0) & (wavelength >= EN13848_BANDS["D1"].shortest_m) & (wavelength < EN13848_BANDS["D3"].longest_m)
    density = np.where(in_band, per_bin * k, -np.inf)
    best = int(np.argmax(density))
    return float(wavelength[best]) if in_band[best] and density[best] > 0 else None


def _defects_of(
    signal: np.ndarray,
    milepost_m: np.ndarray,
    spacing_m: float,
    limit_mm: float,
    rail: str,
    kind: Kind,
    merge_gap_m: float,
) -> list[Defect]:
    magnitude = np.abs(signal)
    exceeding = np.isfinite(magnitude) & (magnitude > limit_mm)
    defects = []
    for start, end in _merge(_runs(exceeding), merge_gap_m / spacing_m):
        run = np.arange(start, end + 1)
        run = run[np.isfinite(magnitude[run])]
        peak = int(run[np.argmax(magnitude[run])])
        wavelength_class, dominant = classify_peak(signal, spacing_m, peak)
        defects.append(
            Defect(
                rail=rail,
                kind=kind,
                start_m=float(milepost_m[start]),
                end_m=float(milepost_m[end]),
                peak_milepost_m=float(milepost_m[peak]),
                value_mm=float(signal[peak]),
                limit_mm=float(limit_mm),
                wavelength_class=wavelength_class,
                dominant_wavelength_m=dominant,
            )
        )
    return defects


def find_defects(
    milepost_m: np.ndarray,
    z_mm: np.ndarray,
    rail: str,
    limits: NrvLimits,
    line_speed_km_per_h: float,
    *,
    merge_gap_m: float = 0.0,
) -> list[Defect]:
    """Differences and variations of one rail by N.R.V. 7-3-5.5.

    Parameters
    ----------
    milepost_m
        Uniform, increasing grid [m].
    z_mm
        Rail profile [mm], positive up, NaN where unknown.
    rail
        Name of the rail, copied into each defect.
    limits
        The limits (:meth:`NrvLimits.from_dict` of the YAML's ``limits``).
    line_speed_km_per_h
        Line speed, which selects the variation limit [km/h].
    merge_gap_m
        Exceedance runs separated by at most this gap are one defect [m]
        (0: only contiguous runs).

    Returns
    -------
    list[Defect]
        Differences, then variations, each in milepost order.
    """
    z = np.asarray(z_mm, dtype=float)
    milepost_m = np.asarray(milepost_m, dtype=float)
    spacing = _check_grid(milepost_m, z)
    if not merge_gap_m >= 0:
        raise ValueError(f"merge_gap_m must be >= 0, got {merge_gap_m}")
    if not np.isfinite(line_speed_km_per_h):
        raise ValueError(f"line_speed_km_per_h must be finite, got {line_speed_km_per_h}")
    defects = _defects_of(z, milepost_m, spacing, limits.difference_mm, rail, "difference", merge_gap_m)
    d = variation(milepost_m, z, limits.variation_base_m)
    defects += _defects_of(
        d, milepost_m, spacing, limits.variation_limit_mm(line_speed_km_per_h), rail, "variation", merge_gap_m
    )
    return defects


def find_level_defects(
    milepost_m: np.ndarray, z_mm: np.ndarray, rail: str, limits: LevelLimits, *, merge_gap_m: float = 0.0
) -> list[Defect]:
    """Isolated defects of the longitudinal level by EN 13848-5: ``|D1 level|`` beyond the alert limit.

    The profile is filtered to D1 (3-25 m, :func:`trackcal.model.bands.bandpass`, zero phase) and every
    run of grid points beyond ``limits.alert_limit_mm`` is one defect of kind ``"level_d1"`` (mean-to-peak
    value signed at its peak, as for :func:`find_defects`). The profile must be finite (take a stretch
    without NaN).

    Parameters
    ----------
    milepost_m : numpy.ndarray
        (n,) uniform, increasing grid [m].
    z_mm : numpy.ndarray
        (n,) rail profile [mm], positive up, finite.
    rail : str
        Name of the rail, copied into each defect.
    limits : LevelLimits
        The EN 13848-5 limits of the line's speed class; the alert limit is the threshold.
    merge_gap_m : float
        Exceedance runs separated by at most this gap are one defect [m] (0: only contiguous runs).

    Returns
    -------
    list of Defect
        The D1 level defects in milepost order, ``value_mm`` the band-passed level at the peak [mm].
    """
    z = np.asarray(z_mm, dtype=float)
    milepost_m = np.asarray(milepost_m, dtype=float)
    spacing = _check_grid(milepost_m, z)
    if not np.all(np.isfinite(z)):
        raise ValueError("find_level_defects needs a finite profile (take a stretch without NaN)")
    level = bandpass(z, spacing, EN13848_BANDS["D1"])
    return _defects_of(level, milepost_m, spacing, limits.alert_limit_mm, rail, "level_d1", merge_gap_m)  # type: ignore[arg-type]


def spectral_amplitude(
    milepost_m: np.ndarray,
    z: np.ndarray,
    *,
    detrend: Literal["mean", "linear", "none"] = "mean",
    window: Literal["none", "hann"] = "none",
) -> tuple[np.ndarray, np.ndarray]:
    """Amplitude against wavelength, eqs. (14)-(15) of the paper.

    ``A_k = sqrt(a_k^2 + b_k^2)`` from the DFT coefficients, normalised so
    that a sinusoid ``A cos(k s + phi)`` with a whole number of periods in
    the record comes out as ``A`` at its wavelength: ``A_k = 2 |Z_k| / n``
    (``|Z_k| / n`` at the Nyquist bin); with the Hann window ``n`` is
    replaced by ``sum(w)`` (coherent gain). ``lambda_k = 2 pi / k``.

    Parameters
    ----------
    milepost_m
        Uniform, increasing grid [m].
    z
        Profile, finite [any unit].
    detrend
        Remove the mean, a least-squares line, or nothing, first.
    window
        'none' (the paper) or 'hann' (less leakage between bins).

    Returns
    -------
    (wavelength_m, amplitude)
        For k > 0, in increasing k (decreasing wavelength); amplitude in the unit of z.
    """
    z = np.asarray(z, dtype=float)
    spacing = _check_grid(milepost_m, z)
    if not np.all(np.isfinite(z)):
        raise ValueError("spectral_amplitude needs a finite profile (take a stretch without NaN)")
    if detrend == "mean":
        z = z - z.mean()
    elif detrend == "linear":
        s = np.asarray(milepost_m, dtype=float)
        z = z - np.polyval(np.polyfit(s - s[0], z, 1), s - s[0])
    elif detrend != "none":
        raise ValueError(f"detrend must be 'mean', 'linear' or 'none', got {detrend!r}")
    n = z.size
    if window == "hann":
        taper = np.hanning(n)
    elif window == "none":
        taper = np.ones(n)
    else:
        raise ValueError(f"window must be 'none' or 'hann', got {window!r}")
    spectrum = np.fft.rfft(z * taper)
    amplitude = 2.0 * np.abs(spectrum) / np.sum(taper)
    if n % 2 == 0:
        amplitude[-1] *= 0.5
    k = 2 * np.pi * np.fft.rfftfreq(n, d=spacing)
    return 2 * np.pi / k[1:], amplitude[1:]
