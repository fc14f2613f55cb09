"""The sweep engine: outputs, resumption after kill -9, continued Optuna studies, failures.

The case runner here is :func:`trackcal.sweep.runners.synthetic_case_runner`: a
seeded Optuna study of a quadratic whose minimum is known (the paper's
Table 2 gains), so the tests need no calibration data.
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import optuna
import pandas as pd
import pytest
import yaml

from trackcal.errors import ConfigError
from trackcal.sweep.experiments import load_experiment, parse_experiment
from trackcal.io.shipped import PARAMETERS_DIR
from trackcal.calib.studies import make_sampler, open_study, optimise_remaining
from trackcal.sweep.driver import run_sweep
from trackcal.sweep.expand import expand_cases
from trackcal.sweep.runners import SYNTHETIC_RUNNER
from trackcal.sweep.storage import optuna_storage

ROOT = Path(__file__).resolve().parents[2]
TABLE2 = yaml.safe_load((PARAMETERS_DIR / "real_vibroengineering_table2_filter.yaml").read_text(encoding="utf-8"))

BASE = {
    "runs": {"l1": "alicante-l1"},
    "calibration": {"start_m": 37750, "length_m": 100},
    "validation": {"start_m": 38300, "end_m": 39800},
}


def write_experiment(folder: Path, name: str, **changes) -> Path:
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump({"name": name, **BASE, **changes}, sort_keys=False), encoding="utf-8")
    return path


def comparable(table: pd.DataFrame) -> pd.DataFrame:
    """The rows without what may differ between identical runs (wall time)."""
    return table.drop(columns=["wall_time_s"]).sort_values("case_index").reset_index(drop=True)


def objective(trial: optuna.Trial) -> float:
    x = np.array([trial.suggest_float(f"x{i}", -2.0, 2.0) for i in range(4)])
    return float(np.sum((x - np.array([0.3, -0.5, 1.1, 0.0])) ** 2))


# ---------------------------------------------------------------------------
# A whole small sweep
# ---------------------------------------------------------------------------


def test_sweep_writes_rows_case_folders_tables_and_plots(tmp_path):
    path = write_experiment(
        tmp_path,
        "small",
        method="hybrid",
        sampler="tpe",
        trials=6,
        seeds=[0, 1],
        sweep={"grid": {"calibration.length_m": [25, 400]}},
    )
    result = run_sweep(path, tmp_path / "out", runner=SYNTHETIC_RUNNER, progress=False)
    assert result.complete and len(result.ran) == 4 and not result.failed
    table = result.table
    assert list(table["sweep.calibration.length_m"]) == [25.0, 25.0, 400.0, 400.0]
    assert list(table["seed"]) == [0, 1, 0, 1]
    # the hybrid's local stage reaches the known minimum: the Table 2 gains of each rail
    for rail in ("left", "right"):
        for name in ("gain_1", "gain_2", "gain_3"):
            np.testing.assert_allclose(table[f"param.{rail}.{name}"], TABLE2["rails"][rail][name], atol=1e-5)
        np.testing.assert_allclose(table[f"metric.{rail}.parameter_rms_error"], 0.0, atol=1e-5)
    assert (table["wall_time_s"] > 0).all()
    # CSV and Parquet hold the same table
    from_csv = pd.read_csv(result.results_csv)
    from_parquet = pd.read_parquet(result.results_parquet)
    pd.testing.assert_frame_equal(from_parquet, table, check_dtype=False)
    numeric = [c for c in table.columns if pd.api.types.is_numeric_dtype(table[c])]
    pd.testing.assert_frame_equal(from_csv[numeric], table[numeric], check_dtype=False)
    # one folder per case: resolved config, parameter file, DONE
    for case in result.cases:
        folder = result.out_dir / "cases" / case.case_id
        assert sorted(p.name for p in folder.iterdir()) == ["DONE", "config.yaml", "parameters.yaml", "result.json"]
        parameters = yaml.safe_load((folder / "parameters.yaml").read_text(encoding="utf-8"))
        assert parameters["provenance"]["case_id"] == case.case_id
        # the resolved config is itself an experiment: exactly this case
        (alone,) = expand_cases(load_experiment(folder / "config.yaml"))
        assert alone.case_id == case.case_id and alone.config == case.config
    plots = {p.name for p in result.plots}
    assert "metric.left.rmse_mm__vs__calibration.length_m.png" in plots
    assert all((result.out_dir / "plots" / name).stat().st_size > 1000 for name in plots)
    manifest = json.loads((result.out_dir / "sweep.json").read_text(encoding="utf-8"))
    assert [c["case_id"] for c in manifest["cases"]] == [c.case_id for c in result.cases]
    # a second run finds everything done and rebuilds the same table
    again = run_sweep(path, tmp_path / "out", runner=SYNTHETIC_RUNNER, progress=False, plots=False)
    assert again.ran == [] and len(again.skipped) == 4
    pd.testing.assert_frame_equal(again.table, table)


def test_synthetic_methods_differ_as_they_should(tmp_path):
    path = write_experiment(
        tmp_path, "methods", trials=4, sampler="tpe", sweep={"zip": {"method": ["optuna", "casadi"]}}
    )
    table = run_sweep(
        path, tmp_path / "out", runner=SYNTHETIC_RUNNER, storage="memory", progress=False, plots=False
    ).table
    optuna_only, local_only = table.to_dict("records")
    assert optuna_only["extra.trials"] == 4 and np.isnan(optuna_only["extra.local_iterations"])
    assert optuna_only["metric.left.parameter_rms_error"] > 1e-3  # four random-ish trials do not hit the minimum
    assert local_only["metric.left.parameter_rms_error"] < 1e-5


# ---------------------------------------------------------------------------
# Optuna: a continued study equals an uninterrupted one
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(("kind", "storage_kind"), [("tpe", "sqlite"), ("cmaes", "journal")])
def test_a_killed_and_continued_study_makes_the_same_trials(tmp_path, kind, storage_kind):
    def url(name: str) -> str:
        return f"sqlite:///{tmp_path / name}.db" if storage_kind == "sqlite" else f"journal:{tmp_path / name}.log"

    trials = 14
    storage = optuna_storage(url("through"))
    through = open_study(storage, "s", sampler=make_sampler(kind, 3))
    optimise_remaining(through, objective, trials)

    storage = optuna_storage(url("killed"))
    first = open_study(storage, "s", sampler=make_sampler(kind, 3))
    optimise_remaining(first, objective, 6)
    zombie = first.ask()  # a trial in progress when the process was killed: left RUNNING
    zombie.suggest_float("x0", -2.0, 2.0)
    del first, storage
    # a new process: new storage object, new sampler object, same seed
    continued = open_study(optuna_storage(url("killed")), "s", sampler=make_sampler(kind, 3))
    ran = optimise_remaining(continued, objective, trials)
    assert ran == trials - 6

    def trial_list(study):
        complete = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
        return [(t.number, t.params, t.value) for t in complete]

    assert trial_list(continued) == trial_list(through)
    assert len(trial_list(through)) == trials
    assert optimise_remaining(continued, objective, trials) == 0  # nothing left to do


# ---------------------------------------------------------------------------
# kill -9 in the middle of a sweep, then resume
# ---------------------------------------------------------------------------


def finished_cases(out: Path) -> set[str]:
    """Ids of the finished case folders (not the temporary ones being written)."""
    if not (out / "cases").is_dir():
        return set()
    return {p.parent.name for p in (out / "cases").glob("*/DONE") if not p.parent.name.startswith(".")}


def partial_studies(database: Path, trials: int) -> set[str]:
    """Names of the studies in an Optuna SQLite file with some but not all trials complete."""
    if not database.is_file():
        return set()
    connection = sqlite3.connect(f"file:{database}?mode=ro", uri=True, timeout=5)
    try:
        rows = connection.execute(
            "SELECT s.study_name, COUNT(t.trial_id) FROM studies s LEFT JOIN trials t "
            "ON t.study_id = s.study_id AND t.state = 'COMPLETE' GROUP BY s.study_name"
        ).fetchall()
    except sqlite3.OperationalError:  # tables not created yet
        return set()
    finally:
        connection.close()
    return {name for name, complete in rows if 0 < complete < trials}


def test_a_sweep_killed_with_sigkill_resumes_to_the_rows_of_an_uninterrupted_run(tmp_path):
    path = write_experiment(
        tmp_path,
        "resume",
        method="optuna",
        sampler="tpe",
        trials=10,
        seeds=[0, 1, 2],
        sweep={"grid": {"calibration.length_m": [50, 100]}},
    )
    killed_out = tmp_path / "killed"
    env = dict(os.environ, TRACKCAL_SYNTHETIC_TRIAL_DELAY_S="0.03")
    command = [sys.executable, "-m", "trackcal.cli", "sweep", str(path), "--out", str(killed_out), "--jobs", "2"]
    command += ["--runner", SYNTHETIC_RUNNER, "--no-plots", "--quiet"]
    log = tmp_path / "killed.log"
    with open(log, "wb") as output:
        process = subprocess.Popen(command, cwd=ROOT, env=env, stdout=output, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 60
        try:
            while True:
                done = finished_cases(killed_out)
                if len(done) >= 2 and partial_studies(killed_out / "optuna.db", trials=10):
                    break
                assert process.poll() is None, log.read_text(encoding="utf-8", errors="replace")
                assert time.monotonic() < deadline, "the sweep did not finish two cases in time"
                time.sleep(0.01)
            process.send_signal(signal.SIGKILL)
        finally:
            process.wait(timeout=30)
    assert process.returncode == -signal.SIGKILL
    done_at_kill = finished_cases(killed_out)
    assert 2 <= len(done_at_kill) < 6, "the kill must come part-way"
    interrupted = partial_studies(killed_out / "optuna.db", trials=10)
    assert interrupted and not interrupted & done_at_kill  # a study was cut short: it must continue
    time.sleep(0.3)  # the workers notice that the driver is gone within 0.1 s and exit

    resumed = run_sweep(path, killed_out, runner=SYNTHETIC_RUNNER, progress=False, plots=False)
    assert set(resumed.skipped) >= done_at_kill and resumed.complete and not resumed.failed
    assert len(resumed.ran) + len(resumed.skipped) == 6
    assert not [p for p in (killed_out / "cases").iterdir() if p.name.startswith(".tmp-")]

    through = run_sweep(path, tmp_path / "through", runner=SYNTHETIC_RUNNER, progress=False, plots=False)
    pd.testing.assert_frame_equal(comparable(resumed.table), comparable(through.table))
    pd.testing.assert_frame_equal(comparable(pd.read_parquet(resumed.results_parquet)), comparable(through.table))
    # every study of the killed sweep holds exactly the trials asked for
    storage = optuna_storage(resumed.storage)
    for case in resumed.cases:
        study = optuna.load_study(study_name=case.case_id, storage=storage)
        assert len(study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))) == 10


# ---------------------------------------------------------------------------
# Failures, contract, lock
# ---------------------------------------------------------------------------


def failing_for_long_stretches(case: dict) -> dict:
    """A runner that fails on stretches over 60 m (module level: imported by name)."""
    if case["config"]["calibration"]["length_m"] > 60:
        raise RuntimeError("simulated calibration failure")
    from trackcal.sweep.runners import synthetic_case_runner

    return synthetic_case_runner(case)


def misspelt_result(case: dict) -> dict:
    return {"parameters": {"left": {"gain_1": 1.0}}, "calibration_cost": 1.0, "metric": {}}


def test_a_failing_case_is_recorded_and_retried_next_time(tmp_path):
    path = write_experiment(tmp_path, "fail", method="casadi", sweep={"grid": {"calibration.length_m": [50, 100]}})
    out = tmp_path / "out"
    result = run_sweep(path, out, runner=failing_for_long_stretches, storage="memory", progress=False, plots=False)
    assert len(result.ran) == 1 and len(result.failed) == 1 and len(result.table) == 1
    (failed_id,) = result.failed
    assert "RuntimeError: simulated calibration failure" in result.failed[failed_id]
    assert "simulated calibration failure" in (out / "failed" / f"{failed_id}.txt").read_text(encoding="utf-8")
    assert not (out / "cases" / failed_id).exists()
    with pytest.raises(ConfigError, match="holds cases of the runner"):
        run_sweep(path, out, runner=SYNTHETIC_RUNNER, storage="memory", progress=False, plots=False)


def test_the_result_contract_is_checked(tmp_path):
    path = write_experiment(tmp_path, "contract", method="casadi")
    result = run_sweep(path, tmp_path / "out", runner=misspelt_result, storage="memory", progress=False, plots=False)
    (message,) = result.failed.values()
    assert "unknown key 'metric'; did you mean 'metrics'?" in message


def test_one_driver_per_output_folder(tmp_path):
    import fcntl

    path = write_experiment(tmp_path, "locked", method="casadi")
    out = tmp_path / "out"
    out.mkdir()
    with open(out / ".lock", "a+") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(ConfigError, match="another sweep is running"):
            run_sweep(path, out, runner=SYNTHETIC_RUNNER, storage="memory", progress=False)


def test_missing_extras_and_bad_storage_are_clear(tmp_path):
    experiment = parse_experiment({"name": "s", **BASE, "method": "optuna", "trials": 2})
    with pytest.raises(ConfigError, match="not a URL"):
        run_sweep(experiment, tmp_path / "out", storage="optuna.db", runner=SYNTHETIC_RUNNER, progress=False)
    with pytest.raises(ConfigError, match="cannot open the Optuna storage postgresql://u:\\*\\*\\*@"):
        run_sweep(
            experiment,
            tmp_path / "out",
            storage="postgresql://u:secret@127.0.0.1:9/none",
            runner=SYNTHETIC_RUNNER,
            progress=False,
        )
