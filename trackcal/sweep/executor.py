"""Where the jobs of a sweep or a fleet run: a pool of local worker processes, or a Dask cluster.

The sweeps (:mod:`trackcal.sweep.driver`, one job per case) and the fleets
(:mod:`trackcal.sweep.fleet`, one job per run folder) hand a picklable
module-level function and a list of jobs (plain mappings) to
:func:`run_in_pool` or :func:`run_on_dask`, and get each outcome back through
``finished`` as soon as it is there, in the order the jobs finish.

Both executors give every worker the same treatment:

- BLAS thread limits of cores / workers (:func:`worker_thread_environment`),
  set while the workers start (:func:`pool_environment`) and passed to a
  local Dask cluster's nannies;
- a worker of a local pool dies with its driver (:func:`worker_initialiser`),
  so that a killed sweep or fleet leaves no orphans;
- a job whose worker died (killed, out of memory) or raised comes back as
  ``failure(job, message)``, and the other jobs go on.

Both import it at their top; it depends on nothing of the calibration.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from trackcal.errors import ConfigError
from trackcal.sweep.storage import require_extra

__all__ = [
    "Job",
    "Outcome",
    "pool_context",
    "worker_thread_environment",
    "pool_environment",
    "worker_initialiser",
    "quiet_optuna",
    "dask_client",
    "run_in_pool",
    "run_on_dask",
    "WORKER_DIED",
]

Job = dict[str, Any]
Outcome = dict[str, Any]

#: What a job whose worker process vanished reports (``{what}``: "sweep" or "fleet").
WORKER_DIED = "a worker process died (killed, or out of memory); run the {what} again to retry"

#: Thread-pool sizes of the numerical libraries; each worker gets cores / jobs.
_THREAD_VARIABLES = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)


def quiet_optuna() -> None:
    """Optuna's log at WARNING in this process (where Optuna is installed): one line per trial is noise in a worker."""
    with contextlib.suppress(ImportError):
        import optuna  # optional dependency, and heavy: only where a worker may use it

        optuna.logging.set_verbosity(optuna.logging.WARNING)


