"""Parameter files: round trip, units in the keys, provenance, strict keys, atomic writes, shipped sets."""

import pytest
import yaml

from trackcal.calib.optimise import calibrate
from trackcal.calib.problem import CalibrationProblem
from trackcal.calib.synthetic import simulate_model_pair
from trackcal.io.paramfile import start_values, table2_filters
from trackcal.model.parameters import FILTER_FIELDS, VEHICLE_FIELDS, VehicleParameters
from trackcal.errors import InputError
from trackcal.io.paramfile import (
    FORMAT,
    SENSOR_FIELDS,
    from_calibration,
    load_parameter_set,
    load_parameters,
    paper_parameters,
    save_parameters,
)
from trackcal.io.paramfile import table3_vehicle


def calibrated_set(variant):
    truth = dict(
        table2_filters()["right"].as_dict(),
        k1_N_per_m=1.55e7,
        c2_N_s_per_m=3e4,
        sensor_corner_hz=0.5,
        second_corner_ratio=0.0,
        gain=1.0,
        position_offset_m=0.0,
    )
    truth = {k: v for k, v in truth.items() if variant == "paper" or k not in FILTER_FIELDS}
    problems = {}
    for rail, seed in (("right", 1), ("left", 2)):
        milepost, x1, trolley = simulate_model_pair(
            variant, truth, noise_mm=0.05, seed=seed, samples=400, vehicle=table3_vehicle()
        )
        problems[rail] = CalibrationProblem.from_arrays(
            milepost,
            x1,
            trolley,
            14.0,
            rail=rail,
            stretch_m=(0.0, 100.0),
            window_margin_m=0.0,
            variant=variant,
            initial=start_values(variant, rail),
            free=("gain_2", "k1_N_per_m", "c2_N_s_per_m")
            if variant == "paper"
            else ("sensor_corner_hz", "gain", "k1_N_per_m", "c2_N_s_per_m"),
            vehicle=table3_vehicle(),
        )
    result = calibrate(problems, method="casadi", seed=11, local_starts=1)
    return from_calibration(
        result, problems, run="synthetic-run", data_sha256="ab" * 32, extra={"holdout_rms_mm": {"right": 0.1}}
    )


@pytest.mark.parametrize("variant", ["paper", "sensor"])
def test_round_trip_units_and_provenance(tmp_path, variant):
    parameters = calibrated_set(variant)
    path = tmp_path / "parameters.yaml"
    save_parameters(path, parameters)
    first = load_parameters(path)
    save_parameters(tmp_path / "again.yaml", first)
    second = load_parameters(tmp_path / "again.yaml")
    # exact: the parameter file is written from the numbers it was read to
    # (repr round trip), so a second save writes the same bytes
    assert (tmp_path / "again.yaml").read_text() == path.read_text()  # byte-identical
    for loaded in (first, second):
        assert loaded.variant == variant
        for rail in ("right", "left"):
            assert loaded.rails[rail].values == parameters.rails[rail].values  # exact floats
            assert loaded.rails[rail].vehicle == parameters.rails[rail].vehicle
            assert loaded.rails[rail].position_offset_m == parameters.rails[rail].position_offset_m
    document = yaml.safe_load(path.read_text())
    assert document["format"] == FORMAT
    block = "filter" if variant == "paper" else "sensor"
    for rail in document["rails"].values():
        assert set(rail[block]) == set(FILTER_FIELDS if variant == "paper" else SENSOR_FIELDS)
        assert set(rail["vehicle"]) == set(VEHICLE_FIELDS)  # names with units: m1_kg, k1_N_per_m, ...
    provenance = document["provenance"]
    for key in (
        "data_sha256",
        "run",
        "stretch_m",
        "method",
        "seed",
        "objective_mm2",
        "versions",
        "created_utc",
        "model_variant",
        "smoothing_width_rad_per_m",
    ):
        assert key in provenance, key
    assert provenance["seed"] == 11 and provenance["method"] == "casadi" and provenance["stretch_m"] == [0.0, 100.0]
    assert set(provenance["versions"]) >= {"trackcal", "numpy", "casadi", "optuna"}
    assert provenance["objective_mm2"] == pytest.approx(sum(r["objective_mm2"] for r in provenance["rails"].values()))
    if variant == "paper":
        assert first.filters["right"].gain_2 == parameters.rails["right"].values["gain_2"]


def test_unknown_keys_are_errors_that_suggest(tmp_path):
    path = tmp_path / "p.yaml"
    save_parameters(path, calibrated_set("paper"))
    text = path.read_text()
    (tmp_path / "bad1.yaml").write_text(text.replace("gain_2:", "gain2:", 1))
    with pytest.raises(InputError, match=r"rails.right.filter.gain2.*did you mean 'gain_2'"):
        load_parameters(tmp_path / "bad1.yaml")
    (tmp_path / "bad2.yaml").write_text(text.replace("position_offset_m:", "position_ofset_m:", 1))
    with pytest.raises(InputError, match="did you mean 'position_offset_m'"):
        load_parameters(tmp_path / "bad2.yaml")
    (tmp_path / "bad3.yaml").write_text(text.replace("variant: paper", "variant: papper"))
    with pytest.raises(InputError, match="did you mean 'paper'"):
        load_parameters(tmp_path / "bad3.yaml")
    (tmp_path / "bad4.yaml").write_text(text.replace("k_e_rad_per_m: 0.628", "k_e_rad_per_m: 0.05"))
    with pytest.raises(InputError, match="breakpoints must increase"):
        load_parameters(tmp_path / "bad4.yaml")


