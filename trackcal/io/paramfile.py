"""Parameter files: calibrated parameters per rail with units and provenance (YAML).

Layout (``format: trackcal-parameters/1``)::

    format: trackcal-parameters/1
    kind: calibrated
    variant: paper                      # or sensor (trackcal.calib.variants)
    phase_convention: paper             # a, b as in the paper's Table 2
    smoothing_width_rad_per_m: 0.02     # width of L and P used (null = exact)
    rails:
      right:
        filter: {k_a_rad_per_m: ..., ..., phase_offset_rad: ...}   # paper variant
        sensor: {sensor_corner_hz: ..., second_corner_ratio: ..., gain: ...,
                 longest_wavelength_m: ..., lowest_frequency_hz: ...}
        vehicle: {m1_kg: ..., m2_kg: ..., k1_N_per_m: ..., k2_N_per_m: ..., c2_N_s_per_m: ..., wheelbase_m: ...}
        position_offset_m: 0.0
      left: ...
    provenance:
      data_sha256: ...            # trackcal.io.atomic.run_sha256 of the run folder
      run: ...                    # path or name
      stretch_m: [A, B]
      method: hybrid
      seed: 0
      objective_mm2: ...          # sum over the rails
      model_variant: paper
      smoothing_width_rad_per_m: 0.02
      versions: {trackcal: ..., numpy: ..., scipy: ..., casadi: ..., optuna: ..., python: ...}
      created_utc: 2026-...Z
      rails: {right: {objective_mm2: ..., misfit_rms_mm: ..., free: [...], window_m: [..], ...}}

An optional ``timing`` block holds the acquisition system's delay, which
belongs to the system (receiver, filters, clocks), not to a run, and is
applied on every run processed with the file
(:func:`trackcal.workflows.process.process_run` shifts the GPS fixes by it,
which moves a run by ``v * delay_s`` along its travel, the sign following
the direction)::

    timing:
      delay_s: 0.1512                 # GPS positions lag the accelerations by this [s]
      delay_standard_error_s: 0.011   # null where the data did not separate it
      method: random_effects          # random_effects | within_passes | prior | given
      separable: true
      assumption: the 4 passes' GPS biases are independent, mean 0, 0.50 m rms; ...
      diagnostics: {within_delay_s: ..., within_condition_number: ..., ...}
      runs:                           # the passes it was measured on
        - {run: ..., data_sha256: ..., travel: decreasing, speed_m_per_s: [..], bias_m: ..., lags_m: [..]}

Each pass's own bias (metres, that day's GPS) is recorded there and not
applied to other runs. Files without the block load as before (no delay).

Numbers are written with Python's shortest round-trip ``repr`` (PyYAML's
float representer), so load -> save -> load gives the same values. Unknown
keys are errors that name the key path and suggest the right name. Writes
are atomic (a temporary file in the same folder, then ``os.replace``).

The shipped sets of ``data/parameters`` (``kind: filter`` with a ``rails``
block of the 11 filter parameters, ``kind: vehicle`` with a ``vehicle``
block) load through the same :func:`load_parameter_set`;
:func:`paper_parameters` combines Table 2 and Table 3.
"""

from __future__ import annotations

import datetime as _datetime
import functools
import importlib.metadata
import json
import platform
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from trackcal.model.parameters import FILTER_FIELDS, VEHICLE_FIELDS, FilterParameters, VehicleParameters
from trackcal.io.atomic import atomic_write_text
from trackcal.errors import InputError
from trackcal import __version__
from trackcal.io.shipped import PARAMETERS_DIR
from trackcal.io.fields import boolean, check_keys, choice, number, require_mapping
from trackcal.io.text import read_utf8

__all__ = [
    "read_document",
    "FORMAT",
    "RailParameters",
    "SystemTiming",
    "TIMING_METHODS",
    "CalibratedParameters",
    "load_parameter_set",
    "load_parameters",
    "save_parameters",
    "paper_parameters",
    "from_calibration",
    "software_versions",
    "TABLE2_FILE",
    "TABLE3_FILE",
    "table2_filters",
    "table3_vehicle",
    "start_values",
]

