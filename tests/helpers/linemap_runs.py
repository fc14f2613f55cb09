"""Synthetic processed runs for the line-map tests: a known track, known position errors, no signal chain.

A "processed run" here carries exactly what :func:`trackcal.linemap.store.add_run`
reads from a :class:`trackcal.workflows.process.ProcessingResult` (profile on
a uniform grid of GPS mileposts, sample positions, speed, direction, line
speed, parameter provenance) and a run with the metadata it reads (CRS,
reference point, name, vehicle, survey). The track is a random profile from
the German low-level spectrum (trackcal.model.irregularity) on a straight
line along x; the GPS milepost of the point at true milepost t is
t - error(t), for an error function the test chooses, so the correction the
map must find is error(t) (exactly known).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from trackcal.io.run import ReferencePoint
from trackcal.linemap.store import add_run
from trackcal.model.irregularity import cosine_dip, two_rail_profiles
from trackcal.io.paramfile import table3_vehicle

SPACING_M = 0.25
LINE_START_M = 1000.0
LINE_END_M = 4000.0
REFERENCE = ReferencePoint(milepost_m=4000.0, x=4000.0, y=0.0, travel="increasing", travel_given=True)


def track(seed: int = 1) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """True mileposts and rail profiles [mm] of a line (seeded)."""
    grid = np.arange(LINE_START_M, LINE_END_M, SPACING_M)
    left, right = two_rail_profiles("german_low", grid.size, SPACING_M, 1.0, 200.0, 0.8, np.random.default_rng(seed))
    return grid, {"left": 1000.0 * left, "right": 1000.0 * right}


def processed_run(
    truth: tuple[np.ndarray, dict[str, np.ndarray]],
    error_m=lambda t: np.zeros_like(t),
    *,
    start_m: float = 1300.0,
    end_m: float = 3700.0,
    noise_mm: float = 0.2,
    seed: int = 0,
    name: str = "synthetic",
    reference: ReferencePoint = REFERENCE,
    line_offset_m: float = 0.0,
    trolley: tuple[float, float] | None = None,
    started_utc: str | None = None,
    direction: str = "increasing",
):
    """(processed, run) of one pass over [start_m, end_m] whose GPS milepost of true milepost t is t - error_m(t)."""
    grid_true, profiles = truth
    rng = np.random.default_rng(seed)
    s = np.arange(start_m, end_m, SPACING_M)
    t = s.copy()
    for _ in range(30):  # the true milepost of GPS milepost s: t - error(t) = s
        t = s + error_m(t)
    z = {rail: np.interp(t, grid_true, values) + rng.normal(0.0, noise_mm, s.size) for rail, values in profiles.items()}
    sample = np.arange(start_m, end_m, 1.0)
    positions = SimpleNamespace(
        milepost_m=sample,
        x_m=sample.copy(),
        y_m=np.full(sample.size, line_offset_m),
        moving=np.ones(sample.size, bool),
        speed_m_per_s=np.full(sample.size, 14.0),
        direction=direction,
    )
    processed = SimpleNamespace(
        milepost_m=s,
        z_mm=z,
        positions=positions,
        parameters=SimpleNamespace(provenance={"sha256": "0" * 64}),
        parameter_source="synthetic parameters",
        line_speed_km_per_h=50.0,
        defects=[],
    )
    survey = None
    if trolley is not None:
        inside = (grid_true >= trolley[0]) & (grid_true <= trolley[1])
        survey = SimpleNamespace(
            milepost_m=grid_true[inside],
            x_m=grid_true[inside],
            y_m=np.zeros(inside.sum()),
            z_left_mm=profiles["left"][inside],
            z_right_mm=profiles["right"][inside],
        )
    metadata = SimpleNamespace(
        name=name, survey_crs="EPSG:23030", reference=reference, vehicle=table3_vehicle(), started_utc=started_utc
    )
    run = SimpleNamespace(metadata=metadata, trolley=survey, path=None)
    return processed, run


# A dip on the right rail deepening over four dated runs a quarter apart (24 mm a year), for the defect-track tests.
DIP_M, DIP_LENGTH_M = 2400.0, 10.0
DATES = ["2025-01-15T08:00:00Z", "2025-04-15T08:00:00Z", "2025-07-15T08:00:00Z", "2025-10-15T08:00:00Z"]
DEPTHS_MM = [8.0, 14.0, 20.0, 26.0]


def with_dip(base, depth_mm: float):
    """The track ``base`` with the dip at ``depth_mm`` [mm] on the right rail."""
    grid, profiles = base
    changed = dict(profiles)
    changed["right"] = profiles["right"] + 1000.0 * cosine_dip(grid, DIP_M, DIP_LENGTH_M, depth_mm / 1000.0)
    return grid, changed


def growing_dip_map(path, base) -> None:
    """A map at ``path``: a surveyed run without a date,
    then four dated runs in both directions, each with its own GPS error."""
    add_run(path, *processed_run(with_dip(base, DEPTHS_MM[0]), seed=20, name="surveyed", trolley=(1500.0, 1656.5)))
    errors = [
        lambda t: 0.8 + 0.3 * np.sin(t / 170.0),
        lambda t: -0.6 + 0.2 * np.cos(t / 230.0),
        lambda t: 1.1 - 0.25 * np.sin(t / 310.0),
        lambda t: -0.9 + 0.3 * np.sin(t / 190.0),
    ]
    for index, (date, depth) in enumerate(zip(DATES, DEPTHS_MM)):
        direction = "increasing" if index % 2 == 0 else "decreasing"
        add_run(
            path,
            *processed_run(
                with_dip(base, depth),
                errors[index],
                seed=21 + index,
                name=f"q{index + 1}",
                started_utc=date,
                direction=direction,
            ),
        )
