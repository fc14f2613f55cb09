"""A fleet of day recordings (3 trams x 2 days of a short line): processes, Dask, a broken run, a killed job resumed."""

import csv
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from trackcal.cli import main

DAY_CONFIG = Path(__file__).resolve().parents[1] / "data" / "days" / "short-day.yaml"


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    from trackcal.simulate.day import DayConfig, load_day_config, simulate_fleet

    config = load_day_config(DAY_CONFIG)
    short = config.day.model_copy(
        update={"round_trips": 1, "depot": None, "start_standstill_s": 20.0, "end_standstill_s": 20.0}
    )
    folder = tmp_path_factory.mktemp("fleet")
    runs = simulate_fleet(DayConfig(base=config.base, day=short), folder / "sim", vehicles=3, days=2)
    return runs


def _summary(out: Path) -> list[dict]:
    with open(out / "fleet-summary.csv", newline="") as stream:
        return list(csv.DictReader(stream))


def test_fleet_names_seeds_and_days(fleet):
    from trackcal.io.run_reader import read_metadata

    metadata = [read_metadata(run / "run.yaml") for run in fleet]
    assert len({m.name for m in metadata}) == 6
    assert [m.started_utc.date().isoformat() for m in metadata[:2]] == ["2026-03-14", "2026-03-15"]
    accel = {(run / "accel.csv").read_bytes()[:20000] for run in fleet}
    assert len(accel) == 6  # each tram and day has its own noise
    assert len({(run / "trolley.csv").read_bytes() for run in fleet}) == 1  # one line, one survey


def test_broken_run_is_reported_and_the_others_processed_then_skipped(fleet, tmp_path, capsys):
    broken = tmp_path / "broken"
    shutil.copytree(fleet[0], broken)
    (broken / "gps.csv").unlink()
    (broken / "run.yaml").write_text((broken / "run.yaml").read_text().replace("name: ", "name: broken-"))
    out = tmp_path / "out"
    runs = [str(r) for r in fleet] + [str(broken)]
    assert main(["process", *runs, "--out", str(out), "--jobs", "2", "--no-progress"]) == 1
    rows = _summary(out)
    assert [r["status"] for r in rows] == ["ok"] * 6 + ["failed"]
    assert "gps.csv" in rows[-1]["message"] and "missing" in rows[-1]["message"]
    for row in rows[:6]:
        assert row["kind"] == "day" and row["passes"] == "2" and row["complete"] == "2"
        assert (out / row["run"] / "DONE").is_file() and (out / row["run"] / "passes.csv").is_file()
    assert not (out / rows[-1]["run"] / "DONE").exists()
    printed = capsys.readouterr()
    assert "failed: " in printed.out and "1 of 7 run(s) failed" in printed.err
    # again: what is done is skipped, the broken one is tried again and reported again
    started = time.perf_counter()
    assert main(["process", *runs, "--out", str(out), "--no-progress"]) == 1
    assert time.perf_counter() - started < 5.0
    assert [r["status"] for r in _summary(out)] == ["done before"] * 6 + ["failed"]


def test_a_killed_fleet_job_run_again_skips_what_is_done(fleet, tmp_path):
    out = tmp_path / "out"
    command = [sys.executable, "-m", "trackcal.cli", "process", *map(str, fleet), "--out", str(out), "--no-progress"]
    process = subprocess.Popen(command, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and not list(out.glob("*/DONE")):
        time.sleep(0.05)
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    done_before = sorted(p.parent.name for p in out.glob("*/DONE"))
    assert 1 <= len(done_before) < 6
    assert main(["process", *map(str, fleet), "--out", str(out), "--no-progress"]) == 0
    rows = _summary(out)
    assert sorted(r["run"] for r in rows if r["status"] == "done before") == done_before
    assert all(r["status"] in ("ok", "done before") for r in rows)
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]  # no staging left behind


def test_dask_local_cluster_processes_the_same(fleet, tmp_path):
    local, dask = tmp_path / "local", tmp_path / "dask"
    assert main(["process", *map(str, fleet[:2]), "--out", str(local), "--no-progress"]) == 0
    assert main(["process", *map(str, fleet[:2]), "--out", str(dask), "--scheduler", "local:2", "--no-progress"]) == 0
    for row in _summary(local):
        # exact: the same code on the same inputs on one machine
        # (a worker process or a Dask worker) writes the same bytes
        assert (local / row["run"] / "passes.csv").read_text() == (dask / row["run"] / "passes.csv").read_text()
