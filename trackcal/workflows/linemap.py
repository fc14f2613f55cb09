"""Line-map workflows: a processed run into a map, and what the map commands write (show, export, trend).

The store is :mod:`trackcal.linemap.store`; these functions bind it to
processing results and to the output files of the run format
(``profile.csv``, ``defects.csv``), always written all or nothing.
"""

from __future__ import annotations

import datetime as dt
import json
from pathlib import Path
from typing import Any

import numpy as np

from trackcal import __version__
from trackcal.errors import InputError
from trackcal.io.atomic import atomic_output_dir
from trackcal.io.csv_table import csv_field
from trackcal.io.outputs import write_defects_csv, write_profile_csv
from trackcal.io.text import write_utf8
from trackcal.linemap.snapshot import MapSnapshot
from trackcal.linemap.tracks import by_urgency, parse_utc
from trackcal.model.milepost import format_milepost
from trackcal.report import linemap_figures as figures
from trackcal.report.figures import save_figure
from trackcal.workflows.process import processing_log_text
from trackcal.model.rails import RAILS

__all__ = [
    "write_registered_outputs",
    "export_map",
    "map_summary",
    "trend_table",
    "write_trend",
    "registered_profile",
    "maintenance_rows",
    "write_maintenance_list",
    "MAINTENANCE_COLUMNS",
    "LIMIT_NAMES",
]


def registered_profile(snapshot: MapSnapshot, run_id: str) -> tuple[np.ndarray, dict[str, np.ndarray | None]]:
    """A run's profile in the map's absolute frame, cropped to where it has values."""
    grid = snapshot.milepost_m
    profiles = snapshot.run_profiles[run_id]
    covered = np.zeros(grid.size, bool)
    for values in profiles.values():
        covered |= np.isfinite(values)
    index = np.flatnonzero(covered)
    window = slice(int(index[0]), int(index[-1]) + 1) if index.size else slice(0, 0)
    return grid[window], {rail: (profiles[rail][window] if rail in profiles else None) for rail in RAILS}


def _provenance(snapshot: MapSnapshot, what: str) -> dict[str, Any]:
    return {
        "trackcal_version": __version__,
        "made_by": what,
        "map": snapshot.path,
        "line": snapshot.line,
        "runs": [record.run_id for record in snapshot.runs],
        "frame": {k: (v if not isinstance(v, float) or np.isfinite(v) else None) for k, v in snapshot.frame.items()},
    }


def write_registered_outputs(added, processed, run, out_dir: str | Path) -> dict[str, Path]:
    """DIR/profile.csv and DIR/defects.csv of the registered run (absolute frame of the map) and its processing log."""
    snapshot = added.snapshot
    run_id = added.record.run_id
    milepost, z = registered_profile(snapshot, run_id)
    defects = [d for d in snapshot.defects if d.run_id == run_id]
    log = processed.log(run)
    registration = added.registration
    log["line_map"] = {
        "map": snapshot.path,
        "run_id": run_id,
        "status": added.record.status,
        "correlation": None if registration is None else registration.correlation,
        "correlation_on_gps_positions": None if registration is None else registration.correlation_before,
        "global_lag_m": None if registration is None else registration.global_lag_m,
        "correction_rms_m": added.record.correction_rms_m,
        "registration_s": None if registration is None else registration.elapsed_s,
        "frame": _provenance(snapshot, "trackcal process --map")["frame"],
        "notes": list(added.notes),
    }
    log["notes"] = (
        list(log["notes"])
        + [f"line map: {note}" for note in added.notes]
        + [
            f"line map: profile and defects in the map's absolute frame "
            f"({snapshot.frame.get('anchor')}), run {run_id}, status {added.record.status}"
        ]
    )
    names = {
        "profile": "profile.csv",
        "defects": "defects.csv",
        "log_json": "processing-log.json",
        "log_text": "processing-log.txt",
    }
    out_dir = Path(out_dir)
    with atomic_output_dir(out_dir) as staging:
        write_profile_csv(staging / names["profile"], milepost, z["left"], z["right"])
        write_defects_csv(staging / names["defects"], defects)
        write_utf8(staging / names["log_json"], json.dumps(log, indent=2, default=_json_default) + "\n")
        write_utf8(staging / names["log_text"], processing_log_text(log))
    return {key: out_dir / name for key, name in names.items()}