def test_write_is_atomic(tmp_path):
    path = tmp_path / "p.yaml"
    parameters = calibrated_set("paper")
    save_parameters(path, parameters)
    before = path.read_bytes()
    parameters.provenance["unrepresentable"] = object()
    with pytest.raises(yaml.YAMLError):
        save_parameters(path, parameters)
    # exact: the file must be left untouched, byte for byte (nothing computed is compared)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.yaml"]  # no temporary file left


def test_shipped_sets_and_paper_parameters():
    table2 = load_parameter_set("real_vibroengineering_table2_filter.yaml")
    # exact: a decimal written in the file is parsed to the nearest double, as is the literal here (Table 2)
    assert table2.kind == "filter" and table2.filters["left"].k_e_rad_per_m == 0.419
    table3 = load_parameter_set("real_vibroengineering_table3_vehicle.yaml")
    # the paper's Table 3, as printed (wheelbase: the Vossloh 4100's, a stated assumption)
    published = dict(
        m1_kg=130.0, m2_kg=8362.5, k1_N_per_m=1.55e7, k2_N_per_m=4.5e5, c2_N_s_per_m=3.0e4, wheelbase_m=1.8
    )
    assert table3.vehicle == VehicleParameters(**published) == table3_vehicle()
    paper = paper_parameters()
    assert paper.filters == {rail: table2_filters()[rail] for rail in ("right", "left")}
    assert paper.vehicle_for("right") == VehicleParameters(**published) and paper.smoothing_width_rad_per_m is None
    # exact: a decimal written in the file is parsed to the nearest double, as is the literal here (the paper's values)
    assert paper.filters["right"].phase_cutoff_rad_per_m == 2.271 and paper.filters["left"].gain_2 == 0.7


OLD_FILE = """format: trackcal-parameters/1
kind: calibrated
variant: sensor
phase_convention: paper
smoothing_width_rad_per_m: 0.02
rails:
  left:
    sensor:
      sensor_corner_hz: 0.5
      second_corner_ratio: 0.2
      gain: 1.0
      longest_wavelength_m: 150.0
      lowest_frequency_hz: 0.05
    position_offset_m: -0.4
provenance: {data_sha256: abc, stretch_m: [37800.0, 37956.5]}
"""


def test_a_file_without_timing_loads_as_before(tmp_path):
    path = tmp_path / "old.yaml"
    path.write_text(OLD_FILE)
    parameters = load_parameters(path)
    assert parameters.timing is None
    # exact: a decimal written in the file is parsed to the nearest double, as is the literal here
    assert parameters.rails["left"].position_offset_m == -0.4
    # and processing takes no delay from it
    from trackcal.workflows.process import ProcessingOptions, system_delay

    # exact: the value given is passed through unchanged, no arithmetic
    assert system_delay(parameters, ProcessingOptions())[0] == 0.0
    # exact: the value given is passed through unchanged, no arithmetic
    assert system_delay(parameters, ProcessingOptions(delay_s=0.12))[0] == 0.12


def test_timing_block_round_trips(tmp_path):
    from trackcal.io.paramfile import SystemTiming

    path = tmp_path / "old.yaml"
    path.write_text(OLD_FILE)
    parameters = load_parameters(path)
    parameters.timing = SystemTiming(
        delay_s=0.1512,
        delay_standard_error_s=0.0113,
        method="random_effects",
        separable=True,
        assumption="the 4 passes' GPS biases are independent",
        diagnostics={"within_condition_number": 91.9, "across_delay_s": 0.1512},
        runs=[{"run": "p35", "travel": "increasing", "bias_m": -0.41, "lags_m": [1.47, 1.59]}],
    )
    save_parameters(tmp_path / "new.yaml", parameters)
    again = load_parameters(tmp_path / "new.yaml")
    assert again.timing == parameters.timing
    from trackcal.workflows.process import ProcessingOptions, system_delay

    delay, note = system_delay(again, ProcessingOptions())
    # exact: a decimal written in the file is parsed to the nearest double, as is the literal here
    assert delay == 0.1512 and "random_effects" in note


@pytest.mark.parametrize(
    "block, message",
    [
        ("timing: {delay_s: 0.1, delay_standard_eror_s: 0.01}", "did you mean 'delay_standard_error_s'"),
        ("timing: {delay_standard_error_s: 0.01}", "required key timing.delay_s is missing"),
        ("timing: {delay_s: 0.1, method: randomeffects}", "did you mean 'random_effects'"),
        ("timing: {delay_s: 40}", "not plausible"),
        ("timming: {delay_s: 0.1}", "did you mean 'timing'"),
    ],
)
def test_bad_timing_blocks_are_one_error(tmp_path, block, message):
    path = tmp_path / "bad.yaml"
    path.write_text(OLD_FILE + block + "\n")
    with pytest.raises(InputError, match=message):
        load_parameters(path)
