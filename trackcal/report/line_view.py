"""The line as a page: one self-contained, interactive HTML view of a line map.

:func:`write_line_view` turns a :class:`trackcal.linemap.snapshot.MapSnapshot`
into one HTML file that opens offline in any browser, with no server: on one
shared, zoomable milepost axis labelled in km+m, the fused profile of each
rail with its uncertainty band, every registered run (switchable from the
legend), the trolley survey where there is one, the NRV defects as markers
with a table that jumps to each, the position correction of every run, the
EN 13848-6 standard deviation per 200 m of every run and its trend across
the dates of the runs, under a header with the line, the runs, the parameter
files and the absolute frame.

Why Bokeh (standalone, INLINE resources)
----------------------------------------
- Its standalone output (:func:`bokeh.embed.file_html` with
  :data:`bokeh.resources.INLINE`) puts BokehJS itself into the file, so the
  page needs neither a server nor a network; Plotly's offline bundle would do
  the same but its script alone is 4.8 MB (plotly.min.js of plotly 7.2)
  against 1.95 MB for BokehJS with its widgets and table.
- Linked ranges, a legend that hides what is clicked and a DataTable widget
  are library features, so the page is declared in Python; the
  only JavaScript is four short callbacks that the library has no built-in
  model for (each says why where it is defined): the km+m tick formatter
  (:func:`trackcal.model.milepost.format_milepost` in JavaScript), the jump
  from a selected table row to its defect, the swap to finer arrays on
  zoom, and the other plots of a run following its legend entry (by name:
  ``js_link`` would leave the legend's glyphs blank after a zoom in Bokeh 3.9).
- Numeric columns travel as binary typed arrays (float32 here), which keeps
  a 30 km map with 20 runs small and quick to open.
- The browser tests drive the page through ``Bokeh.documents[0]``: every
  model the tests touch has a ``name``.

Long lines
----------
Every curve is decimated for display by :func:`minmax_decimate`: per bin of
equal width the smallest and the largest value, at their own mileposts, in
order, so that no peak is lost whatever the zoom; a gap (NaN) inside a bin is
kept as a break. The overview holds about ``overview_bins`` bins per curve
(a map short enough for at most four samples a bin is shown undecimated).
For zooming in, the page also carries finer copies: the fused profiles and
their bands first, at full resolution where ``detail_budget_bytes`` allows,
then the runs, at full resolution or min-max with the narrowest bins that
fit what is left. A small callback swaps a finer copy in once the view is
narrow enough for it to hold no more points than the overview. Defects are
drawn from the defect list of the map, never from a decimated curve.

The file is rendered in memory and written atomically
(:func:`trackcal.io.atomic.atomic_write_bytes`).
"""

from __future__ import annotations

import html
import math
import warnings
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from trackcal import __version__
from trackcal.io.atomic import atomic_write_bytes
from trackcal.linemap.snapshot import MapSnapshot
from trackcal.model.bands import WavelengthBand
from trackcal.model.milepost import format_milepost
from trackcal.model.rails import RAILS
from trackcal.positioning.registration import bandpass_finite
from trackcal.report.line_tables import DefectRows, defect_rows, defect_table, track_table, trend_figures

__all__ = [
    "LineViewSummary",
    "minmax_decimate",
    "band_envelope",
    "build_line_view",
    "write_line_view",
    "frame_text",
    "TROLLEY_BAND",
]

# The band the runs' profiles carry (the chain's output: D1+D2, 3-70 m): the trolley is drawn in it beside them, so
# that on the surveyed stretch like is compared with like; its raw survey is a legend switch away.
TROLLEY_BAND = WavelengthBand("D1+D2", 3.0, 70.0)


# Bytes of one float32 value in the file: 4 bytes, base64 encoded (4/3).
_BYTES_PER_VALUE = 4 * 4 / 3

# km+m tick labels: Bokeh has no formatter that splits a number into
# kilometres and metres, so the rule of format_milepost is repeated here
# (rounded first, so that 38999.7 reads 39+000); decimals follow the tick step.
_MILEPOST_TICKS_JS = """
const step = ticks.length > 1 ? Math.abs(ticks[1] - ticks[0]) : 1;
let decimals = 0;  // as many as the tick step needs, at most 3
while (decimals < 3 && Math.abs(step * 10 ** decimals - Math.round(step * 10 ** decimals)) > 1e-6) decimals++;
const scale = Math.pow(10, decimals);
const rounded = Math.round(Math.abs(tick) * scale);
const km = Math.floor(rounded / (1000 * scale));
const metres = (rounded - km * 1000 * scale) / scale;
const width = 3 + (decimals ? decimals + 1 : 0);
return (tick < 0 ? "-" : "") + km + "+" + metres.toFixed(decimals).padStart(width, "0");
"""


