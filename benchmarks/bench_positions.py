"""Positions that hold in service: runs registered to a line map against the same runs on GPS positions only.

Run from the repository root::

    .venv/bin/python benchmarks/bench_positions.py [--runs N] [--seed S] [--keep DIR]

Against the simulator's truth (a campaign of runs of the default line,
:mod:`trackcal.simulate.campaign`: one track, each run its own GPS errors,
speed and direction), on a 1500 m window (38100-39600 m) that does not
overlap the surveyed stretch:

1. calibrate once: the chain on one run whose trolley survey covers only
   the 156.5 m stretch 37800-37956.5 m (50 km/h), the system delay on it
   and three more passes over the stretch (35-75 km/h, both directions;
   they borrow its survey), ``trackcal.workflows.calibrate.calibrate_runs``;
2. add the surveyed run to a new map, then process N other runs (40-70
   km/h, both directions, no survey; default 6) with that parameter file
   into the map;
3. per run, registered and on GPS positions only, side by side: r and RMSE
   in D1+D2 and r in D1 for both rails, where the profile sits against the
   truth (lag per 100 m window), the NRV defect location error, the
   registration time; then the relative position error between the runs,
   the absolute error of the fused map, against the targets of issue 9.

GPS of every run: 1.2 m white noise, a 0.9 m Gauss-Markov bias over 100 s
per axis, 0.1 s latency (the issue's figures).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from trackcal.model.bands import EN13848_BANDS, WavelengthBand, bandpass  # noqa: E402

STRETCH_M = (37800.0, 37956.5)
WINDOW_M = (38100.0, 39600.0)
D1D2 = WavelengthBand("D1+D2", 3.0, 70.0)
SPACING_M = 0.25
GPS = {"noise_m": 1.2, "bias_m": 0.9, "bias_time_constant_s": 100.0, "latency_s": 0.1}
# calibration passes over the stretch: name, speed [km/h], travel;
# only the first carries its survey, the others borrow it
CALIBRATION_PASSES = [
    ("cal-50-up", 50.0, "increasing"),
    ("cal-35-down", 35.0, "decreasing"),
    ("cal-65-up", 65.0, "increasing"),
    ("cal-75-down", 75.0, "decreasing"),
]
# the other runs: speed [km/h], travel
OTHER_RUNS = [
    (40.0, "increasing"),
    (45.0, "decreasing"),
    (55.0, "increasing"),
    (60.0, "decreasing"),
    (65.0, "increasing"),
    (70.0, "decreasing"),
    (50.0, "increasing"),
    (58.0, "decreasing"),
]
TARGETS = {
    "r_d1d2": 0.97,
    "rmse_d1d2_mm": 0.8,
    "r_d1": 0.93,
    "relative_m": 0.25,
    "absolute_m": 0.5,
    "defects_m": 1.0,
    "registration_s": 1.0,
}


def campaign_document(seed: int, runs: int) -> dict:
    """The default line with the issue's GPS, its survey cut to the stretch, and the campaign of the benchmark."""
    from trackcal.simulate import default_line_config

    document = yaml.safe_load(default_line_config().read_text(encoding="utf-8"))
    document["gps"] = dict(document["gps"], **GPS)
    document["reference"] = {"milepost_m": 38900.0}  # passed by every run, in either direction
    # the survey covers the stretch and 1 m either side (its rows are 0.5 m apart with jitter)
    document["trolley"] = dict(document["trolley"], from_m=STRETCH_M[0] - 1.0, to_m=STRETCH_M[1] + 1.0)
    entries = []
    for number, (name, speed, travel) in enumerate(CALIBRATION_PASSES):
        entries.append(
            {
                "name": name,
                "seed": seed + number,
                "speed_kmh": speed,
                "travel": travel,
                "trolley": number == 0,
                "started_utc": f"2026-01-{10 + number:02d}T09:00:00Z",
            }
        )
    for number, (speed, travel) in enumerate(OTHER_RUNS[:runs], start=1):
        entries.append(
            {
                "name": f"run-{number}-{speed:.0f}-{travel[:3]}",
                "seed": seed + 100 + number,
                "speed_kmh": speed,
                "travel": travel,
                "started_utc": f"2026-{1 + number:02d}-15T08:00:00Z",
            }
        )
    document["campaign"] = {"runs": entries}
    return document


def band_figures(milepost_m, z_mm, truth_milepost_m, truth_mm):
    grid = np.arange(WINDOW_M[0], WINDOW_M[1], SPACING_M)
    estimate = np.interp(grid, milepost_m, z_mm, left=np.nan, right=np.nan)
    truth = np.interp(grid, truth_milepost_m, truth_mm)
    if not np.all(np.isfinite(estimate)):
        return float("nan"), float("nan"), float("nan")
    out = []
    for band in (D1D2, EN13848_BANDS["D1"]):
        a, b = bandpass(estimate, SPACING_M, band), bandpass(truth, SPACING_M, band)
        out.append((float(np.corrcoef(a, b)[0, 1]), float(np.sqrt(np.mean((a - b) ** 2)))))
    return out[0][0], out[0][1], out[1][0]


