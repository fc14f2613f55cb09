"""Experiment files: the YAML that defines a sweep of calibration cases.

An experiment file describes one calibration-and-validation *case* (runs,
rails, calibration stretch, validation window, method, sampler, trials,
seeds, free and frozen parameters, priors, model variant and smoothing) and a
``sweep:`` block that varies any of its keys, addressed by dotted keys such
as ``calibration.length_m`` or ``priors.k1_N_per_m.mean``::

    name: stretch-length
    runs:
      l1: alicante-l1                  # a shipped line, a run folder, or a simulation
    calibration: {start_m: 37700, length_m: 156.5}
    validation: {start_m: 38200, end_m: 39700}
    method: hybrid
    trials: 100
    seeds: [0, 1, 2]
    sweep:
      grid:                            # every combination (product)
        calibration.length_m: [25, 50, 100, 200, 400]
      zip:                             # paired lists, one case per position
        method:  [optuna, optuna]
        sampler: [tpe, cmaes]
      cases:                           # explicit list of partial overrides
        - {method: casadi}

The cases are the product of the grid, the zip rows, the explicit cases and
the seeds (each block that is present multiplies). Every case is validated
on its own as a :class:`CaseConfig`, so a swept value that makes a case
invalid (a stretch that overlaps the validation window, say) is reported
with the case and the key.

Validation is pydantic v2 with ``extra='forbid'``: every problem of a file is
reported at once, one line each, naming the dotted key and suggesting the
right key (:func:`trackcal.model.names.did_you_mean`) where one is close.

Relative run paths are resolved against the folder of the experiment file,
so a resolved case config (what :func:`trackcal.sweep.driver.run_sweep` writes beside each
case's results) holds absolute paths and can be run from anywhere.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from trackcal.errors import ConfigError
from trackcal.io.documents import load_yaml
from trackcal.sweep.dotted_keys import key_segments
from trackcal.sweep.schema import EXPERIMENT_ONLY, CaseConfig, Experiment
from trackcal.sweep.schema_errors import format_validation_error, short_repr
from trackcal.io.text import read_utf8

__all__ = ["load_experiment", "parse_experiment", "validate_case"]


def _problems_error(source: str, problems: list[str]) -> ConfigError:
    count = len(problems)
    listing = "\n".join(f"  - {line}" for line in problems)
    return ConfigError(f"{source}: {count} problem{'s' if count != 1 else ''}:\n{listing}")


def parse_experiment(data: Any, *, base_dir: str | Path | None = None, source: str | Path | None = None) -> Experiment:
    """Validate an experiment given as a mapping (what ``yaml.safe_load`` returns).

    Parameters
    ----------
    data
        The experiment.
    base_dir
        Folder that relative run paths are resolved against (and checked
        to exist); None leaves them as given.
    source
        Name for the messages (the file).

    Raises
    ------
    ConfigError
        Listing every problem, one line each, with the dotted key.
    """
    where = str(source) if source is not None else "experiment"
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: an experiment file must be a mapping of keys, got {type(data).__name__}")
    context = {"base_dir": Path(base_dir).resolve() if base_dir is not None else None}
    problems: list[str] = []
    sweep = data.get("sweep")
    if isinstance(sweep, dict):
        for block in ("grid", "zip"):
            entries = sweep.get(block)
            if isinstance(entries, dict):
                for key, values in entries.items():
                    problem = key_segments(key)[1] if isinstance(key, str) else "not a dotted key"
                    if problem is None and key.split(".")[0] in EXPERIMENT_ONLY:
                        problem = f"{key!r} cannot be swept"
                    if problem:
                        problems.append(f"sweep.{block}.{key}: {problem}")
                    if not isinstance(values, list):
                        problems.append(f"sweep.{block}.{key}: give a list of values, got {short_repr(values)}")
        cases = sweep.get("cases")
        if isinstance(cases, list):
            for index, case in enumerate(cases):
                if not isinstance(case, dict):
                    problems.append(f"sweep.cases[{index}]: give a mapping of dotted keys to values")
                    continue
                for key in case:
                    problem = key_segments(key)[1] if isinstance(key, str) else "not a dotted key"
                    if problem:
                        problems.append(f"sweep.cases[{index}].{key}: {problem}")
    try:
        experiment = Experiment.model_validate(data, context=context)
    except ValidationError as error:
        problems += [
            line for line in format_validation_error(error, Experiment) if not _is_sweep_duplicate(line, problems)
        ]
    if problems:
        raise _problems_error(where, problems)
    experiment._source = Path(source).resolve() if source is not None else None
    experiment._base_dir = context["base_dir"]
    return experiment


def _is_sweep_duplicate(line: str, problems: list[str]) -> bool:
    return line.startswith("sweep.") and any(p.split(":")[0] == line.split(":")[0] for p in problems)


def load_experiment(path: str | Path) -> Experiment:
    """Read and validate an experiment file (YAML).

    Relative paths in it resolve against the file's folder.

    Raises
    ------
    ConfigError
        The file is missing, is not YAML, or has problems (all listed).
    """
    path = Path(path)

    try:
        text = read_utf8(path, error=lambda message, line: ConfigError(f"{path}: {message}"))
    except FileNotFoundError:
        raise ConfigError(f"{path}: experiment file not found") from None
    except OSError as error:
        raise ConfigError(f"{path}: cannot read: {error.strerror}") from None
    try:
        data = load_yaml(text)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None) or getattr(error, "context_mark", None)
        at = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        problem = getattr(error, "problem", None) or str(error)
        raise ConfigError(f"{path}: not valid YAML{at}: {problem}") from None
    return parse_experiment(data, base_dir=path.resolve().parent, source=path)


def validate_case(data: dict[str, Any], *, base_dir: str | Path | None = None) -> CaseConfig:
    """Validate one resolved case (a mapping of case keys, with ``seed``).

    Raises
    ------
    ConfigError
        Listing every problem with its dotted key.
    """
    try:
        return CaseConfig.model_validate(data, context={"base_dir": Path(base_dir) if base_dir else None})
    except ValidationError as error:
        raise _problems_error("case", format_validation_error(error, CaseConfig)) from None
