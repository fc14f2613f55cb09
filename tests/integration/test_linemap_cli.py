"""`trackcal process --map` and `trackcal map show|export|trend` end to end on the default line's run."""

import dataclasses

import numpy as np
import pandas as pd
import pytest

from trackcal.cli import main
from trackcal.io.run import AccelRecording, ChannelSpec, GpsFixes
from trackcal.io.run_reader import read_run
from trackcal.io.run_writer import write_run
from trackcal.io.shipped import LINES_DIR

RUN = LINES_DIR / "alicante-l1" / "run"


@pytest.fixture(scope="module")
def shipped():
    return read_run(RUN)


def _without_trolley(run, folder, name):
    metadata = dataclasses.replace(run.metadata, name=name)
    return write_run(dataclasses.replace(run, metadata=metadata, trolley=None, path=None), folder)


def _reversed_undeclared(run, folder):
    # the run played backwards (a traversal towards decreasing mileposts, axles swapped) whose run.yaml
    # does not say so: reference.travel left out, so the default (increasing) applies
    end = float(run.accel.time_s[-1])
    accel = AccelRecording(
        time_s=run.accel.time_s.copy(), channels={n: v[::-1].copy() for n, v in run.accel.channels.items()}
    )
    keep = run.gps.time_s <= end
    gps = GpsFixes(
        *(
            v[keep][::-1].copy()
            for v in (end - run.gps.time_s, run.gps.latitude_deg, run.gps.longitude_deg, run.gps.altitude_m)
        )
    )
    swapped = tuple(ChannelSpec(c.name, 3 - c.axle, c.rail) for c in run.metadata.accelerometers.channels)
    metadata = dataclasses.replace(
        run.metadata,
        name="reversed-undeclared",
        accelerometers=dataclasses.replace(run.metadata.accelerometers, channels=swapped),
        reference=dataclasses.replace(run.metadata.reference, travel="increasing", travel_given=False),
    )
    return write_run(dataclasses.replace(run, metadata=metadata, accel=accel, gps=gps, trolley=None, path=None), folder)


def test_process_into_a_map_then_show_export_and_trend(tmp_path, shipped, capsys):
    line_map = tmp_path / "line.map"
    assert main(["process", str(RUN), "--map", str(line_map), "--out", str(tmp_path / "first")]) == 0
    assert line_map.is_file()
    out = capsys.readouterr().out
    assert "anchored" in out and "the map holds 1 runs" in out
    profile = pd.read_csv(tmp_path / "first" / "profile.csv")
    assert list(profile.columns) == ["milepost_m", "z_left_mm", "z_right_mm"]
    assert np.allclose(np.diff(profile.milepost_m), 0.25)
    defects = pd.read_csv(tmp_path / "first" / "defects.csv")
    assert list(defects.columns) == ["rail", "kind", "start_m", "end_m", "peak_milepost_m", "value_mm", "limit_mm"]
    assert "line map:" in (tmp_path / "first" / "processing-log.txt").read_text()

    # the same recording again without its survey (another day's run would differ; the registration must find ~0)
    second = _without_trolley(shipped, tmp_path / "second-run", "second")
    assert main(["process", str(second), "--map", str(line_map), "--out", str(tmp_path / "second")]) == 0
    out = capsys.readouterr().out
    assert "registered" in out and "the map holds 2 runs" in out

    assert main(["map", "show", str(line_map)]) == 0
    shown = capsys.readouterr().out
    assert "0001-" in shown and "0002-second" in shown and "frame: trolley" in shown

    assert main(["map", "export", str(line_map), "--out", str(tmp_path / "export")]) == 0
    fused = pd.read_csv(tmp_path / "export" / "profile.csv")
    assert list(fused.columns) == ["milepost_m", "z_left_mm", "z_right_mm"]
    assert (tmp_path / "export" / "defects.csv").is_file() and (tmp_path / "export" / "fused-uncertainty.csv").is_file()
    # the two runs hold the same recording: the fused profile is the first run's
    first = pd.read_csv(tmp_path / "first" / "profile.csv")
    common = np.intersect1d(first.milepost_m, fused.milepost_m)
    inside = common[(common > 38000) & (common < 39900)]
    a = np.interp(inside, first.milepost_m, first.z_left_mm)
    b = np.interp(inside, fused.milepost_m, fused.z_left_mm)
    assert np.corrcoef(a, b)[0, 1] > 0.99

    assert main(["map", "trend", str(line_map), "--out", str(tmp_path / "trend")]) == 0
    for name in (
        "trend.csv",
        "trend-summary.csv",
        "defect-growth.csv",
        "trend-per-200m.png",
        "corrections.png",
        "runs-registered.png",
    ):
        assert (tmp_path / "trend" / name).is_file(), name
    trend = pd.read_csv(tmp_path / "trend" / "trend.csv")
    assert set(trend.rail) == {"left", "right"} and trend.sd_d1_mm.gt(0).all()


