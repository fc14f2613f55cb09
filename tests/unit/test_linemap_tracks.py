"""Defect tracks (trackcal.linemap.tracks): one growing defect followed through a line map of simulated runs.

References are independent of the code under test: the growth and the date at
which a limit is reached come from the simulated (true) track through an
ordinary least-squares line (numpy.polyfit); the fit's own pieces are checked
on lines with known slopes.
"""

from datetime import datetime, timezone
from types import SimpleNamespace

import numpy as np
import pytest

from tests.helpers.linemap_runs import DATES, DEPTHS_MM, DIP_LENGTH_M, DIP_M, growing_dip_map, track, with_dip
from trackcal.io.standards import level_limits_for_speed, load_nrv_limits
from trackcal.linemap.store import load_snapshot
from trackcal.linemap.tracks import TrackRun, follow_defects, forecast_limit, parse_utc, robust_growth
from trackcal.model.bands import EN13848_BANDS, bandpass
from trackcal.model.defects import variation
from trackcal.model.irregularity import cosine_dip


def test_robust_growth_recovers_a_slope_through_an_outlier():
    years = np.arange(6.0)
    values = 2.0 + 1.5 * years + np.array([0.01, -0.02, 0.015, 0.0, -0.01, 0.02])
    values[5] += 6.0  # one bad run, the last
    growth = robust_growth(years, values)
    assert growth.rate_per_year == pytest.approx(1.5, abs=0.05)
    ordinary = np.polyfit(years, values, 1)[0]
    assert abs(ordinary - 1.5) > 0.2  # least squares is pulled away; the Huber fit is not
    assert growth.rate_sd_per_year > 0 and growth.count == 6


def test_forecast_of_a_known_line_and_its_range():
    years = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    rng = np.random.default_rng(3)
    values = 6.0 + 12.0 * years + rng.normal(0.0, 0.3, years.size)
    growth = robust_growth(2025.0 - 1970.0 + years, values)
    forecast = forecast_limit(growth, 28.0, values[-1], "immediate_action")
    crossing = parse_utc(forecast.utc)
    truth = 2025.0 - 1970.0 + (28.0 - 6.0) / 12.0
    assert parse_utc(forecast.earliest_utc) < truth < parse_utc(forecast.latest_utc)
    assert abs(crossing - truth) < 0.1
    assert not forecast.reached
    # no growth: no date
    flat = robust_growth(np.arange(4.0), np.array([5.0, 5.1, 4.9, 5.0]) - 0.01 * np.arange(4.0))
    assert forecast_limit(flat, 8.0, 5.0).utc is None


def test_a_crest_overtaking_a_trough_stays_one_track_of_one_sign():
    grid = np.arange(0.0, 400.0, 0.25)
    shape = 1000.0 * cosine_dip(grid, 200.0, 8.0, 0.030)  # a 30 mm dip ...
    crest = 1000.0 * cosine_dip(grid, 205.0, 4.0, -0.026)  # ... with a crest beside it, growing past the dip's depth
    runs = []
    for index, scale in enumerate((0.9, 1.1, 1.25)):
        z = shape + scale * crest
        peak, value = (200.0, -30.0) if scale < 1.15 else (205.0, 26.0 * scale)  # what NRV would report as the peak
        defect = SimpleNamespace(rail="left", kind="difference", peak_milepost_m=peak, value_mm=value)
        runs.append(TrackRun(f"r{index}", f"202{index}-01-01T00:00:00Z", {"left": z}, [defect]))
    followed = follow_defects(grid, runs, {"difference": [("nrv", 25.0)]})
    assert len(followed) == 1
    assert followed[0].sign == -1 and all(v < -25.0 for _, v in followed[0].values_mm)
    assert len(followed[0].values_mm) == 3


@pytest.fixture(scope="module")
def growing_map(tmp_path_factory):
    base = track(seed=11)
    path = tmp_path_factory.mktemp("tracks") / "line.map"
    growing_dip_map(path, base)
    return base, load_snapshot(path)


