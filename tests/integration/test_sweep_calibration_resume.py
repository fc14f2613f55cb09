"""The sweep's real case runner, killed with SIGKILL in the middle of its Optuna stage and resumed.

The case's study continues (``resume=True`` of the calibration's global
stage) instead of restarting; the reference is the same sweep run through
without interruption, in another folder.
"""

from __future__ import annotations

import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pandas as pd
import yaml

from trackcal.sweep.driver import run_sweep

ROOT = Path(__file__).resolve().parents[2]

# Runs the sweep and kills itself (SIGKILL) inside the objective evaluation number
# `after`: that trial is left RUNNING in the study, as after a kill -9 from outside.
KILLED_SWEEP = textwrap.dedent(
    """
    import os, signal, sys
    import trackcal.calib.objective
    from trackcal.sweep.driver import run_sweep

    experiment, out, after = sys.argv[1], sys.argv[2], int(sys.argv[3])
    evaluate, calls = trackcal.calib.objective.CasadiObjective.evaluate, [0]

    def dying_evaluate(self, u):
        calls[0] += 1
        if calls[0] >= after:
            os.kill(os.getpid(), signal.SIGKILL)
        return evaluate(self, u)

    trackcal.calib.objective.CasadiObjective.evaluate = dying_evaluate
    run_sweep(experiment, out, progress=False, plots=False)
    """
)


def query(database: Path, sql: str) -> list[tuple]:
    connection = sqlite3.connect(f"file:{database}?mode=ro", uri=True)
    try:
        return connection.execute(sql).fetchall()
    finally:
        connection.close()


def trial_states(database: Path) -> dict[str, int]:
    return dict(query(database, "SELECT state, COUNT(*) FROM trials GROUP BY state"))


def finished_trials(database: Path) -> set[tuple]:
    return set(query(database, "SELECT number, datetime_complete FROM trials WHERE state = 'COMPLETE'"))


def test_a_real_case_killed_mid_search_resumes_to_the_row_of_an_uninterrupted_run(tmp_path):
    experiment = {
        "name": "real-resume",
        "runs": {"l1": "alicante-l1"},
        "rails": ["left"],
        "calibration": {"start_m": 37750, "length_m": 156.5},
        "validation": {"start_m": 38300, "end_m": 38800},
        "method": "hybrid",
        "sampler": "cmaes",
        "trials": 24,
        "seed": 5,
    }
    path = tmp_path / "real-resume.yaml"
    path.write_text(yaml.safe_dump(experiment), encoding="utf-8")
    through = run_sweep(path, tmp_path / "through", progress=False, plots=False)
    assert not through.failed and len(through.table) == 1

    killed = tmp_path / "killed"
    # evaluation 1 is the start cost, 2.. are the trials: die inside trial number 10
    child = subprocess.run(
        [sys.executable, "-c", KILLED_SWEEP, str(path), str(killed), "12"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert child.returncode == -9, child.stderr
    assert trial_states(killed / "optuna.db") == {"COMPLETE": 10, "RUNNING": 1}
    assert not list((killed / "cases").glob("*/DONE"))
    before = finished_trials(killed / "optuna.db")

    resumed = run_sweep(path, killed, progress=False, plots=False)
    assert resumed.ran == [through.cases[0].case_id] and not resumed.failed
    assert trial_states(killed / "optuna.db") == {"COMPLETE": 24}  # the killed trial re-run, none extra
    assert before < finished_trials(killed / "optuna.db")  # continued: the 10 trials from before the kill kept
    drop = ["wall_time_s"]
    pd.testing.assert_frame_equal(resumed.table.drop(columns=drop), through.table.drop(columns=drop))
    # the row holds the calibration and its validation (not an empty shell)
    row = resumed.table.iloc[0]
    assert row["extra.left.evaluations"] > 24 and row["metric.left.r_d1d2"] > 0.5
