"""Benchmark: stops and starts (issue 17). Prints figures; not a timed test.

Run: ``.venv/bin/python benchmarks/bench_stops.py [--quick] [--only independent|simulator] [--params FILE]``

For each run, each rail and each chain (``local_speed``: the new default
where the speed varies; ``spatial``: the paper's constant-speed form, one
speed per FFT window), in D1+D2 (3-70 m), against the truth:

- the whole window and each 250 m segment: r and RMSE at the best lag
  (searched within 15 m, per window / per segment) and where the positions
  put the profile (lag 0);
- acceleration and braking zones (speed below 90 % of the run's cruise)
  against the constant-speed zones: r at the best lag of each;
- NRV 7-3-5.5 defects of the truth in the window (clear ones: peak at least
  1.5 times the limit): recall and location error of the inertial ones.

1. **The independent simulator** (``../shared/bench/independent``): the
   chain calibrated on x1_surveyed's whole trolley survey (the sensor
   variant, the calibration's default; timing given as 0 s, which is that
   simulator's), then x3_from_rest (from rest, a 20 s stop near 39000 m,
   braking to rest) and, as the constant-speed reference of the same line,
   x2_fast_down and x4_slow_back, scored on 38300-39800 m.
2. **trackcal's own simulator** (``trackcal.simulate``): the shipped line's
   track, runs from rest with a station stop at 39000 m (20 s) in the window
   and braking to rest at 0.5, 0.9 and 1.3 m/s^2, and a constant-speed run
   at 50 km/h (lead-in and lead-out at speed) for reference; calibrated on
   the constant-speed run's survey of the whole line (the sensor variant),
   the timing given as the simulator's true system delay; scored on the
   window.
3. **Calibration on the approach to the station** (156.5 m braking to the
   stop, of the 0.9 m/s^2 run), by the existing calibration: what it
   identifies there, and the other runs processed with it.

Everything is computed in this run; seeds are fixed and printed.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from trackcal.io.outputs import read_profile_csv  # noqa: E402
from trackcal.io.paramfile import load_parameter_set, save_parameters  # noqa: E402
from trackcal.io.run_reader import read_run  # noqa: E402
from trackcal.model.bands import band, bandpass  # noqa: E402
from trackcal.model.chain_types import ChainOptions  # noqa: E402
from trackcal.model.defects import NrvLimits, find_defects  # noqa: E402
from trackcal.validation.statistics import cross_correlation_lag, pearson_r, rmse  # noqa: E402
from trackcal.workflows.process import ProcessingOptions, load_nrv_limits, process_run  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
INDEPENDENT = ROOT.parent / "shared" / "bench" / "independent"
WINDOW_M = (38300.0, 39800.0)
SEGMENT_M = 250.0
SPACING_M = 0.25
MAX_LAG_M = 15.0
CHAINS = ("local_speed", "spatial")


@dataclass
class Score:
    r_lag: float
    rmse_lag: float
    lag_m: float
    r_zero: float
    rmse_zero: float


def score(inertial_mm: np.ndarray, truth_mm: np.ndarray) -> Score:
    """D1+D2 figures of one stretch (both already band-passed over the whole window)."""
    good = np.isfinite(inertial_mm) & np.isfinite(truth_mm)
    a, b = inertial_mm[good], truth_mm[good]
    lag = cross_correlation_lag(a, b, SPACING_M, MAX_LAG_M)
    shift = int(round(lag.lag_m / SPACING_M))
    if shift >= 0:
        sa, sb = a[shift:], b[: b.size - shift]
    else:
        sa, sb = a[:shift], b[-shift:]
    return Score(lag.correlation, rmse(sa, sb), lag.lag_m, pearson_r(a, b), rmse(a, b))


def on_window(milepost_m: np.ndarray, values: np.ndarray, window: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    grid = np.arange(window[0], window[1] + 0.5 * SPACING_M, SPACING_M)
    finite = np.isfinite(values)
    out = np.interp(grid, milepost_m[finite], values[finite], left=np.nan, right=np.nan)
    return grid, out


def d12(values: np.ndarray) -> np.ndarray:
    filled = np.where(np.isfinite(values), values, 0.0)
    return bandpass(filled, SPACING_M, band("D1+D2"))


def defect_recall(
    grid, inertial_mm, truth_mm, limits: NrvLimits, line_speed_km_per_h: float, rail: str
) -> tuple[int, int, float]:
    """Clear NRV defects of the truth (peak >= 1.5 limit) found within 3 m, and the largest location error [m]."""
    truth = [
        d
        for d in find_defects(grid, truth_mm, rail, limits, line_speed_km_per_h)
        if abs(d.value_mm) >= 1.5 * d.limit_mm
    ]
    found = find_defects(grid, inertial_mm, rail, limits, line_speed_km_per_h)
    hits, worst = 0, 0.0
    for d in truth:
        same = [abs(f.peak_milepost_m - d.peak_milepost_m) for f in found if f.kind == d.kind]
        if same and min(same) <= 3.0:
            hits += 1
            worst = max(worst, min(same))
    return hits, len(truth), worst


def score_run(result, truth_grid, truth, window, cruise_fraction=0.9) -> dict:
    """Per rail: whole window, 250 m segments, slow/cruise zones and defects."""
    out = {}
    speed_grid, speed = on_window(result.milepost_m, result.profiles.speed_m_per_s, window)
    cruise = np.nanquantile(speed, 0.9)
    slow = speed < cruise_fraction * cruise
    for rail in ("left", "right"):
        grid, z = on_window(result.milepost_m, result.z_mm[rail], window)
        _, t = on_window(truth_grid, truth[rail], window)
        fz, ft = d12(z), d12(t)
        segments = []
        for start in np.arange(window[0], window[1] - 1e-6, SEGMENT_M):
            part = (grid >= start) & (grid < start + SEGMENT_M)
            segments.append((start, score(fz[part], ft[part])))
        zones = {}
        for name, mask in (("slow", slow), ("cruise", ~slow)):
            zones[name] = _zone_r(fz, ft, mask)
        limits = load_nrv_limits()
        recall = defect_recall(grid, z - np.nanmean(z), t - np.nanmean(t), limits, 3.6 * cruise, rail)
        out[rail] = {"whole": score(fz, ft), "segments": segments, "zones": zones, "recall": recall}
    return out


def _zone_r(fz: np.ndarray, ft: np.ndarray, mask: np.ndarray) -> float:
    """r at the best lag over the samples of a zone (lag searched on the whole window, applied to the zone)."""
    if mask.sum() < 400:
        return float("nan")
    best_r = -np.inf
    for shift in range(-int(MAX_LAG_M / SPACING_M), int(MAX_LAG_M / SPACING_M) + 1):
        a = np.roll(fz, -shift)
        best_r = max(best_r, pearson_r(a[mask], ft[mask]))
    return float(best_r)


def print_scores(label: str, scores: dict) -> None:
    for rail, s in scores.items():
        w = s["whole"]
        segs = " ".join(f"{seg.r_zero:.2f}/{seg.r_lag:.2f}" for _, seg in s["segments"])
        worst = min(seg.r_zero for _, seg in s["segments"])
        hits, total, worst_m = s["recall"]
        print(
            f"  {label:<28} {rail:<5} r lag {w.r_lag:.3f} "
            f"(lag {w.lag_m:+.2f} m, RMSE {w.rmse_lag:.2f} mm)  r at positions {w.r_zero:.3f} "
            f"(RMSE {w.rmse_zero:.2f} mm)  worst 250 m at positions "
            f"{worst:.2f}  zones slow/cruise r {s['zones']['slow']:.3f}/"
            f"{s['zones']['cruise']:.3f}  defects {hits}/{total} (<= {worst_m:.1f} m)"
        )
        print(f"  {'':<28} {'':<5} per 250 m (r at positions / r at best lag): {segs}")
        print(
            f"  {'':<28} {'':<5} per 250 m RMSE at positions / best lag [mm]: "
            + " ".join(f"{seg.rmse_zero:.2f}/{seg.rmse_lag:.2f}" for _, seg in s["segments"])
        )


def truth_profile(path: Path) -> tuple[np.ndarray, dict]:
    milepost, left, right = read_profile_csv(path)
    return milepost, {"left": left, "right": right}


def process(run, parameters, chain: str):
    options = ProcessingOptions(chain=ChainOptions(mode=chain), delay_s=0.0)
    return process_run(run, parameters, options)


def independent(params: Path | None) -> None:
    print("== the independent simulator (../shared/bench/independent) ==")
    if params is None:
        params = ROOT / "out" / "bench_stops" / "x1_full_survey.yaml"
        if not params.exists():
            from trackcal.workflows.calibrate import calibrate_run

            started = time.perf_counter()
            calibration = calibrate_run(
                read_run(INDEPENDENT / "x1_surveyed"),
                (37650.0, 40030.0),
                progress=False,
                identifiability=False,
                holdout_fraction=0.0,
                echo=lambda line: None,
                delay_s=0.0,
            )
            params.parent.mkdir(parents=True, exist_ok=True)
            save_parameters(params, calibration.parameters)
            print(f"calibrated on x1_surveyed's whole survey in {time.perf_counter() - started:.0f} s -> {params}")
    parameters = load_parameter_set(params)
    print(f"parameters: {params}")
    truth_grid, truth = truth_profile(INDEPENDENT / "truth" / "profile.csv")
    stop_results = {}
    for name in ("x3_from_rest", "x2_fast_down", "x4_slow_back"):
        run = read_run(INDEPENDENT / name)
        for chain in CHAINS:
            started = time.perf_counter()
            result = process(run, parameters, chain)
            if name == "x3_from_rest":
                stop_results[chain] = result
            print_scores(
                f"{name} {chain} ({time.perf_counter() - started:.1f} s)",
                score_run(result, truth_grid, truth, WINDOW_M),
            )
    plot_stop(stop_results, truth_grid, truth, ROOT / "out" / "bench_stops" / "x3_from_rest_stop.png", params)


def plot_stop(results: dict, truth_grid: np.ndarray, truth: dict, path: Path, params: Path) -> None:
    """D1+D2 profiles around x3_from_rest's stop, both chains against the truth, where the positions put them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
    for ax, rail in zip(axes, ("left", "right")):
        grid, t = on_window(truth_grid, truth[rail], WINDOW_M)
        keep = (grid >= 38850) & (grid <= 39150)
        ax.plot(grid[keep], d12(t)[keep], color="black", lw=1.5, label="truth")
        for chain, colour in zip(CHAINS, ("tab:blue", "tab:orange")):
            _, z = on_window(results[chain].milepost_m, results[chain].z_mm[rail], WINDOW_M)
            ax.plot(grid[keep], d12(z)[keep], color=colour, lw=1, label=f"{chain} chain")
        ax.set_ylabel(f"{rail} rail, D1+D2 [mm]")
        ax.axvline(38998.5, color="grey", ls=":", lw=1)
        ax.legend(loc="upper left", fontsize=8)
    axes[-1].set_xlabel("milepost [m] (the stop at 38998.5 m, dotted)")
    figure.suptitle(
        f"x3_from_rest around its 20 s stop; benchmarks/bench_stops.py, parameters {params.name}", fontsize=9
    )
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    print(f"figure: {path}")


