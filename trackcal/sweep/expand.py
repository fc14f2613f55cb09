"""An experiment expanded into cases: one resolved case config per combination of the swept values and seed.

A case's id is a hash of its resolved config (:func:`case_id_of`), so the
same case gets the same id (and folder, and Optuna study) in every run of a
sweep.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Sequence
from itertools import product
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from trackcal.errors import ConfigError
from trackcal.sweep.dotted_keys import get_dotted, set_dotted
from trackcal.sweep.experiments import load_experiment
from trackcal.sweep.schema import CaseConfig, Experiment, dump_case
from trackcal.sweep.schema_errors import format_validation_error
from trackcal.report.sweep_figures import value_label

__all__ = ["Case", "case_id_of", "expand_cases", "swept_axes"]


_ID_LENGTH = 12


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
        :class:`trackcal.sweep.schema.CaseConfig`).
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
    return ", ".join(f"{key}={value_label(value)}" for key, value in overrides.items())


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
                axis: (get_dotted(config, axis) if value is None else value)
                for axis, value in axes.items()
                if axis != "seed"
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
