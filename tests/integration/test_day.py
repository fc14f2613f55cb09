"""A simulated day of service end to end: passes found against the simulator's timetable, per-pass
accuracy against the true profile beside a single run's, Parquet, and each kind of bad input."""

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from trackcal.cli import main
from trackcal.model.bands import EN13848_BANDS, bandpass

DAY_CONFIG = Path(__file__).resolve().parents[1] / "data" / "days" / "short-day.yaml"
UNITY = Path(__file__).resolve().parents[1] / "data" / "params" / "unity_filter.yaml"


@pytest.fixture(scope="module")
def day(tmp_path_factory):
    from trackcal.simulate.day import load_day_config, simulate_day

    folder = tmp_path_factory.mktemp("day")
    run_dir, truth_dir, passes = simulate_day(load_day_config(DAY_CONFIG), folder / "sim")
    out = folder / "out"
    assert main(["process", str(run_dir), "--out", str(out), "--no-progress"]) == 0
    return run_dir, truth_dir, passes, out


def test_every_simulated_pass_is_found_and_none_invented(day):
    _, _, truth, out = day
    passes = pd.read_csv(out / "passes.csv")
    assert list(passes.columns) == [
        "pass",
        "t_start_s",
        "t_end_s",
        "direction",
        "milepost_start_m",
        "milepost_end_m",
        "length_m",
        "speed_min_km_h",
        "speed_max_km_h",
        "status",
    ]
    assert len(passes) == len(truth) == 4
    for row, simulated in zip(passes.itertuples(), truth):
        assert row.direction == simulated.direction and row.status == "complete"
        assert abs(row.milepost_start_m - simulated.milepost_start_m) < 20.0
        assert abs(row.milepost_end_m - simulated.milepost_end_m) < 20.0
        assert abs(row.t_start_s - simulated.t_start_s) < 5.0 and abs(row.t_end_s - simulated.t_end_s) < 5.0
        folder = out / "passes" / f"{row.pass_:03d}" if hasattr(row, "pass_") else out / "passes" / f"{row[1]:03d}"
        profile = pd.read_csv(folder / "profile.csv")
        assert list(profile.columns) == ["milepost_m", "z_left_mm", "z_right_mm"]
        assert (folder / "defects.csv").is_file()
    summary = json.loads((out / "day-summary.json").read_text())
    assert summary["complete"] == 4 and summary["orientation"].startswith("trolley")
    assert (out / "day-timeline.png").stat().st_size > 10_000
    assert "4 passes: 4 complete" in (out / "day-summary.txt").read_text()


def _aligned(milepost, estimate, truth_milepost, truth, margin_m=60.0):
    """D1 agreement at the best milepost shift within +-6 m: (shift [m], r, RMSE [mm])."""
    inside = np.isfinite(estimate) & (milepost > milepost.min() + margin_m) & (milepost < milepost.max() - margin_m)
    m = milepost[inside]
    a = bandpass(estimate[inside], 0.25, EN13848_BANDS["D1"])
    best = None
    for shift in np.arange(-6.0, 6.01, 0.25):
        b = bandpass(np.interp(m + shift, truth_milepost, truth), 0.25, EN13848_BANDS["D1"])
        r = float(np.corrcoef(a, b)[0, 1])
        if best is None or r > best[1]:
            best = (float(shift), r, float(np.sqrt(np.mean((a - b) ** 2))))
    return best


