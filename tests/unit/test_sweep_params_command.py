"""``trackcal params show|diff|convert`` on the shipped parameter sets and a modified copy."""

from __future__ import annotations

import json

import pytest
import yaml

from trackcal.cli import main
from trackcal.io.shipped import PARAMETERS_DIR

FILTER = PARAMETERS_DIR / "real_vibroengineering_table2_filter.yaml"
VEHICLE = PARAMETERS_DIR / "real_vibroengineering_table3_vehicle.yaml"


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_show_tabulates_every_parameter_of_both_rails_with_provenance(capsys):
    code, out, _ = run(capsys, "params", "show", str(FILTER))
    assert code == 0
    rails = yaml.safe_load(FILTER.read_text(encoding="utf-8"))["rails"]
    header = next(line for line in out.splitlines() if line.startswith("parameter"))
    assert header.split() == ["parameter", "left", "right"]
    for name in rails["left"]:
        (line,) = [line for line in out.splitlines() if line.split()[:1] == [name]]
        assert [float(v) for v in line.split()[1:]] == [rails["left"][name], rails["right"][name]]
    assert "provenance" in out and "Table 2" in out and "phase_convention" in out


def test_show_reads_the_vehicle_set_despite_yaml_1_1_exponents(capsys):
    code, out, _ = run(capsys, "params", "show", str(VEHICLE))
    assert code == 0
    (line,) = [line for line in out.splitlines() if line.startswith("k1_N_per_m")]
    # exact: a decimal written in the file is parsed to the nearest double, as is the literal here
    assert float(line.split()[1]) == 1.55e7  # written 1.55e7, which PyYAML alone reads as text


def test_diff_gives_difference_and_relative_difference(tmp_path, capsys):
    document = yaml.safe_load(FILTER.read_text(encoding="utf-8"))
    document["rails"]["left"]["gain_2"] = 0.77  # was 0.7: +0.07, +10 %
    document["rails"]["right"]["phase_offset_rad"] = 1.2  # was 1.347
    changed = tmp_path / "changed.yaml"
    changed.write_text(yaml.safe_dump(document), encoding="utf-8")
    code, out, _ = run(capsys, "params", "diff", str(FILTER), str(changed))
    assert code == 0
    rows = {
        tuple(line.split()[:2]): line.split()[2:] for line in out.splitlines() if line.startswith(("left", "right"))
    }
    a, b, difference, relative, percent = rows[("left", "gain_2")]
    assert (float(a), float(b), percent) == (0.7, 0.77, "%")
    assert float(difference) == pytest.approx(0.07) and float(relative) == pytest.approx(10.0)
    a, b, difference, relative, _ = rows[("right", "phase_offset_rad")]
    assert float(difference) == pytest.approx(1.2 - 1.347) and float(relative) == pytest.approx(-10.9, abs=0.05)
    assert rows[("left", "gain_1")] == ["1", "1", "0", "+0", "%"]
    assert out.strip().endswith("2 of 22 differ")


def test_diff_marks_parameters_one_file_lacks(tmp_path, capsys):
    subset = tmp_path / "subset.yaml"  # e.g. the stand-in file of a sweep: a few gains per rail
    subset.write_text(yaml.safe_dump({"kind": "case-result", "rails": {"left": {"gain_2": 0.8}}}), encoding="utf-8")
    code, out, _ = run(capsys, "params", "diff", str(FILTER), str(subset))
    assert code == 0
    rows = {
        tuple(line.split()[:2]): line.split()[2:] for line in out.splitlines() if line.startswith(("left", "right"))
    }
    assert rows[("right", "phase_offset_rad")][:2] == ["1.347", "(absent)"]
    assert float(rows[("left", "gain_2")][2]) == pytest.approx(0.1)
    assert out.strip().endswith("22 of 22 differ")


def test_convert_to_json_keeps_the_whole_file(tmp_path, capsys):
    target = tmp_path / "vehicle.json"
    code, out, _ = run(capsys, "params", "convert", str(VEHICLE), "--to", "json", "--out", str(target))
    assert code == 0 and str(target) in out
    converted = json.loads(target.read_text(encoding="utf-8"))
    original = yaml.safe_load(VEHICLE.read_text(encoding="utf-8"))
    for name in ("k1_N_per_m", "k2_N_per_m"):  # written 1.55e7, 4.5e5: YAML 1.1 text, meant as numbers
        assert isinstance(original["vehicle"][name], str)
        original["vehicle"][name] = float(original["vehicle"][name])
    assert converted == original
    # and the JSON reads back as a parameter file
    code, out, _ = run(capsys, "params", "show", str(target))
    assert code == 0 and "k1_N_per_m" in out


def test_a_missing_file_is_one_clear_error(tmp_path, capsys):
    code, _, err = run(capsys, "params", "show", str(tmp_path / "none.yaml"))
    assert code == 2 and "none.yaml: parameter file not found" in err


def test_show_reads_a_calibrated_parameter_file_of_trackcal_paramfile(tmp_path, capsys):
    from trackcal.io.paramfile import paper_parameters, save_parameters

    parameters = paper_parameters()
    parameters.kind = "calibrated"
    parameters.rails["left"].position_offset_m = 1.25
    parameters.provenance = {"method": "hybrid", "seed": 3, "stretch_m": [37750.0, 37906.5]}
    path = save_parameters(tmp_path / "calibrated.yaml", parameters)
    code, out, _ = run(capsys, "params", "show", str(path))
    assert code == 0
    lines = {line.split()[0]: line.split()[1:] for line in out.splitlines() if line and not line.startswith(" ")}
    assert lines["gain_2"] == ["0.7", "1.3"] and lines["k1_N_per_m"] == ["1.55e+07", "1.55e+07"]
    assert lines["position_offset_m"] == ["1.25", "0"]
    assert "  method" in out and "[37750.0, 37906.5]" in out
