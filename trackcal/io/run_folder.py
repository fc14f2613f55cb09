"""Read and write run folders (format ``run/1``, ``../shared/run-format.md``) and the toolkit's outputs.

Reading
-------
:func:`read_run` reads a whole run folder into :class:`trackcal.io.run.Run`;
:func:`read_metadata`, :func:`read_accel`, :func:`read_gps` and
:func:`read_trolley` read one file each. Every defect of the input raises
one :class:`trackcal.errors.InputError` naming the file, the column (or the
YAML key path, e.g. ``accelerometers.units``) and, where it helps, the
1-based data row (the header is row 0, so data row N is line N + 1 of the
file). Accelerations are converted to m/s^2 (g = 9.80665 m/s^2).

Columns other than those of the format are allowed and listed in
:attr:`Run.extra_columns` (per file name); they are not kept. Tolerated
without complaint: a UTF-8 byte-order mark, CRLF line ends, spaces around
header names, empty lines at the end of a CSV, numbers in run.yaml that
PyYAML reads as text (``1.55e7``). Rejected: duplicate keys in run.yaml
(PyYAML would silently keep the last), duplicate CSV columns, rows with more
fields than the header, empty cells (also blank lines inside a CSV),
'True'/'False' cells.

Writing
-------
:func:`write_run` writes a run folder; :func:`write_profile_csv` and
:func:`write_defects_csv` write the outputs of the toolkit (section "What
the toolkit writes" of the format). All writes are atomic
(:mod:`trackcal.io.atomic`).

Number format: every float is written with ``'%.12g'`` (12 significant
digits, Python's own formatting, so the bytes are the same on every
platform). The relative rounding is at most 5e-13: time to 1e-8 s at
3000 s, latitude/longitude to 1e-10 degree (about 0.01 mm), projected
coordinates to 1e-6 m, accelerations many orders below any sensor's
resolution. A value read from a file that has at most 12 significant digits
is written back exactly as it was, so read -> write -> read is lossless
for such files and write -> read -> write is byte-identical. Missing values
(only allowed in ``profile.csv``) are written ``NaN``. run.yaml is written by
hand (not by a YAML dumper) in a fixed key order; numbers there are written
as integers when whole, otherwise as Python's shortest round-trip ``repr``.
Lines end with ``\\n``; files are UTF-8.
"""

from __future__ import annotations

import csv
import difflib
import json
import math
import os
import re
import shutil
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from trackcal.model.parameters import VEHICLE_FIELDS, VehicleParameters
from trackcal.io.atomic import default_mode, _make_parents, _remove_empty, atomic_write_text
from trackcal.errors import InputError, TrackcalError
from trackcal.io.run import (
    FORMAT_VERSION,
    STANDARD_GRAVITY_M_PER_S2,
    AccelerometerSpec,
    AccelRecording,
    ChannelSpec,
    GpsFixes,
    ReferencePoint,
    Run,
    RunMetadata,
    TrolleySurvey,
)

__all__ = [
    "RUN_YAML",
    "ACCEL_CSV",
    "GPS_CSV",
    "TROLLEY_CSV",
    "UNITS",
    "FLOAT_FORMAT",
    "TIME_STEP_TOLERANCE",
    "PROFILE_COLUMNS",
    "DEFECT_COLUMNS",
    "RunExistsError",
    "read_run",
    "read_metadata",
    "read_accel",
    "read_gps",
    "read_trolley",
    "write_run",
    "write_profile_csv",
    "write_defects_csv",
    "read_profile_csv",
    "read_defects_csv",
]

RUN_YAML = "run.yaml"
ACCEL_CSV = "accel.csv"
GPS_CSV = "gps.csv"
TROLLEY_CSV = "trolley.csv"

#: Units accepted for accel.csv.
UNITS = ("m/s^2", "g")
#: printf format of every float written.
FLOAT_FORMAT = "%.12g"
#: Largest accepted deviation of one time step of accel.csv from 1/sample_rate_hz, as a fraction of it.
TIME_STEP_TOLERANCE = 0.01
#: Largest accepted drift of accel.csv's t from t[0] + i / sample_rate_hz, in samples.
TIME_DRIFT_TOLERANCE_SAMPLES = 0.5

PROFILE_COLUMNS = ("milepost_m", "z_left_mm", "z_right_mm")
DEFECT_COLUMNS = ("rail", "kind", "start_m", "end_m", "peak_milepost_m", "value_mm", "limit_mm")
DEFECT_KINDS = ("difference", "variation")
RAILS = ("left", "right")
TRAVELS = ("increasing", "decreasing", "both")

_TOP_KEYS = ("format", "name", "started_utc", "vehicle", "accelerometers", "survey", "reference")
_ANTENNA_KEY = "antenna_from_axle1_m"  # vehicle block: where the GPS antenna sits, not a model parameter
_TOP_REQUIRED = ("format", "accelerometers", "survey", "reference")
_ACCEL_KEYS = ("sample_rate_hz", "units", "channels")
_CHANNEL_KEYS = ("axle", "rail")
_SURVEY_KEYS = ("crs",)
_REFERENCE_KEYS = ("milepost_m", "x", "y", "travel")
_REFERENCE_REQUIRED = ("milepost_m", "x", "y")
_GPS_COLUMNS = ("t", "lat", "lon", "alt")
_TROLLEY_COLUMNS = ("x", "y", "z_left_mm", "z_right_mm")
_TROLLEY_OPTIONAL = ("milepost_m",)
_NAN_SPELLINGS = {"nan", "-nan", "+nan", "na", "n/a", "null", "none"}


class RunExistsError(TrackcalError, FileExistsError):
    """:func:`write_run` was asked to write onto an existing folder without ``overwrite``."""


# ---------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------