#: trackcal's simulator: the shipped line's config with these speed settings (dotted overrides).
OWN_CONSTANT = {
    "speed.start_speed_kmh": 50.0,
    "speed.end_speed_kmh": 50.0,
    "speed.lead_in_s": 5.0,
    "speed.targets": [{"from_m": 37642, "speed_kmh": 50}],
}
OWN_ACCELERATIONS_M_PER_S2 = (0.5, 0.9, 1.3)
OWN_STOP_M = 39000.0
OWN_DWELL_S = 20.0


def own_configs(quick: bool) -> dict[str, dict]:
    """Overrides of the shipped line's config per run:
    a constant-speed run (surveyed) and runs through a station stop."""
    runs = {"own_constant_50": {**OWN_CONSTANT, "run_seed": 1701}}
    for number, a in enumerate(OWN_ACCELERATIONS_M_PER_S2[1:2] if quick else OWN_ACCELERATIONS_M_PER_S2):
        runs[f"own_stop_a{a:g}"] = {
            "run_seed": 1710 + number,
            "speed.targets": [{"from_m": 37642, "speed_kmh": 50}],
            "speed.acceleration_m_per_s2": a,
            "speed.braking_m_per_s2": a,
            "speed.stops": [{"milepost_m": OWN_STOP_M, "dwell_s": OWN_DWELL_S}],
        }
    return runs


