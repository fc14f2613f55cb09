"""Write run folders (format ``run/1``, ``docs/run-format.md``): atomically, never onto an existing run unasked.

run.yaml is written by hand (not by a YAML dumper) in a fixed key order;
numbers there are written as integers when whole, otherwise as Python's
shortest round-trip ``repr``. The CSV files follow
:mod:`trackcal.io.csv_table` (``'%.12g'``): time to 1e-8 s at 3000 s,
latitude/longitude to 1e-10 degree (about 0.01 mm), projected coordinates
to 1e-6 m, accelerations many orders below any sensor's resolution.
"""

from __future__ import annotations

import datetime
import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import yaml

from trackcal.errors import TrackcalError
from trackcal.io.atomic import default_mode, make_parents, remove_empty
from trackcal.io.run import (
    ACCEL_CSV,
    FORMAT_VERSION,
    GPS_COLUMNS,
    GPS_CSV,
    RUN_YAML,
    STANDARD_GRAVITY_M_PER_S2,
    TROLLEY_COLUMNS,
    TROLLEY_CSV,
    UNITS,
    Run,
    RunMetadata,
)
from trackcal.io.csv_table import as_1d, column_name_problem, csv_text
from trackcal.model.parameters import VEHICLE_FIELDS

__all__ = ["RunExistsError", "write_run", "format_utc", "run_yaml_text"]


class RunExistsError(TrackcalError, FileExistsError):
    """:func:`write_run` was asked to write onto an existing folder without ``overwrite``."""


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
    created = make_parents(final.parent)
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
        remove_empty(created)
        raise
    return final


def _run_files(run: Run) -> dict[str, str]:
    metadata = run.metadata
    spec = metadata.accelerometers
    time_s = as_1d(run.accel.time_s, "accel.time_s")
    names = [channel.name for channel in spec.channels]
    for name in names:
        problem = column_name_problem(name)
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
    accel_columns = [time_s] + [as_1d(run.accel.channels[name], f"accel channel {name}") * scale for name in names]
    files = {
        RUN_YAML: _run_yaml_text(metadata),
        ACCEL_CSV: csv_text(["t"] + names, accel_columns, finite=True),
        GPS_CSV: csv_text(
            GPS_COLUMNS,
            [run.gps.time_s, run.gps.latitude_deg, run.gps.longitude_deg, run.gps.altitude_m],
            finite=True,
        ),
    }
    if run.trolley is not None:
        trolley = run.trolley
        header = list(TROLLEY_COLUMNS)
        columns = [trolley.x_m, trolley.y_m, trolley.z_left_mm, trolley.z_right_mm]
        if trolley.milepost_m is not None:
            header.append("milepost_m")
            columns.append(trolley.milepost_m)
        files[TROLLEY_CSV] = csv_text(header, columns, finite=True)
    return files


def format_utc(moment: datetime.datetime) -> str:
    """``2026-03-14T07:12:00Z``: how run.yaml writes ``started_utc`` (fractions of a second kept)."""
    return moment.astimezone(datetime.timezone.utc).replace(tzinfo=None).isoformat() + "Z"


def run_yaml_text(metadata: RunMetadata) -> str:
    """run.yaml of ``metadata`` as :func:`write_run` writes it (for writers that stream the other files)."""
    return _run_yaml_text(metadata)


def _run_yaml_text(metadata: RunMetadata) -> str:
    spec = metadata.accelerometers
    lines = [f"format: {FORMAT_VERSION}", f"name: {_yaml_text(metadata.name)}"]
    if metadata.started_utc is not None:
        lines.append(f"started_utc: {format_utc(metadata.started_utc)}")
    vehicle = metadata.vehicle.as_dict()
    given = [name for name in VEHICLE_FIELDS if name not in metadata.vehicle_defaulted]
    if given or metadata.antenna_from_axle1_m is not None:
        lines.append("vehicle:")
        lines += [f"  {name}: {_yaml_number(vehicle[name])}" for name in given]
        if metadata.antenna_from_axle1_m is not None:
            lines.append(f"  antenna_from_axle1_m: {_yaml_number(metadata.antenna_from_axle1_m)}")
    lines += [
        "accelerometers:",
        f"  sample_rate_hz: {_yaml_number(spec.sample_rate_hz)}",
        f"  units: {_yaml_text(spec.units)}",
        "  channels:",
    ]
    lines += [
        f"    {_yaml_text(c.name, key=True)}: {{axle: {int(c.axle)}, rail: {_yaml_text(c.rail)}}}"
        for c in spec.channels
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
