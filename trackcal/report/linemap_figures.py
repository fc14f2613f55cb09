"""Figures of a line map: runs before and after registration, position corrections, fused profile, trend per 200 m.

Each function reads a :class:`trackcal.linemap.snapshot.MapSnapshot` (nothing
else), draws on the axes it is given (``ax=``) or on a new figure, and returns
the figure; matplotlib is imported inside (through
:func:`trackcal.report.figures.new_figure`, Agg canvas, no pyplot).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from trackcal.linemap.snapshot import MapSnapshot
from trackcal.model.bands import WavelengthBand
from trackcal.positioning.registration import bandpass_finite, warp
from trackcal.report.document import ReportSection
from trackcal.report.figures import format_milepost_axis, new_figure

__all__ = [
    "plot_registered_runs",
    "plot_runs_before_after",
    "plot_corrections",
    "plot_fused_against_trolley",
    "plot_trend",
    "plot_fused_against_survey",
    "linemap_section",
    "gps_placed_profile",
    "close",
]

D1D2 = WavelengthBand("D1+D2", 3.0, 70.0)


def close(figure: Any) -> None:
    """Release a figure made here (no pyplot state to clear; drops the canvas)."""
    figure.clear()


def _legend(ax: Any, **kwargs: Any) -> None:
    if any(not line.get_label().startswith("_") for line in ax.get_lines()):
        ax.legend(**kwargs)


def _ax(ax: Any, figsize=(10.0, 4.0)) -> Any:
    return ax if ax is not None else new_figure(figsize).add_subplot()


def _window(snapshot: MapSnapshot, window_m: tuple[float, float] | None) -> slice:
    grid = snapshot.milepost_m
    if window_m is None:
        covered = np.zeros(grid.size, bool)
        for profiles in snapshot.run_profiles.values():
            for values in profiles.values():
                covered |= np.isfinite(values)
        index = np.flatnonzero(covered)
        if not index.size:
            return slice(0, 0)
        middle = int(index[index.size // 2])
        half = int(round(60.0 / (grid[1] - grid[0])))
        return slice(max(middle - half, 0), middle + half)
    return slice(int(np.searchsorted(grid, window_m[0])), int(np.searchsorted(grid, window_m[1])))


def gps_placed_profile(snapshot: MapSnapshot, run_id: str, rail: str) -> np.ndarray:
    """A run's profile where its own (GPS) positions put it, on the map grid: the registration undone."""
    grid = snapshot.milepost_m
    correction = snapshot.corrections_m[run_id]
    z = snapshot.run_profiles[run_id][rail]
    # the sample at absolute a came from own position a - c(a)
    return warp(grid, z, -np.nan_to_num(correction, nan=0.0), grid)


def plot_registered_runs(
    snapshot: MapSnapshot,
    *,
    rail: str = "left",
    window_m: tuple[float, float] | None = None,
    band: WavelengthBand = D1D2,
    ax: Any = None,
) -> Any:
    """Every run's band-passed profile overlaid after registration (with the fused profile and the trolley)."""
    ax = _ax(ax)
    grid = snapshot.milepost_m
    spacing = float(grid[1] - grid[0]) if grid.size > 1 else 0.25
    window = _window(snapshot, window_m)
    for record in snapshot.runs:
        values = snapshot.run_profiles[record.run_id].get(rail)
        if values is None:
            continue
        ax.plot(grid[window], bandpass_finite(values, spacing, band)[window], lw=0.8, alpha=0.7, label=record.run_id)
    if rail in snapshot.fused:
        ax.plot(
            grid[window],
            bandpass_finite(snapshot.fused[rail].z_mm, spacing, band)[window],
            color="k",
            lw=1.6,
            label="fused",
        )
    if rail in snapshot.trolley and np.any(np.isfinite(snapshot.trolley[rail][window])):
        ax.plot(
            grid[window],
            bandpass_finite(snapshot.trolley[rail], spacing, band)[window],
            color="#1f77b4",
            lw=1.2,
            ls="--",
            label="trolley",
        )
    ax.set_ylabel(f"{rail} rail, {band.shortest_m:g}-{band.longest_m:g} m [mm]")
    ax.set_title(f"{len(snapshot.runs)} runs after registration, {rail} rail")
    format_milepost_axis(ax)
    _legend(ax, fontsize=7, ncol=2)
    return ax.figure


