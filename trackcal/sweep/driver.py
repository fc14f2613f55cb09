"""Sweeps: expand an experiment into cases and run them, resumably, locally or on a cluster.

A sweep turns an :class:`trackcal.sweep.experiments.Experiment` into cases
(:func:`expand_cases`), runs each case through a *case runner* (a function
``runner(case: dict) -> dict``, see :func:`run_calibration_case` for the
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
under the case id, so an interrupted study continues: :func:`open_study`
puts trials that a killed process left RUNNING back to WAITING (they re-run
with their trial number), :func:`optimize_remaining` runs only the missing
trials, and :func:`make_sampler` makes every trial's randomness a function
of (seed, trial number) alone. Together they make a study that was killed
and continued end with the same trials as one that ran through (tested).
The helpers live in :mod:`trackcal.calib.studies`; the calibration's global stage
uses them too (``resume=True``), so :func:`run_calibration_case` continues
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
built on :func:`open_study` and :func:`optimize_remaining`, such as
:func:`synthetic_case_runner` and :func:`run_calibration_case`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import fnmatch
import hashlib
import importlib
import json
import math
import multiprocessing
import os
import re
import shutil
import socket
import sys
import tempfile
import threading
import time
import traceback
import warnings
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from itertools import product
from pathlib import Path
from typing import Any

import yaml

from trackcal.calib import studies as _studies
from trackcal.calib.studies import optimize_remaining
from trackcal import __version__
from trackcal.io.atomic import atomic_write_bytes, atomic_write_text
from trackcal.model.names import did_you_mean
from trackcal.errors import ConfigError, TrackcalError
from trackcal.sweep.experiments import (
    Experiment,
    dump_case,
    format_validation_error,
    get_dotted,
    load_experiment,
    set_dotted,
)

__all__ = [
    "DEFAULT_RUNNER",
    "SYNTHETIC_RUNNER",
    "Case",
    "SweepResult",
    "case_id_of",
    "expand_cases",
    "run_sweep",
    "execute_case",
    "build_table",
    "write_results",
    "write_summary_plots",
    "plot_metric",
    "resolve_storage_url",
    "optuna_storage",
    "make_sampler",
    "open_study",
    "study_session",
    "optimize_remaining",
    "run_calibration_case",
    "simulated_run_folder",
    "synthetic_case_runner",
]

DEFAULT_RUNNER = "trackcal.sweep.driver:run_calibration_case"
SYNTHETIC_RUNNER = "trackcal.sweep.driver:synthetic_case_runner"
DONE_MARKER = "DONE"
_RESERVED_FILES = ("config.yaml", "result.json", DONE_MARKER)
_RESULT_KEYS = ("parameters", "calibration_cost", "metrics", "extra")
_REQUIRED_RESULT_KEYS = ("parameters", "calibration_cost", "metrics")
_ID_LENGTH = 12


# ---------------------------------------------------------------------------
# Expansion
# ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Case:
    """One case of a sweep.

    Attributes
    ----------
    index
        Position in the expansion (0-based).
    case_id
        12 hexadecimal digits of the SHA-256 of the resolved config
        (:func:`case_id_of`); also the Optuna study name.
    config
        The resolved config (JSON types; validated as
        :class:`trackcal.sweep.experiments.CaseConfig`).
    axes
        Swept variable -> its value in this case: a grid key's value, the
        value of a one-key zip, or a label (``"method=optuna, sampler=tpe"``)
        for the rows of a multi-key ``zip`` (axis ``zip``) and for the
        explicit ``cases`` (axis ``case``).
    seed
        The case's seed.
    """

    index: int
    case_id: str
    config: dict[str, Any]
    axes: dict[str, Any]
    seed: int


def case_id_of(config: dict[str, Any]) -> str:
    """Deterministic id of a resolved case config: SHA-256 of its canonical JSON, 12 hex digits.

    Key order does not matter; every value does (the experiment's name and
    description do not enter: they are not part of a case).
    """
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    return hashlib.sha256(text.encode("ascii")).hexdigest()[:_ID_LENGTH]


def _label(overrides: dict[str, Any]) -> str:
    return ", ".join(f"{key}={_scalar_text(value)}" for key, value in overrides.items())


def _scalar_text(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, dict)):
        return json.dumps(value, separators=(",", ":"))
    return str(value)


def expand_cases(experiment: Experiment | str | Path) -> list[Case]:
    """The cases of an experiment, each validated: grid x zip x cases x seeds.

    Order: the grid product (keys in file order, the last fastest), then the
    zip rows, then the explicit cases, with the seeds innermost.

    Raises
    ------
    ConfigError
        Listing every case that is invalid (which case, which key, why), or
        two cases that resolve to the same config.
    """
    from pydantic import ValidationError

    from trackcal.sweep.experiments import CaseConfig

    if not isinstance(experiment, Experiment):
        experiment = load_experiment(experiment)
    base = experiment.base_case()
    sweep = experiment.sweep
    blocks: list[list[tuple[dict[str, Any], dict[str, Any]]]] = []  # each: list of (overrides, axes)
    if sweep is not None:
        if sweep.grid:
            keys = list(sweep.grid)
            rows = []
            for values in product(*(sweep.grid[key] for key in keys)):
                overrides = dict(zip(keys, values))
                rows.append((overrides, {key: None for key in keys}))  # axes filled after validation
            blocks.append(rows)
        if sweep.zip:
            keys = list(sweep.zip)
            length = len(next(iter(sweep.zip.values())))
            rows = []
            for position in range(length):
                overrides = {key: sweep.zip[key][position] for key in keys}
                axes = {keys[0]: None} if len(keys) == 1 else {"zip": _label(overrides)}
                rows.append((overrides, axes))
            blocks.append(rows)
        if sweep.cases:
            blocks.append([(dict(case), {"case": _label(case)}) for case in sweep.cases])
    combinations = list(product(*blocks)) if blocks else [()]
    seeds = experiment.seed_list()
    context = {"base_dir": experiment.base_dir}
    where = str(experiment.source) if experiment.source else experiment.name
    problems: list[str] = []
    cases: list[Case] = []
    seen: dict[str, int] = {}
    index = -1
    for combination in combinations:
        overrides: dict[str, Any] = {}
        axes: dict[str, Any] = {}
        for block_overrides, block_axes in combination:
            overrides.update(block_overrides)
            axes.update(block_axes)
        replicate_seeds = seeds if "seed" not in overrides else [None]
        for seed in replicate_seeds:
            index += 1
            data = dict(base)
            if seed is not None:
                data["seed"] = seed
            for key, value in overrides.items():
                data = set_dotted(data, key, value)
            label = f"case {index}" + (f" ({_label(overrides)}, seed={seed})" if overrides else f" (seed={seed})")
            try:
                config = dump_case(CaseConfig.model_validate(data, context=context))
            except ValidationError as error:
                problems += [f"{label}: {line}" for line in format_validation_error(error, CaseConfig)]
                continue
            case_id = case_id_of(config)
            if case_id in seen:
                problems.append(f"{label} is the same case as case {seen[case_id]} (identical resolved config)")
                continue
            seen[case_id] = index
            resolved_axes = {
                axis: (get_dotted(config, axis) if value is None else value) for axis, value in axes.items() if axis != "seed"
            }
            cases.append(Case(index=index, case_id=case_id, config=config, axes=resolved_axes, seed=config["seed"]))
    if problems:
        shown = problems[:25] + ([f"... and {len(problems) - 25} more"] if len(problems) > 25 else [])
        listing = "\n".join(f"  - {line}" for line in shown)
        raise ConfigError(f"{where}: {len(problems)} invalid case{'s' if len(problems) != 1 else ''}:\n{listing}")
    return cases


def swept_axes(cases: Sequence[Case]) -> list[str]:
    """Names of the swept variables (without ``seed``), in expansion order."""
    names: list[str] = []
    for case in cases:
        names += [axis for axis in case.axes if axis not in names]
    return names


# ---------------------------------------------------------------------------
# Storage (Optuna)
# ---------------------------------------------------------------------------


def resolve_storage_url(storage: str | None, out_dir: str | Path) -> str | None:
    """The Optuna storage URL a sweep uses.

    Parameters
    ----------
    storage
        None: ``sqlite:///<out>/optuna.db``. ``"memory"``: no storage
        (studies do not survive the process). ``journal:PATH``: an Optuna
        JournalFileBackend file. Otherwise a SQLAlchemy URL
        (``sqlite:///file.db``, ``postgresql://user:password@host:5432/db``).
        Relative file paths are made absolute (workers may run elsewhere).
    out_dir
        The sweep's output folder.
    """
    out_dir = Path(out_dir).resolve()
    if storage is None:
        return f"sqlite:///{out_dir / 'optuna.db'}"
    if storage in ("memory", "none", ""):
        return None
    if storage.startswith("journal:"):
        path = storage[len("journal:") :]
        path = path[2:] if path.startswith("//") else path
        return f"journal:{Path(path).expanduser().resolve()}"
    if storage.startswith("sqlite:///") and not storage.startswith("sqlite:////") and storage != "sqlite:///:memory:":
        return f"sqlite:///{Path(storage[len('sqlite:///'):]).expanduser().resolve()}"
    if "://" not in storage:
        raise ConfigError(
            f"storage {storage!r} is not a URL: give sqlite:///FILE, journal:FILE, postgresql://... or memory"
        )
    return storage


def _redact(url: str | None) -> str:
    if url is None:
        return "memory (studies do not resume)"
    return re.sub(r"(://[^:/@]+):[^@]*@", r"\1:***@", url)


def _require(module: str, extra: str, what: str) -> Any:
    try:
        return importlib.import_module(module)
    except ImportError as error:
        raise ConfigError(
            f"{what} needs the optional dependency {module!r} ({error}); install it with "
            f"pip install 'trackcal[{extra}]'"
        ) from None


def optuna_storage(url: str | None, *, shared: bool = False) -> Any:
    """Open an Optuna storage from a URL of :func:`resolve_storage_url`.

    SQLite gets a write-ahead log and a 60 s lock timeout (several processes
    write to one file; WAL halves the time per trial, measured). PostgreSQL
    and other servers need the extra ``postgres``; PostgreSQL sessions run
    with ``synchronous_commit=off`` (a server crash may lose the last
    trials, which are then run again; it cannot corrupt the study). With ``shared=True`` an
    RDB storage records heartbeats, so that trials of a worker that died are
    failed and re-queued (same parameters) by the surviving workers.

    Returns
    -------
    optuna.storages.BaseStorage or None
        None means in memory.
    """
    import optuna

    if url is None:
        return None
    if url.startswith("journal:"):
        from optuna.storages.journal import JournalFileBackend, JournalStorage

        path = Path(url[len("journal:") :])
        path.parent.mkdir(parents=True, exist_ok=True)
        return JournalStorage(JournalFileBackend(str(path)))
    _require("sqlalchemy", "postgres", f"the storage {_redact(url)}")
    url = _with_postgres_driver(url)
    if url.startswith("sqlite:"):
        import sqlalchemy

        storage = optuna.storages.RDBStorage(url, engine_kwargs={"connect_args": {"timeout": 60}})

        @sqlalchemy.event.listens_for(storage.engine, "connect")
        def _pragmas(connection: Any, _record: Any) -> None:
            cursor = connection.cursor()
            cursor.execute("PRAGMA journal_mode=WAL")
            cursor.execute("PRAGMA synchronous=NORMAL")
            cursor.close()

        storage.engine.dispose()  # pooled connections predate the pragmas
        return storage
    engine_kwargs: dict[str, Any] = {"pool_pre_ping": True}
    if url.startswith("postgresql+"):
        # An Optuna storage commits many small transactions per trial; not waiting
        # for each to reach the disk makes a trial 2.7x faster (136 -> 50 ms,
        # measured). A server crash may then lose the last trials, never corrupt.
        engine_kwargs["connect_args"] = {"options": "-c synchronous_commit=off"}
    kwargs: dict[str, Any] = {"engine_kwargs": engine_kwargs}
    if shared:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            if hasattr(optuna.storages, "RetryHeartbeatStaleTrialCallback"):  # Optuna >= 4.9
                kwargs["heartbeat_stale_trial_callback"] = optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=3)
            else:  # pragma: no cover - older Optuna
                kwargs["failed_trial_callback"] = optuna.storages.RetryFailedTrialCallback(max_retry=3)
            return optuna.storages.RDBStorage(url, heartbeat_interval=10, grace_period=40, **kwargs)
    return optuna.storages.RDBStorage(url, **kwargs)


def _with_postgres_driver(url: str) -> str:
    """Name the installed PostgreSQL driver in the URL.

    SQLAlchemy 2.1 maps a plain ``postgresql://`` to psycopg 3, while the
    extra ``postgres`` installs psycopg2: use whichever is there.
    """
    scheme, separator, rest = url.partition("://")
    if scheme not in ("postgresql", "postgres") or not separator:
        return url
    try:
        importlib.import_module("psycopg")
        driver = "psycopg"
    except ImportError:
        _require("psycopg2", "postgres", f"the storage {_redact(url)}")
        driver = "psycopg2"
    return f"postgresql+{driver}://{rest}"


def _dispose(storage: Any) -> None:
    """Close the connections of an RDB storage (also behind Optuna's cache wrapper)."""
    backend = getattr(storage, "_backend", storage)
    engine = getattr(backend, "engine", None)
    if engine is not None:
        engine.dispose()


def _check_storage(url: str | None) -> None:
    """Open the storage once in the driver: creates the schema, and fails early and clearly."""
    if url is None:
        return
    try:
        storage = optuna_storage(url)
    except TrackcalError:
        raise
    except Exception as error:  # noqa: BLE001 - any driver/connection failure, reported in one line
        raise ConfigError(f"cannot open the Optuna storage {_redact(url)}: {type(error).__name__}: {error}") from None
    _dispose(storage)


def make_sampler(kind: str, seed: int) -> Any:
    """:func:`trackcal.calib.studies.make_sampler` (a trial-seeded sampler) with a :class:`ConfigError` for an unknown kind."""
    try:
        return _studies.make_sampler(kind, seed)
    except ValueError as error:  # the sampler named in the experiment file
        raise ConfigError(str(error)) from None


def open_study(
    storage: Any,
    study_name: str,
    *,
    sampler: Any,
    direction: str = "minimize",
    shared: bool = False,
) -> Any:
    """:func:`trackcal.calib.studies.open_study` that also takes a URL of :func:`resolve_storage_url`.

    Parameters
    ----------
    storage
        A storage of :func:`optuna_storage`, a URL (``journal:PATH`` too), or None (in memory).
    study_name
        Study name (a sweep uses the case id).
    sampler
        The sampler (:func:`make_sampler`).
    direction
        ``"minimize"`` or ``"maximize"``.
    shared
        Whether other processes may be working on this study right now
        (see :func:`trackcal.calib.studies.open_study`).
    """
    if isinstance(storage, str):
        storage = optuna_storage(storage, shared=shared)
    return _studies.open_study(storage, study_name, sampler=sampler, direction=direction, shared=shared)


@contextlib.contextmanager
def study_session(
    storage_url: str | None,
    study_name: str,
    *,
    sampler: Any,
    direction: str = "minimize",
    shared: bool = False,
) -> Iterator[Any]:
    """:func:`open_study` on a URL, closing the storage's connections afterwards."""
    storage = optuna_storage(storage_url, shared=shared)
    try:
        yield open_study(storage, study_name, sampler=sampler, direction=direction, shared=shared)
    finally:
        if storage is not None:
            _dispose(storage)


# ---------------------------------------------------------------------------
# Case runners
# ---------------------------------------------------------------------------


def run_calibration_case(resolved_case: dict[str, Any]) -> dict[str, Any]:
    """Calibrate and validate one case: the sweep's default case runner.

    Parameters
    ----------
    resolved_case
        What the sweep hands every runner (plain JSON types, picklable):

        ``case_id``
            12 hex digits; the Optuna study name is ``study_name``.
        ``config``
            The resolved :class:`trackcal.sweep.experiments.CaseConfig` as a dict:
            ``runs`` (name -> ``{"line": ...}`` | ``{"path": absolute}`` |
            ``{"simulate": {"base", "config", "seed", "overrides"}}``),
            ``rails``, ``calibration`` (``run``, ``start_m``, ``length_m``),
            ``validation`` (``runs``, ``start_m``, ``end_m``,
            ``allow_overlap``), ``method``, ``sampler``, ``trials``,
            ``seed``, ``parameters`` (``free``, ``frozen``), ``priors``
            (name -> ``mean``, ``sd``, ``relative_sd``, ``min``, ``max``),
            ``model`` (``variant``, ``smoothing_width_rad_per_m``).
        ``workdir``
            An empty folder for the case's files; everything written there
            ends up in ``cases/<case_id>/`` (not ``config.yaml``,
            ``result.json`` or ``DONE``, which the sweep writes).
        ``storage``
            Optuna storage URL (``sqlite:///...``, ``journal:PATH``,
            ``postgresql://...``) or None (in memory).
        ``study_name``
            The case id.
        ``shared_study``
            True when other workers may search the same study at once.
        ``cache_dir``
            A folder shared by the cases of the sweep, for simulated runs
            (write to a temporary name, then ``os.replace``), or None.

    Returns
    -------
    dict
        ``parameters``: rail -> parameter name -> calibrated value (units in
        the names); ``calibration_cost``: rail -> objective at the optimum
        (or one float); ``metrics``: validation metrics, nested mappings of
        numbers (``{rail: {"rmse_d1_mm": ...}}`` for one validation run,
        ``{run: {rail: {...}}}`` for several); optional ``extra``: other
        scalars for the table (``{"trials": 200}``). Every leaf becomes a
        column: ``param.<rail>.<name>``, ``cost.<rail>``,
        ``metric.<...>``, ``extra.<...>``.

    What it does
    ------------
    1. Resolves each run it needs: ``line`` -> the shipped line's run folder
       (``data/lines/<name>/run``); ``path`` -> as is; ``simulate`` ->
       :func:`simulated_run_folder` (simulated once into ``cache_dir``).
    2. Builds one :class:`trackcal.calib.problem.CalibrationProblem` per rail on the
       stretch (:func:`trackcal.workflows.calibrate.build_problems`, as
       ``trackcal calibrate`` does), with the variant, free and frozen
       parameters, bounds and priors of the config (:func:`_problem_options`).
    3. Calibrates (:func:`trackcal.calib.optimise.calibrate`) with the method,
       sampler, trials, seed, and the storage, studies ``<case_id>-<rail>``,
       with ``resume=True``: the global stage continues the studies an
       interrupted attempt left (:func:`trackcal.calib.studies.open_study`, the
       trial-seeded :func:`trackcal.calib.studies.make_sampler`,
       :func:`trackcal.calib.studies.optimize_remaining`), so a case killed and
       resumed ends with the trials, hence the local starts and the row, of
       an uninterrupted one. With ``shared_study`` several workers search
       the same studies until they hold ``trials`` trials together.
    4. Writes ``workdir/parameters.yaml`` (:func:`trackcal.io.paramfile.save_parameters`
       of :func:`trackcal.io.paramfile.from_calibration`, with the case id).
    5. Processes each run of ``validation.runs`` with the calibrated
       parameters (:func:`trackcal.workflows.process.process_run`) and compares each
       rail with its trolley over [``start_m``, ``end_m``]
       (:func:`trackcal.validation.comparison.compare_profiles`); writes
       ``workdir/metrics.json``.
    6. Returns ``parameters`` (rail -> every calibrated value),
       ``calibration_cost`` (rail -> objective [mm^2]), ``metrics`` (rail ->
       ``rmse_<band>_mm``, ``r_<band>``, ``max_error_<band>_mm`` for the
       bands raw, d1, d2, d3, d1d2, ``lag_d1d2_m``, ``sd_ratio_d1d2``,
       ``bias_mm``, ``t_test_p``, ``t_test_p_effective``, and, on the
       calibration run, ``model_misfit_rms_mm`` and its value with the
       starting parameters ``model_misfit_rms_mm_start``; nested under the
       run's name when several runs are validated) and ``extra`` (rail ->
       ``misfit_rms_mm`` on the stretch, ``evaluations``, ``gradient_norm``).
    """
    from trackcal.calib.optimise import DEFAULT_TRIALS, calibrate
    from trackcal.io.atomic import run_sha256
    from trackcal.workflows.calibrate import build_problems
    from trackcal.io.paramfile import from_calibration, save_parameters
    from trackcal.workflows.process import process_run
    from trackcal.io.run_reader import read_run

    case = resolved_case
    config = case["config"]
    workdir = Path(case["workdir"])
    rails = tuple(config["rails"])
    calibration = config["calibration"]
    stretch = (float(calibration["start_m"]), float(calibration["start_m"]) + float(calibration["length_m"]))
    window = (float(config["validation"]["start_m"]), float(config["validation"]["end_m"]))
    cache_dir = case.get("cache_dir")
    folders = {
        name: _run_folder(config["runs"][name], cache_dir)
        for name in dict.fromkeys([calibration["run"], *config["validation"]["runs"]])
    }
    runs = {name: read_run(folder, require_trolley=True) for name, folder in folders.items()}
    calibration_run = runs[calibration["run"]]
    try:
        problems, _notes = build_problems(calibration_run, rails, stretch, **_problem_options(config, calibration_run))
    except ValueError as error:  # unknown names, bad bounds: one line
        raise ConfigError(str(error)) from None

    shared = bool(case.get("shared_study"))
    storage = optuna_storage(case.get("storage"), shared=shared) if case.get("storage") else None
    try:
        method = config["method"]
        result = calibrate(
            problems,
            method=method,
            trials=DEFAULT_TRIALS[method] if config["trials"] is None else int(config["trials"]),
            seed=int(config["seed"]),
            sampler=config["sampler"],
            storage=storage,
            study_name=case["study_name"] if storage is not None else None,
            resume=True,  # continue the studies an interrupted attempt left (same trials as uninterrupted)
            shared=shared,
        )
    finally:
        if storage is not None:
            _dispose(storage)
    calibration_folder = folders[calibration["run"]]
    parameters = from_calibration(
        result,
        problems,
        run=str(calibration_folder),
        data_sha256=run_sha256(calibration_folder),
        extra={"case_id": case["case_id"], "sweep": True},
    )
    save_parameters(workdir / "parameters.yaml", parameters)

    metrics: dict[str, Any] = {}
    comparisons: dict[str, Any] = {}
    for name, run_data in runs.items():
        if name not in config["validation"]["runs"]:
            continue
        processed = process_run(run_data, _processing_set(parameters, run_data))
        metrics[name], comparisons[name] = {}, {}
        for rail in rails:
            comparison = _compare_window(processed, run_data, rail, window)
            comparisons[name][rail] = comparison.to_json_dict()
            metrics[name][rail] = _comparison_metrics(comparison)
            if name == calibration["run"]:
                problem = problems[rail]
                coordinate = window if problem.options.get("travel_direction", 1) == 1 else (-window[1], -window[0])
                on_window = problem.with_stretch(coordinate)
                metrics[name][rail]["model_misfit_rms_mm"] = float(on_window.values_misfit_rms_mm(result[rail].values))
                metrics[name][rail]["model_misfit_rms_mm_start"] = float(on_window.values_misfit_rms_mm({}))
    (workdir / "metrics.json").write_text(
        json.dumps(_plain({"window_m": list(window), "runs": comparisons}), indent=1, allow_nan=True), encoding="utf-8"
    )
    if len(metrics) == 1:
        metrics = next(iter(metrics.values()))
    return {
        "parameters": {rail: {k: float(v) for k, v in result[rail].values.items()} for rail in rails},
        "calibration_cost": {rail: float(result[rail].cost) for rail in rails},
        "metrics": metrics,
        "extra": {
            rail: {
                "misfit_rms_mm": float(result[rail].misfit_rms_mm),
                "evaluations": int(result[rail].evaluations),
                "gradient_norm": float(result[rail].gradient_norm),
            }
            for rail in rails
        },
    }


def _processing_set(parameters: Any, run_data: Any) -> Any:
    """The parameter set to process a run with: rails not calibrated borrow a calibrated rail's block.

    The processing chain needs a block for every rail of the run; the
    profiles of borrowed rails are computed but not validated.
    """
    import copy as _copy

    rails = {channel.rail for channel in run_data.metadata.accelerometers.channels}
    missing = sorted(rails - set(parameters.rails))
    if not missing:
        return parameters
    filled = _copy.copy(parameters)
    donor = next(iter(parameters.rails.values()))
    filled.rails = {**parameters.rails, **{rail: donor for rail in missing}}
    return filled


def _run_folder(spec: dict[str, Any], cache_dir: str | None) -> Path:
    """The run folder of a resolved run spec (simulating it if needed)."""
    from trackcal.io.shipped import LINES_DIR

    if "line" in spec:
        folder = LINES_DIR / spec["line"] / "run"
        if not (folder / "run.yaml").is_file():
            raise ConfigError(f"line {spec['line']!r}: no run folder at {folder} (regenerate it with trackcal simulate)")
        return folder
    if "path" in spec:
        return Path(spec["path"])
    return simulated_run_folder(spec["simulate"], cache_dir)


def simulated_run_folder(spec: dict[str, Any], cache_dir: str | Path | None) -> Path:
    """Simulate a run once per spec into ``cache_dir/sim-<hash>/run`` and return that folder.

    The hash covers the spec and the bytes of the simulator config, so an
    edited config is simulated anew. Written into a temporary sibling and
    renamed into place; if another process got there first, its folder is
    used and this one discarded.
    """
    from trackcal.io.shipped import LINES_DIR
    from trackcal.simulate import load_config, simulate, write_simulation

    config_path = Path(spec["config"]) if spec.get("config") else LINES_DIR / spec["base"] / "config.yaml"
    digest = hashlib.sha256(json.dumps(spec, sort_keys=True).encode() + b"\n" + config_path.read_bytes()).hexdigest()
    cache = Path(cache_dir) if cache_dir else Path(tempfile.gettempdir()) / "trackcal-runs"
    with contextlib.suppress(OSError):
        cache.mkdir(parents=True, exist_ok=True)
    if not os.access(cache, os.W_OK):  # a worker elsewhere: its own temporary folder
        cache = Path(tempfile.gettempdir()) / "trackcal-runs"
        cache.mkdir(parents=True, exist_ok=True)
    final = cache / f"sim-{digest[:16]}"
    if (final / "run" / "run.yaml").is_file():
        return final / "run"
    config = load_config(config_path, seed=spec.get("seed"), overrides=spec.get("overrides") or None)
    simulation = simulate(config)
    staging = Path(tempfile.mkdtemp(dir=cache, prefix=f".sim-{digest[:16]}-"))
    try:
        write_simulation(simulation, staging / "sim")
        try:
            os.rename(staging / "sim", final)
        except OSError:
            if not (final / "run" / "run.yaml").is_file():
                raise
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return final / "run"


def _problem_options(config: dict[str, Any], run_data: Any) -> dict[str, Any]:
    """Options of :meth:`trackcal.calib.problem.CalibrationProblem.from_arrays` from a resolved case config."""
    from trackcal.calib.parameterisation import Prior as CalibPrior
    from trackcal.calib.variants import DEFAULT_VARIANT, get_variant

    model = config["model"]
    variant_name = model["variant"] or DEFAULT_VARIANT
    variant = get_variant(variant_name)
    options: dict[str, Any] = {"variant": variant_name}
    if model["smoothing_width_rad_per_m"] is not None:
        options["smoothing_width_rad_per_m"] = float(model["smoothing_width_rad_per_m"])
    frozen = config["parameters"]["frozen"]
    free = config["parameters"]["free"]
    if free is not None or frozen:
        options["free"] = [name for name in (free if free is not None else variant.default_free) if name not in frozen]
    initial = {name: float(value) for name, value in frozen.items() if value is not None}
    specs = {spec.name: spec for spec in variant.specs(config["rails"][0], run_data.metadata.vehicle)}
    bounds: dict[str, tuple[float, float]] = {}
    priors: dict[str, Any] = {}
    for name, prior in config["priors"].items():
        spec = specs.get(name)
        if prior["min"] is not None and prior["max"] is not None:
            bounds[name] = (float(prior["min"]), float(prior["max"]))
        if prior["sd"] is None and prior["relative_sd"] is None:
            continue  # uniform: bounds only
        mean = float(prior["mean"]) if prior["mean"] is not None else float(spec.initial if spec else 0.0)
        logarithmic = spec is not None and spec.transform != "identity"
        if prior["relative_sd"] is not None:
            sd = float(prior["relative_sd"]) if logarithmic else float(prior["relative_sd"]) * abs(mean)
        else:
            sd = float(prior["sd"]) / abs(mean) if logarithmic else float(prior["sd"])
        priors[name] = CalibPrior(mean=mean, sd=sd)
    if initial:
        options["initial"] = initial
    if bounds:
        options["bounds"] = bounds
    if priors:
        options["priors"] = priors
    return options


def _compare_window(processed: Any, run_data: Any, rail: str, window: tuple[float, float]) -> Any:
    """Inertial against trolley profile of one rail over the validation window."""
    import numpy as np

    from trackcal.model.positioning import survey_mileposts_from_reference
    from trackcal.validation.comparison import compare_profiles

    grid = np.asarray(processed.milepost_m, dtype=float)
    inertial = processed.z_mm.get(rail)
    if inertial is None:
        raise ValueError(f"the processed run has no {rail} profile")
    trolley = run_data.trolley
    milepost = trolley.milepost_m
    if milepost is None:
        reference = run_data.metadata.reference
        milepost, _ = survey_mileposts_from_reference(trolley.x_m, trolley.y_m, reference.x, reference.y, reference.milepost_m)
    milepost = np.asarray(milepost, dtype=float)
    order = np.argsort(milepost)
    z = np.asarray(trolley.z_left_mm if rail == "left" else trolley.z_right_mm, dtype=float)[order]
    inside = (grid >= window[0]) & (grid <= window[1]) & np.isfinite(inertial)
    inside &= (grid >= milepost[order][0]) & (grid <= milepost[order][-1])
    if inside.sum() < 16:
        raise ValueError(f"the validation window {window[0]:g}-{window[1]:g} m holds no {rail} profile and survey")
    trolley_on_grid = np.interp(grid[inside], milepost[order], z)
    spacing = float(np.median(np.diff(grid)))
    return compare_profiles(grid[inside], np.asarray(inertial)[inside], trolley_on_grid, rail=rail, spacing_m=spacing)


def _comparison_metrics(comparison: Any) -> dict[str, float]:
    metrics: dict[str, float] = {}
    for band, statistics in comparison.agreement.items():
        key = band.lower().replace("+", "")
        metrics[f"rmse_{key}_mm"] = float(statistics.rmse_mm)
        metrics[f"r_{key}"] = float(statistics.pearson_r)
        metrics[f"max_error_{key}_mm"] = float(statistics.max_abs_error_mm)
    combined = comparison.agreement.get("D1+D2")
    if combined is not None:
        metrics["lag_d1d2_m"] = float(combined.lag_m)
        metrics["sd_ratio_d1d2"] = float(combined.sd_ratio)
    raw = comparison.agreement.get("raw")
    if raw is not None:
        metrics["bias_mm"] = float(raw.bias_mm)
    metrics["t_test_p"] = float(comparison.mean_test.p_value)
    metrics["t_test_p_effective"] = float(comparison.mean_test.p_value_effective)
    return metrics


_SYNTHETIC_PARAMETERS = ("gain_1", "gain_2", "gain_3")


def synthetic_case_runner(case: dict[str, Any]) -> dict[str, Any]:
    """A stand-in case runner: a seeded Optuna study of a quadratic, no data needed.

    For tests and for trying the sweep machinery (storages, clusters,
    resumption) without calibration data. Per rail it "calibrates" the gains
    ``gain_1..3`` towards the paper's Table 2 values of that rail by
    minimising ``sum (x - x_table2)^2 + 1 / length_m`` (the constant mimics a
    misfit floor that falls with the stretch length) with the case's
    sampler, trials and seed in the case's storage and study; method
    ``casadi`` or ``hybrid`` then polishes with a local optimiser
    (L-BFGS-B) from the start (``casadi``) or the best trial (``hybrid``).
    Metrics: ``parameter_rms_error`` (RMS of x - x_table2) and a mock
    ``rmse_mm``. The result is a deterministic function of the config:
    identical rows for identical seeds, interrupted or not.

    The environment variable ``TRACKCAL_SYNTHETIC_TRIAL_DELAY_S`` adds a
    sleep per trial (to interrupt sweeps in tests).
    """
    import numpy as np
    import optuna
    from scipy.optimize import minimize

    config = case["config"]
    rails = list(config["rails"])
    table = _table2_gains()
    names = [f"{rail}.{name}" for rail in rails for name in _SYNTHETIC_PARAMETERS]
    target = np.array([table[rail][name] for rail in rails for name in _SYNTHETIC_PARAMETERS])
    floor = 1.0 / float(config["calibration"]["length_m"])
    delay = float(os.environ.get("TRACKCAL_SYNTHETIC_TRIAL_DELAY_S", "0") or 0)
    low, high = 0.0, 2.0

    def cost(x: np.ndarray) -> float:
        return float(np.sum((x - target) ** 2) + floor)

    def objective(trial: optuna.Trial) -> float:
        x = np.array([trial.suggest_float(name, low, high) for name in names])
        if delay > 0:
            time.sleep(delay)
        return cost(x)

    method = config["method"]
    extra: dict[str, Any] = {}
    x = np.full(len(names), 1.0)  # the starting point of a local-only search
    if method in ("optuna", "hybrid"):
        with study_session(
            case.get("storage"),
            case["study_name"],
            sampler=make_sampler(config["sampler"], config["seed"]),
            shared=bool(case.get("shared_study")),
        ) as study:
            optimize_remaining(study, objective, int(config["trials"] or 50))
            best = study.best_trial
            x = np.array([best.params[name] for name in names])
            extra["trials"] = len(study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)))
    if method in ("casadi", "hybrid"):
        solution = minimize(cost, x, method="L-BFGS-B", bounds=[(low, high)] * len(names), tol=1e-12)
        x = solution.x
        extra["local_iterations"] = int(solution.nit)
    values = dict(zip(names, (float(v) for v in x)))
    parameters = {rail: {name: values[f"{rail}.{name}"] for name in _SYNTHETIC_PARAMETERS} for rail in rails}
    metrics = {}
    costs = {}
    for rail in rails:
        error = np.array([parameters[rail][name] - table[rail][name] for name in _SYNTHETIC_PARAMETERS])
        rms = float(np.sqrt(np.mean(error**2)))
        metrics[rail] = {"parameter_rms_error": rms, "rmse_mm": 0.4 + 5.0 * rms + 10.0 * floor}
        costs[rail] = float(np.sum(error**2) + floor / len(rails))
    _write_parameter_file(
        Path(case["workdir"]) / "parameters.yaml",
        parameters,
        {"case_id": case["case_id"], "runner": "synthetic_case_runner", "method": method, "seed": config["seed"]},
    )
    return {"parameters": parameters, "calibration_cost": costs, "metrics": metrics, "extra": extra}


