"""The line page's tables and trend figures: the NRV defects, the defect tracks and the EN 13848-6 trends.

Used by :func:`trackcal.report.line_view.build_line_view`; each table jumps the page's shared milepost range to a
selected row. Bokeh is imported by the functions that build its models (plotting loads it lazily).
"""

from __future__ import annotations

import html
import math
from datetime import datetime, timezone
from typing import Any, Sequence

import numpy as np

from trackcal.linemap.tracks import by_urgency
from trackcal.model.milepost import format_milepost

__all__ = ["DefectRows", "defect_rows", "defect_table", "track_table", "trend_figures"]


# The jump from a selected defect row: a DataTable selection has no built-in
# action on a range, so three lines set the shared x range around the defect.
_JUMP_JS = """
const row = source.selected.indices[0];
if (row === undefined) return;
const centre = source.data.peak_milepost_m[row];
const half = source.data.view_half_width_m[row];
x_range.setv({start: centre - half, end: centre + half});
"""


def _parse_utc(text: str | None) -> datetime | None:
    if not text:
        return None
    try:
        when = datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        return None
    return when if when.tzinfo else when.replace(tzinfo=timezone.utc)


def defect_table(defect_rows: "DefectRows", plot_width: int, x_range: Any) -> Any:
    """The table of the NRV defects; selecting a row centres the view on the defect."""
    columns = (
        ("where", "peak (km+m)", "text"),
        ("rail", "rail", None),
        ("kind", "kind", None),
        ("value_mm", "value [mm]", "0.0"),
        ("limit_mm", "limit [mm]", "0.0"),
        ("length_m", "length [m]", "0.0"),
        ("source_label", "found on", None),
    )
    return _jump_table(defect_rows.table(), "defect-table", columns, plot_width, x_range)


def _jump_table(
    rows: dict[str, Any], name: str, columns: tuple[tuple[str, str, str | None], ...], plot_width: int, x_range: Any
) -> Any:
    """A table of places whose selected row centres the view on its place (``peak_milepost_m``, ``view_half_width_m``).

    ``rows`` are the table's columns (``where`` among them); ``columns`` says per shown column its field, its title and
    its format (None: as it is, ``"text"``: a string, else a number format such as ``"0.0"``). The table is named
    ``name`` and its source ``name + "-source"``; it is at most 320 px high.
    """
    from bokeh.models import ColumnDataSource, CustomJS, DataTable, NumberFormatter, StringFormatter, TableColumn

    def column(field: str, title: str, number_format: str | None) -> Any:
        if number_format is None:
            return TableColumn(field=field, title=title)
        formatter = StringFormatter() if number_format == "text" else NumberFormatter(format=number_format)
        return TableColumn(field=field, title=title, formatter=formatter)

    source = ColumnDataSource(rows, name=f"{name}-source")
    table = DataTable(
        source=source,
        name=name,
        width=plot_width,
        height=min(320, 28 + 26 * max(1, len(rows["where"]))),
        sizing_mode="stretch_width",
        index_position=None,
        selectable=True,
        reorderable=False,
        columns=[column(*spec) for spec in columns],
    )
    source.selected.js_on_change("indices", CustomJS(args=dict(source=source, x_range=x_range), code=_JUMP_JS))
    return table


class DefectRows:
    """The defects as columns, for the markers and the table."""

    def __init__(self, columns: dict[str, np.ndarray]):
        self.columns = columns

    def __len__(self) -> int:
        return int(self.columns["peak_milepost_m"].size)

    def subset(self, *, rail: str, fused: bool = False, run_id: str | None = None) -> dict[str, Any]:
        mask = self.columns["rail"] == rail
        mask &= self.columns["is_fused"] if fused else (self.columns["run_id"] == (run_id or ""))
        return {key: value[mask] for key, value in self.columns.items() if key != "is_fused"}

    def table(self) -> dict[str, Any]:
        return {key: value for key, value in self.columns.items() if key != "is_fused"}