def test_each_pass_is_as_accurate_as_a_single_run(day, tmp_path):
    # The single run: the simulator's one traversal of the same line, speed profile and vehicle,
    # processed as one run with the same options (neutral filter: L and P are not calibrated here,
    # so D1 is the band where the chain alone is meaningful; the simulated GPS latency 0.1 s is
    # given to both). Each is scored against its own true profile. The GPS bias (2 m rms, 60 s)
    # shifts each pass by its own few metres, so the shape is compared at the best shift and the
    # shift is bounded separately.
    from trackcal.simulate import simulate
    from trackcal.simulate.day import load_day_config
    from trackcal.workflows.day import DayOptions, process_day
    from trackcal.workflows.process import ProcessingOptions, process_run, resolve_parameters

    run_dir, truth_dir, truth, _ = day
    parameters = resolve_parameters(None, UNITY)
    options = ProcessingOptions(delay_s=0.1)
    single = simulate(load_day_config(DAY_CONFIG).base)
    single_result = process_run(single.run, parameters, options)
    reference = {
        rail: _aligned(
            single_result.milepost_m,
            single_result.z_mm[rail],
            single.track.milepost_m,
            single.track.geometry(rail) * 1e3,
        )
        for rail in ("left", "right")
    }
    out = tmp_path / "out"
    process_day(run_dir, parameters, DayOptions(processing=options), out)
    day_truth = pd.read_csv(truth_dir / "profile.csv")
    for number in range(1, len(truth) + 1):
        profile = pd.read_csv(out / "passes" / f"{number:03d}" / "profile.csv")
        for rail in ("left", "right"):
            shift, r, rmse = _aligned(
                profile.milepost_m.to_numpy(),
                profile[f"z_{rail}_mm"].to_numpy(),
                day_truth.milepost_m.to_numpy(),
                day_truth[f"z_{rail}_mm"].to_numpy(),
            )
            _, r_single, rmse_single = reference[rail]
            print(
                f"pass {number} ({truth[number - 1].direction}) {rail}: D1 r {r:.3f} (single run {r_single:.3f}), "
                f"RMSE {rmse:.3f} mm (single run {rmse_single:.3f} mm), shift {shift:+.2f} m"
            )
            assert r > r_single - 0.1
            assert rmse < 1.25 * rmse_single
            assert abs(shift) <= 5.0


def test_parquet_gives_the_same_passes(day, tmp_path):
    run_dir, _, _, out = day
    assert main(["convert", str(run_dir), "--to", "parquet", "--out", str(tmp_path / "pq")]) == 0
    assert main(["process", str(tmp_path / "pq"), "--out", str(tmp_path / "out"), "--no-progress"]) == 0
    a, b = pd.read_csv(out / "passes.csv"), pd.read_csv(tmp_path / "out" / "passes.csv")
    pd.testing.assert_frame_equal(a, b)
    pd.testing.assert_frame_equal(
        pd.read_csv(out / "passes" / "002" / "profile.csv"),
        pd.read_csv(tmp_path / "out" / "passes" / "002" / "profile.csv"),
    )


