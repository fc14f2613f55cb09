"""The day simulator: deterministic by seed, physical axle numbering, the timetable, the config's errors."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from trackcal.errors import ConfigError
from trackcal.io.run_reader import read_metadata
from trackcal.positioning.passes import leading_axle_from_lag
from trackcal.simulate.day import DayConfig, load_day_config, simulate_day

DAY_CONFIG = Path(__file__).resolve().parents[1] / "data" / "days" / "short-day.yaml"


@pytest.fixture(scope="module")
def short_day(tmp_path_factory):
    config = load_day_config(DAY_CONFIG)
    day = config.day.model_copy(update={"round_trips": 1, "depot": None, "chunk_s": 37.0})  # chunks cut the passes
    config = DayConfig(base=config.base, day=day)
    folder = tmp_path_factory.mktemp("simday")
    return config, simulate_day(config, folder / "a"), folder


def test_same_seed_same_bytes_whatever_the_chunking_of_the_writer(short_day):
    config, (run_a, _, passes), folder = short_day
    run_b, _, _ = simulate_day(config, folder / "b")
    for name in ("accel.csv", "gps.csv", "run.yaml", "trolley.csv"):
        # exact: the same code on the same inputs on one machine gives the same bits
        # (across machines the outputs agree only to rounding) (the same seed)
        assert (run_a / name).read_bytes() == (run_b / name).read_bytes()
    other, _, _ = simulate_day(DayConfig(base=config.base.model_copy(update={"seed": 8}), day=config.day), folder / "c")
    # exact: another seed gives other noise, so other bytes
    assert (other / "accel.csv").read_bytes() != (run_a / "accel.csv").read_bytes()


def test_run_yaml_says_travel_both_with_start_time_and_antenna(short_day):
    _, (run, _, _), _ = short_day
    metadata = read_metadata(run / "run.yaml")
    assert metadata.reference.travel == "both"
    # exact: a decimal written in the file is parsed to the nearest double, as is the literal here
    assert metadata.started_utc.isoformat() == "2026-03-14T05:00:00+00:00" and metadata.antenna_from_axle1_m == 0.0


def test_timetable_and_physical_axle_numbering(short_day):
    config, (run, truth_dir, passes), _ = short_day
    truth = pd.read_csv(truth_dir / "passes.csv")
    assert list(truth.direction) == ["increasing", "decreasing"]
    assert truth.t_start_s[0] == pytest.approx(config.day.start_standstill_s)
    # the second pass leaves after the terminus dwell
    assert truth.t_start_s[1] - truth.t_end_s[0] == pytest.approx(config.day.terminus_dwell_s, abs=0.02)
    accel = pd.read_csv(run / "accel.csv")
    for row in truth.itertuples():
        # the stretch at the far end (50 km/h from 1560 m, times the pass's speed scale): after the
        # acceleration on the way back, before the braking on the way out; there the trailing axle's
        # signal is the leading one's, wheelbase / v later
        speed = 50.0 / 3.6 * row.speed_scale
        ramp = speed / 1.0  # seconds to reach it at 1 m/s^2, or to brake from it
        if row.direction == "increasing":
            window = (accel.t > row.t_end_s - ramp - 14.0) & (accel.t < row.t_end_s - ramp - 1.0)
        else:
            window = (accel.t > row.t_start_s + ramp + 1.0) & (accel.t < row.t_start_s + ramp + 14.0)
        axle, contrast = leading_axle_from_lag(
            accel.t[window].to_numpy(),
            accel.az_a1_left[window].to_numpy(),
            accel.az_a2_left[window].to_numpy(),
            np.full(int(window.sum()), speed),
            1.8,
            window_s=5.0,
        )
        assert abs(contrast) > 0.1
        assert axle == (1 if row.direction == "increasing" else 2), (row, contrast)


def test_unknown_day_key_suggests_the_right_one(tmp_path):
    text = DAY_CONFIG.read_text().replace("terminus_dwell_s:", "terminus_dwel_s:")
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match="day.terminus_dwel_s: unknown key; did you mean 'terminus_dwell_s'"):
        load_day_config(path)