FORMAT = "trackcal-parameters/1"
TABLE2_FILE = "real_vibroengineering_table2_filter.yaml"
TABLE3_FILE = "real_vibroengineering_table3_vehicle.yaml"
VARIANT_BLOCKS = {"paper": "filter", "sensor": "sensor"}
SENSOR_FIELDS = ("sensor_corner_hz", "second_corner_ratio", "gain", "longest_wavelength_m", "lowest_frequency_hz")
_TOP_KEYS = (
    "format",
    "kind",
    "variant",
    "phase_convention",
    "smoothing_width_rad_per_m",
    "rails",
    "timing",
    "provenance",
    "source",
)
_TIMING_KEYS = ("delay_s", "delay_standard_error_s", "method", "separable", "assumption", "diagnostics", "runs")
TIMING_METHODS = ("random_effects", "within_passes", "prior", "given")


@dataclass
class RailParameters:
    """The parameters of one rail.

    Attributes
    ----------
    values
        The variant's own parameters by name (the 11 filter parameters for
        ``paper``; sensor corner(s) and gain for ``sensor``).
    vehicle
        Quarter-bogie with the calibrated k1, c2; ``None`` where the set has
        none (take the run's).
    position_offset_m
        Recorded minus true milepost of the inertial data [m].
    """

    values: dict[str, float]
    vehicle: VehicleParameters | None = None
    position_offset_m: float = 0.0

    @property
    def filter(self) -> FilterParameters | None:
        """The paper model's FilterParameters, or None for other variants."""
        if not all(name in self.values for name in FILTER_FIELDS):
            return None
        return FilterParameters(**{name: float(self.values[name]) for name in FILTER_FIELDS})

    def all_values(self) -> dict[str, float]:
        """Values by name as the calibration names them (variant, vehicle k1/c2, offset)."""
        out = dict(self.values)
        if self.vehicle is not None:
            out["k1_N_per_m"] = float(self.vehicle.k1_N_per_m)
            out["c2_N_s_per_m"] = float(self.vehicle.c2_N_s_per_m)
        out["position_offset_m"] = float(self.position_offset_m)
        return out


@dataclass
class SystemTiming:
    """The acquisition system's delay (the parameter file's ``timing`` block).

    Attributes
    ----------
    delay_s
        The GPS positions lag the accelerations by this [s]: processing
        shifts the fixes' times by ``-delay_s`` (GPS latency minus the
        acquisition's filter and clock delays).
    delay_standard_error_s
        Its standard error [s]; None where it was not estimated.
    method
        How it was found (:data:`TIMING_METHODS`).
    separable
        Whether the calibration data separated it from the passes' GPS biases.
    assumption
        What was assumed, in words.
    diagnostics
        Figures of the estimate (condition number, speed spread, the other estimates).
    runs
        The passes it was measured on (run, hash, travel, speeds, bias, lags).
    """

    delay_s: float
    delay_standard_error_s: float | None = None
    method: str = "given"
    separable: bool = True
    assumption: str = ""
    diagnostics: dict[str, Any] = field(default_factory=dict)
    runs: list[dict[str, Any]] = field(default_factory=list)

    def to_document(self) -> dict[str, Any]:
        return {
            "delay_s": float(self.delay_s),
            "delay_standard_error_s": None
            if self.delay_standard_error_s is None
            else float(self.delay_standard_error_s),
            "method": self.method,
            "separable": bool(self.separable),
            "assumption": self.assumption,
            "diagnostics": _plain(self.diagnostics),
            "runs": _plain(self.runs),
        }


