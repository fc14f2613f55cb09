"""The simulated track: rail profiles on a fine milepost grid, defects, stiffness along the line."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trackcal.model.irregularity import (
    cosine_dip,
    dipped_joint,
    power_law_density,
    random_phase_profile,
    step_with_runout,
    two_rail_profiles,
)
from trackcal.simulate.config import CosineDip, DippedJoint, Irregularity, Step, Track

__all__ = [
    "TrackProfile",
    "DefectTruth",
    "build_track",
    "NRV_DIFFERENCE_LIMIT_MM",
    "NRV_VARIATION_LIMIT_MM",
    "NRV_VARIATION_BASE_M",
]

#: N.R.V. 7-3-5.5 limits below 120 km/h (paper's Table 1).
NRV_DIFFERENCE_LIMIT_MM = 25.0
NRV_VARIATION_LIMIT_MM = 8.0
NRV_VARIATION_BASE_M = 3.0


@dataclass(frozen=True)
class DefectTruth:
    """One inserted defect and what the true profile shows around it."""

    number: int
    kind: str
    rail: str
    label: str
    milepost_m: float
    start_m: float
    end_m: float
    length_m: float
    depth_mm: float
    max_difference_mm: float  # of the whole true profile of that rail over [start, end]
    max_variation_mm: float  # |z(s) - z(s - 3 m)| over s in [start, end + 3 m]

    @property
    def exceeds_difference(self) -> bool:
        return self.max_difference_mm > NRV_DIFFERENCE_LIMIT_MM

    @property
    def exceeds_variation(self) -> bool:
        return self.max_variation_mm > NRV_VARIATION_LIMIT_MM


@dataclass
class TrackProfile:
    """Rail heights on a uniform grid [m], positive up.

    ``geometry_*`` is what a trolley measures and the toolkit estimates
    (background irregularity plus defects); ``roughness_*`` is the
    short-wave roughness the wheels also run over.
    """

    milepost_m: np.ndarray
    geometry_left_m: np.ndarray
    geometry_right_m: np.ndarray
    roughness_left_m: np.ndarray
    roughness_right_m: np.ndarray
    defects: list[DefectTruth]
    stiffness_breaks_m: np.ndarray  # piecewise-constant stiffness factor: boundaries ...
    stiffness_values: np.ndarray  # ... and values (len(breaks) + 1)

    @property
    def step_m(self) -> float:
        return float(self.milepost_m[1] - self.milepost_m[0])

    def geometry(self, rail: str) -> np.ndarray:
        return self.geometry_left_m if rail == "left" else self.geometry_right_m

    def wheel_input(self, rail: str, milepost_m: np.ndarray) -> np.ndarray:
        """Height under a wheel [m]: geometry plus roughness, linear between grid points."""
        total = (
            self.geometry_left_m + self.roughness_left_m
            if rail == "left"
            else self.geometry_right_m + self.roughness_right_m
        )
        return self._interp(milepost_m, total)

    def geometry_at(self, rail: str, milepost_m: np.ndarray) -> np.ndarray:
        return self._interp(milepost_m, self.geometry(rail))

    def _interp(self, milepost_m: np.ndarray, values: np.ndarray) -> np.ndarray:
        s = np.asarray(milepost_m, dtype=float)
        if np.any(s < self.milepost_m[0] - 1e-9) or np.any(s > self.milepost_m[-1] + 1e-9):
            raise ValueError(
                f"milepost {float(np.min(s)):.3f}..{float(np.max(s)):.3f} outside the simulated track "
                f"{self.milepost_m[0]:.3f}..{self.milepost_m[-1]:.3f}"
            )
        return np.interp(s, self.milepost_m, values)

    def stiffness_section(self, milepost_m: np.ndarray) -> np.ndarray:
        """Index of the piece of constant track stiffness at the given mileposts."""
        return np.searchsorted(self.stiffness_breaks_m, np.asarray(milepost_m, dtype=float), side="right")

    def stiffness_factor(self, milepost_m: np.ndarray) -> np.ndarray:
        """Track stiffness multiplier at the given mileposts (piecewise constant)."""
        return self.stiffness_values[self.stiffness_section(milepost_m)]


def build_track(
    irregularity: Irregularity,
    defects: list,
    track: Track,
    first_m: float,
    last_m: float,
    rng_background: np.random.Generator,
    rng_roughness: np.random.Generator,
    rng_stiffness: np.random.Generator,
) -> TrackProfile:
    """Make the rail profiles over ``[first_m, last_m]`` (extended to whole grid steps).

    The grid is anchored at whole multiples of the step, so that mileposts
    print cleanly and two configs with the same step share grid points.
    """
    step = irregularity.grid_step_m
    start_index = int(np.floor(first_m / step))
    end_index = int(np.ceil(last_m / step))
    milepost = np.arange(start_index, end_index + 1) * step
    count = milepost.size
    if irregularity.spectrum == "none" or irregularity.scale == 0:
        left = np.zeros(count)
        right = np.zeros(count)
    else:
        left, right = two_rail_profiles(
            irregularity.spectrum,
            count,
            step,
            irregularity.shortest_m,
            irregularity.longest_m,
            irregularity.coherence,
            rng_background,
        )
        left *= irregularity.scale
        right *= irregularity.scale
    rough_left = np.zeros(count)
    rough_right = np.zeros(count)
    roughness = irregularity.roughness
    if roughness is not None and roughness.rms_mm > 0:

        def density(omega: np.ndarray) -> np.ndarray:
            return power_law_density(
                omega, roughness.rms_mm * 1e-3, roughness.shortest_m, roughness.longest_m, roughness.exponent
            )

        rough_left = random_phase_profile(
            density, count, step, roughness.shortest_m, roughness.longest_m, rng_roughness
        )
        rough_right = random_phase_profile(
            density, count, step, roughness.shortest_m, roughness.longest_m, rng_roughness
        )
    shapes = []
    for defect in defects:
        shape, start, end = _defect_shape(defect, milepost)
        shapes.append((shape, start, end))
        if defect.rail in ("left", "both"):
            left = left + shape
        if defect.rail in ("right", "both"):
            right = right + shape
    truths = []
    for number, (defect, (shape, start, end)) in enumerate(zip(defects, shapes), start=1):
        rails = ("left", "right") if defect.rail == "both" else (defect.rail,)
        differences, variations = [], []
        for rail in rails:
            profile = left if rail == "left" else right
            difference, variation = _nrv_measures(milepost, profile, start, end)
            differences.append(difference)
            variations.append(variation)
        truths.append(
            DefectTruth(
                number=number,
                kind=defect.kind,
                rail=defect.rail,
                label=defect.label or f"{defect.kind}-{number}",
                milepost_m=defect.milepost_m,
                start_m=start,
                end_m=end,
                length_m=end - start,
                depth_mm=defect.depth_mm,
                max_difference_mm=max(differences),
                max_variation_mm=max(variations),
            )
        )
    breaks, values = _stiffness(track, milepost[0], milepost[-1], rng_stiffness)
    return TrackProfile(milepost, left, right, rough_left, rough_right, truths, breaks, values)


def _defect_shape(defect: CosineDip | DippedJoint | Step, milepost: np.ndarray) -> tuple[np.ndarray, float, float]:
    depth = defect.depth_mm * 1e-3
    if isinstance(defect, CosineDip):
        start, end = defect.milepost_m - 0.5 * defect.length_m, defect.milepost_m + 0.5 * defect.length_m
        shape = cosine_dip(milepost, defect.milepost_m, defect.length_m, depth)
    elif isinstance(defect, DippedJoint):
        start, end = defect.milepost_m - 0.5 * defect.length_m, defect.milepost_m + 0.5 * defect.length_m
        shape = dipped_joint(milepost, defect.milepost_m, defect.length_m, depth)
    else:
        start, end = defect.milepost_m, defect.milepost_m + defect.ramp_m + defect.runout_m
        shape = step_with_runout(milepost, defect.milepost_m, defect.ramp_m, defect.runout_m, depth)
    if start < milepost[0] or end > milepost[-1]:
        raise ValueError(f"defect {defect.kind} at {defect.milepost_m} m lies outside the simulated track")
    return shape, float(start), float(end)


def _nrv_measures(milepost: np.ndarray, profile_m: np.ndarray, start: float, end: float) -> tuple[float, float]:
    step = milepost[1] - milepost[0]
    lag = int(round(NRV_VARIATION_BASE_M / step))
    inside = (milepost >= start - 1e-9) & (milepost <= end + 1e-9)
    difference = float(np.max(np.abs(profile_m[inside]))) * 1e3
    window = (milepost >= start - 1e-9) & (milepost <= end + NRV_VARIATION_BASE_M + 1e-9)
    window[:lag] = False
    index = np.flatnonzero(window)
    variation = float(np.max(np.abs(profile_m[index] - profile_m[index - lag]))) * 1e3 if index.size else 0.0
    return difference, variation


def _stiffness(track: Track, first: float, last: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    breaks = [first, last]
    for section in track.stiffness_sections:
        breaks += [section.from_m, section.to_m]
    variation = track.stiffness_variation
    if variation is not None and variation.rms_fraction > 0:
        count = int(np.ceil((last - first) / variation.segment_m))
        breaks += list(first + variation.segment_m * np.arange(1, count))
    edges = np.unique(np.clip(np.array(breaks, dtype=float), first, last))
    breaks_inner = edges[1:-1]
    middles = 0.5 * (edges[:-1] + edges[1:])
    values = np.ones(middles.size)
    for section in track.stiffness_sections:
        values[(middles >= section.from_m) & (middles < section.to_m)] *= section.factor
    if variation is not None and variation.rms_fraction > 0:
        # lognormal with unit median: log-factor normal of the standard deviation giving that rms fraction
        sigma = np.sqrt(np.log(1.0 + variation.rms_fraction**2))
        segment = np.floor((middles - first) / variation.segment_m).astype(int)
        draws = rng.normal(0.0, sigma, size=int(segment.max()) + 1)
        values *= np.exp(draws[segment])
    # values[i] holds on [edges[i], edges[i+1]); outside the grid the end values hold
    return breaks_inner, values
