"""The demo's line map: the calibration run and a few more runs of the default line, registered by their profile.

:func:`demo_line_map` builds ``DIR/line-map.sqlite`` from the demo's run (its
survey cut to the calibration stretch, so that the map is anchored only
there, as in service) and from more runs of the same line simulated on the
fly (other days: other GPS errors, other speeds), each processed with the
demo's calibrated parameter set; it returns the figures of the registration
for the report and the agreement of the fused map with the trolley on the
validation window.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

__all__ = ["DemoRun", "DEMO_RUNS", "demo_line_map", "simulate_line_run"]


@dataclass(frozen=True)
class DemoRun:
    """One more run of the default line: GPS seed, factor on the line's target speeds (clipped to 30-80 km/h), start time."""

    gps_seed: int
    speed_factor: float
    started_utc: str


DEMO_RUNS = (
    DemoRun(101, 0.80, "2026-03-02T07:40:00Z"),
    DemoRun(102, 1.10, "2026-06-15T16:05:00Z"),
    DemoRun(103, 0.90, "2026-09-21T11:20:00Z"),
)


def simulate_line_run(config_path: str | Path, gps_seed: int, speed_factor: float, *, name: str, trolley: bool = False):
    """A run of the line of ``config_path`` on another day: the same track, its own GPS errors and speeds.

    The track, sensor and vehicle streams of the config's seed are kept (the
    same line); the GPS errors come from ``gps_seed``.
    """
    import yaml

    from trackcal.simulate import simulate
    from trackcal.simulate.config import parse_config
    from trackcal.simulate.gps import simulate_gps
    from trackcal.simulate.runner import _height_function

    with open(config_path, encoding="utf-8") as handle:
        document = yaml.safe_load(handle)
    document = copy.deepcopy(document)
    document["name"] = name
    for target in document["speed"]["targets"]:
        target["speed_kmh"] = float(np.clip(target["speed_kmh"] * speed_factor, 30.0, 80.0))
    config = parse_config(document)
    simulation = simulate(config)
    gps, gps_truth = simulate_gps(config.gps, simulation.motion, simulation.alignment, config.line.crs, _height_function(config),
                                  np.random.default_rng(gps_seed))
    simulation.run.gps = gps
    simulation.gps_truth = gps_truth
    if not trolley:
        simulation.run.trolley = None
    return simulation


def _cut_survey(run, stretch_m: tuple[float, float], margin_m: float = 1.0):
    trolley = run.trolley
    milepost = np.asarray(trolley.milepost_m)
    keep = (milepost >= stretch_m[0] - margin_m) & (milepost <= stretch_m[1] + margin_m)
    cut = dataclasses.replace(
        trolley, x_m=trolley.x_m[keep], y_m=trolley.y_m[keep], z_left_mm=trolley.z_left_mm[keep],
        z_right_mm=trolley.z_right_mm[keep], milepost_m=milepost[keep],
    )
    return dataclasses.replace(run, trolley=cut)


def demo_line_map(
    run,
    processed,
    parameters,
    parameter_file: Path,
    options,
    out_dir: str | Path,
    stretch_m: tuple[float, float],
    window_m: tuple[float, float],
    *,
    config_path: str | Path | None = None,
    runs: tuple[DemoRun, ...] = DEMO_RUNS,
    echo: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Build the demo's line map; returns the snapshot, its report section and figures on the validation window."""
    from trackcal.linemap.store import add_run
    from trackcal.model.bands import EN13848_BANDS
    from trackcal.positioning.registration import REGISTRATION_BAND, bandpass_finite
    from trackcal.report.linemap_figures import gps_placed_profile, linemap_section
    from trackcal.simulate import default_line_config
    from trackcal.workflows.process import process_run

    out_dir = Path(out_dir)
    final = out_dir / "line-map.sqlite"
    handle, temporary = tempfile.mkstemp(dir=out_dir, prefix=".line-map.", suffix=".sqlite")
    os.close(handle)
    os.unlink(temporary)
    temporary = Path(temporary)
    config_path = config_path or default_line_config()
    try:
        added = add_run(temporary, processed, _cut_survey(run, stretch_m), parameter_file=parameter_file, started_utc="2026-01-12T09:00:00Z")
        for number, spec in enumerate(runs, start=1):
            simulation = simulate_line_run(config_path, spec.gps_seed, spec.speed_factor, name=f"{run.metadata.name}-day{number}")
            result = process_run(simulation.run, parameters, options)
            added = add_run(temporary, result, simulation.run, parameter_file=parameter_file, started_utc=spec.started_utc)
        os.replace(temporary, final)
    finally:
        for suffix in ("", "-wal", "-shm"):
            Path(str(temporary) + suffix).unlink(missing_ok=True)
    snapshot = added.snapshot
    grid = snapshot.milepost_m
    spacing = float(grid[1] - grid[0])
    inside = (grid >= window_m[0]) & (grid <= window_m[1])
    survey = (np.asarray(run.trolley.milepost_m), {"left": run.trolley.z_left_mm, "right": run.trolley.z_right_mm})
    rows = [["run", "rail", "r D1 on GPS positions", "r D1 registered", "r D1+D2 on GPS positions", "r D1+D2 registered"]]
    agreement: dict[str, dict[str, float]] = {}
    for rail in ("left", "right"):
        truth = np.interp(grid, survey[0], survey[1][rail], left=np.nan, right=np.nan)
        for record in snapshot.runs:
            figures = []
            for band in (EN13848_BANDS["D1"], REGISTRATION_BAND):
                for values in (gps_placed_profile(snapshot, record.run_id, rail), snapshot.run_profiles[record.run_id][rail]):
                    figures.append(_r(bandpass_finite(values, spacing, band), bandpass_finite(truth, spacing, band), inside))
            rows.append([record.run_id, rail] + [f"{value:.3f}" for value in (figures[0], figures[1], figures[2], figures[3])])
        agreement[rail] = {
            "fused_r_D1": _r(bandpass_finite(snapshot.fused[rail].z_mm, spacing, EN13848_BANDS["D1"]), bandpass_finite(truth, spacing, EN13848_BANDS["D1"]), inside),
            "fused_r_D1+D2": _r(bandpass_finite(snapshot.fused[rail].z_mm, spacing, REGISTRATION_BAND), bandpass_finite(truth, spacing, REGISTRATION_BAND), inside),
        }
    text = (
        f"The calibration run (its survey cut to the calibration stretch {stretch_m[0]:.1f}-{stretch_m[1]:.1f} m, which anchors the map) "
        f"and {len(runs)} more runs of the line on other days (other GPS errors and speeds, simulated on the fly), each processed with "
        "the calibrated sensor set and registered to the map by its own profile. On the validation window, against the full trolley "
        "survey of the demo run: fused map r in D1 " + ", ".join(f"{rail} {agreement[rail]['fused_r_D1']:.3f}" for rail in agreement)
        + "; in D1+D2 " + ", ".join(f"{rail} {agreement[rail]['fused_r_D1+D2']:.3f}" for rail in agreement) + "."
    )
    section = linemap_section(snapshot, window_m=(window_m[0], window_m[0] + 150.0), trolley=survey, text=text)
    section.tables.append(rows)
    return {"snapshot": snapshot, "section": section, "agreement": agreement, "path": final, "rows": rows}


def _r(a: np.ndarray, b: np.ndarray, inside: np.ndarray) -> float:
    both = inside & np.isfinite(a) & np.isfinite(b)
    return float(np.corrcoef(a[both], b[both])[0, 1]) if both.sum() > 10 else float("nan")
