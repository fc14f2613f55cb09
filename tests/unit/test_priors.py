"""The calibration priors file (trackcal.io.priors):
the shipped datasheet, and a bad file is one error naming the key."""

import pytest

from trackcal.errors import InputError
from trackcal.io.priors import DEFAULT_PRIORS_FILE, load_priors


def test_the_shipped_datasheet_reads_as_written():
    priors = load_priors()
    assert priors.path == str(DEFAULT_PRIORS_FILE)
    # exact: decimals of the file parsed to the nearest double, as are the literals here
    assert priors.priors["sensor_corner_hz"] == (0.5, 0.5, True)
    assert priors.priors["gain"] == (1.0, 0.1, False)
    assert priors.vehicle == {"k1_N_per_m": 0.5, "c2_N_s_per_m": 0.5}


@pytest.mark.parametrize(
    "body, column, fragment",
    [
        ("source: x\npriors: {gain: {mean: 1, sd: 0.1, sdd: 2}}\n", "priors.gain.sdd", "did you mean 'sd'?"),
        ("source: x\npriors: {gain: {sd: 0.1}}\n", "priors.gain.mean", "required key priors.gain.mean is missing"),
        ("source: x\npriors: {gain: {mean: 1, sd: -1}}\n", "priors.gain.sd", "priors.gain.sd must be > 0, got -1"),
        (
            "source: x\nvehicle: {k1_N_per_m: {log_sd: 0.5}, k2: {log_sd: 1}}\n",
            "vehicle.k2",
            "unknown key 'k2' in vehicle",
        ),
        ("source: x\npriors: [1, 2]\n", "priors", "'priors' must be a mapping of keys to values, got a list"),
        ("sorce: x\n", "sorce", "did you mean 'source'?"),
    ],
)
def test_a_bad_priors_file_is_one_error_naming_the_key(tmp_path, body, column, fragment):
    path = tmp_path / "priors.yaml"
    path.write_text(body, encoding="utf-8")
    with pytest.raises(InputError) as caught:
        load_priors(path)
    assert caught.value.path == path and caught.value.column == column
    assert fragment in caught.value.message
