"""Figures of a line map: they draw what the snapshot holds,
and undoing the registration gives the GPS placement back."""

import numpy as np
import pytest

from tests.helpers.linemap_runs import processed_run, track
from trackcal.linemap.store import add_run, load_snapshot
from trackcal.report import linemap_figures as figures


@pytest.fixture(scope="module")
def snapshot(tmp_path_factory):
    path = tmp_path_factory.mktemp("map") / "line.map"
    truth = track(seed=8)
    add_run(
        path,
        *processed_run(
            truth,
            lambda t: np.full_like(t, 0.5),
            seed=1,
            name="a",
            trolley=(2000.0, 2156.5),
            started_utc="2024-01-01T00:00:00Z",
        ),
    )
    add_run(
        path,
        *processed_run(truth, lambda t: np.full_like(t, -1.2), seed=2, name="b", started_utc="2025-01-01T00:00:00Z"),
    )
    return load_snapshot(path)


def test_undoing_the_registration_gives_the_gps_placement(snapshot):
    # the registered profile read at s + c(s) is the profile where the GPS put it, at s
    record = snapshot.runs[1]
    gps = figures.gps_placed_profile(snapshot, record.run_id, "left")
    registered = snapshot.run_profiles[record.run_id]["left"]
    grid = snapshot.milepost_m
    inside = (grid > 1500) & (grid < 3500)
    lags = np.arange(-3.0, 3.0, 0.05)
    scores = [
        np.corrcoef(np.interp(grid[inside] + lag, grid, np.nan_to_num(registered)), gps[inside])[0, 1] for lag in lags
    ]
    correction = np.nanmedian(snapshot.corrections_m[record.run_id][inside])
    assert lags[int(np.argmax(scores))] == pytest.approx(correction, abs=0.06)


@pytest.mark.parametrize(
    "plot", ["plot_registered_runs", "plot_corrections", "plot_trend", "plot_fused_against_trolley"]
)
def test_each_figure_draws_one_line_per_run_or_its_content(snapshot, plot):
    figure = getattr(figures, plot)(snapshot)
    ax = figure.axes[0]
    labels = [line.get_label() for line in ax.get_lines()]
    if plot in ("plot_registered_runs", "plot_corrections", "plot_trend"):
        assert all(any(r.run_id in label for label in labels) for r in snapshot.runs)
    else:
        assert "trolley" in labels
    assert ax.get_xlabel() == "milepost [km+m]"


def test_before_and_after_and_the_report_section(snapshot):
    figure = figures.plot_runs_before_after(snapshot, window_m=(2000.0, 2150.0))
    assert len(figure.axes) == 2 and all(len(ax.get_lines()) == len(snapshot.runs) for ax in figure.axes)
    section = figures.linemap_section(snapshot)
    assert section.title.startswith("Line map") and len(section.figures) == 4
    assert section.tables[0][0][0] == "run" and len(section.tables[0]) == 1 + len(snapshot.runs)


def test_an_empty_map_draws_and_writes_its_trend_without_warnings(tmp_path):
    # a map whose first add was killed after the map was made holds no run: show and trend still work
    from trackcal.linemap.store import _create
    from trackcal.workflows.linemap import map_summary, write_trend

    path = tmp_path / "empty.map"
    _create(path, "EPSG:23030 reference 0.000 m at (0.000, 0.000)", 0.25)
    snapshot = load_snapshot(path)
    assert "runs: 0" in map_summary(snapshot)
    paths = write_trend(snapshot, tmp_path / "trend")
    assert paths["trend"].read_text().startswith("run_id,")
