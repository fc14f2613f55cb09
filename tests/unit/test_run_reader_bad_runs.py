"""Every broken run folder of tests/data/bad_runs/ raises the one error EXPECTED.yaml says."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from trackcal.errors import InputError
from trackcal.io.run_reader import read_run

BAD_RUNS = Path(__file__).resolve().parents[1] / "data" / "bad_runs"
EXPECTED = yaml.safe_load((BAD_RUNS / "EXPECTED.yaml").read_text(encoding="utf-8"))


def test_the_corpus_is_complete():
    folders = {p.name for p in BAD_RUNS.iterdir() if p.is_dir()}
    assert folders - {"valid_base"} == set(EXPECTED), "every folder needs an EXPECTED entry and vice versa"
    assert len(EXPECTED) >= 14


def test_the_base_of_the_broken_runs_is_valid():
    run = read_run(BAD_RUNS / "valid_base", require_trolley=True)
    assert run.accel.time_s.size == 100
    assert run.trolley is not None


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_broken_run_raises_one_clear_error(name):
    expected = EXPECTED[name]
    folder = BAD_RUNS / name
    with pytest.raises(InputError) as caught:
        read_run(folder, require_trolley=True)
    error = caught.value
    assert type(error) is InputError
    assert error.path == folder / expected["file"]
    assert error.column == expected["column"]
    assert error.row == expected["row"]
    text = str(error)
    assert str(folder / expected["file"]) in text
    if expected["column"] is not None:
        assert repr(expected["column"]) in text
    if expected["row"] is not None:
        assert f"row {expected['row']}" in text
    for fragment in expected["contains"]:
        assert fragment in text, f"{fragment!r} not in {text!r}"


@pytest.mark.parametrize("name", ["valid_base"] + sorted(EXPECTED))
def test_reading_writes_nothing(name):
    folder = BAD_RUNS / name
    before = sorted((p.relative_to(folder), p.stat().st_mtime_ns) for p in folder.rglob("*"))
    try:
        read_run(folder)
    except InputError:
        pass
    after = sorted((p.relative_to(folder), p.stat().st_mtime_ns) for p in folder.rglob("*"))
    assert before == after
