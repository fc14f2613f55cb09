"""trackcal.simulate.campaign: runs of one line, both directions, each run's truth."""

from __future__ import annotations

import filecmp

import numpy as np
import pytest
import yaml

from trackcal.io.run_reader import read_run
from trackcal.simulate import campaign_configs, load_config, parse_config, simulate, simulate_campaign, write_simulation

LINE = {
    "name": "campaign-line",
    "seed": 5,
    "line": {
        "start_milepost_m": 900.0,
        "anchor": {"milepost_m": 1000.0, "x": 720000.0, "y": 4260000.0, "azimuth_deg": 60.0},
        "elements": [
            {"type": "straight", "length_m": 150.0},
            {"type": "arc", "length_m": 100.0, "radius_m": 300.0, "turn": "left"},
            {"type": "straight", "length_m": 150.0},
        ],
    },
    "defects": [{"kind": "cosine_dip", "milepost_m": 1100.0, "length_m": 6.0, "depth_mm": 8.0, "rail": "left"}],
    "speed": {
        "start_milepost_m": 930.0,
        "end_milepost_m": 1250.0,
        "dwell_start_s": 1.0,
        "dwell_end_s": 1.0,
        "targets": [{"from_m": 930.0, "speed_kmh": 40.0}, {"from_m": 1150.0, "speed_kmh": 30.0}],
    },
    "vehicle": {"model": "quarter_bogie"},
    "gps": {"antenna_offset_m": 1.5, "latency_s": 0.12},
    "accelerometers": {"delay_s": 0.01},
    "campaign": {
        "runs": [
            {"name": "up", "seed": 1, "trolley": True},
            {"name": "down", "seed": 2, "travel": "decreasing", "trolley": True},
        ],
        "generator": {"count": 3, "seed": 9, "speed_kmh": [30, 80]},
    },
}


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("campaign")
    return out, simulate_campaign(parse_config(LINE), out)


def test_generated_runs_are_drawn_from_their_seed():
    configs = campaign_configs(parse_config(LINE))
    assert [c.name for c in configs] == ["up", "down", "campaign-line-03", "campaign-line-04", "campaign-line-05"]
    again = campaign_configs(parse_config(LINE))
    assert [c.run_seed for c in configs] == [c.run_seed for c in again]
    generated = configs[2:]
    assert len({c.run_seed for c in generated}) == 3
    assert [c.reference.travel for c in generated] == ["increasing", "decreasing", "increasing"]
    assert all(30 <= c.speed.targets[0].speed_kmh <= 80 for c in generated)
    assert [c.started_utc.day for c in generated] == [14, 15, 16]
    assert all(c.seed == 5 for c in configs)  # one line
    other = dict(LINE, campaign=dict(LINE["campaign"], generator=dict(LINE["campaign"]["generator"], seed=10)))
    assert [c.run_seed for c in campaign_configs(parse_config(other))[2:]] != [c.run_seed for c in generated]


def test_the_decreasing_run_is_written_in_the_run_format(campaign):
    out, outputs = campaign
    down = next(o for o in outputs if o.name == "down")
    run = read_run(down.run_dir, require_trolley=True)
    assert run.metadata.reference.travel == "decreasing"
    # exact: a decimal written in the file is parsed to the nearest double, as is the literal here
    assert run.metadata.antenna_from_axle1_m == 1.5
    assert np.all(np.diff(run.trolley.milepost_m) > 0)  # rows along the track
    truth = down.truth
    assert truth.milepost_m[0] == pytest.approx(1250.0) and truth.milepost_m[-1] == pytest.approx(930.0, abs=1e-3)
    assert np.all(np.diff(truth.milepost_m) <= 1e-9)
    # axle 1 leads: axle 2 meets the same track one wheelbase later
    rate = run.metadata.accelerometers.sample_rate_hz
    a1, a2 = run.accel.channels["az_a1_left"], run.accel.channels["az_a2_left"]
    moving = truth.speed_m_per_s > 5
    lags = np.arange(-200, 201)
    score = [np.dot(a1[moving][200:-200], np.roll(a2[moving], -lag)[200:-200]) for lag in lags]
    slowest, fastest = 1.8 / np.max(truth.speed_m_per_s) * rate, 1.8 / np.median(truth.speed_m_per_s[moving]) * rate
    assert slowest - 1 <= lags[int(np.argmax(score))] <= fastest + 1


def test_both_directions_run_over_the_same_line(campaign):
    out, outputs = campaign
    up, down = outputs[0], outputs[1]
    # exact: the same code on the same inputs on one machine gives the same bits
    # (across machines the outputs agree only to rounding) (one track for both directions)
    assert (up.truth_dir / "profile.csv").read_text() == (down.truth_dir / "profile.csv").read_text()
    assert up.truth.run_seed != down.truth.run_seed
    # the GPS errors differ from run to run
    assert not np.allclose(up.truth.gps_bias_along_m[:50], down.truth.gps_bias_along_m[:50])
    summary = yaml.safe_load((down.truth_dir / "summary.yaml").read_text())
    assert summary["travel"] == "decreasing"
    # system delay: latency minus the acquisition's delay minus the anti-alias group delay (6th order at 40 Hz)
    assert summary["timing"]["delay_s"] == pytest.approx(0.12 - 0.01 - summary["timing"]["anti_alias_group_delay_s"])
    assert 0.01 < summary["timing"]["anti_alias_group_delay_s"] < 0.02
    listing = yaml.safe_load((out / "campaign.yaml").read_text())
    assert [r["name"] for r in listing["runs"]] == [o.name for o in outputs]


def test_the_antenna_and_the_delays_are_where_the_truth_says(campaign):
    _, outputs = campaign
    for output in outputs[:2]:
        truth_gps = np.loadtxt(output.truth_dir / "gps.csv", delimiter=",", skiprows=1)
        time_s, antenna = truth_gps[:, 0], truth_gps[:, 9]
        direction = 1 if output.truth.travel == "increasing" else -1
        # the fix stamped t shows the antenna at t - latency, 1.5 m behind axle 1 along the travel
        axle1 = np.interp(time_s - 0.12, output.truth.sample_time_s, output.truth.milepost_m)
        np.testing.assert_allclose(antenna, axle1 - direction * 1.5, atol=0.02)


def test_each_run_simulates_alone_to_the_same_bytes(campaign, tmp_path):
    _, outputs = campaign
    down = outputs[1]
    alone = simulate(load_config(down.truth_dir / "config.yaml"))
    write_simulation(alone, tmp_path)
    for name in ("accel.csv", "gps.csv", "trolley.csv", "run.yaml"):
        # exact: the same code on the same inputs on one machine gives the same bits
        # (across machines the outputs agree only to rounding)
        assert filecmp.cmp(down.run_dir / name, tmp_path / "run" / name, shallow=False), name
