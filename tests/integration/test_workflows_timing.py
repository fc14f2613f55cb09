"""The system delay measured on simulated passes and applied in processing (trackcal.workflows.timing).

Independent truth: the simulator's timing (GPS latency minus the acquisition
delay minus the anti-alias group delay) and the true milepost of every
sample. The chain's parameters are the simulated sensor's own (corner,
AC-coupling ratio, unit gain), so no optimiser is involved.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import yaml

from trackcal.io.paramfile import CalibratedParameters, RailParameters, SystemTiming, load_parameters, save_parameters
from trackcal.io.run_reader import read_run
from trackcal.simulate import default_line_config, parse_config, simulate_campaign, system_delay
from trackcal.calib.optimise import SearchOptions
from trackcal.workflows.calibration_options import CalibrationOptions
from trackcal.workflows.process import ProcessingOptions, process_run
from trackcal.workflows.timing import calibrate_timing

STRETCH = (37800.0, 37956.5)
TRUE_DELAY_S = 0.15


def _line(**gps) -> dict:
    document = yaml.safe_load(default_line_config().read_text())
    document["speed"] = dict(document["speed"], end_milepost_m=38250.0)
    document["defects"] = [d for d in document["defects"] if d["milepost_m"] < 38200]
    document["vehicle"] = {"model": "quarter_bogie"}
    document["reference"] = {"milepost_m": 38100.0}  # passed by every run of this shorter stretch
    document["gps"] = dict(document["gps"], gaps=[], **gps)
    document["accelerometers"] = dict(document["accelerometers"], delay_s=0.02)  # a clock offset, against the latency
    config = parse_config(document)
    timing = system_delay(config)
    # the latency that makes the system delay TRUE_DELAY_S
    document["gps"]["latency_s"] = TRUE_DELAY_S + timing["acquisition_delay_s"] + timing["anti_alias_group_delay_s"]
    return document


def _sensor_parameters() -> CalibratedParameters:
    values = {
        "sensor_corner_hz": 0.5,
        "second_corner_ratio": 0.2,
        "gain": 1.0,
        "longest_wavelength_m": 150.0,
        "lowest_frequency_hz": 0.05,
    }
    return CalibratedParameters(
        variant="sensor",
        rails={rail: RailParameters(values=dict(values)) for rail in ("left", "right")},
        smoothing_width_rad_per_m=None,
    )


@pytest.fixture(scope="module")
def passes(tmp_path_factory):
    document = _line(bias_m=0.6, bias_time_constant_s=100.0, noise_m=1.2, dropout_rate_per_s=0.0)
    document["campaign"] = {
        "runs": [
            {"name": "p35", "seed": 11, "speed_kmh": 35, "trolley": True},
            {"name": "p50-down", "seed": 12, "speed_kmh": 50, "trolley": True, "travel": "decreasing"},
            {"name": "p65", "seed": 13, "speed_kmh": 65, "trolley": True},
            {"name": "p75-down", "seed": 14, "speed_kmh": 75, "trolley": False, "travel": "decreasing"},
        ]
    }
    outputs = simulate_campaign(parse_config(document), tmp_path_factory.mktemp("passes"))
    return outputs, [read_run(o.run_dir) for o in outputs]


def test_the_simulated_system_delay_is_the_one_asked_for(passes):
    outputs, _ = passes
    assert all(o.truth.delay_s == pytest.approx(TRUE_DELAY_S, abs=1e-9) for o in outputs)
    assert [o.truth.travel for o in outputs] == ["increasing", "decreasing", "increasing", "decreasing"]


def test_delay_recovered_from_passes_at_several_speeds_and_both_directions(passes):
    outputs, runs = passes
    lines = []
    timing = calibrate_timing(runs, _sensor_parameters(), STRETCH, CalibrationOptions(), say=lines.append)
    estimate = timing.estimate
    print("\n" + "\n".join(lines))
    assert estimate.separable and estimate.method == "random_effects"
    assert abs(estimate.delay_s - TRUE_DELAY_S) <= 2 * estimate.delay_standard_error_s
    # With four passes and GPS biases of 0.6 m per axis the standard error itself is about 0.02 s:
    # the draw of the biases, not the lags, sets the error (next test), so no tighter bound holds.
    assert estimate.delay_standard_error_s < 0.03
    # the last pass has no survey of its own: it is compared with the first one's
    assert [p.survey for p in timing.passes] == ["own", "own", "own", "borrowed"]
    assert [p.direction for p in timing.passes] == [1, -1, 1, -1]


def test_the_lags_measure_each_pass_true_bias(passes):
    # processed at the true delay, what the lags still see is the pass's own along-track error,
    # which the truth gives sample by sample
    from trackcal.workflows.timing import measure_lags

    outputs, runs = passes
    parameters = _sensor_parameters()
    for output, run in zip(outputs[:3], runs[:3]):
        processed = process_run(run, parameters, ProcessingOptions(delay_s=TRUE_DELAY_S, apply_position_offset=False))
        truth = output.truth
        on = (
            (truth.signal_milepost_m > STRETCH[0] + 5)
            & (truth.signal_milepost_m < STRETCH[1] - 5)
            & (truth.speed_m_per_s > 1.0)
        )
        true_lag = float(np.mean(truth.signal_milepost_m[on] - processed.positions.milepost_m[on]))
        lags = measure_lags(run, parameters, STRETCH, delay_s=TRUE_DELAY_S)
        print(f"\n{output.name}: true lag {true_lag:+.2f} m, measured {np.round(lags.lag_m, 2)}")
        assert np.mean(lags.lag_m) == pytest.approx(true_lag, abs=0.3)


def test_one_pass_at_constant_speed_is_reported_as_not_separable(passes):
    _, runs = passes
    # p50-down runs at a constant 50 km/h over the stretch, far from its start
    timing = calibrate_timing([runs[1]], _sensor_parameters(), STRETCH, CalibrationOptions(), say=lambda line: None)
    estimate = timing.estimate
    speeds = timing.passes[0].speed_m_per_s
    assert np.ptp(speeds) < 0.5
    # exact: the value given is passed through unchanged, no arithmetic (the prior delay)
    assert not estimate.separable and estimate.method == "prior" and estimate.delay_s == 0.0
    assert estimate.delay_standard_error_s is None
    assert "NOT separable" in estimate.assumption and "1 pass" in estimate.assumption
    assert estimate.within_standard_error_s > 0.1  # the numbers behind the verdict
    block = timing.block()
    assert block.separable is False and block.diagnostics["within_condition_number"] > 10


@pytest.fixture(scope="module")
def unbiased(tmp_path_factory):
    # GPS without bias and with little noise: what is left is the delay and the smoother
    document = _line(bias_m=0.0, noise_m=0.3, dropout_rate_per_s=0.0)
    document["trolley"] = dict(document.get("trolley", {}), enabled=False)
    document["campaign"] = {
        "runs": [
            {"name": "up70", "seed": 21, "speed_kmh": 70},
            {"name": "down70", "seed": 22, "speed_kmh": 70, "travel": "decreasing"},
        ]
    }
    outputs = simulate_campaign(parse_config(document), tmp_path_factory.mktemp("unbiased"))
    return outputs


@pytest.mark.parametrize("index", [0, 1], ids=["increasing", "decreasing"])
def test_the_calibrated_delay_places_runs_in_both_directions(unbiased, tmp_path, index):
    output = unbiased[index]
    run = read_run(output.run_dir)
    parameters = dataclasses.replace(
        _sensor_parameters(),
        timing=SystemTiming(delay_s=TRUE_DELAY_S, delay_standard_error_s=0.01, method="random_effects"),
    )
    save_parameters(tmp_path / "p.yaml", parameters)
    parameters = load_parameters(tmp_path / "p.yaml")  # the delay travels through the file
    truth = output.truth
    moving = truth.speed_m_per_s > 15.0
    errors = {}
    for label, options in (("with", ProcessingOptions()), ("without", ProcessingOptions(delay_s=0.0))):
        result = process_run(run, parameters, options)
        errors[label] = result.positions.milepost_m[moving] - truth.signal_milepost_m[moving]
    direction = 1 if truth.travel == "increasing" else -1
    speed = float(np.mean(truth.speed_m_per_s[moving]))
    print(
        f"\n{truth.travel}: mean milepost error with the delay {np.mean(errors['with']):+.3f} m, "
        f"without {np.mean(errors['without']):+.3f} m (v tau = {speed * TRUE_DELAY_S:.2f} m)"
    )
    assert abs(np.mean(errors["with"])) < 0.3
    # without it the run lands v tau behind along its travel: the sign follows the direction
    assert np.mean(errors["without"]) * direction == pytest.approx(-speed * TRUE_DELAY_S, abs=0.3)


def test_the_calibrate_command_takes_several_runs_and_process_applies_their_delay(passes, tmp_path, capsys):
    from trackcal.cli import main

    outputs, runs = passes
    out = tmp_path / "parameters.yaml"
    argv = [
        "calibrate",
        *(str(o.run_dir) for o in outputs),
        "--stretch",
        f"{STRETCH[0]}:{STRETCH[1]}",
        "--out",
        str(out),
        "--trials",
        "15",
        "--starts",
        "1",
        "--holdout",
        "0",
        "--no-identifiability",
        "--no-progress",
    ]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "pass p75-down: decreasing" in printed and "system delay" in printed
    parameters = load_parameters(out)
    timing = parameters.timing
    assert timing.method == "random_effects" and timing.separable
    assert [r["travel"] for r in timing.runs] == ["increasing", "decreasing", "increasing", "decreasing"]
    assert abs(timing.delay_s - TRUE_DELAY_S) <= 2 * timing.delay_standard_error_s
    # the chain run's own offset keeps only its GPS bias, not s v tau
    assert all(abs(rail.position_offset_m) < 2.0 for rail in parameters.rails.values())
    processed = tmp_path / "processed"
    assert main(["process", str(outputs[2].run_dir), "--params", str(out), "--out", str(processed)]) == 0
    log = (processed / "processing-log.txt").read_text()
    assert f"timing: system delay {timing.delay_s:.4f}" in log and "from the parameter file (random_effects)" in log


def test_the_chain_calibrated_on_all_passes_comes_closer_to_the_simulated_sensor(passes):
    """The sensor's corners are in Hz: passes at 35-75 km/h see them
    at other wavelengths, one pass cannot tell them from the track.

    Truth: the simulated sensor (corner 0.5 Hz, AC-coupling ratio 0.2,
    unit gain), in the variant's own parameters; compared on the sensor's
    response |L| over the band at 50 km/h, the figure a calibration must
    get right.
    """
    from trackcal.model.variants import sensor_forward_parts
    from trackcal.workflows.calibrate import calibrate_runs

    _, runs = passes
    truth = _sensor_parameters().rails["left"].values
    options = dict(
        search=SearchOptions(seed=0, trials=40),
        identifiability=False,
        holdout_fraction=0.0,
        progress=False,
        rails=("left",),
        delay_s=TRUE_DELAY_S,
    )
    single = calibrate_runs(runs, STRETCH, CalibrationOptions(**options), echo=lambda line: None)
    pooled = calibrate_runs(runs, STRETCH, CalibrationOptions(**options, chain_passes="all"), echo=lambda line: None)
    extra = pooled.parameters.provenance["rails"]["left"]["chain_passes"]
    assert extra["runs"] == ["p35", "p50-down", "p65", "p75-down"] and len(extra["position_offsets_m"]) == 4

    k = 2 * np.pi / np.geomspace(3.0, 70.0, 60)
    vehicle = runs[0].metadata.vehicle

    def gain(values):
        re, im = sensor_forward_parts(np.ones_like(k), np.zeros_like(k), k, 50 / 3.6, values, vehicle, None)
        return np.hypot(re, im)

    def error(outcome):
        values = {**outcome.result["left"].values}
        return float(np.sqrt(np.mean((np.log(gain(values)) - np.log(gain({**values, **truth}))) ** 2)))

    print(f"\nrms log-gain error over 3-70 m at 50 km/h: one pass {error(single):.3f}, all passes {error(pooled):.3f}")
    assert error(pooled) < error(single)
