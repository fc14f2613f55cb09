"""Continued and shared calibration studies (``resume=True`` of :func:`trackcal.calib.optimise.global_search`).

The problems are made by the very model being fitted (``trackcal.calib.synthetic``),
so the searches are real calibrations of a known truth; the reference each
test compares against is an uninterrupted search of the same seed, run
independently in another storage.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import uuid

import numpy as np
import optuna
import pytest

from trackcal.calib.error_measure import ErrorMeasure
from trackcal.calib.optimise import calibrate, global_search
from trackcal.calib.problem import CalibrationProblem
from trackcal.calib.synthetic import simulate_model_pair
from tests.helpers.calibration import TRUTH
from trackcal.io.paramfile import table3_vehicle
from trackcal.io.paramfile import start_values

#: A smaller search (three free parameters, the others at the truth) for the slower tests.
FEW_FREE = dict(
    free=("gain_2", "gain_3", "k_e_rad_per_m"),
    initial={"k_d_rad_per_m": 0.35, "phase_cutoff_rad_per_m": 1.2, "phase_slope_m": 0.5, "phase_offset_rad": 0.8},
)
POSTGRES_URL = os.environ.get("TRACKCAL_POSTGRES_URL")


def model_problem(**options) -> CalibrationProblem:
    """Data made by the model being fitted (window = stretch, no detrend/taper), 0.01 mm of noise."""
    options = {**options, "initial": start_values("paper", "right", options.get("initial"))}
    milepost, x1, trolley = simulate_model_pair("paper", TRUTH, noise_mm=0.01, seed=3, vehicle=table3_vehicle())
    return CalibrationProblem.from_arrays(
        milepost,
        x1,
        trolley,
        14.0,
        stretch_m=(milepost[0], milepost[-1] + 0.25),
        window_margin_m=0.0,
        detrend=False,
        taper=False,
        variant="paper",
        vehicle=table3_vehicle(),
        **options,
    )


def trial_list(study) -> list[tuple[int, dict[str, float], float]]:
    return [(t.number, t.params, t.value) for t in study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))]


# ---------------------------------------------------------------------------
# (a) interrupted, then continued = uninterrupted
# ---------------------------------------------------------------------------


def test_a_search_stopped_after_k_trials_and_continued_makes_the_trials_of_an_uninterrupted_one(tmp_path):
    problem = model_problem()
    total, first = 24, 9
    through = global_search(
        problem,
        trials=total,
        seed=4,
        sampler="cmaes",
        storage=str(tmp_path / "through.log"),
        study_name="s",
        resume=True,
    )
    stopped = str(tmp_path / "stopped.log")
    global_search(problem, trials=first, seed=4, sampler="cmaes", storage=stopped, study_name="s", resume=True)
    steps = []
    continued = global_search(
        problem,
        trials=total,
        seed=4,
        sampler="cmaes",
        storage=stopped,
        study_name="s",
        resume=True,
        progress=steps.append,
    )
    assert len(steps) == total - first  # only the missing trials ran
    assert trial_list(continued.study) == trial_list(through.study) and len(trial_list(through.study)) == total
    # the outcome ranks the whole study, the trials before the interruption too
    assert continued.ranked_costs == through.ranked_costs and continued.ranked_values == through.ranked_values
    assert continued.evaluations == through.evaluations == total
    # the start values were enqueued once, as trial 0, and the best trial improves on them
    start = ErrorMeasure(problem).cost(problem.parameterisation.from_values({}))
    assert continued.history[0] == pytest.approx(start, rel=1e-9)
    assert continued.ranked_costs[0] < start
    # a third call finds the study full and runs nothing
    steps.clear()
    again = global_search(
        problem,
        trials=total,
        seed=4,
        sampler="cmaes",
        storage=stopped,
        study_name="s",
        resume=True,
        progress=steps.append,
    )
    assert steps == [] and again.ranked_costs == through.ranked_costs


def _calibrate_and_die(storage: str, after: int) -> None:
    """Calibrate with resume=True and kill this process with SIGKILL mid-trial,
    after ``after`` objective evaluations."""
    done = [0]

    def progress(count: int) -> None:
        done[0] += count
        if done[0] >= after:  # the objective is evaluated, Optuna has not stored the value: the trial stays RUNNING
            os.kill(os.getpid(), signal.SIGKILL)

    calibrate(
        model_problem(**FEW_FREE),
        method="hybrid",
        trials=12,
        seed=2,
        local_starts=2,
        storage=storage,
        study_name="case",
        resume=True,
        progress=progress,
    )


def test_a_calibration_killed_mid_trial_and_resumed_gives_the_result_of_an_uninterrupted_one(tmp_path):
    problem = model_problem(**FEW_FREE)
    options = dict(method="hybrid", trials=12, seed=2, local_starts=2, study_name="case", resume=True)
    through = calibrate(problem, storage=f"sqlite:///{tmp_path / 'through.db'}", **options)["right"]
    killed = f"sqlite:///{tmp_path / 'killed.db'}"
    child = multiprocessing.get_context("spawn").Process(target=_calibrate_and_die, args=(killed, 5))
    child.start()
    child.join(timeout=120)
    assert child.exitcode == -signal.SIGKILL
    study = optuna.load_study(study_name="case-right", storage=killed)
    states = [t.state for t in study.get_trials()]
    assert states == [optuna.trial.TrialState.COMPLETE] * 4 + [optuna.trial.TrialState.RUNNING]
    steps = []
    resumed = calibrate(problem, storage=killed, progress=steps.append, **options)["right"]
    assert len(steps) == (12 - 4) + resumed.stages["local"]["starts"]  # the 8 missing trials, then the local starts
    reference = optuna.load_study(study_name="case-right", storage=f"sqlite:///{tmp_path / 'through.db'}")
    assert trial_list(optuna.load_study(study_name="case-right", storage=killed)) == trial_list(reference)
    # identical trials -> identical local starts -> identical result, bit for bit
    assert resumed.values == through.values and resumed.cost == through.cost
    # exact: the same code on the same inputs on one machine gives the same bits
    # (across machines the outputs agree only to rounding)
    assert resumed.evaluations == through.evaluations and np.array_equal(resumed.history, through.history)
    assert resumed.stages["local"]["per_start"][0]["cost"] == through.stages["local"]["per_start"][0]["cost"]


def test_a_resumable_search_makes_the_same_trials_in_memory_as_in_a_storage(tmp_path):
    problem = model_problem(**FEW_FREE)
    in_memory = global_search(problem, trials=8, seed=1, sampler="tpe", resume=True)
    stored = global_search(
        problem, trials=8, seed=1, sampler="tpe", storage=str(tmp_path / "s.log"), study_name="s", resume=True
    )
    assert trial_list(in_memory.study) == trial_list(stored.study)


@pytest.mark.parametrize("kind", ["cmaes", "tpe", "random"])
def test_calibrate_and_a_sweep_case_of_the_same_seed_search_the_same_trials(tmp_path, kind):
    # ``trackcal calibrate`` searches a fresh in-memory study; a sweep case continues
    # its study in a storage (resume=True). One sampler factory: the same trials.
    problem = model_problem(**FEW_FREE)
    plain = global_search(problem, trials=10, seed=5, sampler=kind)
    swept = global_search(
        problem,
        trials=10,
        seed=5,
        sampler=kind,
        storage=str(tmp_path / "sweep.log"),
        study_name="case-left",
        resume=True,
    )
    assert len(trial_list(plain.study)) == 10
    assert trial_list(plain.study) == trial_list(swept.study)
    assert plain.ranked_costs == swept.ranked_costs


# ---------------------------------------------------------------------------
# (b) two worker processes search one calibration study
# ---------------------------------------------------------------------------


def _search_shared(storage: str, study_name: str, seed: int, total: int, barrier, results) -> None:
    """One worker: search the shared study until it holds ``total`` trials; put how many it ran."""
    import time
    import warnings

    warnings.simplefilter("error")  # as under pytest: the shared search must raise no warning
    if storage.startswith("postgresql"):
        from trackcal.sweep.storage import optuna_storage

        storage = optuna_storage(storage, shared=True)  # heartbeats, and the installed driver
    problem = model_problem(**FEW_FREE)
    ran = [0]

    def progress(count: int) -> None:
        ran[0] += count
        time.sleep(0.02)  # long enough for the two workers to interleave

    barrier.wait(timeout=60)  # both ready (imports done): start together
    global_search(
        problem,
        trials=total,
        seed=seed,
        sampler="tpe",
        storage=storage,
        study_name=study_name,
        resume=True,
        shared=True,
        progress=progress,
    )
    results.put(ran[0])


@pytest.mark.parametrize(
    "kind",
    [
        "journal",
        pytest.param(
            "postgres",
            marks=[
                pytest.mark.postgres,
                pytest.mark.skipif(
                    not POSTGRES_URL,
                    reason="needs a PostgreSQL server: "
                    "set TRACKCAL_POSTGRES_URL=postgresql://user:password@host:5432/db "
                    "(.ci/run sets it up as root with apt-get)",
                ),
            ],
        ),
    ],
)
def test_two_worker_processes_search_one_calibration_study(tmp_path, kind):
    total = 30
    name = f"trackcal-test-calib-shared-{uuid.uuid4().hex[:8]}"
    url = str(tmp_path / "shared.log") if kind == "journal" else POSTGRES_URL
    context = multiprocessing.get_context("spawn")
    barrier, results = context.Barrier(2), context.Queue()
    workers = [
        # the same seed, as for one sweep case on two machines: the trial-seeded sampler draws
        # from (seed, trial number), so the two still make different trials
        context.Process(target=_search_shared, args=(url, name, 3, total, barrier, results))
        for _ in range(2)
    ]
    for worker in workers:
        worker.start()
    ran = [results.get(timeout=120) for _ in workers]
    for worker in workers:
        worker.join(timeout=60)
        assert worker.exitcode == 0
    if kind == "journal":
        from trackcal.calib.optimise import make_storage

        storage = make_storage(url)
    else:
        from trackcal.sweep.storage import optuna_storage

        storage = optuna_storage(url)
    try:
        study = optuna.load_study(study_name=name, storage=storage)
        trials = study.get_trials()
        complete = [t for t in trials if t.state == optuna.trial.TrialState.COMPLETE]
        assert len(complete) == len(trials) == sum(ran)  # the study holds exactly the sum of the workers' trials
        assert min(ran) >= 3  # both searched it
        assert total <= sum(ran) <= total + 1  # and together they stopped when it was full
        assert sorted(t.number for t in trials) == list(range(len(trials)))  # one study, one numbering
        assert len({tuple(sorted(t.params.items())) for t in trials}) == len(trials)  # no trial made twice
        problem = model_problem(**FEW_FREE)
        start = ErrorMeasure(problem).cost(problem.parameterisation.from_values({}))
        assert sum(t.value == pytest.approx(start, rel=1e-9) for t in complete) == 1  # the start point, once
        assert min(t.value for t in complete) < start  # and the search improved on it
    finally:
        if kind == "postgres":
            optuna.delete_study(study_name=name, storage=storage)
            storage.engine.dispose()
