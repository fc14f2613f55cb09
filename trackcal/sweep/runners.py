"""Case runners: ``runner(case: dict) -> dict``, what a sweep runs for each case.

:func:`run_calibration_case` (the default) calibrates on the case's stretch
and validates on its window with the same workflow functions as ``trackcal
calibrate`` and ``trackcal validate``; :func:`synthetic_case_runner` is a
stand-in that needs no data. The runner names stored in a sweep's
``sweep.json`` (:data:`DEFAULT_RUNNER`, :data:`SYNTHETIC_RUNNER`) import
from :mod:`trackcal.sweep`.
"""

from __future__ import annotations

import contextlib
import copy
import importlib
import json
import os
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from trackcal import __version__
from trackcal.calib.optimise import SearchOptions
from trackcal.calib.studies import make_sampler, optimise_remaining
from trackcal.errors import ConfigError
from trackcal.io.atomic import atomic_write_text, sha256_of
from trackcal.io.paramfile import CalibratedParameters, save_parameters, start_values, table2_filters
from trackcal.io.run import Run
from trackcal.io.run_reader import read_run
from trackcal.io.text import write_utf8
from trackcal.sweep.storage import dispose_storage, optuna_storage, study_session
from trackcal.sweep.table import to_plain
from trackcal.workflows.calibrate import RunCalibration, calibrate_runs, window_misfit_rms_mm
from trackcal.workflows.calibration_options import CalibrationOptions
from trackcal.validation.comparison import ProfileComparison
from trackcal.workflows.validate import validate_run
from trackcal.calib.parameterisation import Prior as CalibPrior
from trackcal.calib.variants import DEFAULT_VARIANT, get_variant
from trackcal.io.shipped import LINES_DIR
from trackcal.simulate import load_config, simulate, write_simulation

__all__ = [
    "DEFAULT_RUNNER",
    "SYNTHETIC_RUNNER",
    "run_calibration_case",
    "simulated_run_folder",
    "synthetic_case_runner",
    "resolve_runner",
    "runner_import_path",
    "write_case_parameters",
]


DEFAULT_RUNNER = "trackcal.sweep:run_calibration_case"
"""The default case runner, by the name sweeps store in sweep.json."""
SYNTHETIC_RUNNER = "trackcal.sweep:synthetic_case_runner"
"""The stand-in case runner that needs no data."""