def test_a_day_without_travel_both_is_refused_with_the_reversals(day, tmp_path, capsys):
    run_dir, _, _, _ = day
    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy)
    text = (copy / "run.yaml").read_text().replace("travel: both", "travel: increasing")
    (copy / "run.yaml").write_text(text)
    assert main(["process", str(copy), "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    assert "gps.csv" in error and "reversal" in error and "travel: both" in error
    assert not (tmp_path / "out").exists()


# -- bad input: each is reported with the file and the time; the rest is processed ------------------


def _copy(run_dir: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy)
    return copy


def _process(folder: Path, tmp_path: Path) -> dict:
    out = tmp_path / "out"
    assert main(["process", str(folder), "--out", str(out), "--no-progress"]) == 0
    return json.loads((out / "day-summary.json").read_text())


def test_clock_reset_mid_day(day, tmp_path):
    run_dir, _, truth, _ = day
    copy = _copy(run_dir, tmp_path)
    reset = 0.5 * (truth[1].t_end_s + truth[2].t_start_s)  # during the depot standstill
    last_before = {}
    for name in ("accel.csv", "gps.csv"):
        frame = pd.read_csv(copy / name)
        after = frame.t >= reset
        last_before[name] = float(frame.t[~after].iloc[-1])
        frame.loc[after, "t"] = (frame.t[after] - float(frame.t[after].iloc[0])).round(6)  # the clock restarts at 0
        frame.to_csv(copy / name, index=False)
    summary = _process(copy, tmp_path)
    messages = " ".join(summary["events"])
    for name, last in last_before.items():
        assert f"{name}: the clock jumps back from t = {last:.2f} s to t = 0.00 s" in messages
    assert summary["complete"] == 4  # both epochs processed


def test_minutes_of_missing_accelerometer_samples(day, tmp_path):
    run_dir, _, truth, _ = day
    copy = _copy(run_dir, tmp_path)
    frame = pd.read_csv(copy / "accel.csv")
    start = truth[2].t_start_s + 30.0
    frame = frame[(frame.t < start) | (frame.t >= start + 60.0)]  # a minute lost in pass 3
    frame.to_csv(copy / "accel.csv", index=False)
    summary = _process(copy, tmp_path)
    messages = " ".join(summary["events"])
    assert "accel.csv: 6000 samples (60.0 s) missing between" in messages
    statuses = [row["status"] for row in summary["table"]]
    assert statuses[0] == statuses[1] == statuses[3] == "complete"
    assert statuses[2].startswith("partial") and "accelerometer samples missing" in statuses[2]


def test_a_gps_outage_of_minutes(day, tmp_path):
    run_dir, _, truth, _ = day
    copy = _copy(run_dir, tmp_path)
    frame = pd.read_csv(copy / "gps.csv")
    start = truth[0].t_start_s + 30.0
    frame = frame[(frame.t < start) | (frame.t >= start + 60.0)]  # a tunnel: a minute without fixes mid-pass
    frame.to_csv(copy / "gps.csv", index=False)
    summary = _process(copy, tmp_path)
    messages = " ".join(summary["events"])
    assert "gps.csv: no fixes for" in messages and "a GPS outage" in messages
    statuses = [row["status"] for row in summary["table"]]
    # the first pass is cut in two at the tunnel: both pieces processed, partial, saying why; the rest complete
    assert len(statuses) == 5 and statuses[2:] == ["complete"] * 3
    for status in statuses[:2]:
        assert status.startswith("partial: covers") and "cut by a GPS outage (no fixes" in status


def test_a_day_with_no_complete_pass(day, tmp_path):
    run_dir, _, truth, _ = day
    copy = _copy(run_dir, tmp_path)
    cut = truth[0].t_start_s + 0.6 * (truth[0].t_end_s - truth[0].t_start_s)  # the recording stops mid-way
    for name in ("accel.csv", "gps.csv"):
        frame = pd.read_csv(copy / name)
        frame[frame.t <= cut].to_csv(copy / name, index=False)
    summary = _process(copy, tmp_path)
    assert summary["complete"] == 0 and summary["partial"] == 1
    assert "no complete pass" in " ".join(summary["events"])
    assert summary["table"][0]["status"].startswith("partial: covers")


def test_a_truncated_last_row(day, tmp_path):
    run_dir, _, _, _ = day
    copy = _copy(run_dir, tmp_path)
    text = (copy / "accel.csv").read_text()
    last = text.rstrip("\n").split("\n")[-1]
    (copy / "accel.csv").write_text(text + last.split(",")[0].replace(".", "9", 1)[:6] + ",0.001\n")
    summary = _process(copy, tmp_path)
    messages = " ".join(summary["events"])
    assert "accel.csv: the last row (line" in messages and "is truncated; it was skipped" in messages
    assert summary["complete"] == 4


def test_without_a_survey_the_leading_axle_tells_the_direction(day, tmp_path):
    run_dir, _, truth, _ = day
    copy = _copy(run_dir, tmp_path)
    (copy / "trolley.csv").unlink()
    summary = _process(copy, tmp_path)
    assert "leads on pass 1 (trailing-axle delay" in summary["orientation"]
    assert [row["direction"] for row in summary["table"]] == [p.direction for p in truth]
    for row, simulated in zip(summary["table"], truth):
        # anchored on the reference point alone (as a single run without a survey)
        assert abs(float(row["milepost_start_m"]) - simulated.milepost_start_m) < 20.0
        assert abs(float(row["milepost_end_m"]) - simulated.milepost_end_m) < 20.0


def test_a_fix_outside_the_crs_grid_after_a_clock_reset_names_its_row(day, tmp_path, capsys):
    # latitude -1 is outside the survey CRS's grid: one error naming gps.csv and the row, counted over the whole file
    run_dir, _, truth, _ = day
    copy = _copy(run_dir, tmp_path)
    reset = 0.5 * (truth[1].t_end_s + truth[2].t_start_s)
    for name in ("accel.csv", "gps.csv"):
        frame = pd.read_csv(copy / name)
        after = frame.t >= reset
        frame.loc[after, "t"] = (frame.t[after] - float(frame.t[after].iloc[0])).round(6)
        frame.to_csv(copy / name, index=False)
    lines = (copy / "gps.csv").read_text().splitlines()
    row = len(lines) - 40  # in the second clock epoch
    cells = lines[row].split(",")
    cells[lines[0].split(",").index("lat")] = "-1"
    lines[row] = ",".join(cells)
    (copy / "gps.csv").write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    assert main(["process", str(copy), "--out", str(out), "--no-progress"]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert (
        len(error) == 1
        and f"{copy / 'gps.csv'}, column 'lat/lon', row {row}" in error[0]
        and "cannot be transformed" in error[0]
    ), error
    assert not out.exists()