@dataclass
class CalibratedParameters:
    """A parameter set: per rail, with the variant, smoothing width and provenance."""

    variant: str
    rails: dict[str, RailParameters]
    smoothing_width_rad_per_m: float | None = None
    provenance: dict[str, Any] = field(default_factory=dict)
    kind: str = "calibrated"
    source: Path | None = None
    vehicle: VehicleParameters | None = None  # set-wide vehicle (kind: vehicle files)
    timing: SystemTiming | None = None  # the system delay; None: not calibrated (no delay applied)

    @property
    def filters(self) -> dict[str, FilterParameters]:
        """Per rail FilterParameters (paper variant), as :func:`trackcal.workflows.process.process_run` takes them."""
        out = {}
        for rail, parameters in self.rails.items():
            f = parameters.filter
            if f is not None:
                out[rail] = f
        return out

    def vehicle_for(self, rail: str, default: VehicleParameters | None = None) -> VehicleParameters | None:
        """The rail's vehicle, else the set's, else ``default``."""
        parameters = self.rails.get(rail)
        if parameters is not None and parameters.vehicle is not None:
            return parameters.vehicle
        return self.vehicle or default

    def to_document(self) -> dict[str, Any]:
        """The YAML mapping (plain Python types)."""
        document: dict[str, Any] = {
            "format": FORMAT,
            "kind": self.kind,
            "variant": self.variant,
            "phase_convention": "paper",
            "smoothing_width_rad_per_m": _plain(self.smoothing_width_rad_per_m),
            "rails": {},
        }
        block = VARIANT_BLOCKS.get(self.variant, self.variant)
        for rail, parameters in self.rails.items():
            entry: dict[str, Any] = {block: {name: float(value) for name, value in parameters.values.items()}}
            if parameters.vehicle is not None:
                entry["vehicle"] = {name: float(value) for name, value in parameters.vehicle.as_dict().items()}
            entry["position_offset_m"] = float(parameters.position_offset_m)
            document["rails"][rail] = entry
        if self.timing is not None:
            document["timing"] = self.timing.to_document()
        document["provenance"] = _plain(self.provenance)
        return document


# ------------------------------------------------------------------ write
def save_parameters(path: str | Path, parameters: CalibratedParameters) -> Path:
    """Write ``parameters`` to ``path`` atomically (YAML)."""
    path = Path(path)
    text = "# trackcal parameter file: calibrated parameters per rail, units in the keys.\n"
    text += yaml.safe_dump(parameters.to_document(), sort_keys=False, allow_unicode=True, default_flow_style=False)
    return atomic_write_text(path, text)


# ------------------------------------------------------------------- read
def load_parameters(path: str | Path) -> CalibratedParameters:
    """Read a parameter file written by :func:`save_parameters` (strict)."""
    path = Path(path)
    document = read_document(path)
    if document.get("format") != FORMAT:
        raise InputError(path, f"format must be {FORMAT!r}, got {document.get('format')!r}", column="format")
    return _parse_calibrated(document, path)


def load_parameter_set(path: str | Path) -> CalibratedParameters:
    """Read any parameter set: a calibrated file, or a shipped ``kind: filter`` / ``kind: vehicle`` set.

    A bare file name is looked up in ``data/parameters`` when it does not
    exist as given.
    """
    path = Path(path)
    if not path.exists() and not path.is_absolute() and len(path.parts) == 1:
        if (PARAMETERS_DIR / path).exists():
            path = PARAMETERS_DIR / path
    document = read_document(path)
    kind = document.get("kind")
    if document.get("format") == FORMAT or kind == "calibrated":
        if document.get("format") != FORMAT:
            raise InputError(path, f"format must be {FORMAT!r}, got {document.get('format')!r}", column="format")
        return _parse_calibrated(document, path)
    if kind == "filter":
        check_keys(document, ("source", "kind", "phase_convention", "rails", "numpy_convention"), path, "")
        _check_convention(document, path)
        rails = {}
        for rail, block in require_mapping(document.get("rails"), path, "rails").items():
            rails[str(rail)] = RailParameters(values=_filter_values(block, path, f"rails.{rail}"))
        return CalibratedParameters(
            variant="paper",
            rails=rails,
            smoothing_width_rad_per_m=None,
            provenance={"source": document.get("source")},
            kind="filter",
            source=path,
        )
    if kind == "vehicle":
        check_keys(document, ("source", "kind", "vehicle"), path, "")
        vehicle = _vehicle(document.get("vehicle"), path, "vehicle", require_all=True)
        return CalibratedParameters(
            variant="paper",
            rails={},
            provenance={"source": document.get("source")},
            kind="vehicle",
            source=path,
            vehicle=vehicle,
        )
    raise InputError(path, f"unknown kind {kind!r}; expected calibrated, filter or vehicle", column="kind")


