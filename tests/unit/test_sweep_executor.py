"""The one worker pool of the sweeps and the fleets: outcomes, a job that raises, a worker that dies."""

import math
import os

from trackcal.sweep.executor import WORKER_DIED, pool_environment, run_in_pool, worker_thread_environment


def _collect(function, job_list, jobs=1):  # one worker: each one costs a second or two to start
    outcomes = []
    run_in_pool(function, job_list, jobs, outcomes.append, lambda job, message: ("failed", job, message), what="fleet")
    return outcomes


def test_every_job_comes_back_once_and_one_that_raises_is_a_failure():
    outcomes = _collect(math.sqrt, [4.0, -1.0, 9.0, 16.0])
    values = sorted(outcome for outcome in outcomes if not isinstance(outcome, tuple))
    assert values == [2.0, 3.0, 4.0]  # exact: square roots of perfect squares are exact in IEEE 754
    assert [outcome for outcome in outcomes if isinstance(outcome, tuple)] == [
        ("failed", -1.0, "ValueError: math domain error")
    ]


def test_a_worker_that_dies_is_reported_as_such():
    outcomes = _collect(os._exit, [3])
    assert outcomes == [("failed", 3, WORKER_DIED.format(what="fleet"))]


def test_thread_limits_divide_the_cores_and_are_restored(monkeypatch):
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    limits = worker_thread_environment(max(os.cpu_count() or 1, 1))
    assert limits["OMP_NUM_THREADS"] == "1"
    with pool_environment(limits):
        assert os.environ["OMP_NUM_THREADS"] == "1"
    assert "OMP_NUM_THREADS" not in os.environ
