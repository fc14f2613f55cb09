"""Parameter files: round trip, units in the keys, provenance, strict keys, atomic writes, shipped sets."""

import pytest
import yaml

from trackcal.calib.optimise import calibrate
from trackcal.calib.problem import CalibrationProblem
from trackcal.calib.synthetic import simulate_model_pair
from trackcal.calib.variants import TABLE2_FILTER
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


def calibrated_set(variant):
    truth = dict(TABLE2_FILTER["right"].as_dict(), k1_N_per_m=1.55e7, c2_N_s_per_m=3e4, sensor_corner_hz=0.5,
                 second_corner_ratio=0.0, gain=1.0, position_offset_m=0.0)
    truth = {k: v for k, v in truth.items() if variant == "paper" or k not in FILTER_FIELDS}
    problems = {}
    for rail, seed in (("right", 1), ("left", 2)):
        milepost, x1, trolley = simulate_model_pair(variant, truth, noise_mm=0.05, seed=seed, samples=400)
        problems[rail] = CalibrationProblem.from_arrays(
            milepost, x1, trolley, 14.0, rail=rail, stretch_m=(0.0, 100.0), window_margin_m=0.0, variant=variant,
            free=("gain_2", "k1_N_per_m", "c2_N_s_per_m") if variant == "paper" else ("sensor_corner_hz", "gain", "k1_N_per_m", "c2_N_s_per_m"),
        )
    result = calibrate(problems, method="casadi", seed=11, local_starts=1)
    return from_calibration(result, problems, run="synthetic-run", data_sha256="ab" * 32, extra={"holdout_rms_mm": {"right": 0.1}})


@pytest.mark.parametrize("variant", ["paper", "sensor"])
def test_round_trip_units_and_provenance(tmp_path, variant):
    parameters = calibrated_set(variant)
    path = tmp_path / "parameters.yaml"
    save_parameters(path, parameters)
    first = load_parameters(path)
    save_parameters(tmp_path / "again.yaml", first)
    second = load_parameters(tmp_path / "again.yaml")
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
    for key in ("data_sha256", "run", "stretch_m", "method", "seed", "objective_mm2", "versions", "created_utc",
                "model_variant", "smoothing_width_rad_per_m"):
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
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.yaml"]  # no temporary file left


def test_shipped_sets_and_paper_parameters():
    table2 = load_parameter_set("real_vibroengineering_table2_filter.yaml")
    assert table2.kind == "filter" and table2.filters["left"].k_e_rad_per_m == 0.419
    table3 = load_parameter_set("real_vibroengineering_table3_vehicle.yaml")
    assert table3.vehicle == VehicleParameters()  # Table 3 = the dataclass defaults
    paper = paper_parameters()
    assert paper.filters == {rail: TABLE2_FILTER[rail] for rail in ("right", "left")}
    assert paper.vehicle_for("right") == VehicleParameters() and paper.smoothing_width_rad_per_m is None
    assert paper.filters["right"].phase_cutoff_rad_per_m == 2.271 and paper.filters["left"].gain_2 == 0.7
