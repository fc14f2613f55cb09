"""Two runs of a command with the same inputs and seed write the same bytes.

Exact: what is promised, and tested here, is the same bytes on one machine
with one set of installed libraries (the same code on the same inputs gives
the same bits). On another CPU, whose BLAS kernel sums in another order, the
numbers agree to rounding and a printed last digit may differ; the tests of
the numbers themselves use tolerances (see tests/unit/test_suite_exactness.py).

Parameter files aside from their date (created_utc), timings, versions and
command line; validate's reports carry the minute they were generated, fixed
by SOURCE_DATE_EPOCH (checked in test_writer_faults.py: two validate commands
race on one output and the winner's bytes are those the same command wrote
alone). demo is not run twice here (about 25 s a run): it is built from
process, calibrate and validate, each checked, and its report carries no
wall time.
"""

from __future__ import annotations

import re
from pathlib import Path

import yaml

from trackcal.cli import main

from tests.helpers.outputs import strip_when

ROOT = Path(__file__).resolve().parents[2]
HANDMADE = ROOT / "tests" / "data" / "runs" / "handmade"
SMALL_CONFIG = ROOT / "tests" / "data" / "configs" / "small-line.yaml"


def files(folder: Path) -> dict[str, bytes]:
    if folder.is_file():
        return {"": folder.read_bytes()}
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def twice(tmp_path: Path, argv: list[str], name: str) -> tuple[dict[str, bytes], dict[str, bytes]]:
    outs = []
    for run in ("a", "b"):
        out = tmp_path / run / name
        out.parent.mkdir(parents=True)
        assert main([str(item) if item != "{out}" else str(out) for item in argv]) == 0
        outs.append(files(out))
    return outs[0], outs[1]


def test_process_twice_same_bytes(tmp_path):
    first, second = twice(tmp_path, ["process", HANDMADE, "--out", "{out}"], "out")
    assert sorted(first) == ["defects.csv", "processing-log.json", "processing-log.txt", "profile.csv"]
    assert first == second


def test_simulate_twice_same_bytes(tmp_path):
    first, second = twice(tmp_path, ["simulate", SMALL_CONFIG, "--out", "{out}", "--seed", "4"], "sim")
    assert "run/accel.csv" in first and "truth/profile.csv" in first
    assert first == second


def test_calibrate_twice_same_parameters(tmp_path):
    argv = [
        "calibrate",
        HANDMADE,
        "--stretch",
        "39990:40070",
        "--method",
        "hybrid",
        "--trials",
        "12",
        "--starts",
        "1",
        "--seed",
        "7",
        "--no-identifiability",
        "--holdout",
        "0",
        "--no-progress",
        "--out",
        "{out}",
    ]
    first, second = twice(tmp_path, argv, "parameters.yaml")
    a, b = (yaml.safe_load(state[""]) for state in (first, second))
    assert a["provenance"]["created_utc"] and a["provenance"]["seed"] == 7
    assert strip_when(a) == strip_when(b)
    # the bytes too: every line but those of the stripped keys (and the folded command line) is the same
    differing = [(x, y) for x, y in zip(first[""].split(b"\n"), second[""].split(b"\n")) if x != y]
    assert all(re.search(rb"wall_time_s|created_utc|--out|parameters.yaml", x) for x, _ in differing), differing


def test_sweep_twice_same_results(tmp_path):
    import pandas as pd

    experiment = tmp_path / "tiny.yaml"
    experiment.write_text(
        yaml.safe_dump(
            {
                "name": "tiny",
                "runs": {"l1": "alicante-l1"},
                "calibration": {"start_m": 37750, "length_m": 100},
                "validation": {"start_m": 38300, "end_m": 39800},
                "trials": 8,
                "seed": 3,
                "sweep": {"grid": {"calibration.length_m": [50, 100]}},
            }
        )
    )
    tables = []
    for run in ("a", "b"):
        out = tmp_path / run
        assert (
            main(
                [
                    "sweep",
                    str(experiment),
                    "--out",
                    str(out),
                    "--runner",
                    "trackcal.sweep:synthetic_case_runner",
                    "--no-plots",
                    "--quiet",
                ]
            )
            == 0
        )
        tables.append(pd.read_csv(out / "results.csv").drop(columns=[c for c in ("wall_time_s",) if c]))
    pd.testing.assert_frame_equal(*tables)
    assert len(tables[0]) == 2


# validate: tests/integration/test_writer_faults.py::test_two_writers_at_once_leave_one_whole_result[validate]
