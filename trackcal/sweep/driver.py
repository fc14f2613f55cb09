"""Sweeps: expand an experiment into cases and run them, resumably, locally or on a cluster.

A sweep turns an :class:`trackcal.sweep.schema.Experiment` into cases
(:func:`trackcal.sweep.expand.expand_cases`), runs each case through a *case runner* (a function
``runner(case: dict) -> dict``, see :func:`~trackcal.sweep.runners.run_calibration_case` for the
contract) in parallel processes or on a Dask cluster, and stores one folder
per case and one table for all.

Output folder
-------------
::

    <out>/
      sweep.json            what was expanded: cases, axes, runner, storage
      experiment.yaml       the experiment file as given
      optuna.db             default Optuna storage (one study per case, named by case id)
      cases/<case_id>/      config.yaml (resolved config), result.json,
                            parameters.yaml, files of the runner, DONE (last)
      failed/<case_id>.txt  traceback of a case that raised (retried on the next run)
      runs/                 simulated runs, shared by the cases that use them
      results.csv, results.parquet   one row per case, rebuilt from cases/
      plots/                each metric against each swept variable

Crash safety
------------
A case runs in a temporary folder (on the worker); its files travel back to
the driver, which writes them into ``cases/.tmp-<case_id>-*`` with the DONE
marker last, flushes them to disk and renames the folder to
``cases/<case_id>`` (atomic). A case counts as finished exactly when
``cases/<case_id>/DONE`` exists, so a sweep killed at any instant (kill -9)
and started again skips the finished cases, discards half-written folders
and runs the rest. The results table is rebuilt from the case folders at the
end, never appended to. Only one driver may use an output folder at a time
(an advisory lock on ``<out>/.lock``).

Optuna studies live in a storage (``sqlite:///<out>/optuna.db`` by default;
``journal:PATH`` for a JournalFileBackend; ``postgresql://...`` to share)
under the case id, so an interrupted study continues: :func:`~trackcal.calib.studies.open_study`
puts trials that a killed process left RUNNING back to WAITING (they re-run
with their trial number), :func:`~trackcal.calib.studies.optimise_remaining` runs only the missing
trials, and :func:`~trackcal.calib.studies.make_sampler` makes every trial's randomness a function
of (seed, trial number) alone. Together they make a study that was killed
and continued end with the same trials as one that ran through (tested).
The helpers live in :mod:`trackcal.calib.studies`; the calibration's global stage
uses them too (``resume=True``), so :func:`~trackcal.sweep.runners.run_calibration_case` continues
an interrupted case's studies to the trials, and rows, of an uninterrupted
run (tests/unit/test_calib_studies.py, tests/integration/test_sweep_calibration_resume.py).

Beyond one machine
------------------
``scheduler="tcp://host:8786"`` submits the cases to a Dask distributed
cluster (extra ``dask``); the case files come back to the driver, so only
the run folders need to be visible to the workers. With a PostgreSQL
storage (extra ``postgres``) several sweeps on several machines can search
the same studies together (``shared_studies=True``): each case's study then
stops when it holds ``trials`` finished trials, whoever ran them (for runners
built on :func:`~trackcal.calib.studies.open_study` and :func:`~trackcal.calib.studies.optimise_remaining`, such as
:func:`~trackcal.sweep.runners.synthetic_case_runner` and :func:`~trackcal.sweep.runners.run_calibration_case`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shutil
import socket
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import tqdm
import yaml

from trackcal import __version__
from trackcal.errors import ConfigError
from trackcal.io.atomic import atomic_write_bytes, atomic_write_text
from trackcal.sweep.experiments import load_experiment
from trackcal.sweep.schema import Experiment
from trackcal.report.sweep_figures import write_summary_plots
from trackcal.sweep.expand import Case, expand_cases, swept_axes
from trackcal.sweep.runners import DEFAULT_RUNNER, resolve_runner, runner_import_path, write_case_parameters
from trackcal.sweep.executor import quiet_optuna, run_in_pool, run_on_dask
from trackcal.sweep.storage import check_storage, redact_url, resolve_storage_url
from trackcal.sweep.table import DONE_MARKER, build_table, check_result, metric_columns, read_done, write_results

__all__ = ["execute_case", "SweepResult", "run_sweep"]


_RESERVED_FILES = ("config.yaml", "result.json", DONE_MARKER)


def execute_case(job: dict[str, Any], runner: str = DEFAULT_RUNNER) -> dict[str, Any]:
    """Run one case on this worker: the function the pool or the cluster executes.

    The runner writes into a fresh temporary folder; its files (bytes) come
    back in the outcome, so the worker needs no access to the output folder.
    Exceptions of the runner are caught and returned as text.

    Returns
    -------
    dict
        ``case_id``, ``ok``, ``result`` (checked), ``files`` (relative path
        -> bytes), ``wall_time_s``, ``host``, ``pid``, ``error`` (traceback
        text, when not ok).
    """
    quiet_optuna()
    started = time.perf_counter()
    outcome: dict[str, Any] = {"case_id": job["case_id"], "host": socket.gethostname(), "pid": os.getpid()}
    workdir = Path(tempfile.mkdtemp(prefix=f"trackcal-case-{job['case_id']}-"))
    try:
        function = resolve_runner(runner)
        result = check_result(function({**job, "workdir": str(workdir)}))
        files = {}
        for path in sorted(workdir.rglob("*")):
            if path.is_file():
                relative = path.relative_to(workdir).as_posix()
                if relative in _RESERVED_FILES:
                    raise ValueError(f"the case runner wrote {relative!r}, which the sweep reserves for itself")
                files[relative] = path.read_bytes()
        outcome.update(ok=True, result=result, files=files)
    except Exception:  # noqa: BLE001 - a failed case is recorded, the sweep goes on
        outcome.update(ok=False, error=traceback.format_exc())
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    outcome["wall_time_s"] = time.perf_counter() - started
    return outcome


@dataclasses.dataclass
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    out_dir
        The output folder.
    cases
        All cases of the experiment.
    table
        The results table (pandas DataFrame, one row per finished case).
    ran
        Ids of the cases run by this call.
    skipped
        Ids of the cases already finished before this call.
    failed
        Case id -> first line of the error, for cases that failed now.
    wall_time_s
        Duration of the call [s].
    results_csv, results_parquet
        Paths of the table (parquet None without pyarrow).
    plots
        PNG files written.
    storage
        The Optuna storage URL used (None: in memory).
    """

    out_dir: Path
    cases: list[Case]
    table: Any
    ran: list[str]
    skipped: list[str]
    failed: dict[str, str]
    wall_time_s: float
    results_csv: Path
    results_parquet: Path | None
    plots: list[Path]
    storage: str | None

    @property
    def complete(self) -> bool:
        """Whether every case is finished."""
        return len(self.table) == len(self.cases)


