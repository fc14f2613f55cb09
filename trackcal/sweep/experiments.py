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

import functools
import re
import types
import typing
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    Field,
    PrivateAttr,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from trackcal.io.documents import StrictModel, load_yaml, set_path
from trackcal.model.names import close_names, did_you_mean
from trackcal.model.parameters import FILTER_FIELDS, VEHICLE_FIELDS
from trackcal.errors import ConfigError
from trackcal.io.shipped import LINES_DIR

__all__ = [
    "DEFAULT_LINE",
    "METHODS",
    "SAMPLERS",
    "CaseConfig",
    "Experiment",
    "RunSpec",
    "SimulationSpec",
    "CalibrationSpec",
    "ValidationSpec",
    "ParameterSpec",
    "Prior",
    "ModelSpec",
    "SweepSpec",
    "PlotSpec",
    "CASE_KEYS",
    "known_parameter_names",
    "known_model_variants",
    "known_lines",
    "load_experiment",
    "parse_experiment",
    "validate_case",
    "dump_case",
    "check_dotted_key",
    "get_dotted",
    "set_dotted",
    "format_validation_error",
]

#: The embedded default line (issue 3), by name.
DEFAULT_LINE = "alicante-l1"
METHODS = ("hybrid", "optuna", "casadi")
SAMPLERS = ("tpe", "cmaes")

_NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]*$"
_RUN_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]*$")


# ---------------------------------------------------------------------------
# Names that the schema checks against
# ---------------------------------------------------------------------------


def known_parameter_names() -> tuple[str, ...]:
    """Parameter names an experiment may free, freeze or put a prior on.

    The 11 filter parameters of :class:`trackcal.model.parameters.FilterParameters`,
    the vehicle parameters of :class:`trackcal.model.parameters.VehicleParameters`,
    and the parameters of the calibration's model variants
    (:data:`trackcal.calib.variants.VARIANTS`, and the fitted position offset).
    """
    names = list(FILTER_FIELDS) + list(VEHICLE_FIELDS)
    names += [name for name in _calibration_names()[0] if name not in names]
    return tuple(names)


def known_model_variants() -> tuple[str, ...]:
    """Model variants of the calibration (empty if it declares none)."""
    return _calibration_names()[1]