def _true_values(base, kind):
    """The measure of the dip's track on the true track at each date (the extremum of its sign within 3 m)."""
    values = []
    for depth in DEPTHS_MM:
        grid, profiles = with_dip(base, depth)
        z = profiles["right"]
        signal = variation(grid, z, 3.0) if kind == "variation" else bandpass(z, grid[1] - grid[0], EN13848_BANDS["D1"])
        near = np.abs(grid - DIP_M) <= DIP_LENGTH_M / 2 + 1.5
        values.append(float(np.max(np.abs(signal[near]))))
    return np.array(values)


def test_the_growing_dip_is_one_track_per_kind_with_a_value_on_every_dated_run(growing_map):
    _, snapshot = growing_map
    near = [t for t in snapshot.defect_tracks if t.rail == "right" and abs(t.peak_milepost_m - DIP_M) < DIP_LENGTH_M]
    kinds = sorted(t.kind for t in near)
    assert kinds == sorted(set(kinds)) and {"variation", "level_d1"} <= set(kinds)  # one track per kind, not split
    dated = [r.run_id for r in snapshot.runs if r.started_utc]
    for followed in near:
        values = dict(followed.values_mm)
        assert set(dated) <= set(values)  # the first date misses the limits (6 mm): it still has a value
        assert len({np.sign(v) for v in values.values()}) == 1
        assert [r for r in followed.undated_run_ids] == [r.run_id for r in snapshot.runs if not r.started_utc]
        assert followed.growth.count == len(dated)


@pytest.mark.parametrize("kind", ["variation", "level_d1"])
def test_growth_and_forecast_against_the_simulated_dip(growing_map, kind):
    base, snapshot = growing_map
    followed = next(
        t
        for t in snapshot.defect_tracks
        if t.rail == "right" and t.kind == kind and abs(t.peak_milepost_m - DIP_M) < 10
    )
    years = np.array([parse_utc(d) for d in DATES])
    truth = _true_values(base, kind)
    slope, intercept = np.polyfit(years - years[0], truth, 1)
    assert followed.growth.rate_per_year == pytest.approx(slope, rel=0.2)
    limits = {
        "variation": load_nrv_limits().variation_limit_mm(50.0),
        "level_d1": level_limits_for_speed(50.0).immediate_action_limit_mm,
    }
    name = "nrv" if kind == "variation" else "immediate_action"
    forecast = next(f for f in followed.forecasts if f.name == name)
    assert forecast.limit_mm == limits[kind]
    true_date = years[0] + (limits[kind] - intercept) / slope
    assert parse_utc(forecast.earliest_utc) <= true_date <= parse_utc(forecast.latest_utc)
    stamp = datetime.fromtimestamp(true_date * 365.25 * 86400, tz=timezone.utc)
    print(
        f"{kind}: growth {followed.growth.rate_per_year:.2f} +- "
        f"{followed.growth.rate_sd_per_year:.2f} mm/year (true {slope:.2f}); "
        f"reaches {forecast.limit_mm:g} mm {forecast.utc} "
        f"[{forecast.earliest_utc}, {forecast.latest_utc}] (true {stamp:%Y-%m-%d})"
    )


def test_the_depth_of_the_feature_grows_as_the_simulated_dip_and_carries_the_en_limits(growing_map):
    base, snapshot = growing_map
    followed = next(
        t
        for t in snapshot.defect_tracks
        if t.rail == "right" and t.kind == "variation" and abs(t.peak_milepost_m - DIP_M) < 10
    )
    years = np.array([parse_utc(d) for d in DATES])
    truth = []
    for depth in DEPTHS_MM:
        grid, profiles = with_dip(base, depth)
        level = bandpass(profiles["right"], grid[1] - grid[0], EN13848_BANDS["D1"])
        truth.append(float(-np.min(level[np.abs(grid - DIP_M) <= DIP_LENGTH_M / 2 + 3.0])))  # a dip: its trough
    slope = np.polyfit(years - years[0], truth, 1)[0]
    assert all(v < 0 for _, v in followed.depths_mm)  # the feature is the dip, whichever flank the variation reads
    assert followed.depth_growth.rate_per_year == pytest.approx(slope, rel=0.2)
    assert {"nrv", "alert", "intervention", "immediate_action"} == {f.name for f in followed.forecasts}
