"""Experiment files: schema, messages, expansion of grid / zip / cases, case ids."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest
import yaml

from trackcal.errors import ConfigError
from trackcal.sweep.dotted_keys import check_dotted_key, get_dotted, set_dotted
from trackcal.sweep.experiments import load_experiment, parse_experiment, validate_case
from trackcal.sweep.schema import dump_case
from trackcal.sweep.expand import case_id_of, expand_cases

EXPERIMENTS = sorted((Path(__file__).resolve().parents[2] / "experiments").glob("*.yaml"))

BASE = {
    "name": "t",
    "runs": {"l1": "alicante-l1"},
    "calibration": {"start_m": 37750, "length_m": 156.5},
    "validation": {"start_m": 38300, "end_m": 39800},
}


def write(tmp_path: Path, document: dict, name: str = "experiment.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(document, sort_keys=False), encoding="utf-8")
    return path


def problems_of(tmp_path: Path, document: dict) -> list[str]:
    with pytest.raises(ConfigError) as caught:
        experiment = load_experiment(write(tmp_path, document))
        expand_cases(experiment)
    return [line.strip()[2:] for line in str(caught.value).splitlines()[1:]]


# ---------------------------------------------------------------------------
# The shipped examples
# ---------------------------------------------------------------------------


def test_there_are_three_examples():
    assert {p.stem for p in EXPERIMENTS} >= {"stretch-length", "optimisers", "vehicle-priors"}


@pytest.mark.parametrize("path", EXPERIMENTS, ids=lambda p: p.stem)
def test_every_example_validates_and_expands(path):
    raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    experiment = load_experiment(path)
    cases = expand_cases(experiment)
    # the count, computed from the file independently of the expansion code
    sweep = raw.get("sweep", {})
    expected = math.prod(len(values) for values in sweep.get("grid", {}).values())
    if sweep.get("zip"):
        expected *= len(next(iter(sweep["zip"].values())))
    if sweep.get("cases"):
        expected *= len(sweep["cases"])
    expected *= len(raw.get("seeds", [raw.get("seed", 0)]))
    assert len(cases) == expected
    assert len({case.case_id for case in cases}) == len(cases)
    for case in cases:
        # every resolved case stands on its own and hashes to its id
        assert case_id_of(dump_case(validate_case(case.config))) == case.case_id
    # the stretch-length example covers 25-400 m, the priors example moves k1 and c2
    if path.stem == "stretch-length":
        lengths = {case.config["calibration"]["length_m"] for case in cases}
        assert min(lengths) == 25 and max(lengths) == 400
    if path.stem == "optimisers":
        assert {(c.config["method"], c.config["sampler"]) for c in cases} >= {
            ("optuna", "tpe"),
            ("optuna", "cmaes"),
            ("hybrid", "tpe"),
        }
        assert "casadi" in {c.config["method"] for c in cases}


# ---------------------------------------------------------------------------
# Messages
# ---------------------------------------------------------------------------


def test_misspelt_keys_are_reported_together_with_the_dotted_key_and_a_suggestion(tmp_path):
    document = {
        **BASE,
        "calibration": {"start_m": 37750, "lenght_m": 100},
        "samplr": "tpe",
        "priors": {"k1_N_per_M": {"mean": 1.55e7, "relative_sd": 0.2}},
        "sweep": {"grid": {"calibratoin.length_m": [25, 50], "priors.c2_N_s_per_m.meen": [1.0]}},
    }
    lines = problems_of(tmp_path, document)
    assert "calibration.lenght_m: unknown key; did you mean 'calibration.length_m'?" in lines
    assert "samplr: unknown key; did you mean 'sampler'?" in lines
    assert any(
        line.startswith("priors.k1_N_per_M: unknown parameter; did you mean 'priors.k1_N_per_m'") for line in lines
    )
    assert any(
        line.startswith("sweep.grid.calibratoin.length_m: unknown key; did you mean 'calibration.length_m'")
        for line in lines
    )
    assert "sweep.grid.priors.c2_N_s_per_m.meen: unknown key; did you mean 'priors.c2_N_s_per_m.mean'?" in lines
    assert len(lines) == 5


def test_check_dotted_key():
    assert check_dotted_key("calibration.length_m") is None
    assert check_dotted_key("priors.k1_N_per_m.mean") is None
    assert check_dotted_key("runs.l1.simulate.overrides.speed.targets") is None  # free-form below overrides
    assert check_dotted_key("calibration.lenght_m") == (
        "unknown key 'calibration.lenght_m'; did you mean 'calibration.length_m'?"
    )
    assert "is a value" in check_dotted_key("method.name")


def test_type_and_value_errors_name_their_key(tmp_path):
    document = {
        **BASE,
        "trials": "many",
        "method": "ipopt",
        "rails": ["left", "left"],
        "validation": {"start_m": 39000, "end_m": 38000},
        "priors": {"c2_N_s_per_m": {"mean": 3e4}},
        "parameters": {"free": ["gain_1"], "frozen": {"gain_1": 1.0}},
    }
    lines = problems_of(tmp_path, document)
    text = "\n".join(lines)
    assert "trials: Input should be a valid integer" in text and "'many'" in text
    assert "method: Input should be 'hybrid', 'optuna' or 'casadi' (got 'ipopt')" in text
    assert "rails: rails lists a rail twice" in text
    assert "validation: validation window must have start_m < end_m" in text
    assert "priors.c2_N_s_per_m: give sd or relative_sd, or both min and max" in text
    assert "parameters: parameters both free and frozen: gain_1" in text


def test_unknown_line_and_missing_run_folder(tmp_path):
    lines = problems_of(tmp_path, {**BASE, "runs": {"l1": "alicante-l2", "mine": "runs/missing"}})
    assert any(
        line.startswith("runs.l1.line: unknown line 'alicante-l2'; did you mean 'alicante-l1'") for line in lines
    )
    assert any(line.startswith("runs.mine.path: run folder") and "does not exist" in line for line in lines)


def test_duplicate_yaml_key_is_an_error(tmp_path):
    path = tmp_path / "dup.yaml"
    path.write_text(yaml.safe_dump(BASE) + "method: optuna\nmethod: casadi\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"not valid YAML \(line \d+, column 1\): duplicate key 'method'"):
        load_experiment(path)


def test_overlap_of_stretch_and_window_is_refused_unless_allowed(tmp_path):
    overlapping = {**BASE, "validation": {"start_m": 37800, "end_m": 39000}}
    lines = problems_of(tmp_path, overlapping)
    assert len(lines) == 1 and "overlaps the validation window" in lines[0] and "allow_overlap" in lines[0]
    allowed = {**BASE, "validation": {"start_m": 37800, "end_m": 39000, "allow_overlap": True}}
    assert len(expand_cases(load_experiment(write(tmp_path, allowed)))) == 1


def test_a_swept_value_that_breaks_one_case_names_the_case(tmp_path):
    document = {**BASE, "sweep": {"grid": {"calibration.length_m": [100, 600]}}}  # 37750 + 600 > 38300
    lines = problems_of(tmp_path, document)
    assert len(lines) == 1
    assert lines[0].startswith("case 1 (calibration.length_m=600, seed=0): ")
    assert "overlaps the validation window" in lines[0]


def test_sweep_block_shape_errors(tmp_path):
    zip_lengths = {**BASE, "sweep": {"zip": {"method": ["optuna", "casadi"], "sampler": ["tpe"]}}}
    assert any("the lists must have one length" in line for line in problems_of(tmp_path, zip_lengths))
    twice = {**BASE, "sweep": {"grid": {"method": ["optuna"]}, "zip": {"method": ["casadi"]}}}
    assert any("'method' is varied in both sweep.grid and sweep.zip" in line for line in problems_of(tmp_path, twice))
    not_sweepable = {**BASE, "sweep": {"grid": {"name": ["a", "b"]}}}
    assert any("sweep.grid.name" in line for line in problems_of(tmp_path, not_sweepable))
    identical = {**BASE, "sweep": {"zip": {"method": ["optuna", "optuna"]}}}
    assert any("is the same case as case 0" in line for line in problems_of(tmp_path, identical))


# ---------------------------------------------------------------------------
# Expansion
# ---------------------------------------------------------------------------


def test_grid_is_the_product_with_seeds_innermost(tmp_path):
    lengths, samplers, seeds = [25.0, 50.0, 100.0], ["tpe", "cmaes"], [0, 7]
    document = {**BASE, "seeds": seeds, "sweep": {"grid": {"calibration.length_m": lengths, "sampler": samplers}}}
    cases = expand_cases(load_experiment(write(tmp_path, document)))
    got = [(c.config["calibration"]["length_m"], c.config["sampler"], c.config["seed"]) for c in cases]
    assert got == list(itertools.product(lengths, samplers, seeds))
    assert [c.index for c in cases] == list(range(12))
    for case in cases:  # everything not swept is the base value
        # exact: a decimal written in the file is parsed to the nearest double, as is the literal here
        assert case.config["calibration"]["start_m"] == 37750.0
        assert case.config["validation"] == {
            "runs": ["l1"],
            "start_m": 38300.0,
            "end_m": 39800.0,
            "allow_overlap": False,
        }
        assert case.axes == {
            "calibration.length_m": case.config["calibration"]["length_m"],
            "sampler": case.config["sampler"],
        }


def test_zip_pairs_values_and_multiplies_with_the_grid(tmp_path):
    document = {
        **BASE,
        "sweep": {
            "grid": {"calibration.length_m": [50, 100]},
            "zip": {"method": ["optuna", "hybrid", "casadi"], "trials": [300, 100, 1]},
        },
    }
    cases = expand_cases(load_experiment(write(tmp_path, document)))
    got = [(c.config["calibration"]["length_m"], c.config["method"], c.config["trials"]) for c in cases]
    pairs = [("optuna", 300), ("hybrid", 100), ("casadi", 1)]
    assert got == [(length, *pair) for length in (50.0, 100.0) for pair in pairs]
    assert cases[0].axes["zip"] == "method=optuna, trials=300"


def test_cases_block_and_blocks_created_on_the_way(tmp_path):
    document = {
        **BASE,
        "sweep": {
            "cases": [
                {"method": "casadi"},
                {"method": "hybrid", "priors.k1_N_per_m.mean": 3.1e7, "priors.k1_N_per_m.relative_sd": 0.1},
            ]
        },
    }
    first, second = expand_cases(load_experiment(write(tmp_path, document)))
    assert first.config["method"] == "casadi" and first.config["priors"] == {}
    # exact: a decimal written in the file is parsed to the nearest double, as is the literal here
    assert second.config["priors"]["k1_N_per_m"]["mean"] == 3.1e7
    # exact: a decimal written in the file is parsed to the nearest double, as is the literal here
    assert second.config["priors"]["k1_N_per_m"]["relative_sd"] == 0.1
    assert second.axes == {"case": "method=hybrid, priors.k1_N_per_m.mean=3.1e+07, priors.k1_N_per_m.relative_sd=0.1"}


def test_sweeping_the_calibration_run_moves_a_defaulted_validation_run(tmp_path):
    document = {
        **BASE,
        "runs": {"a": "alicante-l1", "b": {"simulate": {"base": "alicante-l1", "seed": 2}}},
        "sweep": {"grid": {"calibration.run": ["a", "b"]}},
    }
    cases = expand_cases(load_experiment(write(tmp_path, document)))
    assert [(c.config["calibration"]["run"], c.config["validation"]["runs"]) for c in cases] == [
        ("a", ["a"]),
        ("b", ["b"]),
    ]


def test_list_of_runs_and_relative_paths(tmp_path):
    (tmp_path / "runs" / "day1").mkdir(parents=True)
    document = {**BASE, "runs": ["alicante-l1", "runs/day1"]}
    experiment = load_experiment(write(tmp_path, document))
    runs = expand_cases(experiment)[0].config["runs"]
    assert runs == {
        "alicante-l1": {"line": "alicante-l1"},
        "day1": {"path": str((tmp_path / "runs" / "day1").resolve())},
    }


# ---------------------------------------------------------------------------
# Case ids and dotted keys
# ---------------------------------------------------------------------------


def test_case_ids_hash_the_resolved_config_only(tmp_path):
    one = expand_cases(load_experiment(write(tmp_path, {**BASE, "trials": 50}, "a.yaml")))[0]
    # other key order, other name and description, numbers written differently: the same case
    reordered = {"validation": {"end_m": 39800.0, "start_m": 38300}, "trials": 50, "name": "other", "description": "x"}
    reordered |= {"calibration": {"length_m": 156.5, "start_m": 37750.0}, "runs": {"l1": "alicante-l1"}}
    two = expand_cases(load_experiment(write(tmp_path, reordered, "b.yaml")))[0]
    assert one.case_id == two.case_id and len(one.case_id) == 12
    three = expand_cases(load_experiment(write(tmp_path, {**BASE, "trials": 51}, "c.yaml")))[0]
    assert three.case_id != one.case_id


def test_dotted_get_and_set_do_not_touch_the_input():
    data = {"calibration": {"start_m": 1.0}, "priors": {}}
    changed = set_dotted(data, "priors.k1_N_per_m.mean", 2.0)
    assert data == {"calibration": {"start_m": 1.0}, "priors": {}}
    # exact: a decimal written in the file is parsed to the nearest double, as is the literal here
    assert get_dotted(changed, "priors.k1_N_per_m.mean") == 2.0
    with pytest.raises(KeyError, match="did you mean 'calibration.start_m'"):
        set_dotted(data, "calibration.strat_m", 1.0)


def test_parse_experiment_without_a_file():
    experiment = parse_experiment(dict(BASE))
    assert experiment.source is None and experiment.seed_list() == [0]
    with pytest.raises(ConfigError, match="give seed or seeds, not both"):
        parse_experiment({**BASE, "seed": 1, "seeds": [1, 2]})
