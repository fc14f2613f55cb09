"""The demo's line map: the calibration run and a few more runs of the default line, registered by their profile.

:func:`demo_line_map` builds ``DIR/line-map.sqlite`` from the demo's run (its
survey cut to the calibration stretch, so that the map is anchored only
there, as in service) and from more runs of the same line simulated on the
fly (other days: other GPS errors, speeds and directions, a campaign of
:mod:`trackcal.simulate.campaign` on the shipped run's track), each processed with the
demo's calibrated parameter set; it returns the figures of the registration
for the report and the agreement of the fused map with the trolley on the
validation window.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import yaml

from trackcal.io.text import read_utf8
from trackcal.linemap.store import add_run
from trackcal.model.bands import EN13848_BANDS
from trackcal.positioning.registration import REGISTRATION_BAND, bandpass_finite
from trackcal.report.linemap_figures import gps_placed_profile, linemap_section
from trackcal.simulate import campaign_configs, default_line_config, parse_config, simulate
from trackcal.workflows.process import process_run

__all__ = ["DemoRun", "DEMO_RUNS", "demo_line_map", "line_runs", "simulate_line_runs", "cut_survey"]


@dataclass(frozen=True)
class DemoRun:
    """One more run of the default line: its own random seed (GPS errors, noise), speed, direction and start time."""

    seed: int
    speed_km_per_h: float
    travel: str
    started_utc: str


DEMO_RUNS = (
    DemoRun(101, 45.0, "decreasing", "2026-03-02T07:40:00Z"),
    DemoRun(102, 65.0, "increasing", "2026-06-15T16:05:00Z"),
    DemoRun(103, 70.0, "decreasing", "2026-09-21T11:20:00Z"),
)


def line_runs(config_path: str | Path, runs: tuple[DemoRun, ...], *, name: str):
    """Configs of more runs of the line of ``config_path`` (:func:`trackcal.simulate.campaign_configs`), on its track.

    The track is the shipped run's: where ``truth/summary.yaml`` lies beside
    the config, its track grid is kept (``track.extent_m``), so that the
    random profile of every run is the shipped one.
    """
    config_path = Path(config_path)
    document = yaml.safe_load(read_utf8(config_path))
    summary = config_path.parent / "truth" / "summary.yaml"
    if summary.is_file() and not (document.get("track") or {}).get("extent_m"):
        grid = yaml.safe_load(read_utf8(summary))["track"]
        # a hair inside the shipped grid's ends, which the track rounds outwards to whole grid steps again
        step = float(grid["grid_step_m"])
        document["track"] = dict(
            document.get("track") or {}, extent_m=[grid["grid_first_m"] + 0.2 * step, grid["grid_last_m"] - 0.2 * step]
        )
    document["campaign"] = {
        "runs": [
            {
                "name": f"{name}-{number}",
                "seed": spec.seed,
                "speed_kmh": spec.speed_km_per_h,
                "travel": spec.travel,
                "started_utc": spec.started_utc,
            }
            for number, spec in enumerate(runs, start=1)
        ]
    }
    return campaign_configs(parse_config(document))


def simulate_line_runs(
    run, runs: tuple[DemoRun, ...] = DEMO_RUNS, *, config_path: str | Path | None = None
) -> list[tuple[DemoRun, Any]]:
    """The demo's more runs of the line, simulated on its track: ``[(spec, Run), ...]``."""
    config_path = config_path or default_line_config()
    return [
        (spec, simulate(config).run)
        for spec, config in zip(runs, line_runs(config_path, runs, name=f"{run.metadata.name}-day"))
    ]


