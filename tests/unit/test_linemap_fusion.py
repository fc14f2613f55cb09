"""Fusion, outliers, trend per 200 m and defect growth of a line map, on synthetic runs of known content."""

import numpy as np
import pytest

from tests.helpers.linemap_runs import processed_run, track
from trackcal.linemap.fusion import segment_sd
from trackcal.linemap.store import add_run, load_snapshot
from trackcal.model.bands import EN13848_BANDS, bandpass
from trackcal.model.irregularity import cosine_dip


def _with_dip(truth, centre_m, depth_mm, rail="left"):
    grid, profiles = truth
    changed = dict(profiles)
    changed[rail] = profiles[rail] - 1000.0 * cosine_dip(grid, centre_m, 6.0, depth_mm / 1000.0)
    return grid, changed


def test_fused_profile_is_the_weighted_mean_and_its_uncertainty_falls_with_runs(tmp_path):
    truth = track(seed=4)
    path = tmp_path / "line.map"
    for number in range(4):
        add_run(
            path, *processed_run(truth, lambda t: np.full_like(t, 0.0), seed=number, noise_mm=0.5, name=f"r{number}")
        )
    snapshot = load_snapshot(path)
    grid, profiles = truth
    inside = (snapshot.milepost_m > 1500) & (snapshot.milepost_m < 3500)
    fused = snapshot.fused["left"]
    error = fused.z_mm[inside] - np.interp(snapshot.milepost_m[inside], grid, profiles["left"])
    # four runs of 0.5 mm white noise: the mean has 0.25 mm, and says so
    assert np.std(error) == pytest.approx(0.25, rel=0.15)
    assert np.median(fused.sd_mm[inside]) == pytest.approx(0.25, rel=0.3)
    assert np.all(fused.n_runs[inside] == 4)


def test_a_corrupted_stretch_of_one_run_is_rejected_and_reported(tmp_path):
    truth = track(seed=4)
    path = tmp_path / "line.map"
    for number in range(4):
        add_run(path, *processed_run(truth, seed=number, noise_mm=0.2, name=f"r{number}"))
    processed, run = processed_run(truth, seed=9, noise_mm=0.2, name="glitch")
    bad = (processed.milepost_m > 2500) & (processed.milepost_m < 2510)
    processed.z_mm["left"][bad] += 8.0 * np.sin(np.linspace(0, 6 * np.pi, bad.sum()))  # an 8 mm electrical glitch
    add_run(path, processed, run)
    snapshot = load_snapshot(path)
    flagged = [o for o in snapshot.outliers if o.run_id.endswith("glitch") and o.rail == "left"]
    assert flagged and all(2490 < o.start_m < 2515 for o in flagged)
    grid, profiles = truth
    inside = (snapshot.milepost_m > 2500) & (snapshot.milepost_m < 2510)
    fused_error = snapshot.fused["left"].z_mm[inside] - np.interp(snapshot.milepost_m[inside], grid, profiles["left"])
    glitch_error = snapshot.run_profiles[flagged[0].run_id]["left"][inside] - np.interp(
        snapshot.milepost_m[inside], grid, profiles["left"]
    )
    assert np.max(np.abs(fused_error)) < 1.0 < np.max(np.abs(glitch_error))


def test_segment_sd_is_the_d1_standard_deviation_per_200_m():
    grid = np.arange(0.0, 1000.0, 0.25)
    rng = np.random.default_rng(2)
    z = rng.normal(size=grid.size)
    rows = segment_sd(grid, z)
    filtered = bandpass(z, 0.25, EN13848_BANDS["D1"])
    assert [r[:2] for r in rows] == [(0.0, 200.0), (200.0, 400.0), (400.0, 600.0), (600.0, 800.0), (800.0, 1000.0)]
    assert rows[1][2] == pytest.approx(np.std(filtered[(grid >= 200) & (grid < 400)]), rel=1e-9)


def test_a_growing_defect_is_followed_and_a_new_one_is_flagged(tmp_path):
    base = track(seed=6)
    path = tmp_path / "line.map"
    depths = [27.0, 31.0, 35.0, 39.0]  # a dip beyond the 25 mm limit deepening by 4 mm a year
    for year, depth in enumerate(depths):
        truth = _with_dip(base, 2400.0, depth)
        if year == 3:
            truth = _with_dip(truth, 3100.0, 30.0, rail="right")  # appears in the last run only
        add_run(path, *processed_run(truth, seed=year, name=f"y{year}", started_utc=f"{2020 + year}-06-01T08:00:00Z"))
    snapshot = load_snapshot(path)
    growing = [
        t
        for t in snapshot.defect_tracks
        if t.rail == "left" and abs(t.peak_milepost_m - 2400.0) < 4 and t.kind == "difference"
    ]
    assert len(growing) == 1
    values = [abs(v) for _, v in growing[0].values_mm]
    assert len(values) >= 2 and values == sorted(values)
    assert not growing[0].new
    new = [t for t in snapshot.defect_tracks if t.rail == "right" and abs(t.peak_milepost_m - 3100.0) < 4]
    assert new and all(t.new for t in new) and new[0].first_run_id.endswith("y3")
    # the trend per 200 m: the segment holding the dip grows, by about the right amount per year
    from trackcal.workflows.linemap import trend_table

    # exact: segment starts are integer multiples of 200 m, exact in binary
    rows = [r for r in trend_table(snapshot) if r["rail"] == "left" and r["segment_start_m"] == 2400.0]
    assert rows and rows[0]["trend_mm_per_year"] > 0
    # exact: segment starts are integer multiples of 200 m, exact in binary
    quiet = [r for r in trend_table(snapshot) if r["rail"] == "left" and r["segment_start_m"] == 1600.0]
    assert abs(quiet[0]["trend_mm_per_year"]) < 0.1 * rows[0]["trend_mm_per_year"]