def defect_rows(snapshot: Any, spacing: float) -> DefectRows:
    milepost = np.asarray(snapshot.milepost_m, dtype=float)
    order = sorted(snapshot.defects, key=lambda d: (d.run_id is not None, d.peak_milepost_m, d.rail, d.run_id or ""))
    columns: dict[str, list[Any]] = {
        k: []
        for k in (
            "peak_milepost_m",
            "marker_y",
            "where",
            "rail",
            "kind",
            "value_mm",
            "limit_mm",
            "length_m",
            "run_id",
            "source_label",
            "view_half_width_m",
            "is_fused",
        )
    }
    for d in order:
        if d.run_id is None:
            profile = snapshot.fused[d.rail].z_mm if d.rail in snapshot.fused else None
        else:
            profile = snapshot.run_profiles.get(d.run_id, {}).get(d.rail)
        y = (
            float(np.interp(d.peak_milepost_m, milepost, np.asarray(profile, dtype=float)))
            if profile is not None
            else float("nan")
        )
        if not math.isfinite(y):
            y = d.value_mm if d.kind == "difference" else 0.0
        columns["peak_milepost_m"].append(d.peak_milepost_m)
        columns["marker_y"].append(y)
        columns["where"].append(format_milepost(d.peak_milepost_m, 2 if spacing < 1 else 0))
        columns["rail"].append(d.rail)
        columns["kind"].append(d.kind)
        columns["value_mm"].append(d.value_mm)
        columns["limit_mm"].append(d.limit_mm)
        columns["length_m"].append(d.end_m - d.start_m)
        columns["run_id"].append(d.run_id or "")
        columns["source_label"].append("fused" if d.run_id is None else d.run_id)
        columns["view_half_width_m"].append(max(40.0, 3.0 * (d.end_m - d.start_m)))
        columns["is_fused"].append(d.run_id is None)
    out = {k: np.asarray(v) for k, v in columns.items()}
    for key in ("peak_milepost_m", "marker_y", "value_mm", "limit_mm", "length_m", "view_half_width_m"):
        out[key] = out[key].astype(float)
    for key in ("where", "rail", "kind", "run_id", "source_label"):
        out[key] = out[key].astype(str) if out[key].size else np.array([], dtype=str)
    out["is_fused"] = out["is_fused"].astype(bool)
    return DefectRows(out)


def track_table(snapshot: Any, spacing: float, plot_width: int, x_range: Any) -> tuple[Any, Any]:
    """The title and the table of the defect tracks (selecting a row centres the view on the place)."""
    from bokeh.models import Div

    track_rows = _track_rows(snapshot, spacing)
    columns = (
        ("where", "place (km+m)", "text"),
        ("rail", "rail", None),
        ("kind", "kind", None),
        ("latest_value_mm", "latest [mm]", "0.0"),
        ("growth_mm_per_year", "growth [mm/year]", "0.0"),
        ("growth_sd_mm_per_year", "± [mm/year]", "0.0"),
        ("depth_mm", "depth D1 [mm]", "0.0"),
        ("depth_growth_mm_per_year", "depth growth [mm/year]", "0.0"),
        ("runs", "runs (dated)", None),
        ("exceeded", "limits exceeded", None),
        ("next_limit", "next limit", None),
        ("reaches", "reaches it (95 % range)", None),
        ("new", "new", None),
    )
    track_table = _jump_table(track_rows, "defect-track-table", columns, plot_width, x_range)
    undated = [r.run_id for r in snapshot.runs if not r.started_utc]
    track_title = Div(
        text=f"<h2 style='font-size: 1.15em; margin: .6em 0 0 0;'>Defect tracks ({len(track_rows['where'])}): "
        "growth over the dated runs and when each limit is reached, most urgent first</h2>"
        + (
            f"<p style='color: #666; font-size: .85em; margin: 0;'>Runs without a date, left out of the growth: "
            f"{html.escape(', '.join(undated))}. Select a row to go to the place.</p>"
            if undated
            else "<p style='color: #666; font-size: .85em; margin: 0;'>Select a row to go to the place.</p>"
        ),
        name="defect-track-table-title",
    )
    return track_title, track_table


def _short_date(text: str | None) -> str:
    return text[:10] if text else "-"


