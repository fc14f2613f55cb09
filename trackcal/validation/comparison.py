"""One rail's inertial profile against its trolley survey: agreement per EN 13848 band and track quality per segment.

Both signals go through :func:`trackcal.model.bands.bandpass` for the bands
D1 3-25 m, D2 25-70 m, D3 70-150 m and D1+D2; track quality is the standard
deviation of the D1 level per 200 m segment (EN 13848-6 style).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from trackcal.model.bands import EN13848_BANDS, WavelengthBand, bandpass
from trackcal.validation.statistics import (
    as_profile,
    finite_or_none,
    finite_pair,
    bland_altman,
    cross_correlation_lag,
    max_abs_error,
    mean_test,
    MeanTest,
    pearson_r,
    rmse,
)

__all__ = [
    "RAW",
    "AgreementStatistics",
    "agreement",
    "SegmentQuality",
    "track_quality_sd",
    "ProfileComparison",
    "compare_profiles",
]


RAW = "raw"
"""Name of the unfiltered entry beside the EN 13848 bands."""


@dataclass(frozen=True)
class AgreementStatistics:
    """Agreement of the two profiles, unfiltered or in one wavelength band.

    Attributes
    ----------
    band
        ``"raw"`` (unfiltered) or the EN 13848 band name (D1, D2, D3, D1+D2).
    shortest_m, longest_m
        Wavelength range of the band [m]; None for ``"raw"``.
    pearson_r
        Pearson correlation [-].
    rmse_mm
        Root-mean-square of inertial - trolley [mm].
    max_abs_error_mm
        Largest absolute difference [mm].
    sd_inertial_mm, sd_trolley_mm
        Standard deviations (ddof=1) [mm].
    sd_ratio
        ``sd_inertial_mm / sd_trolley_mm`` [-] (1 = right amplitude).
    bias_mm, loa_lower_mm, loa_upper_mm
        Bland-Altman bias and 95 % limits of agreement [mm].
    lag_m, lag_correlation, lag_at_search_limit
        Lag of maximum cross-correlation [m] (positive: inertial ahead),
        the correlation at that lag, and whether it hit the search limit.
    """

    band: str
    shortest_m: float | None
    longest_m: float | None
    pearson_r: float
    rmse_mm: float
    max_abs_error_mm: float
    sd_inertial_mm: float
    sd_trolley_mm: float
    sd_ratio: float
    bias_mm: float
    loa_lower_mm: float
    loa_upper_mm: float
    lag_m: float
    lag_correlation: float
    lag_at_search_limit: bool

    def to_json_dict(self) -> dict[str, Any]:
        """Every field by name for JSON, non-finite values as ``None``.

        Returns
        -------
        dict of str to object
            ``band`` first, then the figures in field order (:func:`~trackcal.validation.statistics.finite_or_none`).
        """
        out: dict[str, Any] = {"band": self.band}
        out.update({name: finite_or_none(getattr(self, name)) for name in self.__dataclass_fields__ if name != "band"})
        return out


def agreement(
    inertial_mm: Any,
    trolley_mm: Any,
    spacing_m: float,
    wavelength_band: WavelengthBand | None = None,
    max_lag_m: float = 15.0,
) -> AgreementStatistics:
    """Agreement figures of two profiles on one grid, optionally in one band.

    Parameters
    ----------
    inertial_mm, trolley_mm
        Profiles on the same uniform grid [mm].
    spacing_m
        Grid spacing [m].
    wavelength_band
        Band to compare in (both signals through :func:`trackcal.model.bands.bandpass`),
        or None for the unfiltered profiles.
    max_lag_m
        Search range of the cross-correlation lag [m].

    Returns
    -------
    AgreementStatistics
        r, RMSE, largest error, SDs and their ratio, Bland-Altman bias and limits [mm], and the lag [m].
    """
    x, y = finite_pair(inertial_mm, trolley_mm)
    if wavelength_band is not None:
        x = bandpass(x, spacing_m, wavelength_band)
        y = bandpass(y, spacing_m, wavelength_band)
    sd_x, sd_y = float(x.std(ddof=1)), float(y.std(ddof=1))
    limits = bland_altman(x, y)
    lag = cross_correlation_lag(x, y, spacing_m, max_lag_m)
    return AgreementStatistics(
        band=RAW if wavelength_band is None else wavelength_band.name,
        shortest_m=None if wavelength_band is None else wavelength_band.shortest_m,
        longest_m=None if wavelength_band is None else wavelength_band.longest_m,
        pearson_r=pearson_r(x, y),
        rmse_mm=rmse(x, y),
        max_abs_error_mm=max_abs_error(x, y),
        sd_inertial_mm=sd_x,
        sd_trolley_mm=sd_y,
        sd_ratio=sd_x / sd_y if sd_y > 0 else float("nan"),
        bias_mm=limits.bias,
        loa_lower_mm=limits.lower,
        loa_upper_mm=limits.upper,
        lag_m=lag.lag_m,
        lag_correlation=lag.correlation,
        lag_at_search_limit=lag.at_search_limit,
    )


@dataclass(frozen=True)
class SegmentQuality:
    """Standard deviation of longitudinal level over one segment.

    Attributes
    ----------
    start_m, end_m
        Segment ``[start, end)`` [m of milepost].
    sample_count
        Samples in the segment.
    sd_inertial_mm, sd_trolley_mm
        Standard deviation (ddof=0, about the segment's mean) of the
        band-filtered profile [mm].
    difference_mm
        ``sd_inertial_mm - sd_trolley_mm`` [mm].
    """

    start_m: float
    end_m: float
    sample_count: int
    sd_inertial_mm: float
    sd_trolley_mm: float
    difference_mm: float

    def to_json_dict(self) -> dict[str, Any]:
        """Every field by name for JSON, non-finite values as ``None``.

        Returns
        -------
        dict of str to object
            Field name -> value (:func:`~trackcal.validation.statistics.finite_or_none`).
        """
        return {name: finite_or_none(getattr(self, name)) for name in self.__dataclass_fields__}


def track_quality_sd(
    milepost_m: Any,
    inertial_mm: Any,
    trolley_mm: Any,
    spacing_m: float,
    segment_length_m: float = 200.0,
    wavelength_band: WavelengthBand | None = EN13848_BANDS["D1"],
    min_segment_fraction: float = 0.5,
) -> list[SegmentQuality]:
    """Standard deviation of longitudinal level per segment (EN 13848-6 style).

    Both profiles are band-filtered over the whole window first (D1 by
    default; None keeps them as given), then cut into segments
    ``[m0 + i L, m0 + (i + 1) L)`` from the first milepost m0; a last,
    shorter segment is kept if it holds at least ``min_segment_fraction`` of
    a full one.

    Parameters
    ----------
    milepost_m
        Uniform milepost grid [m], increasing.
    inertial_mm, trolley_mm
        Profiles on that grid [mm].
    spacing_m
        Grid spacing [m].
    segment_length_m
        Segment length L [m] (EN 13848-6: 200 m).
    wavelength_band
        Band filtered before the SD is taken (None: no filter).
    min_segment_fraction
        Shortest last segment kept, as a fraction of L.

    Returns
    -------
    list of SegmentQuality
        One per segment kept, in milepost order: its span [m], samples and the two SDs [mm].
    """
    milepost = as_profile(milepost_m, "milepost_m")
    x, y = finite_pair(inertial_mm, trolley_mm)
    if milepost.shape != x.shape:
        raise ValueError(f"milepost_m has {milepost.size} samples, the profiles {x.size}")
    if not segment_length_m > 0:
        raise ValueError(f"segment_length_m must be positive, got {segment_length_m}")
    if wavelength_band is not None:
        x = bandpass(x, spacing_m, wavelength_band)
        y = bandpass(y, spacing_m, wavelength_band)
    origin = milepost[0]
    # half a sample of slack so that a grid point on a boundary is not lost to rounding
    index = np.floor((milepost - origin + 1e-9 * spacing_m) / segment_length_m).astype(int)
    segments = []
    full_count = max(1, int(round(segment_length_m / spacing_m)))
    for segment in range(int(index.max()) + 1):
        inside = index == segment
        count = int(inside.sum())
        if count == 0 or count < min_segment_fraction * full_count:
            continue
        sd_x, sd_y = float(x[inside].std()), float(y[inside].std())
        segments.append(
            SegmentQuality(
                start_m=float(origin + segment * segment_length_m),
                end_m=float(min(origin + (segment + 1) * segment_length_m, milepost[inside][-1] + spacing_m)),
                sample_count=count,
                sd_inertial_mm=sd_x,
                sd_trolley_mm=sd_y,
                difference_mm=sd_x - sd_y,
            )
        )
    return segments


@dataclass(frozen=True)
class ProfileComparison:
    """Everything that compares the two profiles of one rail over a window.

    Attributes
    ----------
    rail
        ``"left"`` or ``"right"`` (free text).
    start_m, end_m
        First and last milepost of the grid [m].
    spacing_m
        Grid spacing [m].
    sample_count
        Samples per profile.
    mean_test
        The paper's t-test and its assumption checks (:class:`MeanTest`).
    agreement
        :class:`AgreementStatistics` keyed ``"raw"``, ``"D1"``, ``"D2"``,
        ``"D3"``, ``"D1+D2"``.
    track_quality
        :class:`SegmentQuality` per segment (D1 SD per 200 m by default).
    warnings
        Plain-language notes (failed assumptions, lag at search limit).
    """

    rail: str
    start_m: float
    end_m: float
    spacing_m: float
    sample_count: int
    mean_test: MeanTest
    agreement: dict[str, AgreementStatistics]
    track_quality: list[SegmentQuality]
    warnings: list[str] = field(default_factory=list)

    @property
    def length_m(self) -> float:
        """Window length ``end_m - start_m`` [m]."""
        return self.end_m - self.start_m

    def to_json_dict(self) -> dict[str, Any]:
        """The comparison for JSON: window, mean test, agreement per band, track quality and warnings.

        Returns
        -------
        dict of str to object
            Plain numbers (non-finite as ``None``), lists and nested dictionaries.
        """
        return {
            "rail": self.rail,
            "start_m": float(self.start_m),
            "end_m": float(self.end_m),
            "spacing_m": float(self.spacing_m),
            "sample_count": int(self.sample_count),
            "mean_test": self.mean_test.to_json_dict(),
            "agreement": {name: stats.to_json_dict() for name, stats in self.agreement.items()},
            "track_quality": [segment.to_json_dict() for segment in self.track_quality],
            "warnings": list(self.warnings),
        }


def compare_profiles(
    milepost_m: Any,
    inertial_mm: Any,
    trolley_mm: Any,
    *,
    rail: str,
    spacing_m: float,
    bands: Mapping[str, WavelengthBand] = EN13848_BANDS,
    max_lag_m: float = 15.0,
    segment_length_m: float = 200.0,
    quality_band: str | None = "D1",
) -> ProfileComparison:
    """Compare the inertial profile of one rail with the trolley over a window.

    Parameters
    ----------
    milepost_m
        Uniform milepost grid of the window [m], increasing.
    inertial_mm
        Inertial (estimated) profile on that grid [mm], positive up.
    trolley_mm
        Trolley profile interpolated onto the same grid [mm], positive up.
    rail
        Rail name, stored in the result.
    spacing_m
        Grid spacing [m]; the grid must match it (relative 1e-6).
    bands
        Wavelength bands to compare in (default the four EN 13848 bands).
    max_lag_m
        Search range of the cross-correlation lag [m].
    segment_length_m
        Track-quality segment length [m] (EN 13848-6: 200 m).
    quality_band
        Band of the per-segment SD (key of ``bands``; None: unfiltered).

    Returns
    -------
    ProfileComparison
        The mean test, the agreement unfiltered and per band, the track quality per segment and the warnings.
    """
    milepost = as_profile(milepost_m, "milepost_m")
    x, y = finite_pair(inertial_mm, trolley_mm)
    if milepost.shape != x.shape:
        raise ValueError(f"milepost_m has {milepost.size} samples, the profiles {x.size}")
    if x.size < 8:
        raise ValueError(f"need at least 8 samples to compare profiles, got {x.size}")
    if not spacing_m > 0:
        raise ValueError(f"spacing_m must be positive, got {spacing_m}")
    steps = np.diff(milepost)
    worst = int(np.argmax(np.abs(steps - spacing_m)))
    if abs(steps[worst] - spacing_m) > 1e-6 * spacing_m:
        raise ValueError(
            f"milepost_m must be a uniform increasing grid of spacing {spacing_m} m; step {worst} "
            f"({milepost[worst]} -> {milepost[worst + 1]}) is {steps[worst]} m"
        )
    if quality_band is not None and quality_band not in bands:
        raise ValueError(f"quality_band {quality_band!r} is not one of the bands {list(bands)}")

    test = mean_test(x, y)
    results = {RAW: agreement(x, y, spacing_m, None, max_lag_m)}
    for name, wavelength_band in bands.items():
        results[name] = agreement(x, y, spacing_m, wavelength_band, max_lag_m)
    quality = track_quality_sd(
        milepost, x, y, spacing_m, segment_length_m, None if quality_band is None else bands[quality_band]
    )
    notes = test.assumption_warnings()
    for name, stats in results.items():
        if stats.lag_at_search_limit:
            notes.append(
                f"{name}: the cross-correlation peaks at the search limit +-{max_lag_m:g} m; the lag may lie beyond."
            )
    return ProfileComparison(
        rail=rail,
        start_m=float(milepost[0]),
        end_m=float(milepost[-1]),
        spacing_m=float(spacing_m),
        sample_count=int(x.size),
        mean_test=test,
        agreement=results,
        track_quality=quality,
        warnings=notes,
    )