def plot_runs_before_after(
    snapshot: MapSnapshot,
    *,
    rail: str = "left",
    window_m: tuple[float, float] | None = None,
    band: WavelengthBand = D1D2,
    fig: Any = None,
) -> Any:
    """Two panels: the runs where their GPS put them, and after registration."""
    fig = fig if fig is not None else new_figure((10.0, 6.5))
    top, bottom = fig.subplots(2, 1, sharex=True)
    grid = snapshot.milepost_m
    spacing = float(grid[1] - grid[0]) if grid.size > 1 else 0.25
    window = _window(snapshot, window_m)
    for record in snapshot.runs:
        if rail not in snapshot.run_profiles[record.run_id]:
            continue
        before = bandpass_finite(gps_placed_profile(snapshot, record.run_id, rail), spacing, band)
        after = bandpass_finite(snapshot.run_profiles[record.run_id][rail], spacing, band)
        top.plot(grid[window], before[window], lw=0.8, alpha=0.8, label=record.run_id)
        bottom.plot(grid[window], after[window], lw=0.8, alpha=0.8, label=record.run_id)
    top.set_title(f"on GPS positions ({rail} rail, {band.shortest_m:g}-{band.longest_m:g} m)")
    bottom.set_title("after registration to the line map")
    for ax in (top, bottom):
        ax.set_ylabel("[mm]")
    format_milepost_axis(bottom)
    _legend(top, fontsize=7, ncol=2)
    return fig


def plot_corrections(snapshot: MapSnapshot, *, ax: Any = None) -> Any:
    """Position correction along the line per run (own position to the map's absolute frame), with its uncertainty."""
    ax = _ax(ax)
    grid = snapshot.milepost_m
    for record in snapshot.runs:
        correction = snapshot.corrections_m[record.run_id]
        line = ax.plot(grid, correction, lw=1.0, label=f"{record.run_id} ({record.status})")[0]
        sd = snapshot.correction_sd_m.get(record.run_id)
        if sd is not None:
            ax.fill_between(grid, correction - sd, correction + sd, color=line.get_color(), alpha=0.12, lw=0)
    if "left" in snapshot.fused:
        error = snapshot.fused["left"].absolute_error_m
        ax.plot(grid, error, color="k", ls=":", lw=1.2, label="map's absolute error (1 sd)")
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_ylabel("position correction [m]")
    ax.set_title("position correction per run (added to its GPS milepost)")
    format_milepost_axis(ax)
    _legend(ax, fontsize=7, ncol=2)
    return ax.figure


def plot_fused_against_trolley(
    snapshot: MapSnapshot, *, rail: str = "left", band: WavelengthBand = D1D2, ax: Any = None
) -> Any:
    """The fused profile against the trolley on the surveyed stretch, with its per-point uncertainty."""
    ax = _ax(ax)
    grid = snapshot.milepost_m
    spacing = float(grid[1] - grid[0]) if grid.size > 1 else 0.25
    trolley = snapshot.trolley.get(rail)
    window = slice(0, grid.size)
    if trolley is not None and np.any(np.isfinite(trolley)):
        index = np.flatnonzero(np.isfinite(trolley))
        window = slice(int(index[0]), int(index[-1]) + 1)
    fused = snapshot.fused[rail]
    z = bandpass_finite(fused.z_mm, spacing, band)
    ax.plot(grid[window], z[window], color="#d62728", lw=1.2, label=f"fused ({int(np.max(fused.n_runs[window]))} runs)")
    ax.fill_between(
        grid[window], (z - fused.sd_mm)[window], (z + fused.sd_mm)[window], color="#d62728", alpha=0.2, lw=0
    )
    if trolley is not None:
        ax.plot(grid[window], bandpass_finite(trolley, spacing, band)[window], color="#1f77b4", lw=1.2, label="trolley")
    ax.set_ylabel(f"{rail} rail, {band.shortest_m:g}-{band.longest_m:g} m [mm]")
    ax.set_title("fused map against the trolley survey")
    format_milepost_axis(ax)
    _legend(ax, fontsize=8)
    return ax.figure