@functools.lru_cache(maxsize=1)
def _calibration_names() -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(parameter names, variant names) that the calibration package declares."""
    try:
        from trackcal.calib.variants import VARIANTS
        from trackcal.io.paramfile import start_values, table3_vehicle

        names: list[str] = []
        for variant in VARIANTS.values():
            names += [spec.name for spec in variant.specs("right", table3_vehicle(), start_values(variant.name, "right")) if spec.name not in names]
        try:
            from trackcal.calib.problem import OFFSET_NAME

            names.append(OFFSET_NAME)
        except ImportError:
            pass
        return tuple(names), tuple(VARIANTS)
    except Exception:  # noqa: BLE001 - a calibration package without variants: the model's names only
        return (), ()


def known_lines() -> tuple[str, ...]:
    """Names of the shipped lines: folders of ``data/lines`` and the default line."""
    names = {DEFAULT_LINE}
    if LINES_DIR.is_dir():
        names.update(p.name for p in LINES_DIR.iterdir() if p.is_dir() and not p.name.startswith((".", "_")))
    return tuple(sorted(names))


def _suggestion(name: str, candidates: typing.Iterable[str], prefix: str = "") -> str:
    candidates = list(candidates)
    hint = did_you_mean(name, candidates, count=2, prefix=prefix)
    if hint:
        return hint
    if len(candidates) <= 30:
        return f" (known: {', '.join(candidates)})"
    return ""


def _check_parameter_name(name: str) -> str:
    known = known_parameter_names()
    if name not in known:
        raise ValueError(f"unknown parameter {name!r}{_suggestion(name, known)}")
    return name


ParameterName = Annotated[str, AfterValidator(_check_parameter_name)]


def _check_run_name(name: str) -> str:
    if not _RUN_NAME.match(name):
        raise ValueError(f"run name {name!r} must be letters, digits, '-' or '_'")
    return name


RunName = Annotated[str, AfterValidator(_check_run_name)]


# ---------------------------------------------------------------------------
# The schema
# ---------------------------------------------------------------------------


def _base_dir(info: ValidationInfo) -> Path | None:
    context = info.context or {}
    base = context.get("base_dir")
    return Path(base) if base is not None else None


def _resolve_path(value: str, info: ValidationInfo) -> str:
    path = Path(value).expanduser()
    base = _base_dir(info)
    if not path.is_absolute() and base is not None:
        path = base / path
    return str(path.resolve()) if (base is not None or path.is_absolute()) else str(path)


class SimulationSpec(StrictModel):
    """A run made by the simulator (issue 3) when the case starts.

    Parameters
    ----------
    base
        A shipped line whose simulator config is the starting point
        (``alicante-l1``).
    config
        Or: a simulator config file (relative to the experiment file).
    seed
        Seed of the simulation (overrides the config's seed); another seed is
        another realisation of the track, vehicle noise and GPS.
    overrides
        Dotted keys of the simulator config and their values (checked by the
        simulator), e.g. ``{"speed.cruise_kmh": 60}``.
    """

    base: str | None = None
    config: str | None = None
    seed: int | None = None
    overrides: dict[str, Any] = Field(default_factory=dict)

    @field_validator("base")
    @classmethod
    def _known_line(cls, value: str | None) -> str | None:
        if value is not None and value not in known_lines():
            raise ValueError(f"unknown line {value!r}{_suggestion(value, known_lines())}")
        return value

    @field_validator("config")
    @classmethod
    def _config_path(cls, value: str | None, info: ValidationInfo) -> str | None:
        if value is None:
            return None
        resolved = _resolve_path(value, info)
        if _base_dir(info) is not None and not Path(resolved).is_file():
            raise ValueError(f"simulator config {resolved} does not exist")
        return resolved

    @model_validator(mode="after")
    def _one_source(self) -> "SimulationSpec":
        if (self.base is None) == (self.config is None):
            raise ValueError("give exactly one of 'base' (a shipped line) or 'config' (a simulator config file)")
        return self


class RunSpec(StrictModel):
    """One run: exactly one of ``line``, ``path`` or ``simulate``.

    In the file a bare string is accepted: a shipped line's name
    (``alicante-l1``) or else a path to a run folder.
    """

    line: str | None = None
    path: str | None = None
    simulate: SimulationSpec | None = None

    @field_validator("line")
    @classmethod
    def _known_line(cls, value: str | None) -> str | None:
        if value is not None and value not in known_lines():
            raise ValueError(f"unknown line {value!r}{_suggestion(value, known_lines())}")
        return value

    @field_validator("path")
    @classmethod
    def _run_folder(cls, value: str | None, info: ValidationInfo) -> str | None:
        if value is None:
            return None
        resolved = _resolve_path(value, info)
        if _base_dir(info) is not None and not Path(resolved).is_dir():
            raise ValueError(f"run folder {resolved} does not exist")
        return resolved

    @model_validator(mode="after")
    def _one_source(self) -> "RunSpec":
        given = [name for name in ("line", "path", "simulate") if getattr(self, name) is not None]
        if len(given) != 1:
            raise ValueError("a run needs exactly one of 'line', 'path' or 'simulate'")
        return self


def _run_from_string(value: Any) -> Any:
    if isinstance(value, str):
        if "/" not in value and "\\" not in value and value in known_lines():
            return {"line": value}
        if "/" not in value and "\\" not in value and close_names(value, known_lines()):
            return {"line": value}  # reported as an unknown line, with the suggestion
        return {"path": value}
    return value


def _runs_mapping(value: Any) -> Any:
    """Accept a list of runs: name each after its line or folder."""
    if not isinstance(value, list):
        return value
    named: dict[str, Any] = {}
    for index, item in enumerate(value):
        item = _run_from_string(item)
        stem = f"run{index}"
        if isinstance(item, dict):
            if isinstance(item.get("line"), str):
                stem = item["line"]
            elif isinstance(item.get("path"), str):
                stem = Path(item["path"]).name or stem
            elif isinstance(item.get("simulate"), dict) and isinstance(item["simulate"].get("base"), str):
                stem = f"{item['simulate']['base']}-sim{index}"
        stem = re.sub(r"[^A-Za-z0-9_-]", "-", stem).strip("-") or f"run{index}"
        name, suffix = stem, 2
        while name in named:
            name, suffix = f"{stem}-{suffix}", suffix + 1
        named[name] = item
    return named


def _runs_values(value: Any) -> Any:
    if isinstance(value, dict):
        return {key: _run_from_string(item) for key, item in value.items()}
    return value


class CalibrationSpec(StrictModel):
    """The calibration stretch.

    Parameters
    ----------
    run
        Name of the run (a key of ``runs``) to calibrate on; default the first.
    start_m
        Milepost where the stretch starts [m].
    length_m
        Length of the stretch [m]; the paper's is 156.5 m.
    """

    run: str | None = None
    start_m: float
    length_m: Annotated[float, Field(gt=0)] = 156.5

    @property
    def end_m(self) -> float:
        return self.start_m + self.length_m


class ValidationSpec(StrictModel):
    """The validation window (must not overlap the stretch unless allowed).

    Parameters
    ----------
    runs
        Runs (keys of ``runs``) to validate on; default the calibration run.
    start_m, end_m
        Window [m], ``start_m < end_m``.
    allow_overlap
        Allow the window to overlap the calibration stretch on the same run
        (then every figure of that case is flattered: say so).
    """

    runs: list[str] | None = None
    start_m: float
    end_m: float
    allow_overlap: bool = False

    @model_validator(mode="after")
    def _ordered(self) -> "ValidationSpec":
        if not self.start_m < self.end_m:
            raise ValueError(f"validation window must have start_m < end_m, got {self.start_m} >= {self.end_m}")
        return self


class ParameterSpec(StrictModel):
    """Which parameters are fitted.

    Parameters
    ----------
    free
        Parameters to fit; default (null) the calibration's default set.
    frozen
        Parameters held fixed, each at the given value or, with null, at its
        starting value (the paper's Table 2 / the run's vehicle block).
    """

    free: list[ParameterName] | None = None
    frozen: dict[ParameterName, float | None] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _disjoint(self) -> "ParameterSpec":
        both = sorted(set(self.free or ()) & set(self.frozen))
        if both:
            raise ValueError(f"parameters both free and frozen: {', '.join(both)}")
        if self.free is not None and len(set(self.free)) != len(self.free):
            raise ValueError("parameters.free lists a parameter twice")
        return self


class Prior(StrictModel):
    """A weak prior (and bounds) on one parameter, in the parameter's units.

    Gaussian with mean ``mean`` and standard deviation ``sd`` (or
    ``relative_sd`` times ``|mean|``), truncated to ``[min, max]``; with no
    standard deviation, uniform on ``[min, max]``.

    Parameters
    ----------
    mean
        Centre; null = the run's value (run.yaml vehicle block, else Table 3
        / Table 2).
    sd
        Standard deviation [units of the parameter].
    relative_sd
        Standard deviation as a fraction of ``|mean|`` [-].
    min, max
        Bounds of the search [units of the parameter], ``min < max``.
    """

    mean: float | None = None
    sd: Annotated[float, Field(gt=0)] | None = None
    relative_sd: Annotated[float, Field(gt=0)] | None = None
    min: float | None = None
    max: float | None = None

    @model_validator(mode="after")
    def _consistent(self) -> "Prior":
        if self.sd is not None and self.relative_sd is not None:
            raise ValueError("give sd or relative_sd, not both")
        if self.sd is None and self.relative_sd is None and (self.min is None or self.max is None):
            raise ValueError("give sd or relative_sd, or both min and max (a uniform prior)")
        if self.min is not None and self.max is not None and not self.min < self.max:
            raise ValueError(f"bounds must have min < max, got min={self.min} >= max={self.max}")
        if self.mean is not None:
            if self.min is not None and self.mean < self.min or self.max is not None and self.mean > self.max:
                raise ValueError(f"mean {self.mean} lies outside [min, max]")
        return self


class ModelSpec(StrictModel):
    """The forward model.

    Parameters
    ----------
    variant
        Model variant of the calibration (``paper`` is the faithful one);
        null = the calibration's default variant.
    smoothing_width_rad_per_m
        Width of the smoothed breakpoints and phase cut-off [rad/m]; null =
        the calibration's default.
    """

    variant: str | None = None
    smoothing_width_rad_per_m: Annotated[float, Field(gt=0)] | None = None

    @field_validator("variant")
    @classmethod
    def _known_variant(cls, value: str | None) -> str | None:
        variants = known_model_variants()
        if value is not None and variants and value not in variants:
            raise ValueError(f"unknown model variant {value!r}{_suggestion(value, variants)}")
        return value


class _CaseFields(StrictModel):
    runs: Annotated[
        dict[RunName, RunSpec], BeforeValidator(_runs_values), BeforeValidator(_runs_mapping), Field(min_length=1)
    ]
    rails: list[Literal["left", "right"]] = Field(default_factory=lambda: ["left", "right"], min_length=1)
    calibration: CalibrationSpec
    validation: ValidationSpec
    method: Literal["hybrid", "optuna", "casadi"] = "hybrid"
    sampler: Literal["tpe", "cmaes"] = "cmaes"
    trials: Annotated[int, Field(ge=1)] | None = None
    parameters: ParameterSpec = Field(default_factory=ParameterSpec)
    priors: dict[ParameterName, Prior] = Field(default_factory=dict)
    model: ModelSpec = Field(default_factory=ModelSpec)

    @field_validator("rails")
    @classmethod
    def _unique_rails(cls, value: list[str]) -> list[str]:
        if len(set(value)) != len(value):
            raise ValueError("rails lists a rail twice")
        return value

    # as given (before defaults are filled in), so that a sweep of calibration.run
    # also moves a validation.runs that was left to default
    _given_runs: tuple[str | None, list[str] | None] = PrivateAttr(default=(None, None))

    @model_validator(mode="after")
    def _resolve_run_names(self) -> "_CaseFields":
        names = list(self.runs)
        self._given_runs = (self.calibration.run, list(self.validation.runs) if self.validation.runs is not None else None)
        if self.calibration.run is None:
            self.calibration.run = names[0]
        elif self.calibration.run not in self.runs:
            raise ValueError(
                f"calibration.run {self.calibration.run!r} is not a key of runs{_suggestion(self.calibration.run, names)}"
            )
        if self.validation.runs is None:
            self.validation.runs = [self.calibration.run]
        for name in self.validation.runs:
            if name not in self.runs:
                raise ValueError(f"validation.runs: {name!r} is not a key of runs{_suggestion(name, names)}")
        overlap = (
            self.calibration.run in self.validation.runs
            and self.calibration.start_m < self.validation.end_m
            and self.validation.start_m < self.calibration.end_m
        )
        if overlap and not self.validation.allow_overlap:
            raise ValueError(
                f"calibration stretch {self.calibration.start_m:g}-{self.calibration.end_m:g} m overlaps the "
                f"validation window {self.validation.start_m:g}-{self.validation.end_m:g} m on run "
                f"{self.calibration.run!r}; move one, or set validation.allow_overlap: true to insist"
            )
        frozen_with_prior = sorted(set(self.parameters.frozen) & set(self.priors))
        if frozen_with_prior:
            raise ValueError(f"frozen parameters cannot have priors: {', '.join(frozen_with_prior)}")
        return self


class CaseConfig(_CaseFields):
    """One fully resolved case: what a case runner receives as ``config``.

    The same keys as an :class:`Experiment` (see there), with one ``seed``
    and no ``sweep``.
    """

    seed: int = 0


class SweepSpec(StrictModel):
    """The ``sweep:`` block; keys are dotted keys of a case.

    Parameters
    ----------
    grid
        Key -> list of values; the cases are every combination.
    zip
        Key -> list of values, all lists of one length; case i takes the
        i-th value of each.
    cases
        A list of partial cases (dotted key -> value).
    """

    grid: dict[str, list[Any]] = Field(default_factory=dict)
    zip: dict[str, list[Any]] = Field(default_factory=dict)
    cases: list[dict[str, Any]] = Field(default_factory=list)

    @model_validator(mode="after")
    def _shape(self) -> "SweepSpec":
        for block in ("grid", "zip"):
            for key, values in getattr(self, block).items():
                if not values:
                    raise ValueError(f"sweep.{block}.{key}: the list of values is empty")
        lengths = {key: len(values) for key, values in self.zip.items()}
        if len(set(lengths.values())) > 1:
            listing = ", ".join(f"{key} ({n})" for key, n in lengths.items())
            raise ValueError(f"sweep.zip: the lists must have one length, got {listing}")
        for index, case in enumerate(self.cases):
            if not case:
                raise ValueError(f"sweep.cases[{index}] is empty")
        seen: dict[str, str] = {}
        for block, keys in (("grid", self.grid), ("zip", self.zip)):
            for key in keys:
                if key in seen:
                    raise ValueError(f"sweep: {key!r} is varied in both sweep.{seen[key]} and sweep.{block}")
                seen[key] = block
        for index, case in enumerate(self.cases):
            for key in case:
                if key in seen:
                    raise ValueError(f"sweep.cases[{index}]: {key!r} is already varied in sweep.{seen[key]}")
        if not (self.grid or self.zip or self.cases):
            raise ValueError("sweep: give at least one of grid, zip or cases")
        return self

    def keys(self) -> list[str]:
        """Every dotted key the sweep varies, in file order."""
        keys = list(self.grid) + list(self.zip)
        for case in self.cases:
            keys += [key for key in case if key not in keys]
        return keys


class PlotSpec(StrictModel):
    """Summary plots.

    Parameters
    ----------
    enabled
        Write ``plots/`` at the end of the sweep.
    metrics
        Columns of the results table to plot against each swept variable,
        as shell patterns, case-insensitive (``metric.*.rmse_d1_mm``,
        ``cost.*``, ``wall_time_s``).
    pool
        Swept keys to treat as replicates, like the seeds: pooled into the
        error bars instead of drawn as series or plotted against (for
        example ``calibration.run`` over realisations of one line).
    """

    enabled: bool = True
    metrics: list[str] = Field(default_factory=lambda: ["metric.*", "cost*"], min_length=1)
    pool: list[str] = Field(default_factory=list)


class Experiment(_CaseFields):
    """An experiment file.

    Parameters
    ----------
    name
        Name of the experiment (letters, digits, ``.``, ``_``, ``-``): the
        default output folder is ``out/sweeps/<name>``.
    description
        The question the experiment answers.
    runs
        Named runs: ``name: alicante-l1`` (a shipped line), ``name: path``
        or ``name: {path: ...}`` (a run folder, relative to this file), or
        ``name: {simulate: {base: alicante-l1, seed: 2, overrides: {...}}}``.
        A list is accepted too (names are made from the lines and folders).
    rails
        Rails to calibrate and validate: ``[left, right]`` by default.
    calibration
        The stretch: ``run``, ``start_m``, ``length_m`` (default 156.5).
    validation
        The window: ``runs``, ``start_m``, ``end_m``, ``allow_overlap``.
    method
        ``hybrid`` (Optuna then IPOPT, default), ``optuna`` or ``casadi``
        (IPOPT alone from the starting values).
    sampler
        Optuna sampler: ``cmaes`` (default, the calibration's) or ``tpe``.
    trials
        Optuna trials of the global stage per rail; null (default) = the
        calibration's default for the method.
    seed, seeds
        One seed, or a list of seeds: every case runs once per seed.
    parameters
        ``free`` (list) and ``frozen`` (name -> value or null).
    priors
        Parameter name -> :class:`Prior`.
    model
        ``variant`` and ``smoothing_width_rad_per_m``.
    sweep
        :class:`SweepSpec`: what varies.
    plots
        :class:`PlotSpec`.
    """

    name: Annotated[str, Field(pattern=_NAME_PATTERN)]
    description: str = ""
    seed: int | None = None
    seeds: Annotated[list[int], Field(min_length=1)] | None = None
    sweep: SweepSpec | None = None
    plots: PlotSpec = Field(default_factory=PlotSpec)

    _source: Path | None = PrivateAttr(default=None)
    _base_dir: Path | None = PrivateAttr(default=None)

    @model_validator(mode="after")
    def _pooled_keys_swept(self) -> "Experiment":
        swept = self.sweep.keys() if self.sweep is not None else []
        for key in self.plots.pool:
            if key not in swept:
                raise ValueError(f"plots.pool: {key!r} is not a swept key{_suggestion(key, swept)}")
        return self

    @model_validator(mode="after")
    def _seeds(self) -> "Experiment":
        if self.seed is not None and self.seeds is not None:
            raise ValueError("give seed or seeds, not both")
        if self.seeds is not None and len(set(self.seeds)) != len(self.seeds):
            raise ValueError("seeds lists a seed twice")
        if self.sweep is not None and "seed" in self.sweep.keys() and self.seeds is not None:
            raise ValueError("the sweep varies 'seed' and 'seeds' is given too: keep one")
        return self

    @property
    def source(self) -> Path | None:
        """The experiment file, if loaded from one."""
        return self._source

    @property
    def base_dir(self) -> Path | None:
        """Folder against which relative paths resolve."""
        return self._base_dir

    def seed_list(self) -> list[int]:
        """The seeds each case runs with."""
        if self.seeds is not None:
            return list(self.seeds)
        return [self.seed if self.seed is not None else 0]

    def base_case(self) -> dict[str, Any]:
        """The case fields (JSON types), before sweeping and without a seed."""
        data = dump_case(self)
        data["calibration"]["run"], data["validation"]["runs"] = self._given_runs
        return {key: data[key] for key in CASE_KEYS if key != "seed"}


def dump_case(model: BaseModel) -> dict[str, Any]:
    """JSON-typed dump of a case (or experiment); run specs without their unset (null) keys."""
    data = model.model_dump(mode="json")
    runs = data.get("runs") or {}
    for name, spec in runs.items():
        spec = {key: value for key, value in spec.items() if value is not None}
        if isinstance(spec.get("simulate"), dict):
            spec["simulate"] = {key: value for key, value in spec["simulate"].items() if value is not None}
        runs[name] = spec
    return data


#: Top-level keys of a resolved case.
CASE_KEYS = tuple(CaseConfig.model_fields)

_EXPERIMENT_ONLY = ("name", "description", "seeds", "sweep", "plots")


# ---------------------------------------------------------------------------
# Errors: one line per problem, dotted key, suggestion
# ---------------------------------------------------------------------------


def _unwrap(annotation: Any) -> Any:
    """Strip Annotated and Optional (X | None) from a type annotation."""
    while True:
        origin = typing.get_origin(annotation)
        if origin is Annotated:
            annotation = typing.get_args(annotation)[0]
            continue
        if origin in (Union, types.UnionType):
            members = [a for a in typing.get_args(annotation) if a is not type(None)]
            if len(members) == 1:
                annotation = members[0]
                continue
        return annotation


def _is_model(annotation: Any) -> bool:
    return isinstance(annotation, type) and issubclass(annotation, BaseModel)


def _model_at(root: type[BaseModel], parts: typing.Sequence[Any]) -> Any:
    """The annotation reached by walking ``parts`` (field names, keys, indices) from ``root``."""
    annotation: Any = root
    for part in parts:
        annotation = _unwrap(annotation)
        if _is_model(annotation):
            field = annotation.model_fields.get(part) if isinstance(part, str) else None
            if field is None:
                return None
            annotation = field.annotation
        elif typing.get_origin(annotation) is dict:
            annotation = typing.get_args(annotation)[1]
        elif typing.get_origin(annotation) is list:
            annotation = typing.get_args(annotation)[0]
        else:
            return None
    return _unwrap(annotation)


def _dotted(loc: typing.Sequence[Any]) -> str:
    text = ""
    for part in loc:
        if part == "[key]":
            continue
        if isinstance(part, int):
            text += f"[{part}]"
        else:
            text += ("." if text else "") + str(part)
    return text or "(top level)"


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def format_validation_error(error: ValidationError, root: type[BaseModel], prefix: str = "") -> list[str]:
    """One line per problem of a pydantic error: dotted key, what is wrong, a suggestion.

    Parameters
    ----------
    error
        The pydantic error.
    root
        The model that was validated (to find the keys allowed where an
        unknown key was met).
    prefix
        Dotted key under which ``root`` sits (for nested reports).
    """
    lines = []
    for item in error.errors(include_url=False):
        loc = list(item["loc"])
        where = _dotted(([prefix] if prefix else []) + loc)
        kind = item["type"]
        if kind == "extra_forbidden":
            parent = _model_at(root, loc[:-1])
            known = list(parent.model_fields) if _is_model(parent) else []
            parent_key = _dotted(([prefix] if prefix else []) + loc[:-1])
            lead = "" if parent_key == "(top level)" else parent_key + "."
            lines.append(f"{where}: unknown key{_suggestion(str(loc[-1]), known, lead)}")
        elif "[key]" in loc and str(item.get("msg", "")).startswith("Value error, unknown parameter"):
            parent_key = _dotted(([prefix] if prefix else []) + loc[: loc.index("[key]") - 1])
            name = str(loc[loc.index("[key]") - 1])
            lines.append(f"{where}: unknown parameter{_suggestion(name, known_parameter_names(), parent_key + '.')}")
        elif kind == "missing":
            lines.append(f"{where}: required key is missing")
        else:
            message = item["msg"]
            if message.startswith("Value error, "):
                message = message[len("Value error, ") :]
            elif message.startswith("Assertion failed, "):
                message = message[len("Assertion failed, ") :]
            if kind not in ("value_error", "assertion_error") and "input" in item:
                message += f" (got {_short(item['input'])})"
            lines.append(f"{where}: {message}")
    return lines


# ---------------------------------------------------------------------------
# Dotted keys
# ---------------------------------------------------------------------------


def _key_segments(key: str, root: type[BaseModel] = CaseConfig) -> tuple[list[Any], str | None]:
    """Split a dotted key into the segments of the case dict, or say why it is invalid.

    A free-form mapping (``simulate.overrides``) takes the rest of the key as
    one (dotted) key of its own. The reason, if any, does not repeat the key.
    """
    if not isinstance(key, str) or not key:
        return [], "not a dotted key"
    parts = key.split(".")
    segments: list[Any] = []
    annotation: Any = root
    index = 0
    while index < len(parts):
        part = parts[index]
        annotation = _unwrap(annotation)
        here = ".".join(parts[:index])
        if _is_model(annotation):
            fields = annotation.model_fields
            if part not in fields:
                return [], "unknown key" + _key_suggestion(parts, index, list(fields), root)
            segments.append(part)
            annotation = fields[part].annotation
        elif typing.get_origin(annotation) is dict:
            key_type, value_type = typing.get_args(annotation)
            if _unwrap(value_type) is Any:  # free-form: the rest is one key
                segments.append(".".join(parts[index:]))
                return segments, None
            if typing.get_origin(key_type) is Annotated:
                try:
                    for validator in typing.get_args(key_type)[1:]:
                        if isinstance(validator, AfterValidator):
                            validator.func(part)
                except ValueError as problem:
                    return [], str(problem)
            segments.append(part)
            annotation = value_type
        elif typing.get_origin(annotation) is list:
            if not part.isdigit():
                return [], f"{here} is a list, so {part!r} must be an index"
            segments.append(int(part))
            annotation = typing.get_args(annotation)[0]
        else:
            return [], f"{here} is a value, not a block of keys"
        index += 1
    return segments, None


def _key_suggestion(parts: list[str], index: int, fields: list[str], root: type[BaseModel]) -> str:
    """Suggest whole dotted keys: the close field names, with the rest of the key if it then fits."""
    suggestions = []
    for candidate in close_names(parts[index], fields, count=2):
        whole = ".".join(parts[:index] + [candidate] + parts[index + 1 :])
        if _key_segments(whole, root)[1] is None:
            suggestions.append(whole)
        else:
            suggestions.append(".".join(parts[:index] + [candidate]))
    if suggestions:
        return "; did you mean " + " or ".join(repr(s) for s in suggestions) + "?"
    lead = ".".join(parts[:index])
    return f" (known{' in ' + lead if lead else ''}: {', '.join(fields)})"


def check_dotted_key(key: str) -> str | None:
    """Return why ``key`` is not a dotted key of a case, or None if it is.

    >>> check_dotted_key("calibration.lenght_m")
    "unknown key 'calibration.lenght_m'; did you mean 'calibration.length_m'?"
    """
    problem = _key_segments(key)[1]
    if problem is None:
        return None
    if problem.startswith("unknown key"):
        return f"unknown key {key!r}" + problem[len("unknown key") :]
    return f"{key!r}: {problem}"


def get_dotted(data: dict[str, Any], key: str) -> Any:
    """Value of a dotted key in a case dict (KeyError if absent)."""
    segments, problem = _key_segments(key)
    if problem:
        raise KeyError(check_dotted_key(key))
    value: Any = data
    for segment in segments:
        value = value[segment]
    return value


def set_dotted(data: dict[str, Any], key: str, value: Any) -> dict[str, Any]:
    """A deep copy of ``data`` with the dotted ``key`` set to ``value``.

    Missing blocks on the way are created as empty mappings; list indices
    must exist.
    """
    segments, problem = _key_segments(key)
    if problem:
        raise KeyError(check_dotted_key(key))
    return set_path(data, segments, value, key=key)


# ---------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------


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
                    problem = _key_segments(key)[1] if isinstance(key, str) else "not a dotted key"
                    if problem is None and key.split(".")[0] in _EXPERIMENT_ONLY:
                        problem = f"{key!r} cannot be swept"
                    if problem:
                        problems.append(f"sweep.{block}.{key}: {problem}")
                    if not isinstance(values, list):
                        problems.append(f"sweep.{block}.{key}: give a list of values, got {_short(values)}")
        cases = sweep.get("cases")
        if isinstance(cases, list):
            for index, case in enumerate(cases):
                if not isinstance(case, dict):
                    problems.append(f"sweep.cases[{index}]: give a mapping of dotted keys to values")
                    continue
                for key in case:
                    problem = _key_segments(key)[1] if isinstance(key, str) else "not a dotted key"
                    if problem:
                        problems.append(f"sweep.cases[{index}].{key}: {problem}")
    try:
        experiment = Experiment.model_validate(data, context=context)
    except ValidationError as error:
        problems += [line for line in format_validation_error(error, Experiment) if not _is_sweep_duplicate(line, problems)]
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
    from trackcal.io.text import read_utf8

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