def table2_filters() -> dict[str, FilterParameters]:
    """The paper's Table 2 (L(k) and P(k) per rail,
    phase in the paper's convention), from the shipped parameter file."""
    return dict(_table2())


@functools.lru_cache(maxsize=1)
def _table2() -> tuple[tuple[str, FilterParameters], ...]:
    return tuple(load_parameter_set(PARAMETERS_DIR / TABLE2_FILE).filters.items())


def start_values(variant: str, rail: str, initial: Mapping[str, float] | None = None) -> dict[str, float]:
    """Starting values of a calibration: ``initial``, completed for the paper variant by the rail's Table 2.

    The paper variant has no start of its own (its numbers live only in the
    shipped Table 2); rails other than left and right start from the right rail's.
    """
    given = dict(initial or {})
    if variant != "paper":
        return given
    table = table2_filters()
    return {**table.get(rail, table["right"]).as_dict(), **given}


@functools.lru_cache(maxsize=1)
def table3_vehicle() -> VehicleParameters:
    """The paper's Table 3 (quarter-bogie of the Vossloh 4100 tram), from the shipped parameter file."""

    vehicle = load_parameter_set(PARAMETERS_DIR / TABLE3_FILE).vehicle
    assert vehicle is not None  # a kind: vehicle file holds all of them
    return vehicle


def paper_parameters() -> CalibratedParameters:
    """The paper's parameters: Table 2 (filter, per rail) with Table 3 (vehicle), exact model."""

    table2 = load_parameter_set(PARAMETERS_DIR / TABLE2_FILE)
    table3 = load_parameter_set(PARAMETERS_DIR / TABLE3_FILE)
    for rail in table2.rails.values():
        rail.vehicle = table3.vehicle
    return CalibratedParameters(
        variant="paper",
        rails=table2.rails,
        smoothing_width_rad_per_m=None,
        provenance={"source": f"{TABLE2_FILE} (Table 2) and {TABLE3_FILE} (Table 3)"},
        kind="paper",
        source=PARAMETERS_DIR / TABLE2_FILE,
        vehicle=table3.vehicle,
    )