def test_a_reversed_run_without_declared_travel_is_rejected_and_nothing_written(tmp_path, shipped, capsys):
    line_map = tmp_path / "line.map"
    assert main(["process", str(RUN), "--map", str(line_map), "--out", str(tmp_path / "first")]) == 0
    capsys.readouterr()
    before = line_map.read_bytes()
    folder = _reversed_undeclared(shipped, tmp_path / "reversed")
    out = tmp_path / "out"
    assert main(["process", str(folder), "--map", str(line_map), "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert "other way" in error and "reference.travel" in error and str(line_map) in error
    assert not out.exists()
    assert main(["map", "show", str(line_map)]) == 0
    assert "runs: 1" in capsys.readouterr().out
    # exact: the file must be left untouched, byte for byte (nothing computed is compared)
    assert line_map.read_bytes() == before


def test_a_run_of_another_line_is_rejected(tmp_path, capsys):
    # the same alignment and reference point but another track (another seed): its profile does not match
    from trackcal.simulate import simulate
    from trackcal.simulate.config import apply_overrides, parse_config
    import yaml

    line_map = tmp_path / "line.map"
    assert main(["process", str(RUN), "--map", str(line_map), "--out", str(tmp_path / "first")]) == 0
    with open(LINES_DIR / "alicante-l1" / "config.yaml", encoding="utf-8") as handle:
        document = yaml.safe_load(handle)
    document = apply_overrides(document, {"seed": 4242, "trolley.enabled": False, "speed.start_milepost_m": 39100.0})
    simulation = simulate(parse_config(document))
    folder = write_run(simulation.run, tmp_path / "other-line")
    capsys.readouterr()
    assert main(["process", str(folder), "--map", str(line_map), "--out", str(tmp_path / "out")]) == 2
    assert "does not match the map" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_validation_report_with_a_map(tmp_path, capsys):
    line_map = tmp_path / "line.map"
    assert main(["process", str(RUN), "--map", str(line_map), "--out", str(tmp_path / "first")]) == 0
    out = tmp_path / "validation"
    assert main(["validate", str(RUN), "--window", "38100:39600", "--map", str(line_map), "--out", str(out)]) == 0
    html = (out / "report.html").read_text()
    assert "Line map: runs registered by their profile" in html


def test_two_process_commands_on_one_map_at_once_lose_no_run(tmp_path, shipped):
    import subprocess
    import sys

    from trackcal.linemap.store import load_snapshot

    second = _without_trolley(shipped, tmp_path / "second-run", "second")
    line_map = tmp_path / "line.map"
    command = [sys.executable, "-m", "trackcal.cli", "process"]
    processes = [
        subprocess.Popen(
            command + [str(folder), "--map", str(line_map), "--out", str(tmp_path / f"out{number}")],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        for number, folder in enumerate((RUN, second))
    ]
    for process in processes:
        _, err = process.communicate(timeout=600)
        assert process.returncode == 0, err.decode()
    snapshot = load_snapshot(line_map)
    assert sorted(r.name for r in snapshot.runs) == sorted([shipped.metadata.name, "second"])
    assert {r.status for r in snapshot.runs} <= {"anchored", "registered", "gps"}
    assert (tmp_path / "out0" / "profile.csv").is_file() and (tmp_path / "out1" / "profile.csv").is_file()


def test_the_same_run_again_adds_nothing_and_writes_the_run_as_the_map_holds_it(tmp_path, capsys):
    # e.g. the outputs of an earlier `process --map` were lost after its add: a second call recovers them
    from trackcal.io.atomic import file_sha256

    line_map = tmp_path / "line.sqlite"
    assert main(["process", str(RUN), "--map", str(line_map), "--out", str(tmp_path / "first")]) == 0
    before = file_sha256(line_map)
    capsys.readouterr()
    assert main(["process", str(RUN), "--map", str(line_map), "--out", str(tmp_path / "again")]) == 0
    assert "already in" in capsys.readouterr().out
    assert file_sha256(line_map) == before  # nothing added, nothing rewritten
    for name in ("profile.csv", "defects.csv"):
        # exact: the same code on the same inputs on one machine gives the same bits
        # (across machines the outputs agree only to rounding)
        assert (tmp_path / "again" / name).read_bytes() == (tmp_path / "first" / name).read_bytes()


def test_map_defects_lists_the_growing_dip_first_and_trend_stays_per_year_with_an_undated_run(tmp_path, capsys):
    from tests.helpers.linemap_runs import DIP_M, growing_dip_map, track

    line_map = tmp_path / "line.map"
    growing_dip_map(line_map, track(seed=11))
    assert main(["map", "defects", str(line_map), "--out", str(tmp_path / "list")]) == 0
    text = (tmp_path / "list" / "defects.csv").read_text()
    assert text.startswith("# made by trackcal map defects") and "left out (no date): 0001-surveyed" in text
    table = pd.read_csv(tmp_path / "list" / "defects.csv", comment="#")
    dip = table[(table.rail == "right") & ((table.peak_milepost_m - DIP_M).abs() < 10)]
    assert set(dip.kind) >= {"variation", "level_d1"} and dip.kind.is_unique
    assert dip["rank"].min() == 1  # the growing dip is the most urgent
    assert (dip.growth_mm_per_year > 10).all() and (dip.dated_runs == 4).all()
    level = dip[dip.kind == "level_d1"].iloc[0]
    assert level.km == "2+400.0" or level.km.startswith("2+4")
    assert (
        level.earliest_immediate_action_utc <= level.reaches_immediate_action_utc <= level.latest_immediate_action_utc
    )
    assert main(["map", "trend", str(line_map), "--out", str(tmp_path / "trend")]) == 0
    growth = pd.read_csv(tmp_path / "trend" / "defect-growth.csv", comment="#")
    assert list(growth.columns[: len(table.columns)]) == list(table.columns)
    summary = pd.read_csv(tmp_path / "trend" / "trend-summary.csv")
    assert "trend_mm_per_year" in summary.columns and (summary.runs_left_out == "0001-surveyed").all()
