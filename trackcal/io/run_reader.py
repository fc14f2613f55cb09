"""Read run folders (format ``run/1``, ``docs/run-format.md``) into :class:`trackcal.io.run.Run`.

:func:`read_run` reads a whole run folder; :func:`read_metadata`,
:func:`read_accel`, :func:`read_gps` and :func:`read_trolley` read one file
each. Every defect of the input raises one :class:`trackcal.errors.InputError`
naming the file, the column (or the YAML key path, e.g.
``accelerometers.units``) and, where it helps, the 1-based data row (the
header is row 0, so data row N is line N + 1 of the file). Accelerations
are converted to m/s^2 (g = 9.80665 m/s^2).

Columns other than those of the format are allowed and listed in
:attr:`Run.extra_columns` (per file name); they are not kept. Numbers in
run.yaml that PyYAML reads as text (``1.55e7``) are accepted; duplicate keys
in run.yaml (PyYAML would silently keep the last) are rejected. The CSV
rules are those of :mod:`trackcal.io.csv_table`.
"""

from __future__ import annotations

import datetime as _datetime
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyproj
import yaml

from trackcal.errors import InputError
from trackcal.io.documents import DuplicateKeyError, load_yaml
from trackcal.io.fields import check_keys, choice, kind_of, number, require_mapping
from trackcal.io.paramfile import table3_vehicle
from trackcal.model.names import did_you_mean
from trackcal.model.rails import RAILS
from trackcal.model.parameters import VEHICLE_FIELDS, VehicleParameters
from trackcal.io.run import (
    ACCEL_CSV,
    FORMAT_VERSION,
    GPS_COLUMNS,
    GPS_CSV,
    RUN_YAML,
    STANDARD_GRAVITY_M_PER_S2,
    TRAVELS,
    TROLLEY_COLUMNS,
    TROLLEY_CSV,
    TROLLEY_OPTIONAL,
    UNITS,
    AccelerometerSpec,
    AccelRecording,
    ChannelSpec,
    GpsFixes,
    ReferencePoint,
    Run,
    RunMetadata,
    TrolleySurvey,
)
from trackcal.io.csv_table import (
    check_strictly_increasing,
    column_name_problem,
    folder_listing,
    format_number,
    name_list,
    read_columns,
    read_header,
    require_columns,
)

__all__ = [
    "TIME_STEP_TOLERANCE",
    "TIME_DRIFT_TOLERANCE_SAMPLES",
    "read_run",
    "read_metadata",
    "read_accel",
    "read_gps",
    "read_trolley",
    "check_accel_columns",
    "metadata_from_document",
]


#: Largest accepted deviation of one time step of accel.csv from 1/sample_rate_hz, as a fraction of it.
TIME_STEP_TOLERANCE = 0.01


#: Largest accepted drift of accel.csv's t from t[0] + i / sample_rate_hz, in samples.
TIME_DRIFT_TOLERANCE_SAMPLES = 0.5


_TOP_KEYS = ("format", "name", "started_utc", "vehicle", "accelerometers", "survey", "reference")
#: Keys of run.yaml's vehicle block besides the vehicle model's parameters.
_VEHICLE_PLACEMENT_KEYS = ("antenna_from_axle1_m",)


_TOP_REQUIRED = ("format", "accelerometers", "survey", "reference")


_ACCEL_KEYS = ("sample_rate_hz", "units", "channels")


_CHANNEL_KEYS = ("axle", "rail")


_SURVEY_KEYS = ("crs",)


_REFERENCE_KEYS = ("milepost_m", "x", "y", "travel")


_REFERENCE_REQUIRED = ("milepost_m", "x", "y")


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
                f"and optionally trolley.csv (files present: {folder_listing(folder)})",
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
            f"(files present: {folder_listing(folder)})",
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
        document = load_yaml(text)
    except DuplicateKeyError as error:
        raise InputError(path, f"key {error.key!r} appears twice (line {error.line})", column=str(error.key)) from None
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(error, "problem", None) or str(error)
        raise InputError(path, f"not valid YAML{where}: {problem}") from None
    return metadata_from_document(document, path)