# A run's other glyphs follow its legend entry. Bokeh's js_link would do it, but a
# legend redraws its entries on any change of a model its items reach, and the
# link would bring every follower (and, through them, the zoom) into that reach,
# leaving the legend's glyphs blank after a zoom; linking by name keeps them out.
_FOLLOW_JS = """
for (const name of names) {
  const other = cb_obj.document.get_model_by_name(name);
  if (other !== null) other.visible = cb_obj.visible;
}
"""

# Finer arrays on zoom: a standalone page has no server to resample, so the
# finer copies are in the file and this callback only chooses and slices them
# (binary search on the sorted mileposts); it computes no value.
_DETAIL_JS = (
    "\nfunction lower(a, v) { let lo = 0, hi = a.length; while (lo < hi) { const m = (lo + hi) >> 1; "
    "if (a[m] < v) lo = m + 1; else hi = m; } return lo; }\n"
    """const span = x_range.end - x_range.start;
for (let i = 0; i < shown.length; i++) {
  const source = shown[i];
  if (source._overview === undefined) source._overview = source.data;  // the overview, as the file holds it
  const fine = span <= limits[i];
  if (!fine) {
    if (source.tags[0] !== "overview") { source.tags = ["overview"]; source.data = source._overview; }
    continue;
  }
  const from = detail[i].data, x = from.x;
  const a = Math.max(0, lower(x, x_range.start - span) - 1), b = Math.min(x.length, lower(x, x_range.end + span) + 1);
  const data = {};
  for (const key of Object.keys(from)) data[key] = from[key].slice(a, b);
  source.tags = ["detail"];
  source.data = data;
}
"""
)


@dataclass(frozen=True)
class LineViewSummary:
    """What :func:`write_line_view` wrote.

    Attributes
    ----------
    path
        The HTML file.
    size_bytes
        Its size [bytes].
    overview_bin_m
        Width of a display bin in the overview [m] (the grid spacing: not
        decimated).
    fused_detail_bin_m, run_detail_bin_m
        Width of a bin of the finer copies of the fused profiles and of the
        runs [m] (the grid spacing where they are at full resolution; the
        overview's where there is no finer copy).
    fused_detail_span_m, run_detail_span_m
        Views at most this wide show the finer copies [m].
    curve_count
        Number of profile curves (runs and fused, both rails).
    """

    path: Path
    size_bytes: int
    overview_bin_m: float
    fused_detail_bin_m: float
    fused_detail_span_m: float
    run_detail_bin_m: float
    run_detail_span_m: float
    curve_count: int


