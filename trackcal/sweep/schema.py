"""The experiment file's schema: pydantic models of a case and of an experiment.

:class:`CaseConfig` is one fully resolved case (what a case runner gets as
``config``); :class:`Experiment` is an experiment file: the case's keys,
the seeds, the ``sweep:`` block (:class:`SweepSpec`) and the plots
(:class:`PlotSpec`). Every model is strict (``extra='forbid'``); relative run
paths resolve against the ``base_dir`` of the validation context. Loading
and the error messages are :mod:`trackcal.sweep.experiments`.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated, Any, Callable, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    Field,
    PrivateAttr,
    ValidationInfo,
    field_validator,
    model_validator,
)

from trackcal.io.documents import StrictModel
from trackcal.model.names import close_names
from trackcal.sweep.names import (
    LineName,
    ParameterName,
    RunName,
    check_known_name,
    known_lines,
    known_model_variants,
    name_suggestion,
)

__all__ = [
    "CASE_KEYS",
    "EXPERIMENT_ONLY",
    "METHODS",
    "SAMPLERS",
    "CalibrationSpec",
    "CaseConfig",
    "Experiment",
    "ModelSpec",
    "ParameterSpec",
    "PlotSpec",
    "Prior",
    "RunSpec",
    "SimulationSpec",
    "SweepSpec",
    "ValidationSpec",
    "dump_case",
]

METHODS = ("hybrid", "optuna", "casadi")
SAMPLERS = ("tpe", "cmaes")

_NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]*$"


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


def _existing_path(value: str | None, info: ValidationInfo, exists: Callable[[Path], bool], what: str) -> str | None:
    """The path resolved against the file's folder; with a folder to resolve against, it must exist."""
    if value is None:
        return None
    resolved = _resolve_path(value, info)
    if _base_dir(info) is not None and not exists(Path(resolved)):
        raise ValueError(f"{what} {resolved} does not exist")
    return resolved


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

    base: LineName | None = None
    config: str | None = None
    seed: int | None = None
    overrides: dict[str, Any] = Field(default_factory=dict)

    @field_validator("config")
    @classmethod
    def _config_path(cls, value: str | None, info: ValidationInfo) -> str | None:
        return _existing_path(value, info, Path.is_file, "simulator config")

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

    line: LineName | None = None
    path: str | None = None
    simulate: SimulationSpec | None = None

    @field_validator("path")
    @classmethod
    def _run_folder(cls, value: str | None, info: ValidationInfo) -> str | None:
        return _existing_path(value, info, Path.is_dir, "run folder")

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
    passes
        More runs (keys of ``runs``) over the stretch that join the chain
        calibration (``calibrate --chain-passes all``: one chain for all, an
        offset per pass; a run without trolley.csv is compared with the
        calibration run's survey). Default none: the chain on ``run`` alone.
    """

    run: str | None = None
    start_m: float
    length_m: Annotated[float, Field(gt=0)] = 156.5
    passes: list[str] = Field(default_factory=list)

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
        if value is not None and variants:
            check_known_name(value, variants, "model variant")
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
        self._given_runs = (
            self.calibration.run,
            list(self.validation.runs) if self.validation.runs is not None else None,
        )
        if self.calibration.run is None:
            self.calibration.run = names[0]
        elif self.calibration.run not in self.runs:
            raise ValueError(
                f"calibration.run {self.calibration.run!r} is not a key "
                f"of runs{name_suggestion(self.calibration.run, names)}"
            )
        for name in self.calibration.passes:
            if name not in self.runs:
                raise ValueError(f"calibration.passes: {name!r} is not a key of runs{name_suggestion(name, names)}")
            if name == self.calibration.run:
                raise ValueError(
                    f"calibration.passes: {name!r} is the calibration run itself; list only the other passes"
                )
        if self.validation.runs is None:
            self.validation.runs = [self.calibration.run]
        for name in self.validation.runs:
            if name not in self.runs:
                raise ValueError(f"validation.runs: {name!r} is not a key of runs{name_suggestion(name, names)}")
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
                raise ValueError(f"plots.pool: {key!r} is not a swept key{name_suggestion(key, swept)}")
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

EXPERIMENT_ONLY = ("name", "description", "seeds", "sweep", "plots")