def metadata_from_document(document: Any, path: Path) -> RunMetadata:
    """Validate a run.yaml document already read (by :func:`read_metadata`, or from a file that embeds it).

    Parameters
    ----------
    document
        The YAML document (None: an empty file).
    path
        The file it was read from (named by the errors; ``name`` defaults to its folder's name).

    Returns
    -------
    RunMetadata
        As :func:`read_metadata`.
    """
    if document is None:
        raise InputError(path, f"{path.name} is empty")
    top = require_mapping(document, path, "")
    check_keys(top, _TOP_KEYS, path, "", required=_TOP_REQUIRED)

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

    vehicle, vehicle_defaulted, antenna = _parse_vehicle(top.get("vehicle"), path)
    started = _parse_started(top["started_utc"], path) if "started_utc" in top else None
    accelerometers = _parse_accelerometers(top["accelerometers"], path)
    survey = require_mapping(top["survey"], path, "survey")
    check_keys(survey, _SURVEY_KEYS, path, "survey", required=_SURVEY_KEYS)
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
        antenna_from_axle1_m=antenna,
        started_utc=started,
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


#: Largest magnitude of an acceleration sample [m/s^2] (about 1000 g): axle-box
#: impacts reach tens of g; beyond this a value is a unit mix-up or damage, and
#: the double integration would overflow.
ACCELERATION_LIMIT_M_PER_S2 = 1.0e4


def _read_accel(path: Path, spec: AccelerometerSpec) -> tuple[AccelRecording, list[str]]:
    header = read_header(path)
    wanted = check_accel_columns(path, header, spec)
    values = read_columns(path, header, wanted)
    time_s = values["t"]
    if time_s.size < 2:
        raise InputError(path, f"accel.csv has {time_s.size} data row(s); at least 2 are needed", column="t")
    _check_uniform_time(path, time_s, spec.sample_rate_hz)
    scale = STANDARD_GRAVITY_M_PER_S2 if spec.units == "g" else 1.0
    channels = {channel.name: values[channel.name] * scale for channel in spec.channels}
    for name, series in channels.items():
        beyond = np.flatnonzero(np.abs(series) > ACCELERATION_LIMIT_M_PER_S2)
        if beyond.size:
            row = int(beyond[0]) + 1
            raise InputError(
                path,
                f"value of column {name!r} at data row {row} "
                f"(line {row + 1} of the file) is {format_number(values[name][row - 1])} "
                f"{spec.units}, beyond {ACCELERATION_LIMIT_M_PER_S2:g} m/s^2 "
                f"(about 1000 g): not an axle-box acceleration; "
                "check the value and accelerometers.units in run.yaml",
                column=name,
                row=row,
            )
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
            f"column 't' (time [s]) missing from {path.name}; columns present: {name_list(header)}"
            f"{did_you_mean('t', [c for c in header if c not in configured], cutoff=0.5)}",
            column="t",
        )
    for channel in spec.channels:
        if channel.name not in header:
            raise InputError(
                path,
                f"column {channel.name!r} missing from {path.name}; it is named in run.yaml "
                f"accelerometers.channels (axle {channel.axle}, {channel.rail} rail); columns present: "
                f"{name_list(header)}"
                f"{did_you_mean(channel.name, [c for c in header if c not in configured], cutoff=0.5)}",
                column=channel.name,
            )
    return ["t"] + [channel.name for channel in spec.channels]


def _read_gps(path: Path) -> tuple[GpsFixes, list[str]]:
    header = read_header(path)
    require_columns(path, header, GPS_COLUMNS, "gps.csv needs t [s], lat, lon [degree, WGS84] and alt [m]")
    values = read_columns(path, header, list(GPS_COLUMNS))
    count = values["t"].size
    if count == 0:
        raise InputError(path, "gps.csv has no fixes (header only); at least 2 are needed to position the run")
    if count < 2:
        raise InputError(path, "gps.csv has only 1 fix; at least 2 are needed to position the run", row=1)
    check_strictly_increasing(path, values["t"], "t", "GPS time")
    for column, limit in (("lat", 90.0), ("lon", 180.0)):
        outside = np.flatnonzero(np.abs(values[column]) > limit)
        if outside.size:
            index = int(outside[0])
            raise InputError(
                path,
                f"{column} = {format_number(values[column][index])} is outside [-{limit:g}, {limit:g}] degrees"
                " (gps.csv holds WGS84 latitude and longitude in degrees; are lat and lon swapped or projected?)",
                column=column,
                row=index + 1,
            )
    extra = [c for c in header if c not in GPS_COLUMNS]
    gps = GpsFixes(
        time_s=values["t"], latitude_deg=values["lat"], longitude_deg=values["lon"], altitude_m=values["alt"]
    )
    return gps, extra