def pool_context() -> multiprocessing.context.BaseContext:
    """The start method of the worker processes: forkserver where the system has it, else spawn (never fork)."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


def worker_thread_environment(jobs: int) -> dict[str, str]:
    """Thread limits for ``jobs`` workers on this machine (the user's own settings win).

    Parallel workers whose BLAS (OpenBLAS) each start one thread per core
    oversubscribe the machine, and OpenBLAS's spinning threads then slow
    everything down: measured, a two-case calibration sweep with 2 workers
    on 2 busy cores took 65 s per case instead of 5.6 s.

    Parameters
    ----------
    jobs
        Number of worker processes.

    Returns
    -------
    dict
        Environment variable -> value (threads per worker, as text).
    """
    threads = str(max(1, (os.cpu_count() or 1) // max(1, jobs)))
    return {name: os.environ.get(name, threads) for name in _THREAD_VARIABLES}


@contextlib.contextmanager
def pool_environment(values: dict[str, str]) -> Iterator[None]:
    """Set environment variables while worker processes start (they inherit them), then restore."""
    saved = {name: os.environ.get(name) for name in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def worker_initialiser(driver_pid: int, thread_environment: dict[str, str] | None = None) -> None:
    """In each pool worker: die with the driver (a killed sweep leaves no orphans); quiet Optuna.

    A worker of a killed driver would otherwise finish its job (writing to
    the study that the resumed sweep is continuing) and then wait forever:
    a forkserver worker's parent is the fork server, which lives as long as
    its children, and the call queue never reports end of file because every
    worker holds its writing end. So a thread watches the driver's pid.

    Parameters
    ----------
    driver_pid
        Process id of the driver that started the pool.
    thread_environment
        Thread limits (:func:`worker_thread_environment`), set before the job imports numpy.
    """
    for name, value in (thread_environment or {}).items():  # before the runner imports numpy
        os.environ.setdefault(name, value)
    quiet_optuna()

    def watch() -> None:
        while True:
            try:
                os.kill(driver_pid, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:  # pragma: no cover - pid reused by another user's process
                os._exit(1)
            time.sleep(0.1)

    threading.Thread(target=watch, name="trackcal-driver-watch", daemon=True).start()


def run_in_pool(
    function: Callable[..., Outcome],
    job_list: Sequence[Job],
    jobs: int,
    finished: Callable[[Outcome], None],
    failure: Callable[[Job, str], Outcome],
    *,
    arguments: tuple[Any, ...] = (),
    preload: Sequence[str] = (),
    what: str = "sweep",
) -> None:
    """Run ``function(job, *arguments)`` for every job in a pool of local worker processes.

    Parameters
    ----------
    function
        A module-level (picklable) function returning the job's outcome.
    job_list
        The jobs (picklable).
    jobs
        Worker processes at most (no more than there are jobs).
    finished
        Called in this process with each outcome, as the jobs finish.
    failure
        ``failure(job, message)``: the outcome of a job whose worker died or
        whose function raised (``message``: what happened).
    arguments
        Further arguments of every call.
    preload
        Modules a fork server imports once for all workers (forkserver only).
    what
        "sweep" or "fleet", for the message of a worker that died.

    Returns
    -------
    None
        An interruption (KeyboardInterrupt) cancels the jobs not started and propagates.
    """
    context = pool_context()
    if context.get_start_method() == "forkserver" and preload:
        # Workers fork from a server that has already imported the heavy modules.
        context.set_forkserver_preload(list(preload))
    workers = min(jobs, len(job_list))
    threads = worker_thread_environment(workers)
    pool = ProcessPoolExecutor(
        max_workers=workers, mp_context=context, initializer=worker_initialiser, initargs=(os.getpid(), threads)
    )
    with pool_environment(threads):  # the workers (and a fork server) start during the submits
        futures = {pool.submit(function, job, *arguments): job for job in job_list}
    try:
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                job = futures[future]
                try:
                    outcome = future.result()
                except BrokenProcessPool:
                    outcome = failure(job, WORKER_DIED.format(what=what))
                except Exception as error:  # noqa: BLE001 - one job's failure never stops the others
                    outcome = failure(job, f"{type(error).__name__}: {error}")
                finished(outcome)
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


@contextlib.contextmanager
def dask_client(scheduler: str, jobs: int) -> Iterator[tuple[Any, Any]]:
    """``(distributed, client)`` on ``scheduler``: an address, or ``local[:N]`` for a LocalCluster.

    A local cluster gets ``N`` (default ``jobs``) single-threaded worker
    processes with the BLAS thread limits of :func:`worker_thread_environment`.
    Client and cluster are closed on the way out; an unreachable scheduler is a
    :class:`ConfigError`. Used by the sweeps and by fleets of run folders.
    """
    distributed = require_extra("distributed", "dask", "--scheduler")
    cluster = None
    if scheduler == "local" or scheduler.startswith("local:"):
        workers = int(scheduler.partition(":")[2] or jobs)
        cluster = distributed.LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            env=worker_thread_environment(workers),  # passed to each worker's nanny
        )
        address: Any = cluster
    else:
        address = scheduler
    try:
        try:
            client = distributed.Client(address, timeout="10s")
        except (OSError, TimeoutError) as error:
            raise ConfigError(f"cannot reach the Dask scheduler {scheduler}: {error}") from None
        try:
            yield distributed, client
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()


def run_on_dask(
    function: Callable[..., Outcome],
    job_list: Sequence[Job],
    scheduler: str,
    jobs: int,
    finished: Callable[[Outcome], None],
    failure: Callable[[Job, str], Outcome],
    *,
    key: Callable[[Job], str],
    arguments: tuple[Any, ...] = (),
) -> None:
    """Run ``function(job, *arguments)`` for every job on a Dask cluster (see :func:`dask_client`).

    Parameters
    ----------
    function, job_list, finished, failure, arguments
        As for :func:`run_in_pool`; ``failure`` gets a job whose task raised
        on the cluster (e.g. KilledWorker).
    scheduler, jobs
        Where: see :func:`dask_client`.
    key
        The Dask key of a job's task (unique within the run).

    Returns
    -------
    None
    """
    if not job_list:
        return
    with dask_client(scheduler, jobs) as (distributed, client):
        futures = {client.submit(function, job, *arguments, key=key(job), pure=False): job for job in job_list}
        for future in distributed.as_completed(list(futures)):
            job = futures[future]
            try:
                outcome = future.result()
            except Exception as error:  # noqa: BLE001 - e.g. KilledWorker: recorded, the others go on
                outcome = failure(job, f"{type(error).__name__}: {error}")
            finished(outcome)