def own_simulator(quick: bool) -> None:
    import yaml

    from trackcal.simulate import (
        apply_overrides,
        default_line_config,
        parse_config,
        simulate,
        system_delay,
        write_simulation,
    )
    from trackcal.workflows.calibrate import calibrate_run

    print("== trackcal's own simulator (the shipped line, speed profiles by override) ==")
    base = yaml.safe_load(default_line_config().read_text(encoding="utf-8"))
    folder = ROOT / "out" / "bench_stops" / "own"
    runs, delays = {}, {}
    for name, overrides in own_configs(quick).items():
        config = parse_config(apply_overrides(base, overrides), source=name)
        delays[name] = system_delay(config)["delay_s"]
        if not (folder / name / "run" / "run.yaml").exists():
            started = time.perf_counter()
            write_simulation(simulate(config), folder / name, overwrite=True)
            print(f"simulated {name} (run_seed {overrides['run_seed']}) in {time.perf_counter() - started:.0f} s")
        runs[name] = read_run(folder / name / "run")
    params = folder / "constant_full_survey.yaml"
    if not params.exists():
        started = time.perf_counter()
        calibration = calibrate_run(
            runs["own_constant_50"],
            (37700.0, 40000.0),
            progress=False,
            identifiability=False,
            holdout_fraction=0.0,
            echo=lambda line: None,
            delay_s=delays["own_constant_50"],
        )
        save_parameters(params, calibration.parameters)
        print(f"calibrated on own_constant_50's whole survey in {time.perf_counter() - started:.0f} s -> {params}")
    parameters = load_parameter_set(params)
    for name, run in runs.items():
        truth_grid, truth = truth_profile(folder / name / "truth" / "profile.csv")
        for chain in CHAINS:
            options = ProcessingOptions(chain=ChainOptions(mode=chain), delay_s=delays[name])
            started = time.perf_counter()
            result = process_run(run, parameters, options)
            print_scores(
                f"{name} {chain} ({time.perf_counter() - started:.1f} s)",
                score_run(result, truth_grid, truth, WINDOW_M),
            )