@contextlib.contextmanager
def _lock(out_dir: Path) -> Iterator[None]:
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no lock
        yield
        return
    handle = open(out_dir / ".lock", "a+", encoding="utf-8")  # noqa: SIM115 - held for the whole sweep
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ConfigError(
                f"{out_dir}: another sweep is running in this folder; wait for it or use another --out"
            ) from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"{os.getpid()} {socket.gethostname()}\n")
        handle.flush()
        yield
    finally:
        handle.close()  # releases the lock


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        descriptor = os.open(path, os.O_RDONLY)
        try:
            os.fsync(descriptor)
        finally:
            os.close(descriptor)


def _write_synced(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as stream:
        stream.write(data)
        stream.flush()
        os.fsync(stream.fileno())


def _config_yaml(case: Case, experiment_name: str) -> str:
    document = {"name": f"{experiment_name}.{case.case_id}", **case.config}
    header = (
        f"# Resolved configuration of case {case.case_id} (case {case.index}) of experiment "
        f"{experiment_name!r}, written by trackcal {__version__}.\n"
        f"# Run this case alone: trackcal sweep <this file>\n"
    )
    return header + yaml.safe_dump(document, sort_keys=False, allow_unicode=True)


def _commit_case(out_dir: Path, case: Case, outcome: dict[str, Any], experiment_name: str, runner: str) -> None:
    """Move a finished case into ``cases/<case_id>`` atomically, DONE last."""
    cases_dir = out_dir / "cases"
    staging = Path(tempfile.mkdtemp(dir=cases_dir, prefix=f".tmp-{case.case_id}-"))
    try:
        files = dict(outcome["files"])
        if "parameters.yaml" not in files:
            write_case_parameters(
                staging / "parameters.yaml",
                outcome["result"]["parameters"],
                {"case_id": case.case_id, "experiment": experiment_name, "seed": case.seed},
            )
        for relative, data in files.items():
            target = (staging / relative).resolve()
            if staging.resolve() not in target.parents:
                raise ValueError(f"case file {relative!r} points outside the case folder")
            _write_synced(target, data)
        _write_synced(staging / "config.yaml", _config_yaml(case, experiment_name).encode("utf-8"))
        stored = {
            "case_id": case.case_id,
            "result": outcome["result"],
            "wall_time_s": outcome["wall_time_s"],
            "runner": runner,
            "host": outcome.get("host"),
            "pid": outcome.get("pid"),
            "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "trackcal_version": __version__,
        }
        _write_synced(staging / "result.json", json.dumps(stored, indent=1, allow_nan=True).encode("utf-8"))
        _write_synced(staging / DONE_MARKER, f"{stored['finished']}\n".encode())
        _fsync_dir(staging)
        final = cases_dir / case.case_id
        if final.exists():  # an unfinished leftover (cleaned at start; be safe)
            shutil.rmtree(final)
        os.rename(staging, final)
        _fsync_dir(cases_dir)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    with contextlib.suppress(FileNotFoundError):
        (out_dir / "failed" / f"{case.case_id}.txt").unlink()


def _record_failure(out_dir: Path, case: Case, error: str) -> None:
    (out_dir / "failed").mkdir(exist_ok=True)
    atomic_write_text(out_dir / "failed" / f"{case.case_id}.txt", f"case {case.index} ({case.case_id})\n{error}")


def _clean_unfinished(cases_dir: Path) -> None:
    """Remove temporary and unfinished case folders (a killed sweep's leftovers)."""
    for path in cases_dir.iterdir():
        if path.is_dir() and (path.name.startswith(".tmp-") or not (path / DONE_MARKER).is_file()):
            shutil.rmtree(path, ignore_errors=True)


def _manifest(experiment: Experiment, cases: Sequence[Case], runner: str, storage: str | None) -> str:
    document = {
        "experiment": experiment.name,
        "source": str(experiment.source) if experiment.source else None,
        "runner": runner,
        "storage": redact_url(storage) if storage else None,
        "axes": swept_axes(cases),
        "seeds": experiment.seed_list(),
        "cases": [{"index": c.index, "case_id": c.case_id, "seed": c.seed, "axes": c.axes} for c in cases],
        "trackcal_version": __version__,
    }
    return json.dumps(document, indent=1)


def _check_runner_matches(out_dir: Path, runner: str) -> None:
    manifest = out_dir / "sweep.json"
    if not manifest.is_file():
        return
    try:
        previous = json.loads(manifest.read_text(encoding="utf-8")).get("runner")
    except (OSError, ValueError):
        return
    if previous and previous != runner:
        raise ConfigError(
            f"{out_dir} holds cases of the runner {previous}, not {runner}; use another --out (or remove the folder)"
        )


def run_sweep(
    experiment: Experiment | str | Path,
    out_dir: str | Path | None = None,
    *,
    jobs: int = 1,
    scheduler: str | None = None,
    storage: str | None = None,
    runner: str | Callable[[dict[str, Any]], dict[str, Any]] | None = None,
    shared_studies: bool = False,
    progress: bool = True,
    plots: bool | None = None,
) -> SweepResult:
    """Run (or continue) a sweep.

    Parameters
    ----------
    experiment
        The experiment, or the path of its file.
    out_dir
        Output folder; default ``out/sweeps/<name>``.
    jobs
        Parallel worker processes (1: in this process). With ``scheduler``
        ``"local"``, the number of Dask workers.
    scheduler
        Address of a Dask scheduler (``tcp://host:8786``), or ``"local"``
        for a LocalCluster of ``jobs`` worker processes; None: process pool.
    storage
        Optuna storage (see :func:`resolve_storage_url`); default
        ``sqlite:///<out>/optuna.db``.
    runner
        Case runner, ``"module:function"`` or a module-level function;
        default :func:`run_calibration_case`.
    shared_studies
        Other sweeps (machines) search the same studies in the same
        (PostgreSQL) storage at the same time.
    progress
        Show a progress bar (tqdm, on stderr).
    plots
        Write the summary plots; default: the experiment's ``plots.enabled``.

    Returns
    -------
    SweepResult
    """
    started = time.perf_counter()
    if not isinstance(experiment, Experiment):
        experiment = load_experiment(experiment)
    if jobs < 1:
        raise ConfigError(f"jobs must be >= 1, got {jobs}")
    cases = expand_cases(experiment)
    out_dir = Path(out_dir if out_dir is not None else Path("out") / "sweeps" / experiment.name).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    runner_spec = runner_import_path(runner)
    storage_url = resolve_storage_url(storage, out_dir)
    with _lock(out_dir):
        pending, skipped = _prepare_folder(out_dir, experiment, cases, runner_spec, storage_url)
        jobs_list = [_job(case, out_dir, storage_url, shared_studies) for case in pending]
        try:
            ran, failed = _run_jobs(
                out_dir, experiment, cases, jobs_list, runner_spec, jobs, scheduler, progress, done=len(skipped)
            )
        finally:  # also after an interruption: the table of the cases finished so far
            table = build_table(out_dir, cases)
            results_csv, results_parquet = write_results(table, out_dir)
        written: list[Path] = []
        if (experiment.plots.enabled if plots is None else plots) and len(table):
            metrics = metric_columns(table, experiment.plots.metrics)
            axes = [axis for axis in swept_axes(cases) if axis not in experiment.plots.pool]
            written = write_summary_plots(table, axes, metrics, out_dir / "plots")
    return SweepResult(
        out_dir=out_dir,
        cases=cases,
        table=table,
        ran=ran,
        skipped=skipped,
        failed=failed,
        wall_time_s=time.perf_counter() - started,
        results_csv=results_csv,
        results_parquet=results_parquet,
        plots=written,
        storage=storage_url,
    )


def _prepare_folder(
    out_dir: Path, experiment: Experiment, cases: list[Case], runner_spec: str, storage_url: str | None
) -> tuple[list[Case], list[str]]:
    """Check and tidy the output folder, record what is expanded; the cases still to run and the ids of those done."""
    _check_runner_matches(out_dir, runner_spec)
    cases_dir = out_dir / "cases"
    cases_dir.mkdir(exist_ok=True)
    _clean_unfinished(cases_dir)
    atomic_write_text(out_dir / "sweep.json", _manifest(experiment, cases, runner_spec, storage_url))
    if experiment.source is not None and experiment.source.is_file():
        atomic_write_bytes(out_dir / "experiment.yaml", experiment.source.read_bytes())
    done = {case.case_id for case in cases if read_done(cases_dir / case.case_id) is not None}
    pending = [case for case in cases if case.case_id not in done]
    if pending:
        check_storage(storage_url)
    (out_dir / "runs").mkdir(exist_ok=True)
    return pending, [case.case_id for case in cases if case.case_id in done]


def _job(case: Case, out_dir: Path, storage_url: str | None, shared_studies: bool) -> dict[str, Any]:
    """What a worker gets for one case (plain types, picklable;
    see :func:`trackcal.sweep.runners.run_calibration_case`)."""
    return {
        "case_id": case.case_id,
        "config": case.config,
        "storage": storage_url,
        "study_name": case.case_id,
        "shared_study": bool(shared_studies),
        "cache_dir": str(out_dir / "runs"),
    }


def _run_jobs(
    out_dir: Path,
    experiment: Experiment,
    cases: list[Case],
    jobs_list: list[dict[str, Any]],
    runner_spec: str,
    jobs: int,
    scheduler: str | None,
    progress: bool,
    *,
    done: int,
) -> tuple[list[str], dict[str, str]]:
    """Run the jobs here, in a process pool or on Dask, committing each case as it finishes; the ids run and failed."""
    by_id = {case.case_id: case for case in cases}
    ran: list[str] = []
    failed: dict[str, str] = {}
    bar = tqdm.tqdm(
        total=len(cases), initial=done, desc=experiment.name, unit="case", disable=not progress, file=sys.stderr
    )

    def finished(outcome: dict[str, Any]) -> None:
        case = by_id[outcome["case_id"]]
        if outcome["ok"]:
            _commit_case(out_dir, case, outcome, experiment.name, runner_spec)
            ran.append(case.case_id)
        else:
            _record_failure(out_dir, case, outcome["error"])
            failed[case.case_id] = outcome["error"].strip().splitlines()[-1]
        bar.update(1)
        bar.set_postfix_str(f"{len(failed)} failed" if failed else "", refresh=False)

    try:
        if not jobs_list:
            pass
        elif scheduler is not None:
            run_on_dask(
                execute_case,
                jobs_list,
                scheduler,
                jobs,
                finished,
                _failed_case,
                arguments=(runner_spec,),
                key=lambda job: f"trackcal-case-{job['case_id']}",
            )
        elif jobs == 1:
            for job in jobs_list:
                finished(execute_case(job, runner_spec))
        else:
            run_in_pool(
                execute_case,
                jobs_list,
                jobs,
                finished,
                _failed_case,
                arguments=(runner_spec,),
                preload=("trackcal.sweep.driver", runner_spec.partition(":")[0]),
                what="sweep",
            )
    finally:
        bar.close()
    return ran, failed


def _failed_case(job: dict[str, Any], message: str) -> dict[str, Any]:
    """The outcome of a case whose worker died or whose task failed on the cluster."""
    return {"case_id": job["case_id"], "ok": False, "error": message, "wall_time_s": float("nan")}