def _table2_gains() -> dict[str, dict[str, float]]:
    from trackcal.io.shipped import PARAMETERS_DIR

    data = yaml.safe_load((PARAMETERS_DIR / "real_vibroengineering_table2_filter.yaml").read_text(encoding="utf-8"))
    return {rail: {name: float(data["rails"][rail][name]) for name in _SYNTHETIC_PARAMETERS} for rail in data["rails"]}


def _write_parameter_file(path: Path, parameters: dict[str, dict[str, float]], provenance: dict[str, Any]) -> None:
    """A minimal parameter file (rails -> values, provenance) for runners that write none.

    ``kind: case-result``: not a :mod:`trackcal.io.paramfile` file (the values
    may be any subset); ``trackcal params`` reads it loosely.
    """
    document = {
        "kind": "case-result",
        "rails": parameters,
        "provenance": {**provenance, "trackcal_version": __version__},
    }
    atomic_write_text(path, yaml.safe_dump(_plain(document), sort_keys=False))


def resolve_runner(runner: str | Callable[[dict[str, Any]], dict[str, Any]] | None) -> Callable[..., dict[str, Any]]:
    """The case runner for ``"module:function"`` (or a callable, returned as is)."""
    if runner is None:
        runner = DEFAULT_RUNNER
    if callable(runner):
        return runner
    module_name, _, function_name = str(runner).partition(":")
    if not module_name or not function_name:
        raise ConfigError(f"runner {runner!r} must be given as module:function")
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise ConfigError(f"runner {runner!r}: cannot import {module_name!r}: {error}") from None
    function: Any = module
    for part in function_name.split("."):
        function = getattr(function, part, None)
        if function is None:
            raise ConfigError(f"runner {runner!r}: {module_name!r} has no {function_name!r}")
    if not callable(function):
        raise ConfigError(f"runner {runner!r} is not callable")
    return function