def read_run(path: str | Path, *, require_trolley: bool = False) -> Run:
    """Read a run folder.

    Parameters
    ----------
    path
        The run folder (or its run.yaml).
    require_trolley
        If True, a missing trolley.csv is an error (calibration, validation).

    Returns
    -------
    Run
        Metadata, accelerations [m/s^2], GPS fixes, the trolley survey (None
        where absent), the folder, and the extra columns found per file.

    Raises
    ------
    InputError
        On the first defect found, naming file, column and row.
    """
    folder = _run_folder(path)
    metadata = read_metadata(folder / RUN_YAML)
    for name in (ACCEL_CSV, GPS_CSV):
        if not (folder / name).is_file():
            raise InputError(
                folder / name,
                f"{name} is missing from the run folder; a run folder holds run.yaml, accel.csv, gps.csv "
                f"and optionally trolley.csv (files present: {_listing(folder)})",
            )
    accel, accel_extra = _read_accel(folder / ACCEL_CSV, metadata.accelerometers)
    gps, gps_extra = _read_gps(folder / GPS_CSV)
    trolley, trolley_extra = None, []
    if (folder / TROLLEY_CSV).is_file():
        trolley, trolley_extra = _read_trolley(folder / TROLLEY_CSV)
    elif require_trolley:
        raise InputError(
            folder / TROLLEY_CSV,
            "trolley.csv is missing from the run folder; it is needed to calibrate and to validate "
            f"(files present: {_listing(folder)})",
        )
    extra = {
        name: columns
        for name, columns in ((ACCEL_CSV, accel_extra), (GPS_CSV, gps_extra), (TROLLEY_CSV, trolley_extra))
        if columns
    }
    return Run(metadata=metadata, accel=accel, gps=gps, trolley=trolley, path=folder, extra_columns=extra)


