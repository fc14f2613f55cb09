"""From profiles to maintenance: one growing defect followed through a line map of simulated runs, growth and forecast.

Run from the repository root::

    .venv/bin/python benchmarks/bench_maintenance.py [--seed S] [--keep DIR]

The default line of trackcal's simulator (:mod:`trackcal.simulate`) with a
cosine dip on the right rail at 39180 m (10 m long) that deepens from 6 to
18 mm over four dated runs a quarter apart (January to October, both
directions, 40-65 km/h, each run its own GPS errors: 1.2 m white noise, a
0.9 m Gauss-Markov bias over 100 s, 0.1 s latency), after a surveyed run
without a date (the issue's case). Every run is processed by the chain with
the simulator's own vehicle (``vehicle: quarter_bogie``) and a neutral
filter, with the true system delay, and added to one map; ``process --map``
in other words, without a calibration (the chain is not what this measures).

Printed, against the targets of issue 21:

1. the defect tracks within 10 m of the dip (per kind: one), and whether each
   has a value on every dated run;
2. their growth rate [mm/year] against the growth of the same measure on the
   true track (least squares through the true values at the four dates);
3. the forecast date of reaching each limit and its 95 % range, against the
   date the true measure reaches it;
4. as a baseline measured in the same run, the old tracker's answer (peaks
   within 3 m, the value of each run's own NRV peak): how many tracks it
   makes of the dip, and their signs;
5. a simulated day of service (``tests/data/days/short-day.yaml``, one round
   trip) processed with ``--map``: where every pass written in
   DIR/passes/NNN/profile.csv sits against the truth (the D1 lag of both rails
   together, as bench_positions places single runs; each rail alone printed
   below it), in the map's frame, against the same day processed without a map
   (GPS positions: the baseline).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
from datetime import datetime, timezone
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

DIP = {"kind": "cosine_dip", "milepost_m": 39180.0, "length_m": 10.0, "rail": "right", "label": "growing-dip-39180"}
DEPTHS_MM = [6.0, 10.0, 14.0, 18.0]
DATES = ["2026-01-15T08:00:00Z", "2026-04-15T08:00:00Z", "2026-07-15T08:00:00Z", "2026-10-15T08:00:00Z"]
RUNS = [(45.0, "increasing"), (55.0, "decreasing"), (40.0, "increasing"), (65.0, "decreasing")]
GPS = {"noise_m": 1.2, "bias_m": 0.9, "bias_time_constant_s": 100.0, "latency_s": 0.1}
UNITY = Path(__file__).resolve().parents[1] / "tests" / "data" / "params" / "unity_filter.yaml"
TARGET_GROWTH = 0.20
TARGET_DAY_LAG_M = 0.5
DAY_CONFIG = Path(__file__).resolve().parents[1] / "tests" / "data" / "days" / "short-day.yaml"


def document(seed: int, depth_mm: float, entry: dict) -> dict:
    """The default line, the simulator's own vehicle, the issue's GPS and the growing dip at one depth: one run."""
    from trackcal.simulate import default_line_config

    doc = yaml.safe_load(default_line_config().read_text(encoding="utf-8"))
    doc["gps"] = dict(doc["gps"], **GPS)
    doc["vehicle"] = {"model": "quarter_bogie"}
    doc["reference"] = {"milepost_m": 38900.0}
    doc["defects"] = list(doc["defects"]) + [dict(DIP, depth_mm=depth_mm)]
    doc["seed"] = seed
    doc["campaign"] = {"runs": [entry]}
    return doc


def true_measures(truth_m: np.ndarray, truth_mm: np.ndarray, kind: str, sign: int) -> float:
    """The track's measure on the true right rail:
    the extremum of the track's sign (``sign * value``, a magnitude) of the
    3 m variation or the D1 level within the dip and 1.5 m either side (the same extremum the track follows)."""
    from trackcal.model.bands import EN13848_BANDS, bandpass
    from trackcal.model.defects import variation

    spacing = float(truth_m[1] - truth_m[0])
    signal = (
        variation(truth_m, truth_mm, 3.0) if kind == "variation" else bandpass(truth_mm, spacing, EN13848_BANDS["D1"])
    )
    near = np.abs(truth_m - DIP["milepost_m"]) <= DIP["length_m"] / 2 + 1.5
    return float(np.nanmax(sign * signal[near]))


def true_depth(truth_m: np.ndarray, truth_mm: np.ndarray, followed) -> float:
    """The depth of the track's feature on the true right rail:
    its D1 level's extremum of the sign the track reads, as a
    magnitude, within the dip and 3 m either side."""
    from trackcal.model.bands import EN13848_BANDS, bandpass

    level = bandpass(truth_mm, float(truth_m[1] - truth_m[0]), EN13848_BANDS["D1"])
    sign = 1 if dict(followed.depths_mm) and list(dict(followed.depths_mm).values())[-1] >= 0 else -1
    near = np.abs(truth_m - DIP["milepost_m"]) <= DIP["length_m"] / 2 + 3.0
    return float(np.nanmax(sign * level[near]))


def old_tracks(snapshot, distance_m: float = 3.0) -> list[tuple[float, list[float]]]:
    """The tracker before issue 21 (peaks within 3 m, each run's own NRV peak value),
    on the same defects: the baseline."""
    order = sorted(range(len(snapshot.runs)), key=lambda i: (snapshot.runs[i].started_utc or "", i))
    tracks: list[dict] = []
    for i in order:
        run_id = snapshot.runs[i].run_id
        for d in (d for d in snapshot.defects if d.run_id == run_id):
            match = next(
                (
                    t
                    for t in tracks
                    if t["rail"] == d.rail
                    and t["kind"] == d.kind
                    and abs(t["peak"] - d.peak_milepost_m) <= distance_m
                    and t["values"][-1][0] != run_id
                ),
                None,
            )
            if match is None:
                tracks.append({"rail": d.rail, "kind": d.kind, "peak": d.peak_milepost_m, "values": []})
                match = tracks[-1]
            match["values"].append((run_id, d.value_mm))
    return [
        (t["peak"], [v for _, v in t["values"]])
        for t in tracks
        if t["rail"] == DIP["rail"] and abs(t["peak"] - DIP["milepost_m"]) < 10
    ]


def d1_lag_m(
    milepost_m: np.ndarray, z_mm: dict[str, np.ndarray], truth_m: np.ndarray, truth_mm: dict[str, np.ndarray]
) -> float:
    """Where a pass sits against the truth in D1 [m] (> 0: ahead):
    the shift (0.05 m steps, within 5 m) of best correlation
    summed over the rails given (both rails: the placement of the pass, as bench_positions measures single runs)."""
    from trackcal.model.bands import EN13848_BANDS, bandpass

    shifts = np.arange(-5.0, 5.0001, 0.05)
    total = np.zeros(shifts.size)
    for rail, z in z_mm.items():
        inside = (milepost_m > truth_m[0] + 10) & (milepost_m < truth_m[-1] - 10) & np.isfinite(z)
        s = milepost_m[inside]
        spacing = float(s[1] - s[0])
        ours = bandpass(z[inside], spacing, EN13848_BANDS["D1"])[50:-50]
        total += [
            np.corrcoef(
                ours, bandpass(np.interp(s - shift, truth_m, truth_mm[rail]), spacing, EN13848_BANDS["D1"])[50:-50]
            )[0, 1]
            for shift in shifts
        ]
    return float(shifts[int(np.argmax(total))])


def day_lags(work: Path) -> list[tuple[str, str, float, float]]:
    """Per pass and rail of a simulated day: lag against the truth written with --map (map frame) and without (GPS)."""
    import pandas as pd

    from trackcal.cli import main as cli
    from trackcal.simulate.day import DayConfig, load_day_config, simulate_day

    config = load_day_config(DAY_CONFIG)
    short = config.day.model_copy(
        update={"round_trips": 1, "depot": None, "start_standstill_s": 20.0, "end_standstill_s": 20.0}
    )
    run_dir, truth_dir, _ = simulate_day(DayConfig(base=config.base, day=short), work / "day", overwrite=True)
    common = ["--params", str(UNITY), "--delay", "0.1", "--no-progress"]
    the_map = work / "day.map"
    for suffix in ("", "-wal", "-shm"):
        Path(str(the_map) + suffix).unlink(missing_ok=True)
    with contextlib.redirect_stdout(io.StringIO()):  # the commands' own summaries: not the benchmark's figures
        assert cli(["process", str(run_dir), "--out", str(work / "day-map"), "--map", str(the_map), *common]) == 0
        assert cli(["process", str(run_dir), "--out", str(work / "day-gps"), *common]) == 0
    truth = pd.read_csv(truth_dir / "profile.csv")
    rows = []
    truth_m = truth.milepost_m.to_numpy()
    true = {rail: truth[f"z_{rail}_mm"].to_numpy() for rail in ("left", "right")}
    for folder in sorted((work / "day-map" / "passes").iterdir()):
        for rails in (("left", "right"), ("left",), ("right",)):
            lags = []
            for out in ("day-map", "day-gps"):
                profile = pd.read_csv(work / out / "passes" / folder.name / "profile.csv")
                m = profile.milepost_m.to_numpy()
                lags.append(
                    d1_lag_m(
                        m, {r: profile[f"z_{r}_mm"].to_numpy() for r in rails}, truth_m, {r: true[r] for r in rails}
                    )
                )
            rows.append((folder.name, "+".join(rails), lags[0], lags[1]))
    return rows


def main(argv: list[str] | None = None) -> int:
    import pandas as pd

    from trackcal.io.paramfile import load_parameter_set
    from trackcal.io.run_reader import read_run
    from trackcal.io.standards import level_limits_for_speed, load_nrv_limits
    from trackcal.linemap.store import add_run, load_snapshot
    from trackcal.linemap.tracks import parse_utc
    from trackcal.simulate import default_line_config, parse_config, simulate_campaign
    from trackcal.workflows.process import ProcessingOptions, process_run

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--seed", type=int, default=2100, help="seed of the runs (the track's seed is the default line's)"
    )
    parser.add_argument("--keep", type=Path, default=None, help="keep the runs and the map in this folder")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    work = args.keep or Path(tempfile.mkdtemp(prefix="bench-maintenance-"))
    work.mkdir(parents=True, exist_ok=True)
    map_path = work / "line.map"
    for suffix in ("", "-wal", "-shm"):
        Path(str(map_path) + suffix).unlink(missing_ok=True)

    entries = [
        (
            {"name": "surveyed", "seed": args.seed, "speed_kmh": 50.0, "travel": "increasing", "trolley": True},
            DEPTHS_MM[0],
        )
    ]
    for number, ((speed, travel), date, depth) in enumerate(zip(RUNS, DATES, DEPTHS_MM), start=1):
        entries.append(
            (
                {
                    "name": f"q{number}-{speed:.0f}-{travel[:3]}",
                    "seed": args.seed + number,
                    "speed_kmh": speed,
                    "travel": travel,
                    "started_utc": date,
                },
                depth,
            )
        )
    base_seed = yaml.safe_load(default_line_config().read_text(encoding="utf-8"))["seed"]  # the default line's track
    parameters = load_parameter_set(UNITY)
    truths, sims = [], []
    for entry, depth in entries:
        config = parse_config(document(base_seed, depth, entry))
        output = simulate_campaign(config, work / "runs", overwrite=True)[0]
        sims.append(output)
        table = pd.read_csv(output.truth_dir / "profile.csv")
        truths.append((table.milepost_m.to_numpy(), table.z_right_mm.to_numpy()))
    print(f"simulated {len(sims)} runs in {time.perf_counter() - started:.1f} s")
    tick = time.perf_counter()
    for output in sims:
        run = read_run(output.run_dir)
        processed = process_run(run, parameters, ProcessingOptions(delay_s=output.truth.delay_s))
        add_run(map_path, processed, run, parameter_file=UNITY)
    snapshot = load_snapshot(map_path)
    print(
        f"processed and added them in {time.perf_counter() - tick:.1f} s; map: "
        + ", ".join(f"{r.run_id} {r.status} {r.started_utc or 'no date'}" for r in snapshot.runs)
    )

    dated = [r.run_id for r in snapshot.runs if r.started_utc]
    near = [
        t for t in snapshot.defect_tracks if t.rail == DIP["rail"] and abs(t.peak_milepost_m - DIP["milepost_m"]) < 10
    ]
    years = np.array([parse_utc(d) for d in DATES])
    line_speed = float(snapshot.limits.get("line_speed_km_h", 65.0))
    limits = {
        "variation": {"nrv": load_nrv_limits().variation_limit_mm(line_speed)},
        "difference": {"nrv": load_nrv_limits().difference_mm},
        "level_d1": level_limits_for_speed(line_speed).named(),
    }
    print()
    print(f"{'track':<34} {'values on dated runs [mm]':<56} {'growth mm/yr':>16} {'true':>7} {'error':>7}")
    results = []
    for followed in near:
        values = dict(followed.values_mm)
        on_every = all(r in values for r in dated)
        true_values = np.array([true_measures(m, z, followed.kind, followed.sign) for m, z in truths[1:]])
        slope, intercept = np.polyfit(years - years[0], true_values, 1)
        error = followed.growth.rate_per_year / slope - 1.0 if slope else float("nan")
        shown = (
            " ".join(f"{values[r]:+.1f}" if r in values else "-" for r in dated)
            + " (true "
            + " ".join(f"{followed.sign * v:+.1f}" for v in true_values)
            + ")"
        )
        print(
            f"{followed.kind + ' at ' + format(followed.peak_milepost_m, '.1f') + ' m':<34} {shown:<56} "
            f"{followed.growth.rate_per_year:7.2f} +- "
            f"{followed.growth.rate_sd_per_year:5.2f} {slope:7.2f} {100 * error:+6.1f}%"
        )
        true_depths = np.array([true_depth(m, z, followed) for m, z in truths[1:]])
        depth_slope, depth_intercept = np.polyfit(years - years[0], true_depths, 1)
        depth_error = followed.depth_growth.rate_per_year / depth_slope - 1.0 if depth_slope else float("nan")
        depths = dict(followed.depths_mm)
        depth_sign = 1 if depths and list(depths.values())[-1] >= 0 else -1
        shown = (
            " ".join(f"{depths[r]:+.1f}" if r in depths else "-" for r in dated)
            + " (true "
            + " ".join(f"{depth_sign * v:+.1f}" for v in true_depths)
            + ")"
        )
        print(
            f"{'  its depth (D1 level)':<34} {shown:<56} {followed.depth_growth.rate_per_year:7.2f} +- "
            f"{followed.depth_growth.rate_sd_per_year:5.2f} {depth_slope:7.2f} {100 * depth_error:+6.1f}%"
        )
        for forecast in followed.forecasts:
            on_depth = forecast.name in limits["level_d1"] and followed.kind != "level_d1"
            limit = (limits["level_d1"] if on_depth else limits.get(followed.kind, {})).get(forecast.name)
            b, a = (depth_slope, depth_intercept) if on_depth else (slope, intercept)
            true_date = years[0] + (limit - a) / b if limit is not None and b > 0 else float("nan")
            inside = (
                forecast.earliest_utc is not None
                and forecast.latest_utc is not None
                and parse_utc(forecast.earliest_utc) <= true_date <= parse_utc(forecast.latest_utc)
            )
            true_text = (
                datetime.fromtimestamp(true_date * 365.25 * 86400, tz=timezone.utc).strftime("%Y-%m-%d")
                if np.isfinite(true_date)
                else "-"
            )
            print(
                f"    reaches {forecast.name} {forecast.limit_mm:g} mm: "
                f"{forecast.utc or '-'} [{forecast.earliest_utc or '-'}, "
                f"{forecast.latest_utc or 'open'}]; true {true_text}: {'within' if inside else 'OUTSIDE'} the range"
            )
            results.append((followed.kind, forecast.name, inside))
        results.append((followed.kind, "growth", abs(error) <= TARGET_GROWTH))
        results.append((followed.kind, "depth growth", abs(depth_error) <= TARGET_GROWTH))
        results.append((followed.kind, "every dated run", on_every))
    baseline = old_tracks(snapshot)
    kinds = [t.kind for t in near]
    print()
    print(f"{'figure':<52} {'before (baseline)':>22} {'now':>22} {'target':>14}")
    # (the day's row, at the end, takes its baseline from the same day processed without a map)
    print(
        f"{'tracks for the growing dip':<52} {len(baseline):>14} "
        f"({'/'.join(sorted({('+' if v > 0 else '-') for _, vs in baseline for v in vs})) or '-'}) "
        f"{len(near):>14} ({', '.join(kinds)}) {'1 per kind':>14}"
    )
    print(
        f"{'  ... of them with a value on every dated run':<52} "
        f"{sum(1 for _, vs in baseline if len(vs) >= len(dated)):>22} "
        f"{sum(1 for k, n, ok in results if n == 'every dated run' and ok):>22} {'all':>14}"
    )
    grown = f"{sum(1 for k, n, ok in results if n == 'growth' and ok)}/{len(near)}"
    print(f"{'growth within 20 % of the simulated one':<52} {'none':>22} {grown:>22} {'all':>14}")
    deep = f"{sum(1 for k, n, ok in results if n == 'depth growth' and ok)}/{len(near)}"
    print(f"{'depth growth within 20 % of the simulated one':<52} {'none':>22} {deep:>22} {'all':>14}")
    forecasts = [(k, n, ok) for k, n, ok in results if n not in ("growth", "depth growth", "every dated run")]
    held = f"{sum(1 for *_, ok in forecasts if ok)}/{len(forecasts)}"
    print(f"{'forecast dates whose range holds the true date':<52} {'none':>22} {held:>22} {'all':>14}")
    lags = day_lags(work)
    worst_map = max(abs(row[2]) for row in lags if row[1] == "left+right")
    worst_gps = max(abs(row[3]) for row in lags if row[1] == "left+right")
    print(
        f"{'day passes with --map: lag against the truth [m], worst':<52} "
        f"{worst_gps:>19.2f} m {worst_map:>19.2f} m {'<= 0.5 m':>14}"
    )
    for name, rail, in_map, on_gps in lags:
        print(f"    pass {name} {rail}: map frame {in_map:+.2f} m, GPS positions {on_gps:+.2f} m")
    results.append(("day", "lag", worst_map <= TARGET_DAY_LAG_M))
    print(
        f"\nundated runs left out of the fit: "
        f"{', '.join(sorted({r for t in near for r in t.undated_run_ids})) or 'none'}; "
        f"total {time.perf_counter() - started:.1f} s; work folder {work}"
    )
    per_kind_ok = len(near) == len(set(kinds)) and len(near) > 0
    return 0 if per_kind_ok and all(ok for *_, ok in results) else 1


if __name__ == "__main__":
    raise SystemExit(main())
