"""Passes and fleets into one line map: every processed pass is added once, workers adding at once lose none."""

import json
from pathlib import Path

import pytest

from trackcal.cli import main
from trackcal.linemap import store

DAY_CONFIG = Path(__file__).resolve().parents[1] / "data" / "days" / "short-day.yaml"


@pytest.fixture(scope="module")
def days(tmp_path_factory):
    from trackcal.simulate.day import DayConfig, load_day_config, simulate_fleet

    config = load_day_config(DAY_CONFIG)
    short = config.day.model_copy(
        update={"round_trips": 1, "depot": None, "start_standstill_s": 20.0, "end_standstill_s": 20.0}
    )
    return simulate_fleet(
        DayConfig(base=config.base, day=short), tmp_path_factory.mktemp("mapfleet") / "sim", vehicles=2, days=1
    )


def _added(summary: dict) -> list[str]:
    return [m["result"] for m in summary["map"] if m["result"].startswith("map: added")]


def test_each_pass_of_a_day_is_added_to_the_map(days, tmp_path):
    out, the_map = tmp_path / "out", tmp_path / "line.map"
    assert main(["process", str(days[0]), "--out", str(out), "--map", str(the_map), "--no-progress"]) == 0
    summary = json.loads((out / "day-summary.json").read_text())
    assert len(summary["map"]) == summary["passes"] == 2  # every processed pass has the map's answer
    added = _added(summary)
    assert added, summary["map"]
    assert len(store.load_snapshot(the_map).runs) == len(added)


def test_a_fleet_into_one_map_on_two_workers_loses_no_add_and_adds_none_twice(days, tmp_path):
    out, the_map = tmp_path / "out", tmp_path / "line.map"
    assert (
        main(["process", *map(str, days), "--out", str(out), "--map", str(the_map), "--jobs", "2", "--no-progress"])
        == 0
    )
    expected = 0
    for run_out in sorted(p for p in out.iterdir() if p.is_dir()):
        expected += len(_added(json.loads((run_out / "day-summary.json").read_text())))
    assert expected >= 2
    assert len(store.load_snapshot(the_map).runs) == expected
    # run again: every run is done, nothing is added a second time
    assert main(["process", *map(str, days), "--out", str(out), "--map", str(the_map), "--no-progress"]) == 0
    assert len(store.load_snapshot(the_map).runs) == expected


def _d1_lag_m(milepost_m, z_mm, truth_m, truth_mm) -> float:
    """Where a pass sits against the truth in D1 [m] (> 0: ahead):
    the shift (0.05 m steps) of best correlation summed over
    both rails (the placement of the pass, not of one rail's shape)."""
    import numpy as np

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


def test_day_passes_with_a_map_are_written_in_the_maps_frame(days, tmp_path):
    import pandas as pd

    map_out, gps_out, the_map = tmp_path / "map-out", tmp_path / "gps-out", tmp_path / "line.map"
    unity = Path(__file__).resolve().parents[1] / "data" / "params" / "unity_filter.yaml"  # the simulator's own chain
    common = ["--params", str(unity), "--delay", "0.1", "--no-progress"]
    assert main(["process", str(days[0]), "--out", str(map_out), "--map", str(the_map), *common]) == 0
    assert main(["process", str(days[0]), "--out", str(gps_out), *common]) == 0
    truth = pd.read_csv(days[0].parent / "truth" / "profile.csv")
    passes = sorted((map_out / "passes").iterdir())
    assert passes
    for folder in passes:
        log = json.loads((folder / "processing-log.json").read_text())
        assert log["line_map"]["run_id"]  # written from the map, as `process RUN --map` writes one run
        lags = {}
        for name, out in (("map", map_out), ("gps", gps_out)):
            profile = pd.read_csv(out / "passes" / folder.name / "profile.csv")
            rails = ("left", "right")
            lags[name] = _d1_lag_m(
                profile.milepost_m.to_numpy(),
                {r: profile[f"z_{r}_mm"].to_numpy() for r in rails},
                truth.milepost_m.to_numpy(),
                {r: truth[f"z_{r}_mm"].to_numpy() for r in rails},
            )
        print(
            f"pass {folder.name}: lag against the truth in D1, both rails: "
            f"map frame {lags['map']:+.2f} m, GPS positions {lags['gps']:+.2f} m"
        )
        assert abs(lags["map"]) <= 0.5
