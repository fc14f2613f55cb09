"""Bad input to every command: one line naming the file (or option),
the key or column, what is valid; exit 2; nothing written.

``process`` has its own (tests/unit/test_runio_bad_runs.py, test_process_cli.py);
here calibrate, validate, demo, simulate, sweep and params.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml

from trackcal.cli import main

ROOT = Path(__file__).resolve().parents[2]
HANDMADE = ROOT / "tests" / "data" / "runs" / "handmade"  # trolley survey 39978-40078 m
SMALL_CONFIG = ROOT / "tests" / "data" / "configs" / "small-line.yaml"
TABLE2 = ROOT / "data" / "parameters" / "real_vibroengineering_table2_filter.yaml"


def fails(capsys, argv, *words, written=()):
    """Exit 2; one error line naming what is wrong (configs list each of their problems on a line below it)."""
    code = main([str(a) for a in argv])
    error = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and error, error
    assert "Traceback" not in "\n".join(error)
    if len(error) > 1:  # the simulator config and experiment loaders list every problem, indented
        assert all(line.startswith("  ") for line in error[1:]) and "problem" in error[0], error
    text = "\n".join(error)
    for word in words:
        assert word in text, (word, text)
    for path in written:
        assert not Path(path).exists(), f"{path} was written"
    return error[0]


CALIBRATE = ["--method", "scipy", "--no-identifiability", "--no-progress"]


@pytest.mark.parametrize(
    "stretch, words",
    [
        (
            "39000:39156.5",
            [
                "trolley.csv",
                "'milepost_m'",
                "lies outside the trolley survey",
                "39978.0-40078.0 m",
                "ends 821.5 m before the start",
            ],
        ),
        ("40100:40256.5", ["lies outside the trolley survey", "starts 22.0 m beyond the end"]),
        ("40000:40100", ["partly outside", "22.0 m beyond its end", "the part inside it is 40000.0:40078.0"]),
        ("39900:40000", ["partly outside", "78.0 m before its start"]),
        ("39990:39995", ["5.0 m long", "cannot resolve the band 3-70 m", "at least 70 m, 65.0 m more", "--band 3:5"]),
    ],
)
def test_calibrate_stretch_against_the_survey_and_the_band(tmp_path, capsys, stretch, words):
    out = tmp_path / "p.yaml"
    fails(capsys, ["calibrate", HANDMADE, "--stretch", stretch, "--out", out, *CALIBRATE], *words, written=[out])


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--band", "70:3"], ["--band '70:3'", "need A < B"]),
        (["--band", "0:70"], ["0 < SHORT < LONG"]),
        (["--validate", "39000:39080"], ["--validate 39000:39080", "outside the trolley survey"]),
        (["--stretch", "39990:40070", "--validate", "40000:40060"], ["overlaps the stretch"]),
    ],
)
def test_calibrate_other_ranges(tmp_path, capsys, extra, words):
    out = tmp_path / "p.yaml"
    argv = ["calibrate", HANDMADE, "--out", out, *CALIBRATE, *extra]
    if "--stretch" not in extra:
        argv += ["--stretch", "39990:40070"]
    fails(capsys, argv, *words, written=[out])


def test_calibrate_without_a_trolley_names_the_missing_file(tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(HANDMADE, run)
    (run / "trolley.csv").unlink()
    out = tmp_path / "p.yaml"
    fails(
        capsys,
        ["calibrate", run, "--stretch", "39990:40070", "--out", out, *CALIBRATE],
        "trolley.csv",
        "missing",
        written=[out],
    )


@pytest.mark.parametrize(
    "window, words",
    [
        ("39000:39100", ["--window 39000:39100", "outside the trolley survey", "39978.0-40078.0 m"]),
        ("40050:40150", ["partly outside", "72.0 m beyond its end"]),
        ("40070:39990", ["need A < B"]),
        ("abc", ["expected A:B with two numbers"]),
    ],
)
def test_validate_window_against_the_survey(tmp_path, capsys, window, words):
    out = tmp_path / "out"
    fails(capsys, ["validate", HANDMADE, "--window", window, "--out", out], *words, written=[out])


def test_validate_with_a_bad_parameter_file_names_it(tmp_path, capsys):
    params = tmp_path / "p.yaml"
    params.write_text(TABLE2.read_text().replace("k_a_rad_per_m", "k_a_rad_per_mm", 1))
    out = tmp_path / "out"
    fails(
        capsys,
        ["validate", HANDMADE, "--window", "39990:40070", "--params", params, "--out", out],
        str(params),
        written=[out],
    )


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--window", "37900:38500"], ["overlaps the calibration stretch"]),
        (["--window", "41000:42000"], ["--window 41000:42000", "outside the trolley survey", "37642.0-40038.0 m"]),
        (["--stretch", "37800:37810"], ["10.0 m long", "cannot resolve"]),
        (["--run", HANDMADE], ["--stretch 37800:37956.5", "outside the trolley survey"]),
    ],
)
def test_demo_bad_settings_write_nothing(tmp_path, capsys, extra, words):
    out = tmp_path / "demo"
    fails(capsys, ["demo", "--out", out, "--no-progress", *extra], *words, written=[out])


def test_demo_out_that_is_a_file(tmp_path, capsys):
    out = tmp_path / "demo"
    out.write_text("mine\n")
    fails(capsys, ["demo", "--out", out, "--no-progress"], str(out))
    assert out.read_text() == "mine\n"


@pytest.mark.parametrize(
    "change, words",
    [
        (
            {"speed": {"end_milepost_m": 5000.0}},
            ["speed.start_milepost_m..end_milepost_m", "must lie inside the alignment"],
        ),
        ({"simulation": {"rate_hz": float("inf")}}, ["simulation.rate_hz"]),
        ({"seed": "eleven"}, ["seed"]),
        ({"speed": {"targets": [{"from_m": 930.0, "speed_kmh": 1e-9}]}}, ["would need about", "GB"]),
    ],
)
def test_simulate_bad_config_names_the_file_and_writes_nothing(tmp_path, capsys, change, words):
    document = yaml.safe_load(SMALL_CONFIG.read_text())
    for key, value in change.items():
        if isinstance(value, dict) and isinstance(document.get(key), dict):
            document[key].update(value)
        else:
            document[key] = value
    config = tmp_path / "config.yaml"
    config.write_text(yaml.safe_dump(document))
    out = tmp_path / "sim"
    fails(capsys, ["simulate", config, "--out", out], str(config), *words, written=[out])


def test_simulate_latin1_config(tmp_path, capsys):
    config = tmp_path / "config.yaml"
    config.write_bytes(("# línea\n" + SMALL_CONFIG.read_text()).encode("latin-1"))
    fails(
        capsys,
        ["simulate", config, "--out", tmp_path / "sim"],
        str(config),
        "not UTF-8",
        "line 1",
        written=[tmp_path / "sim"],
    )


@pytest.mark.parametrize(
    "text, words",
    [
        (
            "name: x\nruns: {l1: alicante-l1}\ncalibration: {start_m: 37750, length_m: 100}\ntrails: 5\n",
            ["trails", "trials"],
        ),
        ("name: [unclosed\n", ["not valid YAML", "line"]),
        ("\ufeff" + "name: x\n", ["runs: required key is missing"]),
    ],
)
def test_sweep_bad_experiment_writes_nothing(tmp_path, capsys, text, words):
    experiment = tmp_path / "bad.yaml"
    experiment.write_text(text, encoding="utf-8")
    out = tmp_path / "sweep"
    fails(capsys, ["sweep", experiment, "--out", out], str(experiment), *words, written=[out])


@pytest.mark.parametrize("command", [["show"], ["diff", TABLE2], ["convert", "--out", "{out}"]])
@pytest.mark.parametrize(
    "text, words",
    [
        (
            "kind: filter\nrails:\n  left: {k_a_rad_per_m: 99999999999999999999999999999999999999" + "9" * 400 + "}\n",
            ["rails.left"],
        ),
        (None, ["UTF-16"]),
        ("kind: filter\nrails: [1, 2]\n", ["rails"]),
    ],
)
def test_params_bad_file(tmp_path, capsys, command, text, words):
    path = tmp_path / "p.yaml"
    if text is None:
        path.write_bytes(TABLE2.read_text().encode("utf-16"))
    else:
        path.write_text(text)
    out = tmp_path / "converted.json"
    argv = ["params", command[0], path, *[str(out) if c == "{out}" else c for c in command[1:]]]
    fails(capsys, argv, str(path), *words, written=[out])