def run_calibration_case(resolved_case: dict[str, Any]) -> dict[str, Any]:
    """Calibrate and validate one case: the sweep's default case runner.

    Parameters
    ----------
    resolved_case
        What the sweep hands every runner (plain JSON types, picklable):

        ``case_id``
            12 hex digits; the Optuna study name is ``study_name``.
        ``config``
            The resolved :class:`trackcal.sweep.schema.CaseConfig` as a dict:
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
    2. Calibrates on the stretch with
       :func:`trackcal.workflows.calibrate.calibrate_runs`, the flow of
       ``trackcal calibrate``: one :class:`trackcal.calib.problem.CalibrationProblem`
       per rail with the variant, free and frozen parameters, bounds and
       priors of the config (:func:`_problem_options`), searched with the
       method, sampler, trials and seed of the config.
    3. The search runs in the case's storage, studies ``<case_id>-<rail>``,
       with ``resume=True``: the global stage continues the studies an
       interrupted attempt left (:func:`trackcal.calib.studies.open_study`, the
       trial-seeded :func:`trackcal.calib.studies.make_sampler`,
       :func:`trackcal.calib.studies.optimise_remaining`), so a case killed and
       resumed ends with the trials, hence the local starts and the row, of
       an uninterrupted one. With ``shared_study`` several workers search
       the same studies until they hold ``trials`` trials together. The
       system delay is given as 0 s (recorded so in the parameter set).
    4. Writes ``workdir/parameters.yaml`` (:func:`trackcal.io.paramfile.save_parameters`
       of the calibrated set, with the case id in its provenance).
    5. Validates each run of ``validation.runs`` with the calibrated
       parameters over [``start_m``, ``end_m``] as ``trackcal validate``
       does (:func:`trackcal.workflows.validate.validate_run`: processes the
       run, compares each rail with its trolley); writes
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
    config = resolved_case["config"]
    calibration = config["calibration"]
    passes = list(calibration.get("passes") or [])
    folders = {
        name: _run_folder(config["runs"][name], resolved_case.get("cache_dir"))
        for name in dict.fromkeys([calibration["run"], *config["validation"]["runs"], *passes])
    }
    surveyed = {calibration["run"], *config["validation"]["runs"]}
    runs = {name: read_run(folder, require_trolley=name in surveyed) for name, folder in folders.items()}
    calibrated = _calibrate_case(resolved_case, [runs[calibration["run"]], *(runs[name] for name in passes)])
    save_parameters(Path(resolved_case["workdir"]) / "parameters.yaml", calibrated.parameters)
    metrics = _validate_case(resolved_case, runs, calibrated)
    return _case_result(calibrated, metrics)


def _calibrate_case(resolved_case: dict[str, Any], passes: list[Run]) -> RunCalibration:
    """Steps 2 to 4 of :func:`run_calibration_case`:
    :func:`trackcal.workflows.calibrate.calibrate_runs` in the case's storage.

    ``passes``: the calibration run, then the runs of ``calibration.passes``
    (which join the chain calibration where there are any).

    The delay is given (0 s: a sweep compares calibrations on one run, it
    does not measure the acquisition system); no hold-out, no
    identifiability, nothing echoed; a stretch shorter than the band's
    longest wavelength is allowed (experiments vary the stretch length
    below it on purpose, e.g. ``experiments/stretch-length.yaml``).
    """
    config = resolved_case["config"]
    calibration = config["calibration"]
    start = float(calibration["start_m"])
    stretch = (start, start + float(calibration["length_m"]))
    shared = bool(resolved_case.get("shared_study"))
    storage = optuna_storage(resolved_case["storage"], shared=shared) if resolved_case.get("storage") else None
    try:
        options = CalibrationOptions(
            rails=tuple(config["rails"]),
            search=SearchOptions(
                method=config["method"],
                seed=int(config["seed"]),
                sampler=config["sampler"],
                trials=None if config["trials"] is None else int(config["trials"]),
                storage=storage,
                study_name=resolved_case["study_name"] if storage is not None else None,
                resume=True,  # continue the studies an interrupted attempt left (same trials as uninterrupted)
                shared=shared,
            ),
            holdout_fraction=0.0,
            identifiability=False,
            delay_s=0.0,
            progress=False,
            check_band_resolved=False,  # sweeps study stretches shorter than the band on purpose
            command="trackcal sweep",
            provenance={"case_id": resolved_case["case_id"], "sweep": True},
            chain_passes="all" if len(passes) > 1 else "first",
            **_problem_options(config, passes[0]),
        )
        return calibrate_runs(passes, stretch, options, echo=lambda line: None)
    finally:
        if storage is not None:
            dispose_storage(storage)


def _validate_case(resolved_case: dict[str, Any], runs: dict[str, Run], calibrated: RunCalibration) -> dict[str, Any]:
    """Step 5 of :func:`run_calibration_case`: :func:`trackcal.workflows.validate.validate_run` on each validation run.

    Writes ``workdir/metrics.json`` (the comparisons per run and rail) and
    returns the metrics (nested under the run's name when several runs are
    validated).
    """
    config = resolved_case["config"]
    validation = config["validation"]
    window = (float(validation["start_m"]), float(validation["end_m"]))
    metrics: dict[str, Any] = {}
    comparisons: dict[str, Any] = {}
    for name in validation["runs"]:
        run_data = runs[name]
        outcome = validate_run(
            run_data,
            _processing_set(calibrated.parameters, run_data),
            window,
            allow_overlap=bool(validation.get("allow_overlap")),
        )
        metrics[name], comparisons[name] = {}, {}
        for rail in config["rails"]:
            comparison = outcome.result.rails.get(rail)
            if comparison is None:
                raise ValueError(
                    f"run {name!r}: the validation window "
                    f"{window[0]:g}-{window[1]:g} m holds no {rail} profile and survey"
                )
            comparisons[name][rail] = comparison.to_json_dict()
            metrics[name][rail] = _comparison_metrics(comparison)
            if name == config["calibration"]["run"]:
                metrics[name][rail].update(_model_misfits(calibrated, rail, window))
    write_utf8(
        Path(resolved_case["workdir"]) / "metrics.json",
        json.dumps(to_plain({"window_m": list(window), "runs": comparisons}), indent=1, allow_nan=True),
    )
    return next(iter(metrics.values())) if len(metrics) == 1 else metrics


def _model_misfits(calibrated: RunCalibration, rail: str, window: tuple[float, float]) -> dict[str, float]:
    """The model's misfit on the validation window [mm RMS], calibrated and with the starting parameters."""
    problem = calibrated.problems[rail]
    return {
        "model_misfit_rms_mm": window_misfit_rms_mm(problem, calibrated.result[rail].values, window),
        "model_misfit_rms_mm_start": window_misfit_rms_mm(problem, {}, window),
    }