def read_metadata(path: str | Path) -> RunMetadata:
    """Read and validate run.yaml.

    Parameters
    ----------
    path
        The run.yaml file.

    Returns
    -------
    RunMetadata
        With ``vehicle`` complete (missing entries take
        :class:`VehicleParameters` defaults, listed in ``vehicle_defaulted``)
        and ``reference.travel_given`` False where ``travel`` was left out.
        ``name`` defaults to the folder's name where absent.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "run.yaml is missing; every run folder starts with it (see run-format.md)")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as error:
        raise InputError(path, f"not UTF-8 text ({error.reason} at byte {error.start})") from None
    try:
        document = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
    except _DuplicateKeyError as error:
        raise InputError(path, f"key {error.key!r} appears twice (line {error.line})", column=str(error.key)) from None
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(error, "problem", None) or str(error)
        raise InputError(path, f"not valid YAML{where}: {problem}") from None
    if document is None:
        raise InputError(path, "run.yaml is empty")
    top = _mapping(document, path, "")
    _check_keys(top, _TOP_KEYS, _TOP_REQUIRED, path, "")

    version = top["format"]
    if version != FORMAT_VERSION:
        raise InputError(
            path,
            f"format {version!r} is not supported: this version of trackcal reads {FORMAT_VERSION!r} "
            "(see run-format.md)",
            column="format",
        )
    name = top.get("name", path.resolve().parent.name)
    if name is None or isinstance(name, (dict, list)):
        raise InputError(path, f"name must be a text, got {name!r}", column="name")
    name = str(name)

    vehicle_block = top.get("vehicle")
    antenna = None
    if isinstance(vehicle_block, dict) and _ANTENNA_KEY in vehicle_block:
        vehicle_block = dict(vehicle_block)
        antenna = _number(vehicle_block.pop(_ANTENNA_KEY), path, f"vehicle.{_ANTENNA_KEY}")
    vehicle, vehicle_defaulted = _parse_vehicle(vehicle_block, path)
    started = _parse_started_utc(top.get("started_utc"), path)
    accelerometers = _parse_accelerometers(top["accelerometers"], path)
    survey = _mapping(top["survey"], path, "survey")
    _check_keys(survey, _SURVEY_KEYS, _SURVEY_KEYS, path, "survey")
    survey_crs = _parse_crs(survey["crs"], path)
    reference = _parse_reference(top["reference"], path)
    return RunMetadata(
        name=name,
        vehicle=vehicle,
        vehicle_defaulted=vehicle_defaulted,
        accelerometers=accelerometers,
        survey_crs=survey_crs,
        reference=reference,
        format=FORMAT_VERSION,
        started_utc=started,
        antenna_from_axle1_m=antenna,
    )


def _parse_started_utc(value: Any, path: Path) -> str | None:
    import datetime as _datetime

    if value is None:
        return None
    if isinstance(value, _datetime.datetime):  # PyYAML reads an unquoted timestamp as a datetime
        if value.tzinfo is not None and value.utcoffset() != _datetime.timedelta(0):
            raise InputError(path, f"started_utc must be in UTC (Z), got offset {value.utcoffset()}", column="started_utc")
        return value.replace(tzinfo=None).isoformat() + "Z"
    if isinstance(value, str):
        text = value.strip()
        try:
            parsed = _datetime.datetime.fromisoformat(text.replace("Z", "+00:00"))
        except ValueError:
            parsed = None
        if parsed is not None and (parsed.tzinfo is None or parsed.utcoffset() == _datetime.timedelta(0)):
            return parsed.replace(tzinfo=None).isoformat() + "Z"
    raise InputError(
        path, f"started_utc must be an ISO 8601 UTC time such as 2026-03-14T07:12:00Z, got {value!r}", column="started_utc"
    )


def read_accel(path: str | Path, accelerometers: AccelerometerSpec) -> AccelRecording:
    """Read and validate accel.csv against the accelerometer block of run.yaml.

    ``t`` must increase strictly, each step within :data:`TIME_STEP_TOLERANCE`
    of 1 / sample_rate_hz, and t must not drift from t[0] + i / sample_rate_hz
    by more than half a sample. Values are returned in m/s^2.
    """
    return _read_accel(Path(path), accelerometers)[0]


def read_gps(path: str | Path) -> GpsFixes:
    """Read and validate gps.csv (t, lat, lon, alt; at least 2 fixes; gaps allowed)."""
    return _read_gps(Path(path))[0]


def read_trolley(path: str | Path) -> TrolleySurvey:
    """Read and validate trolley.csv (x, y, z_left_mm, z_right_mm, optional milepost_m growing along the rows)."""
    return _read_trolley(Path(path))[0]


def _read_accel(path: Path, spec: AccelerometerSpec) -> tuple[AccelRecording, list[str]]:
    header = _read_header(path)
    wanted = check_accel_columns(path, header, spec)
    values = _read_columns(path, header, wanted)
    time_s = values["t"]
    if time_s.size < 2:
        raise InputError(path, f"accel.csv has {time_s.size} data row(s); at least 2 are needed", column="t")
    _check_uniform_time(path, time_s, spec.sample_rate_hz)
    scale = STANDARD_GRAVITY_M_PER_S2 if spec.units == "g" else 1.0
    channels = {channel.name: values[channel.name] * scale for channel in spec.channels}
    extra = [c for c in header if c not in wanted]
    return AccelRecording(time_s=time_s, channels=channels), extra


def check_accel_columns(path: Path, header: Sequence[str], spec: AccelerometerSpec) -> list[str]:
    """The columns of accel.csv (or accel.parquet) to read, ``t`` first; a missing one raises InputError.

    Shared by :func:`read_accel` and the streaming reader :mod:`trackcal.io.accel_stream`.
    """
    header = list(header)
    configured = {"t"} | {channel.name for channel in spec.channels}
    if "t" not in header:
        raise InputError(
            path,
            f"column 't' (time [s]) missing from {path.name}; columns present: {_names(header)}"
            f"{_suggest('t', [c for c in header if c not in configured])}",
            column="t",
        )
    for channel in spec.channels:
        if channel.name not in header:
            raise InputError(
                path,
                f"column {channel.name!r} missing from {path.name}; it is named in run.yaml "
                f"accelerometers.channels (axle {channel.axle}, {channel.rail} rail); columns present: "
                f"{_names(header)}{_suggest(channel.name, [c for c in header if c not in configured])}",
                column=channel.name,
            )
    return ["t"] + [channel.name for channel in spec.channels]


def _read_gps(path: Path) -> tuple[GpsFixes, list[str]]:
    header = _read_header(path)
    _require_columns(path, header, _GPS_COLUMNS, "gps.csv needs t [s], lat, lon [degree, WGS84] and alt [m]")
    values = _read_columns(path, header, list(_GPS_COLUMNS))
    count = values["t"].size
    if count == 0:
        raise InputError(path, "gps.csv has no fixes (header only); at least 2 are needed to position the run")
    if count < 2:
        raise InputError(path, "gps.csv has only 1 fix; at least 2 are needed to position the run", row=1)
    _check_strictly_increasing(path, values["t"], "t", "GPS time")
    for column, limit in (("lat", 90.0), ("lon", 180.0)):
        outside = np.flatnonzero(np.abs(values[column]) > limit)
        if outside.size:
            index = int(outside[0])
            raise InputError(
                path,
                f"{column} = {_value(values[column][index])} is outside [-{limit:g}, {limit:g}] degrees"
                " (gps.csv holds WGS84 latitude and longitude in degrees; are lat and lon swapped or projected?)",
                column=column,
                row=index + 1,
            )
    extra = [c for c in header if c not in _GPS_COLUMNS]
    gps = GpsFixes(
        time_s=values["t"], latitude_deg=values["lat"], longitude_deg=values["lon"], altitude_m=values["alt"]
    )
    return gps, extra


def _read_trolley(path: Path) -> tuple[TrolleySurvey, list[str]]:
    header = _read_header(path)
    _require_columns(
        path,
        header,
        _TROLLEY_COLUMNS,
        "trolley.csv needs x, y [m, survey.crs], z_left_mm, z_right_mm [mm] and optionally milepost_m",
    )
    wanted = list(_TROLLEY_COLUMNS) + [c for c in _TROLLEY_OPTIONAL if c in header]
    values = _read_columns(path, header, wanted)
    count = values["x"].size
    if count < 2:
        raise InputError(path, f"trolley.csv has {count} data row(s); at least 2 are needed")
    milepost = values.get("milepost_m")
    if milepost is not None:
        steps = np.diff(milepost)
        if np.all(steps < 0):
            raise InputError(
                path,
                "milepost_m decreases along the rows; run-format.md requires mileposts to grow in the order of the "
                "rows of trolley.csv: reverse the order of the rows",
                column="milepost_m",
            )
        _check_strictly_increasing(path, milepost, "milepost_m", "milepost_m (which must grow along the rows)")
    extra = [c for c in header if c not in wanted]
    trolley = TrolleySurvey(
        x_m=values["x"],
        y_m=values["y"],
        z_left_mm=values["z_left_mm"],
        z_right_mm=values["z_right_mm"],
        milepost_m=milepost,
    )
    return trolley, extra


# ---------------------------------------------------------------------------
# run.yaml pieces
# ---------------------------------------------------------------------------


class _DuplicateKeyError(Exception):
    def __init__(self, key: Any, line: int):
        super().__init__(key, line)
        self.key = key
        self.line = line


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate keys (PyYAML silently keeps the last one)."""


def _construct_unique_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode) -> dict:
    loader.flatten_mapping(node)
    result: dict = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            duplicate = key in result
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, f"unhashable key {key!r}", key_node.start_mark
            ) from None
        if duplicate:
            raise _DuplicateKeyError(key, key_node.start_mark.line + 1)
        result[key] = loader.construct_object(value_node, deep=True)
    return result


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_unique_mapping)