def _read_trolley(path: Path) -> tuple[TrolleySurvey, list[str]]:
    header = read_header(path)
    require_columns(
        path,
        header,
        TROLLEY_COLUMNS,
        "trolley.csv needs x, y [m, survey.crs], z_left_mm, z_right_mm [mm] and optionally milepost_m",
    )
    wanted = list(TROLLEY_COLUMNS) + [c for c in TROLLEY_OPTIONAL if c in header]
    values = read_columns(path, header, wanted)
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
        check_strictly_increasing(path, milepost, "milepost_m", "milepost_m (which must grow along the rows)")
    extra = [c for c in header if c not in wanted]
    trolley = TrolleySurvey(
        x_m=values["x"],
        y_m=values["y"],
        z_left_mm=values["z_left_mm"],
        z_right_mm=values["z_right_mm"],
        milepost_m=milepost,
    )
    return trolley, extra


def _run_folder(path: str | Path) -> Path:
    folder = Path(path)
    if folder.is_file() and folder.name == RUN_YAML:
        folder = folder.parent
    if not folder.exists():
        raise InputError(folder, "run folder does not exist")
    if not folder.is_dir():
        raise InputError(folder, "not a run folder (expected a folder holding run.yaml, accel.csv, gps.csv)")
    return folder


def _parse_vehicle(value: Any, path: Path) -> tuple[VehicleParameters, tuple[str, ...], float | None]:
    """The vehicle priors, the names defaulted, and ``antenna_from_axle1_m`` (None where absent)."""
    if value is None:
        return table3_vehicle(), tuple(VEHICLE_FIELDS), None
    block = require_mapping(value, path, "vehicle")
    check_keys(block, tuple(VEHICLE_FIELDS) + _VEHICLE_PLACEMENT_KEYS, path, "vehicle")
    antenna = (
        number(block["antenna_from_axle1_m"], path, "vehicle.antenna_from_axle1_m")
        if "antenna_from_axle1_m" in block
        else None
    )
    given = {
        name: number(block[name], path, f"vehicle.{name}", positive=True) for name in block if name in VEHICLE_FIELDS
    }
    defaulted = tuple(name for name in VEHICLE_FIELDS if name not in given)
    return VehicleParameters.from_dict(given, defaults=table3_vehicle()), defaulted, antenna


def _parse_started(value: Any, path: Path) -> _datetime.datetime:
    """``started_utc``: ISO 8601 in UTC (YAML may already have read it as a timestamp)."""
    text = value.isoformat() if isinstance(value, _datetime.datetime) else value
    problem = None
    parsed = None
    if isinstance(value, _datetime.datetime):
        parsed = value
    elif isinstance(text, str):
        try:
            parsed = _datetime.datetime.fromisoformat(text.strip().replace("Z", "+00:00").replace("z", "+00:00"))
        except ValueError:
            problem = "is not an ISO 8601 date and time"
    else:
        problem = f"must be an ISO 8601 date and time, got {kind_of(value)}"
    if parsed is not None:
        if parsed.tzinfo is None:
            # PyYAML reads a timestamp without zone as naive UTC; the format asks for UTC
            parsed = parsed.replace(tzinfo=_datetime.timezone.utc)
        elif parsed.utcoffset() != _datetime.timedelta(0):
            problem = "must be in UTC (end it with Z)"
    if problem is not None:
        raise InputError(path, f"started_utc {text!r} {problem}, e.g. 2026-03-14T07:12:00Z", column="started_utc")
    return parsed.astimezone(_datetime.timezone.utc)