# ------------------------------------------------------ from a calibration
def from_calibration(
    result: Any,
    problems: Mapping[str, Any],
    *,
    run: str | None = None,
    data_sha256: str | None = None,
    extra: Mapping[str, Any] | None = None,
    rail_extra: Mapping[str, Mapping[str, Any]] | None = None,
) -> CalibratedParameters:
    """A parameter set from a :class:`trackcal.calib.result.CalibrationResult` and its problems.

    Parameters
    ----------
    result
        The calibration result.
    problems
        ``{rail: CalibrationProblem}`` that were calibrated.
    run, data_sha256
        The run (path or name) and the hash of its files.
    extra
        More provenance entries (e.g. hold-out errors, the command line).
    rail_extra
        More per-rail provenance entries.
    """
    rails = {}
    variants = {r.variant for r in result.rails.values()}
    if len(variants) != 1:
        raise ValueError(f"one variant per parameter file, got {sorted(variants)}")
    variant = variants.pop()
    widths = {r.smoothing_width_rad_per_m for r in result.rails.values()}
    width = widths.pop() if len(widths) == 1 else None
    rail_provenance = {}
    for rail, rail_result in result.rails.items():
        problem = problems[rail]
        names = [
            name
            for name in problem.parameterisation.specs
            if name not in ("k1_N_per_m", "c2_N_s_per_m", "position_offset_m")
        ]
        rails[rail] = RailParameters(
            values={name: float(rail_result.values[name]) for name in names},
            vehicle=rail_result.vehicle,
            position_offset_m=float(rail_result.values.get("position_offset_m", 0.0)),
        )
        rail_provenance[rail] = {
            "objective_mm2": float(rail_result.cost),
            "misfit_rms_mm": float(rail_result.misfit_rms_mm),
            "gradient_norm": float(rail_result.gradient_norm),
            "evaluations": int(rail_result.evaluations),
            "wall_time_s": float(rail_result.wall_time_s),
            "free": list(rail_result.free),
            "stretch_m": [float(problem.stretch_m[0]), float(problem.stretch_m[1])],
            "window_m": [float(problem.window_m[0]), float(problem.window_m[1])],
            # P(k)'s imposed phase refers to the FFT window's first sample: the
            # pulse it builds sits at this milepost + phase_slope_m.
            "phase_origin_m": float(problem.window_m[0]),
            "band_m": [float(problem.band_m[0]), float(problem.band_m[1])],
            "speed_m_per_s": float(problem.speed_m_per_s),
            "form": problem.form,
            "status": str(rail_result.status),
        }
        rail_provenance[rail].update(dict((rail_extra or {}).get(rail, {})))
    stretches = {tuple(p["stretch_m"]) for p in rail_provenance.values()}
    provenance: dict[str, Any] = {
        "data_sha256": data_sha256,
        "run": run,
        "stretch_m": list(stretches.pop()) if len(stretches) == 1 else None,
        "method": result.method,
        "seed": result.seed,
        "objective_mm2": float(result.cost),
        "model_variant": variant,
        "smoothing_width_rad_per_m": width,
        "wall_time_s": float(result.wall_time_s),
        "versions": software_versions(),
        "created_utc": _datetime.datetime.now(_datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "rails": rail_provenance,
    }
    provenance.update(dict(extra or {}))
    return CalibratedParameters(variant=variant, rails=rails, smoothing_width_rad_per_m=width, provenance=provenance)


def software_versions() -> dict[str, str]:
    """Versions of trackcal and of the numerical libraries, for provenance."""
    versions = {"trackcal": __version__, "python": platform.python_version()}
    for package in ("numpy", "scipy", "casadi", "optuna", "cmaes"):
        try:
            versions[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            versions[package] = "absent"
    return versions


# ---------------------------------------------------------------- helpers
def _parse_calibrated(document: dict, path: Path) -> CalibratedParameters:
    check_keys(document, _TOP_KEYS, path, "", required=("variant", "rails"))
    variant = choice(document["variant"], tuple(VARIANT_BLOCKS), path, "variant")
    _check_convention(document, path)
    width = document.get("smoothing_width_rad_per_m")
    if width is not None:
        width = number(width, path, "smoothing_width_rad_per_m", positive=True)
    block = VARIANT_BLOCKS[variant]
    rails = {}
    for rail, entry in require_mapping(document["rails"], path, "rails").items():
        where = f"rails.{rail}"
        entry = require_mapping(entry, path, where)
        check_keys(entry, (block, "vehicle", "position_offset_m"), path, where, required=(block,))
        if variant == "paper":
            values = _filter_values(entry[block], path, f"{where}.{block}")
        else:
            values = _named_values(entry[block], SENSOR_FIELDS, path, f"{where}.{block}")
        vehicle = _vehicle(entry["vehicle"], path, f"{where}.vehicle") if "vehicle" in entry else None
        offset = number(entry.get("position_offset_m", 0.0), path, f"{where}.position_offset_m")
        rails[str(rail)] = RailParameters(values=values, vehicle=vehicle, position_offset_m=offset)
    provenance = require_mapping(document.get("provenance") or {}, path, "provenance")
    timing = _timing(document["timing"], path) if document.get("timing") is not None else None
    return CalibratedParameters(
        variant=variant,
        rails=rails,
        smoothing_width_rad_per_m=width,
        provenance=provenance,
        kind=str(document.get("kind", "calibrated")),
        source=path,
        timing=timing,
    )


def _timing(block: Any, path: Path) -> SystemTiming:
    block = require_mapping(block, path, "timing")
    check_keys(block, _TIMING_KEYS, path, "timing", required=("delay_s",))
    delay = number(block["delay_s"], path, "timing.delay_s")
    if abs(delay) > 5.0:
        raise InputError(
            path,
            f"a system delay of {delay:g} s is not plausible (GPS latency and filters: well under 1 s)",
            column="timing.delay_s",
        )
    error = block.get("delay_standard_error_s")
    if error is not None:
        error = number(error, path, "timing.delay_standard_error_s")
        if error < 0:
            raise InputError(path, "must not be negative", column="timing.delay_standard_error_s")
    method = choice(block.get("method", "given"), TIMING_METHODS, path, "timing.method")
    separable = boolean(block.get("separable", True), path, "timing.separable")
    diagnostics = require_mapping(block.get("diagnostics") or {}, path, "timing.diagnostics")
    runs = block.get("runs") or []
    if not isinstance(runs, list) or not all(isinstance(item, dict) for item in runs):
        raise InputError(path, "must be a list of mappings", column="timing.runs")
    return SystemTiming(
        delay_s=delay,
        delay_standard_error_s=error,
        method=str(method),
        separable=separable,
        assumption=str(block.get("assumption") or ""),
        diagnostics=diagnostics,
        runs=runs,
    )


def _filter_values(block: Any, path: Path, where: str) -> dict[str, float]:
    values = _named_values(block, FILTER_FIELDS, path, where)
    try:
        FilterParameters(**values).check()
    except ValueError as error:
        raise InputError(path, str(error), column=where) from None
    return values


def _named_values(block: Any, names: tuple[str, ...], path: Path, where: str) -> dict[str, float]:
    block = require_mapping(block, path, where)
    check_keys(block, names, path, where, required=names)
    return {name: number(block[name], path, f"{where}.{name}") for name in names}


def _vehicle(block: Any, path: Path, where: str, require_all: bool = False) -> VehicleParameters:
    block = require_mapping(block, path, where)
    check_keys(block, VEHICLE_FIELDS, path, where, required=VEHICLE_FIELDS if require_all else ())
    values = {name: number(value, path, f"{where}.{name}") for name, value in block.items()}
    try:
        return VehicleParameters.from_dict(values, defaults=None if require_all else table3_vehicle()).check()
    except ValueError as error:
        raise InputError(path, str(error), column=where) from None


def _check_convention(document: dict, path: Path) -> None:
    convention = document.get("phase_convention", "paper")
    if convention != "paper":
        raise InputError(
            path, f"phase_convention must be 'paper' (Table 2's), got {convention!r}", column="phase_convention"
        )


def read_document(path: str | Path) -> dict:
    """A parameter file's mapping as written (YAML, or JSON for a ``.json`` name), before validation.

    Raises
    ------
    InputError
        When the file is missing, unreadable, not YAML/JSON, or not a mapping.
    """

    path = Path(path)
    is_json = path.suffix.lower() == ".json"
    try:
        text = read_utf8(path)
    except FileNotFoundError:
        raise InputError(path, "parameter file not found") from None
    except OSError as error:
        raise InputError(path, f"cannot read: {error.strerror}") from None
    try:
        document = json.loads(text) if is_json else yaml.safe_load(text)
    except (ValueError, yaml.YAMLError) as error:
        raise InputError(path, f"not valid {'JSON' if is_json else 'YAML'}: {error}") from None
    if not isinstance(document, dict):
        raise InputError(path, f"a parameter file must be a mapping, got {type(document).__name__}")
    return document


def _plain(value: Any) -> Any:
    """Plain YAML types (numpy scalars, tuples, paths made plain)."""
    if isinstance(value, dict):
        return {str(key): _plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    if isinstance(value, np.ndarray):
        return [_plain(item) for item in value.tolist()]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, Path):
        return str(value)
    return value