def _mapping(value: Any, path: Path, where: str) -> dict:
    if not isinstance(value, dict):
        what = f"{where!r}" if where else "run.yaml"
        raise InputError(
            path, f"{what} must be a mapping of keys to values, got {_kind(value)}", column=where or None
        )
    return value


def _check_keys(mapping: dict, known: Sequence[str], required: Sequence[str], path: Path, where: str) -> None:
    prefix = f"{where}." if where else ""
    place = f" in {where}" if where else ""
    for key in mapping:
        if not isinstance(key, str) or key not in known:
            close = difflib.get_close_matches(str(key), known, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise InputError(
                path,
                f"unknown key {key!r}{place}{hint} (known keys{place}: {', '.join(known)})",
                column=f"{prefix}{key}",
            )
    for key in required:
        if key not in mapping:
            raise InputError(
                path,
                f"required key {prefix}{key} is missing (required{place}: {', '.join(required)})",
                column=f"{prefix}{key}",
            )


def _number(value: Any, path: Path, key: str, *, positive: bool = False) -> float:
    # PyYAML reads 1.55e7 (no sign in the exponent) as a string; accept numeric text.
    number = None
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        number = float(value)
    elif isinstance(value, str):
        try:
            number = float(value.strip())
        except ValueError:
            number = None
    if number is None:
        raise InputError(path, f"{key} must be a number, got {_kind(value)}", column=key)
    if not math.isfinite(number):
        raise InputError(path, f"{key} must be finite, got {value!r}", column=key)
    if positive and not number > 0:
        raise InputError(path, f"{key} must be > 0, got {value!r}", column=key)
    return number


def _choice(value: Any, allowed: Sequence[str], path: Path, key: str, *, suggest: bool = True) -> str:
    if isinstance(value, str) and value in allowed:
        return value
    hint = ""
    if suggest and isinstance(value, str):
        close = difflib.get_close_matches(value.lower(), allowed, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
    options = " or ".join(repr(a) for a in allowed)
    raise InputError(path, f"{key} must be {options}, got {value!r}{hint}", column=key)


def _parse_vehicle(value: Any, path: Path) -> tuple[VehicleParameters, tuple[str, ...]]:
    if value is None:
        return VehicleParameters(), tuple(VEHICLE_FIELDS)
    block = _mapping(value, path, "vehicle")
    _check_keys(block, tuple(VEHICLE_FIELDS) + (_ANTENNA_KEY,), (), path, "vehicle")
    given = {name: _number(block[name], path, f"vehicle.{name}", positive=True) for name in block}
    defaulted = tuple(name for name in VEHICLE_FIELDS if name not in given)
    return VehicleParameters(**{**VehicleParameters().as_dict(), **given}), defaulted


def _parse_accelerometers(value: Any, path: Path) -> AccelerometerSpec:
    block = _mapping(value, path, "accelerometers")
    _check_keys(block, _ACCEL_KEYS, _ACCEL_KEYS, path, "accelerometers")
    rate = _number(block["sample_rate_hz"], path, "accelerometers.sample_rate_hz", positive=True)
    units = block["units"]
    if units not in UNITS:
        raise InputError(
            path,
            f"unknown unit {units!r} in accelerometers.units: accel.csv must be in 'm/s^2' or 'g' "
            "(convert other units before writing the run, e.g. 1 mg = 0.001 g)",
            column="accelerometers.units",
        )
    channels_block = block["channels"]
    if not isinstance(channels_block, dict) or not channels_block:
        raise InputError(
            path,
            "accelerometers.channels must map each column of accel.csv to {axle: N, rail: left|right}, "
            f"got {_kind(channels_block)}",
            column="accelerometers.channels",
        )
    channels = []
    seen: dict[tuple[int, str], str] = {}
    for name, entry in channels_block.items():
        key = f"accelerometers.channels.{name}"
        problem = _column_name_problem(name)
        if problem:
            raise InputError(path, f"channel name {name!r} cannot be a column of accel.csv: {problem}", column=key)
        if name == "t":
            raise InputError(path, "channel name 't' is reserved for the time column of accel.csv", column=key)
        entry = _mapping(entry, path, key)
        _check_keys(entry, _CHANNEL_KEYS, _CHANNEL_KEYS, path, key)
        axle = entry["axle"]
        if isinstance(axle, bool) or not isinstance(axle, int) or axle < 1:
            raise InputError(path, f"{key}.axle must be a whole number >= 1 (1 = leading axle), got {axle!r}", column=f"{key}.axle")
        rail = _choice(entry["rail"], RAILS, path, f"{key}.rail")
        if (axle, rail) in seen:
            raise InputError(
                path,
                f"channels {seen[(axle, rail)]!r} and {name!r} are both on axle {axle}, {rail} rail",
                column=key,
            )
        seen[(axle, rail)] = name
        channels.append(ChannelSpec(name=name, axle=axle, rail=rail))
    return AccelerometerSpec(sample_rate_hz=rate, units=units, channels=tuple(channels))


def _parse_crs(value: Any, path: Path) -> str:
    import pyproj

    if isinstance(value, int) and not isinstance(value, bool):
        value = f"EPSG:{value}"
    if not isinstance(value, str) or not value.strip():
        raise InputError(path, f"survey.crs must be a CRS code such as 'EPSG:23030', got {value!r}", column="survey.crs")
    try:
        crs = pyproj.CRS.from_user_input(value)
    except pyproj.exceptions.CRSError as error:
        raise InputError(
            path,
            f"survey.crs {value!r} is not a CRS that pyproj knows ({error}); use a code such as 'EPSG:23030' "
            "(ED50 / UTM 30N) or 'EPSG:25830' (ETRS89 / UTM 30N)",
            column="survey.crs",
        ) from None
    units = [axis.unit_name for axis in crs.axis_info[:2]]
    if not crs.is_projected or any(unit not in ("metre", "meter") for unit in units):
        kind = "geographic (degrees)" if crs.is_geographic else f"not projected in metres (axis units: {', '.join(units) or 'none'})"
        raise InputError(
            path,
            f"survey.crs {value!r} ({crs.name}) is {kind}; the survey CRS must be projected in metres, "
            "e.g. 'EPSG:23030' (ED50 / UTM 30N) or 'EPSG:25830' (ETRS89 / UTM 30N)",
            column="survey.crs",
        )
    return value


def _parse_reference(value: Any, path: Path) -> ReferencePoint:
    block = _mapping(value, path, "reference")
    _check_keys(block, _REFERENCE_KEYS, _REFERENCE_REQUIRED, path, "reference")
    milepost, x, y = (_number(block[key], path, f"reference.{key}") for key in _REFERENCE_REQUIRED)
    if "travel" in block:
        travel = _choice(block["travel"], TRAVELS, path, "reference.travel")
        return ReferencePoint(milepost_m=milepost, x=x, y=y, travel=travel, travel_given=True)
    return ReferencePoint(milepost_m=milepost, x=x, y=y, travel="increasing", travel_given=False)


# ---------------------------------------------------------------------------
# CSV pieces
# ---------------------------------------------------------------------------


def _read_header(path: Path) -> list[str]:
    if not path.is_file():
        raise InputError(path, f"{path.name} is missing (files present: {_listing(path.parent)})")
    try:
        with open(path, encoding="utf-8-sig", newline="") as stream:
            line = stream.readline()
    except UnicodeDecodeError as error:
        raise InputError(path, f"not UTF-8 text ({error.reason} at byte {error.start})", row=0) from None
    if not line.strip():
        raise InputError(path, f"{path.name} is empty: the first line must be the header of column names", row=0)
    header = [name.strip() for name in next(csv.reader([line]))]
    for position, name in enumerate(header, start=1):
        if not name:
            raise InputError(
                path, f"column {position} of the header has no name (a trailing comma?); header: {line.strip()!r}", row=0
            )
    duplicates = sorted({name for name in header if header.count(name) > 1})
    if duplicates:
        raise InputError(path, f"column {duplicates[0]!r} appears more than once in the header", column=duplicates[0], row=0)
    return header


def _read_columns(path: Path, header: list[str], wanted: list[str]) -> dict[str, np.ndarray]:
    """Read ``wanted`` columns as finite float64 arrays; the first bad cell raises InputError."""
    try:
        frame = pd.read_csv(
            path,
            engine="c",
            header=0,
            names=header,  # all columns: with usecols pandas would not notice rows with too many fields
            na_filter=False,  # keep 'nan' and empty cells as text so that they can be told apart
            skip_blank_lines=False,  # keep row numbers equal to line numbers - 1
            encoding="utf-8-sig",
            low_memory=False,  # one dtype per column (chunked parsing may mix floats and text)
        )
    except pd.errors.ParserError as error:
        match = re.search(r"Expected (\d+) fields in line (\d+), saw (\d+)", str(error))
        if match:
            expected, line, saw = (int(g) for g in match.groups())
            raise InputError(
                path, f"line {line} has {saw} fields but the header has {expected}", row=line - 1
            ) from None
        raise InputError(path, f"cannot be read as CSV: {error}") from None
    except UnicodeDecodeError as error:
        raise InputError(path, f"not UTF-8 text ({error.reason} at byte {error.start})") from None
    frame = _drop_trailing_blank_rows(frame, wanted)
    return {column: _finite_column(path, column, frame[column]) for column in wanted}


def _drop_trailing_blank_rows(frame: pd.DataFrame, columns: list[str]) -> pd.DataFrame:
    # Empty lines at the end of a file are harmless; inside it they are reported as empty cells.
    if len(frame) == 0 or any(pd.api.types.is_numeric_dtype(frame[c]) for c in columns):
        return frame
    blank = np.ones(len(frame), dtype=bool)
    for column in columns:
        blank &= frame[column].astype(str).str.strip().to_numpy() == ""
    last = len(frame)
    while last > 0 and blank[last - 1]:
        last -= 1
    return frame.iloc[:last]


def _finite_column(path: Path, column: str, series: pd.Series) -> np.ndarray:
    if pd.api.types.is_bool_dtype(series):  # 'True'/'False' cells: text, not 1/0
        text = series.astype(str).to_numpy()
        values = np.full(len(series), np.nan)
    elif pd.api.types.is_numeric_dtype(series):
        values = series.to_numpy(dtype=np.float64)
        text = None
    else:
        text = series.astype(str).to_numpy()
        values = pd.to_numeric(series, errors="coerce").to_numpy(dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size == 0:
        return values
    index = int(bad[0])
    row = index + 1
    line = f"data row {row} (line {row + 1} of the file)"
    value = values[index]
    cell = text[index].strip() if text is not None else None
    if cell is not None and cell == "":
        problem = "is empty"
    elif np.isinf(value):
        problem = f"is infinite ({cell or _value(value)})"
    elif cell is not None and cell.lower() not in _NAN_SPELLINGS:
        problem = f"is not a number: {cell!r}"
    else:
        problem = f"is NaN ({cell or 'nan'})"
    raise InputError(
        path,
        f"value of column {column!r} at {line} {problem}; every value must be a finite number",
        column=column,
        row=row,
    )


def _require_columns(path: Path, header: list[str], required: Sequence[str], needs: str) -> None:
    for column in required:
        if column not in header:
            raise InputError(
                path,
                f"column {column!r} missing from {path.name}; {needs}; columns present: {_names(header)}"
                f"{_suggest(column, [c for c in header if c not in required])}",
                column=column,
            )


def _check_strictly_increasing(path: Path, values: np.ndarray, column: str, what: str) -> None:
    bad = np.flatnonzero(np.diff(values) <= 0)
    if bad.size:
        index = int(bad[0]) + 1
        raise InputError(
            path,
            f"{what} does not increase: {column} = {_value(values[index])} at data row {index + 1} "
            f"follows {column} = {_value(values[index - 1])} at data row {index}",
            column=column,
            row=index + 1,
        )


def _check_uniform_time(path: Path, time_s: np.ndarray, sample_rate_hz: float) -> None:
    _check_strictly_increasing(path, time_s, "t", "time")
    step = 1.0 / sample_rate_hz
    steps = np.diff(time_s)
    off = np.flatnonzero(np.abs(steps - step) > TIME_STEP_TOLERANCE * step)
    if off.size:
        index = int(off[0]) + 1
        raise InputError(
            path,
            f"t is not uniform at sample_rate_hz = {sample_rate_hz:g} (step {step:g} s within "
            f"{100 * TIME_STEP_TOLERANCE:g} %): step of {steps[index - 1]:.6g} s from t = {_value(time_s[index - 1])} at "
            f"data row {index} to t = {_value(time_s[index])} at data row {index + 1}; missing samples must not be "
            "dropped from accel.csv, and sample_rate_hz in run.yaml must match the file",
            column="t",
            row=index + 1,
        )
    nominal = time_s[0] + np.arange(time_s.size) * step
    drift = np.flatnonzero(np.abs(time_s - nominal) > TIME_DRIFT_TOLERANCE_SAMPLES * step)
    if drift.size:
        index = int(drift[0])
        mean_rate = (time_s.size - 1) / (time_s[-1] - time_s[0])
        raise InputError(
            path,
            f"t drifts from the sample_rate_hz = {sample_rate_hz:g} grid: t = {_value(time_s[index])} at data row "
            f"{index + 1}, where t[0] + {index} / sample_rate_hz = {_value(nominal[index])}; the mean rate of the file is "
            f"{mean_rate:.6g} Hz: check sample_rate_hz in run.yaml",
            column="t",
            row=index + 1,
        )


# ---------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------


def write_run(run: Run, path: str | Path, *, overwrite: bool = False) -> Path:
    """Write a run folder in format run/1, atomically.

    The files (run.yaml, accel.csv, gps.csv and trolley.csv where
    ``run.trolley`` is set) are composed in memory, written into a temporary
    sibling folder and that folder is renamed into place: on any error
    nothing appears at ``path``. Accelerations go back to the run's units
    (``metadata.accelerometers.units``). Extra columns of the source files
    are not kept. Output is byte-reproducible (see the module docstring for
    the number format).

    Parameters
    ----------
    run
        The run. Its channel arrays must match ``metadata.accelerometers.channels``.
    path
        The run folder to create. Missing parent folders are created.
    overwrite
        Replace an existing run folder (one holding run.yaml, or an empty
        folder). Other existing paths are never replaced.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    RunExistsError
        ``path`` exists and ``overwrite`` is False, or it is not a run folder.
    ValueError
        The run is inconsistent (lengths, channels, non-finite values).
    """
    final = Path(path)
    _check_target(final, overwrite)
    files = _run_files(run)  # everything that can fail on the data fails here, before touching the disk
    created = _make_parents(final.parent)
    staging = Path(tempfile.mkdtemp(dir=final.parent, prefix=f".{final.name}.", suffix=".tmp"))
    os.chmod(staging, default_mode(directory=True))  # mkdtemp makes it private
    try:
        for name, text in files.items():
            with open(staging / name, "wb") as stream:
                stream.write(text.encode("utf-8"))
                stream.flush()
                os.fsync(stream.fileno())
        _move_into_place(staging, final, overwrite)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        _remove_empty(created)
        raise
    return final


def write_profile_csv(
    path: str | Path,
    milepost_m: np.ndarray,
    z_left_mm: np.ndarray | None,
    z_right_mm: np.ndarray | None,
) -> Path:
    """Write profile.csv (milepost_m, z_left_mm, z_right_mm) atomically.

    Both rail columns are always written; a rail without a profile (no
    channel on it: pass None) or a point without an estimate is ``NaN``.

    Parameters
    ----------
    path
        Destination file; its folder must exist.
    milepost_m
        Uniform milepost grid [m], finite and strictly monotonic.
    z_left_mm, z_right_mm
        Vertical profile of each rail [mm], positive up, or None.

    Returns
    -------
    Path
        ``path``.
    """
    milepost = _as_1d(milepost_m, "milepost_m")
    if milepost.size and not np.all(np.isfinite(milepost)):
        raise ValueError("milepost_m must be finite")
    steps = np.diff(milepost)
    if steps.size and not (np.all(steps > 0) or np.all(steps < 0)):
        raise ValueError("milepost_m must be strictly monotonic")
    if steps.size > 1 and np.max(np.abs(steps - steps[0])) > 1e-6 * abs(steps[0]):
        raise ValueError("milepost_m must be a uniform grid (profile.csv, run-format.md)")
    columns = [milepost]
    for name, values in (("z_left_mm", z_left_mm), ("z_right_mm", z_right_mm)):
        if values is None:
            columns.append(np.full(milepost.size, np.nan))
            continue
        array = _as_1d(values, name)
        if array.size != milepost.size:
            raise ValueError(f"{name} has {array.size} values but milepost_m has {milepost.size}")
        if np.any(np.isinf(array)):
            raise ValueError(f"{name} has infinite values")
        columns.append(array)
    return atomic_write_text(path, _csv_text(PROFILE_COLUMNS, columns))


def write_defects_csv(path: str | Path, defects: Iterable[Any]) -> Path:
    """Write defects.csv atomically.

    Parameters
    ----------
    path
        Destination file; its folder must exist.
    defects
        Objects or mappings with ``rail`` ('left' | 'right'), ``kind``
        ('difference' | 'variation'), ``start_m``, ``end_m``,
        ``peak_milepost_m``, ``value_mm``, ``limit_mm`` (finite numbers).
        Other attributes or keys are ignored. The header is written even
        when there are no defects. Rows are written in the given order.

    Returns
    -------
    Path
        ``path``.
    """
    lines = [",".join(DEFECT_COLUMNS)]
    for number, defect in enumerate(defects, start=1):
        fields = {}
        for column in DEFECT_COLUMNS:
            if isinstance(defect, Mapping):
                if column not in defect:
                    raise ValueError(f"defect {number} has no {column!r} (keys: {', '.join(map(str, defect))})")
                fields[column] = defect[column]
            else:
                if not hasattr(defect, column):
                    raise ValueError(f"defect {number} ({type(defect).__name__}) has no attribute {column!r}")
                fields[column] = getattr(defect, column)
        if fields["rail"] not in RAILS:
            raise ValueError(f"defect {number}: rail must be 'left' or 'right', got {fields['rail']!r}")
        if fields["kind"] not in DEFECT_KINDS:
            raise ValueError(f"defect {number}: kind must be 'difference' or 'variation', got {fields['kind']!r}")
        cells = [fields["rail"], fields["kind"]]
        for column in DEFECT_COLUMNS[2:]:
            value = float(fields[column])
            if not math.isfinite(value):
                raise ValueError(f"defect {number}: {column} must be finite, got {value!r}")
            cells.append(FLOAT_FORMAT % value)
        lines.append(",".join(cells))
    return atomic_write_text(path, "\n".join(lines) + "\n")


def read_profile_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read a profile.csv written by :func:`write_profile_csv`.

    Returns
    -------
    milepost_m, z_left_mm, z_right_mm : numpy.ndarray
        [m], [mm], [mm]; NaN where the file has NaN (or an empty cell).
    """
    path = Path(path)
    header = _read_header(path)
    _require_columns(path, header, PROFILE_COLUMNS, "profile.csv holds milepost_m, z_left_mm, z_right_mm")
    frame = pd.read_csv(path, engine="c", encoding="utf-8-sig", low_memory=False)
    arrays = []
    for column in PROFILE_COLUMNS:
        numbers = pd.to_numeric(frame[column], errors="coerce").to_numpy(dtype=np.float64)
        bad = np.flatnonzero(np.isnan(numbers) & frame[column].notna().to_numpy())
        if bad.size:
            raise InputError(path, f"value of column {column!r} is not a number", column=column, row=int(bad[0]) + 1)
        arrays.append(numbers)
    if not np.all(np.isfinite(arrays[0])):
        row = int(np.flatnonzero(~np.isfinite(arrays[0]))[0]) + 1
        raise InputError(path, "milepost_m must be finite", column="milepost_m", row=row)
    return arrays[0], arrays[1], arrays[2]


def read_defects_csv(path: str | Path) -> list[dict[str, Any]]:
    """Read a defects.csv: one dict per row with the :data:`DEFECT_COLUMNS` (numbers as float)."""
    path = Path(path)
    header = _read_header(path)
    _require_columns(path, header, DEFECT_COLUMNS, "defects.csv holds " + ", ".join(DEFECT_COLUMNS))
    with open(path, encoding="utf-8-sig", newline="") as stream:
        rows = list(csv.DictReader(stream))
    defects = []
    for number, row in enumerate(rows, start=1):
        defect: dict[str, Any] = {}
        for column, allowed in (("rail", RAILS), ("kind", DEFECT_KINDS)):
            if row[column] not in allowed:
                raise InputError(path, f"{column} must be {' or '.join(allowed)}, got {row[column]!r}", column=column, row=number)
            defect[column] = row[column]
        for column in DEFECT_COLUMNS[2:]:
            try:
                defect[column] = float(row[column])
            except (TypeError, ValueError):
                raise InputError(path, f"value {row[column]!r} is not a number", column=column, row=number) from None
        defects.append(defect)
    return defects


def _run_files(run: Run) -> dict[str, str]:
    metadata = run.metadata
    spec = metadata.accelerometers
    time_s = _as_1d(run.accel.time_s, "accel.time_s")
    names = [channel.name for channel in spec.channels]
    for name in names:
        problem = _column_name_problem(name)
        if problem or name == "t":
            raise ValueError(f"channel name {name!r} cannot be a column of accel.csv: {problem or 'reserved for time'}")
    if set(names) != set(run.accel.channels):
        raise ValueError(
            f"accelerometer channels of the metadata ({', '.join(names)}) and of the recording "
            f"({', '.join(run.accel.channels)}) differ"
        )
    if spec.units not in UNITS:
        raise ValueError(f"units must be 'm/s^2' or 'g', got {spec.units!r}")
    scale = 1.0 / STANDARD_GRAVITY_M_PER_S2 if spec.units == "g" else 1.0
    accel_columns = [time_s] + [_as_1d(run.accel.channels[name], f"accel channel {name}") * scale for name in names]
    files = {
        RUN_YAML: _run_yaml_text(metadata),
        ACCEL_CSV: _csv_text(["t"] + names, accel_columns, finite=True),
        GPS_CSV: _csv_text(
            _GPS_COLUMNS,
            [run.gps.time_s, run.gps.latitude_deg, run.gps.longitude_deg, run.gps.altitude_m],
            finite=True,
        ),
    }
    if run.trolley is not None:
        trolley = run.trolley
        header = list(_TROLLEY_COLUMNS)
        columns = [trolley.x_m, trolley.y_m, trolley.z_left_mm, trolley.z_right_mm]
        if trolley.milepost_m is not None:
            header.append("milepost_m")
            columns.append(trolley.milepost_m)
        files[TROLLEY_CSV] = _csv_text(header, columns, finite=True)
    return files


def _csv_text(header: Sequence[str], columns: Sequence[Any], *, finite: bool = False) -> str:
    arrays = [_as_1d(column, name) for name, column in zip(header, columns)]
    sizes = {array.size for array in arrays}
    if len(sizes) > 1:
        raise ValueError(f"columns {', '.join(header)} differ in length: {[a.size for a in arrays]}")
    if finite:
        for name, array in zip(header, arrays):
            if not np.all(np.isfinite(array)):
                raise ValueError(f"column {name} has non-finite values at index {int(np.flatnonzero(~np.isfinite(array))[0])}")
    row_format = ",".join([FLOAT_FORMAT] * len(arrays))
    body = "\n".join(row_format % row for row in zip(*(array.tolist() for array in arrays)))
    if not finite:
        body = body.replace("nan", "NaN")  # cells hold numbers only, so 'nan' is always a whole cell
    return ",".join(header) + "\n" + (body + "\n" if body else "")


def _run_yaml_text(metadata: RunMetadata) -> str:
    spec = metadata.accelerometers
    lines = [f"format: {FORMAT_VERSION}", f"name: {_yaml_text(metadata.name)}"]
    if metadata.started_utc is not None:
        lines.append(f"started_utc: {metadata.started_utc}")
    vehicle = metadata.vehicle.as_dict()
    given = [name for name in VEHICLE_FIELDS if name not in metadata.vehicle_defaulted]
    if given or metadata.antenna_from_axle1_m is not None:
        lines.append("vehicle:")
        lines += [f"  {name}: {_yaml_number(vehicle[name])}" for name in given]
        if metadata.antenna_from_axle1_m is not None:
            lines.append(f"  {_ANTENNA_KEY}: {_yaml_number(metadata.antenna_from_axle1_m)}")
    lines += [
        "accelerometers:",
        f"  sample_rate_hz: {_yaml_number(spec.sample_rate_hz)}",
        f"  units: {_yaml_text(spec.units)}",
        "  channels:",
    ]
    lines += [
        f"    {_yaml_text(c.name, key=True)}: {{axle: {int(c.axle)}, rail: {_yaml_text(c.rail)}}}" for c in spec.channels
    ]
    reference = metadata.reference
    lines += [
        "survey:",
        f"  crs: {_yaml_text(metadata.survey_crs)}",
        "reference:",
        f"  milepost_m: {_yaml_number(reference.milepost_m)}",
        f"  x: {_yaml_number(reference.x)}",
        f"  y: {_yaml_number(reference.y)}",
    ]
    if reference.travel_given:
        lines.append(f"  travel: {_yaml_text(reference.travel)}")
    return "\n".join(lines) + "\n"


def _yaml_number(value: Any) -> str:
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"run.yaml numbers must be finite, got {number!r}")
    if number.is_integer() and abs(number) < 1e15:
        return str(int(number))
    text = repr(number)
    mantissa, _, exponent = text.partition("e")
    if exponent and "." not in mantissa:
        text = f"{mantissa}.0e{exponent}"  # PyYAML (YAML 1.1) needs a dot to read a float
    return text


def _yaml_text(value: str, *, key: bool = False) -> str:
    # Plain where YAML reads it back as the same text, else a JSON string (valid YAML).
    text = str(value)
    probe = f"{text}: 0" if key else f"k: {text}"
    expected = {text: 0} if key else {"k": text}
    try:
        plain = text == text.strip() and text != "" and "\n" not in text and yaml.safe_load(probe) == expected
    except yaml.YAMLError:
        plain = False
    return text if plain else json.dumps(text, ensure_ascii=False)


def _check_target(final: Path, overwrite: bool) -> None:
    if not final.exists() and not final.is_symlink():
        return
    if not overwrite:
        raise RunExistsError(f"{final} already exists; pass overwrite=True to replace a run folder")
    if not final.is_dir() or final.is_symlink() or not ((final / RUN_YAML).is_file() or not any(final.iterdir())):
        raise RunExistsError(f"{final} exists and is not a run folder (no run.yaml); it is not replaced")


def _move_into_place(staging: Path, final: Path, overwrite: bool) -> None:
    if not final.exists():
        os.rename(staging, final)
        return
    _check_target(final, overwrite)
    backup = Path(tempfile.mkdtemp(dir=final.parent, prefix=f".{final.name}.", suffix=".old"))
    backup.rmdir()  # only its unique name is needed
    os.rename(final, backup)
    try:
        os.rename(staging, final)
    except BaseException:
        os.rename(backup, final)
        raise
    shutil.rmtree(backup, ignore_errors=True)


# ---------------------------------------------------------------------------
# Small helpers
# ---------------------------------------------------------------------------


def _run_folder(path: str | Path) -> Path:
    folder = Path(path)
    if folder.is_file() and folder.name == RUN_YAML:
        folder = folder.parent
    if not folder.exists():
        raise InputError(folder, "run folder does not exist")
    if not folder.is_dir():
        raise InputError(folder, "not a run folder (expected a folder holding run.yaml, accel.csv, gps.csv)")
    return folder


def _as_1d(values: Any, name: str) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64)
    if array.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {array.shape}")
    return array


def _column_name_problem(name: Any) -> str | None:
    """Why ``name`` cannot be a CSV column name of the format (None if it can)."""
    if not isinstance(name, str):
        return f"it must be text, not {type(name).__name__}"
    if not name.strip():
        return "it is empty"
    if name != name.strip():
        return "it has leading or trailing spaces"
    if any(character in name for character in ',"\r\n'):
        return "it contains a comma, a double quote or a line break"
    return None


def _value(number: Any) -> str:
    return f"{float(number):.12g}"


def _suggest(name: str, candidates: Sequence[str]) -> str:
    close = difflib.get_close_matches(name, candidates, n=1, cutoff=0.5)
    return f"; did you mean {close[0]!r}?" if close else ""


def _names(header: Sequence[str], limit: int = 20) -> str:
    shown = ", ".join(header[:limit])
    return shown + (f", ... ({len(header)} in all)" if len(header) > limit else "")


def _listing(folder: Path) -> str:
    try:
        names = sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))
    except OSError:
        return "none"
    return ", ".join(names) if names else "none"


def _kind(value: Any) -> str:
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    return repr(value)