def _track_rows(snapshot: Any, spacing: float) -> dict[str, Any]:
    """The defect tracks as table columns, most urgent first (:func:`trackcal.linemap.tracks.by_urgency`)."""
    keys = (
        "peak_milepost_m",
        "view_half_width_m",
        "where",
        "rail",
        "kind",
        "latest_value_mm",
        "growth_mm_per_year",
        "growth_sd_mm_per_year",
        "depth_mm",
        "depth_growth_mm_per_year",
        "runs",
        "exceeded",
        "next_limit",
        "reaches",
        "new",
    )
    numbers = (
        "peak_milepost_m",
        "view_half_width_m",
        "latest_value_mm",
        "growth_mm_per_year",
        "growth_sd_mm_per_year",
        "depth_mm",
        "depth_growth_mm_per_year",
    )
    columns: dict[str, list[Any]] = {key: [] for key in keys}
    for track in by_urgency(snapshot.defect_tracks):
        upcoming = next((f for f in track.forecasts if not f.reached), None)
        columns["peak_milepost_m"].append(float(track.peak_milepost_m))
        columns["view_half_width_m"].append(40.0)
        columns["where"].append(format_milepost(track.peak_milepost_m, 2 if spacing < 1 else 0))
        columns["rail"].append(track.rail)
        columns["kind"].append(track.kind)
        columns["latest_value_mm"].append(float(track.latest_value_mm))
        columns["growth_mm_per_year"].append(float(track.growth.rate_per_year))
        columns["growth_sd_mm_per_year"].append(float(track.growth.rate_sd_per_year))
        columns["depth_mm"].append(float(track.latest_depth_mm))
        columns["depth_growth_mm_per_year"].append(
            float(track.depth_growth.rate_per_year) if track.depth_growth else float("nan")
        )
        columns["runs"].append(f"{len(track.values_mm)} ({track.growth.count})")
        columns["exceeded"].append(
            ", ".join(f"{f.name} {f.limit_mm:g} mm" for f in track.forecasts if f.reached) or "-"
        )
        columns["next_limit"].append(f"{upcoming.name} {upcoming.limit_mm:g} mm" if upcoming else "-")
        columns["reaches"].append(
            f"{_short_date(upcoming.utc)} ({_short_date(upcoming.earliest_utc)} to "
            f"{_short_date(upcoming.latest_utc) if upcoming.latest_utc else 'open'})"
            if upcoming is not None and upcoming.utc
            else "-"
        )
        columns["new"].append("new" if track.new else "")
    out: dict[str, Any] = {}
    for key, values in columns.items():
        if key in numbers:
            out[key] = np.asarray(values, dtype=float)
        else:
            out[key] = np.asarray(values, dtype=str) if values else np.array([], dtype=str)
    return out


def trend_figures(snapshot: Any, runs: Sequence[Any], rails: Sequence[str], milepost_figure: Any) -> list[Any]:
    """The trend across dates: per-segment slope on the milepost axis, and sd against date."""
    from bokeh.models import ColumnDataSource, HoverTool

    dates = {r.run_id: _parse_utc(r.started_utc) for r in runs}
    rows = [row for row in snapshot.trend if math.isfinite(row.sd_mm)]
    if not rows:
        return []
    dated = all(dates.get(row.run_id) is not None for row in rows)
    order = {r.run_id: i for i, r in enumerate(runs)}

    def when(run_id: str) -> float:
        # years since the first run, or the run's place in time order where dates are missing
        if dated:
            first = min(d for d in dates.values() if d is not None)
            return (dates[run_id] - first).total_seconds() / (365.25 * 86400.0)
        return float(order.get(run_id, 0))

    def date_x(run_id: str) -> Any:
        # the run's abscissa on the date plot: its date [ms since 1970], or its place in time order
        return _epoch_ms(dates[run_id]) if dated else order.get(run_id, 0)

    slope_fig = milepost_figure(
        "trend-slope",
        "trend of the standard deviation per 200 m across the runs' dates (least-squares slope)",
        "slope [mm/year]" if dated else "slope [mm/run]",
        220,
    )
    date_fig = _date_figure(dated)
    hover_renderers = []
    for rail in rails:
        starts, slopes, widths, xs_multi, ys_multi = _segment_trends(rows, rail, when, date_x)
        colour = "#1f77b4" if rail == "left" else "#d62728"
        if starts:
            bars = slope_fig.vbar(
                x=starts,
                top=slopes,
                width=widths,
                fill_color=colour,
                line_color=None,
                alpha=0.7,
                legend_label=f"{rail} rail",
                name=f"trend-slope-{rail}",
            )
            hover_renderers.append(bars)
        date_fig.multi_line(
            xs=xs_multi, ys=ys_multi, line_color=colour, line_alpha=0.12, line_width=1, name=f"trend-segments-{rail}"
        )
        per_run: dict[str, list[float]] = {}
        for row in rows:
            if row.rail == rail:
                per_run.setdefault(row.run_id, []).append(row.sd_mm)
        ordered = sorted(per_run, key=when)
        mx = [date_x(r) for r in ordered]
        my = [float(np.median(per_run[r])) for r in ordered]
        source = ColumnDataSource({"x": mx, "y": my, "run": ordered})
        date_fig.line(
            "x",
            "y",
            source=source,
            line_color=colour,
            line_width=2.5,
            legend_label=f"{rail} rail, median",
            name=f"trend-median-{rail}",
        )
        marks = date_fig.scatter("x", "y", source=source, size=7, fill_color=colour, line_color="black")
        date_fig.add_tools(HoverTool(renderers=[marks], tooltips=[("run", "@run"), ("median sd [mm]", "@y{0.00}")]))
    for fig in (slope_fig, date_fig):
        if fig.legend:
            fig.legend.location = "top_left"
            fig.legend.click_policy = "hide"
    if not hover_renderers:
        # no segment seen by two runs at different times: no trend to draw, say so instead of an empty plot
        from bokeh.models import Div

        note = Div(
            text="<p style='color: #666;'>Trend of the standard deviation per 200 m: needs two runs over a "
            "segment at different dates; this map has none.</p>",
            name="trend-slope-note",
        )
        return [note, date_fig]
    return [slope_fig, date_fig]


