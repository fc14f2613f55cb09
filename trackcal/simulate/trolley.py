"""The track-surveying trolley: the true rail levels every ~0.5 m with noise, and the centreline.

The trolley reads the geometry of each rail (background irregularity and
defects, not the short-wave roughness, which its measuring wheels ride
over) at points spaced uniformly at random in ``step +- jitter``, with
white noise per rail and point (0.3 mm by default), and the centreline
coordinates from the total station with their own small noise. Rows go in
the order of growing mileposts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trackcal.io.run import TrolleySurvey
from trackcal.simulate.alignment import Alignment
from trackcal.simulate.config import Trolley
from trackcal.simulate.track import TrackProfile

__all__ = ["simulate_trolley", "TrolleyTruth"]


@dataclass
class TrolleyTruth:
    milepost_m: np.ndarray
    z_left_mm: np.ndarray  # true geometry at the survey points
    z_right_mm: np.ndarray


def simulate_trolley(
    spec: Trolley,
    track: TrackProfile,
    alignment: Alignment,
    first_m: float,
    last_m: float,
    rng: np.random.Generator,
) -> tuple[TrolleySurvey, TrolleyTruth]:
    """Survey from ``first_m`` to ``last_m`` (the recorded stretch unless ``spec`` narrows it)."""
    start = spec.from_m if spec.from_m is not None else first_m
    end = spec.to_m if spec.to_m is not None else last_m
    if not start < end:
        raise ValueError(f"trolley survey needs from_m < to_m, got {start}, {end}")
    if start < track.milepost_m[0] or end > track.milepost_m[-1]:
        raise ValueError(f"trolley survey {start}..{end} m lies outside the simulated track")
    expected = int(np.ceil((end - start) / (spec.step_m - spec.step_jitter_m))) + 2
    steps = rng.uniform(spec.step_m - spec.step_jitter_m, spec.step_m + spec.step_jitter_m, size=expected)
    milepost = start + np.concatenate([[0.0], np.cumsum(steps)])
    milepost = milepost[milepost <= end]
    milepost = np.round(milepost, 3)
    true_left = track.geometry_at("left", milepost) * 1e3
    true_right = track.geometry_at("right", milepost) * 1e3
    noise = rng.normal(0.0, spec.noise_mm, size=(2, milepost.size))
    x, y = alignment.position(milepost)
    position_noise = rng.normal(0.0, spec.position_noise_m, size=(2, milepost.size))
    survey = TrolleySurvey(
        x_m=np.round(x + position_noise[0], spec.position_decimals),
        y_m=np.round(y + position_noise[1], spec.position_decimals),
        z_left_mm=np.round(true_left + noise[0], spec.decimals_mm),
        z_right_mm=np.round(true_right + noise[1], spec.decimals_mm),
        milepost_m=milepost if spec.write_milepost else None,
    )
    return survey, TrolleyTruth(milepost, true_left, true_right)