def _parse_accelerometers(value: Any, path: Path) -> AccelerometerSpec:
    block = require_mapping(value, path, "accelerometers")
    check_keys(block, _ACCEL_KEYS, path, "accelerometers", required=_ACCEL_KEYS)
    rate = number(block["sample_rate_hz"], path, "accelerometers.sample_rate_hz", positive=True)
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
            f"got {kind_of(channels_block)}",
            column="accelerometers.channels",
        )
    channels = []
    seen: dict[tuple[int, str], str] = {}
    for name, entry in channels_block.items():
        key = f"accelerometers.channels.{name}"
        problem = column_name_problem(name)
        if problem:
            raise InputError(path, f"channel name {name!r} cannot be a column of accel.csv: {problem}", column=key)
        if name == "t":
            raise InputError(path, "channel name 't' is reserved for the time column of accel.csv", column=key)
        entry = require_mapping(entry, path, key)
        check_keys(entry, _CHANNEL_KEYS, path, key, required=_CHANNEL_KEYS)
        axle = entry["axle"]
        if isinstance(axle, bool) or not isinstance(axle, int) or axle < 1:
            raise InputError(
                path, f"{key}.axle must be a whole number >= 1 (1 = leading axle), got {axle!r}", column=f"{key}.axle"
            )
        rail = choice(entry["rail"], RAILS, path, f"{key}.rail")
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
    if isinstance(value, int) and not isinstance(value, bool):
        value = f"EPSG:{value}"
    if not isinstance(value, str) or not value.strip():
        raise InputError(
            path, f"survey.crs must be a CRS code such as 'EPSG:23030', got {value!r}", column="survey.crs"
        )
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
        kind = (
            "geographic (degrees)"
            if crs.is_geographic
            else f"not projected in metres (axis units: {', '.join(units) or 'none'})"
        )
        raise InputError(
            path,
            f"survey.crs {value!r} ({crs.name}) is {kind}; the survey CRS must be projected in metres, "
            "e.g. 'EPSG:23030' (ED50 / UTM 30N) or 'EPSG:25830' (ETRS89 / UTM 30N)",
            column="survey.crs",
        )
    return value


def _parse_reference(value: Any, path: Path) -> ReferencePoint:
    block = require_mapping(value, path, "reference")
    check_keys(block, _REFERENCE_KEYS, path, "reference", required=_REFERENCE_REQUIRED)
    milepost, x, y = (number(block[key], path, f"reference.{key}") for key in _REFERENCE_REQUIRED)
    if "travel" in block:
        travel = choice(block["travel"], TRAVELS, path, "reference.travel")
        return ReferencePoint(milepost_m=milepost, x=x, y=y, travel=travel, travel_given=True)
    return ReferencePoint(milepost_m=milepost, x=x, y=y, travel="increasing", travel_given=False)


def _check_uniform_time(path: Path, time_s: np.ndarray, sample_rate_hz: float) -> None:
    check_strictly_increasing(path, time_s, "t", "time")
    step = 1.0 / sample_rate_hz
    steps = np.diff(time_s)
    off = np.flatnonzero(np.abs(steps - step) > TIME_STEP_TOLERANCE * step)
    if off.size:
        index = int(off[0]) + 1
        raise InputError(
            path,
            f"t is not uniform at sample_rate_hz = {sample_rate_hz:g} (step {step:g} s within "
            f"{100 * TIME_STEP_TOLERANCE:g} %): "
            f"step of {steps[index - 1]:.6g} s from t = {format_number(time_s[index - 1])} at "
            f"data row {index} to t = {format_number(time_s[index])} at "
            f"data row {index + 1}; missing samples must not be "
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
            f"t drifts from the sample_rate_hz = {sample_rate_hz:g} grid: "
            f"t = {format_number(time_s[index])} at data row "
            f"{index + 1}, where t[0] + {index} / sample_rate_hz = "
            f"{format_number(nominal[index])}; the mean rate of the file is "
            f"{mean_rate:.6g} Hz: check sample_rate_hz in run.yaml",
            column="t",
            row=index + 1,
        )