def best_lag_r(milepost_m, z_mm, truth_milepost_m, truth) -> float:
    """r D1+D2 of the profile shifted by its best single lag over the window,
    worse rail: the chain alone, whatever placed it."""
    from trackcal.positioning.registration import single_lag

    inside = (milepost_m >= WINDOW_M[0] - 10.0) & (milepost_m < WINDOW_M[1] + 10.0)
    lag, _, _ = single_lag(
        milepost_m[inside],
        {rail: z_mm[rail][inside] for rail in ("left", "right")},
        truth_milepost_m,
        truth,
        band=D1D2,
        max_shift_m=6.0,
    )
    return min(
        band_figures(milepost_m + lag, z_mm[rail], truth_milepost_m, truth[rail])[0] for rail in ("left", "right")
    )


def defect_error(found, truth_defects) -> float:
    from trackcal.validation.defects import match_defects

    inside = [d for d in found if WINDOW_M[0] <= d.peak_milepost_m <= WINDOW_M[1]]
    reference = [d for d in truth_defects if WINDOW_M[0] <= d.peak_milepost_m <= WINDOW_M[1]]
    matching = match_defects(inside, reference, max_distance_m=10.0)
    distances = [abs(p.distance_m) for p in matching.pairs] if matching.pairs else []
    return float(np.mean(distances)) if distances else float("nan"), len(matching.pairs), len(reference)


def placement_error(milepost_m, z_mm, truth_milepost_m, truth, window_m: float = 100.0) -> np.ndarray:
    """Where a profile sits against the truth [m], per 100 m window of the validation window (both rails, D1+D2).

    The lag of the profile against the true profile: positive where the profile lies beyond its true place.
    Measured on the profile itself, so it holds whatever placed it (GPS, registration, a calibrated offset).
    """
    from trackcal.positioning.registration import single_lag

    starts = np.arange(WINDOW_M[0], WINDOW_M[1], window_m)
    errors = []
    for start in starts:
        inside = (milepost_m >= start) & (milepost_m < start + window_m)
        lag, _, _ = single_lag(
            milepost_m[inside],
            {rail: z_mm[rail][inside] for rail in ("left", "right")},
            truth_milepost_m,
            truth,
            band=D1D2,
            max_shift_m=6.0,
        )
        # single_lag: the profile's sample at s belongs at s + lag, so it sits -lag from its true place
        errors.append(-lag)
    return np.array(errors)


