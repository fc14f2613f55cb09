"""The calibration's BLAS threads (trackcal.workflows.calibrate.calibration_blas_threads)."""

from threadpoolctl import threadpool_info, threadpool_limits

from trackcal.workflows.calibrate import BLAS_THREAD_VARIABLES, calibration_blas_threads


def _blas_threads() -> list[int]:
    return [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"]


def test_the_calibration_runs_on_one_blas_thread_and_gives_them_back(monkeypatch):
    for name in BLAS_THREAD_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    with threadpool_limits(limits=2, user_api="blas"):
        before = _blas_threads()
        with calibration_blas_threads():
            assert _blas_threads() == [1] * len(before)
        assert _blas_threads() == before


def test_a_thread_count_set_in_the_environment_is_left_to_decide(monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    with threadpool_limits(limits=2, user_api="blas"):
        before = _blas_threads()
        with calibration_blas_threads():
            assert _blas_threads() == before