def _date_figure(dated: bool) -> Any:
    """The plot of the standard deviation per 200 m against the date of the run (or the runs' time order)."""
    from bokeh.plotting import figure

    date_fig = figure(
        title="standard deviation per 200 m against the date of the run "
        "(faint: one segment; bold: median over the segments)",
        height=260,
        width=1200,
        sizing_mode="stretch_width",
        tools="pan,wheel_zoom,box_zoom,reset,save",
        x_axis_type="datetime" if dated else "linear",
        name="trend-by-date",
    )
    date_fig.toolbar.logo = None
    date_fig.yaxis.axis_label = "sd [mm]"
    date_fig.xaxis.axis_label = "date of the run" if dated else "run (time order)"
    if dated:
        from bokeh.models import DatetimeTickFormatter

        date_fig.xaxis.formatter = DatetimeTickFormatter(days="%Y-%m-%d", months="%Y-%m", years="%Y")
    return date_fig


def _segment_trends(rows: Sequence[Any], rail: str, when: Any, date_x: Any) -> tuple[list, list, list, list, list]:
    """One rail's 200 m segments: the least-squares slope of each
    seen at two times or more, as bars, and each one's series.

    ``when(run_id)`` is the run's time for the slope (years, or its place in
    time order), ``date_x(run_id)`` its abscissa on the date plot. Returns
    the bars' centres [m], slopes and widths [m], and the series' x and y.
    """
    width_shift = {"left": -0.25, "right": 0.25}
    segments: dict[float, list[Any]] = {}
    for row in rows:
        if row.rail == rail:
            segments.setdefault(row.segment_start_m, []).append(row)
    starts, slopes, widths = [], [], []
    xs_multi, ys_multi = [], []
    for start, group in sorted(segments.items()):
        group.sort(key=lambda r: when(r.run_id))
        t = np.array([when(r.run_id) for r in group])
        s = np.array([r.sd_mm for r in group])
        xs_multi.append([date_x(r.run_id) for r in group])
        ys_multi.append(list(s))
        if t.size >= 2 and np.ptp(t) > 0:
            slope = float(np.polyfit(t, s, 1)[0])
            segment_length = group[0].segment_end_m - group[0].segment_start_m
            starts.append(start + segment_length * (0.5 + width_shift.get(rail, 0.0) / 2))
            slopes.append(slope)
            widths.append(segment_length * 0.45)
    return starts, slopes, widths, xs_multi, ys_multi


def _epoch_ms(when: datetime) -> float:
    return when.timestamp() * 1000.0