#: The approach to the station stop of the own simulator's runs: braking from 50 km/h ends at OWN_STOP_M.
APPROACH_M = (
    OWN_STOP_M - 158.0,
    OWN_STOP_M - 1.5,
)  # the X1 of the calibration stops below 1 m/s, 0.6 m before the stop


def approach_calibration(quick: bool) -> None:
    """Calibration on a surveyed stretch where the speed changes
    (the approach to a station), by the existing calib code.

    The calibration problem (trackcal.calib, unchanged) models the chain at the
    stretch's mean speed (omega = v k); the stretch brakes from 50 km/h to rest,
    so what the fit can and cannot identify there is printed from its own
    identifiability analysis, and the parameters are then used by both chains
    on the other runs.
    """
    import yaml

    from trackcal.simulate import default_line_config, parse_config, system_delay
    from trackcal.calib.optimise import SearchOptions
    from trackcal.workflows.calibrate import calibrate_run

    print(f"== calibration on the approach to the stop ({APPROACH_M[0]:g}-{APPROACH_M[1]:g} m) of own_stop_a0.9 ==")
    folder = ROOT / "out" / "bench_stops" / "own"
    delay = system_delay(parse_config(yaml.safe_load(default_line_config().read_text(encoding="utf-8"))))["delay_s"]
    run = read_run(folder / "own_stop_a0.9" / "run")
    started = time.perf_counter()
    calibration = calibrate_run(
        run,
        APPROACH_M,
        progress=False,
        identifiability=True,
        holdout_fraction=0.0,
        echo=lambda line: None,
        delay_s=delay,
        search=SearchOptions(trials=100 if quick else None),
    )
    print(f"calibrated in {time.perf_counter() - started:.0f} s")
    for line in calibration.lines:
        print("  " + line)
    for rail, report in calibration.identifiability.items():
        print(f"  identifiability, {rail} rail:")
        for line in report.text().splitlines():
            print("    " + line)
    names = [n for n in own_configs(quick) if n != "own_stop_a0.9"]
    for name in names:
        truth_grid, truth = truth_profile(folder / name / "truth" / "profile.csv")
        for chain in CHAINS:
            result = process_run(
                read_run(folder / name / "run"),
                calibration.parameters,
                ProcessingOptions(chain=ChainOptions(mode=chain), delay_s=delay),
            )
            print_scores(f"{name} {chain} (approach calib.)", score_run(result, truth_grid, truth, WINDOW_M))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=("independent", "simulator", "approach"))
    parser.add_argument("--params", type=Path)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    if args.only in (None, "independent"):
        independent(args.params)
    if args.only in (None, "simulator"):
        own_simulator(args.quick)
    if args.only in (None, "approach"):
        approach_calibration(args.quick)


if __name__ == "__main__":
    main()
