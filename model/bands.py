"""EN 13848 wavelength bands of longitudinal level and a zero-phase band-pass.

References
----------
.. [1] EN 13848-1:2019, Railway applications - Track - Track geometry
   quality - Part 1: Characterisation of track geometry. Wavelength ranges
   D1 3-25 m, D2 25-70 m, D3 70-150 m (longitudinal level).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trackcal.model.names import unknown_name_message

__all__ = ["WavelengthBand", "EN13848_BANDS", "band", "bandpass"]


@dataclass(frozen=True)
class WavelengthBand:
    """A wavelength range ``[shortest_m, longest_m)``.

    Attributes
    ----------
    name : str
        Its name (``"D1"``, ``"D2"``, ...).
    shortest_m, longest_m : float
        Shortest wavelength (included) and longest wavelength (excluded) [m].
    """

    name: str
    shortest_m: float
    longest_m: float

    def __post_init__(self) -> None:
        if not 0 < self.shortest_m < self.longest_m:
            raise ValueError(
                f"band {self.name}: need 0 < shortest_m < longest_m, got {self.shortest_m}, {self.longest_m}"
            )

    def contains(self, wavelength_m: np.ndarray) -> np.ndarray:
        """Which wavelengths lie in the band (shortest included, longest excluded).

        Parameters
        ----------
        wavelength_m : array_like
            Wavelengths [m], any shape.

        Returns
        -------
        numpy.ndarray of bool
            Same shape as ``wavelength_m``; True where ``shortest_m <= wavelength_m < longest_m``.
        """
        wavelength_m = np.asarray(wavelength_m, dtype=float)
        return (wavelength_m >= self.shortest_m) & (wavelength_m < self.longest_m)


EN13848_BANDS: dict[str, WavelengthBand] = {
    "D1": WavelengthBand("D1", 3.0, 25.0),
    "D2": WavelengthBand("D2", 25.0, 70.0),
    "D3": WavelengthBand("D3", 70.0, 150.0),
    "D1+D2": WavelengthBand("D1+D2", 3.0, 70.0),
}


def band(name: str) -> WavelengthBand:
    """The EN 13848 band called ``name`` (D1, D2, D3 or D1+D2).

    Parameters
    ----------
    name : str
        Band name: ``"D1"`` (3-25 m), ``"D2"`` (25-70 m), ``"D3"`` (70-150 m) or ``"D1+D2"`` (3-70 m).

    Returns
    -------
    WavelengthBand
        The band; an unknown name raises ``ValueError`` suggesting the closest known one.
    """
    try:
        return EN13848_BANDS[name]
    except KeyError:
        raise ValueError(unknown_name_message(name, tuple(EN13848_BANDS), "band")) from None


def bandpass(
    profile: np.ndarray, spacing_m: float, wavelength_band: WavelengthBand, taper_fraction: float = 0.0
) -> np.ndarray:
    """Zero-phase ideal band-pass of a profile on a uniform grid.

    The mean is removed and the signal is mirrored (even extension) before
    the FFT so that the ends do not leak a step into the band; bins whose
    wavelength lies in the band are kept, all others set to zero.

    Parameters
    ----------
    profile
        Values on a uniform grid (1-D), NaN not allowed.
    spacing_m
        Grid spacing [m].
    wavelength_band
        Band to keep.
    taper_fraction
        Optional raised-cosine transition, as a fraction of each edge
        wavenumber (0 gives the ideal brick-wall filter).

    Returns
    -------
    numpy.ndarray
        The filtered profile, same length and unit as ``profile``, mean removed.
    """
    profile = np.asarray(profile, dtype=float)
    if profile.ndim != 1 or profile.size < 4:
        raise ValueError("bandpass needs a 1-D profile of at least 4 samples")
    if not np.all(np.isfinite(profile)):
        raise ValueError("bandpass: profile contains NaN or infinite values")
    n = profile.size
    mirrored = np.concatenate([profile - profile.mean(), (profile - profile.mean())[::-1]])
    k = 2 * np.pi * np.fft.rfftfreq(mirrored.size, d=spacing_m)
    k_low = 2 * np.pi / wavelength_band.longest_m
    k_high = 2 * np.pi / wavelength_band.shortest_m
    weight = ((k >= k_low) & (k <= k_high)).astype(float)
    if taper_fraction > 0:
        weight = _taper(k, k_low, k_high, taper_fraction)
    filtered = np.fft.irfft(np.fft.rfft(mirrored) * weight, n=mirrored.size)
    return filtered[:n]


def _taper(k: np.ndarray, k_low: float, k_high: float, fraction: float) -> np.ndarray:
    weight = np.zeros_like(k)
    low_start, low_end = k_low * (1 - fraction), k_low * (1 + fraction)
    high_start, high_end = k_high * (1 - fraction), k_high * (1 + fraction)
    inside = (k >= low_end) & (k <= high_start)
    weight[inside] = 1.0
    rising = (k > low_start) & (k < low_end)
    weight[rising] = 0.5 - 0.5 * np.cos(np.pi * (k[rising] - low_start) / (low_end - low_start))
    falling = (k > high_start) & (k < high_end)
    weight[falling] = 0.5 + 0.5 * np.cos(np.pi * (k[falling] - high_start) / (high_end - high_start))
    return weight
