"""The simulator config: validation, suggestions for misspelt keys, defaults, seeds."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

from trackcal.errors import ConfigError
from trackcal.io.shipped import LINES_DIR
from trackcal.simulate.config import config_to_yaml, load_config, parse_config
from trackcal.simulate.runner import build_alignment
from trackcal.simulate.track import build_track
from trackcal.simulate.trolley import simulate_trolley

DEFAULT = LINES_DIR / "alicante-l1" / "config.yaml"

MINIMAL = {
    "line": {
        "start_milepost_m": 0.0,
        "anchor": {"milepost_m": 0.0, "x": 700000.0, "y": 4270000.0, "azimuth_deg": 45.0},
        "elements": [{"type": "straight", "length_m": 300.0}],
    },
    "speed": {"start_milepost_m": 20.0, "end_milepost_m": 250.0, "targets": [{"from_m": 0.0, "speed_kmh": 40.0}]},
}


def document(**edits):
    d = copy.deepcopy(MINIMAL)
    for path, value in edits.items():
        node = d
        keys = path.split(".")
        for key in keys[:-1]:
            node = node[int(key)] if key.isdigit() else node[key]
        node[keys[-1]] = value
    return d


def test_minimal_config_gets_documented_defaults():
    config = parse_config(MINIMAL)
    assert config.irregularity.spectrum == "german_low"
    assert config.accelerometers.sample_rate_hz == 100
    assert list(config.accelerometers.channels) == ["az_a1_left", "az_a1_right", "az_a2_left", "az_a2_right"]
    # exact: a decimal written in the file is parsed to the nearest double, as is the literal here
    assert config.accelerometers.noise_rms_g == 0.0005
    # exact: a decimal written in the file is parsed to the nearest double, as is the literal here
    assert config.vehicle.model == "quarter_bogie" and config.vehicle.k1_N_per_m == 1.55e7
    # the resolved config reads back to the same config
    assert parse_config(yaml.safe_load(config_to_yaml(config))) == config


def test_unknown_key_suggests_the_right_one():
    bad = document()
    bad["irregularity"] = {"spectrm": "german_high"}
    with pytest.raises(ConfigError, match=r"irregularity\.spectrm: unknown key; did you mean 'spectrum'\?"):
        parse_config(bad)


def test_unknown_keys_inside_lists_and_unions():
    bad = document()
    bad["defects"] = [
        {"kind": "cosine_dip", "milepost_m": 100.0, "length_m": 5.0, "depth_mm": 3.0, "rail": "left"},
        {"kind": "step", "milepost_m": 150.0, "depth_mm": 3.0, "rail": "left", "runout": 5.0},
    ]
    bad["vehicle"] = {"model": "bogie", "wheelbase": 2.0}
    bad["line"]["elements"].append({"type": "arc", "length_m": 10.0, "radius_m": 300.0, "turn": "left", "radius": 3})
    with pytest.raises(ConfigError) as caught:
        parse_config(bad)
    text = str(caught.value)
    assert "3 problems" in text
    assert "defects[1].runout: unknown key; did you mean 'runout_m'?" in text
    assert "vehicle.wheelbase: unknown key; did you mean 'wheelbase_m'?" in text
    assert "line.elements[1].radius: unknown key; did you mean 'radius_m'?" in text


def test_values_are_checked_with_their_paths():
    with pytest.raises(ConfigError, match=r"speed\.acceleration_m_per_s2: Input should be greater than 0"):
        parse_config(document(**{"speed.acceleration_m_per_s2": -1.0}))
    with pytest.raises(ConfigError, match="integer multiple"):
        parse_config(document(simulation={"rate_hz": 1234.0}))
    with pytest.raises(ConfigError, match="irregularity.spectrum"):
        parse_config(document(irregularity={"spectrum": "german_medium"}))
    with pytest.raises(ConfigError, match="turn"):
        parse_config(document(**{"line.elements": [{"type": "clothoid", "length_m": 20.0, "to_radius_m": 300.0}]}))


def test_load_config_file_and_seed_override(tmp_path):
    config = load_config(DEFAULT)
    assert config.vehicle.model == "bogie"
    assert load_config(DEFAULT, seed=7).seed == 7
    broken = tmp_path / "broken.yaml"
    broken.write_text("line: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML at line"):
        load_config(broken)
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.yaml")


def test_overrides_by_dotted_keys():
    config = load_config(
        DEFAULT,
        seed=3,
        overrides={
            "speed.acceleration_m_per_s2": 1.2,
            "defects.1.depth_mm": 20.0,
            "vehicle": {"model": "quarter_bogie"},
        },
    )
    # exact: a decimal written in the file is parsed to the nearest double, as is the literal here
    assert config.seed == 3 and config.speed.acceleration_m_per_s2 == 1.2
    # exact: a decimal written in the file is parsed to the nearest double, as is the literal here
    assert config.defects[1].depth_mm == 20.0 and config.vehicle.model == "quarter_bogie"
    # exact: a decimal written in the file is parsed to the nearest double, as is the literal here
    assert load_config(DEFAULT).defects[1].depth_mm == 36.0  # the file is untouched
    with pytest.raises(
        ConfigError, match=r"speed\.acceleraton_m_per_s2: unknown key; did you mean 'acceleration_m_per_s2'"
    ):
        load_config(DEFAULT, overrides={"speed.acceleraton_m_per_s2": 1.2})
    with pytest.raises(ConfigError, match="is a list"):
        load_config(DEFAULT, overrides={"defects.first.depth_mm": 1.0})


def test_trolley_survey_spacing_noise_and_stretch():
    config = parse_config(document(trolley={"from_m": 50.0, "to_m": 200.0, "noise_mm": 0.3}))
    track = build_track(
        config.irregularity,
        [],
        config.track,
        0.0,
        300.0,
        np.random.default_rng(0),
        np.random.default_rng(1),
        np.random.default_rng(2),
    )
    survey, truth = simulate_trolley(
        config.trolley, track, build_alignment(config), 20.0, 250.0, np.random.default_rng(3)
    )
    steps = np.diff(survey.milepost_m)
    assert steps.min() >= 0.45 - 1e-9 and steps.max() <= 0.55 + 1e-9 and np.std(steps) > 0.01
    # exact: the survey grid starts at the configured milepost, a decimal that is exact in binary
    assert survey.milepost_m[0] == 50.0 and survey.milepost_m[-1] <= 200.0 and survey.milepost_m[-1] > 199.4
    noise = np.concatenate([survey.z_left_mm - truth.z_left_mm, survey.z_right_mm - truth.z_right_mm])
    assert np.std(noise) == pytest.approx(0.3, rel=0.08)
    # the trolley reads geometry, not roughness: its truth is the geometry at its points
    np.testing.assert_allclose(
        truth.z_left_mm, np.interp(survey.milepost_m, track.milepost_m, track.geometry_left_m) * 1e3
    )
    # centreline along the straight: distances between rows are the milepost steps (within the 2 mm noise)
    chord = np.hypot(np.diff(survey.x_m), np.diff(survey.y_m))
    assert np.max(np.abs(chord - steps)) < 0.015
