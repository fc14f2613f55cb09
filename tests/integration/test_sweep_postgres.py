"""The PostgreSQL path, against a real server.

Enable with ``TRACKCAL_POSTGRES_URL=postgresql://user:password@host:5432/db``
(``.ci/run`` installs and starts Debian's postgresql and sets it when it can).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import uuid
from pathlib import Path

import optuna
import pandas as pd
import pytest
import yaml

from trackcal.sweep.driver import run_sweep
from trackcal.sweep.expand import expand_cases
from trackcal.sweep.runners import SYNTHETIC_RUNNER
from trackcal.sweep.storage import optuna_storage

URL = os.environ.get("TRACKCAL_POSTGRES_URL")
pytestmark = [
    pytest.mark.postgres,
    pytest.mark.skipif(
        not URL,
        reason="needs a PostgreSQL server: set TRACKCAL_POSTGRES_URL=postgresql://user:password@host:5432/db "
        "(.ci/run sets it up as root with apt-get)",
    ),
]
ROOT = Path(__file__).resolve().parents[2]

WORKER = textwrap.dedent(
    """
    import sys, time
    from trackcal.calib.studies import make_sampler, open_study, optimise_remaining
    from trackcal.sweep.storage import optuna_storage

    url, name, seed, total = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])

    def objective(trial):
        x = trial.suggest_float("x", -3.0, 3.0)
        y = trial.suggest_float("y", -3.0, 3.0)
        time.sleep(0.02)  # long enough for the two workers to interleave
        return (x - 1.0) ** 2 + (y + 0.5) ** 2

    import warnings
    warnings.simplefilter("error")  # as under pytest: the shared storage must raise no warning
    storage = optuna_storage(url, shared=True)
    study = open_study(storage, name, sampler=make_sampler("tpe", seed), shared=True)
    print(optimise_remaining(study, objective, total))
    """
)


def test_two_worker_processes_search_one_study(tmp_path):
    name = f"trackcal-test-shared-{uuid.uuid4().hex[:8]}"
    total = 24
    storage = optuna_storage(URL)
    optuna.create_study(storage=storage, study_name=name)  # created once, so the workers only load it
    try:
        workers = [
            subprocess.Popen(
                [sys.executable, "-c", WORKER, URL, name, str(seed), str(total)],
                cwd=ROOT,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
            for seed in (1, 2)
        ]
        outputs = [worker.communicate(timeout=120) for worker in workers]
        for worker, (out, err) in zip(workers, outputs):
            assert worker.returncode == 0, err
        ran = [int(out.strip()) for out, _ in outputs]
        study = optuna.load_study(study_name=name, storage=storage)
        complete = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
        assert len(complete) == sum(ran)  # the study holds exactly the sum of the workers' trials
        assert min(ran) >= 3  # both searched it, interleaved
        assert total <= sum(ran) <= total + 1  # and together they stopped when it was full
        numbers = sorted(t.number for t in study.get_trials())
        assert numbers == list(range(len(numbers)))  # one study, one numbering, shared by both
    finally:
        optuna.delete_study(study_name=name, storage=storage)
        storage.engine.dispose()


def test_a_two_case_sweep_through_postgresql_gives_the_local_rows(tmp_path):
    experiment = {
        "name": "two-cases-pg",
        "runs": {"l1": "alicante-l1"},
        "calibration": {"start_m": 37750, "length_m": 100},
        "validation": {"start_m": 38300, "end_m": 39800},
        "method": "optuna",
        "sampler": "cmaes",
        "trials": 8,
        "seed": 5,
        "sweep": {"grid": {"calibration.length_m": [50, 200]}},
    }
    path = tmp_path / "two-cases-pg.yaml"
    path.write_text(yaml.safe_dump(experiment), encoding="utf-8")
    storage = optuna_storage(URL)
    for case in expand_cases(path):  # studies of an earlier run of this test: start afresh
        try:
            optuna.delete_study(study_name=case.case_id, storage=storage)
        except KeyError:
            pass
    storage.engine.dispose()
    local = run_sweep(path, tmp_path / "local", runner=SYNTHETIC_RUNNER, progress=False, plots=False)
    shared = run_sweep(path, tmp_path / "pg", runner=SYNTHETIC_RUNNER, storage=URL, jobs=2, progress=False, plots=False)
    assert shared.storage == URL and not shared.failed and len(shared.table) == 2
    assert not (tmp_path / "pg" / "optuna.db").exists()
    drop = ["wall_time_s"]
    pd.testing.assert_frame_equal(shared.table.drop(columns=drop), local.table.drop(columns=drop))