def main(argv: list[str] | None = None) -> int:
    import pandas as pd

    from trackcal.io.paramfile import load_parameter_set, save_parameters
    from trackcal.io.run_reader import read_run
    from trackcal.linemap.store import add_run
    from trackcal.model.chain_types import ChainOptions
    from trackcal.model.defects import find_defects
    from trackcal.simulate import parse_config, simulate_campaign
    from trackcal.workflows.calibrate import calibrate_runs
    from trackcal.calib.optimise import SearchOptions
    from trackcal.workflows.calibration_options import CalibrationOptions
    from trackcal.workflows.process import ProcessingOptions, load_nrv_limits, process_run

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=6, help="runs after the calibration run (default 6, at most 8)")
    parser.add_argument("--seed", type=int, default=900, help="seed of the campaign's runs")
    parser.add_argument(
        "--band", default=None, metavar="A:B", help="registration band [m] (default: the registration's, 3:70)"
    )
    parser.add_argument(
        "--delay", type=float, default=None, help="process with this delay [s] instead of the calibrated one"
    )
    parser.add_argument(
        "--chain-passes",
        default="all",
        choices=("first", "all"),
        help="calibrate the chain on the surveyed run alone or on all calibration passes (default all)",
    )
    parser.add_argument("--keep", type=Path, default=None, help="keep the runs, parameter file and map in this folder")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    work = args.keep or Path(tempfile.mkdtemp(prefix="bench-positions-"))
    work.mkdir(parents=True, exist_ok=True)
    map_path = work / "map.sqlite"
    for suffix in ("", "-wal", "-shm"):
        Path(str(map_path) + suffix).unlink(missing_ok=True)

    outputs = simulate_campaign(
        parse_config(campaign_document(args.seed, args.runs)), work / "campaign", overwrite=True
    )
    passes, others = outputs[: len(CALIBRATION_PASSES)], outputs[len(CALIBRATION_PASSES) :]
    print(
        f"simulated {len(outputs)} runs in {time.perf_counter() - started:.1f} s; "
        f"true system delay {outputs[0].truth.delay_s:.4f} s"
    )
    calibration_runs = [read_run(o.run_dir) for o in passes]
    calibration = calibrate_runs(
        calibration_runs,
        STRETCH_M,
        CalibrationOptions(
            variant="sensor",
            search=SearchOptions(seed=0),
            identifiability=False,
            progress=False,
            chain_passes=args.chain_passes,
            command="bench_positions",
        ),
        echo=lambda line: None,
    )
    parameter_file = save_parameters(work / "parameters.yaml", calibration.parameters)
    parameters = load_parameter_set(parameter_file)
    timing = parameters.timing
    options = ProcessingOptions(
        chain=ChainOptions(smoothing_width_rad_per_m=parameters.smoothing_width_rad_per_m), delay_s=args.delay
    )
    chain_on = (
        passes[0].name if args.chain_passes == "first" else f"{len(passes)} passes (the survey of {passes[0].name})"
    )
    print(
        f"calibrated the chain on {chain_on} ({STRETCH_M[1] - STRETCH_M[0]:.1f} m "
        f"of survey) and the delay on {len(passes)} passes "
        f"in {calibration.wall_time_s:.1f} s: {timing.delay_s:.4f} s"
        + (f" +- {timing.delay_standard_error_s:.4f} s" if timing.delay_standard_error_s is not None else "")
        + (f"; processing with {args.delay:g} s instead" if args.delay is not None else "")
    )

    registration = None
    if args.band:
        from trackcal.positioning.registration import RegistrationOptions

        low, high = (float(x) for x in args.band.split(":"))
        registration = RegistrationOptions(band=WavelengthBand("registration", low, high))
    truth_table = pd.read_csv(outputs[0].truth_dir / "profile.csv")
    truth_m = truth_table.milepost_m.to_numpy()
    truth = {rail: truth_table[f"z_{rail}_mm"].to_numpy() for rail in ("left", "right")}
    limits = load_nrv_limits()
    cases = [(f"{passes[0].name} (survey)", passes[0], calibration_runs[0])]
    for output in others:
        cases.append((output.name, output, read_run(output.run_dir)))

    rows = []
    errors_registered, errors_gps = [], []
    best_lag: list[float] = []
    for label, sim, run in cases:
        processed = process_run(run, parameters, options)
        added = add_run(map_path, processed, run, parameter_file=parameter_file, registration=registration)
        rows.append((label, sim, run, processed, added))
    snapshot = added.snapshot
    grid = snapshot.milepost_m
    truth_defects = []
    line_speed = 70.0
    for rail in ("left", "right"):
        truth_defects += find_defects(truth_m, truth[rail], rail, limits, line_speed)

    print()
    header = (
        f"{'run':<16} {'speed km/h':>10} {'':>4} | {'GPS only: r D1+D2 L/R':>22} "
        f"{'RMSE mm L/R':>12} {'r D1 L/R':>11} {'pos m':>6} {'def m':>6} | "
        f"{'registered: r D1+D2 L/R':>24} {'RMSE mm L/R':>12} {'r D1 L/R':>11} {'pos m':>6} {'def m':>6} {'reg s':>6}"
    )
    print(header)
    print("-" * len(header))
    summary = {"gps": [], "registered": []}
    for label, sim, run, processed, added in rows:
        record = snapshot.run(added.record.run_id)
        figures = {}
        for mode in ("gps", "registered"):
            rail_figures = []
            for rail in ("left", "right"):
                if mode == "gps":
                    m, z = processed.milepost_m, processed.z_mm[rail]
                else:
                    m, z = grid, snapshot.run_profiles[record.run_id][rail]
                rail_figures.append(band_figures(m, z, truth_m, truth[rail]))
            if mode == "gps":
                error = placement_error(processed.milepost_m, processed.z_mm, truth_m, truth)
                found = processed.defects
            else:
                error = placement_error(grid, snapshot.run_profiles[record.run_id], truth_m, truth)
                found = [d for d in snapshot.defects if d.run_id == record.run_id]
            defects, matched, expected = defect_error(found, truth_defects)
            if mode == "registered":
                best_lag.append(best_lag_r(grid, snapshot.run_profiles[record.run_id], truth_m, truth))
            figures[mode] = (rail_figures, error, defects)
            summary[mode].append((rail_figures, error, defects))
        errors_gps.append(figures["gps"][1])
        errors_registered.append(figures["registered"][1])
        timing = added.registration.elapsed_s if added.registration is not None else float("nan")
        text = (
            f"{label:<16} {record.speed_min_km_per_h:4.0f}-{record.speed_max_km_per_h:<4.0f} {record.status[:4]:>5} |"
        )
        for mode in ("gps", "registered"):
            rf, error, defects = figures[mode]
            text += (
                f" {rf[0][0]:10.3f}/{rf[1][0]:.3f} {rf[0][1]:6.2f}/{rf[1][1]:.2f} "
                f"{rf[0][2]:5.2f}/{rf[1][2]:.2f} {np.sqrt(np.mean(error**2)):6.2f} {defects:6.2f} |"
            )
        text += f" {timing:5.2f}"
        print(text)

    def spread(errors):
        stack = np.vstack(errors)
        relative = stack - stack.mean(axis=0)
        return float(np.sqrt(np.mean(relative**2)) * np.sqrt(len(errors) / max(len(errors) - 1, 1))), float(
            np.sqrt(np.mean(stack.mean(axis=0) ** 2))
        )

    relative_gps, absolute_gps = spread(errors_gps)
    relative_reg, absolute_reg = spread(errors_registered)
    fused_error = placement_error(grid, {rail: snapshot.fused[rail].z_mm for rail in ("left", "right")}, truth_m, truth)
    estimated = np.nanmean(snapshot.fused["left"].absolute_error_m[(grid >= WINDOW_M[0]) & (grid <= WINDOW_M[1])])
    print()
    worst = {mode: _worst(summary[mode]) for mode in summary}
    print(f"{'figure':<58} {'GPS only':>14} {'registered':>14} {'target':>10}")
    table = [
        (
            "r D1+D2, both rails, worst run",
            f"{worst['gps']['r_d1d2']:.3f}",
            f"{worst['registered']['r_d1d2']:.3f}",
            ">= 0.97",
        ),
        (
            "RMSE D1+D2 [mm], both rails, worst run",
            f"{worst['gps']['rmse']:.2f}",
            f"{worst['registered']['rmse']:.2f}",
            "<= 0.8",
        ),
        ("r D1, both rails, worst run", f"{worst['gps']['r_d1']:.3f}", f"{worst['registered']['r_d1']:.3f}", ">= 0.93"),
        ("r D1+D2 at the run's best single lag (the chain alone), worst", "-", f"{min(best_lag):.3f}", "-"),
        ("relative position error between runs [m rms]", f"{relative_gps:.2f}", f"{relative_reg:.2f}", "<= 0.25"),
        (
            f"error of the runs' mean position [m rms], {len(rows)} runs",
            f"{absolute_gps:.2f}",
            f"{absolute_reg:.2f}",
            "-",
        ),
        (
            "absolute error of the fused map [m rms over 100 m windows]",
            "-",
            f"{np.sqrt(np.mean(fused_error**2)):.2f}",
            "<= 0.5",
        ),
        ("absolute error the map estimates for itself [m, mean]", "-", f"{estimated:.2f}", "-"),
        (
            "fused map: r D1+D2 left/right",
            "-",
            "/".join(
                f"{band_figures(grid, snapshot.fused[r].z_mm, truth_m, truth[r])[0]:.3f}" for r in ("left", "right")
            ),
            "-",
        ),
        (
            "fused map: r D1 left/right",
            "-",
            "/".join(
                f"{band_figures(grid, snapshot.fused[r].z_mm, truth_m, truth[r])[2]:.3f}" for r in ("left", "right")
            ),
            "-",
        ),
        (
            "NRV defect location error [m], mean over runs",
            f"{np.nanmean([s[2] for s in summary['gps']]):.2f}",
            f"{np.nanmean([s[2] for s in summary['registered']]):.2f}",
            "<= 1",
        ),
        (
            "registration of one run [s], largest",
            "-",
            f"{max(r[4].registration.elapsed_s for r in rows if r[4].registration):.2f}",
            "<= 1",
        ),
        (
            "whole add to the map (read, fuse, register, write) [s], largest",
            "-",
            f"{max(r[4].elapsed_s for r in rows):.2f}",
            "-",
        ),
    ]
    for name, a, b, target in table:
        print(f"{name:<58} {a:>14} {b:>14} {target:>10}")
    print(
        "\nsigned placement error per run [m, mean over the window] (GPS only / registered): "
        + "; ".join(
            f"{label} {np.mean(g):+.2f}/{np.mean(r):+.2f}"
            for (label, *_), g, r in zip(rows, errors_gps, errors_registered)
        )
    )
    print(f"fused map placement error along the window [m, per 100 m]: {' '.join(f'{e:+.2f}' for e in fused_error)}")
    print(f"frame: {snapshot.frame}")
    print(f"wall time {time.perf_counter() - started:.1f} s; work folder {work if args.keep else '(temporary)'}")
    return 0


def _worst(entries):
    r = min(min(rf[0][0], rf[1][0]) for rf, _, _ in entries)
    rmse = max(max(rf[0][1], rf[1][1]) for rf, _, _ in entries)
    r1 = min(min(rf[0][2], rf[1][2]) for rf, _, _ in entries)
    return {"r_d1d2": r, "rmse": rmse, "r_d1": r1}


if __name__ == "__main__":
    sys.exit(main())