def _json_default(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def export_map(snapshot: MapSnapshot, out_dir: str | Path) -> dict[str, Path]:
    """The fused profile (profile.csv), its defects (defects.csv),
    its uncertainty (fused-uncertainty.csv) and provenance."""
    grid = snapshot.milepost_m
    covered = np.zeros(grid.size, bool)
    for rail in RAILS:
        if rail in snapshot.fused:
            covered |= np.isfinite(snapshot.fused[rail].z_mm)
    if not covered.any():
        raise InputError(snapshot.path or "map", "the map holds no run: nothing to export")
    index = np.flatnonzero(covered)
    window = slice(int(index[0]), int(index[-1]) + 1)
    out_dir = Path(out_dir)
    names = {
        "profile": "profile.csv",
        "defects": "defects.csv",
        "uncertainty": "fused-uncertainty.csv",
        "provenance": "provenance.json",
    }
    with atomic_output_dir(out_dir) as staging:
        write_profile_csv(
            staging / names["profile"],
            grid[window],
            snapshot.fused["left"].z_mm[window],
            snapshot.fused["right"].z_mm[window],
        )
        write_defects_csv(staging / names["defects"], [d for d in snapshot.defects if d.run_id is None])
        columns = ["milepost_m"]
        values = [grid[window]]
        for rail in RAILS:
            fused = snapshot.fused[rail]
            columns += [f"sd_{rail}_mm", f"n_runs_{rail}", f"absolute_error_{rail}_m"]
            values += [fused.sd_mm[window], fused.n_runs[window], fused.absolute_error_m[window]]
        lines = [",".join(columns)]
        for row in zip(*values):
            lines.append(",".join(_cell(v) for v in row))
        write_utf8(staging / names["uncertainty"], "\n".join(lines) + "\n")
        provenance = _provenance(snapshot, "trackcal map export")
        provenance["outliers"] = [o.__dict__ for o in snapshot.outliers]
        write_utf8(staging / names["provenance"], json.dumps(provenance, indent=2, default=_json_default) + "\n")
    return {key: out_dir / name for key, name in names.items()}


def _cell(value) -> str:
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    value = float(value)
    return "NaN" if not np.isfinite(value) else f"{value:.6g}"


def map_summary(snapshot: MapSnapshot) -> str:
    """What ``trackcal map show`` prints: the runs, coverage, registration quality and the frame."""
    lines = [f"line map {snapshot.path}", f"line: {snapshot.line}", f"runs: {len(snapshot.runs)}"]
    if not snapshot.runs:
        return "\n".join(lines) + "\n"
    grid = snapshot.milepost_m
    lines.append(
        f"{'run':<40} {'started (UTC)':<21} {'dir':<4} {'km/h':>9} "
        f"{'from m':>9} {'to m':>9} {'status':<10} {'r':>6} {'corr rms m':>10}"
    )
    for record in snapshot.runs:
        lines.append(
            f"{record.run_id[:40]:<40} {record.started_utc or '-':<21} {record.direction[:3]:<4} "
            f"{record.speed_min_km_per_h:4.0f}-{record.speed_max_km_per_h:<4.0f} "
            f"{record.milepost_start_m:9.1f} {record.milepost_end_m:9.1f} "
            f"{record.status:<10} {record.correlation:6.3f} {record.correction_rms_m:10.2f}"
        )
    for rail in RAILS:
        fused = snapshot.fused.get(rail)
        if fused is None:
            continue
        covered = fused.n_runs > 0
        if covered.any():
            lines.append(
                f"coverage, {rail} rail: {grid[covered][0]:.1f}-{grid[covered][-1]:.1f} m, runs per point "
                f"{int(fused.n_runs[covered].min())}-{int(fused.n_runs[covered].max())} "
                f"(median {np.median(fused.n_runs[covered]):.0f}); "
                f"fused uncertainty median {np.nanmedian(fused.sd_mm[covered]):.2f} mm; "
                f"absolute position error median {np.nanmedian(fused.absolute_error_m[covered]):.2f} m"
            )
    frame = snapshot.frame
    lines.append(
        f"frame: {frame.get('anchor')}; GPS runs {frame.get('gps_runs')}, "
        f"GPS error {frame.get('gps_sd_m', float('nan')):.2f} m "
        f"({frame.get('gps_sd_source')}); absolute error rms {frame.get('absolute_error_rms_m', float('nan')):.2f} m"
    )
    split = frame.get("direction_split_m")
    if isinstance(split, float) and np.isfinite(split):
        lines.append(
            f"GPS runs towards increasing minus towards decreasing mileposts: {split:+.2f} m "
            "(about 2 v tau where positions lag by tau; 0 expected)"
        )
    fused_defects = [d for d in snapshot.defects if d.run_id is None]
    lines.append(
        f"NRV defects of the fused profile: {len(fused_defects)}; "
        f"defect tracks {len(snapshot.defect_tracks)}, new in the "
        f"latest run covering them: {sum(1 for t in snapshot.defect_tracks if t.new and len(snapshot.runs) > 1)}"
    )
    if snapshot.outliers:
        lines.append(f"outlier stretches left out of the fused profile: {len(snapshot.outliers)}")
    return "\n".join(lines) + "\n"


def trend_table(snapshot: MapSnapshot) -> list[dict[str, Any]]:
    """Per rail and 200 m segment: the D1 standard deviation of every run and its trend (least squares over time).

    The trend is per year over the dated runs wherever the map holds at least two dated runs; runs without a
    date are then left out of the fit and named in ``runs_left_out`` (they do not turn it into a trend per run).
    Only a map with fewer than two dated runs gets a trend per run (in the order added).
    """
    order = {record.run_id: index for index, record in enumerate(snapshot.runs)}
    dates = {record.run_id: parse_utc(record.started_utc) for record in snapshot.runs}
    dates = {run_id: year for run_id, year in dates.items() if year is not None}
    use_dates = len(dates) >= 2
    rows = []
    keys = sorted({(t.rail, t.segment_start_m, t.segment_end_m) for t in snapshot.trend})
    for rail, start, end in keys:
        entries = [t for t in snapshot.trend if (t.rail, t.segment_start_m, t.segment_end_m) == (rail, start, end)]
        entries.sort(key=lambda t: (dates.get(t.run_id, -np.inf), order[t.run_id]))
        fitted = [t for t in entries if t.run_id in dates] if use_dates else entries
        x = np.array([dates[t.run_id] if use_dates else order[t.run_id] for t in fitted], float)
        y = np.array([t.sd_mm for t in fitted])
        slope = float(np.polyfit(x, y, 1)[0]) if len(fitted) >= 2 and np.ptp(x) > 0 else float("nan")
        every = np.array([t.sd_mm for t in entries])
        row = {
            "rail": rail,
            "segment_start_m": start,
            "segment_end_m": end,
            "runs": len(entries),
            "sd_mean_mm": float(np.mean(every)),
            "sd_first_mm": float(y[0] if y.size else every[0]),
            "sd_last_mm": float(y[-1] if y.size else every[-1]),
            "trend_mm_per_year" if use_dates else "trend_mm_per_run": slope,
            "runs_left_out": [t.run_id for t in entries if use_dates and t.run_id not in dates],
        }
        row["sd_by_run_mm"] = {t.run_id: t.sd_mm for t in entries}
        rows.append(row)
    return rows


def write_trend(snapshot: MapSnapshot, out_dir: str | Path) -> dict[str, Path]:
    """trend.csv (segment x run), trend-summary.csv (per segment: trend), defect-growth.csv and the figures."""
    rows = trend_table(snapshot)
    run_ids = [record.run_id for record in snapshot.runs]
    out_dir = Path(out_dir)
    names = {
        "trend": "trend.csv",
        "summary": "trend-summary.csv",
        "defects": "defect-growth.csv",
        "provenance": "provenance.json",
        "figure_trend": "trend-per-200m.png",
        "figure_corrections": "corrections.png",
        "figure_overlay": "runs-registered.png",
    }
    with atomic_output_dir(out_dir) as staging:
        lines = ["run_id,started_utc,rail,segment_start_m,segment_end_m,sd_d1_mm"]
        for t in snapshot.trend:
            lines.append(
                f"{t.run_id},{t.started_utc or ''},{t.rail},{t.segment_start_m:.1f},{t.segment_end_m:.1f},{t.sd_mm:.4f}"
            )
        write_utf8(staging / names["trend"], "\n".join(lines) + "\n")
        trend_key = "trend_mm_per_year" if rows and "trend_mm_per_year" in rows[0] else "trend_mm_per_run"
        lines = [f"rail,segment_start_m,segment_end_m,runs,sd_first_mm,sd_last_mm,sd_mean_mm,{trend_key},runs_left_out"]
        for row in rows:
            lines.append(
                f"{row['rail']},{row['segment_start_m']:.1f},{row['segment_end_m']:.1f},{row['runs']},{row['sd_first_mm']:.4f},"
                f"{row['sd_last_mm']:.4f},{row['sd_mean_mm']:.4f},"
                f"{_cell(row[trend_key])},{' '.join(row['runs_left_out'])}"
            )
        write_utf8(staging / names["summary"], "\n".join(lines) + "\n")
        rows = maintenance_rows(snapshot)
        columns = MAINTENANCE_COLUMNS + [f"value_mm[{r}]" for r in run_ids]
        for row, followed in zip(rows, by_urgency(snapshot.defect_tracks)):
            values = dict(followed.values_mm)
            row.update({f"value_mm[{r}]": _cell(values[r]) if r in values else "" for r in run_ids})
        lines = _maintenance_header(snapshot, "trackcal map trend") + [",".join(columns)]
        lines += [",".join(csv_field(str(row[c])) for c in columns) for row in rows]
        write_utf8(staging / names["defects"], "\n".join(lines) + "\n")
        write_utf8(
            staging / names["provenance"],
            json.dumps(_provenance(snapshot, "trackcal map trend"), indent=2, default=_json_default) + "\n",
        )
        for key, plot in (
            ("figure_trend", figures.plot_trend),
            ("figure_corrections", figures.plot_corrections),
            ("figure_overlay", figures.plot_registered_runs),
        ):
            figure = plot(snapshot)
            save_figure(figure, staging / names[key], dpi=110)
            figures.close(figure)
    return {key: out_dir / name for key, name in names.items()}


LIMIT_NAMES = ("nrv", "alert", "intervention", "immediate_action")
MAINTENANCE_COLUMNS = (
    [
        "rank",
        "km",
        "peak_milepost_m",
        "rail",
        "kind",
        "latest_value_mm",
        "latest_run_id",
        "latest_utc",
        "limits_exceeded",
        "growth_mm_per_year",
        "growth_sd_mm_per_year",
        "depth_mm",
        "depth_growth_mm_per_year",
        "depth_growth_sd_mm_per_year",
        "dated_runs",
        "undated_runs",
        "runs",
        "runs_beyond_limit",
        "new",
        "first_run_id",
    ]
    + [f"{prefix}_{name}_utc" for name in LIMIT_NAMES for prefix in ("reaches", "earliest", "latest")]
    + [f"limit_{name}_mm" for name in LIMIT_NAMES]
)


def maintenance_rows(snapshot: MapSnapshot) -> list[dict[str, Any]]:
    """One row per defect track, most urgent first:
    where, what, the latest value, the growth and when each limit is reached.

    ``growth_mm_per_year`` is the change of ``|value|`` per year (positive: getting worse) over the dated runs;
    ``depth_mm`` and ``depth_growth_*`` the same of the depth of the feature (its D1 level, on which the EN 13848-5
    limits are judged);
    ``reaches_<limit>_utc`` the date the fitted growth crosses the limit, ``earliest_``/``latest_`` its 95 % range
    (empty: no growth, or open-ended); a limit that does not apply to the kind is empty.
    """
    rows = []
    for rank, followed in enumerate(by_urgency(snapshot.defect_tracks), start=1):
        forecasts = {f.name: f for f in followed.forecasts}
        row: dict[str, Any] = {
            "rank": rank,
            "km": format_milepost(followed.peak_milepost_m, 1),
            "peak_milepost_m": round(followed.peak_milepost_m, 2),
            "rail": followed.rail,
            "kind": followed.kind,
            "latest_value_mm": _rounded(followed.latest_value_mm, 2),
            "latest_run_id": followed.latest_run_id,
            "latest_utc": followed.latest_utc or "",
            "limits_exceeded": " ".join(f.name for f in followed.forecasts if f.reached),
            "growth_mm_per_year": _rounded(followed.growth.rate_per_year, 2),
            "growth_sd_mm_per_year": _rounded(followed.growth.rate_sd_per_year, 2),
            "depth_mm": _rounded(followed.latest_depth_mm, 2),
            "depth_growth_mm_per_year": _rounded(followed.depth_growth.rate_per_year, 2)
            if followed.depth_growth
            else "",
            "depth_growth_sd_mm_per_year": _rounded(followed.depth_growth.rate_sd_per_year, 2)
            if followed.depth_growth
            else "",
            "dated_runs": followed.growth.count,
            "undated_runs": " ".join(followed.undated_run_ids),
            "runs": len(followed.values_mm),
            "runs_beyond_limit": len(followed.detected_in),
            "new": str(followed.new).lower(),
            "first_run_id": followed.first_run_id,
        }
        for name in LIMIT_NAMES:
            forecast = forecasts.get(name)
            row[f"reaches_{name}_utc"] = (forecast.utc or "") if forecast else ""
            row[f"earliest_{name}_utc"] = (forecast.earliest_utc or "") if forecast else ""
            row[f"latest_{name}_utc"] = (forecast.latest_utc or "") if forecast else ""
            row[f"limit_{name}_mm"] = _rounded(forecast.limit_mm, 1) if forecast else ""
        rows.append(row)
    return rows


def _rounded(value: float, decimals: int) -> float | str:
    return round(float(value), decimals) if np.isfinite(value) else ""


def _maintenance_header(snapshot: MapSnapshot, command: str) -> list[str]:
    """``#`` lines that say how the list was made (a CSV reader skips them with ``comment="#"``)."""
    limits = snapshot.limits
    level = limits.get("en_13848-5")
    dated = sum(1 for r in snapshot.runs if r.started_utc)
    undated = [r.run_id for r in snapshot.runs if not r.started_utc]
    lines = [
        f"# made by {command} (trackcal {__version__}) from {snapshot.path} at "
        f"{dt.datetime.now(dt.timezone.utc):%Y-%m-%dT%H:%M:%SZ}",
        f"# line {snapshot.line}; {len(snapshot.runs)} runs, {dated} dated; frame: {snapshot.frame.get('anchor')}",
        f"# limits: NRV 7-3-5.5 (data/standards/nrv_7-3-5-5.yaml) "
        f"at line speed {limits.get('line_speed_km_h', float('nan')):.0f} km/h, "
        f"variation {limits.get('nrv_variation_limit_mm', float('nan')):g} mm, difference "
        f"{(limits.get('nrv_7-3-5-5') or {}).get('difference_mm', float('nan')):g} mm",
    ]
    if isinstance(level, dict):
        lines.append(
            f"# EN 13848-5 (data/standards/en_13848-5_longitudinal_level.yaml) class {level['speed_class']}: alert "
            f"{level['alert']:g}, intervention {level['intervention']:g}, "
            f"immediate action {level['immediate_action']:g} mm "
            "(|D1 level|, kind level_d1)"
        )
    elif level:
        lines.append(f"# EN 13848-5: {level}")
    lines.append(
        "# growth: Huber-weighted line of |value| (and of |depth|, the D1 level of the feature, on which the EN limits "
        "are judged) against the date of the run, over the dated runs"
        + (f"; left out (no date): {' '.join(undated)}" if undated else "")
    )
    lines.append(
        "# sorted by urgency: gravest limit exceeded, then soonest limit reached, then value over its first limit"
    )
    return lines


def write_maintenance_list(snapshot: MapSnapshot, out_dir: str | Path) -> dict[str, Path]:
    """DIR/defects.csv: the defect tracks of the map, most urgent first
    (:func:`maintenance_rows`), and DIR/provenance.json."""
    out_dir = Path(out_dir)
    names = {"defects": "defects.csv", "provenance": "provenance.json"}
    lines = _maintenance_header(snapshot, "trackcal map defects") + [",".join(MAINTENANCE_COLUMNS)]
    lines += [",".join(csv_field(str(row[c])) for c in MAINTENANCE_COLUMNS) for row in maintenance_rows(snapshot)]
    provenance = _provenance(snapshot, "trackcal map defects")
    provenance["limits"] = snapshot.limits
    with atomic_output_dir(out_dir) as staging:
        write_utf8(staging / names["defects"], "\n".join(lines) + "\n")
        write_utf8(staging / names["provenance"], json.dumps(provenance, indent=2, default=_json_default) + "\n")
    return {key: out_dir / name for key, name in names.items()}
