"""The line view: decimation against a brute-force reference, and the page's parts.

The browser tests (load, render, zoom, toggle, jump) are in
tests/integration/test_line_view_browser.py.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from tests.helpers.line_map import synthetic_snapshot
from trackcal.report.line_view import band_envelope, build_line_view, minmax_decimate, write_line_view


def _with_gaps(rng: np.random.Generator, n: int) -> np.ndarray:
    y = rng.normal(size=n).cumsum() + rng.normal(0, 3, size=n) * (rng.random(n) < 0.01)
    for _ in range(3):
        start = int(rng.integers(0, n))
        y[start : start + int(rng.integers(1, 40))] = np.nan
    y[: int(rng.integers(0, 30))] = np.nan  # a run that starts late
    return y


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("bin_size", [2, 3, 7, 40, 257])
def test_minmax_keeps_every_extreme_of_every_bin(seed, bin_size):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(300, 3000))
    x = 1000.0 + 0.25 * np.arange(n)
    y = _with_gaps(rng, n)
    xd, yd = minmax_decimate(x, y, bin_size)
    kept = dict(zip(xd.tolist(), yd.tolist()))
    # brute force: walk every bin, take its extremes by a plain loop
    for start in range(0, n, bin_size):
        values = [(y[i], x[i]) for i in range(start, min(start + bin_size, n)) if not np.isnan(y[i])]
        if values:
            low, high = min(values), max(values)
            assert low[1] in kept and kept[low[1]] == low[0]
            assert high[1] in kept and kept[high[1]] == high[0]
        if any(np.isnan(y[i]) for i in range(start, min(start + bin_size, n))):
            # a gap in the bin stays a break in the line
            inside = (xd >= x[start]) & (xd <= x[min(start + bin_size, n) - 1])
            assert np.isnan(yd[inside]).any()
    # only input samples, in order, at most three per bin
    assert np.all(np.diff(xd) > 0)
    index = np.round((xd - 1000.0) / 0.25).astype(int)
    # exact: decimation only picks input samples
    np.testing.assert_array_equal(yd, y[index])
    assert xd.size <= 3 * -(-n // bin_size)
    # and so the extremes of the whole curve and of any window of whole bins survive
    assert np.nanmax(yd) == np.nanmax(y) and np.nanmin(yd) == np.nanmin(y)


def test_minmax_without_decimation_is_the_input():
    x = np.arange(10.0)
    y = np.sin(x)
    xd, yd = minmax_decimate(x, y, 1)
    # exact: decimation by 1 returns the input
    np.testing.assert_array_equal(xd, x)
    # exact: decimation by 1 returns the input
    np.testing.assert_array_equal(yd, y)
    with pytest.raises(ValueError, match="bin_size"):
        minmax_decimate(x, y, 0)
    with pytest.raises(ValueError, match="one length"):
        minmax_decimate(x, y[:-1], 2)


@pytest.mark.parametrize("bin_size", [1, 4, 33])
def test_band_envelope_contains_every_sample(bin_size):
    rng = np.random.default_rng(3)
    n = 2000
    x = 0.25 * np.arange(n)
    centre = _with_gaps(rng, n)
    half = np.abs(rng.normal(0.5, 0.2, size=n))
    xb, lower, upper = band_envelope(x, centre - half, centre + half, bin_size)
    for i in np.flatnonzero(np.isfinite(centre)):
        # the envelope point(s) held over x[i]
        hold = np.flatnonzero((xb <= x[i]))[-1] if bin_size == 1 else None
        if bin_size == 1:
            assert lower[hold] == centre[i] - half[i]
            continue
        bin_number = i // bin_size
        assert lower[2 * bin_number] <= centre[i] - half[i] and upper[2 * bin_number] >= centre[i] + half[i]
        assert xb[2 * bin_number] <= x[i] <= xb[2 * bin_number + 1]


@pytest.fixture(scope="module")
def snapshot():
    return synthetic_snapshot(length_m=900.0, run_count=4, start_m=37700.0, dip_count=4, seed=1)


def test_page_has_every_part(snapshot):
    layout, facts = build_line_view(snapshot, overview_bins=500, generated="2026-01-01 00:00 UTC")
    names = {model.name for model in layout.references() if getattr(model, "name", None)}
    for rail in ("left", "right"):
        assert {
            f"fused-{rail}",
            f"band-{rail}",
            f"trolley-{rail}",
            f"defect-markers-{rail}",
            f"profile-{rail}",
        } <= names
        for record in snapshot.runs:
            assert f"run-{record.run_id}-{rail}" in names
            assert f"sd-{record.run_id}-{rail}" in names
    for record in snapshot.runs:
        assert f"correction-{record.run_id}" in names
    assert {"milepost-range", "milepost-formatter", "defect-table", "trend-slope", "trend-by-date", "header"} <= names
    # every defect of the map is in the table, none drawn from a curve
    table = layout.select_one({"name": "defect-table-source"})
    assert len(table.data["peak_milepost_m"]) == len(snapshot.defects)
    assert sorted(table.data["peak_milepost_m"]) == sorted(d.peak_milepost_m for d in snapshot.defects)
    fused_markers = layout.select_one({"name": "defects-fused-left"})
    expected = sorted(d.peak_milepost_m for d in snapshot.defects if d.run_id is None and d.rail == "left")
    assert sorted(fused_markers.data["peak_milepost_m"]) == expected
    # the header names the line, every run, the parameter files and the frame
    header = layout.select_one({"name": "header"}).text
    assert snapshot.line in header
    for record in snapshot.runs:
        assert record.run_id in header and record.name in header
    for name in snapshot.parameter_files.values():
        assert name in header
    assert "trolley 37800-37956.5" in header
    # every milepost plot shares one x range
    from bokeh.plotting import figure

    plots = [fig for fig in layout.select({"type": figure}) if fig.name != "trend-by-date"]
    assert {fig.name for fig in plots} == {"profile-left", "profile-right", "corrections", "sd-per-200m", "trend-slope"}
    assert len({id(fig.x_range) for fig in plots}) == 1
    assert facts["curve_count"] == 2 * (1 + len(snapshot.runs))


def test_the_shown_fused_profile_keeps_its_peaks(snapshot):
    layout, facts = build_line_view(snapshot, overview_bins=200)
    assert facts["overview_bin_m"] > 1.0  # the overview is decimated here
    source = layout.select_one({"name": "fused-left-source"})
    z = snapshot.fused["left"].z_mm
    assert np.isclose(np.nanmax(source.data["y"]), np.float32(np.nanmax(z)))
    assert np.isclose(np.nanmin(source.data["y"]), np.float32(np.nanmin(z)))
    assert len(source.data["y"]) <= 3 * 200


def test_written_page_is_self_contained(snapshot, tmp_path, caplog):
    summary = write_line_view(snapshot, tmp_path / "view" / "line.html", generated="2026-01-01 00:00 UTC")
    assert [r.getMessage() for r in caplog.records if r.name.startswith("bokeh") and r.levelname != "DEBUG"] == []
    text = summary.path.read_text(encoding="utf-8")
    assert summary.size_bytes == summary.path.stat().st_size
    # BokehJS is inside the file: no script or stylesheet is fetched from anywhere
    assert not re.search(r"<script[^>]+src=", text)
    assert not re.search(r"<link[^>]+href=", text)
    assert "cdn.bokeh.org" not in text
    assert "Bokeh.embed.embed_items" in text or "embed_items" in text
    documents = re.findall(r'<script type="application/json" id="[^"]+">\s*(.*?)\s*</script>', text, re.S)
    assert documents and json.loads(documents[0])
    assert not list(tmp_path.joinpath("view").glob("*.tmp*"))


def test_rejects_what_is_not_a_map(snapshot):
    with pytest.raises(TypeError, match="MapSnapshot"):
        build_line_view({"line": "x"})
    import dataclasses

    broken = dataclasses.replace(
        snapshot, run_profiles={**snapshot.run_profiles, snapshot.runs[0].run_id: {"left": np.zeros(3)}}
    )
    with pytest.raises(ValueError, match=snapshot.runs[0].run_id):
        build_line_view(broken)


def test_a_sparse_map_still_makes_a_page(snapshot, tmp_path, caplog):
    """No trolley, no defects, no trend, undated runs, a run without a correction: the page says less, no error."""
    import dataclasses

    runs = tuple(dataclasses.replace(r, started_utc=None) for r in snapshot.runs)
    corrections = {k: v for k, v in snapshot.corrections_m.items() if k != runs[0].run_id}
    sparse = dataclasses.replace(
        snapshot, runs=runs, trolley={}, defects=(), trend=(), corrections_m=corrections, frame={}
    )
    layout, _ = build_line_view(sparse)
    write_line_view(sparse, tmp_path / "sparse.html")
    # Bokeh logs what its validation finds (an empty plot, say) when the file is written
    assert [r.getMessage() for r in caplog.records if r.name.startswith("bokeh") and r.levelname != "DEBUG"] == []
    names = {model.name for model in layout.references() if getattr(model, "name", None)}
    assert "trolley-left" not in names and "trend-by-date" not in names
    assert len(layout.select_one({"name": "defect-table-source"}).data["peak_milepost_m"]) == 0
    assert "not recorded" in layout.select_one({"name": "header"}).text


def test_trolley_in_the_profiles_band_raw_a_switch_away_and_the_frame_in_units(snapshot):
    from trackcal.model.bands import bandpass
    from trackcal.report.line_view import TROLLEY_BAND, frame_text

    layout, _ = build_line_view(snapshot, overview_bins=500, generated="2026-01-01 00:00 UTC")
    grid = np.asarray(snapshot.milepost_m)
    raw = np.asarray(snapshot.trolley["left"], dtype=float)
    finite = np.flatnonzero(np.isfinite(raw))
    expected = bandpass(
        raw[finite[0] : finite[-1] + 1], grid[1] - grid[0], TROLLEY_BAND
    )  # the surveyed stretch, one piece
    detail = layout.select_one({"name": "trolley-left-source-detail"}) or layout.select_one(
        {"name": "trolley-left-source"}
    )
    shown = dict(zip(np.round(np.asarray(detail.data["x"], float), 3), np.asarray(detail.data["y"], float)))
    compared = 0
    for index in finite:
        x = round(float(grid[index]), 3)
        if x in shown and np.isfinite(shown[x]):
            assert shown[x] == pytest.approx(expected[index - finite[0]], abs=1e-3)  # float32 on the page
            compared += 1
    assert compared > 20
    assert layout.select_one({"name": "trolley-raw-left"}).visible is False
    text = frame_text(
        {
            "gps_sd_m": 0.620275452622038,
            "absolute_error_rms_m": 0.3786984,
            "gps_runs": 3,
            "anchor": "trolley 1-2 m",
            "direction_split_m": float("nan"),
        }
    )
    assert text == "GPS sd: 0.62 m; absolute error RMS: 0.38 m; GPS runs: 3; anchor: trolley 1-2 m; direction split: -"


def test_defect_tracks_table_lists_the_growing_dip_first_with_growth_and_forecast(tmp_path):
    from tests.helpers.linemap_runs import DIP_M, growing_dip_map, track
    from trackcal.linemap.store import load_snapshot

    path = tmp_path / "line.map"
    growing_dip_map(path, track(seed=11))
    layout, _ = build_line_view(load_snapshot(path), overview_bins=500, generated="2026-01-01 00:00 UTC")
    rows = layout.select_one({"name": "defect-track-table-source"}).data
    assert abs(rows["peak_milepost_m"][0] - DIP_M) < 10 and rows["rail"][0] == "right"
    assert rows["growth_mm_per_year"][0] > 10 and rows["exceeded"][0].startswith("nrv")  # the variation is beyond 8 mm
    level = [
        i for i, kind in enumerate(rows["kind"]) if kind == "level_d1" and abs(rows["peak_milepost_m"][i] - DIP_M) < 10
    ]
    assert level and " to " in rows["reaches"][level[0]]  # the date it reaches its next limit, with its range
    assert "left out of the growth: 0001-surveyed" in layout.select_one({"name": "defect-track-table-title"}).text