def plot_trend(snapshot: MapSnapshot, *, rail: str = "left", ax: Any = None) -> Any:
    """EN 13848-6 standard deviation of D1 per 200 m segment, one line per run (in time order)."""
    ax = _ax(ax)
    rows = [t for t in snapshot.trend if t.rail == rail]
    for record in snapshot.runs:
        mine = sorted((t for t in rows if t.run_id == record.run_id), key=lambda t: t.segment_start_m)
        if not mine:
            continue
        centres = [0.5 * (t.segment_start_m + t.segment_end_m) for t in mine]
        ax.plot(
            centres,
            [t.sd_mm for t in mine],
            marker="o",
            ms=3,
            lw=1.0,
            label=f"{record.run_id} {record.started_utc or ''}",
        )
    ax.set_ylabel(f"SD of D1 per 200 m, {rail} rail [mm]")
    ax.set_title("track quality per 200 m (EN 13848-6) per run")
    format_milepost_axis(ax)
    _legend(ax, fontsize=7, ncol=2)
    return ax.figure


def linemap_section(
    snapshot: MapSnapshot,
    *,
    window_m: tuple[float, float] | None = None,
    trolley: tuple[np.ndarray, dict[str, np.ndarray]] | None = None,
    rail: str = "left",
    text: str = "",
):
    """A report section on a line map: its runs (table),
    before/after registration, corrections, fused against the trolley.

    ``trolley`` (mileposts and ``rail -> z``) compares the fused profile with a
    survey beyond the map's own (for instance the validation run's).
    """
    rows = [["run", "started (UTC)", "direction", "speed [km/h]", "status", "r after", "correction rms [m]"]]
    for record in snapshot.runs:
        rows.append(
            [
                record.run_id,
                record.started_utc or "-",
                record.direction,
                f"{record.speed_min_km_per_h:.0f}-{record.speed_max_km_per_h:.0f}",
                record.status,
                f"{record.correlation:.3f}",
                f"{record.correction_rms_m:.2f}",
            ]
        )
    figures = [plot_runs_before_after(snapshot, rail=rail, window_m=window_m), plot_corrections(snapshot)]
    if trolley is not None:
        figures.append(plot_fused_against_survey(snapshot, trolley, rail=rail, window_m=window_m))
    elif snapshot.trolley:
        figures.append(plot_fused_against_trolley(snapshot, rail=rail))
    figures.append(plot_trend(snapshot, rail=rail))
    frame = snapshot.frame
    summary = (
        f"{len(snapshot.runs)} runs in the line map; frame: {frame.get('anchor')}; GPS error of the runs "
        f"{frame.get('gps_sd_m', float('nan')):.2f} m ({frame.get('gps_sd_source')}); "
        f"estimated absolute position error of the "
        f"fused map {frame.get('absolute_error_rms_m', float('nan')):.2f} m rms."
    )
    return ReportSection(
        "Line map: runs registered by their profile",
        (text + "\n\n" if text else "") + summary,
        figures=figures,
        tables=[rows],
    )


def plot_fused_against_survey(
    snapshot: MapSnapshot,
    trolley: tuple[np.ndarray, dict[str, np.ndarray]],
    *,
    rail: str = "left",
    window_m: tuple[float, float] | None = None,
    band: WavelengthBand = D1D2,
    ax: Any = None,
) -> Any:
    """The fused profile against a survey given as (mileposts, rail -> z) over a window, with its uncertainty."""
    ax = _ax(ax)
    grid = snapshot.milepost_m
    spacing = float(grid[1] - grid[0]) if grid.size > 1 else 0.25
    window = _window(snapshot, window_m)
    fused = snapshot.fused[rail]
    z = bandpass_finite(fused.z_mm, spacing, band)
    survey_m, survey_z = trolley
    on_grid = np.interp(grid, survey_m, survey_z[rail], left=np.nan, right=np.nan)
    reference = bandpass_finite(on_grid, spacing, band)
    ax.plot(grid[window], reference[window], color="#1f77b4", lw=1.2, label="trolley")
    ax.plot(
        grid[window],
        z[window],
        color="#d62728",
        lw=1.0,
        label=f"fused map ({int(np.nanmax(fused.n_runs[window]))} runs)",
    )
    ax.fill_between(
        grid[window], (z - fused.sd_mm)[window], (z + fused.sd_mm)[window], color="#d62728", alpha=0.2, lw=0
    )
    both = np.isfinite(z[window]) & np.isfinite(reference[window])
    r = float(np.corrcoef(z[window][both], reference[window][both])[0, 1]) if both.sum() > 10 else float("nan")
    ax.set_title(f"fused map against the trolley, {rail} rail, {band.shortest_m:g}-{band.longest_m:g} m (r {r:.3f})")
    ax.set_ylabel("[mm]")
    format_milepost_axis(ax)
    _legend(ax, fontsize=8)
    return ax.figure