def cut_survey(run, stretch_m: tuple[float, float], margin_m: float = 1.0):
    """The run with its trolley survey cut to ``stretch_m`` (and ``margin_m`` beyond): the paper's situation."""
    trolley = run.trolley
    milepost = np.asarray(trolley.milepost_m)
    keep = (milepost >= stretch_m[0] - margin_m) & (milepost <= stretch_m[1] + margin_m)
    cut = dataclasses.replace(
        trolley,
        x_m=trolley.x_m[keep],
        y_m=trolley.y_m[keep],
        z_left_mm=trolley.z_left_mm[keep],
        z_right_mm=trolley.z_right_mm[keep],
        milepost_m=milepost[keep],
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
    simulated: list[tuple[DemoRun, Any]] | None = None,
    echo: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Build the demo's line map; returns the snapshot, its report section and figures on the validation window.

    ``simulated``: the more runs as :func:`simulate_line_runs` gives them
    (simulated here where not given).
    """
    out_dir = Path(out_dir)
    final = out_dir / "line-map.sqlite"
    handle, temporary = tempfile.mkstemp(dir=out_dir, prefix=".line-map.", suffix=".sqlite")
    os.close(handle)
    os.unlink(temporary)
    temporary = Path(temporary)
    simulated = simulated if simulated is not None else simulate_line_runs(run, runs, config_path=config_path)
    runs = tuple(spec for spec, _ in simulated)
    try:
        added = add_run(
            temporary,
            processed,
            cut_survey(run, stretch_m),
            parameter_file=parameter_file,
            started_utc="2026-01-12T09:00:00Z",
        )
        for spec, other in simulated:
            result = process_run(other, parameters, options)
            added = add_run(temporary, result, other, parameter_file=parameter_file, started_utc=spec.started_utc)
        os.replace(temporary, final)
    finally:
        for suffix in ("", "-wal", "-shm"):
            Path(str(temporary) + suffix).unlink(missing_ok=True)
    snapshot = added.snapshot
    grid = snapshot.milepost_m
    spacing = float(grid[1] - grid[0])
    inside = (grid >= window_m[0]) & (grid <= window_m[1])
    survey = (np.asarray(run.trolley.milepost_m), {"left": run.trolley.z_left_mm, "right": run.trolley.z_right_mm})
    rows = [
        ["run", "rail", "r D1 on GPS positions", "r D1 registered", "r D1+D2 on GPS positions", "r D1+D2 registered"]
    ]
    agreement: dict[str, dict[str, float]] = {}
    for rail in ("left", "right"):
        truth = np.interp(grid, survey[0], survey[1][rail], left=np.nan, right=np.nan)
        for record in snapshot.runs:
            figures = []
            for band in (EN13848_BANDS["D1"], REGISTRATION_BAND):
                for values in (
                    gps_placed_profile(snapshot, record.run_id, rail),
                    snapshot.run_profiles[record.run_id][rail],
                ):
                    figures.append(
                        _r(bandpass_finite(values, spacing, band), bandpass_finite(truth, spacing, band), inside)
                    )
            rows.append(
                [record.run_id, rail] + [f"{value:.3f}" for value in (figures[0], figures[1], figures[2], figures[3])]
            )
        agreement[rail] = {
            "fused_r_D1": _r(
                bandpass_finite(snapshot.fused[rail].z_mm, spacing, EN13848_BANDS["D1"]),
                bandpass_finite(truth, spacing, EN13848_BANDS["D1"]),
                inside,
            ),
            "fused_r_D1+D2": _r(
                bandpass_finite(snapshot.fused[rail].z_mm, spacing, REGISTRATION_BAND),
                bandpass_finite(truth, spacing, REGISTRATION_BAND),
                inside,
            ),
        }
    text = (
        f"The calibration run (its survey cut to the calibration stretch "
        f"{stretch_m[0]:.1f}-{stretch_m[1]:.1f} m, which anchors the map) "
        f"and {len(runs)} more runs of the line on other days "
        f"(other GPS errors, speeds and directions, simulated on the fly), each processed with "
        "the calibrated sensor set and registered to the map by its own profile. "
        "On the validation window, against the full trolley "
        "survey of the demo run: fused map r in D1 "
        + ", ".join(f"{rail} {agreement[rail]['fused_r_D1']:.3f}" for rail in agreement)
        + "; in D1+D2 "
        + ", ".join(f"{rail} {agreement[rail]['fused_r_D1+D2']:.3f}" for rail in agreement)
        + "."
    )
    section = linemap_section(snapshot, window_m=(window_m[0], window_m[0] + 150.0), trolley=survey, text=text)
    section.tables.append(rows)
    return {"snapshot": snapshot, "section": section, "agreement": agreement, "path": final, "rows": rows}


def _r(a: np.ndarray, b: np.ndarray, inside: np.ndarray) -> float:
    both = inside & np.isfinite(a) & np.isfinite(b)
    return float(np.corrcoef(a[both], b[both])[0, 1]) if both.sum() > 10 else float("nan")