def _runner_spec(runner: str | Callable[..., Any] | None) -> str:
    """Import path of a runner, so that worker processes can load it."""
    if runner is None:
        return DEFAULT_RUNNER
    if isinstance(runner, str):
        resolve_runner(runner)  # fail early, in the driver
        return runner
    spec = f"{runner.__module__}:{runner.__qualname__}"
    if "<" in spec or resolve_runner(spec) is not runner:
        raise ConfigError(f"runner {spec} must be a module-level function (workers import it by name)")
    return spec


# ---------------------------------------------------------------------------
# One case, on a worker
# ---------------------------------------------------------------------------


def _quiet_optuna() -> None:
    with contextlib.suppress(ImportError):
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)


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
    _quiet_optuna()
    started = time.perf_counter()
    outcome: dict[str, Any] = {"case_id": job["case_id"], "host": socket.gethostname(), "pid": os.getpid()}
    workdir = Path(tempfile.mkdtemp(prefix=f"trackcal-case-{job['case_id']}-"))
    try:
        function = resolve_runner(runner)
        result = _check_result(function({**job, "workdir": str(workdir)}))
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


def _plain(value: Any) -> Any:
    """JSON/YAML-safe copy: numpy scalars and arrays to Python numbers and lists."""
    if isinstance(value, dict):
        return {str(key): _plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        return _plain(value.tolist())
    if hasattr(value, "item") and not isinstance(value, (str, bytes, int, float, bool)):
        return value.item()
    return value


def _check_result(result: Any) -> dict[str, Any]:
    if not isinstance(result, dict):
        raise TypeError(f"the case runner must return a dict, got {type(result).__name__}")
    for key in result:
        if key not in _RESULT_KEYS:
            hint = did_you_mean(key, _RESULT_KEYS) or f" (known: {', '.join(_RESULT_KEYS)})"
            raise ValueError(f"the case runner returned an unknown key {key!r}{hint}")
    missing = [key for key in _REQUIRED_RESULT_KEYS if key not in result]
    if missing:
        raise ValueError(f"the case runner's result lacks {', '.join(missing)}")
    plain = _plain(result)
    if not isinstance(plain["parameters"], dict) or not all(isinstance(v, dict) for v in plain["parameters"].values()):
        raise ValueError("result['parameters'] must map each rail to a mapping of parameter values")
    for column, value in _flatten_result(plain).items():
        if value is not None and not isinstance(value, (int, float, str, bool)):
            raise ValueError(f"result value {column} must be a number, text or None, got {type(value).__name__}")
    return plain


# ---------------------------------------------------------------------------
# Rows and the table
# ---------------------------------------------------------------------------


def _flatten(prefix: str, value: Any, into: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for key, item in value.items():
            _flatten(f"{prefix}.{key}" if prefix else str(key), item, into)
    elif isinstance(value, list):
        into[prefix] = json.dumps(value, separators=(",", ":"))
    else:
        into[prefix] = value


def _flatten_result(result: dict[str, Any]) -> dict[str, Any]:
    columns: dict[str, Any] = {}
    for rail, values in result["parameters"].items():
        _flatten(f"param.{rail}", values, columns)
    cost = result["calibration_cost"]
    if isinstance(cost, dict):
        _flatten("cost", cost, columns)
    else:
        columns["cost"] = cost
    _flatten("metric", result["metrics"], columns)
    _flatten("extra", result.get("extra") or {}, columns)
    return columns


def case_row(case: Case, stored: dict[str, Any]) -> dict[str, Any]:
    """One row of the results table: the case's inputs, its result, its wall time."""
    row: dict[str, Any] = {"case_id": case.case_id, "case_index": case.index, "seed": case.seed}
    for axis, value in case.axes.items():
        row[f"sweep.{axis}"] = value if not isinstance(value, (list, dict)) else json.dumps(value)
    config_columns: dict[str, Any] = {}
    _flatten("config", case.config, config_columns)
    row.update(config_columns)
    row.update(_flatten_result(stored["result"]))
    row["wall_time_s"] = stored["wall_time_s"]
    return row


def _read_done(case_dir: Path) -> dict[str, Any] | None:
    """The stored result of a finished case folder, or None if unfinished or unreadable."""
    if not (case_dir / DONE_MARKER).is_file():
        return None
    try:
        return json.loads((case_dir / "result.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def build_table(out_dir: str | Path, cases: Sequence[Case]) -> Any:
    """The results table (pandas DataFrame), rebuilt from the finished case folders.

    One row per finished case of ``cases``, in expansion order; other folders
    (cases of an earlier version of the experiment) are left out.
    """
    import pandas as pd

    cases_dir = Path(out_dir) / "cases"
    rows = []
    for case in cases:
        stored = _read_done(cases_dir / case.case_id)
        if stored is not None:
            rows.append(case_row(case, stored))
    return pd.DataFrame(rows)


def write_results(table: Any, out_dir: str | Path) -> tuple[Path, Path | None]:
    """Write ``results.csv`` and (with pyarrow) ``results.parquet`` atomically.

    Returns
    -------
    (Path, Path or None)
        The CSV, and the Parquet file (None if pyarrow is missing: extra
        ``parquet``).
    """
    out_dir = Path(out_dir)
    csv_path = atomic_write_text(out_dir / "results.csv", table.to_csv(index=False, lineterminator="\n"))
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return csv_path, None
    handle, temporary = tempfile.mkstemp(dir=out_dir, prefix=".results.parquet.", suffix=".tmp")
    os.close(handle)
    try:
        table.to_parquet(temporary, index=False, engine="pyarrow")
        os.replace(temporary, out_dir / "results.parquet")
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temporary)
        raise
    return csv_path, out_dir / "results.parquet"


# ---------------------------------------------------------------------------
# Plots
# ---------------------------------------------------------------------------


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def plot_metric(table: Any, x: str, y: str, *, ax: Any, group_by: Sequence[str] = ()) -> None:
    """Draw ``y`` against ``x`` on ``ax``: mean over the seeds with their standard deviation as error bars.

    Parameters
    ----------
    table
        The results table.
    x
        Column of the swept variable (numeric, on a log axis when it spans
        a factor of 10 or more, or categorical).
    y
        Column of the metric.
    ax
        Matplotlib axes.
    group_by
        Columns whose combinations are drawn as separate series.
    """
    data = table[[x, y, *group_by]].dropna(subset=[y])
    xs = list(dict.fromkeys(data[x].tolist()))
    numeric = bool(xs) and all(_is_number(v) for v in xs)
    if numeric:
        xs = sorted(xs)
        positions = {value: float(value) for value in xs}
    else:
        positions = {value: float(index) for index, value in enumerate(xs)}
    groups = list(data.groupby(list(group_by), sort=False, dropna=False)) if group_by else [((), data)]
    for number, (key, frame) in enumerate(groups):
        # categories: markers side by side (no lines: there is no order between them)
        dodge = 0.0 if numeric or len(groups) == 1 else 0.3 * (number / (len(groups) - 1) - 0.5)
        statistics = frame.groupby(x, sort=False)[y].agg(["mean", "std", "count"])
        statistics = statistics.loc[[v for v in xs if v in statistics.index]]
        spread = statistics["std"].fillna(0.0).to_numpy()
        label = None
        if group_by:
            parts = key if isinstance(key, tuple) else (key,)
            label = ", ".join(
                f"{name.removeprefix('sweep.')}={_scalar_text(value)}" for name, value in zip(group_by, parts)
            )
        ax.errorbar(
            [positions[v] + dodge for v in statistics.index],
            statistics["mean"].to_numpy(),
            yerr=spread,
            marker="o",
            capsize=3,
            linestyle="-" if numeric else "none",
            label=label,
        )
    if numeric:
        if xs and min(xs) > 0 and max(xs) >= 10 * min(xs):
            ax.set_xscale("log")
            ax.minorticks_off()
        if len(xs) <= 12:  # ticks at the swept values
            ax.set_xticks([positions[v] for v in xs])
            ax.set_xticklabels([_scalar_text(v) for v in xs])
    else:
        ax.set_xticks(list(positions.values()))
        ax.set_xticklabels([str(v).replace(", ", "\n") for v in xs], fontsize=8)
        ax.set_xlim(-0.5, len(xs) - 0.5)
    with contextlib.suppress(AttributeError):  # plain numbers on the metric axis, no offset
        ax.yaxis.get_major_formatter().set_useOffset(False)
    ax.set_xlabel(x.removeprefix("sweep."))
    ax.set_ylabel(y)
    ax.grid(True, alpha=0.3)
    per_point = int(data.groupby([x, *group_by], dropna=False).size().max()) if len(data) else 0
    suffix = f"\nmean and SD of {per_point} cases per point" if per_point > 1 else ""
    ax.set_title(f"{y} vs {x.removeprefix('sweep.')}{suffix}", fontsize=9)
    if group_by:
        ax.legend(fontsize=7)


def metric_columns(table: Any, patterns: Sequence[str]) -> list[str]:
    """Numeric columns of ``table`` matching any of the shell ``patterns`` (case-insensitive)."""
    import pandas as pd

    columns = []
    for column in table.columns:
        if any(fnmatch.fnmatchcase(column.lower(), pattern.lower()) for pattern in patterns):
            if pd.api.types.is_numeric_dtype(table[column]) and not pd.api.types.is_bool_dtype(table[column]):
                columns.append(column)
    return columns


def write_summary_plots(
    table: Any, axes: Sequence[str], metrics: Sequence[str], out_dir: str | Path, *, max_series: int = 8
) -> list[Path]:
    """One PNG per metric and swept variable: ``plots/<metric>__vs__<variable>.png``.

    The other swept variables become separate series when they have at most
    ``max_series`` combinations (else they are pooled with the seeds).
    Matplotlib is imported here (Agg backend).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    axis_columns = [f"sweep.{axis}" for axis in axes if f"sweep.{axis}" in table]
    if not axis_columns and "seed" in table and table["seed"].nunique() > 1:
        axis_columns = ["seed"]
    for x in axis_columns:
        others = [c for c in axis_columns if c != x]
        group_by = others if others and len(table[others].drop_duplicates()) <= max_series else []
        for y in metrics:
            figure, ax = plt.subplots(figsize=(6.4, 4.2))
            try:
                plot_metric(table, x, y, ax=ax, group_by=group_by)
                figure.tight_layout()
                name = f"{_file_stem(y)}__vs__{_file_stem(x.removeprefix('sweep.'))}.png"
                handle, temporary = tempfile.mkstemp(dir=out_dir, prefix=f".{name}.", suffix=".tmp")
                os.close(handle)
                figure.savefig(temporary, dpi=100, format="png")
                os.replace(temporary, out_dir / name)
                written.append(out_dir / name)
            finally:
                plt.close(figure)
    return written


def _file_stem(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "x"


# ---------------------------------------------------------------------------
# The driver
# ---------------------------------------------------------------------------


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
            raise ConfigError(f"{out_dir}: another sweep is running in this folder; wait for it or use another --out") from None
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
            _write_parameter_file(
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
        "storage": _redact(storage) if storage else None,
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


def _mp_context() -> multiprocessing.context.BaseContext:
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


#: Thread-pool sizes of the numerical libraries; each worker gets cores / jobs.
_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")


def _worker_thread_environment(jobs: int) -> dict[str, str]:
    """Thread limits for ``jobs`` workers on this machine (the user's own settings win).

    Parallel workers whose BLAS (OpenBLAS) each start one thread per core
    oversubscribe the machine, and OpenBLAS's spinning threads then slow
    everything down: measured, a two-case calibration sweep with 2 workers
    on 2 busy cores took 65 s per case instead of 5.6 s.
    """
    threads = str(max(1, (os.cpu_count() or 1) // max(1, jobs)))
    return {name: os.environ.get(name, threads) for name in _THREAD_VARIABLES}


@contextlib.contextmanager
def _environment(values: dict[str, str]) -> Iterator[None]:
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


def _worker_initialiser(driver_pid: int, thread_environment: dict[str, str] | None = None) -> None:
    """In each pool worker: die with the driver (a killed sweep leaves no orphans); quiet Optuna.

    A worker of a killed driver would otherwise finish its case (writing to
    the study that the resumed sweep is continuing) and then wait forever:
    a forkserver worker's parent is the fork server, which lives as long as
    its children, and the call queue never reports end of file because every
    worker holds its writing end. So a thread watches the driver's pid.
    """
    for name, value in (thread_environment or {}).items():  # before the runner imports numpy
        os.environ.setdefault(name, value)
    _quiet_optuna()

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
    import tqdm

    started = time.perf_counter()
    if not isinstance(experiment, Experiment):
        experiment = load_experiment(experiment)
    if jobs < 1:
        raise ConfigError(f"jobs must be >= 1, got {jobs}")
    cases = expand_cases(experiment)
    out_dir = Path(out_dir if out_dir is not None else Path("out") / "sweeps" / experiment.name).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    runner_spec = _runner_spec(runner)
    storage_url = resolve_storage_url(storage, out_dir)
    by_id = {case.case_id: case for case in cases}
    ran: list[str] = []
    failed: dict[str, str] = {}
    with _lock(out_dir):
        _check_runner_matches(out_dir, runner_spec)
        cases_dir = out_dir / "cases"
        cases_dir.mkdir(exist_ok=True)
        _clean_unfinished(cases_dir)
        atomic_write_text(out_dir / "sweep.json", _manifest(experiment, cases, runner_spec, storage_url))
        if experiment.source is not None and experiment.source.is_file():
            atomic_write_bytes(out_dir / "experiment.yaml", experiment.source.read_bytes())
        done = {case.case_id for case in cases if _read_done(cases_dir / case.case_id) is not None}
        pending = [case for case in cases if case.case_id not in done]
        skipped = [case.case_id for case in cases if case.case_id in done]
        if pending:
            _check_storage(storage_url)
        (out_dir / "runs").mkdir(exist_ok=True)
        jobs_list = [
            {
                "case_id": case.case_id,
                "config": case.config,
                "storage": storage_url,
                "study_name": case.case_id,
                "shared_study": bool(shared_studies),
                "cache_dir": str(out_dir / "runs"),
            }
            for case in pending
        ]
        bar = tqdm.tqdm(
            total=len(cases), initial=len(done), desc=experiment.name, unit="case", disable=not progress, file=sys.stderr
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
                _run_on_dask(scheduler, jobs_list, runner_spec, jobs, finished)
            elif jobs == 1:
                for job in jobs_list:
                    finished(execute_case(job, runner_spec))
            else:
                _run_in_pool(jobs_list, runner_spec, jobs, finished, by_id)
        finally:
            bar.close()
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


def _run_in_pool(
    jobs_list: list[dict[str, Any]],
    runner: str,
    jobs: int,
    finished: Callable[[dict[str, Any]], None],
    by_id: dict[str, Case],
) -> None:
    from concurrent.futures.process import BrokenProcessPool

    context = _mp_context()
    if context.get_start_method() == "forkserver":
        # Workers fork from a server that has already imported the heavy modules.
        context.set_forkserver_preload(["trackcal.sweep.driver", runner.partition(":")[0]])
    workers = min(jobs, len(jobs_list))
    threads = _worker_thread_environment(workers)
    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=context,
        initializer=_worker_initialiser,
        initargs=(os.getpid(), threads),
    )
    with _environment(threads):  # the workers (and a fork server) start during the submits
        futures = {pool.submit(execute_case, job, runner): job["case_id"] for job in jobs_list}
    try:
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                try:
                    outcome = future.result()
                except BrokenProcessPool:
                    outcome = {
                        "case_id": futures[future],
                        "ok": False,
                        "error": "a worker process died (killed, or out of memory); run the sweep again to retry",
                        "wall_time_s": float("nan"),
                    }
                finished(outcome)
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _run_on_dask(
    scheduler: str, jobs_list: list[dict[str, Any]], runner: str, jobs: int, finished: Callable[[dict[str, Any]], None]
) -> None:
    distributed = _require("distributed", "dask", "--scheduler")
    cluster = None
    if scheduler == "local" or scheduler.startswith("local:"):
        workers = int(scheduler.partition(":")[2] or jobs)
        cluster = distributed.LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            env=_worker_thread_environment(workers),  # passed to each worker's nanny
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
            futures = [
                client.submit(execute_case, job, runner, key=f"trackcal-case-{job['case_id']}", pure=False)
                for job in jobs_list
            ]
            for future in distributed.as_completed(futures):
                try:
                    outcome = future.result()
                except Exception as error:  # noqa: BLE001 - e.g. KilledWorker: recorded, the sweep goes on
                    case_id = str(future.key).removeprefix("trackcal-case-")
                    outcome = {"case_id": case_id, "ok": False, "error": f"{type(error).__name__}: {error}", "wall_time_s": float("nan")}
                finished(outcome)
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()