def minmax_decimate(x: np.ndarray, y: np.ndarray, bin_size: int) -> tuple[np.ndarray, np.ndarray]:
    """Min-max decimation: per bin of ``bin_size`` samples, its extremes, in order.

    Parameters
    ----------
    x
        Abscissae, increasing (mileposts [m]).
    y
        Values, NaN where unknown.
    bin_size
        Samples per bin (1: no decimation).

    Returns
    -------
    x, y
        The samples kept, in their original order: in every bin the smallest
        and the largest finite value (one sample where they coincide) and, in
        a bin that holds a NaN, its first NaN, so that a line drawn through
        the result breaks where the data do. At most ``3 ceil(n / bin_size)``
        samples; every value is one of the input samples (nothing is
        interpolated).
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.ndim != 1 or x.shape != y.shape:
        raise ValueError(f"x and y must be 1-D of one length, got {x.shape} and {y.shape}")
    if int(bin_size) < 1:
        raise ValueError(f"bin_size must be at least 1, got {bin_size}")
    bin_size = int(bin_size)
    n = y.size
    if bin_size == 1 or n <= 2:
        return x.copy(), y.copy()
    bins = -(-n // bin_size)
    padded = np.full(bins * bin_size, np.nan)
    padded[:n] = y
    blocks = padded.reshape(bins, bin_size)
    missing = np.isnan(blocks)
    missing[-1, n - (bins - 1) * bin_size :] = False  # the padding is not a gap in the data
    offset = np.arange(bins) * bin_size
    lowest = np.where(np.isnan(blocks), np.inf, blocks).argmin(axis=1) + offset
    highest = np.where(np.isnan(blocks), -np.inf, blocks).argmax(axis=1) + offset
    empty = np.all(np.isnan(blocks), axis=1)
    keep = [lowest[~empty], highest[~empty]]
    has_gap = missing.any(axis=1)
    keep.append(missing[has_gap].argmax(axis=1) + offset[has_gap])
    index = np.unique(np.concatenate(keep))
    index = index[index < n]
    return x[index], y[index]


def band_envelope(
    x: np.ndarray, lower: np.ndarray, upper: np.ndarray, bin_size: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A band decimated so that it still contains every sample of the original.

    Per bin of ``bin_size`` samples, the smallest ``lower`` and the largest
    ``upper``, held from the bin's first to its last abscissa (two points per
    bin); a bin without a finite value gives NaN (a break).
    """
    x = np.asarray(x, dtype=float)
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    bin_size = max(1, int(bin_size))
    if bin_size == 1:
        return x.copy(), lower.copy(), upper.copy()
    n = x.size
    bins = -(-n // bin_size)
    first = np.arange(bins) * bin_size
    last = np.minimum(first + bin_size, n) - 1
    pad = np.full(bins * bin_size, np.nan)
    pad[:n] = lower
    with warnings.catch_warnings():
        # an empty bin is meant to give NaN: numpy's "All-NaN slice" warning says just that
        warnings.simplefilter("ignore", RuntimeWarning)
        low = np.nanmin(pad.reshape(bins, bin_size), axis=1)
        pad[:n] = upper
        high = np.nanmax(pad.reshape(bins, bin_size), axis=1)
    xs = np.column_stack([x[first], x[last]]).ravel()
    return xs, np.repeat(low, 2), np.repeat(high, 2)


# Up to this many samples per display bin the page shows every sample instead.
_FULL_RESOLUTION_BELOW_BIN = 4


def _copy_bytes(samples: int, values_full: float, values_per_bin: float, bin_size: int) -> float:
    """Bytes of a finer copy: ``values_full`` values per sample
    at full resolution, at most ``values_per_bin`` per bin."""
    values = samples * values_full if bin_size == 1 else samples * values_per_bin / bin_size
    return values * _BYTES_PER_VALUE


def _finest_bin(samples: int, values_full: float, values_per_bin: float, budget_bytes: float, overview_bin: int) -> int:
    """The narrowest bin (1, 2, 4, ...) whose copy fits the budget; ``overview_bin`` if none does."""
    bin_size = 1
    while bin_size < overview_bin and _copy_bytes(samples, values_full, values_per_bin, bin_size) > budget_bytes:
        bin_size *= 2
    return min(bin_size, overview_bin)


def _f32(values: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.float32)


def _palette(count: int) -> list[str]:
    from bokeh.palettes import Category10_10, Category20_20, Turbo256

    if count <= 10:
        return list(Category10_10[:count])
    if count <= 20:
        return list(Category20_20[:count])
    return [Turbo256[int(i)] for i in np.linspace(10, 245, count)]


def _grid_spacing(milepost: np.ndarray) -> float:
    if milepost.size < 2:
        raise ValueError("the map grid needs at least two points")
    step = float(np.median(np.diff(milepost)))
    if not step > 0:
        raise ValueError("the map grid must increase")
    return step


def _check_snapshot(snapshot: Any) -> None:
    if not isinstance(snapshot, MapSnapshot):
        raise TypeError(f"write_line_view needs a MapSnapshot, got {type(snapshot).__name__}")
    n = np.asarray(snapshot.milepost_m).size
    for record in snapshot.runs:
        rails = snapshot.run_profiles.get(record.run_id)
        if rails is None:
            raise ValueError(f"run {record.run_id!r} has no profile in the map")
        for rail, z in rails.items():
            if np.asarray(z).size != n:
                raise ValueError(f"run {record.run_id!r}, rail {rail!r}: {np.asarray(z).size} values on a grid of {n}")
    for rail, fused in snapshot.fused.items():
        if np.asarray(fused.z_mm).size != n:
            raise ValueError(f"fused rail {rail!r}: {np.asarray(fused.z_mm).size} values on a grid of {n}")


def _header_html(snapshot: Any, summary_lines: Sequence[str], generated: str, colours: dict[str, str]) -> str:
    import bokeh  # lazily, as everywhere in this module: only the line view needs Bokeh

    e = html.escape
    milepost = np.asarray(snapshot.milepost_m, dtype=float)
    parts = [
        "<div style=\"font-family: -apple-system, 'Segoe UI', Helvetica, Arial, sans-serif; color: #222;\">",
        f'<h1 style="font-size: 1.5em; margin: 0 0 .2em 0;">Line map: {e(snapshot.line)}</h1>',
        f'<p style="margin: 0 0 .4em 0;">{format_milepost(milepost[0])} to {format_milepost(milepost[-1])} '
        f"({milepost[-1] - milepost[0]:.0f} m, grid {_grid_spacing(milepost):g} m), "
        f"{len(snapshot.runs)} runs, {sum(1 for d in snapshot.defects if d.run_id is None)} NRV "
        f"defects on the fused profile.</p>",
    ]
    frame = e(frame_text(snapshot.frame)) or "not recorded"
    parts.append(f'<p style="margin: 0 0 .4em 0;"><b>Frame</b>: {frame}</p>')
    files = (
        "; ".join(f"{e(name)} (sha256 {e(sha[:12])})" for sha, name in snapshot.parameter_files.items())
        or "none recorded"
    )
    parts.append(f'<p style="margin: 0 0 .4em 0;"><b>Parameter files</b>: {files}</p>')
    parts.append('<table style="border-collapse: collapse; font-size: .85em;">')
    heads = [
        "run",
        "name",
        "started (UTC)",
        "vehicle",
        "parameters",
        "direction",
        "speed km/h",
        "extent",
        "status",
        "correlation",
        "correction rms m",
    ]
    parts.append(
        "<tr>"
        + "".join(f'<th style="border: 1px solid #ccc; padding: 2px 6px; background: #f0f0f0;">{h}</th>' for h in heads)
        + "</tr>"
    )
    for record in snapshot.runs:
        name = snapshot.parameter_files.get(record.parameter_file_sha256, record.parameter_file_sha256[:12])
        cells = [
            f'<span style="color: {colours[record.run_id]}; font-weight: bold;">&#9632;</span> {e(record.run_id)}',
            e(record.name),
            e(record.started_utc or "-"),
            e(record.vehicle),
            e(name),
            e(record.direction),
            f"{record.speed_min_km_per_h:.0f}-{record.speed_max_km_per_h:.0f}",
            f"{format_milepost(record.milepost_start_m)} to {format_milepost(record.milepost_end_m)}",
            e(record.status),
            "-" if not math.isfinite(record.correlation) else f"{record.correlation:.3f}",
            "-" if not math.isfinite(record.correction_rms_m) else f"{record.correction_rms_m:.2f}",
        ]
        parts.append(
            "<tr>" + "".join(f'<td style="border: 1px solid #ccc; padding: 2px 6px;">{c}</td>' for c in cells) + "</tr>"
        )
    parts.append("</table>")
    parts.append(
        '<p style="color: #666; font-size: .8em; margin: .4em 0 0 0;">'
        + " ".join(e(line) for line in summary_lines)
        + f" Generated {e(generated)} by trackcal {e(__version__)} with Bokeh {e(bokeh.__version__)}.</p>"
    )
    parts.append("</div>")
    return "\n".join(parts)


_UNITS = (("_km_h", "km/h", 0), ("_mm", "mm", 2), ("_m", "m", 2), ("_s", "s", 3))


def frame_text(frame: dict[str, Any]) -> str:
    """The map's frame as a reader reads it: ``gps_sd_m: 0.620275`` -> ``GPS sd 0.62 m``; numbers with their units."""
    parts = []
    for key, value in frame.items():
        name, unit, decimals = str(key), "", None
        for suffix, suffix_unit, suffix_decimals in _UNITS:
            if name.endswith(suffix):
                name, unit, decimals = name[: -len(suffix)], suffix_unit, suffix_decimals
                break
        name = name.replace("_", " ").replace("gps", "GPS").replace("rms", "RMS")
        if isinstance(value, bool) or value is None:
            text = "-" if value is None else ("yes" if value else "no")
        elif isinstance(value, (int, np.integer)):
            text = f"{int(value)}{' ' + unit if unit else ''}"
        elif isinstance(value, (float, np.floating)):
            if not math.isfinite(float(value)):
                text = "-"
            else:
                text = (
                    f"{float(value):+.{decimals}f}"
                    if "split" in name and decimals is not None
                    else (f"{float(value):.{decimals}f}" if decimals is not None else f"{float(value):.3g}")
                )
                text += f" {unit}" if unit else ""
        else:
            text = str(value)
        parts.append(f"{name}: {text}")
    return "; ".join(parts)


def build_line_view(
    snapshot: Any,
    *,
    overview_bins: int = 3000,
    detail_budget_bytes: float = 18e6,
    plot_width: int = 1200,
    profile_height: int = 300,
    generated: str | None = None,
) -> tuple[Any, dict[str, Any]]:
    """The Bokeh layout of the page and the figures of its decimation.

    Parameters
    ----------
    snapshot
        The map (:class:`trackcal.linemap.snapshot.MapSnapshot`).
    overview_bins
        Display bins per curve over the whole line (each gives at most three
        points).
    detail_budget_bytes
        Bytes the finer copies of the profiles may take in the file.
    plot_width, profile_height
        Size of the plots [px] (the width stretches with the window).
    generated
        Time stamp printed in the header (default: now, UTC).

    Returns
    -------
    layout, figures
        The Bokeh layout and the fields of :class:`LineViewSummary` from
        ``overview_bin_m`` on.
    """
    # Bokeh is imported here: only the line view needs it.
    from bokeh.layouts import column
    from bokeh.models import Div

    _check_snapshot(snapshot)
    milepost = np.asarray(snapshot.milepost_m, dtype=float)
    spacing = _grid_spacing(milepost)
    runs = list(snapshot.runs)
    colours = dict(zip([r.run_id for r in runs], _palette(len(runs))))
    rails = [rail for rail in RAILS if rail in snapshot.fused] + [r for r in snapshot.fused if r not in RAILS]
    generated = generated or datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    plan = _decimation(milepost.size, len(rails), len(runs), overview_bins, detail_budget_bytes, spacing)
    page = _Page(milepost, spacing, plan, plot_width)

    linked: dict[str, list[Any]] = {r.run_id: [] for r in runs}
    defects = defect_rows(snapshot, spacing)
    figures_out: list[Any] = [
        _profile_figure(page, snapshot, rail, rail_number == 0, runs, colours, defects, linked, profile_height)
        for rail_number, rail in enumerate(rails)
    ]
    figures_out.append(_correction_figure(page, snapshot, runs, colours, linked))
    figures_out.append(_sd_figure(page, snapshot, colours, linked))
    figures_out.extend(trend_figures(snapshot, runs, rails, page.milepost_figure))

    # every other view of a run follows its legend entry on the first profile plot
    _link_followers(runs, linked)
    page.swap_detail_on_zoom()
    table = defect_table(defects, plot_width, page.x_range)
    track_title, tracks = track_table(snapshot, spacing, plot_width, page.x_range)

    header = Div(
        text=_header_html(snapshot, _summary_lines(plan, spacing), generated, colours),
        sizing_mode="stretch_width",
        name="header",
    )
    table_title = Div(
        text=f"<h2 style='font-size: 1.15em; margin: .6em 0 0 0;'>NRV defects ({len(defects)})</h2>",
        name="defect-table-title",
    )
    layout = column(
        header,
        *figures_out[: len(rails) + 1],
        table_title,
        table,
        track_title,
        tracks,
        *figures_out[len(rails) + 1 :],
        sizing_mode="stretch_width",
        name="line-view",
    )
    whole = float(milepost[-1] - milepost[0])
    facts = {
        "overview_bin_m": plan.overview_bin * spacing,
        "fused_detail_bin_m": min(plan.fused_bin, plan.overview_bin) * spacing,
        "fused_detail_span_m": plan.fused_span_m if plan.fused_bin < plan.overview_bin else whole,
        "run_detail_bin_m": min(plan.run_bin, plan.overview_bin) * spacing,
        "run_detail_span_m": plan.run_span_m if plan.run_bin < plan.overview_bin else whole,
        "curve_count": plan.curve_count,
    }
    return layout, facts


@dataclass(frozen=True)
class _Decimation:
    """How the page shows its curves: the overview's bin, the finer copies' bins and the view widths they serve [m]."""

    overview_bin: int
    fused_bin: int  # the fused profiles, their bands and the trolley
    run_bin: int
    fused_span_m: float
    run_span_m: float
    curve_count: int


def _decimation(
    n: int, rail_count: int, run_count: int, overview_bins: int, detail_budget_bytes: float, spacing: float
) -> _Decimation:
    """The overview's bins over the whole line, and the finest copies of the curves that fit the budget."""
    overview_bin = max(1, -(-n // max(1, int(overview_bins))))
    if overview_bin <= _FULL_RESOLUTION_BELOW_BIN:
        overview_bin = 1  # min-max would keep most samples anyway: show every one
    curve_count = rail_count * (1 + run_count)
    # finer copies for zooming: the fused profiles (and their bands) first, at full resolution if
    # they fit the budget, then the runs at the narrowest min-max bins that fit what is left
    fused_bin = _finest_bin(n * rail_count, 5.0, 12.0, detail_budget_bytes, overview_bin)
    left_over = detail_budget_bytes - _copy_bytes(n * rail_count, 5.0, 12.0, fused_bin) * (fused_bin < overview_bin)
    run_bin = _finest_bin(n * rail_count * run_count, 2.0, 6.0, left_over, overview_bin)
    # a view this wide holds no more points of the finer copy than the overview holds
    fused_span = float(overview_bins) * fused_bin * spacing
    run_span = float(overview_bins) * run_bin * spacing
    return _Decimation(overview_bin, fused_bin, run_bin, fused_span, run_span, curve_count)


class _Page:
    """The page's shared milepost axis, its plots on it, and the curves' sources (the overview, and finer copies)."""

    def __init__(self, milepost: np.ndarray, spacing: float, plan: _Decimation, plot_width: int):
        from bokeh.models import CustomJSTickFormatter, Range1d

        self.milepost, self.spacing, self.plan, self.plot_width = milepost, spacing, plan, plot_width
        self.x_range = Range1d(
            float(milepost[0]),
            float(milepost[-1]),
            bounds=(float(milepost[0]), float(milepost[-1])),
            min_interval=20 * spacing,
            name="milepost-range",
        )
        self.tick_formatter = CustomJSTickFormatter(code=_MILEPOST_TICKS_JS, name="milepost-formatter")
        self.tools = "xpan,xwheel_zoom,box_zoom,reset,save"
        # the sources shown now, their finer copies, and the widest view [m] each copy serves
        self.shown_sources: list[Any] = []
        self.detail_sources: list[Any] = []
        self.limits: list[float] = []

    def milepost_figure(self, name: str, title: str, y_label: str, height: int) -> Any:
        """A plot on the shared milepost axis (km+m ticks, horizontal pan and zoom)."""
        from bokeh.plotting import figure

        fig = figure(
            title=title,
            name=name,
            x_range=self.x_range,
            height=height,
            width=self.plot_width,
            tools=self.tools,
            active_scroll="xwheel_zoom",
            active_drag="xpan",
            sizing_mode="stretch_width",
            output_backend="canvas",
            min_border_left=70,
            min_border_right=20,
        )
        fig.xaxis.formatter = self.tick_formatter
        fig.xaxis.axis_label = "milepost [km+m]"
        fig.yaxis.axis_label = y_label
        fig.toolbar.logo = None
        return fig

    def multires(
        self, name: str, overview: dict[str, np.ndarray], detail: dict[str, np.ndarray], detail_bin: int, span: float
    ) -> Any:
        """The source shown (the overview), its finer copy kept for zooming in where it is finer."""
        from bokeh.models import ColumnDataSource

        shown = ColumnDataSource({k: _f32(v) for k, v in overview.items()}, name=name, tags=["overview"])
        if detail_bin < self.plan.overview_bin:
            self.shown_sources.append(shown)
            self.detail_sources.append(ColumnDataSource({k: _f32(v) for k, v in detail.items()}, name=f"{name}-detail"))
            self.limits.append(span)
        return shown

    def curve(self, name: str, y: np.ndarray, detail_bin: int, span: float) -> Any:
        """A curve on the milepost grid, min-max decimated for the overview and for its finer copy."""
        overview_bin = self.plan.overview_bin
        x_o, y_o = minmax_decimate(self.milepost, y, overview_bin)
        x_d, y_d = minmax_decimate(self.milepost, y, detail_bin) if detail_bin < overview_bin else (x_o, y_o)
        return self.multires(name, {"x": x_o, "y": y_o}, {"x": x_d, "y": y_d}, detail_bin, span)

    def swap_detail_on_zoom(self) -> None:
        """The callback that shows the finer copies once the view is narrow enough (none without copies)."""
        from bokeh.models import CustomJS

        if self.shown_sources:
            self.x_range.js_on_change(
                "start",
                CustomJS(
                    args=dict(
                        x_range=self.x_range, shown=self.shown_sources, detail=self.detail_sources, limits=self.limits
                    ),
                    code=_DETAIL_JS,
                ),
            )


_DEFECT_HOVER = [
    ("defect", "@kind"),
    ("rail", "@rail"),
    ("where", "@where"),
    ("value [mm]", "@value_mm{0.0}"),
    ("limit [mm]", "@limit_mm{0.0}"),
    ("from", "@source_label"),
]


def _profile_figure(
    page: _Page,
    snapshot: Any,
    rail: str,
    first_rail: bool,
    runs: Sequence[Any],
    colours: dict[str, str],
    defect_rows: "DefectRows",
    linked: dict[str, list[Any]],
    profile_height: int,
) -> Any:
    """One rail's plot: the fused profile and its band, the trolley, every run, the defects, a legend above.

    The runs' entries go into the legend of the first rail's plot only;
    each run's glyphs are added to ``linked`` (they follow that entry).
    """
    from bokeh.models import ColumnDataSource, HoverTool, Legend, LegendItem

    plan, milepost = page.plan, page.milepost
    fused = snapshot.fused[rail]
    z = np.asarray(fused.z_mm, dtype=float)
    sd = np.asarray(fused.sd_mm, dtype=float)
    fig = page.milepost_figure(
        f"profile-{rail}", f"{rail} rail: vertical profile (positive up)", "z [mm]", profile_height
    )
    items = []
    # the band: two standard uncertainties either side of the fused profile (95 %)
    lower, upper = z - 2 * sd, z + 2 * sd
    xb, lb, ub = band_envelope(milepost, lower, upper, plan.overview_bin)
    xd, ld, ud = band_envelope(milepost, lower, upper, plan.fused_bin)
    band_source = page.multires(
        f"band-{rail}", {"x": xb, "y1": lb, "y2": ub}, {"x": xd, "y1": ld, "y2": ud}, plan.fused_bin, plan.fused_span_m
    )
    band = fig.varea(
        x="x", y1="y1", y2="y2", source=band_source, fill_color="#7f7f7f", fill_alpha=0.3, name=f"band-{rail}"
    )
    # the trolley under the runs and the fused profile, which are what the page is about
    trolley_items = _trolley_curves(page, fig, snapshot, rail)
    run_renderers = []
    for record in runs:
        profile = snapshot.run_profiles[record.run_id].get(rail)
        if profile is None:
            continue
        source = page.curve(
            f"run-{record.run_id}-{rail}-source", np.asarray(profile, dtype=float), plan.run_bin, plan.run_span_m
        )
        renderer = fig.line(
            "x",
            "y",
            source=source,
            line_color=colours[record.run_id],
            line_width=1,
            line_alpha=0.75,
            name=f"run-{record.run_id}-{rail}",
        )
        run_renderers.append((record, renderer))
    fused_source = page.curve(f"fused-{rail}-source", z, plan.fused_bin, plan.fused_span_m)
    fused_line = fig.line("x", "y", source=fused_source, line_color="black", line_width=1.6, name=f"fused-{rail}")
    items.append(LegendItem(label="fused", renderers=[fused_line]))
    items.append(LegendItem(label="fused ± 2 sd", renderers=[band]))
    items.extend(trolley_items)
    # defects: from the defect list, placed on the full-resolution profile they were found on
    hover_renderers = []
    run_items = []
    for record, renderer in run_renderers:
        rows = defect_rows.subset(rail=rail, run_id=record.run_id)
        members = [renderer]
        if rows["peak_milepost_m"].size:
            marks = fig.scatter(
                "peak_milepost_m",
                "marker_y",
                source=ColumnDataSource(rows),
                marker="circle",
                size=6,
                fill_color=colours[record.run_id],
                line_color=colours[record.run_id],
                name=f"defect-markers-{record.run_id}-{rail}",
            )
            members.append(marks)
            hover_renderers.append(marks)
        if first_rail:
            run_items.append(LegendItem(label=record.run_id, renderers=members))
        linked[record.run_id].extend(members)
    # the fused profile's defects last: on top of the runs' own
    fused_defects = ColumnDataSource(defect_rows.subset(rail=rail, fused=True), name=f"defects-fused-{rail}")
    fused_markers = fig.scatter(
        "peak_milepost_m",
        "marker_y",
        source=fused_defects,
        marker="inverted_triangle",
        size=11,
        fill_color="#ff7f0e",
        line_color="black",
        name=f"defect-markers-{rail}",
    )
    items.append(LegendItem(label="NRV defect (fused)", renderers=[fused_markers]))
    items.extend(run_items)
    hover_renderers.insert(0, fused_markers)
    fig.add_tools(HoverTool(renderers=hover_renderers, tooltips=_DEFECT_HOVER))
    # above the plot, in rows: every milepost plot keeps the same width, so their axes line up
    legend = Legend(
        items=items,
        click_policy="hide",
        location="top_left",
        label_text_font_size="8pt",
        orientation="horizontal",
        ncols=min(len(items), 12),
        spacing=6,
        padding=3,
        glyph_width=16,
        margin=2,
        name=f"legend-{rail}",
    )
    fig.add_layout(legend, "above")
    return fig


def _trolley_curves(page: _Page, fig: Any, snapshot: Any, rail: str) -> list[Any]:
    """The trolley survey on a rail's plot, in the runs' band and raw (hidden);
    their legend items (none without one)."""
    from bokeh.models import LegendItem

    trolley = snapshot.trolley.get(rail) if snapshot.trolley else None
    if trolley is None or not np.isfinite(np.asarray(trolley, dtype=float)).any():
        return []
    plan = page.plan
    # at the fused profiles' resolution: it is their reference; in their band, the raw survey hidden until asked for
    raw = np.asarray(trolley, dtype=float)
    banded = bandpass_finite(raw, page.spacing, TROLLEY_BAND)
    trolley_source = page.curve(f"trolley-{rail}-source", banded, plan.fused_bin, plan.fused_span_m)
    trolley_line = fig.line(
        "x",
        "y",
        source=trolley_source,
        line_color="#d62728",
        line_width=2.2,
        line_dash="dashed",
        name=f"trolley-{rail}",
    )
    trolley_item = LegendItem(label=f"trolley ({TROLLEY_BAND.name}, as the profiles)", renderers=[trolley_line])
    raw_source = page.curve(f"trolley-raw-{rail}-source", raw, plan.fused_bin, plan.fused_span_m)
    raw_line = fig.line(
        "x",
        "y",
        source=raw_source,
        line_color="#9467bd",
        line_width=1.4,
        line_dash="dotted",
        name=f"trolley-raw-{rail}",
        visible=False,
    )
    raw_item = LegendItem(label="trolley raw (click to show)", renderers=[raw_line])
    return [trolley_item, raw_item]


def _correction_figure(
    page: _Page, snapshot: Any, runs: Sequence[Any], colours: dict[str, str], linked: dict[str, list[Any]]
) -> Any:
    """The position correction of every run (added to its GPS position), or a note where the map has none."""
    from bokeh.models import Div

    correction_fig = page.milepost_figure(
        "corrections", "position correction of each run (added to its GPS position)", "correction [m]", 220
    )
    for record in runs:
        c = snapshot.corrections_m.get(record.run_id)
        if c is None:
            continue
        cx, cy = minmax_decimate(page.milepost, np.asarray(c, dtype=float), page.plan.overview_bin)
        renderer = correction_fig.line(
            x=_f32(cx),
            y=_f32(cy),
            line_color=colours[record.run_id],
            line_width=1.3,
            name=f"correction-{record.run_id}",
        )
        linked[record.run_id].append(renderer)
    return (
        correction_fig
        if correction_fig.renderers
        else Div(text="<p style='color: #666;'>Position corrections: none in this map.</p>", name="corrections-note")
    )


def _sd_figure(page: _Page, snapshot: Any, colours: dict[str, str], linked: dict[str, list[Any]]) -> Any:
    """EN 13848-6: the standard deviation per 200 m of every run, or a note where the map has none."""
    from bokeh.models import Div

    sd_fig = page.milepost_figure(
        "sd-per-200m", "EN 13848-6 standard deviation per 200 m (solid left, dashed right)", "sd [mm]", 220
    )
    dashes = {"left": "solid", "right": "dashed"}
    by_run: dict[tuple[str, str], list[Any]] = {}
    for row in snapshot.trend:
        by_run.setdefault((row.run_id, row.rail), []).append(row)
    for (run_id, rail), rows in by_run.items():
        rows.sort(key=lambda r: r.segment_start_m)
        xs = np.ravel([[r.segment_start_m, r.segment_end_m, np.nan] for r in rows])
        ys = np.ravel([[r.sd_mm, r.sd_mm, np.nan] for r in rows])
        renderer = sd_fig.line(
            x=_f32(xs),
            y=_f32(ys),
            line_color=colours.get(run_id, "gray"),
            line_width=1.5,
            line_dash=dashes.get(rail, "dotted"),
            name=f"sd-{run_id}-{rail}",
        )
        linked.setdefault(run_id, []).append(renderer)
    return (
        sd_fig
        if sd_fig.renderers
        else Div(text="<p style='color: #666;'>Standard deviation per 200 m: none in this map.</p>", name="sd-note")
    )


def _link_followers(runs: Sequence[Any], linked: dict[str, list[Any]]) -> None:
    """Each run's other glyphs follow its first one (its legend entry on the first profile plot), by name."""
    from bokeh.models import CustomJS

    for record in runs:
        leader, *followers = linked[record.run_id] or [None]
        if followers:
            leader.js_on_change("visible", CustomJS(args=dict(names=[f.name for f in followers]), code=_FOLLOW_JS))


def _summary_lines(plan: _Decimation, spacing: float) -> list[str]:
    """What the header says about the decimation and how to use the page."""

    def copies(label: str, detail_bin: int, span: float) -> str:
        if detail_bin >= plan.overview_bin:
            return ""
        kind = "full resolution" if detail_bin == 1 else f"min-max in {detail_bin * spacing:g} m bins"
        return f" {label} at {kind} in views up to {span:.0f} m wide;"

    return [
        (
            "Every curve is shown at full resolution;"
            if plan.overview_bin == 1
            else f"Curves are shown min-max decimated in bins of {plan.overview_bin * spacing:g} m over the whole line;"
        )
        + copies("the fused profiles", plan.fused_bin, plan.fused_span_m)
        + copies("the runs", plan.run_bin, plan.run_span_m)
        + " no extreme of a bin is lost and the defects come from the map's defect list.",
        "Click a legend entry to hide or show it; scroll to zoom, drag to pan; select a defect row to go to it.",
    ]


def write_line_view(
    snapshot: Any,
    path: str | Path,
    *,
    title: str | None = None,
    overview_bins: int = 3000,
    detail_budget_bytes: float = 18e6,
    generated: str | None = None,
) -> LineViewSummary:
    """Write the map as one self-contained, interactive HTML page.

    Parameters
    ----------
    snapshot
        The map (:class:`trackcal.linemap.snapshot.MapSnapshot`).
    path
        The HTML file to write (its folder is created).
    title
        Title of the page (default: ``"line map: <line>"``).
    overview_bins
        Display bins per curve over the whole line.
    detail_budget_bytes
        Bytes the finer copies of the profiles may take in the file; full
        resolution where they fit.
    generated
        Time stamp printed in the header (default: now, UTC).

    Returns
    -------
    LineViewSummary
    """
    # Bokeh is imported here: only the line view needs it.
    from bokeh.embed import file_html
    from bokeh.resources import INLINE

    layout, facts = build_line_view(
        snapshot, overview_bins=overview_bins, detail_budget_bytes=detail_budget_bytes, generated=generated
    )
    page = file_html(layout, resources=INLINE, title=title or f"line map: {snapshot.line}")
    data = page.encode("utf-8")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, data)
    return LineViewSummary(path=path, size_bytes=len(data), **facts)