def _case_result(calibrated: RunCalibration, metrics: dict[str, Any]) -> dict[str, Any]:
    """Step 6 of :func:`run_calibration_case`: the case's row, as plain numbers."""
    result = calibrated.result
    rails = list(calibrated.problems)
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


def _processing_set(parameters: CalibratedParameters, run_data: Run) -> CalibratedParameters:
    """The parameter set to process a run with: rails not calibrated borrow a calibrated rail's block.

    The processing chain needs a block for every rail of the run; the
    profiles of borrowed rails are computed but not validated.
    """
    rails = {channel.rail for channel in run_data.metadata.accelerometers.channels}
    missing = sorted(rails - set(parameters.rails))
    if not missing:
        return parameters
    filled = copy.copy(parameters)
    donor = next(iter(parameters.rails.values()))
    filled.rails = {**parameters.rails, **{rail: donor for rail in missing}}
    return filled


def _run_folder(spec: dict[str, Any], cache_dir: str | None) -> Path:
    """The run folder of a resolved run spec (simulating it if needed)."""

    if "line" in spec:
        folder = LINES_DIR / spec["line"] / "run"
        if not (folder / "run.yaml").is_file():
            raise ConfigError(
                f"line {spec['line']!r}: no run folder at {folder} (regenerate it with trackcal simulate)"
            )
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

    config_path = Path(spec["config"]) if spec.get("config") else LINES_DIR / spec["base"] / "config.yaml"
    digest = sha256_of(json.dumps(spec, sort_keys=True).encode() + b"\n", config_path)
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


def _problem_options(config: dict[str, Any], run_data: Run) -> dict[str, Any]:
    """The problem's fields of :class:`trackcal.workflows.calibration_options.CalibrationOptions`
    from a resolved case config.

    ``variant``, ``smoothing_width_rad_per_m`` (omitted: the default),
    ``free`` (the config's free parameters less the frozen ones),
    ``initial`` (the frozen values), ``bounds`` and ``priors`` (a prior's
    sd on a log-transformed parameter is relative).
    """

    model = config["model"]
    variant_name = model["variant"] or DEFAULT_VARIANT
    variant = get_variant(variant_name)
    options: dict[str, Any] = {"variant": variant_name}
    if model["smoothing_width_rad_per_m"] is not None:
        options["smoothing_width_rad_per_m"] = float(model["smoothing_width_rad_per_m"])
    frozen = config["parameters"]["frozen"]
    free = config["parameters"]["free"]
    if free is not None or frozen:
        options["free"] = tuple(
            name for name in (free if free is not None else variant.default_free) if name not in frozen
        )
    initial = {name: float(value) for name, value in frozen.items() if value is not None}
    rail = config["rails"][0]
    specs = {
        spec.name: spec for spec in variant.specs(rail, run_data.metadata.vehicle, start_values(variant.name, rail))
    }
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


def _comparison_metrics(comparison: ProfileComparison) -> dict[str, float]:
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
            optimise_remaining(study, objective, int(config["trials"] or 50))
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
    write_case_parameters(
        Path(case["workdir"]) / "parameters.yaml",
        parameters,
        {"case_id": case["case_id"], "runner": "synthetic_case_runner", "method": method, "seed": config["seed"]},
    )
    return {"parameters": parameters, "calibration_cost": costs, "metrics": metrics, "extra": extra}


def _table2_gains() -> dict[str, dict[str, float]]:
    """The gains of the paper's Table 2 per rail (:func:`trackcal.io.paramfile.table2_filters`, the one reader)."""
    return {
        rail: {name: float(getattr(filters, name)) for name in _SYNTHETIC_PARAMETERS}
        for rail, filters in table2_filters().items()
    }


def write_case_parameters(path: Path, parameters: dict[str, dict[str, float]], provenance: dict[str, Any]) -> None:
    """A minimal parameter file (rails -> values, provenance) for runners that write none.

    ``kind: case-result``: not a :mod:`trackcal.io.paramfile` file (the values
    may be any subset); ``trackcal params`` reads it loosely.
    """
    document = {
        "kind": "case-result",
        "rails": parameters,
        "provenance": {**provenance, "trackcal_version": __version__},
    }
    atomic_write_text(path, yaml.safe_dump(to_plain(document), sort_keys=False))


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


def runner_import_path(runner: str | Callable[..., Any] | None) -> str:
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
